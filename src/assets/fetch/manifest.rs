//! `DIR/manifest.json`: every fetched file with its size, sha256, source URL, licence and the asset it
//! belongs to; and `DIR/SHA256SUMS`, the same digests in the format `sha256sum -c` reads. Both are
//! rewritten (atomically) after each asset completes, so an interrupted run keeps what it finished.

use crate::assets::fetch::error::{FetchError, IoContext, Result};
use crate::util::atomic::write_atomic;
use crate::util::io_at::IoAt;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const MANIFEST: &str = "manifest.json";
pub const SHA256SUMS: &str = "SHA256SUMS";
/// The value of `format`.
pub const FORMAT: &str = "vapo-synth-assets/1";
/// The licence of every asset of both sources.
pub const LICENSE: &str = "CC0-1.0";
/// A manifest larger than this is not read (it is rebuilt).
const MAX_MANIFEST_BYTES: u64 = 64 << 20;

/// One file in DIR.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    /// Relative to DIR, with `/`.
    pub path: String,
    pub size: u64,
    pub sha256: String,
    /// `polyhaven` or `ambientcg`.
    pub source: String,
    /// The asset's id at its source.
    pub asset: String,
    /// The URL the bytes came from (for a material's file: its zip's URL).
    pub url: String,
    /// The md5 the source published for the file (Poly Haven).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub md5: Option<String>,
    /// The file's name inside the zip (ambientCG).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zip_entry: Option<String>,
    /// The zip's size as the source announced it (ambientCG publishes no checksum).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zip_size: Option<u64>,
    pub license: String,
    /// The asset's page at its source.
    pub page: String,
}

/// The manifest: its format, the tool that wrote it, and the files sorted by path.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub generator: String,
    pub files: Vec<FileEntry>,
}

impl Default for Manifest {
    fn default() -> Self {
        Manifest {
            format: FORMAT.to_string(),
            generator: crate::assets::fetch::http::USER_AGENT.to_string(),
            files: Vec::new(),
        }
    }
}

impl Manifest {
    /// Reads `dir/manifest.json`; an absent one is empty. One that cannot be used is replaced by an
    /// empty one, with the reason returned as a warning (its assets are then verified or fetched again).
    pub fn load(dir: &Path) -> Result<(Manifest, Option<String>)> {
        let path = dir.join(MANIFEST);
        let len = match std::fs::metadata(&path) {
            Ok(m) => m.len(),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Ok((Manifest::default(), None))
            }
            Err(e) => return Err(e).at("reading", &path),
        };
        if len > MAX_MANIFEST_BYTES {
            let why = format!("{} is over {MAX_MANIFEST_BYTES} bytes", path.display());
            return Ok((Manifest::default(), Some(why)));
        }
        let bytes = std::fs::read(&path).at("reading", &path)?;
        match serde_json::from_slice::<Manifest>(&bytes) {
            Ok(m) if m.format == FORMAT => Ok((
                Manifest {
                    generator: Manifest::default().generator,
                    ..m
                },
                None,
            )),
            Ok(m) => Ok((
                Manifest::default(),
                Some(format!("{}: unknown format {:?}", path.display(), m.format)),
            )),
            Err(e) => Ok((
                Manifest::default(),
                Some(format!("{}: {e}", path.display())),
            )),
        }
    }

    /// The entries of one asset.
    pub fn of_asset<'a>(
        &'a self,
        source: &'a str,
        asset: &'a str,
    ) -> impl Iterator<Item = &'a FileEntry> {
        self.files
            .iter()
            .filter(move |f| f.source == source && f.asset == asset)
    }

    /// Replaces the entries of one asset by `entries`; returns the paths that were listed before and
    /// are not any more.
    pub fn replace_asset(
        &mut self,
        source: &str,
        asset: &str,
        entries: Vec<FileEntry>,
    ) -> Vec<String> {
        let mut gone = Vec::new();
        self.files.retain(|f| {
            let mine = (f.source == source && f.asset == asset)
                || entries.iter().any(|e| e.path == f.path);
            if mine && !entries.iter().any(|e| e.path == f.path) {
                gone.push(f.path.clone());
            }
            !mine
        });
        self.files.extend(entries);
        self.files.sort_by(|a, b| a.path.cmp(&b.path));
        gone
    }

    /// Writes `dir/manifest.json` and `dir/SHA256SUMS`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let mut json = serde_json::to_vec_pretty(self).map_err(|e| {
            FetchError::Io(IoAt::new(
                "encoding",
                dir.join(MANIFEST),
                std::io::Error::other(e),
            ))
        })?;
        json.push(b'\n');
        let path = dir.join(MANIFEST);
        write_atomic(&path, &json).at("writing", &path)?;
        let sums: String = self
            .files
            .iter()
            .map(|f| format!("{}  {}\n", f.sha256, f.path))
            .collect();
        let path = dir.join(SHA256SUMS);
        write_atomic(&path, sums.as_bytes()).at("writing", &path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(path: &str, asset: &str) -> FileEntry {
        FileEntry {
            path: path.into(),
            size: 1,
            sha256: "00".into(),
            source: "ambientcg".into(),
            asset: asset.into(),
            url: "https://example.invalid/a.zip".into(),
            md5: None,
            zip_entry: Some("x".into()),
            zip_size: Some(1),
            license: LICENSE.into(),
            page: "https://example.invalid/a".into(),
        }
    }

    #[test]
    fn replacing_an_asset_keeps_the_others_and_names_what_went() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = Manifest::default();
        m.replace_asset(
            "ambientcg",
            "A",
            vec![entry("materials/A/1", "A"), entry("materials/A/2", "A")],
        );
        m.replace_asset("ambientcg", "B", vec![entry("materials/B/1", "B")]);
        let gone = m.replace_asset("ambientcg", "A", vec![entry("materials/A/1", "A")]);
        assert_eq!(gone, vec!["materials/A/2".to_string()]);
        assert_eq!(m.files.len(), 2);
        m.write(dir.path()).unwrap();
        let (back, warning) = Manifest::load(dir.path()).unwrap();
        assert_eq!((back, warning), (m, None));
        let sums = std::fs::read_to_string(dir.path().join(SHA256SUMS)).unwrap();
        assert_eq!(sums, "00  materials/A/1\n00  materials/B/1\n");
        std::fs::write(dir.path().join(MANIFEST), b"{").unwrap();
        let (empty, warning) = Manifest::load(dir.path()).unwrap();
        assert!(empty.files.is_empty() && warning.is_some());
    }
}
