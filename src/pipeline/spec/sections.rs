//! The plain sections of a spec and their defaults: `counts`, `scene`, `materials`, `background` and
//! `output`.

use super::{MAX_CHUNK_SIZE, MAX_IMAGES, MAX_OBJECTS_PER_SCENE, MAX_VIEWS};
use crate::dataset::rgb_jpeg::JpegChroma;
use crate::dataset::shards::Layout;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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
    /// Dropped onto the plane with rigid-body physics (rapier3d), as BlenderProc's BOP challenge
    /// scripts drop theirs: piles, objects leaning on and hiding each other (`scene.physics`).
    Drop,
    /// Upright (model frame) with a random yaw on the floor, each centre 10-200 mm from its nearest
    /// neighbour's, up to 100 tries per object, no physics: BlenderProc's `sample_poses_on_surface` in
    /// `main_lm_upright.py`.
    Upright,
}

/// The rigid-body drop's settings (`scene.placement: "drop"`); every default is BlenderProc's
/// BOP-challenge value (`scene::physics::DropSettings::BLENDERPROC`, which gives each source).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PhysicsSpec {
    /// One frame (s): BlenderProc steps at 24 frames per second.
    #[serde(default = "default_time_step")]
    #[schemars(range(min = 0.001, max = 0.1))]
    pub time_step_s: f64,
    /// Physics steps per frame.
    #[serde(default = "default_substeps")]
    #[schemars(range(min = 1, max = 100))]
    pub substeps: u32,
    /// Constraint solver iterations per step.
    #[serde(default = "default_solver_iterations")]
    #[schemars(range(min = 1, max = 100))]
    pub solver_iterations: u32,
    /// Friction of objects and floor (Bullet's clamp of the combined friction to 10 applies).
    #[serde(default = "default_friction")]
    #[schemars(range(min = 0.0, max = 1000.0))]
    pub friction: f64,
    /// Fraction of linear velocity lost per second (Blender's damping).
    #[serde(default = "default_damping")]
    #[schemars(range(min = 0.0, max = 0.999))]
    pub linear_damping: f64,
    /// Fraction of angular velocity lost per second (Blender's damping).
    #[serde(default = "default_damping")]
    #[schemars(range(min = 0.0, max = 0.999))]
    pub angular_damping: f64,
    /// Mass of every object (kg).
    #[serde(default = "default_mass")]
    #[schemars(range(min = 0.001, max = 1000.0))]
    pub mass_kg: f64,
}

fn default_time_step() -> f64 {
    crate::scene::physics::DropSettings::BLENDERPROC.time_step_s
}
fn default_substeps() -> u32 {
    crate::scene::physics::DropSettings::BLENDERPROC.substeps
}
fn default_solver_iterations() -> u32 {
    crate::scene::physics::DropSettings::BLENDERPROC.solver_iterations
}
fn default_friction() -> f64 {
    crate::scene::physics::DropSettings::BLENDERPROC.friction
}
fn default_damping() -> f64 {
    crate::scene::physics::DropSettings::BLENDERPROC.linear_damping
}
fn default_mass() -> f64 {
    crate::scene::physics::DropSettings::BLENDERPROC.mass_kg
}

impl Default for PhysicsSpec {
    fn default() -> Self {
        PhysicsSpec {
            time_step_s: default_time_step(),
            substeps: default_substeps(),
            solver_iterations: default_solver_iterations(),
            friction: default_friction(),
            linear_damping: default_damping(),
            angular_damping: default_damping(),
            mass_kg: default_mass(),
        }
    }
}

impl PhysicsSpec {
    /// The drop's settings: these values, BlenderProc's rest rule.
    pub fn drop_settings(&self) -> crate::scene::physics::DropSettings {
        crate::scene::physics::DropSettings {
            time_step_s: self.time_step_s,
            substeps: self.substeps,
            solver_iterations: self.solver_iterations,
            friction: self.friction,
            linear_damping: self.linear_damping,
            angular_damping: self.angular_damping,
            mass_kg: self.mass_kg,
            ..crate::scene::physics::DropSettings::BLENDERPROC
        }
    }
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
    /// The drop's settings, read with `placement: "drop"` only (BlenderProc's values when left out;
    /// not written when absent, so specs without it keep their bytes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics: Option<PhysicsSpec>,
    /// A preset of BlenderProc's BOP-challenge scripts (docs/recipes.md), expanded into the spec's
    /// other fields before it is read; fields the spec gives win.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recipe: Option<super::recipe::Recipe>,
    /// The drop's collision shapes: `"decomposition"` (parry's VHACD; default) or `"hull"`
    /// (BlenderProc's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collider: Option<crate::scene::collider::ColliderKind>,
    /// The room's size and lights in Blender's units (placements `room`, `drop`, `upright`): a drop or
    /// an upright placement with it stands in that room, with static walls.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub room: Option<super::room::RoomSpec>,
    /// Half-width range (mm) of the square objects start in (`drop`: BlenderProc's start box, drawn
    /// per try; `upright`: the floor region). The drop's default is 200 mm x `spread` / 1.2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(inner(range(min = 10.0, max = 10_000.0)))]
    pub placement_box_mm: Option<[f64; 2]>,
    /// BlenderProc's point of interest: each view looks at the centre, among a random subset of this
    /// many targets, nearest the subset's mean, from a shell about the floor's centre. Without it,
    /// views look at the objects' mean from a shell about it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 1, max = MAX_OBJECTS_PER_SCENE))]
    pub poi_objects: Option<u32>,
    /// BlenderProc's obstacle-in-view check: a view is redrawn while a target or distractor lies
    /// closer than this (mm) along any of 10 x 10 rays through the image.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 0.0, max = 10_000.0))]
    pub min_view_distance: Option<f64>,
    /// Views chosen so that a share of the annotated instances is partly hidden.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub occlusion: Option<super::occlusion::OcclusionSpec>,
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
            physics: None,
            recipe: None,
            collider: None,
            room: None,
            placement_box_mm: None,
            poi_objects: None,
            min_view_distance: None,
            occlusion: None,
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

#[cfg(test)]
mod drop_spec_tests {
    use crate::pipeline::spec::{JobSpec, Placement};

    const BASE: &str =
        r#""objects": [{"builtin": "mug"}], "camera": {"preset": "lm"}, "counts": {"images": 1}"#;

    #[test]
    fn the_drop_takes_blenderprocs_settings_and_specs_without_it_keep_their_bytes() {
        let plain = JobSpec::from_json(format!("{{{BASE}}}").as_bytes()).unwrap();
        assert!(!serde_json::to_string(&plain).unwrap().contains("physics"));
        let drop = JobSpec::from_json(
            format!(
                r#"{{{BASE}, "scene": {{"placement": "drop", "physics": {{"substeps": 10}}}}}}"#
            )
            .as_bytes(),
        )
        .unwrap();
        assert_eq!(drop.scene.placement, Placement::Drop);
        let s = drop.scene.physics.as_ref().unwrap().drop_settings();
        let bp = crate::scene::physics::DropSettings::BLENDERPROC;
        assert_eq!(
            s,
            crate::scene::physics::DropSettings { substeps: 10, ..bp }
        );
        // Schema-valid with any placement (as JSON Schema states it), read only by the drop.
        JobSpec::from_json(
            format!(r#"{{{BASE}, "scene": {{"placement": "plane", "physics": {{}}}}}}"#).as_bytes(),
        )
        .unwrap();
        for (scene, path) in [
            (
                r#"{"placement": "drop", "physics": {"friction": -1}}"#,
                "scene.physics.friction",
            ),
            (
                r#"{"placement": "drop", "physics": {"substeps": 0}}"#,
                "scene.physics.substeps",
            ),
        ] {
            let e = JobSpec::from_json(format!(r#"{{{BASE}, "scene": {scene}}}"#).as_bytes())
                .unwrap_err();
            assert_eq!(e.path, path, "{scene}: {}", e.message);
        }
    }
}
