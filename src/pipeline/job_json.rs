//! `job.json`, the record of a job in its output folder: the spec as run, its sha256 and the inputs'
//! sha256, the binary version, the adapter, the layout, the plan and the last run's summary
//! ([`RenderSummary`], `null` until a run completes).
//!
//! It is written with its keys in sorted order at every level (as `camera.json`), so the file does not
//! depend on the order of the structs' fields; it is read back as the same type.

use crate::dataset::shards::Layout;
use crate::pipeline::error::{PipelineError, Result};
use crate::pipeline::spec::JobSpec;
use crate::pipeline::RenderSummary;
use crate::render::gpu::AdapterReport;
use crate::util::atomic::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The file name in the output folder.
pub const JOB_JSON: &str = "job.json";

/// The plan as `job.json` records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobPlan {
    pub images: u64,
    pub shard_size: u64,
    pub shards: u64,
}

/// The content of `job.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobJson {
    pub spec: JobSpec,
    /// sha256 of the spec's canonical JSON (what every manifest records).
    pub spec_sha256: String,
    pub inputs_sha256: String,
    pub binary_version: String,
    pub adapter: AdapterReport,
    pub layout: Layout,
    pub plan: JobPlan,
    /// The summary of the last run that completed; `null` while one is under way.
    pub last_run: Option<RenderSummary>,
}

impl JobJson {
    /// The file's text: pretty JSON, keys sorted, a final newline.
    pub fn to_text(&self) -> String {
        let value = serde_json::to_value(self).expect("plain data");
        serde_json::to_string_pretty(&value).expect("json") + "\n"
    }

    /// Writes `out/job.json` atomically.
    pub fn write(&self, out: &Path) -> Result<()> {
        let path = out.join(JOB_JSON);
        write_atomic(&path, self.to_text().as_bytes())
            .map_err(|e| PipelineError::io("writing", path, e))
    }

    /// Reads `out/job.json`: `None` when there is none (or it cannot be read), else what it parses to
    /// (an error for a file that is not a job record this binary reads).
    pub fn read(out: &Path) -> Option<std::result::Result<JobJson, serde_json::Error>> {
        let bytes = crate::util::bounded_file::read_regular(&out.join(JOB_JSON)).ok()?;
        Some(serde_json::from_slice(&bytes))
    }
}
