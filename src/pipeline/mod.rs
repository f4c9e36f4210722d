//! A render job, from a [`ValidSpec`] to shard manifests (DESIGN sections 8 and 10): `models/`,
//! `models_kp/`, `camera.json`, `job.json` (the spec as run, its sha256, the binary version, the adapter,
//! the plan and the last run's summary) and each shard in the layout the spec names
//! ([`crate::dataset::shard_writer`]).
//!
//! [`run_valid_job`] is the orchestration; the work is in stages, each a type that a test can run alone:
//!
//! ```text
//! objects ──> cards (before rendering, so images are labelled from their masks in memory)
//!    │
//!    └──> sample_stage ──> render_stage (GPU thread) ══bounded channel══> label_stage ──> ShardWriter
//!         SceneSample       RenderedView                 (worker pool)      ImageRecord    Manifest
//! ```
//!
//! `render` runs every shard, `batch` any subset ([`plan`]); shards whose manifest verifies are skipped,
//! so rerunning either after a crash resumes it. Scenes are sampled from `(seed, scene index)`, one per
//! pool thread at once ahead of the renderer (the drop's physics runs there), and handed on in order;
//! each scene's views share its poses, lights and shadow maps. Image g is view `g % views` of scene
//! `g / views`, written as image `g % chunk_size` of shard `g / chunk_size`.

pub mod cards;
pub(crate) mod environment_maps;
pub(crate) mod error;
pub mod existing_dataset;
pub mod export_scene;
pub mod frame_gt;
pub(crate) mod gpu_scene;
pub(crate) mod job_json;
pub mod label_stage;
pub(crate) mod objects;
pub(crate) mod overlap;
pub(crate) mod path_render;
pub(crate) mod plan;
pub(crate) mod progress;
pub mod recon;
pub mod render_stage;
pub mod replay;
pub(crate) mod sample_bench;
pub(crate) mod sample_stage;
pub mod spec;
pub(crate) mod store_job_files;
pub(crate) mod valid_spec;
pub(crate) mod visibility_report;
pub(crate) mod write_stage;

pub use crate::dataset::shard_writer::SPLIT;
pub use error::PipelineError;
pub use valid_spec::{CheckError, SpecRules, ValidSpec};

use crate::dataset::manifest::{InputFile, Manifest, ManifestMismatch};
use crate::dataset::shard_writer::{ManifestBase, OutputFolder};
use crate::dataset::shards::manifest_path;
use crate::dataset::store_output::StoreOutput;
use crate::objects::model_info::models_info_json;
use crate::pipeline::cards::prepare_cards;
use crate::pipeline::environment_maps::{load_environment_maps, PreparedMap};
use crate::pipeline::error::Result;
use crate::pipeline::gpu_scene::{GpuScene, SceneDraws};
use crate::pipeline::job_json::{JobJson, JobPlan, JOB_JSON};
use crate::pipeline::label_stage::{ImageCounts, LabelStage};
use crate::pipeline::objects::{background_files, inputs_sha256, resolve_objects, JobObject};
use crate::pipeline::overlap::{produce_consume_timed, QueueWaits};
use crate::pipeline::progress::Progress;
use crate::pipeline::render_stage::{RenderStage, RenderedView};
use crate::pipeline::sample_stage::{SceneSample, SceneSampler};
use crate::pipeline::write_stage::WriteStage;
use crate::render::gpu::{AdapterReport, GpuRenderer};
use crate::render::material_set::{list_material_sets, MaterialSetFiles};
use crate::util::atomic::write_atomic;
use crate::util::peak_memory::peak_rss_bytes;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// What a `render`/`batch` run did (`job.json`'s `last_run`; fields a record lacks read as 0).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RenderSummary {
    /// Images rendered by this run (skipped shards not counted).
    pub images: u64,
    pub scenes: u64,
    pub instances: u64,
    /// Shards rendered by this run, and shards skipped because their manifest verified.
    pub shards_rendered: u64,
    pub shards_skipped: u64,
    pub depth_overflow: u64,
    pub adapter: AdapterReport,
    pub seconds: f64,
    pub render_seconds: f64,
    /// Instances whose labels fell back to the first N/2 FPS keypoints.
    pub fallbacks: u64,
    /// Peak resident memory of the process (Linux).
    pub peak_rss_bytes: Option<u64>,
    /// Seconds the GPU thread waited on a full queue (the CPU stages are the limit) and the CPU
    /// workers, summed, waited on an empty one (rendering is).
    pub gpu_blocked_seconds: f64,
    pub workers_idle_seconds: f64,
    /// Seconds the render thread waited for the sample stage (scene sampling, the drop's physics, the
    /// view checks): for the run's first scene, which nothing can overlap, and summed over the later
    /// ones, the time the GPU was kept waiting for scenes.
    pub first_scene_wait_seconds: f64,
    pub scene_wait_seconds: f64,
    /// Objects `scene.placement: "drop"` took out of their scenes (no free start, off the floor, never
    /// at rest), summed over the scenes rendered; not written when 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub removed_objects: u64,
    /// Annotated instances per tenth of `visib_fract` (`[0, 0.1)`, ..., `[0.9, 1]`), measured on the
    /// `scene_gt_info` written.
    #[serde(default)]
    pub visib_fract_histogram: [u64; 10],
    /// With `scene.occlusion`: the target and what the written `scene_gt_info` achieved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub occlusion: Option<OcclusionReport>,
    /// Scenes drawn again because their views failed the obstacle-in-view check; not written when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub scene_redraws: u64,
    /// Drops done again because two meshes of the pile interpenetrated more than 1 mm
    /// (`scene::mesh_depth`), summed over the scenes rendered; not written when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub drop_redraws: u64,
    /// Views kept although no try passed the check (a scene's last redraw); not written when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub unchecked_views: u64,
}

/// `scene.occlusion` against the run's `scene_gt_info`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OcclusionReport {
    /// The asked `visib_fract` range and share of annotated instances in it.
    pub visib_fract: [f64; 2],
    pub fraction: f64,
    /// The share achieved in the written `scene_gt_info`, and whether it reaches `fraction`.
    pub achieved: f64,
    pub met: bool,
    /// The share the pre-render scoring expected (reduced-resolution ray casting).
    pub scored: f64,
    /// `"keypoints"` when the range applies to the share of externally visible keypoints (measured
    /// on the written labels, `n_ex / N`); absent for `visib_fract`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[serde(default)]
    pub by: Option<String>,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Which shards a run renders, and the service's hooks.
#[derive(Clone, Default)]
pub struct RunOptions<'a> {
    /// `None`: every shard of the plan.
    pub shards: Option<Vec<u64>>,
    pub progress: bool,
    /// Set from outside to stop at the next image (the run then fails with [`PipelineError::Cancelled`]).
    pub cancel: Option<Arc<AtomicBool>>,
    /// Called with the manifest of every complete shard: those found complete, then each as it completes.
    pub on_shard: Option<&'a (dyn Fn(&Manifest) + Sync)>,
    /// Called with the index of every shard that is not complete, before its files are cleared for
    /// rendering (the service drops its record, so no listing shows a file that is being replaced).
    pub on_shard_cleared: Option<&'a (dyn Fn(u64) + Sync)>,
    /// The service's store of uploaded objects (`ObjectEntry::Uploaded`).
    pub uploads: Option<PathBuf>,
    /// Called on the GPU thread with every rendered view before it is labelled (`bench pipeline`
    /// records them).
    pub on_view: Option<&'a (dyn Fn(&RenderedView) + Sync)>,
    /// An object store the output goes to; `out` is then the local staging folder, and each shard
    /// leaves it once it is uploaded ([`crate::dataset::store_shards`]).
    pub store: Option<&'a StoreOutput>,
    /// This worker's index, for `runs/worker-{I}.json` in a store (0 when not given).
    pub worker: Option<u64>,
}

/// Everything a job reads, loaded.
struct Inputs {
    targets: Vec<JobObject>,
    distractors: Vec<JobObject>,
    backgrounds: Vec<PathBuf>,
    environment_maps: Vec<Arc<PreparedMap>>,
    material_sets: Vec<MaterialSetFiles>,
}

impl Inputs {
    /// The job's scene sampler over these objects, backgrounds, material sets and maps.
    fn scene_sampler(&self, job: &ValidSpec) -> SceneSampler {
        let meshes = |list: &[JobObject]| list.iter().map(|o| o.base().mesh.clone()).collect();
        SceneSampler::with_materials(
            job.spec(),
            job.camera(),
            meshes(&self.targets),
            meshes(&self.distractors),
            self.backgrounds.len(),
            self.material_sets.len(),
        )
        .with_environment_maps(self.environment_maps.iter().map(|m| m.light()).collect())
    }

    /// The renderer with these inputs uploaded (and copied for `path`, the path-traced mode).
    fn gpu_scene(
        &self,
        gpu: GpuRenderer,
        path: Option<path_render::PathRender>,
    ) -> Result<GpuScene> {
        GpuScene::new(
            gpu,
            &self.targets,
            &self.distractors,
            self.backgrounds.clone(),
            self.environment_maps.clone(),
            self.material_sets.clone(),
            path,
        )
    }

    fn load(job: &ValidSpec, base: &Path, uploads: Option<&Path>) -> Result<Inputs> {
        let spec = job.spec();
        // The order of the checks before the split: objects, distractors, backgrounds, the map.
        let targets = resolve_objects(job, "objects", base, uploads)?;
        let distractors = resolve_objects(job, "distractors", base, uploads)?;
        let backgrounds = background_files(spec.background.images.as_deref(), base)?;
        let environment_maps = match &spec.lights.environment_map {
            Some(p) => load_environment_maps(p, base)?,
            None => Vec::new(),
        };
        let material_sets = match &spec.materials.textures {
            Some(p) => list_material_sets(&base.join(p))
                .map_err(|e| PipelineError::input("materials.textures", e))?,
            None => Vec::new(),
        };
        Ok(Inputs {
            targets,
            distractors,
            backgrounds,
            environment_maps,
            material_sets,
        })
    }

    fn sha256(&self, assets: &[InputFile]) -> Result<String> {
        inputs_sha256(&self.targets, &self.distractors, assets, &self.backgrounds)
    }

    /// The environment maps and material-set files the job reads, each with its sha256.
    fn asset_files(&self) -> Result<Vec<InputFile>> {
        let mut files: Vec<InputFile> = self
            .environment_maps
            .iter()
            .map(|m| InputFile {
                kind: "environment_map".into(),
                name: m.name.clone(),
                sha256: m.sha256.clone(),
            })
            .collect();
        for set in &self.material_sets {
            for f in set.files() {
                let (_, sha256) = crate::dataset::manifest::hash_file(f).map_err(|e| {
                    PipelineError::input("materials.textures", format!("{}: {e}", f.display()))
                })?;
                let file = f
                    .file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
                files.push(InputFile {
                    kind: "material".into(),
                    name: format!("{}/{file}", set.name),
                    sha256,
                });
            }
        }
        Ok(files)
    }
}

/// The sample stage's thread: every scene of the `pending` shards, in order, into `tx`, until the
/// render stage hangs up. With `raster_lighting`, a map's lighting (prefiltered map, SH, background
/// mips) is computed the first time a scene uses it: here, ahead of the GPU thread that uploads it.
fn sample_scenes(
    sampler: &SceneSampler,
    maps: &[Arc<PreparedMap>],
    raster_lighting: bool,
    pending: &[u64],
    plan: &crate::pipeline::plan::Plan,
    tx: std::sync::mpsc::SyncSender<(u64, SceneSample)>,
    lookahead: usize,
) {
    let scenes: Vec<(u64, u64)> = pending
        .iter()
        .flat_map(|&n| plan.shard_scenes(n).map(move |index| (n, index)))
        .collect();
    // `lookahead` scenes at a time, in parallel, sent in order (the same scenes on any thread count).
    sampler.sample_in_order(&scenes, lookahead, |n, scene| {
        if let (Some(env), true) = (scene.scene.environment, raster_lighting) {
            maps[env.index].lighting();
        }
        // A closed channel: the render stage stopped (error or cancel).
        tx.send((n, scene)).is_ok()
    });
}

/// `VAPO_FAULT_AFTER_IMAGES=k`: abort the process after k images are written (tests of resume).
fn fault_after_images() -> Result<Option<u64>> {
    const NAME: &str = "VAPO_FAULT_AFTER_IMAGES";
    match std::env::var(NAME) {
        Ok(v) => v
            .trim()
            .parse::<u64>()
            .map(Some)
            .map_err(|_| PipelineError::Environment {
                name: NAME,
                value: v,
            }),
        Err(_) => Ok(None),
    }
}

/// An output folder holds one job: refuses another spec's output, and rendered data without `job.json`.
fn check_output_folder(out: &Path, spec_sha256: &str) -> Result<()> {
    match JobJson::read(out) {
        Some(record)
            if record.as_ref().ok().map(|j| j.spec_sha256.as_str()) != Some(spec_sha256) =>
        {
            return Err(PipelineError::OutputFolder {
                path: out.join(JOB_JSON),
                reason: "the folder holds the output of another job spec",
            });
        }
        Some(_) => {}
        None if out.join(SPLIT).exists() || out.join("manifests").exists() => {
            return Err(PipelineError::OutputFolder {
                path: out.to_path_buf(),
                reason: "holds rendered data but no job.json",
            });
        }
        None => {}
    }
    Ok(())
}

/// `job.json`: the spec as run, its hashes, the binary, the adapter, the plan and the last run's summary.
fn write_job_json(
    out: &Path,
    job: &ValidSpec,
    base: &ManifestBase,
    summary: Option<&RenderSummary>,
) -> Result<()> {
    let plan = job.plan();
    JobJson {
        spec: job.spec().clone(),
        spec_sha256: base.spec_sha256.clone(),
        inputs_sha256: base.inputs_sha256.clone(),
        binary_version: env!("CARGO_PKG_VERSION").to_string(),
        adapter: base.adapter.clone(),
        layout: job.spec().output.layout,
        plan: JobPlan {
            images: plan.images,
            shard_size: plan.shard_size,
            shards: plan.shards(),
        },
        last_run: summary.cloned(),
    }
    .write(out)
}

/// `models/` (each target's model and `models_info.json`), `camera.json` and the layout's index.
fn write_dataset_files(
    folder: &OutputFolder,
    job: &ValidSpec,
    targets: &[JobObject],
) -> Result<()> {
    let models_dir = folder.root().join("models");
    let mut infos = BTreeMap::new();
    for o in targets {
        let mut ply = Vec::new();
        crate::objects::ply::write_ply_binary(o.model(), &mut ply);
        let p = models_dir.join(format!("obj_{:06}.ply", o.obj_id()));
        write_atomic(&p, &ply).map_err(|e| PipelineError::io("writing", p, e))?;
        infos.insert(o.obj_id(), o.base().info.clone());
    }
    let p = models_dir.join("models_info.json");
    write_atomic(&p, models_info_json(&infos).as_bytes())
        .map_err(|e| PipelineError::io("writing", p, e))?;
    folder.write_camera(&job.dataset_camera())?;
    let plan = job.plan();
    folder.write_index((0..plan.shards()).map(|n| plan.shard_images(n).count() as u64))?;
    Ok(())
}

/// The selected shards whose manifest does not verify, cleared for rendering; `on_shard` hears of the
/// complete ones. With a store (`opts.store`) the manifests are the store's: `manifests/` is listed once,
/// only those there are read, and one that does not verify is deleted before its shard is rendered
/// again; the staging folder is cleared either way.
fn pending_shards(
    folder: &OutputFolder,
    selected: &[u64],
    base: &ManifestBase,
    opts: &RunOptions<'_>,
) -> Result<Vec<u64>> {
    let out = folder.root();
    let listed: Option<std::collections::BTreeSet<String>> = match opts.store {
        Some(store) => Some(
            store
                .list("manifests")?
                .into_iter()
                .map(|(p, _)| p)
                .collect(),
        ),
        None => None,
    };
    let mut pending = Vec::new();
    for &n in selected {
        let rel = manifest_path(n);
        let verified = match (opts.store, &listed) {
            (Some(store), Some(listed)) if listed.contains(&rel) => {
                crate::dataset::store_shards::verify_in_store(
                    store,
                    n,
                    &base.spec_sha256,
                    &base.inputs_sha256,
                )?
            }
            (Some(store), _) => Err(ManifestMismatch::Missing(store.shown(&rel))),
            (None, _) => Manifest::read(&out.join(&rel)).and_then(|m| {
                m.verify(out, &base.spec_sha256, &base.inputs_sha256)
                    .map(|()| m)
            }),
        };
        match verified {
            Ok(m) => {
                if let Some(f) = opts.on_shard {
                    f(&m);
                }
            }
            Err(why) => {
                if let Some(store) = opts.store {
                    if !matches!(why, ManifestMismatch::Missing(_)) {
                        tracing::warn!(shard = n, "rendering shard {n} again: {why}");
                        store.delete(&rel)?;
                    }
                }
                if let Some(f) = opts.on_shard_cleared {
                    f(n);
                }
                folder.clear(n).map_err(|error| PipelineError::ClearShard {
                    shard: n,
                    out: out.to_path_buf(),
                    error,
                })?;
                pending.push(n);
            }
        }
    }
    Ok(pending)
}

/// The shards of a run selected from the plan (all, or `opts.shards`).
fn selected_shards(job: &ValidSpec, opts: &RunOptions<'_>) -> Result<Vec<u64>> {
    let shards = job.plan().shards();
    match &opts.shards {
        Some(s) => match s.iter().find(|&&n| n >= shards) {
            Some(&bad) => Err(plan::PlanError::ShardOutOfRange { shard: bad, shards }.into()),
            None => {
                let mut seen = std::collections::BTreeSet::new();
                Ok(s.iter().copied().filter(|n| seen.insert(*n)).collect())
            }
        },
        None => Ok((0..shards).collect()),
    }
}

/// Runs the selected shards of a job into `out`. `base` resolves relative paths. Shards whose manifest
/// verifies are skipped; the others are cleared and rendered again.
pub fn run_valid_job(
    job: &ValidSpec,
    base: &Path,
    out: &Path,
    opts: &RunOptions<'_>,
) -> Result<RenderSummary> {
    let t0 = std::time::Instant::now();
    let fault_after = fault_after_images()?;
    let selected = selected_shards(job, opts)?;
    let spec_sha256 = job.sha256();
    check_output_folder(out, &spec_sha256)?;
    if let Some(store) = opts.store {
        store_job_files::check_store_job(store, &spec_sha256)?;
    }
    let inputs = Inputs::load(job, base, opts.uploads.as_deref())?;
    // The adapter first: without one nothing is written.
    let gpu = GpuRenderer::new()?;
    let adapter = gpu.adapter().clone();
    let assets = inputs.asset_files()?;
    let manifest_base = ManifestBase {
        spec_sha256,
        inputs_sha256: inputs.sha256(&assets)?,
        inputs: assets,
        adapter: adapter.clone(),
        denoiser: path_render::denoiser(job.spec()),
    };
    write_job_json(out, job, &manifest_base, None)?;
    let folder = OutputFolder::new(out, job.spec().output.layout);
    write_dataset_files(&folder, job, &inputs.targets)?;
    let pending = pending_shards(&folder, &selected, &manifest_base, opts)?;
    let cards = prepare_cards(&inputs.targets, job.spec().card_params(), out)?;
    if let Some(store) = opts.store {
        store_job_files::publish_job_files(store, out)?;
    }
    let render = Render {
        job,
        inputs: &inputs,
        folder: &folder,
        manifest_base: &manifest_base,
        opts,
        fault_after,
    };
    let counts = render.shards(gpu, &pending, &cards)?;
    let summary = RenderSummary {
        images: counts.images,
        scenes: counts.scenes,
        instances: counts.instances,
        removed_objects: counts.removed_objects,
        scene_redraws: counts.scene_redraws,
        drop_redraws: counts.drop_redraws,
        unchecked_views: counts.unchecked_views,
        shards_rendered: pending.len() as u64,
        shards_skipped: (selected.len() - pending.len()) as u64,
        depth_overflow: counts.image.depth_overflow,
        visib_fract_histogram: counts.image.visib_fract_histogram,
        occlusion: job.spec().scene.occlusion.as_ref().map(|o| {
            let annotated: u64 = counts.image.visib_fract_histogram.iter().sum();
            let achieved = counts.image.in_occlusion_range as f64 / annotated.max(1) as f64;
            OcclusionReport {
                visib_fract: o.visib_fract,
                fraction: o.fraction,
                achieved,
                met: achieved >= o.fraction,
                scored: counts.occlusion_scored.0 as f64 / counts.occlusion_scored.1.max(1) as f64,
                by: (o.by == crate::pipeline::spec::occlusion::OcclusionMeasure::Keypoints)
                    .then(|| "keypoints".to_string()),
            }
        }),
        adapter,
        seconds: t0.elapsed().as_secs_f64(),
        render_seconds: counts.seconds,
        fallbacks: counts.image.fallbacks,
        peak_rss_bytes: peak_rss_bytes(),
        gpu_blocked_seconds: counts.waits.producer_blocked_seconds(),
        workers_idle_seconds: counts.waits.consumers_idle_seconds(),
        first_scene_wait_seconds: counts.scene_waits.first,
        scene_wait_seconds: counts.scene_waits.later,
    };
    write_job_json(out, job, &manifest_base, Some(&summary))?;
    if let Some(store) = opts.store {
        let rel = store_job_files::run_file(opts.worker, &selected, opts.shards.is_none());
        store_job_files::publish_run(store, &rel, opts.worker, &selected, &summary)?;
    }
    Ok(summary)
}

/// The rendering part of a run: its inputs, where it writes, and its hooks.
struct Render<'a> {
    job: &'a ValidSpec,
    inputs: &'a Inputs,
    folder: &'a OutputFolder,
    manifest_base: &'a ManifestBase,
    opts: &'a RunOptions<'a>,
    fault_after: Option<u64>,
}

/// What the rendering part of a run did.
struct RenderCounts {
    images: u64,
    scenes: u64,
    removed_objects: u64,
    scene_redraws: u64,
    drop_redraws: u64,
    unchecked_views: u64,
    occlusion_scored: (u64, u64),
    instances: u64,
    image: ImageCounts,
    seconds: f64,
    waits: QueueWaits,
    scene_waits: SceneWaits,
}

/// How long the render thread waited for the sample stage: for the run's first scene (the pipeline
/// filling: sampling it, and its drop, cannot overlap anything), and for every later one (time the GPU
/// was kept waiting by scene sampling and physics).
#[derive(Debug, Default, Clone, Copy)]
struct SceneWaits {
    first: f64,
    later: f64,
}

impl Render<'_> {
    /// Renders the pending shards: the GPU thread samples and renders, the worker pool labels and
    /// writes; the shard writer that gets a shard's last image finishes it.
    fn shards(
        &self,
        gpu: GpuRenderer,
        pending: &[u64],
        cards: &cards::Cards,
    ) -> Result<RenderCounts> {
        let (job, inputs) = (self.job, self.inputs);
        let plan = job.plan();
        let images: u64 = pending
            .iter()
            .map(|&n| plan.shard_images(n).count() as u64)
            .sum();
        let sampler = inputs.scene_sampler(job);
        let path = path_render::for_spec(job.spec());
        // The path tracer samples the map itself: the raster mode's SH and prefiltered map go unused.
        let raster_lighting = path.is_none();
        let mut gpu = inputs.gpu_scene(gpu, path)?;
        let stage = RenderStage {
            camera: job.camera(),
            depth_scale: job.spec().output.depth_scale,
            targets: &inputs.targets,
            distractors: &inputs.distractors,
        };
        let write = WriteStage::new(
            LabelStage::new(job.spec(), *job.camera(), cards),
            self.folder,
            plan,
            self.manifest_base,
            self.opts.on_shard,
        )
        .with_store(self.opts.store);
        let progress = Progress::new(images, self.opts.progress);
        let waits = QueueWaits::default();
        let (mut scenes, mut instances, mut removed_objects) = (0u64, 0u64, 0u64);
        let (mut scene_redraws, mut unchecked_views, mut drop_redraws) = (0u64, 0u64, 0u64);
        let mut occlusion_scored = (0u64, 0u64);
        let mut scene_waits = SceneWaits::default();
        let start = std::time::Instant::now();
        let workers = rayon::current_num_threads().max(1);
        // The sample stage runs ahead on its own thread, sampling `lookahead` scenes at once; at
        // most that many (and at least two) more wait in the channel.
        let lookahead = sample_stage::lookahead();
        let (scenes_tx, scenes_rx) =
            std::sync::mpsc::sync_channel::<(u64, SceneSample)>(lookahead.max(2));
        let sampler = &sampler;
        let maps = &inputs.environment_maps;
        let result = std::thread::scope(|threads| {
            threads.spawn(move || {
                sample_scenes(
                    sampler,
                    maps,
                    raster_lighting,
                    pending,
                    plan,
                    scenes_tx,
                    lookahead,
                )
            });
            let result = produce_consume_timed(
                workers,
                2,
                &waits,
                |send| {
                    // Owned here, so the sample stage sees the channel close when this stage returns.
                    let scenes_rx = scenes_rx;
                    let mut shard = None;
                    loop {
                        let t0 = std::time::Instant::now();
                        let Ok((n, s)) = scenes_rx.recv() else { break };
                        let waited = t0.elapsed().as_secs_f64();
                        if scenes == 0 {
                            scene_waits.first = waited;
                        } else {
                            scene_waits.later += waited;
                        }
                        if shard != Some(n) {
                            write.begin(n)?;
                            shard = Some(n);
                        }
                        scenes += 1;
                        removed_objects += s.scene.removed as u64;
                        scene_redraws += s.scene.redraws as u64;
                        drop_redraws += s.scene.drop_redraws as u64;
                        unchecked_views += s.scene.unchecked_views as u64;
                        occlusion_scored.0 += s.scene.occlusion_scored.0 as u64;
                        occlusion_scored.1 += s.scene.occlusion_scored.1 as u64;
                        write.note_scene(
                            n,
                            crate::dataset::shard_writer::SceneTally {
                                removed_objects: s.scene.removed as u64,
                                scene_redraws: s.scene.redraws as u64,
                                drop_redraws: s.scene.drop_redraws as u64,
                            },
                        );
                        let draws = SceneDraws::new(&s, &inputs.targets);
                        gpu.begin(&s, &draws)?;
                        for v in 0..s.scene.views.len() {
                            let g = s.index * plan.views_per_scene + v as u64;
                            if !plan.shard_images(n).contains(&g) {
                                continue;
                            }
                            if self.cancelled() {
                                return Err(PipelineError::Cancelled);
                            }
                            let im_id = (g - n * plan.shard_size) as u32;
                            let view = stage.render_view(&mut gpu, &s, &draws, v, (n, im_id), g)?;
                            instances += view.gt.len() as u64;
                            if let Some(f) = self.opts.on_view {
                                f(&view);
                            }
                            if !send(view) {
                                return Ok(());
                            }
                        }
                    }
                    Ok(())
                },
                |view: RenderedView| {
                    write.consume(view)?;
                    progress.inc();
                    self.fault_hook(&progress);
                    Ok(())
                },
            );
            progress.finish();
            result
        });
        if let Err(e) = result {
            write.abandon_unfinished();
            return Err(e);
        }
        Ok(RenderCounts {
            images,
            scenes,
            removed_objects,
            scene_redraws,
            drop_redraws,
            unchecked_views,
            occlusion_scored,
            instances,
            image: write.counts(),
            seconds: start.elapsed().as_secs_f64(),
            waits,
            scene_waits,
        })
    }

    fn cancelled(&self) -> bool {
        self.opts
            .cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::SeqCst))
    }

    /// The resume tests' hook: abort the process once `VAPO_FAULT_AFTER_IMAGES` images are written.
    fn fault_hook(&self, progress: &Progress) {
        if let Some(k) = self.fault_after {
            if progress.done() >= k {
                eprintln!("VAPO_FAULT_AFTER_IMAGES={k}: aborting after {k} images");
                std::process::abort();
            }
        }
    }
}
