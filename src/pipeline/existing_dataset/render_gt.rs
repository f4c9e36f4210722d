//! The `render-gt` workflow: renders the ground truth of an existing BOP dataset from its `scene_gt.json` and
//! `scene_camera.json` — `mask/`, `mask_visib/` and `scene_gt_info.json` per scene — and then its keypoint
//! labels (as `label` does, from the new `mask_visib`).
//!
//! With real depth images (`depth/{im:06}.png`) `mask_visib` follows bop_toolkit's `bop19` rule; without,
//! it is exclusive, from the id buffer. Existing outputs are never overwritten unless `overwrite` is set.
//! A scene is written into a hidden temporary folder and moved into place when complete. The rendered
//! scene depth can be written too, into `depth_rendered/` (16-bit PNG or float EXR).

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
use crate::pipeline::existing_dataset::error::{err, DatasetError};
use crate::pipeline::existing_dataset::label::{label_dataset, LabelOptions, LabelSummary};
use crate::pipeline::frame_gt::{frame_gt, VisibilityRule};
use crate::pipeline::overlap::produce_consume;
use crate::render::frame::DrawInstance;
use crate::render::gpu::{AdapterReport, GeometryOptions, GpuRenderer};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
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

/// The files of a scene that `render-gt` writes.
const OUTPUTS: [&str; 4] = ["mask", "mask_visib", "scene_gt_info.json", "depth_rendered"];

/// Runs `render-gt` over a split.
pub fn render_gt(opts: &RenderGtOptions) -> Result<RenderGtSummary, DatasetError> {
    let root = &opts.root;
    let split_dir = split_folder(root, &opts.split)?;
    let cam_path = root.join("camera.json");
    if !cam_path.exists() {
        return Err(err(
            &cam_path,
            "missing: render-gt needs the dataset's camera.json for the image size",
        ));
    }
    let dataset_camera = read_dataset_camera(&cam_path)?;
    let scenes = list_scenes(&split_dir)?;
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
        let gt = read_scene_gt(&dir.join("scene_gt.json"))?;
        let cams = read_scene_camera(&dir.join("scene_camera.json"))?;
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
    let models = list_models(&models_dir)?;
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
                .map_err(DatasetError::from)
        })
        .collect::<Result<_, _>>()?;
    let mut gpu = GpuRenderer::new()?;
    for (id, m) in &meshes {
        gpu.upload_mesh(*id as u64, &m.positions, &m.triangles)?;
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
        summary.labels = Some(label_dataset(l)?);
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
) -> Result<(usize, usize, usize, usize), DatasetError> {
    let tmp = make_temp_folder(dir, opts.write_depth.is_some())?;
    let cleanup = |e: DatasetError| {
        let _ = std::fs::remove_dir_all(&tmp);
        e
    };
    let writer = SceneWriter {
        tmp: &tmp,
        infos: Mutex::new(BTreeMap::new()),
        with_depth: AtomicUsize::new(0),
        overflow: AtomicUsize::new(0),
        bar,
    };
    let workers = rayon::current_num_threads().max(1);
    let scene = SceneInput {
        dir,
        gt,
        cams,
        dataset_camera,
        opts,
    };
    let mut instances = 0;
    let render_result = produce_consume(
        workers,
        2,
        |send| render_images(gpu, &scene, send, &mut instances),
        |job| encode_image(job, dir, opts).and_then(|e| writer.write(e)),
    );
    if let Err(e) = render_result {
        return Err(cleanup(e));
    }
    let with_depth = writer.with_depth.load(Ordering::Relaxed);
    let overflow = writer.overflow.load(Ordering::Relaxed);
    let infos = writer.infos.into_inner().expect("not poisoned");
    let info_path = tmp.join("scene_gt_info.json");
    std::fs::write(&info_path, scene_json(&infos)).map_err(|e| cleanup(err(&info_path, e)))?;
    move_into_place(&tmp, dir, opts.overwrite).map_err(cleanup)?;
    let _ = std::fs::remove_dir_all(&tmp);
    Ok((gt.len(), instances, with_depth, overflow))
}

/// Creates a scene's fresh temporary output folder `dir/.render-gt-tmp-<pid>/` with `mask/`,
/// `mask_visib/` and, with `depth`, `depth_rendered/`.
fn make_temp_folder(dir: &Path, depth: bool) -> Result<PathBuf, DatasetError> {
    let tmp = dir.join(format!(".render-gt-tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let mut subs = vec!["mask", "mask_visib"];
    if depth {
        subs.push("depth_rendered");
    }
    for sub in subs {
        std::fs::create_dir_all(tmp.join(sub)).map_err(|e| err(&tmp, e))?;
    }
    Ok(tmp)
}

/// One scene to render: its folder, ground truth and image cameras, and the options of the run.
struct SceneInput<'a> {
    dir: &'a Path,
    gt: &'a BTreeMap<u32, Vec<crate::dataset::bop::GtInstance>>,
    cams: &'a BTreeMap<u32, crate::dataset::bop::ImageCamera>,
    dataset_camera: &'a DatasetCamera,
    opts: &'a RenderGtOptions,
}

/// Renders the images of a scene in order and hands each to `send` (stopping when it refuses one),
/// counting the instances drawn into `instances`.
fn render_images(
    gpu: &mut GpuRenderer,
    scene: &SceneInput,
    send: &mut dyn FnMut(RenderedImage) -> bool,
    instances: &mut usize,
) -> Result<(), DatasetError> {
    let dir = scene.dir;
    for (&im_id, insts) in scene.gt {
        let cam = &scene.cams[&im_id];
        let camera = Camera::from_k(
            &cam.cam_K,
            scene.dataset_camera.width,
            scene.dataset_camera.height,
        );
        let real = read_real_depth(scene, im_id, cam.depth_scale, &camera)?;
        let draws: Vec<DrawInstance> = insts
            .iter()
            .map(|g| DrawInstance {
                mesh: g.obj_id as u64,
                pose: g.pose(),
            })
            .collect();
        *instances += draws.len();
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
}

/// The measured depth (mm) of image `im_id` from `depth/{im:06}.png` (scaled by `depth_scale`), unless
/// depth is ignored or there is no such file; its size must be the camera's.
fn read_real_depth(
    scene: &SceneInput,
    im_id: u32,
    depth_scale: f64,
    camera: &Camera,
) -> Result<Option<Vec<f32>>, DatasetError> {
    let depth_path = scene.dir.join("depth").join(format!("{im_id:06}.png"));
    if scene.opts.depth_rule == DepthRule::Ignore || !depth_path.exists() {
        return Ok(None);
    }
    let d = read_depth_png(&depth_path, depth_scale).map_err(|e| err(&depth_path, e))?;
    if (d.width, d.height) != (camera.width, camera.height) {
        return Err(err(
            &depth_path,
            format!(
                "is {}x{}, camera.json says {}x{}",
                d.width, d.height, camera.width, camera.height
            ),
        ));
    }
    Ok(Some(d.mm))
}

/// Computes an image's masks, visible masks and gt_info (bop19 rule where it has real depth and the
/// rule asks for it) and encodes them, with the rendered depth if `opts` asks for it.
fn encode_image(
    job: RenderedImage,
    dir: &Path,
    opts: &RenderGtOptions,
) -> Result<EncodedImage, DatasetError> {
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
        depth: opts
            .write_depth
            .map(|kind| encode_rendered_depth(kind, im_id, &camera, &frame.depth, depth_scale)),
    })
}

/// The rendered depth file of image `im_id` as (name, bytes, values that overflowed the 16-bit PNG).
fn encode_rendered_depth(
    kind: DepthOutput,
    im_id: u32,
    camera: &Camera,
    depth: &[f32],
    depth_scale: f64,
) -> (String, Vec<u8>, usize) {
    match kind {
        DepthOutput::Png => {
            let (bytes, over) = encode_depth_png(camera.width, camera.height, depth, depth_scale);
            (format!("{im_id:06}.png"), bytes, over)
        }
        DepthOutput::Exr => (
            format!("{im_id:06}.exr"),
            encode_depth_exr(camera.width, camera.height, depth),
            0,
        ),
    }
}

/// Writes encoded images into a scene's temporary folder and collects their gt_info and counts.
struct SceneWriter<'a> {
    tmp: &'a Path,
    infos: Mutex<BTreeMap<u32, Vec<GtInfo>>>,
    /// Images whose `mask_visib` came from the bop19 rule.
    with_depth: AtomicUsize,
    /// Rendered depth values that did not fit the 16-bit PNG.
    overflow: AtomicUsize,
    bar: &'a ProgressBar,
}

impl SceneWriter<'_> {
    /// Writes one image's masks and rendered depth, records its gt_info and advances the progress bar.
    fn write(&self, e: EncodedImage) -> Result<(), DatasetError> {
        for (kind, files) in [("mask", &e.masks), ("mask_visib", &e.masks_visib)] {
            for (gt_id, bytes) in files.iter().enumerate() {
                let p = self
                    .tmp
                    .join(kind)
                    .join(format!("{:06}_{gt_id:06}.png", e.im_id));
                std::fs::write(&p, bytes).map_err(|x| err(&p, x))?;
            }
        }
        if let Some((name, bytes, over)) = &e.depth {
            let p = self.tmp.join("depth_rendered").join(name);
            std::fs::write(&p, bytes).map_err(|x| err(&p, x))?;
            self.overflow.fetch_add(*over, Ordering::Relaxed);
        }
        if e.with_depth {
            self.with_depth.fetch_add(1, Ordering::Relaxed);
        }
        self.infos
            .lock()
            .expect("not poisoned")
            .insert(e.im_id, e.info);
        self.bar.inc(1);
        Ok(())
    }
}

/// Moves a scene's finished outputs from `tmp` into `dir` (replacing old outputs only with `overwrite`,
/// checked before anything was written).
fn move_into_place(tmp: &Path, dir: &Path, overwrite: bool) -> Result<(), DatasetError> {
    for name in OUTPUTS {
        let target = dir.join(name);
        if !tmp.join(name).exists() {
            continue;
        }
        if overwrite && target.exists() {
            let removed = if target.is_dir() {
                std::fs::remove_dir_all(&target)
            } else {
                std::fs::remove_file(&target)
            };
            removed.map_err(|e| err(&target, e))?;
        }
        std::fs::rename(tmp.join(name), &target).map_err(|e| err(&target, e))?;
    }
    Ok(())
}
