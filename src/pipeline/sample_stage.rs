//! The sample stage (CPU only): scene `index` of a job drawn from `(seed, index)` — objects, poses,
//! materials, lights, views — and what lies behind it (a textured ground plane or a background image).
//! The render stage turns a [`SceneSample`] into images; nothing here touches the GPU, so a test can
//! sample scenes without an adapter.

use crate::pipeline::gpu_scene::PLANE_HALF_MM;
use crate::pipeline::spec::{JobSpec, Placement};
use crate::render::lighting::KeyLight;
use crate::render::sun_extraction::ExtractedLight;
use crate::scene::physics::{Floor, SceneDrop};
use crate::scene::placement::PlacementGeometry;
use crate::scene::rng::SceneRng;
use crate::scene::sample::{sample_scene, PlaneTexture, SampledScene, SceneParams};
use rayon::prelude::*;

/// What a floating scene's background shows, or the ground plane's texture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Backdrop {
    /// Objects rest on a ground plane with this texture.
    Plane(PlaneTexture),
    /// Floating objects in front of the user's background image `index`.
    Image { index: usize },
    /// Floating objects in front of a procedural texture drawn from `seed`.
    Procedural { seed: u64 },
    /// Floating objects in front of the scene's environment map (no user background images).
    Environment,
}

/// One sampled scene: its index, the sample, and the order objects are drawn in (targets first, so the
/// geometry pass annotates exactly them).
#[derive(Debug, Clone)]
pub struct SceneSample {
    pub index: u64,
    pub scene: SampledScene,
    /// Indices into `scene.objects`: the targets, then the distractors.
    pub order: Vec<usize>,
    pub n_targets: usize,
    pub backdrop: Backdrop,
}

/// Samples the scenes of one job.
pub struct SceneSampler {
    seed: u64,
    params: SceneParams,
    targets: Vec<PlacementGeometry>,
    distractors: Vec<PlacementGeometry>,
    /// Each environment map's extracted light (map frame), in the job's map order.
    map_lights: Vec<Option<ExtractedLight>>,
}

impl SceneSampler {
    /// `targets` and `distractors` are the meshes placement uses (in spec order); `backgrounds` the
    /// number of the user's background images.
    #[cfg(test)]
    pub fn new(
        spec: &JobSpec,
        targets: Vec<std::sync::Arc<crate::objects::Mesh>>,
        distractors: Vec<std::sync::Arc<crate::objects::Mesh>>,
        backgrounds: usize,
    ) -> SceneSampler {
        let camera = spec.resolve_camera(std::path::Path::new(".")).unwrap();
        Self::with_materials(spec, &camera, targets, distractors, backgrounds, 0)
    }

    /// [`SceneSampler::new`] with `material_sets` PBR material sets for the plane.
    pub fn with_materials(
        spec: &JobSpec,
        camera: &crate::geometry::Camera,
        targets: Vec<std::sync::Arc<crate::objects::Mesh>>,
        distractors: Vec<std::sync::Arc<crate::objects::Mesh>>,
        backgrounds: usize,
        material_sets: usize,
    ) -> SceneSampler {
        // The drop's colliders, once per mesh per job (a decomposition takes about a second per model);
        // other placements build none.
        let collider = (spec.scene.placement == Placement::Drop)
            .then(|| spec.scene.collider.unwrap_or_default());
        let geometry = |meshes: Vec<std::sync::Arc<crate::objects::Mesh>>| {
            meshes
                .into_par_iter()
                .map(|m| {
                    let g = PlacementGeometry::new(m);
                    match collider {
                        Some(kind) => g.with_collider(kind),
                        None => g,
                    }
                })
                .collect::<Vec<_>>()
        };
        SceneSampler {
            seed: spec.seed,
            params: SceneParams {
                material_sets,
                ..scene_params(spec, camera, backgrounds)
            },
            targets: geometry(targets),
            distractors: geometry(distractors),
            map_lights: Vec::new(),
        }
    }

    /// Scenes are lit by environment maps with these extracted lights (one per map, in the job's
    /// order): each scene draws a map and a yaw, and the map's light, turned by the yaw, shines first.
    pub fn with_environment_maps(mut self, lights: Vec<Option<ExtractedLight>>) -> SceneSampler {
        self.params.environment_maps = lights.len();
        self.map_lights = lights;
        self
    }

    /// Scene `index`: the same for every process and every order of calls.
    pub fn sample(&self, index: u64) -> SceneSample {
        let mut rng = SceneRng::new(self.seed, index);
        let tg: Vec<&PlacementGeometry> = self.targets.iter().collect();
        let dg: Vec<&PlacementGeometry> = self.distractors.iter().collect();
        let mut scene = sample_scene(&mut rng, &self.params, &tg, &dg);
        // A scene whose views failed the obstacle-in-view check is drawn again, from where its
        // stream stands, up to SCENE_REDRAWS times; the last draw is kept either way.
        let mut redraws = 0;
        let mut drop_redraws = scene.drop_redraws;
        while scene.unchecked_views > 0 && redraws < SCENE_REDRAWS {
            redraws += 1;
            scene = sample_scene(&mut rng, &self.params, &tg, &dg);
            drop_redraws += scene.drop_redraws;
        }
        scene.redraws = redraws;
        scene.drop_redraws = drop_redraws;
        if let Some(env) = scene.environment {
            if let Some(l) = self.map_lights[env.index] {
                scene
                    .lights
                    .insert(0, map_light(&l, env.yaw, scene.sky.intensity));
            }
        }
        let targets = (0..scene.objects.len()).filter(|&k| !scene.objects[k].distractor);
        let distractors = (0..scene.objects.len()).filter(|&k| scene.objects[k].distractor);
        let order: Vec<usize> = targets.chain(distractors).collect();
        let n_targets = scene.objects.iter().filter(|o| !o.distractor).count();
        let backdrop = match scene.plane {
            Some(tex) => Backdrop::Plane(tex),
            None => {
                let images = self.params.background_images;
                let which = (rng.next_u64() % images.max(1) as u64) as usize;
                if images == 0 {
                    Backdrop::Procedural {
                        seed: rng.next_u64(),
                    }
                } else {
                    Backdrop::Image { index: which }
                }
            }
        };
        // The map is the background where the user gave no images (the texture's draw is kept, so
        // that the scene's stream is the same with and without maps).
        let backdrop = match backdrop {
            Backdrop::Procedural { .. } if scene.environment.is_some() => Backdrop::Environment,
            b => b,
        };
        SceneSample {
            index,
            scene,
            order,
            n_targets,
            backdrop,
        }
    }
}

/// Scenes sampled ahead of the renderer at once: one per thread of the pool, so that a GPU machine's
/// cores drop the next scenes' piles while the GPU renders this one's views.
pub fn lookahead() -> usize {
    rayon::current_num_threads().max(1)
}

impl SceneSampler {
    /// The scenes `indices` (each with a tag, its shard), sampled `lookahead` at a time, each on its
    /// own thread, and handed to `take` in the order given as soon as each is ready: a sliding window,
    /// so a slow scene holds back only the scenes after it. Each scene is a function of its index
    /// alone ([`SceneSampler::sample`]): the window changes when a scene is ready, never what it is.
    /// `take` returning false stops the sampling (the scenes in flight are finished and dropped).
    pub fn sample_in_order<T: Copy>(
        &self,
        indices: &[(T, u64)],
        lookahead: usize,
        mut take: impl FnMut(T, SceneSample) -> bool,
    ) {
        std::thread::scope(|threads| {
            let mut in_flight = std::collections::VecDeque::new();
            let mut next = indices.iter();
            loop {
                while in_flight.len() < lookahead.max(1) {
                    let Some(&(tag, index)) = next.next() else {
                        break;
                    };
                    in_flight.push_back((tag, threads.spawn(move || self.sample(index))));
                }
                let Some((tag, scene)) = in_flight.pop_front() else {
                    return;
                };
                let scene = scene
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
                if !take(tag, scene) {
                    return;
                }
            }
        })
    }
}

/// A map's extracted light in the world: its direction turned by the scene's yaw, its irradiance
/// scaled by the scene's environment intensity (as the map's image-based lighting is).
fn map_light(l: &ExtractedLight, yaw: f64, intensity: f32) -> KeyLight {
    let d = glam::DQuat::from_rotation_z(yaw) * l.direction;
    let lum = crate::render::environment_map::luminance(l.irradiance).max(1e-12) as f32;
    KeyLight {
        direction: d,
        colour: l.irradiance.map(|c| c / lum),
        intensity: lum * intensity,
    }
}

/// Redraws of a scene whose views fail the obstacle-in-view check.
pub const SCENE_REDRAWS: u32 = 5;

/// The scene sampler's parameters from the spec.
fn scene_params(
    spec: &JobSpec,
    camera: &crate::geometry::Camera,
    backgrounds: usize,
) -> SceneParams {
    let sc = &spec.scene;
    let room_lighting = sc.room.as_ref().map(|r| r.lighting());
    let in_room = match sc.placement {
        Placement::Room => true,
        Placement::Drop | Placement::Upright => room_lighting.is_some(),
        _ => false,
    };
    let floor = match &room_lighting {
        Some(l) if in_room => Floor {
            half_mm: l.half_size,
            walls_mm: Some(2.0 * l.half_size),
        },
        _ => Floor {
            half_mm: PLANE_HALF_MM,
            walls_mm: None,
        },
    };
    let rules =
        sc.poi_objects.is_some() || sc.min_view_distance.is_some() || sc.occlusion.is_some();
    let view_rules = rules.then(|| crate::scene::views::ViewRules {
        camera: *camera,
        poi_objects: sc.poi_objects,
        min_view_distance_mm: sc.min_view_distance,
        occlusion: sc
            .occlusion
            .as_ref()
            .map(|o| crate::scene::occlusion::OcclusionTarget {
                range: o.visib_fract,
                fraction: o.fraction,
                candidates: o.candidates,
                by_keypoints: o.by == crate::pipeline::spec::occlusion::OcclusionMeasure::Keypoints,
            }),
    });
    SceneParams {
        upright: (sc.placement == Placement::Upright)
            .then(|| sc.placement_box_mm.map_or(400.0, |b| b[1])),
        room_lighting: room_lighting.filter(|_| in_room),
        view_rules,
        objects_per_scene: spec.counts.objects_per_scene,
        distractors_per_scene: spec.counts.distractors_per_scene,
        views: spec.counts.views_per_scene,
        on_plane: spec.scene.placement != Placement::Floating,
        room: in_room,
        drop: (sc.placement == Placement::Drop).then(|| SceneDrop {
            settings: sc.physics.clone().unwrap_or_default().drop_settings(),
            floor,
            start_half_mm: sc.placement_box_mm,
        }),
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
        environment_maps: 0,
        environment_yaw_deg: spec.lights.environment_yaw_deg,
        material_sets: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;
    use std::sync::Arc;

    fn spec() -> JobSpec {
        JobSpec::from_json(
            br#"{"objects": [{"builtin": "mug"}, {"builtin": "brick"}], "camera": {"preset": "lm"},
                 "distractors": [{"builtin": "sphere"}],
                 "counts": {"images": 8, "views_per_scene": 2, "objects_per_scene": [2, 2],
                            "distractors_per_scene": [1, 1]},
                 "seed": 5}"#,
        )
        .unwrap()
    }

    #[test]
    fn a_scene_is_a_function_of_seed_and_index_and_targets_come_first() {
        let meshes = |b: &[Builtin]| b.iter().map(|b| Arc::new(b.mesh())).collect::<Vec<_>>();
        let s = SceneSampler::new(
            &spec(),
            meshes(&[Builtin::Mug, Builtin::Brick]),
            meshes(&[Builtin::Sphere]),
            0,
        );
        let (a, b, other) = (s.sample(3), s.sample(3), s.sample(4));
        assert_eq!(a.order, b.order);
        assert_eq!(a.backdrop, b.backdrop);
        assert_eq!(a.scene.views, b.scene.views);
        assert_ne!(a.scene.views, other.scene.views);
        assert_eq!(a.n_targets, 2);
        assert_eq!(a.order.len(), 3);
        for (k, &i) in a.order.iter().enumerate() {
            assert_eq!(a.scene.objects[i].distractor, k >= a.n_targets);
        }
    }

    #[test]
    fn a_maps_light_shines_first_turned_by_the_scenes_yaw_and_the_map_is_the_background() {
        let meshes = |b: &[Builtin]| b.iter().map(|b| Arc::new(b.mesh())).collect::<Vec<_>>();
        let mut spec = spec();
        spec.scene.placement = Placement::Floating;
        let plain = SceneSampler::new(
            &spec,
            meshes(&[Builtin::Mug, Builtin::Brick]),
            meshes(&[Builtin::Sphere]),
            0,
        );
        let sun = ExtractedLight {
            direction: glam::DVec3::new(1.0, 0.0, 1.0).normalize(),
            irradiance: [3.0, 3.0, 3.0],
            solid_angle: 0.001,
            share: 0.5,
        };
        let lit = SceneSampler::new(
            &spec,
            meshes(&[Builtin::Mug, Builtin::Brick]),
            meshes(&[Builtin::Sphere]),
            0,
        )
        .with_environment_maps(vec![None, Some(sun)]);
        let mut seen = [false; 2];
        for index in 0..16 {
            let (a, b) = (plain.sample(index), lit.sample(index));
            // The map's draws come last: the rest of the scene is the same.
            assert_eq!(a.scene.views, b.scene.views);
            assert!(a.scene.environment.is_none());
            let env = b.scene.environment.expect("a map");
            assert_eq!(b.backdrop, Backdrop::Environment);
            seen[env.index] = true;
            let key = a.scene.lights.len();
            match env.index {
                0 => assert_eq!(b.scene.lights.len(), key),
                _ => {
                    assert_eq!(b.scene.lights.len(), key + 1);
                    let l = b.scene.lights[0];
                    let want = glam::DQuat::from_rotation_z(env.yaw) * sun.direction;
                    assert!(l.direction.angle_between(want) < 1e-9);
                    assert!((l.intensity - 3.0 * b.scene.sky.intensity).abs() < 1e-4);
                }
            }
        }
        assert_eq!(seen, [true, true]);
    }

    fn recipe_spec(recipe: &str, extra: &str) -> JobSpec {
        JobSpec::from_json(
            format!(
                r#"{{"objects": [{{"builtin": "mug"}}, {{"builtin": "brick"}}, {{"builtin": "can"}}],
                    "distractors": [{{"builtin": "sphere"}}, {{"builtin": "spool"}}],
                    "camera": {{"preset": "lm"}}, "counts": {{"images": 50}},
                    "scene": {{"recipe": "{recipe}"{extra}}}, "seed": 3}}"#
            )
            .as_bytes(),
        )
        .unwrap()
    }

    fn builtin_sampler(spec: &JobSpec) -> SceneSampler {
        let meshes = |b: &[Builtin]| b.iter().map(|b| Arc::new(b.mesh())).collect::<Vec<_>>();
        SceneSampler::new(
            spec,
            meshes(&[Builtin::Mug, Builtin::Brick, Builtin::Can]),
            meshes(&[Builtin::Sphere, Builtin::Spool]),
            0,
        )
    }

    /// `bop_lm_upright`: 15 targets and 9 distractors upright on the floor of a 4 m room, 25 views,
    /// and every kept view passes BlenderProc's proximity rule, checked by brute force (every ray of
    /// the 10 x 10 grid against every triangle of every object).
    #[test]
    fn the_lm_upright_recipe_stands_objects_up_and_keeps_every_view_clear() {
        let spec = recipe_spec("bop_lm_upright", "");
        assert_eq!(spec.counts.views_per_scene, 25);
        assert_eq!(spec.scene.placement, Placement::Upright);
        let camera = spec.resolve_camera(std::path::Path::new(".")).unwrap();
        let sampler = builtin_sampler(&spec);
        let meshes = [Builtin::Mug, Builtin::Brick, Builtin::Can];
        let others = [Builtin::Sphere, Builtin::Spool];
        for index in 0..2 {
            let s = sampler.sample(index);
            let sc = &s.scene;
            assert_eq!(sc.views.len(), 25);
            assert_eq!(sc.objects.len() + sc.removed as usize, 24);
            let room = sc.room.as_ref().expect("a room");
            assert_eq!(room.half_size, 2000.0);
            for o in &sc.objects {
                // Upright: the model's z axis is the world's.
                assert!((o.model_to_world.r * glam::DVec3::Z - glam::DVec3::Z).length() < 1e-9);
                assert!(o.model_to_world.t.x.abs() <= 400.0 && o.model_to_world.t.y.abs() <= 400.0);
            }
            if sc.unchecked_views > 0 {
                continue;
            }
            let rays = crate::scene::views::check_rays(&camera, 10);
            for view in &sc.views {
                let eye = view.camera_centre_in_model();
                for d in &rays {
                    let dir = view.r.transpose() * *d;
                    for o in &sc.objects {
                        let m = if o.distractor {
                            others[o.object].mesh()
                        } else {
                            meshes[o.object].mesh()
                        };
                        let world: Vec<glam::DVec3> = m
                            .positions
                            .iter()
                            .map(|p| o.model_to_world.apply(*p))
                            .collect();
                        let hit = crate::raytrace::triangle::closest_brute_force(
                            &world,
                            &m.triangles,
                            eye,
                            dir,
                            0.0,
                        );
                        assert!(
                            hit.is_none_or(|(t, _)| t >= 300.0),
                            "a view with an object at {hit:?}"
                        );
                    }
                }
            }
        }
    }

    /// `bop_ycbv` with an occlusion target: the scene drops 27 objects in the room (walls keep them in),
    /// and the chosen views' scored share of occluded targets reaches the target where a plain draw
    /// of the same scene does not.
    #[test]
    fn the_ycbv_recipe_drops_objects_in_the_room_and_occlusion_views_raise_the_occluded_share() {
        let plain = recipe_spec(
            "bop_ycbv",
            r#", "occlusion": {"visib_fract": [0.1, 0.7], "fraction": 0.0}"#,
        );
        let aimed = recipe_spec(
            "bop_ycbv",
            r#", "occlusion": {"visib_fract": [0.1, 0.7], "fraction": 0.6}"#,
        );
        assert_eq!(plain.scene.placement, Placement::Drop);
        let (a, b) = (
            builtin_sampler(&plain).sample(0),
            builtin_sampler(&aimed).sample(0),
        );
        // The same objects, dropped the same way (views are drawn after).
        assert_eq!(a.scene.objects.len(), b.scene.objects.len());
        assert_eq!(a.scene.objects.len() + a.scene.removed as usize, 27);
        for o in &a.scene.objects {
            assert!(o.model_to_world.t.x.abs() < 2000.0 && o.model_to_world.t.y.abs() < 2000.0);
        }
        let share = |s: &SceneSample| {
            s.scene.occlusion_scored.0 as f64 / s.scene.occlusion_scored.1.max(1) as f64
        };
        assert!(
            share(&b) >= 0.6 || share(&b) > share(&a) + 0.2,
            "{} vs {}",
            share(&b),
            share(&a)
        );
        assert!(share(&b) > share(&a), "{} vs {}", share(&b), share(&a));
    }
}
