//! `render` (every shard of a job) and `batch` (some shards: a list, or this worker's share under
//! Kubernetes Indexed Jobs or Slurm arrays).

use crate::commands::error::{CommandError, Result};
use crate::commands::output::Output;
use crate::pipeline::plan::worker_index_from_env;
use crate::pipeline::{run_valid_job, RenderSummary, RunOptions, ValidSpec};
use std::path::{Path, PathBuf};

/// The arguments of `render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// The job spec.
    job: PathBuf,
    /// Output folder (models/, models_kp/, camera.json, train_pbr/, job.json), or an object-store URL
    /// (s3://bucket/prefix, gs://, az://; file:///path is a folder).
    #[arg(long)]
    out: String,
    /// With a store URL: where shards are staged before they are uploaded (default: the system's
    /// temporary directory).
    #[arg(long)]
    scratch: Option<PathBuf>,
}

/// The arguments of `batch`.
#[derive(clap::Args, Debug)]
pub struct BatchArgs {
    /// The job spec.
    job: PathBuf,
    /// Output folder or object-store URL (shared by all workers).
    #[arg(long)]
    out: String,
    /// With a store URL: where shards are staged before they are uploaded.
    #[arg(long)]
    scratch: Option<PathBuf>,
    /// Shards to render, e.g. `0,5-9` (default: all, or this worker's).
    #[arg(long, conflicts_with_all = ["worker", "workers"])]
    shards: Option<String>,
    /// This worker's index (0-based); shards index, index + N, index + 2N, ...
    #[arg(long, requires = "workers")]
    worker: Option<u64>,
    /// Number of workers splitting the job.
    #[arg(long)]
    workers: Option<u64>,
}

/// The folder relative spec paths resolve against: the spec's own.
fn spec_base(job: &Path) -> &Path {
    job.parent().unwrap_or(Path::new("."))
}

/// Runs `render`.
pub fn run_render(a: RenderArgs) -> Result<()> {
    let base = spec_base(&a.job);
    // The one checked entry point: validated, the camera resolved once.
    let job = ValidSpec::read(&a.job)?;
    let out = Output::open(&a.out, a.scratch.as_deref())?;
    let opts = RunOptions {
        progress: true,
        store: out.store(),
        ..RunOptions::default()
    };
    let s = run_valid_job(&job, base, out.folder(), &opts)?;
    print_summary(&s, &out.shown());
    Ok(())
}

/// Runs `batch`.
pub fn run_batch(a: BatchArgs) -> Result<()> {
    let job = ValidSpec::read(&a.job)?;
    let plan = job.plan();
    let mut worker = None;
    let selected = match (&a.shards, a.workers) {
        (Some(list), _) => Some(plan.parse_shards(list)?),
        (None, Some(n)) => {
            let i = match a.worker {
                Some(i) => i,
                None => worker_index_from_env(|k| std::env::var(k).ok())?.ok_or_else(|| {
                    CommandError::argument(
                        "--workers",
                        format!(
                            "{n} needs --worker I, JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID"
                        ),
                    )
                })?,
            };
            worker = Some(i);
            let s = plan.worker_shards(i, n)?;
            eprintln!("worker {i} of {n}: shards {s:?} of {}", plan.shards());
            Some(s)
        }
        (None, None) => None,
    };
    let out = Output::open(&a.out, a.scratch.as_deref())?;
    let opts = RunOptions {
        shards: selected,
        progress: true,
        store: out.store(),
        worker,
        ..RunOptions::default()
    };
    let base = spec_base(&a.job);
    let s = run_valid_job(&job, base, out.folder(), &opts)?;
    print_summary(&s, &out.shown());
    Ok(())
}

/// The closing lines of a render on stderr.
pub fn print_summary(s: &RenderSummary, out: &str) {
    eprintln!(
        "rendered {} images ({} scenes, {} instances, {} shards, {} complete shards skipped, {} fallbacks) in {:.1} s ({:.1} images/s rendering, peak memory {}) on {} -> {}",
        s.images,
        s.scenes,
        s.instances,
        s.shards_rendered,
        s.shards_skipped,
        s.fallbacks,
        s.seconds,
        s.images as f64 / s.render_seconds.max(1e-9),
        s.peak_rss_bytes
            .map(|b| format!("{:.0} MiB", b as f64 / (1 << 20) as f64))
            .unwrap_or_else(|| "unknown".into()),
        s.adapter,
        out
    );
    if s.removed_objects > 0 {
        eprintln!(
            "scene sampling removed {} object(s) from their scenes (no free start or spot, off the floor or never at rest)",
            s.removed_objects
        );
    }
    if s.drop_redraws > 0 {
        eprintln!(
            "the drop was done again {} time(s): two meshes of the pile interpenetrated more than 1 mm",
            s.drop_redraws
        );
    }
    if s.scene_redraws > 0 || s.unchecked_views > 0 {
        eprintln!(
            "the obstacle-in-view check drew {} scene(s) again; {} view(s) kept without passing it",
            s.scene_redraws, s.unchecked_views
        );
    }
    eprintln!(
        "queue waits: the render thread waited {:.1} s for the CPU workers, the workers {:.1} s (summed) \
         for frames: {} is the limit",
        s.gpu_blocked_seconds,
        s.workers_idle_seconds,
        if s.gpu_blocked_seconds > s.workers_idle_seconds {
            "the CPU side"
        } else {
            "rendering"
        }
    );
    eprintln!(
        "scene waits: the render thread waited {:.1} s for its first scene and {:.1} s for the {} after it \
         (scene sampling and physics)",
        s.first_scene_wait_seconds,
        s.scene_wait_seconds,
        s.scenes.saturating_sub(1)
    );
    if s.depth_overflow > 0 {
        eprintln!(
            "warning: {} depth values did not fit the 16-bit PNG and were written 0",
            s.depth_overflow
        );
    }
}
