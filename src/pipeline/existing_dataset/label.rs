//! The `label` workflow: adds keypoint labels to an existing BOP dataset without touching its files.
//!
//! Reads `ROOT/models` (+ `models_info.json`), each scene's `scene_gt.json`, `scene_camera.json` and
//! `mask_visib/`, prepares missing cards into `ROOT/models_kp/`, and writes `kp/{im_id:06}.npz` and
//! `scene_kp_info.json` into every scene folder. A scene is written into a temporary folder and renamed
//! when complete, so a failing scene leaves nothing behind.

use crate::dataset::bop::{
    list_scenes, mask_path, read_dataset_camera, read_scene_camera, read_scene_gt, scene_json,
    split_folder,
};
use crate::dataset::depth_png::read_depth_png;
use crate::dataset::kp_files::{image_kp_npz, KpInfo};
use crate::dataset::mask_png::read_mask_png;
use crate::geometry::Camera;
use crate::geometry::Pose;
use crate::labels::instance::KeypointSet;
use crate::labels::instance::LabelTables;
use crate::labels::instance::{label_instance_with, VisibilitySources};
use crate::labels::LabelParams;
use crate::objects::card::{CardParams, ObjectCard};
use crate::objects::model_info::read_models_info;
use crate::objects::prepare::{list_models, prepare_one_as};
use crate::objects::source::load_mesh_file;
use crate::objects::source::sha256_hex;
use crate::objects::MeshSource;
use crate::pipeline::existing_dataset::error::{err, DatasetError};
use crate::pipeline::recon::recon_card;
use crate::raytrace::visibility::{raytraced_visibility, DEFAULT_EPS_FRACTION};
use crate::raytrace::MeshBvh;
use crate::util::atomic::write_atomic;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Where internal visibility comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InternalSource {
    /// The paper's back-face rule (Eq. visib_inner).
    #[default]
    BackFace,
    /// Exact self-occlusion by ray tracing the object's mesh (segment tolerance 1e-3 x diameter).
    Raytraced,
}

/// Where external visibility comes from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ExternalSource {
    /// The visible mask (Eq. visib_external).
    #[default]
    Mask,
    /// The scene's depth images `depth/{im:06d}.png`: keypoint Z within `tolerance_mm` of the depth.
    Depth { tolerance_mm: f64 },
}

/// Options of `label`.
#[derive(Debug, Clone)]
pub struct LabelOptions {
    pub root: PathBuf,
    pub split: String,
    pub card: CardParams,
    pub labels: LabelParams,
    pub internal: InternalSource,
    pub external: ExternalSource,
    pub keep_going: bool,
    pub progress: bool,
    /// CAD-free objects: obj_id -> reconstruction set manifest; their cards come from the set's
    /// visible parts (DESIGN section 11) instead of `models/`.
    pub recon: BTreeMap<u32, PathBuf>,
}

/// What labelling needs of one object: its card, the card's label tables, and its BVH when
/// visibility is ray-traced.
pub struct LabelObject {
    pub card: ObjectCard,
    pub tables: LabelTables,
    pub bvh: Option<MeshBvh>,
}

/// What `label` did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LabelSummary {
    pub scenes: usize,
    pub images: usize,
    pub instances: usize,
    pub fallbacks: usize,
    pub cards_prepared: usize,
    pub errors: Vec<String>,
    pub seconds: f64,
}

/// Loads the card of `obj_id` from `ROOT/models_kp`, or prepares it when missing or stale (other N/k/c,
/// or a mesh whose sha256 changed).
fn card_for(
    root: &Path,
    obj_id: u32,
    params: CardParams,
    models: &BTreeMap<u32, PathBuf>,
    infos: &BTreeMap<u32, crate::objects::ModelInfo>,
    recon: Option<&Path>,
) -> Result<(ObjectCard, bool), DatasetError> {
    let cards = root.join("models_kp");
    if let Some(set_path) = recon {
        return recon_card(&cards, obj_id, params, set_path).map_err(DatasetError::from);
    }
    let models_dir = root.join("models");
    let mesh = models.get(&obj_id).ok_or_else(|| {
        err(
            &models_dir,
            format!("has no obj_{obj_id:06}.ply, used in scene_gt"),
        )
    })?;
    let bytes = crate::util::bounded_file::read_regular(mesh).map_err(|e| err(mesh, e))?;
    let sha = sha256_hex(&bytes);
    if let Ok(card) = ObjectCard::load(&cards, obj_id) {
        if card.params == params && card.source.sha256 == sha {
            return Ok((card, false));
        }
        if let Some(r) = &card.recon {
            return Err(err(
                &ObjectCard::paths(&cards, obj_id).1,
                format!(
                    "is the stale card of a reconstruction set ({}); pass --recon {obj_id}=SET.json \
                     to rebuild it from the set",
                    r.set
                ),
            ));
        }
    }
    let source = MeshSource::Cad {
        path: mesh.clone(),
        scale: 1.0,
    };
    // The card records the mesh relative to the dataset root, so it does not depend on where the
    // dataset lies.
    let rel = mesh
        .strip_prefix(root)
        .unwrap_or(mesh)
        .display()
        .to_string();
    let (card, _) = prepare_one_as(
        obj_id,
        &source,
        Some(&rel),
        infos.get(&obj_id),
        params,
        &cards,
    )?;
    Ok((card, true))
}

/// One labelled image: id, its kp npz, its scene_kp_info entries, fallbacks.
type ImageOutput = (u32, Vec<u8>, Vec<KpInfo>, usize);

/// The labelled output of one scene, in memory until it is complete.
struct SceneOutput {
    files: Vec<(String, Vec<u8>)>,
    info: BTreeMap<u32, Vec<KpInfo>>,
    instances: usize,
    fallbacks: usize,
}

fn label_scene(
    scene_dir: &Path,
    cards: &BTreeMap<u32, LabelObject>,
    dataset_camera: Option<(u32, u32)>,
    opts: &LabelOptions,
    bar: &ProgressBar,
) -> Result<SceneOutput, DatasetError> {
    let params = &opts.labels;
    let gt_path = scene_dir.join("scene_gt.json");
    let cam_path = scene_dir.join("scene_camera.json");
    let gt = read_scene_gt(&gt_path)?;
    let cams = read_scene_camera(&cam_path)?;
    let images: Vec<(&u32, &Vec<crate::dataset::bop::GtInstance>)> = gt.iter().collect();
    let results: Vec<Result<ImageOutput, DatasetError>> = images
        .par_iter()
        .map(|(im_id, insts)| {
            let im_id = **im_id;
            let cam = cams.get(&im_id).ok_or_else(|| {
                err(
                    &cam_path,
                    format!("has no entry for image {im_id} (present in scene_gt.json)"),
                )
            })?;
            let mut labels = Vec::with_capacity(insts.len());
            let mut infos = Vec::with_capacity(insts.len());
            let mut n_card = None;
            let mut depth = None;
            for (gt_id, inst) in insts.iter().enumerate() {
                let obj = &cards[&inst.obj_id];
                let (card, tables) = (&obj.card, &obj.tables);
                if *n_card.get_or_insert(card.n()) != card.n() {
                    return Err(err(
                        scene_dir,
                        "objects in one image have cards of different N",
                    ));
                }
                let mp = mask_path(scene_dir, "mask_visib", im_id, gt_id);
                let mask = read_mask_png(&mp).map_err(|e| err(&mp, e))?;
                let (w, h) = dataset_camera.unwrap_or((mask.width, mask.height));
                if (mask.width, mask.height) != (w, h) {
                    return Err(err(
                        &mp,
                        format!("is {}x{}, the camera is {w}x{h}", mask.width, mask.height),
                    ));
                }
                let camera = Camera::from_k(&cam.cam_K, w, h);
                let set = KeypointSet::new(card, tables);
                if depth.is_none() {
                    if let ExternalSource::Depth { tolerance_mm } = opts.external {
                        let dp = scene_dir.join("depth").join(format!("{im_id:06}.png"));
                        let d = read_depth_png(&dp, cam.depth_scale).map_err(|e| err(&dp, e))?;
                        if (d.width, d.height) != (w, h) {
                            return Err(err(
                                &dp,
                                format!("is {}x{}, the camera is {w}x{h}", d.width, d.height),
                            ));
                        }
                        depth = Some((d, tolerance_mm));
                    }
                }
                let eps = DEFAULT_EPS_FRACTION * card.info.diameter;
                let raytraced = |cp: &Pose| {
                    let bvh = obj
                        .bvh
                        .as_ref()
                        .expect("BVHs are built for ray-traced visibility");
                    raytraced_visibility(bvh, &card.keypoints, cp.camera_centre_in_model(), eps)
                };
                let sources = VisibilitySources {
                    internal: (opts.internal == InternalSource::Raytraced)
                        .then_some(&raytraced as &(dyn Fn(&Pose) -> Vec<u8> + Sync)),
                    depth: depth.as_ref().map(|(d, t)| (d.mm.as_slice(), *t)),
                };
                let l = label_instance_with(
                    &set,
                    &inst.pose(),
                    &camera,
                    &mask.view(),
                    params,
                    &sources,
                );
                infos.push(KpInfo::new(gt_id, inst.obj_id, &l));
                labels.push(l);
            }
            let n = n_card.unwrap_or_else(|| cards.values().next().map_or(0, |c| c.card.n()));
            let refs: Vec<_> = labels.iter().collect();
            let gt_ids: Vec<i32> = (0..labels.len() as i32).collect();
            let npz = image_kp_npz(&refs, &gt_ids, n);
            let fallbacks = labels.iter().filter(|l| l.fallback).count();
            bar.inc(1);
            Ok((im_id, npz, infos, fallbacks))
        })
        .collect();
    let mut out = SceneOutput {
        files: Vec::new(),
        info: BTreeMap::new(),
        instances: 0,
        fallbacks: 0,
    };
    for r in results {
        let (im_id, npz, infos, fb) = r?;
        out.instances += infos.len();
        out.fallbacks += fb;
        out.files.push((format!("{im_id:06}.npz"), npz));
        out.info.insert(im_id, infos);
    }
    Ok(out)
}

/// Writes a scene's outputs: `kp/` via a temporary folder and a rename, then `scene_kp_info.json`.
fn commit_scene(scene_dir: &Path, out: &SceneOutput) -> Result<(), DatasetError> {
    let pid = std::process::id();
    let tmp = scene_dir.join(format!(".kp.tmp-{pid}"));
    let old = scene_dir.join(format!(".kp.old-{pid}"));
    let kp = scene_dir.join("kp");
    let _ = std::fs::remove_dir_all(&tmp);
    let write = || -> std::io::Result<()> {
        std::fs::create_dir_all(&tmp)?;
        for (name, bytes) in &out.files {
            std::fs::write(tmp.join(name), bytes)?;
        }
        if kp.exists() {
            std::fs::rename(&kp, &old)?;
        }
        std::fs::rename(&tmp, &kp)?;
        if old.exists() {
            std::fs::remove_dir_all(&old)?;
        }
        write_atomic(
            &scene_dir.join("scene_kp_info.json"),
            scene_json(&out.info).as_bytes(),
        )
    };
    write().map_err(|e| {
        let _ = std::fs::remove_dir_all(&tmp);
        err(scene_dir, format!("cannot write labels: {e}"))
    })
}

/// Runs `label` over a split.
pub fn label_dataset(opts: &LabelOptions) -> Result<LabelSummary, DatasetError> {
    let start = std::time::Instant::now();
    opts.card.validate()?;
    let root = &opts.root;
    let split_dir = split_folder(root, &opts.split)?;
    let models_dir = root.join("models");
    let models = list_models(&models_dir)?;
    let info_path = models_dir.join("models_info.json");
    let infos = if info_path.exists() {
        read_models_info(&info_path)?
    } else {
        BTreeMap::new()
    };
    let dataset_camera = {
        let p = root.join("camera.json");
        if p.exists() {
            let c = read_dataset_camera(&p)?;
            Some((c.width, c.height))
        } else {
            None
        }
    };
    let scenes = list_scenes(&split_dir)?;
    if scenes.is_empty() {
        return Err(err(&split_dir, "has no scene folders (000000-style names)"));
    }
    let mut summary = LabelSummary::default();

    // Objects used anywhere, and the number of images (for the progress bar).
    let mut used = BTreeSet::new();
    let mut total_images = 0u64;
    let mut scene_ok = Vec::new();
    for (id, dir) in &scenes {
        match read_scene_gt(&dir.join("scene_gt.json")) {
            Ok(gt) => {
                total_images += gt.len() as u64;
                for insts in gt.values() {
                    used.extend(insts.iter().map(|g| g.obj_id));
                }
                scene_ok.push((*id, dir.clone()));
            }
            Err(e) if opts.keep_going => summary.errors.push(e.to_string()),
            Err(e) => return Err(e.into()),
        }
    }
    if let Some(id) = opts.recon.keys().find(|id| !used.contains(id)) {
        return Err(err(
            &split_dir,
            format!("--recon {id}: object {id} appears in no scene_gt.json of this split"),
        ));
    }
    let used: Vec<u32> = used.into_iter().collect();
    let prepared: Vec<Result<(u32, ObjectCard, bool), DatasetError>> = used
        .par_iter()
        .map(|&id| {
            let recon = opts.recon.get(&id).map(PathBuf::as_path);
            card_for(root, id, opts.card, &models, &infos, recon).map(|(c, p)| (id, c, p))
        })
        .collect();
    let mut cards = BTreeMap::new();
    for r in prepared {
        let (id, card, fresh) = r?;
        summary.cards_prepared += fresh as usize;
        let tables = LabelTables::new(&card);
        let bvh = if opts.internal == InternalSource::Raytraced {
            let path = models.get(&id).ok_or_else(|| {
                err(
                    &models_dir,
                    format!("has no obj_{id:06}.ply, needed by --visibility raytraced"),
                )
            })?;
            let mesh = load_mesh_file(path)?;
            Some(MeshBvh::new(&mesh.positions, &mesh.triangles))
        } else {
            None
        };
        cards.insert(id, LabelObject { card, tables, bvh });
    }

    let bar = if opts.progress {
        ProgressBar::new(total_images)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} images  {per_sec}  eta {eta}")
            .expect("valid template"),
    );
    for (_, dir) in &scene_ok {
        let result = label_scene(dir, &cards, dataset_camera, opts, &bar)
            .and_then(|out| commit_scene(dir, &out).map(|_| out));
        match result {
            Ok(out) => {
                summary.scenes += 1;
                summary.images += out.files.len();
                summary.instances += out.instances;
                summary.fallbacks += out.fallbacks;
            }
            Err(e) if opts.keep_going => summary.errors.push(e.to_string()),
            Err(e) => {
                bar.abandon();
                return Err(e);
            }
        }
    }
    bar.finish_and_clear();
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}
