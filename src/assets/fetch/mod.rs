//! `assets fetch`: CC0 HDRIs from Poly Haven ([`polyhaven`]) and CC0 material sets from ambientCG
//! ([`ambientcg`]) into the folders the renderer reads: `DIR/hdri/<id>.exr|.hdr` (a folder of
//! environment maps) and `DIR/materials/<Id>/` (a folder of material sets, ambientCG's file names).
//!
//! - Selection is deterministic: the first N HDRIs by id that offer the resolution, and the first N
//!   materials in ambientCG's `sort=Alphabet` order that offer a `<RES>-JPG` zip. It changes only when
//!   the sources add or remove assets.
//! - Downloads are resumable ([`download`]): `NAME.part`, continued with `Range`, capped by the size the
//!   API announced, renamed (or unpacked, [`unpack`]) only once verified — by the published md5 for
//!   Poly Haven; ambientCG publishes no checksum, so by size and zip integrity ([`verify`]).
//! - Every file is recorded with its sha256, source URL and licence in `DIR/manifest.json` and
//!   `DIR/SHA256SUMS` ([`manifest`]); a rerun keeps complete, verified assets and downloads nothing
//!   for them.
//! - One asset that fails is reported and the others go on; the listings failing stops the run.

pub(crate) mod ambientcg;
pub(crate) mod download;
pub(crate) mod error;
pub(crate) mod http;
pub(crate) mod manifest;
pub(crate) mod polyhaven;
pub(crate) mod unpack;
pub(crate) mod verify;

pub use error::{FetchError, Result};

use crate::assets::fetch::download::Transferred;
use crate::assets::fetch::error::IoContext;
use crate::assets::fetch::http::Client;
use crate::assets::fetch::manifest::{FileEntry, Manifest};
use std::path::{Path, PathBuf};

/// JSON bodies (listings, file trees) are read up to this size.
pub const JSON_LIMIT: u64 = 32 << 20;
/// A file whose announced size is over this is not downloaded.
pub const MAX_FILE_BYTES: u64 = 16 << 30;

/// What to fetch, and from where.
#[derive(Debug, Clone)]
pub struct FetchOptions {
    pub out: PathBuf,
    pub hdris: usize,
    pub materials: usize,
    pub resolution: Resolution,
    /// Poly Haven's API base ([`polyhaven::DEFAULT_API`]).
    pub polyhaven_api: String,
    /// ambientCG's API v2 base ([`ambientcg::DEFAULT_API`]).
    pub ambientcg_api: String,
}

/// A texture resolution in thousands of pixels: `1k`, `2k`, `4k`, ...
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resolution(u32);

impl Resolution {
    /// Poly Haven's key: `1k`.
    pub fn polyhaven(self) -> String {
        format!("{}k", self.0)
    }
    /// ambientCG's JPG zip attribute: `1K-JPG`.
    pub fn ambientcg_jpg(self) -> String {
        format!("{}K-JPG", self.0)
    }
}

/// A `--resolution` that is not `1k` .. `64k`.
#[derive(Debug, thiserror::Error)]
#[error("{0:?} is not a resolution like 1k, 2k or 4k")]
pub struct BadResolution(String);

impl std::str::FromStr for Resolution {
    type Err = BadResolution;
    fn from_str(s: &str) -> std::result::Result<Self, BadResolution> {
        let bad = || BadResolution(s.to_string());
        let digits = s.strip_suffix(['k', 'K']).ok_or_else(bad)?;
        match digits.parse::<u32>() {
            Ok(n) if (1..=64).contains(&n) && !digits.starts_with('0') => Ok(Resolution(n)),
            _ => Err(bad()),
        }
    }
}

impl std::fmt::Display for Resolution {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}k", self.0)
    }
}

/// A line for the user: progress on stdout, warnings and failed assets on stderr.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Note {
    Info(String),
    Warning(String),
    /// An asset that failed (the run goes on).
    Failed(String),
}

/// What happened to one asset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Already complete and verified: nothing was downloaded.
    Complete,
    Downloaded(Transferred),
}

/// The counts of a run.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FetchSummary {
    pub hdris: usize,
    pub materials: usize,
    /// Assets that were complete already.
    pub complete: usize,
    /// Assets downloaded (or finished) in this run, and the bytes received.
    pub downloaded: usize,
    pub bytes: u64,
    pub failed: usize,
}

/// The state a run shares with the sources' modules.
pub struct Fetcher<'a> {
    pub client: Client,
    pub out: &'a Path,
    pub manifest: Manifest,
}

impl Fetcher<'_> {
    /// Records the files of one asset, removes the files it had before and has no more, and writes the
    /// manifest.
    pub fn commit(&mut self, source: &str, asset: &str, entries: Vec<FileEntry>) -> Result<()> {
        let unchanged = {
            let mut old: Vec<&FileEntry> = self.manifest.of_asset(source, asset).collect();
            old.sort_by(|a, b| a.path.cmp(&b.path));
            let mut new: Vec<&FileEntry> = entries.iter().collect();
            new.sort_by(|a, b| a.path.cmp(&b.path));
            old == new
        };
        if unchanged {
            return Ok(());
        }
        for gone in self.manifest.replace_asset(source, asset, entries) {
            let path = self.out.join(&gone);
            if !gone.split('/').any(|p| p == ".." || p.is_empty()) && path.is_file() {
                std::fs::remove_file(&path).at("removing", &path)?;
            }
        }
        self.manifest.write(self.out)
    }
}

/// Whether an id from an API can be a file name: 1 to 100 of `A-Z a-z 0-9 _ -`.
pub fn valid_id(id: &str) -> bool {
    (1..=100).contains(&id.len())
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// Fetches what `o` asks for into `o.out`. Listing failures end the run with an error; an asset that
/// fails is given to `note` as [`Note::Failed`] and counted in [`FetchSummary::failed`].
pub fn fetch(o: &FetchOptions, note: &mut dyn FnMut(Note)) -> Result<FetchSummary> {
    if o.hdris == 0 && o.materials == 0 {
        return Err(FetchError::Argument {
            flag: "assets fetch",
            message: "needs --hdri N and/or --materials N (at least one above 0)".into(),
        });
    }
    for (n, sub) in [(o.hdris, "hdri"), (o.materials, "materials")] {
        if n > 0 {
            let d = o.out.join(sub);
            std::fs::create_dir_all(&d).at("creating", &d)?;
        }
    }
    let (manifest, warning) = Manifest::load(&o.out)?;
    if let Some(w) = warning {
        note(Note::Warning(format!("{w}; starting a new manifest")));
    }
    let mut f = Fetcher {
        client: Client::new(JSON_LIMIT),
        out: &o.out,
        manifest,
    };
    let mut summary = FetchSummary::default();
    if o.hdris > 0 {
        fetch_hdris(&mut f, o, &mut summary, note)?;
    }
    if o.materials > 0 {
        fetch_materials(&mut f, o, &mut summary, note)?;
    }
    Ok(summary)
}

fn fetch_hdris(
    f: &mut Fetcher,
    o: &FetchOptions,
    summary: &mut FetchSummary,
    note: &mut dyn FnMut(Note),
) -> Result<()> {
    // Poly Haven's API terms ask software that uses the live API for a visible credit.
    note(Note::Info(
        "HDRIs: Powered by Poly Haven (https://polyhaven.com), CC0".into(),
    ));
    let ids = polyhaven::list_hdri_ids(&f.client, &o.polyhaven_api)?;
    let mut taken = 0;
    for id in ids {
        if taken == o.hdris {
            break;
        }
        if !valid_id(&id) {
            note(Note::Warning(format!(
                "Poly Haven asset {id:?}: not a plain name; skipped"
            )));
            continue;
        }
        let choice = match polyhaven::choose(
            &f.client,
            &o.polyhaven_api,
            &id,
            o.resolution,
            MAX_FILE_BYTES,
        ) {
            Ok(Some(c)) => c,
            Ok(None) => {
                note(Note::Info(format!(
                    "hdri {id}: no {} exr or hdr; skipped",
                    o.resolution
                )));
                continue;
            }
            // The asset keeps its place in the selection, so that a transient error does not shift it.
            Err(e) => {
                taken += 1;
                record_failure(summary, note, &format!("hdri {id}"), e);
                continue;
            }
        };
        taken += 1;
        let label = format!("hdri {id}");
        let rel = format!("hdri/{id}.{}", choice.format);
        match polyhaven::fetch_hdri(f, &choice) {
            Ok(outcome) => {
                summary.hdris += 1;
                record(summary, note, &label, &rel, choice.size, outcome)
            }
            Err(e) => record_failure(summary, note, &label, e),
        }
    }
    if taken < o.hdris {
        note(Note::Warning(format!(
            "Poly Haven offers {taken} HDRI(s) at {}, fewer than the {} asked for",
            o.resolution, o.hdris
        )));
    }
    Ok(())
}

fn fetch_materials(
    f: &mut Fetcher,
    o: &FetchOptions,
    summary: &mut FetchSummary,
    note: &mut dyn FnMut(Note),
) -> Result<()> {
    note(Note::Info(
        "materials: from ambientCG (https://ambientcg.com), CC0".into(),
    ));
    let chosen = ambientcg::select(
        &f.client,
        &o.ambientcg_api,
        o.materials,
        o.resolution,
        MAX_FILE_BYTES,
        note,
    )?;
    if chosen.len() < o.materials {
        note(Note::Warning(format!(
            "ambientCG offers {} material(s) with a {} zip, fewer than the {} asked for",
            chosen.len(),
            o.resolution.ambientcg_jpg(),
            o.materials
        )));
    }
    for c in &chosen {
        let label = format!("material {}", c.id);
        let rel = format!("materials/{}/", c.id);
        match ambientcg::fetch_material(f, c) {
            Ok(outcome) => {
                summary.materials += 1;
                record(summary, note, &label, &rel, c.size, outcome)
            }
            Err(e) => record_failure(summary, note, &label, e),
        }
    }
    Ok(())
}

fn record(
    summary: &mut FetchSummary,
    note: &mut dyn FnMut(Note),
    label: &str,
    rel: &str,
    size: u64,
    outcome: Outcome,
) {
    match outcome {
        Outcome::Complete => {
            summary.complete += 1;
            note(Note::Info(format!(
                "{label}: complete and verified, nothing to download ({rel})"
            )));
        }
        Outcome::Downloaded(t) => {
            summary.downloaded += 1;
            summary.bytes += t.bytes;
            let how = if t.resumed { ", resumed" } else { "" };
            note(Note::Info(format!(
                "{label}: downloaded {} of {} bytes{how}, verified -> {rel}",
                t.bytes, size
            )));
        }
    }
}

fn record_failure(
    summary: &mut FetchSummary,
    note: &mut dyn FnMut(Note),
    label: &str,
    e: FetchError,
) {
    summary.failed += 1;
    note(Note::Failed(format!("{label}: {e}")));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolutions_parse_into_both_spellings() {
        let r: Resolution = "1k".parse().unwrap();
        assert_eq!(
            (r.polyhaven(), r.ambientcg_jpg()),
            ("1k".into(), "1K-JPG".into())
        );
        assert_eq!("4K".parse::<Resolution>().unwrap().to_string(), "4k");
        for bad in ["", "k", "0k", "01k", "1024", "1m", "-1k"] {
            assert!(bad.parse::<Resolution>().is_err(), "{bad}");
        }
    }

    #[test]
    fn ids_that_are_file_names() {
        assert!(valid_id("abandoned_bakery") && valid_id("Bricks001") && valid_id("a-b"));
        for bad in ["", "..", "a/b", "a b", "é", &"x".repeat(101)] {
            assert!(!valid_id(bad), "{bad}");
        }
    }
}
