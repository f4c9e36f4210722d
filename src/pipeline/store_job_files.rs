//! The job-level files of an output in an object store (DESIGN section 10; docs/scaling-out.md): the
//! files every worker of a job writes — `job.json` (the spec part: `last_run` is `null`),
//! `camera.json`, `key_to_shard.json`, `models/` and `models_kp/` — are written create-only and, where
//! they are present already, compared: a different spec under the same prefix is an error naming the
//! first file that differs. `job.json` is compared on what the spec fixes (the spec, its sha256, the
//! inputs' sha256, the layout and the plan), not on the binary version or the adapter, which workers
//! may differ in and which each shard's manifest records. Each worker's run summary goes to
//! `runs/worker-{I}.json` (a run of a `--shards` list: `runs/shards-{list}.json`, [`run_file`]).

use crate::dataset::shard_writer::files_under;
use crate::dataset::store_output::{Created, StoreOutput};
use crate::pipeline::error::{PipelineError, Result};
use crate::pipeline::job_json::{JobJson, JOB_JSON};
use crate::pipeline::RenderSummary;
use std::path::Path;

/// The largest job-level file read back for comparison (a model with a million vertices is ~30 MB).
const COMPARE_LIMIT: u64 = 256 << 20;

/// Refuses a prefix that holds another job spec's output (before anything is written or rendered).
pub fn check_store_job(store: &StoreOutput, spec_sha256: &str) -> Result<()> {
    let Some(bytes) = store.get(JOB_JSON, COMPARE_LIMIT)? else {
        return Ok(());
    };
    let same = serde_json::from_slice::<JobJson>(&bytes)
        .map(|j| j.spec_sha256 == spec_sha256)
        .unwrap_or(false);
    if same {
        Ok(())
    } else {
        Err(PipelineError::StoreDiffers {
            object: store.shown(JOB_JSON),
            reason: "holds the output of another job spec",
        })
    }
}

/// The fields of `job.json` that workers of one job agree on.
fn spec_part(j: &JobJson) -> serde_json::Value {
    serde_json::json!({
        "spec": j.spec,
        "spec_sha256": j.spec_sha256,
        "inputs_sha256": j.inputs_sha256,
        "layout": j.layout,
        "plan": j.plan,
    })
}

/// Writes the job-level files of the staging folder `stage` create-only, comparing those present.
pub fn publish_job_files(store: &StoreOutput, stage: &Path) -> Result<()> {
    let mut rels = vec![JOB_JSON.to_string(), "camera.json".to_string()];
    if stage.join("key_to_shard.json").is_file() {
        rels.push("key_to_shard.json".to_string());
    }
    for dir in ["models", "models_kp"] {
        let d = stage.join(dir);
        if d.is_dir() {
            let listed = files_under(&d).map_err(|e| PipelineError::io("listing", &d, e))?;
            rels.extend(
                listed
                    .into_iter()
                    .filter(|r| !r.rsplit('/').next().is_some_and(|n| n.starts_with('.')))
                    .map(|r| format!("{dir}/{r}")),
            );
        }
    }
    for rel in rels {
        let p = stage.join(&rel);
        let bytes = std::fs::read(&p).map_err(|e| PipelineError::io("reading", &p, e))?;
        let sha = crate::objects::source::sha256_hex(&bytes);
        if store.put_create(&rel, bytes.clone(), &sha)? == Created::Yes {
            continue;
        }
        let there = store.get(&rel, COMPARE_LIMIT)?.unwrap_or_default();
        let same = if rel == JOB_JSON {
            match (
                serde_json::from_slice::<JobJson>(&there),
                serde_json::from_slice::<JobJson>(&bytes),
            ) {
                (Ok(a), Ok(b)) => spec_part(&a) == spec_part(&b),
                _ => false,
            }
        } else {
            there == bytes
        };
        if !same {
            return Err(PipelineError::StoreDiffers {
                object: store.shown(&rel),
                reason:
                    "differs from this job's (another spec or other inputs under the same prefix)",
            });
        }
    }
    Ok(())
}

/// What a worker's `runs/worker-{I}.json` holds.
#[derive(serde::Serialize)]
struct WorkerRun<'a> {
    #[serde(skip_serializing_if = "Option::is_none")]
    worker: Option<u64>,
    shards: &'a [u64],
    last_run: &'a RenderSummary,
}

/// The name of a run's summary: `runs/worker-{I}.json` for worker I (0 for a run of every shard), and
/// for a run of a `--shards` list `runs/shards-{list}.json` with the list in ranges (`0,5-9`), or its
/// sha256's first 16 hex digits when that is longer than 64 characters.
pub fn run_file(worker: Option<u64>, shards: &[u64], every_shard: bool) -> String {
    if let Some(i) = worker {
        return format!("runs/worker-{i}.json");
    }
    if every_shard {
        return "runs/worker-0.json".to_string();
    }
    let mut sorted = shards.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j + 1 < sorted.len() && sorted[j + 1] == sorted[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            sorted[i].to_string()
        } else {
            format!("{}-{}", sorted[i], sorted[j])
        });
        i = j + 1;
    }
    let list = parts.join(",");
    if list.len() <= 64 {
        format!("runs/shards-{list}.json")
    } else {
        let sha = crate::objects::source::sha256_hex(list.as_bytes());
        format!("runs/shards-{}.json", &sha[..16])
    }
}

/// Writes this run's summary to `rel` ([`run_file`]), replacing that worker's previous run's.
pub fn publish_run(
    store: &StoreOutput,
    rel: &str,
    worker: Option<u64>,
    shards: &[u64],
    summary: &RenderSummary,
) -> Result<()> {
    let value = serde_json::to_value(WorkerRun {
        worker,
        shards,
        last_run: summary,
    })
    .expect("plain data");
    let text = serde_json::to_string_pretty(&value).expect("json") + "\n";
    let sha = crate::objects::source::sha256_hex(text.as_bytes());
    store.put(rel, text.into_bytes(), &sha)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::run_file;

    #[test]
    fn run_files_are_named_by_worker_or_by_shard_ranges() {
        assert_eq!(run_file(Some(3), &[3, 7], false), "runs/worker-3.json");
        assert_eq!(run_file(None, &[0, 1, 2, 3], true), "runs/worker-0.json");
        assert_eq!(
            run_file(None, &[9, 0, 5, 6, 7, 8], false),
            "runs/shards-0,5-9.json"
        );
        let many: Vec<u64> = (0..100).map(|i| 2 * i).collect();
        let name = run_file(None, &many, false);
        assert_eq!(name.len(), "runs/shards-.json".len() + 16, "{name}");
    }
}
