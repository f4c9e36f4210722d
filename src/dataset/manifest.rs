//! Shard manifests (DESIGN section 8): the files a complete shard consists of, with sizes and sha256,
//! and what produced them (spec hash, binary version, adapter). A shard is complete exactly when its
//! manifest exists and every file it lists has that size and hash; the manifest is written last, so an
//! interrupted shard never has one that verifies.

use crate::render::gpu::AdapterReport;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::Path;

/// One file of a shard, relative to the output root.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ManifestFile {
    pub path: String,
    pub size: u64,
    pub sha256: String,
}

/// One asset file a job read (an environment map, a material set's map), by name and sha256.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputFile {
    /// `environment_map` or `material`.
    pub kind: String,
    /// The map's file name; a material map's set and file name (`set/file`).
    pub name: String,
    pub sha256: String,
}

/// The manifest of shard `shard`: images `first_image .. first_image + images` of the job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub shard: u64,
    pub layout: String,
    pub first_image: u64,
    pub images: u64,
    /// sha256 of the job spec's canonical JSON: a manifest from another spec never verifies.
    pub spec_sha256: String,
    /// sha256 of the job's inputs as loaded (meshes, reconstruction sets, textures, environment map,
    /// background images): a manifest written from other input files never verifies either.
    #[serde(default)]
    pub inputs_sha256: String,
    /// The asset files among the inputs (environment maps, material sets), each with its sha256.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub inputs: Vec<InputFile>,
    pub binary_version: String,
    /// The adapter that rendered the shard.
    pub adapter: AdapterReport,
    /// The denoiser library that cleaned its images, with its version (`render.denoise: "oidn"`);
    /// left out otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub denoiser: Option<String>,
    /// The shard's canonical tar (relative path), also listed in `files`.
    pub tar: String,
    pub files: Vec<ManifestFile>,
    /// Objects scene sampling took out of the scenes with images in this shard (a drop's: no free
    /// start, off the floor, never at rest); left out when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub removed_objects: u64,
    /// Scenes drawn again because their views failed the obstacle-in-view check; left out when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub scene_redraws: u64,
    /// Drops done again because two meshes of the pile interpenetrated more than 1 mm; left out
    /// when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub drop_redraws: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Size and sha256 of a file, streamed.
pub fn hash_file(path: &Path) -> std::io::Result<(u64, String)> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut size = 0u64;
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
        size += n as u64;
    }
    Ok((size, format!("{:x}", h.finalize())))
}

/// The manifest entry of `root/rel`.
pub fn file_entry(root: &Path, rel: &str) -> std::io::Result<ManifestFile> {
    let (size, sha256) = hash_file(&root.join(rel))?;
    Ok(ManifestFile {
        path: rel.to_string(),
        size,
        sha256,
    })
}

/// Why a manifest does not verify.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ManifestMismatch {
    #[error("{0}: no manifest")]
    Missing(String),
    #[error("{path}: unreadable manifest ({message})")]
    Unreadable { path: String, message: String },
    #[error("{0}: written for another job spec")]
    OtherSpec(String),
    #[error("{0}: written from other input files (meshes, sets, textures or images changed)")]
    OtherInputs(String),
    #[error("{0}: missing")]
    FileMissing(String),
    #[error("{path}: {what} differs from the manifest")]
    FileDiffers { path: String, what: &'static str },
}

impl Manifest {
    /// The manifest as written (pretty JSON, trailing newline).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("plain data") + "\n"
    }

    /// Reads the manifest at `path`.
    pub fn read(path: &Path) -> Result<Manifest, ManifestMismatch> {
        let shown = path.display().to_string();
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(ManifestMismatch::Missing(shown))
            }
            Err(e) => {
                return Err(ManifestMismatch::Unreadable {
                    path: shown,
                    message: e.to_string(),
                })
            }
        };
        serde_json::from_slice(&bytes).map_err(|e| ManifestMismatch::Unreadable {
            path: shown,
            message: e.to_string(),
        })
    }

    /// Checks the spec and input hashes, then every listed file under `root` (size first, then sha256).
    pub fn verify(
        &self,
        root: &Path,
        spec_sha256: &str,
        inputs_sha256: &str,
    ) -> Result<(), ManifestMismatch> {
        if self.spec_sha256 != spec_sha256 {
            return Err(ManifestMismatch::OtherSpec(format!("shard {}", self.shard)));
        }
        if self.inputs_sha256 != inputs_sha256 {
            return Err(ManifestMismatch::OtherInputs(format!(
                "shard {}",
                self.shard
            )));
        }
        for f in &self.files {
            let p = root.join(&f.path);
            let Ok(meta) = std::fs::metadata(&p) else {
                return Err(ManifestMismatch::FileMissing(f.path.clone()));
            };
            if meta.len() != f.size {
                return Err(ManifestMismatch::FileDiffers {
                    path: f.path.clone(),
                    what: "size",
                });
            }
            let (_, sha) =
                hash_file(&p).map_err(|_| ManifestMismatch::FileMissing(f.path.clone()))?;
            if sha != f.sha256 {
                return Err(ManifestMismatch::FileDiffers {
                    path: f.path.clone(),
                    what: "sha256",
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_byte_or_a_missing_file_fails_verification() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.bin"), b"abc").unwrap();
        let e = file_entry(dir.path(), "a.bin").unwrap();
        // sha256("abc"), the FIPS 180-2 example.
        assert_eq!(
            e.sha256,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        let m = Manifest {
            shard: 0,
            layout: "bop".into(),
            first_image: 0,
            images: 1,
            spec_sha256: "s".into(),
            inputs: Vec::new(),
            inputs_sha256: "i".into(),
            binary_version: "0".into(),
            adapter: AdapterReport::default(),
            denoiser: None,
            tar: "a.bin".into(),
            files: vec![e],
            removed_objects: 0,
            scene_redraws: 0,
            drop_redraws: 0,
        };
        m.verify(dir.path(), "s", "i").unwrap();
        assert_eq!(
            m.verify(dir.path(), "t", "i"),
            Err(ManifestMismatch::OtherSpec("shard 0".into()))
        );
        assert_eq!(
            m.verify(dir.path(), "s", "j"),
            Err(ManifestMismatch::OtherInputs("shard 0".into()))
        );
        std::fs::write(dir.path().join("a.bin"), b"abd").unwrap();
        assert!(matches!(
            m.verify(dir.path(), "s", "i"),
            Err(ManifestMismatch::FileDiffers { what: "sha256", .. })
        ));
        std::fs::remove_file(dir.path().join("a.bin")).unwrap();
        assert_eq!(
            m.verify(dir.path(), "s", "i"),
            Err(ManifestMismatch::FileMissing("a.bin".into()))
        );
        let p = dir.path().join("m.json");
        std::fs::write(&p, m.to_json()).unwrap();
        assert_eq!(Manifest::read(&p).unwrap(), m);
    }
}
