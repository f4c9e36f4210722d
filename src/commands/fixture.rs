//! `fixture`: a small BOP dataset with official names (`models/`, `camera.json`,
//! `{split}/{scene:06}/scene_gt.json`, `scene_camera.json`, `mask/`, `mask_visib/`, `depth/`), poses drawn from a
//! seeded ChaCha stream and masks from the CPU rasteriser. For tests and benchmarks of `label`.

use crate::commands::error::{write_file, CommandError, IoContext, Result};
use crate::dataset::bop::{scene_json, DatasetCamera, GtInstance, ImageCamera};
use crate::dataset::depth_png::encode_depth_png;
use crate::dataset::mask_png::encode_gray_png;
use crate::geometry::so3::rotation_from_uniforms;
use crate::geometry::{Camera, Pose};
use crate::objects::model_info::{models_info_json, read_models_info, ModelInfo};
use crate::objects::prepare::list_models;
use crate::objects::source::load_mesh_file;
use crate::objects::{Builtin, Mesh};
use crate::render::cpu_raster::{rasterise, RasterInstance};
use glam::DVec3;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Depth PNGs store `round(Z / 0.1 mm)`, as BOP's PBR images do.
pub const DEPTH_SCALE: f64 = 0.1;

/// What to generate.
#[derive(Debug, Clone)]
pub struct FixtureSpec {
    /// A BOP models folder, or `None` for the built-in objects.
    pub models: Option<PathBuf>,
    pub ids: Option<Vec<u32>>,
    pub split: String,
    pub scenes: u32,
    pub images: u32,
    pub objects: u32,
    pub seed: u64,
    pub camera: Camera,
}

/// A uniform f64 in [0, 1) from a ChaCha stream.
fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// The random stream of one image: derived from (seed, scene, image) only.
fn image_rng(seed: u64, scene: u32, image: u32) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..12].copy_from_slice(&scene.to_le_bytes());
    key[12..16].copy_from_slice(&image.to_le_bytes());
    key[16..24].copy_from_slice(b"fixture\0");
    ChaCha8Rng::from_seed(key)
}

/// Writes the fixture dataset under `root`; returns the number of images written.
pub fn write_fixture(spec: &FixtureSpec, root: &Path) -> Result<usize> {
    if spec.objects == 0 || spec.images == 0 || spec.scenes == 0 {
        return Err(CommandError::invalid(
            "--scenes, --images and --objects must be at least 1",
        ));
    }
    let models_out = root.join("models");
    std::fs::create_dir_all(&models_out).at("creating", &models_out)?;
    // Meshes and model info of the objects used.
    let mut objects: BTreeMap<u32, (Mesh, ModelInfo)> = BTreeMap::new();
    match &spec.models {
        None => {
            for b in Builtin::ALL {
                if spec.ids.as_ref().is_some_and(|ids| !ids.contains(&b.id())) {
                    continue;
                }
                let mesh = b.mesh();
                let info = b.model_info(&mesh);
                let mut ply = Vec::new();
                crate::objects::ply::write_ply_binary(&mesh, &mut ply);
                write_file(&models_out.join(format!("obj_{:06}.ply", b.id())), &ply)?;
                objects.insert(b.id(), (mesh, info));
            }
        }
        Some(dir) => {
            let files = list_models(dir)?;
            let infos_path = dir.join("models_info.json");
            let infos = if infos_path.exists() {
                read_models_info(&infos_path)?
            } else {
                BTreeMap::new()
            };
            for (id, path) in &files {
                if spec.ids.as_ref().is_some_and(|ids| !ids.contains(id)) {
                    continue;
                }
                let mesh = load_mesh_file(path)?;
                let info = infos
                    .get(id)
                    .cloned()
                    .unwrap_or_else(|| ModelInfo::compute(&mesh.positions));
                std::fs::copy(path, models_out.join(format!("obj_{id:06}.ply")))
                    .at("copying", path)?;
                objects.insert(*id, (mesh, info));
            }
        }
    }
    if objects.is_empty() {
        return Err(CommandError::invalid(
            "no objects selected for the fixture (check --ids)",
        ));
    }
    let infos: BTreeMap<u32, ModelInfo> = objects.iter().map(|(k, v)| (*k, v.1.clone())).collect();
    write_file(
        &models_out.join("models_info.json"),
        models_info_json(&infos).as_bytes(),
    )?;
    let cam = spec.camera;
    let dcam = DatasetCamera {
        cx: cam.cx,
        cy: cam.cy,
        fx: cam.fx,
        fy: cam.fy,
        width: cam.width,
        height: cam.height,
        depth_scale: 1.0,
    };
    let camera_json = serde_json::to_string_pretty(&dcam)
        .map_err(|e| CommandError::invalid(format!("camera.json: {e}")))?;
    write_file(&root.join("camera.json"), camera_json.as_bytes())?;

    let ids: Vec<u32> = objects.keys().copied().collect();
    for scene in 1..=spec.scenes {
        let dir = root.join(&spec.split).join(format!("{scene:06}"));
        for sub in ["mask", "mask_visib", "depth"] {
            std::fs::create_dir_all(dir.join(sub)).at("creating", &dir.join(sub))?;
        }
        let per_image: Vec<Result<(u32, Vec<GtInstance>)>> = (0..spec.images)
            .into_par_iter()
            .map(|im| {
                let mut rng = image_rng(spec.seed, scene, im);
                let mut gts = Vec::new();
                let start = (rng.next_u64() % ids.len() as u64) as usize;
                for o in 0..spec.objects as usize {
                    let id = ids[(start + o) % ids.len()];
                    let diameter = objects[&id].1.diameter;
                    let r = rotation_from_uniforms(
                        uniform(&mut rng),
                        uniform(&mut rng),
                        uniform(&mut rng),
                    );
                    let z = 5.0 * diameter.max(60.0) * (0.9 + 0.5 * uniform(&mut rng));
                    // Keep the centre within the inner 70% of the frustum.
                    let x = (uniform(&mut rng) - 0.5) * 0.7 * z * cam.width as f64 / cam.fx;
                    let y = (uniform(&mut rng) - 0.5) * 0.7 * z * cam.height as f64 / cam.fy;
                    let c = objects[&id].1.centre();
                    let t = DVec3::new(x, y, z) - r * c;
                    let pose = Pose::new(r, t);
                    gts.push(GtInstance {
                        cam_R_m2c: pose.r_row_major(),
                        cam_t_m2c: pose.t.to_array(),
                        obj_id: id,
                    });
                }
                let inst: Vec<RasterInstance> = gts
                    .iter()
                    .map(|g| RasterInstance {
                        positions: &objects[&g.obj_id].0.positions,
                        triangles: &objects[&g.obj_id].0.triangles,
                        pose: g.pose(),
                    })
                    .collect();
                let frame = rasterise(&cam, &inst);
                let (depth, _) = encode_depth_png(cam.width, cam.height, &frame.depth, DEPTH_SCALE);
                write_file(&dir.join("depth").join(format!("{im:06}.png")), &depth)?;
                for k in 0..gts.len() {
                    let full = encode_gray_png(cam.width, cam.height, &frame.silhouettes[k]);
                    let vis = encode_gray_png(cam.width, cam.height, &frame.visible_mask(k));
                    let name = format!("{im:06}_{k:06}.png");
                    write_file(&dir.join("mask").join(&name), &full)?;
                    write_file(&dir.join("mask_visib").join(&name), &vis)?;
                }
                Ok((im, gts))
            })
            .collect();
        let mut gt_map = BTreeMap::new();
        let mut cam_map = BTreeMap::new();
        for r in per_image {
            let (im, gts) = r?;
            gt_map.insert(im, gts);
            cam_map.insert(
                im,
                ImageCamera {
                    cam_K: cam.k_row_major(),
                    depth_scale: DEPTH_SCALE,
                    cam_R_w2c: None,
                    cam_t_w2c: None,
                },
            );
        }
        write_file(&dir.join("scene_gt.json"), scene_json(&gt_map).as_bytes())?;
        write_file(
            &dir.join("scene_camera.json"),
            scene_json(&cam_map).as_bytes(),
        )?;
    }
    Ok((spec.scenes * spec.images) as usize)
}

/// The arguments of `fixture`.
#[derive(clap::Args, Debug)]
pub struct FixtureArgs {
    /// BOP models folder to draw objects from (default: the built-in objects).
    #[arg(long)]
    models: Option<PathBuf>,
    #[arg(long, value_delimiter = ',')]
    ids: Option<Vec<u32>>,
    #[arg(long, default_value = "train")]
    split: String,
    #[arg(long, default_value_t = 1)]
    scenes: u32,
    /// Images per scene.
    #[arg(long, default_value_t = 10)]
    images: u32,
    /// Objects per image.
    #[arg(long, default_value_t = 3)]
    objects: u32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long)]
    out: PathBuf,
}

/// Runs `fixture`.
pub fn run(a: FixtureArgs) -> Result<()> {
    let spec = FixtureSpec {
        models: a.models,
        ids: a.ids,
        split: a.split,
        scenes: a.scenes,
        images: a.images,
        objects: a.objects,
        seed: a.seed,
        camera: Camera::LINEMOD,
    };
    let n = write_fixture(&spec, &a.out)?;
    eprintln!("wrote {n} images to {}", a.out.display());
    Ok(())
}
