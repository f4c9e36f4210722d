//! One sampled scene: which objects, where they rest, the camera views, key lights, environment,
//! materials and the plane's texture — all drawn, in a fixed order, from the scene's own stream.

use super::occlusion::ScoredObject;
use super::placement::{place_floating, place_on_plane, place_upright, PlacementGeometry};
use super::rng::SceneRng;
use super::room::{sample_room, sample_room_lit, Room, RoomLighting};
use super::views::{sample_view, ViewRules, ViewScene};
use crate::geometry::Pose;
pub use crate::render::lighting::{KeyLight, Material, Sky};
use glam::DVec3;

/// The sampling ranges of a scene (the job spec's, in plain numbers).
#[derive(Debug, Clone)]
pub struct SceneParams {
    pub objects_per_scene: [u32; 2],
    pub distractors_per_scene: [u32; 2],
    pub views: u32,
    pub on_plane: bool,
    /// Objects on the floor of a room (`on_plane` too): walls, a ceiling panel and a point light.
    pub room: bool,
    /// `scene.placement: "drop"`: objects dropped with rigid-body physics (`on_plane` too).
    pub drop: Option<super::physics::SceneDrop>,
    /// `scene.placement: "upright"`: the half-width (mm) of the floor region objects stand in.
    pub upright: Option<f64>,
    /// `scene.room`: the room's size and lights in BlenderProc's terms (`room` too).
    pub room_lighting: Option<RoomLighting>,
    /// BlenderProc's camera rules (point of interest, obstacle-in-view check), when the spec asks.
    pub view_rules: Option<ViewRules>,
    pub camera_distance: [f64; 2],
    pub elevation_deg: [f64; 2],
    pub roll_deg: [f64; 2],
    pub spread: f64,
    pub key_lights: [u32; 2],
    pub light_intensity: [f64; 2],
    pub light_elevation_deg: [f64; 2],
    pub environment: [f64; 2],
    pub roughness: [f64; 2],
    pub metallic: [f64; 2],
    pub base_color_jitter: f64,
    /// Number of user background images (0: procedural plane textures).
    pub background_images: usize,
    /// Number of environment maps (0: the procedural sky).
    pub environment_maps: usize,
    /// Number of PBR material sets for the plane (0: background images or procedural textures).
    pub material_sets: usize,
    /// The range of the environment's yaw about world z (degrees).
    pub environment_yaw_deg: [f64; 2],
}

/// The environment map a scene is lit by, and its yaw about world z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvironmentChoice {
    /// Index into the job's maps.
    pub index: usize,
    /// Radians: world direction `d` sees the map at `Rz(-yaw) d`.
    pub yaw: f64,
}

/// The plane's look: a procedural texture (kind and colours from `seed`) or a user image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlaneTexture {
    Procedural {
        seed: u64,
    },
    Image {
        index: usize,
    },
    /// The job's material set `index`.
    Material {
        index: usize,
    },
}

/// One placed object: index into the job's target (or distractor) list, and its pose in the world.
#[derive(Debug, Clone, Copy)]
pub struct PlacedObject {
    pub object: usize,
    pub distractor: bool,
    pub model_to_world: Pose,
    pub material: Material,
}

/// A sampled scene.
#[derive(Debug, Clone)]
pub struct SampledScene {
    pub objects: Vec<PlacedObject>,
    /// World-to-camera poses (OpenCV axes), one per view.
    pub views: Vec<Pose>,
    pub lights: Vec<KeyLight>,
    pub sky: Sky,
    /// `None` when objects float (no plane).
    pub plane: Option<PlaneTexture>,
    /// The radius (mm) around the origin that contains every object (for shadow maps).
    pub extent: f64,
    /// `None`: the procedural sky.
    pub environment: Option<EnvironmentChoice>,
    /// `scene.placement: "room"`.
    pub room: Option<Room>,
    /// Objects the drop removed (no free start, off the floor, never at rest, too deep in another
    /// after the last redraw); 0 without a drop.
    pub removed: u32,
    /// Times the drop was done again because two meshes of its pile interpenetrated more than
    /// [`crate::scene::mesh_depth::MAX_DROP_DEPTH_MM`]; 0 without a drop.
    pub drop_redraws: u32,
    /// Times the scene was drawn again because its views failed the obstacle-in-view check.
    pub redraws: u32,
    /// Views kept although they failed the check (the last draw ran out of tries).
    pub unchecked_views: u32,
    /// With an occlusion target: the targets in the asked `visib_fract` range and in view, summed
    /// over the chosen views, as scored before rendering.
    pub occlusion_scored: (u32, u32),
}

fn jitter(rng: &mut SceneRng, base: [f32; 3], amount: f64) -> [f32; 3] {
    base.map(|c| (c as f64 * rng.range([1.0 - amount, 1.0 + amount])).clamp(0.0, 1.0) as f32)
}

/// Samples a scene from `targets` and `distractors` (placement geometry of each listed object).
pub fn sample_scene(
    rng: &mut SceneRng,
    p: &SceneParams,
    targets: &[&PlacementGeometry],
    distractors: &[&PlacementGeometry],
) -> SampledScene {
    let n_targets = rng.int(p.objects_per_scene) as usize;
    let n_distractors = if distractors.is_empty() {
        0
    } else {
        rng.int(p.distractors_per_scene) as usize
    };
    let mut chosen: Vec<(usize, bool)> = (0..n_targets)
        .map(|_| ((rng.next_u64() % targets.len() as u64) as usize, false))
        .collect();
    for _ in 0..n_distractors {
        chosen.push(((rng.next_u64() % distractors.len() as u64) as usize, true));
    }
    let geoms: Vec<&PlacementGeometry> = chosen
        .iter()
        .map(|&(i, d)| if d { distractors[i] } else { targets[i] })
        .collect();
    let largest = geoms.iter().map(|g| 2.0 * g.radius).fold(1.0, f64::max);
    let radius = p.spread * largest * (geoms.len() as f64).sqrt() * 0.5;
    let mut drop_redraws = 0;
    let (placed, removed) = match (&p.drop, p.upright) {
        (Some(d), _) => {
            let drop = super::physics::drop_placement(rng, &geoms, p.spread, d);
            drop_redraws = drop.redraws;
            (drop.placed, drop.removed)
        }
        (None, Some(half)) => {
            let placed = place_upright(rng, &geoms, half, UPRIGHT_SPACING_MM, UPRIGHT_TRIES);
            let removed = (geoms.len() - placed.len()) as u32;
            (placed, removed)
        }
        (None, None) if p.on_plane => (place_on_plane(rng, &geoms, radius, 50), 0),
        (None, None) => (place_floating(rng, &geoms, radius, 0.0, 50), 0),
    };
    let mut objects = Vec::with_capacity(placed.len());
    let mut extent = 0f64;
    let mut centre = DVec3::ZERO;
    for (k, pose) in &placed {
        let (object, distractor) = chosen[*k];
        let material = Material {
            base_color: jitter(rng, [1.0; 3], p.base_color_jitter),
            roughness: rng.range(p.roughness) as f32,
            metallic: rng.range(p.metallic) as f32,
        };
        let c = pose.apply(geoms[*k].centre);
        centre += c;
        extent = extent.max(c.length() + geoms[*k].radius);
        objects.push(PlacedObject {
            object,
            distractor,
            model_to_world: *pose,
            material,
        });
    }
    if !objects.is_empty() {
        centre /= objects.len() as f64;
    }
    let (views, unchecked_views, occlusion) = match &p.view_rules {
        None => (
            (0..p.views)
                .map(|_| sample_view(rng, centre, p.camera_distance, p.elevation_deg, p.roll_deg))
                .collect(),
            0,
            (0, 0),
        ),
        Some(rules) => {
            let by_keypoints = rules.occlusion.is_some_and(|o| o.by_keypoints);
            let scene = view_scene(&objects, targets, distractors, by_keypoints);
            let v = rules.sample_views(rng, p, &scene, centre);
            (v.views, v.unchecked, v.occlusion)
        }
    };
    let n_lights = rng.int(p.key_lights);
    let lights = (0..n_lights)
        .map(|_| {
            let el = rng.range(p.light_elevation_deg).to_radians();
            let az = rng.range([0.0, std::f64::consts::TAU]);
            KeyLight {
                direction: DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()),
                colour: jitter(rng, [1.0, 0.97, 0.92], 0.05),
                intensity: rng.range(p.light_intensity) as f32 / n_lights as f32,
            }
        })
        .collect();
    let sky = Sky {
        zenith: jitter(rng, [0.35, 0.5, 0.8], 0.2),
        horizon: jitter(rng, [0.85, 0.85, 0.82], 0.1),
        ground: jitter(rng, [0.3, 0.27, 0.24], 0.2),
        intensity: rng.range(p.environment) as f32,
    };
    let plane = p.on_plane.then(|| {
        if p.material_sets > 0 {
            PlaneTexture::Material {
                index: (rng.next_u64() % p.material_sets as u64) as usize,
            }
        } else if p.background_images > 0 {
            PlaneTexture::Image {
                index: (rng.next_u64() % p.background_images as u64) as usize,
            }
        } else {
            PlaneTexture::Procedural {
                seed: rng.next_u64(),
            }
        }
    });
    // Drawn last, so that scenes lit by the procedural sky draw what they drew before maps existed.
    let environment = (p.environment_maps > 0).then(|| EnvironmentChoice {
        index: (rng.next_u64() % p.environment_maps as u64) as usize,
        yaw: rng.range(p.environment_yaw_deg).to_radians(),
    });
    let extent = extent.max(1.0);
    let room = p.room.then(|| {
        let eyes: Vec<DVec3> = views
            .iter()
            .map(|v: &Pose| v.camera_centre_in_model())
            .collect();
        let sets = p.material_sets;
        let texture = move |rng: &mut SceneRng| match sets {
            0 => PlaneTexture::Procedural {
                seed: rng.next_u64(),
            },
            n => PlaneTexture::Material {
                index: (rng.next_u64() % n as u64) as usize,
            },
        };
        match &p.room_lighting {
            Some(l) => sample_room_lit(rng, l, texture),
            None => sample_room(rng, &eyes, extent, p.light_intensity, texture),
        }
    });
    SampledScene {
        objects,
        views,
        lights,
        sky,
        plane,
        extent,
        environment,
        room,
        removed,
        drop_redraws,
        redraws: 0,
        unchecked_views,
        occlusion_scored: occlusion,
    }
}

/// The placed objects as the camera rules see them.
/// The scene as the view rules see it; `keypoints`: give the targets their scoring keypoints
/// (`scene.occlusion.by: "keypoints"`).
fn view_scene<'a>(
    objects: &[PlacedObject],
    targets: &[&'a PlacementGeometry],
    distractors: &[&'a PlacementGeometry],
    keypoints: bool,
) -> ViewScene<'a> {
    let geom = |o: &PlacedObject| {
        if o.distractor {
            distractors[o.object]
        } else {
            targets[o.object]
        }
    };
    ViewScene {
        objects: objects
            .iter()
            .map(|o| {
                let g = geom(o);
                ScoredObject {
                    bvh: &g.bvh,
                    pose: o.model_to_world,
                    centre: o.model_to_world.apply(g.centre),
                    radius: g.radius,
                    target: !o.distractor,
                    keypoints: if keypoints && !o.distractor {
                        g.scoring_keypoints()
                    } else {
                        &[]
                    },
                }
            })
            .collect(),
        target_centres: objects
            .iter()
            .filter(|o| !o.distractor)
            .map(|o| {
                let (lo, hi) = geom(o).mesh.bbox();
                o.model_to_world.apply(0.5 * (lo + hi))
            })
            .collect(),
    }
}

/// `main_lm_upright.py`'s `sample_poses_on_surface(..., min_distance=0.01, max_distance=0.2)` and its
/// default `max_tries=100`.
const UPRIGHT_SPACING_MM: [f64; 2] = [10.0, 200.0];
const UPRIGHT_TRIES: u32 = 100;
