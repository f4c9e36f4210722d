//! The `--out` of `render`, `batch` and `demo`: a local folder, or an object-store URL
//! ([`crate::dataset::output_url`]) with a local staging folder (`--scratch`, default a new folder in
//! the system's temporary directory) that holds each shard until it is uploaded. The store is
//! connected and checked before anything is read or rendered; the staging folder is removed when the
//! command ends, and staging folders of processes that no longer run (killed workers) are removed
//! when the next one starts there.

use crate::commands::error::{CommandError, Result};
use crate::dataset::output_url::OutputUrl;
use crate::dataset::store_output::StoreOutput;
use crate::util::atomic::remove_path;
use std::path::{Path, PathBuf};

/// An opened output.
pub enum Output {
    Local(PathBuf),
    Store {
        store: Box<StoreOutput>,
        /// The local staging folder (created by this process; removed on drop).
        stage: PathBuf,
    },
}

impl Output {
    /// Parses `out` and, for a store, connects (checking the bucket and the credentials) and creates
    /// the staging folder under `scratch` (or the system's temporary directory).
    pub fn open(out: &str, scratch: Option<&Path>) -> Result<Output> {
        match OutputUrl::parse(out).map_err(|e| CommandError::invalid(e.to_string()))? {
            OutputUrl::Local(p) => Ok(Output::Local(p)),
            OutputUrl::Store(url) => {
                let store =
                    StoreOutput::connect(&url).map_err(|e| CommandError::invalid(e.to_string()))?;
                let parent = scratch.map_or_else(std::env::temp_dir, Path::to_path_buf);
                remove_stale_stages(&parent);
                let stage = parent.join(format!("vapo-synth-stage-{}", std::process::id()));
                remove_path(&stage)
                    .map_err(|e| CommandError::invalid(format!("{}: {e}", stage.display())))?;
                std::fs::create_dir_all(&stage).map_err(|e| {
                    CommandError::invalid(format!("creating {}: {e}", stage.display()))
                })?;
                Ok(Output::Store {
                    store: Box::new(store),
                    stage,
                })
            }
        }
    }

    /// The folder the pipeline writes: the output itself, or the staging folder.
    pub fn folder(&self) -> &Path {
        match self {
            Output::Local(p) => p,
            Output::Store { stage, .. } => stage,
        }
    }

    pub fn store(&self) -> Option<&StoreOutput> {
        match self {
            Output::Local(_) => None,
            Output::Store { store, .. } => Some(store),
        }
    }

    /// The output as the user named it, for messages.
    pub fn shown(&self) -> String {
        match self {
            Output::Local(p) => p.display().to_string(),
            Output::Store { store, .. } => store.url().to_string(),
        }
    }
}

/// Removes the staging folders under `parent` of processes that are gone (a worker killed before it
/// could remove its own); a folder whose process id is alive is left alone.
fn remove_stale_stages(parent: &Path) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix("vapo-synth-stage-")
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = remove_path(&e.path());
        }
    }
}

impl Drop for Output {
    fn drop(&mut self) {
        if let Output::Store { stage, .. } = self {
            let _ = remove_path(stage);
        }
    }
}
