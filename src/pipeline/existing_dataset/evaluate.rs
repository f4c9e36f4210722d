//! The `eval` workflow: scores a BOP19 results file against a BOP-layout dataset (a BOP dataset or
//! one vapo-synth wrote) as bop_toolkit's `eval_bop19_pose.py` does, plus ADD(-S), and writes
//! `eval.json`, `eval.md` and two charts into the output folder. The dataset is only read.
//!
//! What it reads, and the rules it follows (docs/eval.md gives the same with every key):
//! - models from `models_eval/` when the dataset has it, else `models/`, with that folder's
//!   `models_info.json` (diameters and symmetries);
//! - the targets from `--targets`, or the dataset's `test_targets_bop19.json` for a split whose name
//!   starts with `test`, or else every instance with `visib_fract` at least 0.1 (`scene_gt_info.json`);
//! - for each target object of an image its `inst_count` best-scored estimates, their errors
//!   against every instance of the same object ([`crate::eval::pose_error`], [`crate::eval::vsd`]),
//!   with bop_toolkit's shortcuts (MSSD, ADD and ADD-S infinite when the bounding spheres do not
//!   overlap, VSD 1 when their projections do not);
//! - VSD's depth images: the scene's `depth/` (scaled by `depth_scale`) and each model drawn alone
//!   by the project's own geometry pass ([`crate::render::gpu`]), one frame per image.

use crate::dataset::bop::{
    list_scenes, read_dataset_camera, read_scene_camera, read_scene_gt, read_scene_visib_fract,
    split_folder, ImageCamera,
};
use crate::dataset::depth_png::read_depth_png;
use crate::eval::bop19::{
    scores, EstimateErrors, ImageErrors, Instance, Metric, Scores, Thresholds,
};
use crate::eval::matching::{default_inst_count, top_estimates, valid_instances};
use crate::eval::nearest::PointTree;
use crate::eval::pose_error::{add, add_s_with, mspd, mssd};
use crate::eval::results_csv::{read_results, Estimate, ResultsError};
use crate::eval::symmetry_set::{symmetry_transformations, BOP19_MAX_SYM_DISC_STEP};
use crate::eval::vsd::{distance_image, sphere_projections_overlap, vsd};
use crate::geometry::{Camera, Pose};
use crate::objects::model_info::{read_models_info, ModelInfo};
use crate::objects::prepare::list_models;
use crate::objects::source::load_mesh_file;
use crate::pipeline::existing_dataset::error::{err, DatasetError};
use crate::pipeline::existing_dataset::evaluate_keypoints::{evaluate_keypoints, KeypointReport};
use crate::render::frame::DrawInstance;
use crate::render::gpu::{AdapterReport, GeometryOptions, GpuRenderer};
use glam::DVec3;
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The `visib_fract` below which an instance is no target when the dataset has no targets file.
pub const DEFAULT_MIN_VISIB_FRACT: f64 = 0.1;

/// The `visib_fract` bands of `per_visibility` (lower bound inclusive, upper exclusive; the last
/// includes 1).
pub const VISIBILITY_BANDS: [(f64, f64); 6] = [
    (0.0, 0.1),
    (0.1, 0.3),
    (0.3, 0.5),
    (0.5, 0.7),
    (0.7, 0.9),
    (0.9, 1.0),
];

/// Options of `eval`.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub root: PathBuf,
    pub split: String,
    /// A BOP19 results file (poses).
    pub results: Option<PathBuf>,
    /// A folder of keypoint predictions ([`crate::pipeline::existing_dataset::evaluate_keypoints`]).
    pub keypoints: Option<PathBuf>,
    /// A targets file in `test_targets_bop19.json`'s format, instead of the dataset's.
    pub targets: Option<PathBuf>,
    /// The objects ADD(-S) scores with ADD-S; `None`: those with symmetries in `models_info.json`.
    pub symmetric_ids: Option<BTreeSet<u32>>,
    /// VSD's visibility tolerance δ (mm).
    pub vsd_delta_mm: f64,
}

/// One object's model as the evaluation uses it.
struct EvalModel {
    info: ModelInfo,
    points: Vec<DVec3>,
    tree: PointTree,
    symmetries: Vec<Pose>,
    symmetric: bool,
}

/// One image to evaluate: its camera, instances, test depth and the chosen estimates.
struct TargetImage {
    scene_id: u32,
    im_id: u32,
    camera: Camera,
    gt: Vec<(u32, Pose)>,
    instances: Vec<Instance>,
    depth_path: PathBuf,
    depth_scale: f64,
    /// Indices into the results of the estimates taken (best-scored first per object).
    chosen: Vec<usize>,
}

/// What `eval` found: the pose scores (with `--results`), the keypoint scores (with `--keypoints`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct EvalReport {
    pub dataset: String,
    pub split: String,
    pub pose: Option<PoseReport>,
    pub keypoints: Option<KeypointReport>,
    pub seconds: f64,
}

/// Runs the evaluation: poses, keypoints or both.
pub fn evaluate(opts: &EvalOptions) -> Result<EvalReport, DatasetError> {
    let t0 = std::time::Instant::now();
    let root = &opts.root;
    if !root.join(&opts.split).is_dir() && looks_like_webdataset(root) {
        return Err(err(
            root,
            "is a webdataset output (shard-*.tar): eval reads BOP-layout datasets; render the job \
             with \"output\": {\"format\": \"bop\"} or unpack the shards",
        ));
    }
    let pose = match &opts.results {
        Some(r) => Some(evaluate_poses(opts, r)?),
        None => None,
    };
    let keypoints = match &opts.keypoints {
        Some(d) => Some(evaluate_keypoints(root, &opts.split, d)?),
        None => None,
    };
    Ok(EvalReport {
        dataset: root.display().to_string(),
        split: opts.split.clone(),
        pose,
        keypoints,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The pose scores of a results file and what they were computed from.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PoseReport {
    pub results: String,
    pub models: String,
    pub targets_from: String,
    pub images: usize,
    pub targets: u64,
    pub estimates: usize,
    /// Estimates not taken: of objects that are no target of their image, or beyond the target's
    /// `inst_count` best scores.
    pub estimates_ignored: usize,
    pub vsd_delta_mm: f64,
    pub overall: Scores,
    pub per_object: BTreeMap<u32, Scores>,
    pub per_visibility: Vec<((f64, f64), Scores)>,
    pub adapter: Option<AdapterReport>,
    pub render_seconds: f64,
    pub seconds: f64,
}

/// The pose part of the evaluation, of the results file `results_path`.
fn evaluate_poses(opts: &EvalOptions, results_path: &Path) -> Result<PoseReport, DatasetError> {
    let t0 = std::time::Instant::now();
    let root = &opts.root;
    let split_dir = split_folder(root, &opts.split)?;
    let cam_path = root.join("camera.json");
    if !cam_path.is_file() {
        return Err(err(
            &cam_path,
            "missing: eval needs the dataset's camera.json for the image size",
        ));
    }
    let dataset_camera = read_dataset_camera(&cam_path)?;
    let models_dir = ["models_eval", "models"]
        .iter()
        .map(|d| root.join(d))
        .find(|d| d.join("models_info.json").is_file())
        .ok_or_else(|| {
            err(
                root,
                "has neither models_eval/models_info.json nor models/models_info.json",
            )
        })?;
    let infos = read_models_info(&models_dir.join("models_info.json"))?;
    let results = read_results(results_path).map_err(DatasetError::from)?;
    let results_name = results_path.display().to_string();
    for e in &results {
        if !infos.contains_key(&e.obj_id) {
            return Err(line_error(
                &results_name,
                e,
                format!(
                    "obj_id {} is not in {}",
                    e.obj_id,
                    models_dir.join("models_info.json").display()
                ),
            ));
        }
    }
    let (images, targets_from) = target_images(
        opts,
        &split_dir,
        &dataset_camera.camera(),
        &infos,
        &results,
        &results_name,
    )?;
    let used: BTreeSet<u32> = images
        .iter()
        .flat_map(|im| im.gt.iter().map(|g| g.0))
        .collect();
    let models = load_models(&models_dir, &infos, &used, opts.symmetric_ids.as_ref())?;
    let chosen: usize = images.iter().map(|i| i.chosen.len()).sum();
    let VsdRun {
        per_image: vsd_errors,
        adapter,
        seconds: render_seconds,
    } = vsd_for_images(&images, &results, &models, opts.vsd_delta_mm, &models_dir)?;
    let errors: Vec<ImageErrors> = images
        .par_iter()
        .zip(vsd_errors)
        .map(|(im, vsd)| image_errors(im, &results, &models, vsd))
        .collect();
    let th = Thresholds::bop19();
    let overall = scores(&errors, &th, &|_| true);
    let per_object = used
        .iter()
        .map(|&o| (o, scores(&errors, &th, &|i| i.obj_id == o)))
        .collect();
    let per_visibility = VISIBILITY_BANDS
        .iter()
        .map(|&(lo, hi)| {
            let last = hi >= 1.0;
            let keep = move |i: &Instance| {
                i.visib_fract >= lo && (i.visib_fract < hi || (last && i.visib_fract <= hi))
            };
            ((lo, hi), scores(&errors, &th, &keep))
        })
        .collect();
    Ok(PoseReport {
        results: results_name,
        models: models_dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        targets_from,
        images: images.len(),
        targets: overall.targets,
        estimates: results.len(),
        estimates_ignored: results.len() - chosen,
        vsd_delta_mm: opts.vsd_delta_mm,
        overall,
        per_object,
        per_visibility,
        adapter,
        render_seconds,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn looks_like_webdataset(root: &Path) -> bool {
    std::fs::read_dir(root).is_ok_and(|rd| {
        rd.flatten().any(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with("shard-") && n.ends_with(".tar")
        })
    })
}

fn line_error(path: &str, e: &Estimate, message: String) -> DatasetError {
    DatasetError::from(ResultsError::Line {
        path: path.to_string(),
        line: e.line,
        message,
    })
}

/// One entry of `test_targets_bop19.json`.
#[derive(Debug, serde::Deserialize)]
struct TargetEntry {
    scene_id: u32,
    im_id: u32,
    obj_id: u32,
    inst_count: usize,
}

/// The targets file to use, if any: `--targets`, or the dataset's `test_targets_bop19.json` for a
/// test split.
fn targets_file(opts: &EvalOptions) -> Option<PathBuf> {
    opts.targets.clone().or_else(|| {
        let p = opts.root.join("test_targets_bop19.json");
        (opts.split.starts_with("test") && p.is_file()).then_some(p)
    })
}

/// The images with targets, their instances and the estimates taken for them; checks that every
/// estimate's image is in the split. Returns also where the targets came from.
fn target_images(
    opts: &EvalOptions,
    split_dir: &Path,
    size: &Camera,
    infos: &BTreeMap<u32, ModelInfo>,
    results: &[Estimate],
    results_name: &str,
) -> Result<(Vec<TargetImage>, String), DatasetError> {
    let file = targets_file(opts);
    let mut wanted: Option<BTreeMap<(u32, u32), BTreeMap<u32, usize>>> = None;
    if let Some(p) = &file {
        let text = crate::util::bounded_file::read_regular_text(p)
            .map_err(|e| err(p, format!("cannot read: {e}")))?;
        let entries: Vec<TargetEntry> = serde_json::from_str(&text)
            .map_err(|e| err(p, format!("line {} column {}: {e} (expected a list of {{scene_id, im_id, obj_id, inst_count}})", e.line(), e.column())))?;
        let mut m: BTreeMap<(u32, u32), BTreeMap<u32, usize>> = BTreeMap::new();
        for t in entries {
            m.entry((t.scene_id, t.im_id))
                .or_default()
                .insert(t.obj_id, t.inst_count);
        }
        wanted = Some(m);
    }
    let mut by_image: BTreeMap<(u32, u32), BTreeMap<u32, Vec<usize>>> = BTreeMap::new();
    for (k, e) in results.iter().enumerate() {
        by_image
            .entry((e.scene_id, e.im_id))
            .or_default()
            .entry(e.obj_id)
            .or_default()
            .push(k);
    }
    let mut seen: BTreeSet<(u32, u32)> = BTreeSet::new();
    let mut out = Vec::new();
    for (scene_id, dir) in list_scenes(split_dir)? {
        let gt = read_scene_gt(&dir.join("scene_gt.json"))?;
        let info_path = dir.join("scene_gt_info.json");
        if !info_path.is_file() {
            return Err(err(
                &info_path,
                "missing: eval needs visib_fract for the targets (vapo-synth render-gt writes it)",
            ));
        }
        let visib = read_scene_visib_fract(&info_path)?;
        let cams = read_scene_camera(&dir.join("scene_camera.json"))?;
        for (&im_id, insts) in &gt {
            seen.insert((scene_id, im_id));
            let v = visib
                .get(&im_id)
                .filter(|v| v.len() == insts.len())
                .ok_or_else(|| {
                    err(
                        &info_path,
                        format!(
                            "image {im_id}: needs one entry per instance of scene_gt.json ({})",
                            insts.len()
                        ),
                    )
                })?;
            let pairs: Vec<(u32, f64)> = insts.iter().zip(v).map(|(g, &f)| (g.obj_id, f)).collect();
            let counts = match &wanted {
                Some(w) => match w.get(&(scene_id, im_id)) {
                    Some(c) => c.clone(),
                    None => continue,
                },
                None => default_inst_count(&pairs, DEFAULT_MIN_VISIB_FRACT),
            };
            if counts.is_empty() {
                continue;
            }
            let cam = cams.get(&im_id).ok_or_else(|| {
                err(
                    &dir.join("scene_camera.json"),
                    format!("has no entry for image {im_id}"),
                )
            })?;
            let valid = valid_instances(&pairs, &counts);
            let mut chosen = Vec::new();
            if let Some(objs) = by_image.get(&(scene_id, im_id)) {
                for (obj, &n) in &counts {
                    if let Some(ks) = objs.get(obj) {
                        let s: Vec<f64> = ks.iter().map(|&k| results[k].score).collect();
                        chosen.extend(top_estimates(&s, n).into_iter().map(|i| ks[i]));
                    }
                }
            }
            out.push(TargetImage {
                scene_id,
                im_id,
                camera: image_camera(cam, size),
                gt: insts.iter().map(|g| (g.obj_id, g.pose())).collect(),
                instances: pairs
                    .iter()
                    .zip(valid)
                    .map(|(&(obj_id, visib_fract), valid)| Instance {
                        obj_id,
                        visib_fract,
                        valid,
                        // An object without an entry is refused when its model is loaded.
                        diameter: infos.get(&obj_id).map_or(0.0, |i| i.diameter),
                    })
                    .collect(),
                depth_path: dir.join("depth").join(format!("{im_id:06}.png")),
                depth_scale: cam.depth_scale,
                chosen,
            });
        }
    }
    if let Some(e) = results
        .iter()
        .find(|e| !seen.contains(&(e.scene_id, e.im_id)))
    {
        return Err(line_error(
            results_name,
            e,
            format!(
                "scene {} image {} is not in {}",
                e.scene_id,
                e.im_id,
                split_dir.display()
            ),
        ));
    }
    let from = match file {
        Some(p) => p.display().to_string(),
        None => format!("every instance with visib_fract >= {DEFAULT_MIN_VISIB_FRACT} (no test_targets_bop19.json)"),
    };
    Ok((out, from))
}

fn image_camera(cam: &ImageCamera, size: &Camera) -> Camera {
    let k = &cam.cam_K;
    Camera {
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        width: size.width,
        height: size.height,
    }
}

/// The models of the objects `used`, with their points, k-d trees and symmetry sets.
fn load_models(
    dir: &Path,
    infos: &BTreeMap<u32, ModelInfo>,
    used: &BTreeSet<u32>,
    symmetric_ids: Option<&BTreeSet<u32>>,
) -> Result<BTreeMap<u32, (EvalModel, crate::objects::Mesh)>, DatasetError> {
    let files = list_models(dir)?;
    used.par_iter()
        .map(|&id| {
            let info = infos.get(&id).ok_or_else(|| {
                err(
                    &dir.join("models_info.json"),
                    format!("has no entry for obj_id {id}, used in scene_gt"),
                )
            })?;
            let path = files
                .get(&id)
                .ok_or_else(|| err(dir, format!("has no obj_{id:06}.ply, used in scene_gt")))?;
            let mesh = load_mesh_file(path)?;
            let sym = &info.symmetries;
            let model = EvalModel {
                info: info.clone(),
                tree: PointTree::new(&mesh.positions),
                points: mesh.positions.clone(),
                symmetries: symmetry_transformations(sym, BOP19_MAX_SYM_DISC_STEP),
                symmetric: match symmetric_ids {
                    Some(ids) => ids.contains(&id),
                    None => !(sym.discrete.is_empty() && sym.continuous.is_empty()),
                },
            };
            Ok((id, (model, mesh)))
        })
        .collect()
}

/// One estimate's VSD errors: per τ, `(instance index, error)` for each instance of its object.
type VsdLists = Vec<Vec<(usize, f64)>>;

/// The VSD errors of every image's chosen estimates, the adapter that rendered them (none when
/// nothing overlapped) and the seconds it took.
struct VsdRun {
    per_image: Vec<Vec<VsdLists>>,
    adapter: Option<AdapterReport>,
    seconds: f64,
}

/// Per image, per chosen estimate, its VSD errors against each instance of its object (one list
/// per τ), from one geometry frame of the image's instances and estimates drawn alone each.
fn vsd_for_images(
    images: &[TargetImage],
    results: &[Estimate],
    models: &BTreeMap<u32, (EvalModel, crate::objects::Mesh)>,
    delta: f64,
    models_dir: &Path,
) -> Result<VsdRun, DatasetError> {
    let taus = crate::eval::vsd::bop19_fractions();
    let t0 = std::time::Instant::now();
    let mut gpu: Option<GpuRenderer> = None;
    let mut out = Vec::with_capacity(images.len());
    for im in images {
        // Which (estimate, instance) pairs need depth, and which poses to draw.
        let mut draws: Vec<DrawInstance> = Vec::new();
        let mut gt_slot: BTreeMap<usize, usize> = BTreeMap::new();
        let mut est_slot: Vec<Option<usize>> = Vec::new();
        for &k in &im.chosen {
            let e = &results[k];
            let radius = 0.5 * models[&e.obj_id].0.info.diameter;
            let overlapping: Vec<usize> = im
                .gt
                .iter()
                .enumerate()
                .filter(|(_, g)| {
                    g.0 == e.obj_id && sphere_projections_overlap(radius, e.pose.t, g.1.t)
                })
                .map(|(i, _)| i)
                .collect();
            if overlapping.is_empty() {
                est_slot.push(None);
                continue;
            }
            est_slot.push(Some(draws.len()));
            draws.push(DrawInstance {
                mesh: e.obj_id as u64,
                pose: e.pose,
            });
            for g in overlapping {
                gt_slot.entry(g).or_insert_with(|| {
                    draws.push(DrawInstance {
                        mesh: im.gt[g].0 as u64,
                        pose: im.gt[g].1,
                    });
                    draws.len() - 1
                });
            }
        }
        let mut per_est = Vec::with_capacity(im.chosen.len());
        if draws.is_empty() {
            for &k in &im.chosen {
                per_est.push(all_ones(im, results[k].obj_id, taus.len()));
            }
            out.push(per_est);
            continue;
        }
        if !im.depth_path.is_file() {
            return Err(err(
                &im.depth_path,
                "missing: VSD needs the image's depth (a 16-bit PNG scaled by depth_scale)",
            ));
        }
        let test =
            read_depth_png(&im.depth_path, im.depth_scale).map_err(|e| err(&im.depth_path, e))?;
        if (test.width, test.height) != (im.camera.width, im.camera.height) {
            return Err(err(
                &im.depth_path,
                format!(
                    "is {}x{}, camera.json says {}x{}",
                    test.width, test.height, im.camera.width, im.camera.height
                ),
            ));
        }
        if gpu.is_none() {
            let mut g = GpuRenderer::new()?;
            for (&id, (_, mesh)) in models {
                g.upload_mesh(id as u64, &mesh.positions, &mesh.triangles)
                    .map_err(|e| err(models_dir, e))?;
            }
            gpu = Some(g);
        }
        let frame = gpu.as_mut().expect("made above").render_geometry(
            &im.camera,
            &draws,
            GeometryOptions {
                instance_depth: true,
                annotated: Some(0),
            },
        )?;
        let depths = frame.instance_depth.expect("asked for");
        let dist: Vec<Vec<f64>> = depths
            .par_iter()
            .map(|d| distance_image(d, &im.camera))
            .collect();
        let test = distance_image(&test.mm, &im.camera);
        for (&k, slot) in im.chosen.iter().zip(&est_slot) {
            let e = &results[k];
            let mut lists = all_ones(im, e.obj_id, taus.len());
            if let Some(s) = slot {
                let dia = models[&e.obj_id].0.info.diameter;
                for list in lists.iter_mut() {
                    list.clear();
                }
                for (g, inst) in im.gt.iter().enumerate() {
                    if inst.0 != e.obj_id {
                        continue;
                    }
                    let errs = match gt_slot.get(&g) {
                        Some(&gs) => vsd(&test, &dist[gs], &dist[*s], delta, &taus, Some(dia)),
                        None => vec![1.0; taus.len()],
                    };
                    for (list, v) in lists.iter_mut().zip(errs) {
                        list.push((g, v));
                    }
                }
            }
            per_est.push(lists);
        }
        out.push(per_est);
    }
    let adapter = gpu.as_ref().map(|g| g.adapter().clone());
    Ok(VsdRun {
        per_image: out,
        adapter,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// VSD 1 against every instance of `obj` (per τ): nothing of the estimate overlaps.
fn all_ones(im: &TargetImage, obj: u32, n: usize) -> VsdLists {
    let row: Vec<(usize, f64)> = im
        .gt
        .iter()
        .enumerate()
        .filter(|(_, g)| g.0 == obj)
        .map(|(i, _)| (i, 1.0))
        .collect();
    vec![row; n]
}

/// The errors of an image's chosen estimates under every metric.
fn image_errors(
    im: &TargetImage,
    results: &[Estimate],
    models: &BTreeMap<u32, (EvalModel, crate::objects::Mesh)>,
    vsd: Vec<VsdLists>,
) -> ImageErrors {
    let mspd_scale = 640.0 / im.camera.width as f64;
    let estimates = im
        .chosen
        .iter()
        .zip(vsd)
        .map(|(&k, vsd)| {
            let e = &results[k];
            let m = &models[&e.obj_id].0;
            let dia = m.info.diameter;
            let mut errors: BTreeMap<Metric, Vec<(usize, f64)>> = BTreeMap::new();
            for (t, list) in vsd.into_iter().enumerate() {
                errors.insert(Metric::Vsd(t), list);
            }
            for (g, (obj, gt)) in im.gt.iter().enumerate() {
                if *obj != e.obj_id {
                    continue;
                }
                let overlap = (e.pose.t - gt.t).length() < dia;
                let inf = f64::INFINITY;
                let adi = if overlap {
                    add_s_with(&m.tree, &e.pose, gt, &m.points) / dia
                } else {
                    inf
                };
                let ad = match () {
                    _ if m.symmetric => adi,
                    _ if overlap => add(&e.pose, gt, &m.points) / dia,
                    _ => inf,
                };
                let ms = if overlap {
                    mssd(&e.pose, gt, &m.points, &m.symmetries) / dia
                } else {
                    inf
                };
                let mp = mspd(&e.pose, gt, &im.camera, &m.points, &m.symmetries) * mspd_scale;
                for (metric, v) in [
                    (Metric::Mssd, ms),
                    (Metric::Mspd, mp),
                    (Metric::AddS, adi),
                    (Metric::AddSOrAdd, ad),
                ] {
                    errors.entry(metric).or_default().push((g, v));
                }
            }
            EstimateErrors {
                obj_id: e.obj_id,
                score: e.score,
                errors,
            }
        })
        .collect();
    ImageErrors {
        scene_id: im.scene_id,
        im_id: im.im_id,
        instances: im.instances.clone(),
        estimates,
    }
}
