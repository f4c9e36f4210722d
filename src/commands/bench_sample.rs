//! `vapo-synth bench sample JOB.json`: the sample stage of a job alone
//! ([`crate::pipeline::sample_bench`]), one scene at a time and in the windows `render` samples
//! ahead of the renderer; prints one JSON line with the scenes per second each way and the images
//! per second they feed a GPU.

use crate::commands::error::{CommandError, Result};
use crate::pipeline::sample_bench::time_sample_stage;
use crate::pipeline::ValidSpec;
use serde_json::json;
use std::path::{Path, PathBuf};

/// The arguments of `bench sample`.
#[derive(clap::Args, Debug)]
pub struct SampleArgs {
    /// The job spec (its objects, scene rules and seed).
    job: PathBuf,
    /// The job's first scenes sampled (each way, twice).
    #[arg(long, default_value_t = 8)]
    scenes: u64,
}

/// Runs `bench sample`.
pub fn run(a: SampleArgs) -> Result<()> {
    let job = ValidSpec::read(&a.job)?;
    let base = a.job.parent().unwrap_or(Path::new("."));
    let t = time_sample_stage(&job, base, a.scenes)?;
    if !t.same_scenes {
        return Err(CommandError::invalid(format!(
            "{}: the sample stage's windows gave other scenes than sampling one at a time (a bug: \
             scenes must depend on their index alone)",
            a.job.display()
        )));
    }
    let per_scene = |s: f64| 1e3 * s / t.scenes as f64;
    println!(
        "{}",
        json!({
            "bench": "sample", "scenes": t.scenes, "views_per_scene": t.views_per_scene,
            "lookahead": t.lookahead, "sampler_s": t.sampler_seconds,
            "ms_per_scene_one_at_a_time": per_scene(t.one_at_a_time_seconds),
            "ms_per_scene_windows": per_scene(t.windows_seconds),
            "images_per_s_fed": (t.scenes * t.views_per_scene) as f64 / t.windows_seconds,
            "same_scenes": t.same_scenes,
        })
    );
    Ok(())
}
