//! `bench pipeline` (issue 20): the CPU cost of one labelled image, without the GPU in the loop.
//!
//! 1. A normal run of the job renders `--record` images into `OUT/recorded`, keeping each view as read
//!    back ([`crate::pipeline::replay::record_job`]).
//! 2. A check: those views replayed with the same spec into `OUT/replay-check` give the same shard
//!    files, byte for byte (one JSON line says so; a difference is an error).
//! 3. For each `--threads` and `--images`: the views, cycled, replayed as the images of the job with that
//!    many images into `OUT/replay`, through the real label and write stages on that many threads, into
//!    real shards (chunk folders, tars, manifests, fsync), one JSON line per run: CPU ms per image per
//!    core (the process's user + system time), images/s, each stage's CPU ms per image (sha256 its own),
//!    queue waits, and the replay's peak RSS.
//!
//! With no `--spec`: `examples/lm_pbr.json` (embedded) with 5 objects per scene, the Linemod models of
//! `$VAPO_TEST_DATA` or `../shared/data` (the built-in objects when absent), BOP layout with labels.
//! `--dump DIR` writes the recorded views as `.npz` files for the Python peer (bench/peers/).

use crate::commands::error::{CommandError, IoContext, Result};
use crate::dataset::output_url::OutputUrl;
use crate::dataset::shard_writer::files_under;
use crate::dataset::store_output::StoreOutput;
use crate::geometry::Camera;
use crate::pipeline::label_stage::fill_background_depth;
use crate::pipeline::replay::{record_job, replay_job, Recording, ReplayRun};
use crate::pipeline::spec::JobSpec;
use crate::pipeline::ValidSpec;
use crate::util::npz::{write_npz, Array};
use crate::util::stage_clock::Stage;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// The example the benchmark replays by default.
const LM_PBR: &str = include_str!("../../examples/lm_pbr.json");

/// The arguments of `bench pipeline`.
#[derive(clap::Args, Debug)]
pub struct PipelineArgs {
    /// The job spec (default: examples/lm_pbr.json with objects_per_scene [5, 5]).
    #[arg(long)]
    spec: Option<PathBuf>,
    /// Images rendered (on the GPU) and recorded.
    #[arg(long, default_value_t = 20)]
    record: u64,
    /// Images replayed per run (a list: one run each).
    #[arg(long, value_delimiter = ',', default_value = "200")]
    images: Vec<u64>,
    /// Worker threads per run (a list: one run each; default: the machine's cores).
    #[arg(long, value_delimiter = ',')]
    threads: Vec<usize>,
    /// Working folder (default: a temporary folder, removed at the end).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Keep each replayed shard (default: removed once its manifest is written, to bound the disk).
    #[arg(long)]
    keep: bool,
    /// Write the recorded views as npz files here (the Python peer's input).
    #[arg(long)]
    dump: Option<PathBuf>,
    /// Upload every replayed shard to this object-store prefix (`s3://bucket/prefix`), each run under
    /// `images-{N}-threads-{T}/`, as `render --out s3://...` does.
    #[arg(long)]
    upload: Option<String>,
}

/// The default spec: the example with 5 objects per scene, Linemod models or built-in objects.
fn default_spec(record: u64) -> Result<(Value, PathBuf)> {
    let mut spec: Value = serde_json::from_str(LM_PBR).expect("the example is JSON");
    let data = std::env::var_os("VAPO_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/data"));
    let models = data.join("lm").join("models");
    spec["objects"] = if models.is_dir() {
        let models = models.canonicalize().at("reading", &models)?;
        json!([{"models": models, "ids": [1, 5, 6, 8, 9]}])
    } else {
        eprintln!(
            "note: no Linemod models at {} (set VAPO_TEST_DATA): using the built-in objects",
            models.display()
        );
        json!(["mug", "can", "brick", "rock", "spool"]
            .iter()
            .map(|b| json!({"builtin": b}))
            .collect::<Vec<_>>())
    };
    spec["counts"]["objects_per_scene"] = json!([5, 5]);
    spec["counts"]["images"] = json!(record);
    Ok((spec, std::env::current_dir().at("reading", Path::new("."))?))
}

/// The spec as JSON with `images` images, validated.
fn with_images(spec: &Value, images: u64, base: &Path) -> Result<ValidSpec> {
    let mut s = spec.clone();
    s["counts"]["images"] = json!(images);
    let bytes = serde_json::to_vec(&s).expect("JSON");
    Ok(ValidSpec::new(JobSpec::parse(&bytes)?, base)?)
}

/// Runs `bench pipeline`.
pub fn run(a: PipelineArgs) -> Result<()> {
    let (spec, base) = match &a.spec {
        Some(p) => {
            let bytes = std::fs::read(p).at("reading", p)?;
            let v: Value = serde_json::from_slice(&bytes)
                .map_err(|e| CommandError::argument("--spec", format!("{}: {e}", p.display())))?;
            (v, p.parent().unwrap_or(Path::new(".")).to_path_buf())
        }
        None => default_spec(a.record)?,
    };
    let tmp;
    let out = match &a.out {
        Some(o) => o.clone(),
        None => {
            tmp = tempfile_dir()?;
            tmp.clone()
        }
    };
    let recorded_dir = out.join("recorded");
    crate::util::atomic::remove_path(&recorded_dir).at("reading", &recorded_dir)?;
    let job = with_images(&spec, a.record, &base)?;
    let (summary, rec) = record_job(&job, &base, &recorded_dir)?;
    eprintln!(
        "recorded {} views on {} ({:.1} s)",
        rec.views.len(),
        rec.adapter.name,
        summary.seconds
    );
    if let Some(d) = &a.dump {
        dump_views(&rec, job.camera(), d)?;
    }
    check_replay(&job, &base, &out, &rec)?;
    let threads = if a.threads.is_empty() {
        vec![std::thread::available_parallelism().map_or(1, |n| n.get())]
    } else {
        a.threads.clone()
    };
    for &images in &a.images {
        for &t in &threads {
            let job = with_images(&spec, images, &base)?;
            let dir = out.join("replay");
            crate::util::atomic::remove_path(&dir).at("reading", &dir)?;
            crate::util::peak_memory::reset_peak_rss();
            let drop_shard = |m: &crate::dataset::manifest::Manifest| remove_shard(&dir, m);
            let on_shard: Option<&(dyn Fn(&crate::dataset::manifest::Manifest) + Sync)> =
                if a.keep { None } else { Some(&drop_shard) };
            let store = match &a.upload {
                Some(url) => Some(replay_store(url, images, t)?),
                None => None,
            };
            let on_shard = if store.is_some() { None } else { on_shard };
            let run = replay_job(&job, &base, &dir, &rec, t.max(1), on_shard, store.as_ref())?;
            println!("{}", run_json(&job, &rec, &run));
        }
    }
    if a.out.is_none() {
        let _ = std::fs::remove_dir_all(&out);
    }
    Ok(())
}

/// The store of `--upload`, at `images-{N}-threads-{T}/` under its prefix.
fn replay_store(url: &str, images: u64, threads: usize) -> Result<StoreOutput> {
    let run = format!(
        "{}/images-{images}-threads-{threads}",
        url.trim_end_matches('/')
    );
    match OutputUrl::parse(&run).map_err(|e| CommandError::argument("--upload", e))? {
        OutputUrl::Store(u) => {
            StoreOutput::connect(&u).map_err(|e| CommandError::argument("--upload", e))
        }
        OutputUrl::Local(_) => Err(CommandError::argument(
            "--upload",
            format!("{url}: expected an object-store URL (s3://bucket/prefix)"),
        )),
    }
}

/// A fresh folder under the system's temporary folder.
fn tempfile_dir() -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("vapo-bench-pipeline-{}", std::process::id()));
    std::fs::create_dir_all(&d).at("reading", &d)?;
    Ok(d)
}

/// The files of a shard, gone once its manifest is written (the bench only needs the work done).
fn remove_shard(root: &Path, m: &crate::dataset::manifest::Manifest) {
    for f in &m.files {
        let _ = std::fs::remove_file(root.join(&f.path));
    }
}

/// Every file under `dir` that makes up shards (chunk folders, tars, manifests), relative and sorted.
fn shard_files(dir: &Path) -> Result<Vec<(String, Vec<u8>)>> {
    let mut out = Vec::new();
    for sub in [crate::pipeline::SPLIT, "tars", "manifests"] {
        let d = dir.join(sub);
        if !d.is_dir() {
            continue;
        }
        for rel in files_under(&d).at("reading", &d)? {
            let p = d.join(&rel);
            out.push((format!("{sub}/{rel}"), std::fs::read(&p).at("reading", &p)?));
        }
    }
    out.sort();
    Ok(out)
}

/// Replays the recording with its own spec and compares every shard file with the recorded run's.
fn check_replay(job: &ValidSpec, base: &Path, out: &Path, rec: &Recording) -> Result<()> {
    let dir = out.join("replay-check");
    crate::util::atomic::remove_path(&dir).at("reading", &dir)?;
    replay_job(job, base, &dir, rec, 2, None, None)?;
    let (want, got) = (shard_files(&out.join("recorded"))?, shard_files(&dir)?);
    let differ: Vec<&str> = want
        .iter()
        .zip(&got)
        .filter(|(a, b)| a != b)
        .map(|(a, _)| a.0.as_str())
        .collect();
    if want.len() != got.len() || !differ.is_empty() || want.is_empty() {
        return Err(CommandError::argument(
            "bench pipeline",
            format!(
                "the replay of {} recorded views differs from the recorded run: {} vs {} files, \
                 differing: {differ:?}",
                rec.views.len(),
                want.len(),
                got.len()
            ),
        ));
    }
    let bytes: usize = want.iter().map(|f| f.1.len()).sum();
    println!(
        "{}",
        json!({"bench": "pipeline", "check": "replayed shards equal the recorded run's",
               "files": want.len(), "bytes": bytes, "equal": true})
    );
    crate::util::atomic::remove_path(&dir).at("reading", &dir)?;
    Ok(())
}

/// One replay's JSON line.
fn run_json(job: &ValidSpec, rec: &Recording, run: &ReplayRun) -> Value {
    let per_image = |nanos: u64| nanos as f64 / 1e6 / run.images.max(1) as f64;
    let round = |x: f64| (x * 1000.0).round() / 1000.0;
    let mut stages = serde_json::Map::new();
    let mut staged = 0u64;
    for &(s, n) in &run.stage_nanos {
        stages.insert(s.name().into(), json!(round(per_image(n))));
        if s != Stage::ReplayCopy {
            staged += n;
        }
    }
    let instances: usize = rec.views.iter().map(|v| v.gt.len()).sum();
    let spec = job.spec();
    json!({
        "bench": "pipeline",
        "layout": spec.output.layout.name(),
        "width": job.camera().width,
        "height": job.camera().height,
        "instances_per_image": round(instances as f64 / rec.views.len() as f64),
        "recorded_views": rec.views.len(),
        "threads": run.workers,
        "images": run.images,
        "wall_seconds": round(run.wall_seconds),
        "images_per_s": round(run.images as f64 / run.wall_seconds),
        "ms_per_image_per_core": round(run.cpu_seconds * 1000.0 / run.images.max(1) as f64),
        "stage_cpu_ms_per_image": stages,
        "stages_cpu_ms_per_image_total": round(per_image(staged)),
        "producer_blocked_seconds": round(run.waits.producer_blocked_seconds()),
        "consumers_idle_seconds": round(run.waits.consumers_idle_seconds()),
        "peak_rss_mb": run.peak_rss_bytes.map(|b| round(b as f64 / (1 << 20) as f64)),
        "adapter": rec.adapter.name,
    })
}

/// The recorded views as `view_{i:04d}.npz` (rgb, depth with the background filled, ids, full masks,
/// silhouette counts and boxes (`[px_count, x, y, w, h]`), poses, K, the camera's world pose).
fn dump_views(rec: &Recording, camera: &Camera, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).at("creating", dir)?;
    for (i, v) in rec.views.iter().enumerate() {
        let (w, h) = (v.frame.width as usize, v.frame.height as usize);
        let n = v.gt.len();
        let mut filled = v.clone();
        fill_background_depth(camera, &mut filled);
        let depth = filled.frame.depth;
        let ids: Vec<i32> = v.frame.ids.iter().map(|&i| i as i32).collect();
        let mut full = Vec::with_capacity(n * w * h);
        for m in &v.frame.masks[..n] {
            full.extend(m.to_bytes());
        }
        let silhouettes: Vec<i64> = v.frame.full[..n]
            .iter()
            .flat_map(|f| {
                let b = f.bbox.map(|b| b.bop()).unwrap_or([-1, -1, -1, -1]);
                [f.px_count as i64, b[0], b[1], b[2], b[3]]
            })
            .collect();
        let r: Vec<f64> = v.gt.iter().flat_map(|g| g.cam_R_m2c).collect();
        let t: Vec<f64> = v.gt.iter().flat_map(|g| g.cam_t_m2c).collect();
        let obj: Vec<i64> = v.gt.iter().map(|g| g.obj_id as i64).collect();
        let p = dir.join(format!("view_{i:04}.npz"));
        let arrays = [
            ("rgb", Array::from_u8(&[h, w, 3], &v.rgb)),
            ("depth", Array::from_f32(&[h, w], &depth)),
            ("ids", Array::from_i32(&[h, w], &ids)),
            ("mask", Array::from_u8(&[n, h, w], &full)),
            ("silhouette", Array::from_i64(&[n, 5], &silhouettes)),
            ("cam_R_m2c", Array::from_f64(&[n, 3, 3], &r)),
            ("cam_t_m2c", Array::from_f64(&[n, 3], &t)),
            ("obj_id", Array::from_i64(&[n], &obj)),
            ("cam_K", Array::from_f64(&[3, 3], &v.camera.cam_K)),
        ];
        let mut arrays = arrays.to_vec();
        if let (Some(r), Some(t)) = (v.camera.cam_R_w2c, v.camera.cam_t_w2c) {
            arrays.push(("cam_R_w2c", Array::from_f64(&[3, 3], &r)));
            arrays.push(("cam_t_w2c", Array::from_f64(&[3], &t)));
        }
        let refs: Vec<(&str, &Array)> = arrays.iter().map(|(k, a)| (*k, a)).collect();
        crate::util::atomic::write_atomic(&p, &write_npz(&refs)).at("writing", &p)?;
    }
    Ok(())
}
