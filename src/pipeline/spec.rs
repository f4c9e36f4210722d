//! The job spec: everything that changes the bytes of a synthetic dataset (DESIGN section 10). JSON, read
//! with serde; unknown fields are rejected and every error names its JSON path
//! (`counts.objects_per_scene[1]: must be >= objects_per_scene[0] (2), got 1`).
//!
//! Bounds (documented in docs/job-spec.md): at most [`MAX_IMAGES`] images, [`MAX_VIEWS`] views per scene,
//! [`MAX_OBJECTS_PER_SCENE`] objects and distractors per scene, image sides of at most [`MAX_IMAGE_SIDE`]
//! pixels, `n` keypoints in [8, 4096].

use crate::dataset::rgb_jpeg::JpegChroma;
pub use crate::dataset::shards::Layout;
use crate::geometry::Camera;
use crate::labels::LabelParams;
use crate::objects::card::CardParams;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const MAX_IMAGES: u64 = 10_000_000;
pub const MAX_VIEWS: u32 = 1000;
pub const MAX_OBJECTS_PER_SCENE: u32 = 32;
pub const MAX_IMAGE_SIDE: u32 = 4096;
pub const MIN_KEYPOINTS: usize = 8;
pub const MAX_KEYPOINTS: usize = 4096;
pub const MAX_CHUNK_SIZE: u32 = 1_000_000;
/// The camera presets (`camera.preset`).
pub const CAMERA_PRESETS: [&str; 2] = ["lm", "ycbv"];
pub const MAX_SPEC_BYTES: usize = 1 << 20;

/// A spec error: the JSON path and what was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct SpecError {
    pub path: String,
    pub message: String,
}

fn fail<T>(path: &str, message: impl Into<String>) -> Result<T, SpecError> {
    Err(SpecError {
        path: path.to_string(),
        message: message.into(),
    })
}

/// Where the objects of a job come from (each entry one of these forms).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(untagged, deny_unknown_fields)]
pub enum ObjectEntry {
    /// A built-in object by name (`mug`, `can`, `brick`, `sphere`, `rock`, `spool`).
    Builtin { builtin: String },
    /// A BOP models folder (`obj_XXXXXX.ply` + `models_info.json`), all objects or the given ids.
    Models {
        models: PathBuf,
        #[serde(default)]
        #[schemars(length(min = 1))]
        ids: Option<Vec<u32>>,
    },
    /// One mesh file (PLY, OBJ, glTF/GLB) with the id it gets and a scale to mm.
    Mesh {
        mesh: PathBuf,
        #[schemars(range(min = 1))]
        obj_id: u32,
        #[serde(default = "one")]
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        scale: f64,
    },
    /// A CAD-free object: a reconstruction set manifest (DESIGN section 11) and the id it gets. Each
    /// rendered instance draws the mesh of the nearest view.
    Recon {
        recon: PathBuf,
        #[schemars(range(min = 1))]
        obj_id: u32,
    },
    /// An object uploaded to the service (`POST /v1/objects`), by its content id.
    Uploaded {
        #[schemars(regex(pattern = r"^o[0-9a-f]{16}$"))]
        object: String,
        #[schemars(range(min = 1))]
        obj_id: u32,
        #[serde(default = "one")]
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        scale: f64,
    },
}

fn one() -> f64 {
    1.0
}

/// Image counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Counts {
    #[schemars(range(min = 1, max = MAX_IMAGES))]
    pub images: u64,
    /// Camera views per sampled scene (they share poses, lights and shadow maps).
    #[serde(default = "default_views")]
    #[schemars(range(min = 1, max = MAX_VIEWS))]
    pub views_per_scene: u32,
    /// Target objects per scene, `[min, max]` inclusive.
    #[serde(default = "default_objects")]
    #[schemars(inner(range(min = 1, max = MAX_OBJECTS_PER_SCENE)))]
    pub objects_per_scene: [u32; 2],
    #[serde(default)]
    #[schemars(inner(range(max = MAX_OBJECTS_PER_SCENE)))]
    pub distractors_per_scene: [u32; 2],
}

fn default_views() -> u32 {
    4
}
fn default_objects() -> [u32; 2] {
    [2, 4]
}

/// The camera: a preset, a BOP `camera.json`, or intrinsics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(untagged, deny_unknown_fields)]
pub enum CameraSpec {
    Preset {
        preset: String,
    },
    File {
        file: PathBuf,
    },
    Intrinsics {
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        fx: f64,
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        fy: f64,
        cx: f64,
        cy: f64,
        #[schemars(range(min = 1, max = MAX_IMAGE_SIDE))]
        width: u32,
        #[schemars(range(min = 1, max = MAX_IMAGE_SIDE))]
        height: u32,
    },
}

/// How objects are placed.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    /// Resting on a textured plane in stable poses (from the convex hull), no interpenetration.
    #[default]
    Plane,
    /// Random rotations floating in the camera frustum.
    Floating,
    /// On the floor of a room (four textured walls, open at the top, an emissive ceiling panel and a
    /// point light), cameras inside, as BlenderProc's BOP challenge scripts build theirs.
    Room,
}

/// Sampling ranges of scenes and views.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    #[serde(default)]
    pub placement: Placement,
    /// Camera distance to the scene centre (mm).
    #[serde(default = "default_distance")]
    #[schemars(inner(range(min = 10.0, max = 100_000.0)))]
    pub camera_distance: [f64; 2],
    /// Camera elevation above the plane (degrees).
    #[serde(default = "default_elevation")]
    #[schemars(inner(range(min = 1.0, max = 90.0)))]
    pub elevation_deg: [f64; 2],
    /// In-plane roll of the camera (degrees).
    #[serde(default = "default_roll")]
    #[schemars(inner(range(min = -180.0, max = 180.0)))]
    pub roll_deg: [f64; 2],
    /// Radius (mm) of the disc objects are dropped in, as a multiple of the largest diameter.
    #[serde(default = "default_spread")]
    #[schemars(range(min = 0.1, max = 100.0))]
    pub spread: f64,
}

fn default_distance() -> [f64; 2] {
    [500.0, 900.0]
}
fn default_elevation() -> [f64; 2] {
    [20.0, 70.0]
}
fn default_roll() -> [f64; 2] {
    [-15.0, 15.0]
}
fn default_spread() -> f64 {
    1.2
}

impl Default for SceneSpec {
    fn default() -> Self {
        SceneSpec {
            placement: Placement::Plane,
            camera_distance: default_distance(),
            elevation_deg: default_elevation(),
            roll_deg: default_roll(),
            spread: default_spread(),
        }
    }
}

/// Key lights and the environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, from = "LightSpecInput")]
pub struct LightSpec {
    /// Shadow-casting key lights, `[min, max]`: each 1 or 2 with the procedural sky; with an
    /// environment map, the lights added beside the map's extracted one, each 0 to 2.
    pub key_lights: [u32; 2],
    /// Key light intensity range.
    pub intensity: [f64; 2],
    /// Key light elevation (degrees above the plane).
    pub elevation_deg: [f64; 2],
    /// Scale of the environment's image-based lighting (and of a map's extracted light).
    pub environment: [f64; 2],
    /// Environment maps for image-based lighting, the background and the shadows of their dominant
    /// light, instead of the procedural sky: `"bundled"` (the maps built into the binary), a folder of
    /// `.exr`/`.hdr` maps or one map (equirectangular, top row = zenith, world z up).
    pub environment_map: Option<PathBuf>,
    /// The range of each scene's environment yaw about world z (degrees, in [0, 360]).
    #[serde(skip_serializing_if = "is_default_yaw")]
    pub environment_yaw_deg: [f64; 2],
}

/// [`LightSpec`] as a spec writes it: `key_lights` may be left out, and its default depends on
/// whether an environment map is given.
#[derive(Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct LightSpecInput {
    /// Shadow-casting key lights, `[min, max]`: each 1 or 2 with the procedural sky (default
    /// `[1, 2]`); with an environment map, the lights added beside the map's extracted one, each 0
    /// to 2 (default `[0, 0]`).
    #[serde(default)]
    #[schemars(inner(range(min = 0, max = 2)))]
    key_lights: Option<[u32; 2]>,
    /// Key light intensity range.
    #[serde(default = "default_intensity")]
    #[schemars(inner(range(min = 0.0, max = 100.0)))]
    intensity: [f64; 2],
    /// Key light elevation (degrees above the plane).
    #[serde(default = "default_light_elevation")]
    #[schemars(inner(range(min = 5.0, max = 90.0)))]
    elevation_deg: [f64; 2],
    /// Scale of the environment's image-based lighting (and of a map's extracted light). Maps are
    /// first normalised to one mean luminance (0.5).
    #[serde(default = "default_env")]
    #[schemars(inner(range(min = 0.0, max = 10.0)))]
    environment: [f64; 2],
    /// `"bundled"` (the environment maps built into the binary), a folder of `.exr`/`.hdr` maps, or
    /// one map (equirectangular, top row = zenith, world z up); the procedural sky when absent.
    #[serde(default)]
    environment_map: Option<PathBuf>,
    /// The range of each scene's environment yaw about world z (degrees).
    #[serde(default = "default_yaw")]
    #[schemars(inner(range(min = 0.0, max = 360.0)))]
    environment_yaw_deg: [f64; 2],
}

impl From<LightSpecInput> for LightSpec {
    fn from(i: LightSpecInput) -> Self {
        let key_lights = i.key_lights.unwrap_or(match i.environment_map {
            Some(_) => [0, 0],
            None => default_lights(),
        });
        LightSpec {
            key_lights,
            intensity: i.intensity,
            elevation_deg: i.elevation_deg,
            environment: i.environment,
            environment_map: i.environment_map,
            environment_yaw_deg: i.environment_yaw_deg,
        }
    }
}

impl schemars::JsonSchema for LightSpec {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "LightSpec".into()
    }

    fn json_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
        LightSpecInput::json_schema(generator)
    }
}

fn default_yaw() -> [f64; 2] {
    [0.0, 360.0]
}
fn is_default_yaw(v: &[f64; 2]) -> bool {
    *v == default_yaw()
}
fn default_lights() -> [u32; 2] {
    [1, 2]
}
fn default_intensity() -> [f64; 2] {
    [2.0, 4.0]
}
fn default_light_elevation() -> [f64; 2] {
    [35.0, 75.0]
}
fn default_env() -> [f64; 2] {
    [0.4, 1.0]
}

impl Default for LightSpec {
    fn default() -> Self {
        LightSpec {
            key_lights: default_lights(),
            intensity: default_intensity(),
            elevation_deg: default_light_elevation(),
            environment: default_env(),
            environment_map: None,
            environment_yaw_deg: default_yaw(),
        }
    }
}

/// Material jitter around each mesh's own colours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    #[serde(default = "default_roughness")]
    #[schemars(inner(range(min = 0.02, max = 1.0)))]
    pub roughness: [f64; 2],
    #[serde(default = "default_metallic")]
    #[schemars(inner(range(min = 0.0, max = 1.0)))]
    pub metallic: [f64; 2],
    /// Multiplicative jitter of the base colour, each channel in `1 ± jitter`.
    #[serde(default = "default_jitter")]
    #[schemars(range(min = 0.0, max = 0.5))]
    pub base_color_jitter: f64,
    /// A folder of PBR material sets (one per subfolder, Poly Haven or ambientCG file names: colour,
    /// OpenGL or DirectX normal, roughness, AO or ARM) for the ground plane, one drawn per scene;
    /// procedural textures (or `background.images`) when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub textures: Option<PathBuf>,
}

fn default_roughness() -> [f64; 2] {
    [0.3, 0.8]
}
fn default_metallic() -> [f64; 2] {
    [0.0, 0.3]
}
fn default_jitter() -> f64 {
    0.1
}

impl Default for MaterialSpec {
    fn default() -> Self {
        MaterialSpec {
            roughness: default_roughness(),
            metallic: default_metallic(),
            base_color_jitter: default_jitter(),
            textures: None,
        }
    }
}

/// The background behind and under the objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BackgroundSpec {
    /// A folder of PNG/JPEG images used as plane textures; procedural textures when absent.
    #[serde(default)]
    pub images: Option<PathBuf>,
}

/// Keypoint and label parameters (read as [`KeypointSpecInput`], whose schema it has).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, from = "KeypointSpecInput")]
pub struct KeypointSpec {
    pub n: usize,
    pub k: usize,
    pub c: f64,
    pub min_visible_fraction: f64,
}

/// [`KeypointSpec`] as a spec writes it: `k` may be left out.
#[derive(Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct KeypointSpecInput {
    #[serde(default = "default_n")]
    #[schemars(range(min = MIN_KEYPOINTS, max = MAX_KEYPOINTS))]
    n: usize,
    /// k of the k-NN graph, >= 1; a k of n or more is capped at n - 1 (every other keypoint is a
    /// neighbour). By default 20, or n - 1 when n is 20 or less.
    #[serde(default)]
    #[schemars(range(min = 1))]
    k: Option<usize>,
    #[serde(default = "default_c")]
    #[schemars(extend("exclusiveMinimum" = 0.0, "exclusiveMaximum" = 1.0))]
    c: f64,
    #[serde(default = "default_min_visible")]
    #[schemars(range(min = 0.0, max = 1.0))]
    min_visible_fraction: f64,
}

impl From<KeypointSpecInput> for KeypointSpec {
    fn from(i: KeypointSpecInput) -> Self {
        KeypointSpec {
            n: i.n,
            k: cap_k(i.k, i.n),
            c: i.c,
            min_visible_fraction: i.min_visible_fraction,
        }
    }
}

impl schemars::JsonSchema for KeypointSpec {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "KeypointSpec".into()
    }

    fn json_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
        KeypointSpecInput::json_schema(generator)
    }
}

/// The k of the k-NN graph a spec asks for: as given but at most n - 1 (a k of n - 1 or more means every
/// other keypoint is a neighbour), or [`default_k_for`] when left out.
pub fn cap_k(k: Option<usize>, n: usize) -> usize {
    match k {
        // 0 stays 0, for `validate` to refuse.
        Some(k) => k.min(n.saturating_sub(1).max(1)),
        None => default_k_for(n),
    }
}

/// The default k of the k-NN graph for `n` keypoints: 20, but at most n - 1 (a spec that gives only a
/// small `n` stays valid; specs with n > 20 keep k = 20).
pub fn default_k_for(n: usize) -> usize {
    default_k().min(n.saturating_sub(1)).max(1)
}

fn default_n() -> usize {
    512
}
fn default_k() -> usize {
    20
}
fn default_c() -> f64 {
    0.85
}
fn default_min_visible() -> f64 {
    0.1
}

impl Default for KeypointSpec {
    fn default() -> Self {
        KeypointSpec {
            n: default_n(),
            k: default_k(),
            c: default_c(),
            min_visible_fraction: default_min_visible(),
        }
    }
}

/// RGB encoding.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum RgbFormat {
    #[default]
    Jpg,
    Png,
}

/// Depth encoding.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum DepthFormat {
    #[default]
    Png,
    Exr,
}

/// Output encodings and layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    #[serde(default)]
    pub rgb: RgbFormat,
    #[serde(default = "default_quality")]
    #[schemars(range(min = 1, max = 100))]
    pub jpeg_quality: u8,
    /// JPEG chroma sampling: `"auto"` (4:4:4 at quality >= 90, 4:2:0 below), `"444"` or `"420"`.
    /// Omitted when `"auto"`, so specs written before the field keep their bytes.
    #[serde(default, skip_serializing_if = "JpegChroma::is_auto")]
    pub jpeg_chroma: JpegChroma,
    #[serde(default)]
    pub depth: DepthFormat,
    /// PNG depth stores `round(Z / depth_scale)`.
    #[serde(default = "default_depth_scale")]
    #[schemars(range(max = 100.0), extend("exclusiveMinimum" = 0.0))]
    pub depth_scale: f64,
    /// Images per shard: a chunk folder `train_pbr/{chunk:06d}` or a webdataset tar.
    #[serde(default = "default_chunk")]
    #[schemars(range(min = 1, max = MAX_CHUNK_SIZE))]
    pub chunk_size: u32,
    /// `bop` (chunk folders plus a tar per chunk) or `webdataset` (`shard-{n:06d}.tar`).
    #[serde(default)]
    pub layout: Layout,
}

fn default_quality() -> u8 {
    95
}
fn default_depth_scale() -> f64 {
    0.1
}
fn default_chunk() -> u32 {
    1000
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            rgb: RgbFormat::Jpg,
            jpeg_quality: default_quality(),
            jpeg_chroma: JpegChroma::Auto,
            depth: DepthFormat::Png,
            depth_scale: default_depth_scale(),
            chunk_size: default_chunk(),
            layout: Layout::Bop,
        }
    }
}

/// A render job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    #[schemars(length(min = 1))]
    pub objects: Vec<ObjectEntry>,
    #[serde(default)]
    pub distractors: Vec<ObjectEntry>,
    pub counts: Counts,
    pub camera: CameraSpec,
    #[serde(default)]
    pub scene: SceneSpec,
    #[serde(default)]
    pub lights: LightSpec,
    #[serde(default)]
    pub materials: MaterialSpec,
    #[serde(default)]
    pub background: BackgroundSpec,
    #[serde(default)]
    pub keypoints: KeypointSpec,
    #[serde(default)]
    pub output: OutputSpec,
    #[serde(default)]
    pub seed: u64,
}

/// The card parameters' bounds (N in [8, 4096], k in [1, N - 1], c in (0, 1)); `prefix` is prepended to
/// the field names in errors (`keypoints.` in a job spec).
pub fn check_card_params(prefix: &str, n: usize, k: usize, c: f64) -> Result<(), SpecError> {
    if !(MIN_KEYPOINTS..=MAX_KEYPOINTS).contains(&n) {
        return fail(
            &format!("{prefix}n"),
            format!("must be in [{MIN_KEYPOINTS}, {MAX_KEYPOINTS}], got {n}"),
        );
    }
    if k == 0 || k >= n {
        return fail(
            &format!("{prefix}k"),
            format!("must be in [1, n - 1], got {k}"),
        );
    }
    if !(c.is_finite() && c > 0.0 && c < 1.0) {
        return fail(&format!("{prefix}c"), format!("must be in (0, 1), got {c}"));
    }
    Ok(())
}

fn range_f(path: &str, r: [f64; 2], lo: f64, hi: f64) -> Result<(), SpecError> {
    for (i, v) in r.iter().enumerate() {
        if !(v.is_finite() && *v >= lo && *v <= hi) {
            return fail(
                &format!("{path}[{i}]"),
                format!("must be in [{lo}, {hi}], got {v}"),
            );
        }
    }
    if r[1] < r[0] {
        let name = path.rsplit('.').next().unwrap_or(path);
        return fail(
            &format!("{path}[1]"),
            format!("must be >= {name}[0] ({}), got {}", r[0], r[1]),
        );
    }
    Ok(())
}

fn range_u(path: &str, r: [u32; 2], lo: u32, hi: u32) -> Result<(), SpecError> {
    range_f(path, [r[0] as f64, r[1] as f64], lo as f64, hi as f64)
}

/// Checks `objects` (at least one entry) and `distractors`: every entry's built-in name, ids, scale and
/// obj_id.
fn check_object_lists(
    objects: &[ObjectEntry],
    distractors: &[ObjectEntry],
) -> Result<(), SpecError> {
    if objects.is_empty() {
        return fail("objects", "must list at least one object");
    }
    for (list, entries) in [("objects", objects), ("distractors", distractors)] {
        for (i, e) in entries.iter().enumerate() {
            check_object_entry(&format!("{list}[{i}]"), e)?;
        }
    }
    Ok(())
}

/// Checks one object entry; `p` is its JSON path (`objects[0]`).
fn check_object_entry(p: &str, e: &ObjectEntry) -> Result<(), SpecError> {
    match e {
        ObjectEntry::Builtin { builtin }
            if crate::objects::Builtin::from_name(builtin).is_none() =>
        {
            fail(
                &format!("{p}.builtin"),
                format!(
                    "unknown built-in `{builtin}` (expected mug, can, brick, sphere, rock or spool)"
                ),
            )
        }
        ObjectEntry::Models { ids: Some(ids), .. } if ids.is_empty() => {
            fail(&format!("{p}.ids"), "must not be empty (omit it for all)")
        }
        ObjectEntry::Mesh { scale, obj_id, .. } | ObjectEntry::Uploaded { scale, obj_id, .. } => {
            if !(scale.is_finite() && *scale > 0.0) {
                return fail(&format!("{p}.scale"), format!("must be > 0, got {scale}"));
            }
            if *obj_id == 0 {
                return fail(&format!("{p}.obj_id"), "must be >= 1");
            }
            Ok(())
        }
        ObjectEntry::Recon { obj_id: 0, .. } => fail(&format!("{p}.obj_id"), "must be >= 1"),
        _ => Ok(()),
    }
}

/// Checks `counts`; `has_distractors`: whether `distractors` lists any object.
fn check_counts(c: &Counts, has_distractors: bool) -> Result<(), SpecError> {
    if c.images == 0 || c.images > MAX_IMAGES {
        return fail(
            "counts.images",
            format!("must be in [1, {MAX_IMAGES}], got {}", c.images),
        );
    }
    if c.views_per_scene == 0 || c.views_per_scene > MAX_VIEWS {
        return fail(
            "counts.views_per_scene",
            format!("must be in [1, {MAX_VIEWS}], got {}", c.views_per_scene),
        );
    }
    range_u(
        "counts.objects_per_scene",
        c.objects_per_scene,
        1,
        MAX_OBJECTS_PER_SCENE,
    )?;
    range_u(
        "counts.distractors_per_scene",
        c.distractors_per_scene,
        0,
        MAX_OBJECTS_PER_SCENE,
    )?;
    if c.distractors_per_scene[1] > 0 && !has_distractors {
        return fail(
            "counts.distractors_per_scene",
            "asks for distractors but `distractors` lists no objects",
        );
    }
    Ok(())
}

/// Checks `camera`: a known preset, or intrinsics with positive focal lengths, image sides in
/// [1, [`MAX_IMAGE_SIDE`]] and a finite principal point (a `camera.json` is checked when read).
fn check_camera(camera: &CameraSpec) -> Result<(), SpecError> {
    match camera {
        CameraSpec::Preset { preset } => {
            if camera_preset(preset).is_none() {
                return fail(
                    "camera.preset",
                    format!(
                        "unknown preset `{preset}` (expected {})",
                        CAMERA_PRESETS.join(" or ")
                    ),
                );
            }
        }
        CameraSpec::File { .. } => {}
        CameraSpec::Intrinsics {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        } => {
            for (name, v) in [("fx", fx), ("fy", fy)] {
                if !(v.is_finite() && *v > 0.0) {
                    return fail(&format!("camera.{name}"), format!("must be > 0, got {v}"));
                }
            }
            for (name, v) in [("width", width), ("height", height)] {
                if *v == 0 || *v > MAX_IMAGE_SIDE {
                    return fail(
                        &format!("camera.{name}"),
                        format!("must be in [1, {MAX_IMAGE_SIDE}], got {v}"),
                    );
                }
            }
            for (name, v) in [("cx", cx), ("cy", cy)] {
                if !v.is_finite() {
                    return fail(&format!("camera.{name}"), "must be a finite number");
                }
            }
        }
    }
    Ok(())
}

/// Checks the `scene` sampling ranges and spread.
fn check_scene(s: &SceneSpec) -> Result<(), SpecError> {
    range_f("scene.camera_distance", s.camera_distance, 10.0, 100_000.0)?;
    range_f("scene.elevation_deg", s.elevation_deg, 1.0, 90.0)?;
    range_f("scene.roll_deg", s.roll_deg, -180.0, 180.0)?;
    if !(s.spread.is_finite() && (0.1..=100.0).contains(&s.spread)) {
        return fail(
            "scene.spread",
            format!("must be in [0.1, 100], got {}", s.spread),
        );
    }
    Ok(())
}

/// Checks the `lights` ranges.
fn check_lights(l: &LightSpec) -> Result<(), SpecError> {
    match l.environment_map {
        None => range_u("lights.key_lights", l.key_lights, 1, 2)?,
        Some(_) => range_u("lights.key_lights", l.key_lights, 0, 2)?,
    }
    range_f(
        "lights.environment_yaw_deg",
        l.environment_yaw_deg,
        0.0,
        360.0,
    )?;
    range_f("lights.intensity", l.intensity, 0.0, 100.0)?;
    range_f("lights.elevation_deg", l.elevation_deg, 5.0, 90.0)?;
    range_f("lights.environment", l.environment, 0.0, 10.0)
}

/// Checks the `materials` ranges and colour jitter.
fn check_materials(m: &MaterialSpec) -> Result<(), SpecError> {
    range_f("materials.roughness", m.roughness, 0.02, 1.0)?;
    range_f("materials.metallic", m.metallic, 0.0, 1.0)?;
    if !(m.base_color_jitter.is_finite() && (0.0..=0.5).contains(&m.base_color_jitter)) {
        return fail(
            "materials.base_color_jitter",
            format!("must be in [0, 0.5], got {}", m.base_color_jitter),
        );
    }
    Ok(())
}

/// Checks `keypoints`: the card parameters and the visible fraction.
fn check_keypoints(k: &KeypointSpec) -> Result<(), SpecError> {
    check_card_params("keypoints.", k.n, k.k, k.c)?;
    if !(0.0..=1.0).contains(&k.min_visible_fraction) {
        return fail(
            "keypoints.min_visible_fraction",
            format!("must be in [0, 1], got {}", k.min_visible_fraction),
        );
    }
    Ok(())
}

/// Checks `output`: JPEG quality, depth scale and chunk size.
fn check_output(o: &OutputSpec) -> Result<(), SpecError> {
    if !(1..=100).contains(&o.jpeg_quality) {
        return fail(
            "output.jpeg_quality",
            format!("must be in [1, 100], got {}", o.jpeg_quality),
        );
    }
    if !(o.depth_scale.is_finite() && o.depth_scale > 0.0 && o.depth_scale <= 100.0) {
        return fail(
            "output.depth_scale",
            format!("must be in (0, 100], got {}", o.depth_scale),
        );
    }
    if o.chunk_size == 0 || o.chunk_size > MAX_CHUNK_SIZE {
        return fail(
            "output.chunk_size",
            format!("must be in [1, {MAX_CHUNK_SIZE}], got {}", o.chunk_size),
        );
    }
    Ok(())
}

impl JobSpec {
    /// Parses and validates a spec.
    pub fn from_json(bytes: &[u8]) -> Result<JobSpec, SpecError> {
        let spec = JobSpec::parse(bytes)?;
        spec.validate()?;
        Ok(spec)
    }

    /// Parses a spec without validating it ([`crate::pipeline::ValidSpec`] validates).
    pub fn parse(bytes: &[u8]) -> Result<JobSpec, SpecError> {
        if bytes.len() > MAX_SPEC_BYTES {
            return fail(
                "(spec)",
                format!("is {} bytes; at most {MAX_SPEC_BYTES}", bytes.len()),
            );
        }
        let spec: JobSpec =
            crate::util::json_request::parse_json_request(bytes).map_err(|e| SpecError {
                path: if e.path == "(body)" {
                    "(spec)".into()
                } else {
                    e.path
                },
                message: e.message,
            })?;
        Ok(spec)
    }

    /// Reads a spec file.
    pub fn read(path: &Path) -> Result<JobSpec, SpecError> {
        let bytes = crate::util::bounded_file::read_regular(path).map_err(|e| SpecError {
            path: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        JobSpec::from_json(&bytes).map_err(|e| SpecError {
            path: format!("{}: {}", path.display(), e.path),
            message: e.message,
        })
    }

    /// Checks every range and bound.
    pub fn validate(&self) -> Result<(), SpecError> {
        check_object_lists(&self.objects, &self.distractors)?;
        check_counts(&self.counts, !self.distractors.is_empty())?;
        check_camera(&self.camera)?;
        check_scene(&self.scene)?;
        check_lights(&self.lights)?;
        check_materials(&self.materials)?;
        check_keypoints(&self.keypoints)?;
        check_output(&self.output)
    }

    /// The card parameters of the keypoint spec.
    pub fn card_params(&self) -> CardParams {
        CardParams {
            n: self.keypoints.n,
            k: self.keypoints.k,
            c: self.keypoints.c,
        }
    }

    pub fn label_params(&self) -> LabelParams {
        LabelParams {
            min_visible_fraction: self.keypoints.min_visible_fraction,
        }
    }

    /// The camera of every image (a `camera.json` is read relative to `base`).
    pub fn resolve_camera(&self, base: &Path) -> Result<Camera, SpecError> {
        match &self.camera {
            CameraSpec::Preset { preset } => Ok(camera_preset(preset).expect("validated")),
            CameraSpec::Intrinsics {
                fx,
                fy,
                cx,
                cy,
                width,
                height,
            } => Ok(Camera {
                fx: *fx,
                fy: *fy,
                cx: *cx,
                cy: *cy,
                width: *width,
                height: *height,
            }),
            CameraSpec::File { file } => {
                let p = base.join(file);
                let c = crate::dataset::bop::read_dataset_camera(&p).map_err(|e| SpecError {
                    path: "camera.file".into(),
                    message: e.to_string(),
                })?;
                if c.width == 0
                    || c.height == 0
                    || c.width > MAX_IMAGE_SIDE
                    || c.height > MAX_IMAGE_SIDE
                {
                    return fail(
                        "camera.file",
                        format!(
                            "{}: image size must be in [1, {MAX_IMAGE_SIDE}]",
                            p.display()
                        ),
                    );
                }
                Ok(c.camera())
            }
        }
    }
}

/// The camera presets: BOP's Linemod (`lm`) and YCB-Video (`ycbv`) cameras.
pub fn camera_preset(name: &str) -> Option<Camera> {
    match name {
        "lm" => Some(Camera::LINEMOD),
        "ycbv" => Some(Camera {
            fx: 1066.778,
            fy: 1067.487,
            cx: 312.9869,
            cy: 241.3109,
            width: 640,
            height: 480,
        }),
        _ => None,
    }
}
