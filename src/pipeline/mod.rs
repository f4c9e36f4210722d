//! `render JOB.json --out DIR`: a synthetic BOP dataset (DESIGN section 8) — `models/`, `models_kp/`,
//! `camera.json`, and `train_pbr/{chunk:06d}/` with `rgb/`, `depth/`, `mask/`, `mask_visib/`, `kp/`,
//! `scene_gt.json`, `scene_camera.json`, `scene_gt_info.json`, `scene_kp_info.json` and its canonical tar
//! `tars/train_pbr_{chunk:06d}.tar` — or, with `output.layout = "webdataset"`, `shard-{n:06d}.tar` and
//! `key_to_shard.json`; either way `manifests/shard-{n:06d}.json` per shard and `job.json` (the spec as
//! run, its sha256, the binary version, the adapter, the plan and the last run's summary).
//!
//! `render` runs every shard, `batch` any subset ([`crate::pipeline::plan`]); shards whose manifest verifies
//! are skipped, so rerunning either after a crash resumes it.
//!
//! Scenes are sampled from `(seed, scene index)`; each scene's views share its poses, lights and shadow
//! maps. Image g is view `g % views` of scene `g / views`, written as image `g % chunk_size` of chunk
//! `g / chunk_size`. The GPU renders on one thread while the encoders (JPEG/PNG/EXR, masks, gt_info)
//! and the keypoint labels (from each image's visible masks, with the cards prepared before rendering)
//! run on the others. A shard is written under a temporary name; the encoder that writes its last image
//! adds the scene files, writes the tar (temporary name, fsync, rename), renames the chunk into place
//! and writes the manifest last.

pub mod frame_gt;
pub mod overlap;
pub mod plan;
pub mod progress;
pub mod recon;
pub mod spec;
pub mod visibility_report;

use crate::dataset::bop::{scene_json, GtInstance, ImageCamera};
use crate::dataset::depth_exr::encode_depth_exr;
use crate::dataset::depth_png::encode_depth_png;
use crate::dataset::gt_info::GtInfo;
use crate::dataset::kp_files::{image_kp_npz, KpInfo};
use crate::dataset::manifest::{file_entry, Manifest};
use crate::dataset::mask_png::encode_gray_png;
use crate::dataset::recon_view::ReconViewEntry;
use crate::dataset::rle::{encode_rle, Rle};
use crate::dataset::shards::{chunk_dir, key_to_shard_json, manifest_path, sample_key, Layout};
use crate::geometry::Pose;
use crate::labels::instance::{label_instance_with, KeypointSet, LabelTables, VisibilitySources};
use crate::labels::MaskView;
use crate::objects::bundle::{stored_mesh, stored_models_info, stored_recon_set};
use crate::objects::card::{CardSource, ObjectCard};
use crate::objects::model_info::exact_diameter;
use crate::objects::model_info::{models_info_json, read_models_info, ModelInfo};
use crate::objects::prepare::list_models;
use crate::objects::prepare::prepare_one_as;
use crate::objects::prepare::write_card;
use crate::objects::recon_keypoints::merge_meshes;
use crate::objects::recon_set::load_recon_set;
use crate::objects::source::sha256_hex;
use crate::objects::{Builtin, Mesh};
use crate::objects::{MeshSource, ObjectSource};
use crate::pipeline::frame_gt::{frame_gt, VisibilityRule};
use crate::pipeline::overlap::produce_consume;
use crate::pipeline::plan::Plan;
use crate::pipeline::progress::Progress;
use crate::pipeline::recon::ReconObject;
use crate::pipeline::spec::{DepthFormat, JobSpec, ObjectEntry, Placement, RgbFormat};
use crate::render::frame::{DrawInstance, GeometryFrame};
use crate::render::gpu::appearance_pass::plane_mesh;
use crate::render::gpu::{
    AdapterReport, AppearanceDraw, GeometryOptions, GpuRenderer, SceneLighting,
};
use crate::render::hdr_image::read_hdr;
use crate::render::lighting::Material;
use crate::render::procedural_texture::{procedural_texture, Rgba8};
use crate::scene::placement::PlacementGeometry;
use crate::scene::rng::SceneRng;
use crate::scene::sample::{sample_scene, PlaneTexture, SceneParams};
use crate::util::atomic::{remove_path, write_atomic};
use crate::util::image_file::read_rgba;
use crate::util::peak_memory::peak_rss_bytes;
use crate::util::tar::write_tar;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// The split folder of rendered data.
pub const SPLIT: &str = "train_pbr";
/// Mesh keys on the GPU: targets by obj_id, distractors after this, the plane last.
const DISTRACTOR_KEY: u64 = 1 << 32;
const PLANE_KEY: u64 = u64::MAX;
const PLANE_TEXTURE_KEY: u64 = u64::MAX - 1;
const BACKGROUND_KEY_BASE: u64 = 1 << 40;
/// Meshes of reconstruction sets: `RECON_KEY_BASE + (view << 32) + obj_id` for targets, and with
/// `RECON_DISTRACTOR` added and the distractor's index for distractors.
const RECON_KEY_BASE: u64 = 1 << 48;
const RECON_DISTRACTOR: u64 = 1 << 46;

fn recon_key(obj_id: u32, view: usize) -> u64 {
    RECON_KEY_BASE + ((view as u64) << 32) + obj_id as u64
}

fn recon_distractor_key(index: usize, view: usize) -> u64 {
    RECON_KEY_BASE + RECON_DISTRACTOR + ((view as u64) << 32) + index as u64
}

/// All meshes of a set in one (object frame): the conservative stand-in for placement (stable poses on
/// its hull, interpenetration against it) and shadow maps, since every view's mesh lies inside it.
fn all_views_mesh(object: &ReconObject) -> Mesh {
    let parts: Vec<Mesh> = object.set.views.iter().map(|v| v.mesh.clone()).collect();
    merge_meshes(&parts)
}
/// Plane texture tile (mm) and half-size (mm).
const PLANE_TILE_MM: f64 = 250.0;
const PLANE_HALF_MM: f64 = 20_000.0;

/// A failure of `render`, naming the spec field or file it concerns.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct RenderJobError(pub String);

fn err(msg: impl std::fmt::Display) -> RenderJobError {
    RenderJobError(msg.to_string())
}

/// One object of a job, loaded.
pub struct JobObject {
    pub obj_id: u32,
    pub mesh: Arc<Mesh>,
    pub info: ModelInfo,
    pub texture: Option<Rgba8>,
    /// Where it came from, for messages and metadata.
    pub label: String,
    /// A CAD-free object: its reconstruction set and the texture of each view's mesh. `mesh` is then all
    /// view meshes together (for placement and shadow maps); the model written to `models/` is the
    /// combined visible parts, and each image draws the nearest view's mesh.
    pub recon: Option<ReconSource>,
}

/// The reconstruction set of a CAD-free job object.
pub struct ReconSource {
    pub object: Arc<ReconObject>,
    pub textures: Vec<Option<Rgba8>>,
    /// The set's path as the spec gives it (recorded in the card).
    pub spec_path: String,
}

/// Loads a reconstruction set for a job: visibility, combined parts and each view's texture. `label`
/// is recorded in the card; `field` names the spec field in errors.
fn load_recon_source(
    path: &Path,
    label: &str,
    at: &str,
    field: &str,
) -> Result<ReconSource, RenderJobError> {
    let bad = |e: crate::objects::ObjectError| err(format!("{at}.{field}: {e}"));
    let object = ReconObject::new(load_recon_set(path).map_err(bad)?).map_err(bad)?;
    let textures = object
        .set
        .views
        .iter()
        .enumerate()
        .map(|(i, v)| match (&v.mesh.texture, &v.mesh.uvs) {
            (Some(t), Some(_)) => read_rgba(t)
                .map(Some)
                .map_err(|e| err(format!("{at}.{field}: views[{i}]: texture: {e}"))),
            _ => Ok(None),
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(ReconSource {
        object: Arc::new(object),
        textures,
        spec_path: label.to_string(),
    })
}

/// Loads the objects of a spec list (`objects` or `distractors`), paths relative to `base`, uploaded
/// objects from `uploads` (the service's object store; `None` outside the service).
pub fn resolve_objects(
    entries: &[ObjectEntry],
    list: &str,
    base: &Path,
    uploads: Option<&Path>,
) -> Result<Vec<JobObject>, RenderJobError> {
    let mut out: Vec<JobObject> = Vec::new();
    for (i, e) in entries.iter().enumerate() {
        let at = format!("{list}[{i}]");
        // Loads one object of the entry: `field` is the spec field its errors name (after `at`),
        // `info` the model info given for a mesh (else a built-in's or computed; a reconstruction set
        // has its own), `label` where it came from, and `card_label` the name a reconstruction set's
        // card records.
        let mut add = |obj_id: u32,
                       source: ObjectSource,
                       field: &str,
                       info: Option<ModelInfo>,
                       label: String,
                       card_label: &str|
         -> Result<(), RenderJobError> {
            if out.iter().any(|o| o.obj_id == obj_id) {
                return Err(err(format!("{at}: object id {obj_id} is listed twice")));
            }
            let (mesh, info, recon) = match source {
                ObjectSource::Mesh(m) => {
                    let mesh = m.mesh().map_err(|e| err(format!("{at}{field}: {e}")))?;
                    let info = info.unwrap_or_else(|| m.model_info(&mesh));
                    (mesh, info, None)
                }
                ObjectSource::ReconSet { manifest } => {
                    let field = field.trim_start_matches('.');
                    let source = load_recon_source(&manifest, card_label, &at, field)?;
                    let info = source.object.info.clone();
                    (all_views_mesh(&source.object), info, Some(source))
                }
            };
            let texture = match (&mesh.texture, &mesh.uvs) {
                (Some(t), Some(_)) => {
                    Some(read_rgba(t).map_err(|e| err(format!("{at}: texture: {e}")))?)
                }
                _ => None,
            };
            out.push(JobObject {
                obj_id,
                mesh: Arc::new(mesh),
                info,
                texture,
                label,
                recon,
            });
            Ok(())
        };
        match e {
            ObjectEntry::Builtin { builtin } => {
                let b = Builtin::from_name(builtin)
                    .ok_or_else(|| err(format!("{at}.builtin: unknown built-in `{builtin}`")))?;
                let label = format!("builtin:{}", b.name());
                add(
                    b.id(),
                    ObjectSource::Mesh(MeshSource::Builtin(b)),
                    ".builtin",
                    None,
                    label,
                    "",
                )?;
            }
            ObjectEntry::Models { models, ids } => {
                let dir = base.join(models);
                let files = list_models(&dir).map_err(|e| err(format!("{at}.models: {e}")))?;
                let info_path = dir.join("models_info.json");
                let infos = if info_path.exists() {
                    read_models_info(&info_path).map_err(|e| err(format!("{at}.models: {e}")))?
                } else {
                    BTreeMap::new()
                };
                let wanted: Vec<u32> = match ids {
                    Some(ids) => ids.clone(),
                    None => files.keys().copied().collect(),
                };
                for (k, id) in wanted.iter().enumerate() {
                    let path = files.get(id).ok_or_else(|| {
                        err(format!(
                            "{at}.ids[{k}]: no obj_{id:06}.ply in {}",
                            dir.display()
                        ))
                    })?;
                    let source = MeshSource::Cad {
                        path: path.clone(),
                        scale: 1.0,
                    };
                    let label = path.display().to_string();
                    add(
                        *id,
                        ObjectSource::Mesh(source),
                        "",
                        infos.get(id).cloned(),
                        label,
                        "",
                    )?;
                }
            }
            ObjectEntry::Mesh {
                mesh,
                obj_id,
                scale,
            } => {
                let path = base.join(mesh);
                let label = path.display().to_string();
                let source = MeshSource::Cad {
                    path,
                    scale: *scale,
                };
                add(
                    *obj_id,
                    ObjectSource::Mesh(source),
                    ".mesh",
                    None,
                    label,
                    "",
                )?;
            }
            ObjectEntry::Recon { recon, obj_id } => {
                let manifest = base.join(recon);
                let label = manifest.display().to_string();
                add(
                    *obj_id,
                    ObjectSource::ReconSet { manifest },
                    ".recon",
                    None,
                    label,
                    &recon.display().to_string(),
                )?;
            }
            ObjectEntry::Uploaded {
                object,
                obj_id,
                scale,
            } => {
                let root = uploads.ok_or_else(|| {
                    err(format!(
                        "{at}.object: uploaded objects are only available to jobs of `serve`"
                    ))
                })?;
                let label = format!("upload:{object}");
                if let Some(manifest) = stored_recon_set(root, object) {
                    if *scale != 1.0 {
                        return Err(err(format!(
                            "{at}.scale: a reconstruction set carries its own scale; remove `scale`"
                        )));
                    }
                    add(
                        *obj_id,
                        ObjectSource::ReconSet { manifest },
                        ".object",
                        None,
                        label.clone(),
                        &label,
                    )?;
                    continue;
                }
                let path = stored_mesh(root, object)
                    .map_err(|e| err(format!("{at}.object: {}", e.message)))?;
                // The uploaded model info (symmetries, diameter) for this id, or its only entry; it is
                // in the mesh's units, so with a scale the info is computed instead.
                let given = stored_models_info(root, object)
                    .map_err(|e| err(format!("{at}.object: {e}")))?
                    .and_then(|map| match map.get(obj_id) {
                        Some(i) => Some(i.clone()),
                        None if map.len() == 1 => map.into_values().next(),
                        None => None,
                    })
                    .filter(|_| *scale == 1.0);
                let source = MeshSource::Cad {
                    path,
                    scale: *scale,
                };
                add(
                    *obj_id,
                    ObjectSource::Mesh(source),
                    ".object",
                    given,
                    label,
                    "",
                )?;
            }
        }
    }
    Ok(out)
}

/// What a `render`/`batch` run did.
#[derive(Debug, Clone, serde::Serialize)]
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
}

/// Which shards a run renders, and the service's hooks.
#[derive(Clone, Default)]
pub struct RunOptions<'a> {
    /// `None`: every shard of the plan.
    pub shards: Option<Vec<u64>>,
    pub progress: bool,
    /// Set from outside to stop at the next image (the run then fails with "cancelled").
    pub cancel: Option<Arc<AtomicBool>>,
    /// Called with the manifest of every complete shard: those found complete, then each as it completes.
    pub on_shard: Option<&'a (dyn Fn(&Manifest) + Sync)>,
    /// Called with the index of every shard that is not complete, before its files are cleared for
    /// rendering (the service drops its record, so no listing shows a file that is being replaced).
    pub on_shard_cleared: Option<&'a (dyn Fn(u64) + Sync)>,
    /// The service's store of uploaded objects (`ObjectEntry::Uploaded`).
    pub uploads: Option<PathBuf>,
}

/// One rendered view on its way to the encoders.
struct RenderedView {
    shard: u64,
    im_id: u32,
    rgb: Vec<u8>,
    frame: GeometryFrame,
    n_targets: usize,
    gt: Vec<GtInstance>,
    camera: ImageCamera,
    /// With a ground plane: the view's world-to-camera pose, to fill the plane's depth on the CPU.
    plane_view: Option<Pose>,
    /// With CAD-free targets: the reconstruction drawn for each instance of `gt`.
    recon_views: Option<Vec<ReconViewEntry>>,
}

/// The per-image JSON entries of a shard, and how many of its images are written.
#[derive(Default)]
struct ShardState {
    gt: BTreeMap<u32, Vec<GtInstance>>,
    camera: BTreeMap<u32, ImageCamera>,
    info: BTreeMap<u32, Vec<GtInfo>>,
    kp: BTreeMap<u32, Vec<KpInfo>>,
    recon_view: BTreeMap<u32, Vec<ReconViewEntry>>,
    written: u64,
}

fn scene_params(spec: &JobSpec, backgrounds: usize) -> SceneParams {
    SceneParams {
        objects_per_scene: spec.counts.objects_per_scene,
        distractors_per_scene: spec.counts.distractors_per_scene,
        views: spec.counts.views_per_scene,
        on_plane: spec.scene.placement == Placement::Plane,
        camera_distance: spec.scene.camera_distance,
        elevation_deg: spec.scene.elevation_deg,
        roll_deg: spec.scene.roll_deg,
        spread: spec.scene.spread,
        key_lights: spec.lights.key_lights,
        light_intensity: spec.lights.intensity,
        light_elevation_deg: spec.lights.elevation_deg,
        environment: spec.lights.environment,
        roughness: spec.materials.roughness,
        metallic: spec.materials.metallic,
        base_color_jitter: spec.materials.base_color_jitter,
        background_images: backgrounds,
    }
}

/// The user's background images (sorted by name), if the spec names a folder.
fn background_files(spec: &JobSpec, base: &Path) -> Result<Vec<PathBuf>, RenderJobError> {
    let Some(dir) = &spec.background.images else {
        return Ok(Vec::new());
    };
    let dir = base.join(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| err(format!("background.images: {}: {e}", dir.display())))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let l = p.to_string_lossy().to_lowercase();
            l.ends_with(".png") || l.ends_with(".jpg") || l.ends_with(".jpeg")
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(err(format!(
            "background.images: {} has no .png or .jpg images",
            dir.display()
        )));
    }
    Ok(files)
}

fn encode_rgb(
    spec: &JobSpec,
    w: u32,
    h: u32,
    rgb: &[u8],
) -> Result<(Vec<u8>, &'static str), String> {
    match spec.output.rgb {
        RgbFormat::Png => Ok((
            crate::util::png_frame::encode_png(
                w,
                h,
                png::ColorType::Rgb,
                png::BitDepth::Eight,
                rgb,
            ),
            "png",
        )),
        RgbFormat::Jpg => {
            let mut out = Vec::new();
            let enc = jpeg_encoder::Encoder::new(&mut out, spec.output.jpeg_quality);
            enc.encode(rgb, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
                .map_err(|e| format!("JPEG encoding failed: {e}"))?;
            Ok((out, "jpg"))
        }
    }
}

/// sha256 of the spec's JSON (field order is the struct's, so equal specs hash equally).
pub fn spec_sha256(spec: &JobSpec) -> String {
    sha256_hex(serde_json::to_string(spec).expect("plain data").as_bytes())
}

/// sha256 over the job's inputs as loaded: each object's mesh (canonical PLY bytes; for a set, all its
/// view meshes), its reconstruction set's identity and its texture's pixels, the environment map's
/// pixels and the background images' bytes. Manifests record it, so a resume after an input file changed
/// renders again instead of mixing old and new shards.
fn inputs_sha256(
    targets: &[JobObject],
    distractors: &[JobObject],
    environment_map: Option<&crate::render::hdr_image::EquirectMap>,
    backgrounds: &[PathBuf],
) -> Result<String, RenderJobError> {
    let mut text = String::new();
    for (list, objects) in [("objects", targets), ("distractors", distractors)] {
        for o in objects {
            let mut ply = Vec::new();
            crate::objects::ply::write_ply_binary(&o.mesh, &mut ply);
            let set = o
                .recon
                .as_ref()
                .map_or("-", |r| r.object.set.sha256.as_str());
            let texture = o
                .texture
                .as_ref()
                .map_or("-".into(), |t| sha256_hex(&t.data));
            text.push_str(&format!(
                "{list} {} {} {set} {texture}\n",
                o.obj_id,
                sha256_hex(&ply)
            ));
        }
    }
    if let Some(m) = environment_map {
        let bytes: Vec<u8> = m
            .rgb
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        text.push_str(&format!("environment {}\n", sha256_hex(&bytes)));
    }
    for b in backgrounds {
        let (_, sha) = crate::dataset::manifest::hash_file(b)
            .map_err(|e| err(format!("background.images: {}: {e}", b.display())))?;
        text.push_str(&format!("background {sha}\n"));
    }
    Ok(sha256_hex(text.as_bytes()))
}

/// `VAPO_FAULT_AFTER_IMAGES=k`: abort the process after k images are written (tests of resume).
fn fault_after_images() -> Result<Option<u64>, RenderJobError> {
    match std::env::var("VAPO_FAULT_AFTER_IMAGES") {
        Ok(v) => v.trim().parse::<u64>().map(Some).map_err(|_| {
            err(format!(
                "VAPO_FAULT_AFTER_IMAGES: '{v}' is not a non-negative integer"
            ))
        }),
        Err(_) => Ok(None),
    }
}

/// Removes the entries of `dir` whose names start with `prefix` (stale temporaries of a shard).
fn remove_prefixed(dir: &Path, prefix: &str) -> std::io::Result<()> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for e in rd.flatten() {
        if e.file_name().to_string_lossy().starts_with(prefix) {
            remove_path(&e.path())?;
        }
    }
    Ok(())
}

/// Files and temporaries of one shard in an output folder.
struct ShardFiles<'a> {
    out: &'a Path,
    layout: Layout,
}

impl ShardFiles<'_> {
    /// Where shard n's images are written while it is rendered.
    fn tmp_dir(&self, n: u64) -> PathBuf {
        let pid = std::process::id();
        match self.layout {
            Layout::Bop => self.out.join(SPLIT).join(format!(".{n:06}.tmp-{pid}")),
            Layout::Webdataset => self.out.join(format!(".shard-{n:06}.tmp-{pid}")),
        }
    }

    /// Removes everything of shard n (manifest first, so nothing of it verifies meanwhile).
    fn clear(&self, n: u64) -> std::io::Result<()> {
        remove_path(&self.out.join(manifest_path(n)))?;
        let tar = self.out.join(self.layout.tar(SPLIT, n));
        remove_path(&tar)?;
        let tar_name = tar
            .file_name()
            .expect("file")
            .to_string_lossy()
            .into_owned();
        remove_prefixed(tar.parent().expect("parent"), &format!(".{tar_name}.tmp-"))?;
        match self.layout {
            Layout::Bop => {
                remove_path(&self.out.join(chunk_dir(SPLIT, n)))?;
                remove_prefixed(&self.out.join(SPLIT), &format!(".{n:06}.tmp-"))
            }
            Layout::Webdataset => remove_prefixed(self.out, &format!(".shard-{n:06}.tmp-")),
        }
    }
}

/// The sorted relative paths ('/'-separated) of the files under `dir`.
fn files_under(dir: &Path) -> std::io::Result<Vec<String>> {
    let mut out = Vec::new();
    let mut stack = vec![(dir.to_path_buf(), String::new())];
    while let Some((d, rel)) = stack.pop() {
        for e in std::fs::read_dir(&d)? {
            let e = e?;
            let name = e.file_name().to_string_lossy().into_owned();
            let r = if rel.is_empty() {
                name
            } else {
                format!("{rel}/{name}")
            };
            if e.file_type()?.is_dir() {
                stack.push((e.path(), r));
            } else {
                out.push(r);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Writes a canonical tar of `members` to `dest` under a temporary name, fsync'd, then renamed.
fn write_tar_atomic(dest: &Path, members: &[(String, PathBuf)]) -> std::io::Result<()> {
    std::fs::create_dir_all(dest.parent().expect("parent"))?;
    let tmp = crate::util::atomic::temp_path(dest);
    let result = (|| {
        let f = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
        let refs: Vec<(String, &Path)> = members
            .iter()
            .map(|(n, p)| (n.clone(), p.as_path()))
            .collect();
        write_tar(&mut w, &refs)?;
        let f = w.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        std::fs::rename(&tmp, dest)?;
        crate::util::atomic::sync_dir(dest.parent().expect("parent"))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// What every manifest of a run shares.
struct ManifestBase {
    spec_sha256: String,
    inputs_sha256: String,
    adapter: serde_json::Value,
}

/// Turns a shard's finished temporary folder into its final files and writes its manifest (last).
fn finalize_shard(
    files: &ShardFiles,
    plan: &Plan,
    n: u64,
    state: ShardState,
    base: &ManifestBase,
) -> Result<Manifest, RenderJobError> {
    let io = |p: &Path, e: std::io::Error| err(format!("{}: {e}", p.display()));
    let out = files.out;
    let tmp = files.tmp_dir(n);
    let tar_rel = files.layout.tar(SPLIT, n);
    let mut listed: Vec<String> = Vec::new();
    match files.layout {
        Layout::Bop => {
            for (name, text) in [
                ("scene_gt.json", scene_json(&state.gt)),
                ("scene_camera.json", scene_json(&state.camera)),
                ("scene_gt_info.json", scene_json(&state.info)),
                ("scene_kp_info.json", scene_json(&state.kp)),
            ] {
                std::fs::write(tmp.join(name), text).map_err(|e| io(&tmp, e))?;
            }
            if !state.recon_view.is_empty() {
                std::fs::write(
                    tmp.join("scene_recon_view.json"),
                    scene_json(&state.recon_view),
                )
                .map_err(|e| io(&tmp, e))?;
            }
            let chunk = chunk_dir(SPLIT, n);
            let rels = files_under(&tmp).map_err(|e| io(&tmp, e))?;
            let members: Vec<(String, PathBuf)> = rels
                .iter()
                .map(|r| (format!("{chunk}/{r}"), tmp.join(r)))
                .collect();
            write_tar_atomic(&out.join(&tar_rel), &members)
                .map_err(|e| io(&out.join(&tar_rel), e))?;
            std::fs::rename(&tmp, out.join(&chunk)).map_err(|e| io(&tmp, e))?;
            let parent = out.join(&chunk);
            let parent = parent.parent().expect("chunk parent");
            crate::util::atomic::sync_dir(parent).map_err(|e| io(parent, e))?;
            listed.extend(rels.iter().map(|r| format!("{chunk}/{r}")));
        }
        Layout::Webdataset => {
            let rels = files_under(&tmp).map_err(|e| io(&tmp, e))?;
            let members: Vec<(String, PathBuf)> =
                rels.iter().map(|r| (r.clone(), tmp.join(r))).collect();
            write_tar_atomic(&out.join(&tar_rel), &members)
                .map_err(|e| io(&out.join(&tar_rel), e))?;
            std::fs::remove_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
        }
    }
    listed.push(tar_rel.clone());
    let entries = listed
        .iter()
        .map(|r| file_entry(out, r).map_err(|e| io(&out.join(r), e)))
        .collect::<Result<Vec<_>, _>>()?;
    let r = plan.shard_images(n);
    let manifest = Manifest {
        shard: n,
        layout: files.layout.name().to_string(),
        first_image: r.start,
        images: r.end - r.start,
        spec_sha256: base.spec_sha256.clone(),
        inputs_sha256: base.inputs_sha256.clone(),
        binary_version: env!("CARGO_PKG_VERSION").to_string(),
        adapter: base.adapter.clone(),
        tar: tar_rel,
        files: entries,
    };
    let mp = out.join(manifest_path(n));
    write_atomic(&mp, manifest.to_json().as_bytes()).map_err(|e| io(&mp, e))?;
    Ok(manifest)
}

/// One JSON value on one line, as a webdataset member.
fn json_bytes<T: serde::Serialize>(x: &T) -> Vec<u8> {
    let mut s = serde_json::to_string(x).expect("plain data");
    s.push('\n');
    s.into_bytes()
}

/// The shard's members of one image: (file name relative to the shard's temporary folder, bytes).
type Members = Vec<(String, Vec<u8>)>;

/// Runs a job into `out` (`render`): every shard, skipping those whose manifest verifies.
pub fn render_job(
    spec: &JobSpec,
    base: &Path,
    out: &Path,
    progress: bool,
) -> Result<RenderSummary, RenderJobError> {
    run_job(
        spec,
        base,
        out,
        &RunOptions {
            progress,
            ..RunOptions::default()
        },
    )
}

/// Runs the selected shards of a job into `out` (`batch`). `base` resolves relative paths. Shards whose
/// manifest verifies are skipped; the others are cleared and rendered again.
pub fn run_job(
    spec: &JobSpec,
    base: &Path,
    out: &Path,
    opts: &RunOptions<'_>,
) -> Result<RenderSummary, RenderJobError> {
    let t0 = std::time::Instant::now();
    spec.validate().map_err(err)?;
    let camera = spec.resolve_camera(base).map_err(err)?;
    let fault_after = fault_after_images()?;
    let layout = spec.output.layout;
    let plan = Plan::new(
        spec.counts.images,
        spec.output.chunk_size as u64,
        spec.counts.views_per_scene as u64,
    );
    let selected: Vec<u64> = match &opts.shards {
        Some(s) => {
            if let Some(&bad) = s.iter().find(|&&n| n >= plan.shards()) {
                return Err(err(format!(
                    "shard {bad} does not exist; the job has {} shards",
                    plan.shards()
                )));
            }
            s.clone()
        }
        None => (0..plan.shards()).collect(),
    };
    let spec_hash = spec_sha256(spec);
    // An output folder holds one job: refuse another spec's output.
    let job_path = out.join("job.json");
    if let Ok(bytes) = std::fs::read(&job_path) {
        let other = serde_json::from_slice::<serde_json::Value>(&bytes)
            .ok()
            .and_then(|v| v["spec_sha256"].as_str().map(str::to_string));
        if other.as_deref() != Some(spec_hash.as_str()) {
            return Err(err(format!(
                "{}: the folder holds the output of another job spec; render into a new folder \
                 (or remove it)",
                job_path.display()
            )));
        }
    } else if out.join(SPLIT).exists() || out.join("manifests").exists() {
        return Err(err(format!(
            "{}: holds rendered data but no job.json; render into a new folder (or remove it)",
            out.display()
        )));
    }
    let uploads = opts.uploads.as_deref();
    let targets = resolve_objects(&spec.objects, "objects", base, uploads)?;
    let distractors = resolve_objects(&spec.distractors, "distractors", base, uploads)?;
    let backgrounds = background_files(spec, base)?;
    let environment_map = match &spec.lights.environment_map {
        Some(p) => Some(Arc::new(
            read_hdr(&base.join(p)).map_err(|e| err(format!("lights.environment_map: {e}")))?,
        )),
        None => None,
    };

    // The adapter first: without one nothing is written.
    let mut gpu = GpuRenderer::new().map_err(err)?;
    let inputs_hash = inputs_sha256(
        &targets,
        &distractors,
        environment_map.as_deref(),
        &backgrounds,
    )?;
    let manifest_base = ManifestBase {
        spec_sha256: spec_hash.clone(),
        inputs_sha256: inputs_hash.clone(),
        adapter: serde_json::to_value(gpu.adapter()).expect("plain data"),
    };
    let adapter = gpu.adapter().clone();
    let job_json = |summary: Option<&RenderSummary>| {
        let v = serde_json::json!({
            "spec": spec,
            "spec_sha256": spec_hash,
            "inputs_sha256": inputs_hash,
            "binary_version": env!("CARGO_PKG_VERSION"),
            "adapter": adapter,
            "layout": layout,
            "plan": { "images": plan.images, "shard_size": plan.shard_size, "shards": plan.shards() },
            "last_run": summary,
        });
        serde_json::to_string_pretty(&v).expect("json") + "\n"
    };
    write_atomic(&job_path, job_json(None).as_bytes())
        .map_err(|e| err(format!("{}: {e}", job_path.display())))?;
    // models/, camera.json.
    let models_dir = out.join("models");
    let mut infos = BTreeMap::new();
    for o in &targets {
        let mut ply = Vec::new();
        let model = o.recon.as_ref().map_or(&*o.mesh, |r| &r.object.combined);
        crate::objects::ply::write_ply_binary(model, &mut ply);
        write_atomic(&models_dir.join(format!("obj_{:06}.ply", o.obj_id)), &ply)
            .map_err(|e| err(format!("{}: {e}", models_dir.display())))?;
        infos.insert(o.obj_id, o.info.clone());
    }
    write_atomic(
        &models_dir.join("models_info.json"),
        models_info_json(&infos).as_bytes(),
    )
    .map_err(|e| err(format!("{}: {e}", models_dir.display())))?;
    let cam_json = serde_json::json!({
        "cx": camera.cx, "cy": camera.cy, "fx": camera.fx, "fy": camera.fy,
        "width": camera.width, "height": camera.height, "depth_scale": spec.output.depth_scale,
    });
    write_atomic(
        &out.join("camera.json"),
        serde_json::to_string_pretty(&cam_json)
            .expect("json")
            .as_bytes(),
    )
    .map_err(|e| err(format!("{}: {e}", out.display())))?;
    if layout == Layout::Webdataset {
        let keys = (0..plan.shards()).flat_map(|n| {
            plan.shard_images(n)
                .map(move |g| (n, (g - n * plan.shard_size) as u32))
        });
        let p = out.join("key_to_shard.json");
        write_atomic(&p, key_to_shard_json(keys).as_bytes())
            .map_err(|e| err(format!("{}: {e}", p.display())))?;
    }

    // Which shards are complete already.
    let files = ShardFiles { out, layout };
    let mut pending = Vec::new();
    for &n in &selected {
        let verified = Manifest::read(&out.join(manifest_path(n)))
            .and_then(|m| m.verify(out, &spec_hash, &inputs_hash).map(|()| m));
        if let (Ok(m), Some(f)) = (&verified, opts.on_shard) {
            f(m);
        }
        if verified.is_err() {
            if let Some(f) = opts.on_shard_cleared {
                f(n);
            }
            files
                .clear(n)
                .map_err(|e| err(format!("clearing shard {n} in {}: {e}", out.display())))?;
            pending.push(n);
        }
    }
    let skipped = (selected.len() - pending.len()) as u64;
    let images: u64 = pending
        .iter()
        .map(|&n| plan.shard_images(n).count() as u64)
        .sum();

    // Object cards, before rendering: the encoders label each image from its masks in memory. They are
    // prepared from the written PLY under the name `label` would give them, so `label` on the output
    // finds them current and reproduces the same kp files.
    let cards_dir = out.join("models_kp");
    let cards: BTreeMap<u32, (ObjectCard, LabelTables)> = targets
        .par_iter()
        .map(|o| {
            let rel = format!("models/obj_{:06}.ply", o.obj_id);
            let card = match &o.recon {
                // CAD-free: keypoints from the visible parts (DESIGN section 11); the card names the
                // written model (the combined visible parts) so `label` on the output finds it current.
                Some(r) => {
                    let bytes = std::fs::read(out.join(&rel))
                        .map_err(|e| crate::objects::ObjectError::io(out.join(&rel), e));
                    bytes.and_then(|bytes| {
                        let source = CardSource {
                            file: rel.clone(),
                            sha256: sha256_hex(&bytes),
                        };
                        let card =
                            r.object
                                .card(o.obj_id, spec.card_params(), source, &r.spec_path)?;
                        let combined = &r.object.combined;
                        let computed = exact_diameter(&combined.positions);
                        write_card(&card, &cards_dir, combined.normals_computed, computed)?;
                        Ok(card)
                    })
                }
                None => {
                    let source = MeshSource::Cad {
                        path: out.join(&rel),
                        scale: 1.0,
                    };
                    prepare_one_as(
                        o.obj_id,
                        &source,
                        Some(&rel),
                        Some(&o.info),
                        spec.card_params(),
                        &cards_dir,
                    )
                    .map(|(card, _)| card)
                }
            };
            card.map(|card| {
                let tables = LabelTables::new(&card);
                (o.obj_id, (card, tables))
            })
            .map_err(|e| err(format!("objects: obj {}: {e}", o.obj_id)))
        })
        .collect::<Result<_, _>>()?;
    let label_params = spec.label_params();

    // GPU resources, once.
    let upload = |gpu: &mut GpuRenderer, key: u64, o: &JobObject| -> Result<(), RenderJobError> {
        gpu.upload_mesh(key, &o.mesh.positions, &o.mesh.triangles)
            .map_err(err)?;
        gpu.upload_mesh_attributes(
            key,
            &o.mesh.normals,
            o.mesh.colors.as_deref(),
            o.mesh.uvs.as_deref(),
            o.texture.as_ref(),
        )
        .map_err(err)
    };
    let upload_views = |gpu: &mut GpuRenderer,
                        r: &ReconSource,
                        key: &dyn Fn(usize) -> u64|
     -> Result<(), RenderJobError> {
        for (v, (view, texture)) in r.object.set.views.iter().zip(&r.textures).enumerate() {
            let m = &view.mesh;
            gpu.upload_mesh(key(v), &m.positions, &m.triangles)
                .map_err(err)?;
            gpu.upload_mesh_attributes(
                key(v),
                &m.normals,
                m.colors.as_deref(),
                m.uvs.as_deref(),
                texture.as_ref(),
            )
            .map_err(err)?;
        }
        Ok(())
    };
    for o in &targets {
        upload(&mut gpu, o.obj_id as u64, o)?;
        if let Some(r) = &o.recon {
            upload_views(&mut gpu, r, &|v| recon_key(o.obj_id, v))?;
        }
    }
    for (i, o) in distractors.iter().enumerate() {
        upload(&mut gpu, DISTRACTOR_KEY + i as u64, o)?;
        if let Some(r) = &o.recon {
            upload_views(&mut gpu, r, &|v| recon_distractor_key(i, v))?;
        }
    }
    let has_recon = targets.iter().any(|o| o.recon.is_some());
    let (pp, pt) = plane_mesh(PLANE_HALF_MM);
    gpu.upload_mesh(PLANE_KEY, &pp, &pt).map_err(err)?;
    gpu.upload_mesh_attributes(PLANE_KEY, &[glam::DVec3::Z; 4], None, None, None)
        .map_err(err)?;
    let mut background_loaded: BTreeMap<usize, ()> = BTreeMap::new();
    let target_geoms: Vec<PlacementGeometry> = targets
        .par_iter()
        .map(|o| PlacementGeometry::new(o.mesh.clone()))
        .collect();
    let distractor_geoms: Vec<PlacementGeometry> = distractors
        .par_iter()
        .map(|o| PlacementGeometry::new(o.mesh.clone()))
        .collect();
    let tg: Vec<&PlacementGeometry> = target_geoms.iter().collect();
    let dg: Vec<&PlacementGeometry> = distractor_geoms.iter().collect();
    let params = scene_params(spec, backgrounds.len());

    let views = plan.views_per_scene;
    let chunk_size = plan.shard_size;
    let progress = Progress::new(images, opts.progress);
    if layout == Layout::Bop {
        std::fs::create_dir_all(out.join(SPLIT))
            .map_err(|e| err(format!("{}: {e}", out.join(SPLIT).display())))?;
    }
    let states: Mutex<BTreeMap<u64, ShardState>> = Mutex::new(BTreeMap::new());
    let overflow = std::sync::atomic::AtomicU64::new(0);
    let fallbacks = std::sync::atomic::AtomicU64::new(0);
    let ext_depth = match spec.output.depth {
        DepthFormat::Png => "png",
        DepthFormat::Exr => "exr",
    };
    let encode_and_write = |mut v: RenderedView| -> Result<(), RenderJobError> {
        if let Some(view) = &v.plane_view {
            let plane = camera.ground_plane_depth(view, PLANE_HALF_MM);
            for ((d, &id), p) in v.frame.depth.iter_mut().zip(&v.frame.ids).zip(plane) {
                if id == 0 {
                    *d = p;
                }
            }
        }
        let dir = files.tmp_dir(v.shard);
        let (w, h) = (camera.width, camera.height);
        let (rgb, ext) = encode_rgb(spec, w, h, &v.rgb).map_err(err)?;
        let (depth, over) = match spec.output.depth {
            DepthFormat::Png => encode_depth_png(w, h, &v.frame.depth, spec.output.depth_scale),
            DepthFormat::Exr => (encode_depth_exr(w, h, &v.frame.depth), 0),
        };
        overflow.fetch_add(over as u64, std::sync::atomic::Ordering::Relaxed);
        // Targets only: the frame's first n_targets instances (distractors and the plane occlude them).
        let mut frame = v.frame;
        let scale = spec.output.depth_scale;
        let written_depth: Vec<bool> = frame
            .depth
            .iter()
            .map(|&z| {
                let q = (z as f64 / scale).round();
                match spec.output.depth {
                    DepthFormat::Png => q > 0.0 && q <= 65535.0,
                    DepthFormat::Exr => z > 0.0,
                }
            })
            .collect();
        frame.masks.truncate(v.n_targets);
        frame.full.truncate(v.n_targets);
        let g = frame_gt(&frame, &camera, VisibilityRule::IdBuffer, &|p| {
            written_depth[p]
        })
        .map_err(err)?;
        let g_masks = &g.masks_visib;
        // Keypoint labels from the visible masks (DESIGN section 5).
        let mut labels = Vec::with_capacity(v.gt.len());
        let mut kp_infos = Vec::with_capacity(v.gt.len());
        for (k, g) in v.gt.iter().enumerate() {
            let (card, tables) = &cards[&g.obj_id];
            let set = KeypointSet::new(card, tables);
            let mask = MaskView::new(w, h, &g_masks[k]).ok_or_else(|| err("mask size"))?;
            let l = label_instance_with(
                &set,
                &g.pose(),
                &camera,
                &mask,
                &label_params,
                &VisibilitySources::default(),
            );
            if l.fallback {
                fallbacks.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
            kp_infos.push(KpInfo::new(k, g.obj_id, &l));
            labels.push(l);
        }
        let refs: Vec<_> = labels.iter().collect();
        let gt_ids: Vec<i32> = (0..labels.len() as i32).collect();
        let kp_npz = image_kp_npz(&refs, &gt_ids, spec.keypoints.n);
        let im = v.im_id;
        let members: Members = match layout {
            Layout::Bop => {
                let mut m = vec![
                    (format!("rgb/{im:06}.{ext}"), rgb),
                    (format!("kp/{im:06}.npz"), kp_npz),
                    (format!("depth/{im:06}.{ext_depth}"), depth),
                ];
                for (k, (full, visib)) in g.masks.iter().zip(&g.masks_visib).enumerate() {
                    m.push((
                        format!("mask/{im:06}_{k:06}.png"),
                        encode_gray_png(w, h, full),
                    ));
                    m.push((
                        format!("mask_visib/{im:06}_{k:06}.png"),
                        encode_gray_png(w, h, visib),
                    ));
                }
                m
            }
            Layout::Webdataset => {
                let key = sample_key(v.shard, im);
                let rles = |ms: &[Vec<u8>]| {
                    let map: BTreeMap<usize, Rle> = ms
                        .iter()
                        .enumerate()
                        .map(|(k, m)| (k, encode_rle(w, h, m)))
                        .collect();
                    json_bytes(&map)
                };
                vec![
                    (format!("{key}.rgb.{ext}"), rgb),
                    (format!("{key}.depth.{ext_depth}"), depth),
                    (format!("{key}.camera.json"), json_bytes(&v.camera)),
                    (format!("{key}.gt.json"), json_bytes(&v.gt)),
                    (format!("{key}.gt_info.json"), json_bytes(&g.gt_info)),
                    (format!("{key}.kp_info.json"), json_bytes(&kp_infos)),
                    (format!("{key}.mask.json"), rles(&g.masks)),
                    (format!("{key}.mask_visib.json"), rles(&g.masks_visib)),
                    (format!("{key}.kp.npz"), kp_npz),
                ]
                .into_iter()
                .chain(
                    v.recon_views
                        .as_ref()
                        .map(|r| (format!("{key}.recon_view.json"), json_bytes(r))),
                )
                .collect()
            }
        };
        for (name, bytes) in &members {
            let p = dir.join(name);
            std::fs::write(&p, bytes).map_err(|e| err(format!("{}: {e}", p.display())))?;
        }
        let mut st = states.lock().expect("not poisoned");
        let s = st.entry(v.shard).or_default();
        s.gt.insert(im, v.gt);
        s.camera.insert(im, v.camera);
        s.info.insert(im, g.gt_info);
        s.kp.insert(im, kp_infos);
        if let Some(r) = v.recon_views {
            s.recon_view.insert(im, r);
        }
        s.written += 1;
        let complete = s.written == plan.shard_images(v.shard).count() as u64;
        let finished = if complete { st.remove(&v.shard) } else { None };
        drop(st);
        progress.inc();
        if let Some(k) = fault_after {
            if progress.done() >= k {
                eprintln!("VAPO_FAULT_AFTER_IMAGES={k}: aborting after {k} images");
                std::process::abort();
            }
        }
        if let Some(state) = finished {
            let m = finalize_shard(&files, &plan, v.shard, state, &manifest_base)?;
            if let Some(f) = opts.on_shard {
                f(&m);
            }
        }
        Ok(())
    };
    let workers = rayon::current_num_threads().max(1);
    let mut instances = 0u64;
    let mut scenes = 0u64;
    let render_start = std::time::Instant::now();
    let result = produce_consume(
        workers,
        2,
        |send| {
            (|| -> Result<(), RenderJobError> {
                for &n in &pending {
                    let d = files.tmp_dir(n);
                    let subs: &[&str] = match layout {
                        Layout::Bop => &["rgb", "depth", "mask", "mask_visib", "kp"],
                        Layout::Webdataset => &[""],
                    };
                    for sub in subs {
                        std::fs::create_dir_all(d.join(sub))
                            .map_err(|e| err(format!("{}: {e}", d.display())))?;
                    }
                    let shard_images = plan.shard_images(n);
                    for scene_index in plan.shard_scenes(n) {
                        scenes += 1;
                        let mut rng = SceneRng::new(spec.seed, scene_index);
                        let scene = sample_scene(&mut rng, &params, &tg, &dg);
                        let mut draws: Vec<AppearanceDraw> = Vec::new();
                        let mut geometry: Vec<(u64, Pose)> = Vec::new();
                        let (mut targets_here, mut distractors_here) = (Vec::new(), Vec::new());
                        for o in &scene.objects {
                            if o.distractor {
                                distractors_here.push(o);
                            } else {
                                targets_here.push(o);
                            }
                        }
                        for o in targets_here.iter().chain(&distractors_here) {
                            let key = if o.distractor {
                                DISTRACTOR_KEY + o.object as u64
                            } else {
                                targets[o.object].obj_id as u64
                            };
                            draws.push(AppearanceDraw {
                                mesh: key,
                                model_to_world: o.model_to_world,
                                material: o.material,
                                texture: None,
                                world_uv_tile: None,
                                casts_shadow: true,
                            });
                            geometry.push((key, o.model_to_world));
                        }
                        let mut background = None;
                        match scene.plane {
                            Some(tex) => {
                                let image = match tex {
                                    PlaneTexture::Procedural { seed } => {
                                        procedural_texture(seed, 256)
                                    }
                                    PlaneTexture::Image { index } => {
                                        read_rgba(&backgrounds[index]).map_err(err)?
                                    }
                                };
                                gpu.upload_texture(PLANE_TEXTURE_KEY, &image).map_err(err)?;
                                draws.push(AppearanceDraw {
                                    mesh: PLANE_KEY,
                                    model_to_world: Pose::IDENTITY,
                                    material: Material {
                                        base_color: [1.0; 3],
                                        roughness: 0.85,
                                        metallic: 0.0,
                                    },
                                    texture: Some(PLANE_TEXTURE_KEY),
                                    world_uv_tile: Some(PLANE_TILE_MM),
                                    casts_shadow: false,
                                });
                                // Not in the geometry pass: objects rest on the plane and the camera is
                                // above it, so it occludes nothing; its depth is filled in on the CPU.
                            }
                            None => {
                                // Floating: a background image (the user's, or procedural) behind all.
                                let which =
                                    (rng.next_u64() % backgrounds.len().max(1) as u64) as usize;
                                let key = BACKGROUND_KEY_BASE + which as u64;
                                if backgrounds.is_empty() {
                                    gpu.upload_texture(
                                        key,
                                        &procedural_texture(rng.next_u64(), 256),
                                    )
                                    .map_err(err)?;
                                } else if background_loaded.insert(which, ()).is_none() {
                                    gpu.upload_texture(
                                        key,
                                        &read_rgba(&backgrounds[which]).map_err(err)?,
                                    )
                                    .map_err(err)?;
                                }
                                background = Some(key);
                            }
                        }
                        let mut sky = scene.sky;
                        if let Some(m) = &environment_map {
                            // The background's gradient from the map's bands; lighting from the map.
                            let pi = std::f64::consts::PI;
                            sky.zenith = m.band_mean(0.0, pi / 6.0);
                            sky.horizon = m.band_mean(pi / 2.0 - 0.1, pi / 2.0 + 0.1);
                            sky.ground = m.band_mean(pi * 5.0 / 6.0, pi);
                        }
                        let lighting = SceneLighting {
                            lights: scene.lights.clone(),
                            sky,
                            environment_map: environment_map.clone(),
                            centre: glam::DVec3::ZERO,
                            radius: scene.extent * 1.3,
                        };
                        gpu.begin_scene(&lighting, &draws).map_err(err)?;
                        for (v, view) in scene.views.iter().enumerate() {
                            let g = scene_index * views + v as u64;
                            if !shard_images.contains(&g) {
                                continue;
                            }
                            if opts
                                .cancel
                                .as_ref()
                                .is_some_and(|c| c.load(Ordering::SeqCst))
                            {
                                return Err(err("cancelled"));
                            }
                            // CAD-free objects draw the reconstruction of the nearest view (DESIGN
                            // section 11), recorded for targets; shadow maps, once per scene, were drawn
                            // with all view meshes together.
                            let recon_views = has_recon.then(|| {
                                targets_here
                                    .iter()
                                    .map(|o| {
                                        let t = &targets[o.object];
                                        let chosen = t.recon.as_ref().map(|r| {
                                            r.object.nearest(&view.compose(&o.model_to_world))
                                        });
                                        ReconViewEntry {
                                            obj_id: t.obj_id,
                                            view: chosen.map(|c| c.0),
                                            angle_deg: chosen.map(|c| c.1),
                                        }
                                    })
                                    .collect::<Vec<_>>()
                            });
                            let mut view_draws = draws.clone();
                            let mut view_geometry = geometry.clone();
                            for (k, e) in recon_views.iter().flatten().enumerate() {
                                if let Some(v) = e.view {
                                    view_draws[k].mesh = recon_key(e.obj_id, v);
                                    view_geometry[k].0 = recon_key(e.obj_id, v);
                                }
                            }
                            for (j, o) in distractors_here.iter().enumerate() {
                                if let Some(r) = &distractors[o.object].recon {
                                    let (v, _) = r.object.nearest(&view.compose(&o.model_to_world));
                                    let k = targets_here.len() + j;
                                    view_draws[k].mesh = recon_distractor_key(o.object, v);
                                    view_geometry[k].0 = recon_distractor_key(o.object, v);
                                }
                            }
                            let rgb = gpu
                                .render_appearance(&camera, view, &view_draws, background)
                                .map_err(err)?;
                            let inst: Vec<DrawInstance> = view_geometry
                                .iter()
                                .map(|(key, m2w)| DrawInstance {
                                    mesh: *key,
                                    pose: view.compose(m2w),
                                })
                                .collect();
                            let frame = gpu
                                .render_geometry(
                                    &camera,
                                    &inst,
                                    GeometryOptions {
                                        instance_depth: false,
                                        annotated: Some(targets_here.len()),
                                    },
                                )
                                .map_err(err)?;
                            let gt: Vec<GtInstance> = targets_here
                                .iter()
                                .map(|o| {
                                    let p = view.compose(&o.model_to_world);
                                    GtInstance {
                                        cam_R_m2c: p.r_row_major(),
                                        cam_t_m2c: p.t.to_array(),
                                        obj_id: targets[o.object].obj_id,
                                    }
                                })
                                .collect();
                            instances += gt.len() as u64;
                            let job = RenderedView {
                                shard: n,
                                im_id: (g - n * chunk_size) as u32,
                                rgb,
                                frame,
                                n_targets: targets_here.len(),
                                gt,
                                camera: ImageCamera {
                                    cam_K: camera.k_row_major(),
                                    depth_scale: spec.output.depth_scale,
                                    cam_R_w2c: Some(view.r_row_major()),
                                    cam_t_w2c: Some(view.t.to_array()),
                                },
                                plane_view: scene.plane.is_some().then_some(*view),
                                recon_views,
                            };
                            if !send(job) {
                                return Ok(());
                            }
                        }
                    }
                }
                Ok(())
            })()
        },
        encode_and_write,
    );
    progress.finish();
    if let Err(e) = result {
        // Nothing of an unfinished shard may stay behind looking complete: its temporaries go.
        for &n in &pending {
            let _ = remove_path(&files.tmp_dir(n));
        }
        return Err(e);
    }
    let summary = RenderSummary {
        images,
        scenes,
        instances,
        shards_rendered: pending.len() as u64,
        shards_skipped: skipped,
        depth_overflow: overflow.load(std::sync::atomic::Ordering::Relaxed),
        adapter: gpu.adapter().clone(),
        seconds: t0.elapsed().as_secs_f64(),
        render_seconds: render_start.elapsed().as_secs_f64(),
        fallbacks: fallbacks.load(std::sync::atomic::Ordering::Relaxed),
        peak_rss_bytes: peak_rss_bytes(),
    };
    write_atomic(&job_path, job_json(Some(&summary)).as_bytes())
        .map_err(|e| err(format!("{}: {e}", job_path.display())))?;
    Ok(summary)
}
