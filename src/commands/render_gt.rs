//! `render-gt`: renders the ground truth of an existing BOP dataset from its `scene_gt.json` and
//! `scene_camera.json` — `mask/`, `mask_visib/` and `scene_gt_info.json` per scene — and then its keypoint
//! labels (as `label` does, from the new `mask_visib`).
//!
//! With real depth images (`depth/{im:06}.png`) `mask_visib` follows bop_toolkit's `bop19` rule; without,
//! it is exclusive, from the id buffer. Existing outputs are never overwritten unless `overwrite` is set.
//! A scene is written into a hidden temporary folder and moved into place when complete. The rendered
//! scene depth can be written too, into `depth_rendered/` (16-bit PNG or float EXR).

use crate::commands::label::{
    label_dataset, ExternalSource, InternalSource, LabelOptions, LabelSummary,
};
use crate::dataset::bop::{
    list_scenes, read_dataset_camera, read_scene_camera, read_scene_gt, scene_json, split_folder,
    DatasetCamera,
};
use crate::dataset::depth_exr::encode_depth_exr;
use crate::dataset::depth_png::{encode_depth_png, read_depth_png};
use crate::dataset::gt_info::GtInfo;
use crate::dataset::mask_png::encode_gray_png;
use crate::geometry::Camera;
use crate::objects::prepare::list_models;
use crate::objects::source::load_mesh_file;
use crate::pipeline::frame_gt::{frame_gt, VisibilityRule};
use crate::pipeline::overlap::produce_consume;
use crate::render::frame::DrawInstance;
use crate::render::gpu::{AdapterReport, GeometryOptions, GpuRenderer};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// How `mask_visib` is decided when a scene has depth images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DepthRule {
    /// bop_toolkit's `bop19` rule with this tolerance (mm) where a depth image exists.
    Bop19 { delta_mm: f64 },
    /// Ignore depth images: exclusive masks from the id buffer.
    Ignore,
}

/// How rendered depth is written (into `depth_rendered/`, never over a dataset's own `depth/`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthOutput {
    /// 16-bit PNG of `round(Z / depth_scale)` with the image's `depth_scale`; overflow written 0, counted.
    Png,
    /// float32 EXR, Z in mm (channel `Z`).
    Exr,
}

/// Options of `render-gt`.
#[derive(Debug, Clone)]
pub struct RenderGtOptions {
    pub root: PathBuf,
    pub split: String,
    pub overwrite: bool,
    pub depth_rule: DepthRule,
    /// Also write the rendered scene depth.
    pub write_depth: Option<DepthOutput>,
    /// Keypoint labelling after the masks (`None`: masks and gt_info only).
    pub labels: Option<LabelOptions>,
    pub progress: bool,
}

/// What `render-gt` did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RenderGtSummary {
    pub scenes: usize,
    pub images: usize,
    pub instances: usize,
    /// Images whose `mask_visib` came from the bop19 rule on real depth.
    pub images_with_depth: usize,
    /// Rendered depth values that did not fit the 16-bit PNG (written 0).
    pub depth_overflow: usize,
    pub adapter: AdapterReport,
    pub render_seconds: f64,
    pub labels: Option<LabelSummary>,
}

/// A failure of `render-gt`, naming the file or scene it concerns.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct RenderGtError(pub String);

fn err(path: &Path, msg: impl std::fmt::Display) -> RenderGtError {
    RenderGtError(format!("{}: {msg}", path.display()))
}

/// The files of a scene that `render-gt` writes.
const OUTPUTS: [&str; 4] = ["mask", "mask_visib", "scene_gt_info.json", "depth_rendered"];

/// Runs `render-gt` over a split.
pub fn render_gt(opts: &RenderGtOptions) -> Result<RenderGtSummary, RenderGtError> {
    let root = &opts.root;
    let split_dir = split_folder(root, &opts.split).map_err(RenderGtError)?;
    let cam_path = root.join("camera.json");
    if !cam_path.exists() {
        return Err(err(
            &cam_path,
            "missing: render-gt needs the dataset's camera.json for the image size",
        ));
    }
    let dataset_camera =
        read_dataset_camera(&cam_path).map_err(|e| RenderGtError(e.to_string()))?;
    let scenes = list_scenes(&split_dir).map_err(|e| RenderGtError(e.to_string()))?;
    if scenes.is_empty() {
        return Err(err(&split_dir, "has no scene folders (000000-style names)"));
    }
    // Refuse before writing anything.
    if !opts.overwrite {
        for (_, dir) in &scenes {
            for name in OUTPUTS {
                let p = dir.join(name);
                if p.exists() {
                    return Err(err(
                        &p,
                        "exists; render-gt never overwrites ground truth unless --overwrite is given",
                    ));
                }
            }
        }
    }
    let mut gts = Vec::new();
    let mut used = BTreeSet::new();
    for (id, dir) in &scenes {
        let gt =
            read_scene_gt(&dir.join("scene_gt.json")).map_err(|e| RenderGtError(e.to_string()))?;
        let cams = read_scene_camera(&dir.join("scene_camera.json"))
            .map_err(|e| RenderGtError(e.to_string()))?;
        for im in gt.keys() {
            if !cams.contains_key(im) {
                return Err(err(
                    &dir.join("scene_camera.json"),
                    format!("has no entry for image {im} of scene_gt.json"),
                ));
            }
        }
        used.extend(gt.values().flatten().map(|g| g.obj_id));
        gts.push((*id, dir.clone(), gt, cams));
    }
    let models_dir = root.join("models");
    let models = list_models(&models_dir).map_err(|e| RenderGtError(e.to_string()))?;
    let meshes: Vec<_> = used
        .iter()
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&&id| {
            let path = models.get(&id).ok_or_else(|| {
                err(
                    &models_dir,
                    format!("has no obj_{id:06}.ply, used in scene_gt"),
                )
            })?;
            load_mesh_file(path)
                .map(|m| (id, m))
                .map_err(|e| RenderGtError(e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    let mut gpu = GpuRenderer::new().map_err(|e| RenderGtError(e.to_string()))?;
    for (id, m) in &meshes {
        gpu.upload_mesh(*id as u64, &m.positions, &m.triangles)
            .map_err(|e| RenderGtError(e.to_string()))?;
    }
    drop(meshes);

    let total: u64 = gts.iter().map(|g| g.2.len() as u64).sum();
    let bar = if opts.progress {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}")
            .expect("valid template"),
    );
    let t0 = std::time::Instant::now();
    let mut summary = RenderGtSummary {
        scenes: 0,
        images: 0,
        instances: 0,
        images_with_depth: 0,
        depth_overflow: 0,
        adapter: gpu.adapter().clone(),
        render_seconds: 0.0,
        labels: None,
    };
    for (_, dir, gt, cams) in &gts {
        let s = render_scene(&mut gpu, dir, gt, cams, &dataset_camera, opts, &bar)?;
        summary.scenes += 1;
        summary.images += s.0;
        summary.instances += s.1;
        summary.images_with_depth += s.2;
        summary.depth_overflow += s.3;
    }
    bar.finish_and_clear();
    summary.render_seconds = t0.elapsed().as_secs_f64();
    if let Some(l) = &opts.labels {
        summary.labels = Some(label_dataset(l).map_err(|e| RenderGtError(e.0))?);
    }
    Ok(summary)
}

/// One rendered image on its way to the encoders, with its measured depth (mm) if any.
struct RenderedImage {
    im_id: u32,
    frame: crate::render::frame::GeometryFrame,
    camera: Camera,
    real: Option<Vec<f32>>,
    depth_scale: f64,
}

/// One image's outputs, encoded.
struct EncodedImage {
    im_id: u32,
    masks: Vec<Vec<u8>>,
    masks_visib: Vec<Vec<u8>>,
    info: Vec<GtInfo>,
    with_depth: bool,
    /// Rendered depth file (name, bytes) and its overflow count.
    depth: Option<(String, Vec<u8>, usize)>,
}

/// Renders one scene into `dir/.render-gt-tmp-<pid>/` and moves the results into place. Returns
/// (images, instances, images with depth, depth overflow).
fn render_scene(
    gpu: &mut GpuRenderer,
    dir: &Path,
    gt: &BTreeMap<u32, Vec<crate::dataset::bop::GtInstance>>,
    cams: &BTreeMap<u32, crate::dataset::bop::ImageCamera>,
    dataset_camera: &DatasetCamera,
    opts: &RenderGtOptions,
    bar: &ProgressBar,
) -> Result<(usize, usize, usize, usize), RenderGtError> {
    let tmp = dir.join(format!(".render-gt-tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let mut subs = vec!["mask", "mask_visib"];
    if opts.write_depth.is_some() {
        subs.push("depth_rendered");
    }
    for sub in subs {
        std::fs::create_dir_all(tmp.join(sub)).map_err(|e| err(&tmp, e))?;
    }
    let cleanup = |e: RenderGtError| {
        let _ = std::fs::remove_dir_all(&tmp);
        e
    };
    let infos: Mutex<BTreeMap<u32, Vec<GtInfo>>> = Mutex::new(BTreeMap::new());
    let with_depth = std::sync::atomic::AtomicUsize::new(0);
    let overflow = std::sync::atomic::AtomicUsize::new(0);
    let workers = rayon::current_num_threads().max(1);
    let encode = |job: RenderedImage| -> Result<EncodedImage, RenderGtError> {
        let RenderedImage {
            im_id,
            frame,
            camera,
            real,
            depth_scale,
        } = job;
        let rule = match (&real, opts.depth_rule) {
            (Some(d), DepthRule::Bop19 { delta_mm }) => VisibilityRule::Bop19 {
                depth_mm: d,
                delta_mm,
            },
            _ => VisibilityRule::IdBuffer,
        };
        let valid = |p: usize| match &real {
            Some(d) => d[p] > 0.0,
            None => frame.depth[p] > 0.0,
        };
        let g = frame_gt(&frame, &camera, rule, &valid)
            .map_err(|e| err(dir, format!("image {im_id}: {e}")))?;
        Ok(EncodedImage {
            im_id,
            masks: g
                .masks
                .iter()
                .map(|m| encode_gray_png(camera.width, camera.height, m))
                .collect(),
            masks_visib: g
                .masks_visib
                .iter()
                .map(|m| encode_gray_png(camera.width, camera.height, m))
                .collect(),
            info: g.gt_info,
            with_depth: matches!(rule, VisibilityRule::Bop19 { .. }),
            depth: opts.write_depth.map(|kind| match kind {
                DepthOutput::Png => {
                    let (bytes, over) =
                        encode_depth_png(camera.width, camera.height, &frame.depth, depth_scale);
                    (format!("{im_id:06}.png"), bytes, over)
                }
                DepthOutput::Exr => (
                    format!("{im_id:06}.exr"),
                    encode_depth_exr(camera.width, camera.height, &frame.depth),
                    0,
                ),
            }),
        })
    };
    let write = |e: EncodedImage| -> Result<(), RenderGtError> {
        for (kind, files) in [("mask", &e.masks), ("mask_visib", &e.masks_visib)] {
            for (gt_id, bytes) in files.iter().enumerate() {
                let p = tmp
                    .join(kind)
                    .join(format!("{:06}_{gt_id:06}.png", e.im_id));
                std::fs::write(&p, bytes).map_err(|x| err(&p, x))?;
            }
        }
        if let Some((name, bytes, over)) = &e.depth {
            let p = tmp.join("depth_rendered").join(name);
            std::fs::write(&p, bytes).map_err(|x| err(&p, x))?;
            overflow.fetch_add(*over, std::sync::atomic::Ordering::Relaxed);
        }
        if e.with_depth {
            with_depth.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        infos.lock().expect("not poisoned").insert(e.im_id, e.info);
        bar.inc(1);
        Ok(())
    };
    let mut instances = 0;
    let render_result = produce_consume(
        workers,
        2,
        |send| {
            (|| {
                for (&im_id, insts) in gt {
                    let cam = &cams[&im_id];
                    let camera =
                        Camera::from_k(&cam.cam_K, dataset_camera.width, dataset_camera.height);
                    let depth_path = dir.join("depth").join(format!("{im_id:06}.png"));
                    let real = if opts.depth_rule != DepthRule::Ignore && depth_path.exists() {
                        let d = read_depth_png(&depth_path, cam.depth_scale)
                            .map_err(|e| err(&depth_path, e))?;
                        if (d.width, d.height) != (camera.width, camera.height) {
                            return Err(err(
                                &depth_path,
                                format!(
                                    "is {}x{}, camera.json says {}x{}",
                                    d.width, d.height, camera.width, camera.height
                                ),
                            ));
                        }
                        Some(d.mm)
                    } else {
                        None
                    };
                    let draws: Vec<DrawInstance> = insts
                        .iter()
                        .map(|g| DrawInstance {
                            mesh: g.obj_id as u64,
                            pose: g.pose(),
                        })
                        .collect();
                    instances += draws.len();
                    let frame = gpu
                        .render_geometry(
                            &camera,
                            &draws,
                            GeometryOptions {
                                instance_depth: real.is_some(),
                                ..Default::default()
                            },
                        )
                        .map_err(|e| err(dir, format!("image {im_id}: {e}")))?;
                    let job = RenderedImage {
                        im_id,
                        frame,
                        camera,
                        real,
                        depth_scale: cam.depth_scale,
                    };
                    if !send(job) {
                        break;
                    }
                }
                Ok(())
            })()
        },
        |job| encode(job).and_then(write),
    );
    if let Err(e) = render_result {
        return Err(cleanup(e));
    }
    let infos = infos.into_inner().expect("not poisoned");
    let info_path = tmp.join("scene_gt_info.json");
    std::fs::write(&info_path, scene_json(&infos)).map_err(|e| cleanup(err(&info_path, e)))?;
    // Move into place (replacing old outputs only with --overwrite, checked before anything was written).
    for name in OUTPUTS {
        let target = dir.join(name);
        if !tmp.join(name).exists() {
            continue;
        }
        if opts.overwrite && target.exists() {
            let removed = if target.is_dir() {
                std::fs::remove_dir_all(&target)
            } else {
                std::fs::remove_file(&target)
            };
            removed.map_err(|e| cleanup(err(&target, e)))?;
        }
        std::fs::rename(tmp.join(name), &target).map_err(|e| cleanup(err(&target, e)))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok((
        gt.len(),
        instances,
        with_depth.load(std::sync::atomic::Ordering::Relaxed),
        overflow.load(std::sync::atomic::Ordering::Relaxed),
    ))
}

/// `--write-depth` on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum DepthArg {
    Png,
    Exr,
}

/// The arguments of `render-gt`.
#[derive(clap::Args, Debug)]
pub struct RenderGtArgs {
    /// Dataset root (with models/, camera.json and the split folder).
    #[arg(long)]
    dataset: PathBuf,
    /// Split folder, e.g. test.
    #[arg(long)]
    split: String,
    /// Replace existing mask/, mask_visib/ and scene_gt_info.json.
    #[arg(long)]
    overwrite: bool,
    /// With depth images: bop_toolkit's bop19 tolerance (mm).
    #[arg(long, default_value_t = 15.0)]
    delta: f64,
    /// Ignore depth images (exclusive masks from the id buffer).
    #[arg(long)]
    ignore_depth: bool,
    /// Also write the rendered scene depth into depth_rendered/ (png: 16-bit, the image's depth_scale;
    /// exr: float32 mm).
    #[arg(long, value_enum)]
    write_depth: Option<DepthArg>,
    /// Masks and scene_gt_info only, no keypoint labels.
    #[arg(long)]
    no_labels: bool,
    #[command(flatten)]
    kp: crate::commands::args::KeypointArgs,
}

/// Runs `render-gt` and prints its summary.
pub fn run(a: RenderGtArgs) -> crate::commands::error::Result<()> {
    if !(a.delta.is_finite() && a.delta >= 0.0) {
        return Err(crate::commands::error::CommandError::argument(
            "--delta",
            format!("must be a non-negative number of mm, got {}", a.delta),
        ));
    }
    let labels = (!a.no_labels).then(|| LabelOptions {
        root: a.dataset.clone(),
        split: a.split.clone(),
        card: a.kp.params(),
        labels: crate::labels::LabelParams::default(),
        internal: InternalSource::BackFace,
        external: ExternalSource::Mask,
        keep_going: false,
        progress: true,
        recon: Default::default(),
    });
    let opts = RenderGtOptions {
        root: a.dataset,
        split: a.split,
        overwrite: a.overwrite,
        depth_rule: if a.ignore_depth {
            DepthRule::Ignore
        } else {
            DepthRule::Bop19 { delta_mm: a.delta }
        },
        write_depth: a.write_depth.map(|d| match d {
            DepthArg::Png => DepthOutput::Png,
            DepthArg::Exr => DepthOutput::Exr,
        }),
        labels,
        progress: true,
    };
    let s = render_gt(&opts)?;
    if s.depth_overflow > 0 {
        eprintln!(
            "warning: {} rendered depth values did not fit the 16-bit PNG and were written 0",
            s.depth_overflow
        );
    }
    eprintln!(
        "rendered {} images, {} instances in {} scenes ({} with depth, bop19 rule) in {:.2} s ({:.1} frames/s) on {}",
        s.images,
        s.instances,
        s.scenes,
        s.images_with_depth,
        s.render_seconds,
        s.images as f64 / s.render_seconds.max(1e-9),
        s.adapter
    );
    if let Some(l) = s.labels {
        eprintln!(
            "labelled {} images, {} instances ({} fallbacks, {} cards prepared) in {:.2} s",
            l.images, l.instances, l.fallbacks, l.cards_prepared, l.seconds
        );
    }
    Ok(())
}
