//! `bench sample`: the sample stage alone (scene sampling, the drop's physics, the camera rules and
//! the occlusion scoring) over a job's first scenes, timed one scene at a time and in the sliding
//! window a render run samples ahead of the renderer with ([`SceneSampler::sample_in_order`] over
//! [`sample_stage::lookahead`] scenes, one per pool thread). Its scenes per second times the job's
//! views per scene is the rate of images a GPU can render before it waits for scenes.
use super::{Inputs, PipelineError, Result, ValidSpec};
use crate::pipeline::sample_stage::{self, SceneSample, SceneSampler};
use std::path::Path;
use std::time::Instant;

/// What `bench sample` measured (the faster of two interleaved rounds of each way).
#[derive(Debug, Clone)]
pub struct SampleTiming {
    pub scenes: u64,
    pub views_per_scene: u64,
    /// The sample stage's window (the pool's threads).
    pub lookahead: usize,
    /// Building the sampler: the drop's colliders, once per mesh per job.
    pub sampler_seconds: f64,
    /// The scenes one after another, as with one thread.
    pub one_at_a_time_seconds: f64,
    /// The scenes in render's sliding window of `lookahead` at once, in parallel.
    pub windows_seconds: f64,
    /// Whether every round, either way, gave the same scenes (their every field).
    pub same_scenes: bool,
}

/// Times the sample stage on scenes `0..scenes` of `job`, and compares the scenes the windows give
/// with those sampled one at a time.
pub fn time_sample_stage(job: &ValidSpec, base: &Path, scenes: u64) -> Result<SampleTiming> {
    if scenes == 0 {
        return Err(PipelineError::input("--scenes", "expected at least 1"));
    }
    let inputs = Inputs::load(job, base, None)?;
    let t0 = Instant::now();
    let sampler = inputs.scene_sampler(job);
    let sampler_seconds = t0.elapsed().as_secs_f64();
    let indices: Vec<u64> = (0..scenes).collect();
    let lookahead = sample_stage::lookahead();
    let (mut one, mut windows) = (f64::INFINITY, f64::INFINITY);
    let mut reference: Option<Vec<String>> = None;
    let mut same_scenes = true;
    for _round in 0..2 {
        let t = Instant::now();
        let a: Vec<SceneSample> = indices.iter().map(|&i| sampler.sample(i)).collect();
        one = one.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let b = in_sliding_window(&sampler, &indices, lookahead);
        windows = windows.min(t.elapsed().as_secs_f64());
        for got in [a, b] {
            let got: Vec<String> = got.iter().map(|s| format!("{s:?}")).collect();
            match &reference {
                None => reference = Some(got),
                Some(want) => same_scenes &= *want == got,
            }
        }
    }
    Ok(SampleTiming {
        scenes,
        views_per_scene: job.plan().views_per_scene,
        lookahead,
        sampler_seconds,
        one_at_a_time_seconds: one,
        windows_seconds: windows,
        same_scenes,
    })
}

fn in_sliding_window(
    sampler: &SceneSampler,
    indices: &[u64],
    lookahead: usize,
) -> Vec<SceneSample> {
    let tagged: Vec<((), u64)> = indices.iter().map(|&i| ((), i)).collect();
    let mut scenes = Vec::with_capacity(indices.len());
    sampler.sample_in_order(&tagged, lookahead, |(), s| {
        scenes.push(s);
        true
    });
    scenes
}
