//! The files of a checked spec under confinement: the rule for one path ([`confine`]: no `..`, and
//! after following links inside the model roots), a file's identity, and the files of a reconstruction
//! set as the check found them ([`ReconFiles`]), compared again when the job runs.
//!
//! A file's identity is its device, inode, size and modification time (nanoseconds), as `stat` gives
//! them after following links: a link swapped for another, a file replaced by a rename or written in
//! place all change it, and taking it reads nothing (a set's meshes may be large). Content hashes are
//! left to the run, which hashes every input it loads (`inputs_sha256`).

use super::check::{CheckError, SpecRules};
use crate::pipeline::spec::SpecError;
use serde::{Deserialize, Serialize};
use std::os::unix::fs::MetadataExt;
use std::path::{Component, Path, PathBuf};

/// Who a file is: device, inode, size and modification time (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileIdentity {
    pub dev: u64,
    pub ino: u64,
    pub size: u64,
    pub mtime_s: i64,
    pub mtime_ns: i64,
}

impl FileIdentity {
    /// The identity of the file `path` resolves to (links followed).
    pub fn of(path: &Path) -> std::io::Result<FileIdentity> {
        let m = std::fs::metadata(path)?;
        Ok(FileIdentity {
            dev: m.dev(),
            ino: m.ino(),
            size: m.size(),
            mtime_s: m.mtime(),
            mtime_ns: m.mtime_nsec(),
        })
    }
}

/// One file as the check found it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileRecord {
    /// The path as the spec (or the set's manifest) gives it, relative to the spec's base.
    pub path: PathBuf,
    /// Where it resolved, links followed (inside the model roots).
    pub real: PathBuf,
    pub identity: FileIdentity,
}

impl FileRecord {
    fn of(path: &Path, real: PathBuf) -> std::io::Result<FileRecord> {
        Ok(FileRecord {
            path: path.to_path_buf(),
            identity: FileIdentity::of(&real)?,
            real,
        })
    }

    /// Whether `opened` (the path a run opens for this file) still resolves to the recorded file with
    /// the recorded identity; the error says what changed.
    pub fn check_unchanged(&self, opened: &Path) -> Result<(), FileChanged> {
        let real = opened
            .canonicalize()
            .map_err(|e| FileChanged(format!("{}: {e}", self.path.display())))?;
        if real != self.real {
            return Err(FileChanged(format!(
                "{} resolves to another file than when the job was checked (a link changed)",
                self.path.display()
            )));
        }
        match FileIdentity::of(&real) {
            Ok(id) if id == self.identity => Ok(()),
            Ok(_) => Err(FileChanged(format!(
                "{} changed since the job was checked (another file, size or modification time)",
                self.path.display()
            ))),
            Err(e) => Err(FileChanged(format!("{}: {e}", self.path.display()))),
        }
    }
}

/// A recorded file that is not what the check found: what changed, naming the file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct FileChanged(pub String);

/// A reconstruction set's manifest and the meshes it lists, as the check found them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReconFiles {
    /// The spec field of the set (`objects[0].recon`).
    pub field: String,
    pub manifest: FileRecord,
    /// In the manifest's order.
    pub meshes: Vec<FileRecord>,
}

impl ReconFiles {
    /// Checks the mesh a run opens at `opened` (the manifest's folder joined with its entry, under
    /// `base`): it must be one the check recorded, unchanged.
    pub fn check_mesh(&self, base: &Path, opened: &Path) -> Result<(), FileChanged> {
        let rec = self
            .meshes
            .iter()
            .find(|m| base.join(&m.path) == opened)
            .ok_or_else(|| {
                FileChanged(format!(
                    "{} is not among the meshes the job was checked with (the manifest changed)",
                    opened.display()
                ))
            })?;
        rec.check_unchanged(opened)
    }

    /// Whether `now` (the same set checked again) found the same files; the error says which changed.
    pub(super) fn compare(&self, now: &ReconFiles) -> Result<(), FileChanged> {
        let same = |a: &FileRecord, b: &FileRecord| a.real == b.real && a.identity == b.identity;
        if !same(&self.manifest, &now.manifest) {
            return Err(FileChanged(format!(
                "{} changed since the job was checked",
                self.manifest.path.display()
            )));
        }
        if self.meshes.len() != now.meshes.len() {
            return Err(FileChanged(format!(
                "{} lists other meshes than when the job was checked",
                self.manifest.path.display()
            )));
        }
        match self
            .meshes
            .iter()
            .zip(&now.meshes)
            .find(|(a, b)| !same(a, b))
        {
            Some((a, _)) => Err(FileChanged(format!(
                "{} changed since the job was checked (another file, size or modification time)",
                a.path.display()
            ))),
            None => Ok(()),
        }
    }
}

/// Confines a spec path: no `..`, and once resolved against the base (the first root) and its links
/// followed, inside one of the roots. Returns where it resolved; `None` when `rules` does not confine.
pub(super) fn confine(
    field: &str,
    p: &Path,
    rules: &SpecRules,
) -> Result<Option<PathBuf>, CheckError> {
    let Some(roots) = rules.roots else {
        return Ok(None);
    };
    let error = |message: String| SpecError {
        path: field.to_string(),
        message,
    };
    if p.components().any(|c| matches!(c, Component::ParentDir)) {
        return Err(CheckError::Forbidden(error(
            "'..' is not allowed in paths".into(),
        )));
    }
    if roots.is_empty() {
        return Err(CheckError::Forbidden(error(
            "this server has no --models-root: only built-in objects are allowed".into(),
        )));
    }
    let real = rules.base.join(p).canonicalize().map_err(|_| {
        CheckError::Invalid(error(format!(
            "{} does not exist in the model roots",
            p.display()
        )))
    })?;
    if !roots.iter().any(|r| real.starts_with(r)) {
        return Err(CheckError::Forbidden(error(format!(
            "{} is outside the configured model roots",
            p.display()
        ))));
    }
    Ok(Some(real))
}

/// Confines a reconstruction set and every mesh its manifest lists (relative to it, without `..`),
/// recording each file. `None` when `rules` does not confine (the set is read when the job runs).
pub(super) fn recon_files(
    field: &str,
    set: &Path,
    rules: &SpecRules,
) -> Result<Option<ReconFiles>, CheckError> {
    let Some(real) = confine(field, set, rules)? else {
        return Ok(None);
    };
    let invalid = |message: String| {
        CheckError::Invalid(SpecError {
            path: field.to_string(),
            message,
        })
    };
    let manifest =
        FileRecord::of(set, real).map_err(|e| invalid(format!("{}: {e}", set.display())))?;
    let bytes = crate::util::bounded_file::read_regular(&manifest.real)
        .map_err(|e| invalid(format!("{}: {e}", set.display())))?;
    let raw = crate::objects::recon_set::manifest_meshes(&bytes)
        .map_err(|e| invalid(format!("{}: {}: {}", set.display(), e.path(), e.inner())))?;
    let dir = set.parent().unwrap_or(Path::new(""));
    let mut meshes = Vec::with_capacity(raw.len());
    for m in raw {
        let path = dir.join(m);
        let real = confine(field, &path, rules)?.expect("rules confine");
        meshes.push(
            FileRecord::of(&path, real).map_err(|e| invalid(format!("{}: {e}", path.display())))?,
        );
    }
    Ok(Some(ReconFiles {
        field: field.to_string(),
        manifest,
        meshes,
    }))
}
