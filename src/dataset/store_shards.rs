//! Shards in an object store (DESIGN sections 8 and 10): the same completeness rule as a folder.
//!
//! A shard is rendered into the local staging folder as always ([`crate::dataset::shard_writer`]), then
//! [`publish_shard`] uploads every file its manifest lists (the tar, and for BOP the chunk's files),
//! each with its sha256 as metadata, and writes the manifest **last** and create-only. So a shard in the
//! store is complete exactly when its manifest exists and every object it lists has the listed size
//! and sha256 ([`verify_in_store`]); an upload killed midway leaves no manifest, and the next run
//! uploads the shard again.
//!
//! Many workers on one prefix: a worker checks the manifest before it uploads a shard and skips one that
//! another worker completed; the manifest's conditional create means only one worker's manifest is ever
//! written. Workers are given disjoint shards (`--worker I --workers N`), so two uploads of one shard
//! happen only with overlapping selections; then both upload the same bytes when they ran on the same
//! kind of adapter (DESIGN section 3), and the manifest that won the create names its adapter.

use crate::dataset::manifest::{Manifest, ManifestMismatch};
use crate::dataset::shard_writer::OutputFolder;
use crate::dataset::shards::manifest_path;
use crate::dataset::store_output::{Created, StoreError, StoreOutput};

/// The largest manifest read back from a store (a BOP chunk of 1,000 images lists about 15,000 files,
/// about 2 MB).
pub const MANIFEST_LIMIT: u64 = 64 << 20;

/// The manifest of shard `n` in the store when it verifies there, else why not.
pub fn verify_in_store(
    store: &StoreOutput,
    n: u64,
    spec_sha256: &str,
    inputs_sha256: &str,
) -> Result<Result<Manifest, ManifestMismatch>, StoreError> {
    let rel = manifest_path(n);
    let Some(bytes) = store.get(&rel, MANIFEST_LIMIT)? else {
        return Ok(Err(ManifestMismatch::Missing(store.shown(&rel))));
    };
    let m: Manifest = match serde_json::from_slice(&bytes) {
        Ok(m) => m,
        Err(e) => {
            return Ok(Err(ManifestMismatch::Unreadable {
                path: store.shown(&rel),
                message: e.to_string(),
            }))
        }
    };
    if m.spec_sha256 != spec_sha256 {
        return Ok(Err(ManifestMismatch::OtherSpec(format!("shard {n}"))));
    }
    if m.inputs_sha256 != inputs_sha256 {
        return Ok(Err(ManifestMismatch::OtherInputs(format!("shard {n}"))));
    }
    let rels: Vec<String> = m.files.iter().map(|f| f.path.clone()).collect();
    let infos = store.head_many(&rels)?;
    for (f, info) in m.files.iter().zip(infos) {
        let Some(info) = info else {
            return Ok(Err(ManifestMismatch::FileMissing(store.shown(&f.path))));
        };
        if info.size != f.size {
            return Ok(Err(ManifestMismatch::FileDiffers {
                path: store.shown(&f.path),
                what: "size",
            }));
        }
        if info.sha256.as_deref().is_some_and(|s| s != f.sha256) {
            return Ok(Err(ManifestMismatch::FileDiffers {
                path: store.shown(&f.path),
                what: "sha256",
            }));
        }
    }
    Ok(Ok(m))
}

/// What [`publish_shard`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Published {
    /// This worker's files and manifest are in the store.
    Uploaded,
    /// Another worker's manifest was there first (before the upload, or won the create); it was kept.
    KeptOther,
}

/// Uploads the finished shard `m` from the staging `folder` (files first, manifest last and
/// create-only), then removes it from the staging folder.
pub fn publish_shard(
    store: &StoreOutput,
    folder: &OutputFolder,
    m: &Manifest,
) -> Result<Published, StoreError> {
    let rel = manifest_path(m.shard);
    let published = if store.head(&rel)?.is_some() {
        Published::KeptOther
    } else {
        let root = folder.root();
        // The tar last among the data: listing shows the chunk's files before its tar.
        let mut files: Vec<(String, std::path::PathBuf, String)> = m
            .files
            .iter()
            .filter(|f| f.path != m.tar)
            .map(|f| (f.path.clone(), root.join(&f.path), f.sha256.clone()))
            .collect();
        store.upload_files(&files)?;
        files.clear();
        let tar = m
            .files
            .iter()
            .find(|f| f.path == m.tar)
            .map(|f| f.sha256.clone())
            .unwrap_or_default();
        store.upload_file(&m.tar, &root.join(&m.tar), &tar)?;
        let text = m.to_json().into_bytes();
        let sha = crate::objects::source::sha256_hex(&text);
        match store.put_create(&rel, text, &sha)? {
            Created::Yes => Published::Uploaded,
            Created::AlreadyExists => Published::KeptOther,
        }
    };
    folder.clear(m.shard).map_err(|error| StoreError::Local {
        path: folder.root().to_path_buf(),
        error,
    })?;
    Ok(published)
}
