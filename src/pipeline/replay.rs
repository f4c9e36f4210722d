//! Recording a run's render outputs and replaying them through the CPU stages (`bench pipeline`,
//! issue 20). [`record_job`] is a normal run that also keeps every [`RenderedView`] (colour, depth, id
//! buffer, silhouettes, poses) as read back; [`replay_job`] feeds those views, cycled, as the images of a
//! job into the real [`WriteStage`] on a pool of threads, into real shards on disk (chunk folders, tars,
//! manifests, fsync). The GPU is out of the loop, so the CPU cost of one labelled image is measured on
//! its own: process CPU time per image and each stage's thread CPU time ([`stage_clock`]).
//!
//! Replaying a recording into a job with the recording's spec writes the same shards, byte for byte,
//! as the recording run itself: the label and write stages depend only on the views.

use super::{
    check_output_folder, pending_shards, write_dataset_files, write_job_json, Inputs,
    RenderSummary, RunOptions,
};
use crate::dataset::manifest::Manifest;
use crate::dataset::shard_writer::{ManifestBase, OutputFolder};
use crate::dataset::store_output::StoreOutput;
use crate::pipeline::cards::prepare_cards;
use crate::pipeline::error::Result;
use crate::pipeline::label_stage::LabelStage;
use crate::pipeline::overlap::{produce_consume_timed, QueueWaits};
use crate::pipeline::render_stage::RenderedView;
use crate::pipeline::write_stage::WriteStage;
use crate::pipeline::{run_valid_job, ValidSpec};
use crate::render::gpu::AdapterReport;
use crate::util::peak_memory::peak_rss_bytes;
use crate::util::stage_clock::{self, process_cpu_nanos, time, Stage};
use std::path::Path;
use std::sync::Mutex;

/// The views of a recorded run, in image order, and the adapter that rendered them.
pub struct Recording {
    pub views: Vec<RenderedView>,
    pub adapter: AdapterReport,
}

/// Runs `job` into `out` like `render`, keeping every rendered view.
pub fn record_job(job: &ValidSpec, base: &Path, out: &Path) -> Result<(RenderSummary, Recording)> {
    let views = Mutex::new(Vec::new());
    let keep = |v: &RenderedView| {
        views
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(v.clone())
    };
    let opts = RunOptions {
        on_view: Some(&keep),
        ..RunOptions::default()
    };
    let summary = run_valid_job(job, base, out, &opts)?;
    let mut views = views.into_inner().unwrap_or_else(|p| p.into_inner());
    views.sort_by_key(|v| (v.shard, v.im_id));
    let adapter = summary.adapter.clone();
    Ok((summary, Recording { views, adapter }))
}

/// What one replay measured.
#[derive(Debug)]
pub struct ReplayRun {
    pub images: u64,
    pub workers: usize,
    pub wall_seconds: f64,
    /// User + system CPU seconds of the process during the replay (all threads).
    pub cpu_seconds: f64,
    /// Each stage's thread CPU nanoseconds, summed over threads.
    pub stage_nanos: Vec<(Stage, u64)>,
    pub waits: QueueWaits,
    pub peak_rss_bytes: Option<u64>,
}

/// Replays `rec`'s views as the images of `job` (image g is view `g % views`, renumbered into g's
/// shard) into `out` on `workers` threads. `on_shard` hears of each shard as it completes. With a
/// `store`, each finished shard is uploaded to it (then removed from `out`), as `render` with a store
/// URL does.
pub fn replay_job(
    job: &ValidSpec,
    base: &Path,
    out: &Path,
    rec: &Recording,
    workers: usize,
    on_shard: Option<&(dyn Fn(&Manifest) + Sync)>,
    store: Option<&StoreOutput>,
) -> Result<ReplayRun> {
    assert!(!rec.views.is_empty(), "a recording holds at least one view");
    let spec_sha256 = job.sha256();
    check_output_folder(out, &spec_sha256)?;
    let inputs = Inputs::load(job, base, None)?;
    let assets = inputs.asset_files()?;
    let manifest_base = ManifestBase {
        spec_sha256,
        inputs_sha256: inputs.sha256(&assets)?,
        inputs: assets,
        adapter: rec.adapter.clone(),
        denoiser: crate::pipeline::path_render::denoiser(job.spec()),
    };
    write_job_json(out, job, &manifest_base, None)?;
    let folder = OutputFolder::new(out, job.spec().output.layout);
    write_dataset_files(&folder, job, &inputs.targets)?;
    let plan = job.plan();
    let all: Vec<u64> = (0..plan.shards()).collect();
    let pending = pending_shards(&folder, &all, &manifest_base, &RunOptions::default())?;
    let cards = prepare_cards(&inputs.targets, job.spec().card_params(), out)?;
    let write = WriteStage::new(
        LabelStage::new(job.spec(), *job.camera(), &cards),
        &folder,
        plan,
        &manifest_base,
        on_shard,
    )
    .with_store(store);
    let images: u64 = pending
        .iter()
        .map(|&n| plan.shard_images(n).count() as u64)
        .sum();
    let waits = QueueWaits::default();
    stage_clock::enable();
    let (cpu0, t0) = (process_cpu_nanos(), std::time::Instant::now());
    let n_views = rec.views.len() as u64;
    // The producer hands out (view, shard, image) indices; each worker makes its own owned copy of the
    // recorded frame (the replay's stand-in for readback), so the copies run in parallel.
    let result = produce_consume_timed(
        workers,
        2 * workers,
        &waits,
        |send| {
            for &n in &pending {
                write.begin(n)?;
                for g in plan.shard_images(n) {
                    let im_id = (g - n * plan.shard_size) as u32;
                    if !send(((g % n_views) as usize, n, im_id)) {
                        return Ok(());
                    }
                }
            }
            Ok(())
        },
        |(view, shard, im_id): (usize, u64, u32)| {
            let mut v = time(Stage::ReplayCopy, || rec.views[view].clone());
            v.shard = shard;
            v.im_id = im_id;
            write.consume(v)
        },
    );
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), process_cpu_nanos() - cpu0);
    let stage_nanos = stage_clock::totals();
    if let Err(e) = result {
        write.abandon_unfinished();
        return Err(e);
    }
    Ok(ReplayRun {
        images,
        workers,
        wall_seconds: wall,
        cpu_seconds: cpu as f64 / 1e9,
        stage_nanos,
        waits,
        peak_rss_bytes: peak_rss_bytes(),
    })
}
