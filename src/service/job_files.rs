//! A job's shared files (`GET /v1/jobs/{id}/files[/{path}]`): what a client needs beside the shards to
//! train on them — `job.json`, `camera.json`, `key_to_shard.json` (webdataset layout), the meshes and
//! `models_info.json` under `models/`, the object cards under `models_kp/` (3D keypoints for PnP,
//! symmetries) and the shard manifests under `manifests/`.
//!
//! Confinement: a path is served only when every component is a plain, non-hidden name (no `..`, no
//! absolute path, no temporary `.name.tmp-*` file), it starts with one of the names above, and its real
//! path (links followed) is a regular file inside the job folder's real path. Nothing else in the folder
//! (chunk folders, the database, other jobs) is reachable through these endpoints.

use crate::dataset::manifest::hash_file;
use crate::util::folder_entries::folder_entries;
use std::path::{Path, PathBuf};

/// Files served from the top of a job folder.
pub const TOP_LEVEL_FILES: [&str; 3] = ["job.json", "camera.json", "key_to_shard.json"];
/// Folders served from a job folder, with everything (non-hidden) below them.
pub const SHARED_FOLDERS: [&str; 3] = ["models", "models_kp", "manifests"];
/// How deep the listing descends below a shared folder (a model folder may hold texture subfolders).
const MAX_DEPTH: usize = 4;

/// One file of the listing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobFile {
    /// Relative to the job folder, `/`-separated.
    pub path: String,
    pub size: u64,
    pub sha256: String,
}

/// Why a requested path is not served.
#[derive(Debug, thiserror::Error)]
pub enum JobFileError {
    #[error(
        "not a shared file of the job: paths are job.json, camera.json, key_to_shard.json or below \
         models/, models_kp/ or manifests/, made of plain names (got {0:?})"
    )]
    NotShared(String),
    #[error("the job has no file {0}")]
    Missing(String),
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// Whether `rel` names a shared file by its form alone (before looking at the disk).
fn is_shared_name(rel: &str) -> bool {
    let parts: Vec<&str> = rel.split('/').collect();
    let plain =
        |p: &&str| !p.is_empty() && !p.starts_with('.') && !p.contains('\\') && !p.contains('\0');
    if !parts.iter().all(plain) || parts.len() > MAX_DEPTH + 1 {
        return false;
    }
    match parts.as_slice() {
        [one] => TOP_LEVEL_FILES.contains(one),
        [folder, ..] => SHARED_FOLDERS.contains(folder),
        [] => false,
    }
}

/// The real path of the shared file `rel` of the job folder `job_dir`, and its size.
pub fn resolve(job_dir: &Path, rel: &str) -> Result<(PathBuf, u64), JobFileError> {
    if !is_shared_name(rel) {
        return Err(JobFileError::NotShared(rel.to_string()));
    }
    let missing = || JobFileError::Missing(rel.to_string());
    let root = job_dir.canonicalize().map_err(|_| missing())?;
    let real = job_dir.join(rel).canonicalize().map_err(|_| missing())?;
    if !real.starts_with(&root) {
        return Err(missing());
    }
    match std::fs::metadata(&real) {
        Ok(m) if m.is_file() => Ok((real, m.len())),
        _ => Err(missing()),
    }
}

/// Every shared file of the job folder, sorted by path, with its size and sha256. A file that vanishes
/// while it is listed is left out.
pub fn list(job_dir: &Path) -> std::io::Result<Vec<JobFile>> {
    let mut found: Vec<String> = TOP_LEVEL_FILES
        .iter()
        .filter(|name| job_dir.join(name).is_file())
        .map(|name| name.to_string())
        .collect();
    for folder in SHARED_FOLDERS {
        let dir = job_dir.join(folder);
        if dir.is_dir() {
            collect(&dir, folder, 1, &mut found)?;
        }
    }
    found.sort();
    let mut files = Vec::with_capacity(found.len());
    for rel in found {
        let Ok((real, _)) = resolve(job_dir, &rel) else {
            continue;
        };
        match hash_file(&real) {
            Ok((size, sha256)) => files.push(JobFile {
                path: rel,
                size,
                sha256,
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
    }
    Ok(files)
}

/// The files below `dir` (named `rel` in the listing), confined to `dir`, `depth` levels below the job.
fn collect(dir: &Path, rel: &str, depth: usize, out: &mut Vec<String>) -> std::io::Result<()> {
    let (files, dirs) = folder_entries(dir, true)?;
    let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    out.extend(
        files
            .iter()
            .filter_map(|f| name(f))
            .map(|n| format!("{rel}/{n}")),
    );
    if depth < MAX_DEPTH {
        for d in dirs {
            if let Some(n) = name(&d) {
                collect(&d, &format!("{rel}/{n}"), depth + 1, out)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job_folder() -> tempfile::TempDir {
        let tmp = tempfile::tempdir().unwrap();
        let job = tmp.path().join("job");
        for dir in [
            "models",
            "models_kp",
            "manifests",
            "train_pbr/000000",
            "models/tex",
        ] {
            std::fs::create_dir_all(job.join(dir)).unwrap();
        }
        for (f, bytes) in [
            ("job.json", &b"{}"[..]),
            ("camera.json", b"{\"fx\": 1}"),
            ("models/obj_000001.ply", b"ply"),
            ("models/tex/a.png", b"png"),
            ("models/.obj_000002.ply.tmp-7", b"partial"),
            ("models_kp/obj_000001.npz", b"npz"),
            ("manifests/shard-000000.json", b"{}"),
            ("train_pbr/000000/scene_gt.json", b"{}"),
            ("vapo.sqlite", b"db"),
        ] {
            std::fs::write(job.join(f), bytes).unwrap();
        }
        std::fs::write(tmp.path().join("secret"), b"s").unwrap();
        std::os::unix::fs::symlink(tmp.path().join("secret"), job.join("models/link.ply")).unwrap();
        tmp
    }

    #[test]
    fn the_listing_holds_the_shared_files_only_with_their_hashes() {
        let tmp = job_folder();
        let job = tmp.path().join("job");
        let files = list(&job).unwrap();
        let paths: Vec<&str> = files.iter().map(|f| f.path.as_str()).collect();
        assert_eq!(
            paths,
            [
                "camera.json",
                "job.json",
                "manifests/shard-000000.json",
                "models/obj_000001.ply",
                "models/tex/a.png",
                "models_kp/obj_000001.npz",
            ]
        );
        let camera = files.iter().find(|f| f.path == "camera.json").unwrap();
        assert_eq!(camera.size, 9);
        assert_eq!(
            camera.sha256,
            crate::objects::source::sha256_hex(b"{\"fx\": 1}")
        );
    }

    #[test]
    fn paths_outside_the_shared_files_are_refused() {
        let tmp = job_folder();
        let job = tmp.path().join("job");
        assert_eq!(resolve(&job, "models/tex/a.png").unwrap().1, 3);
        for bad in [
            "../secret",
            "models/../vapo.sqlite",
            "/etc/passwd",
            "vapo.sqlite",
            "train_pbr/000000/scene_gt.json",
            "models/.obj_000002.ply.tmp-7",
            "models//obj_000001.ply",
            "models",
            "",
        ] {
            assert!(
                matches!(resolve(&job, bad), Err(JobFileError::NotShared(_))),
                "{bad}"
            );
        }
        for missing in [
            "models/link.ply",
            "key_to_shard.json",
            "models/none.ply",
            "models/tex",
        ] {
            assert!(
                matches!(resolve(&job, missing), Err(JobFileError::Missing(_))),
                "{missing}"
            );
        }
    }
}
