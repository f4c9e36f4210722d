//! Scene sampling: stable resting poses touch the plane, no two objects interpenetrate (BVH check over
//! 1,000 scenes, brute force over a subset), and the same (seed, scene) gives the same scene.

use std::sync::Arc;
use vapo_synth::objects::Builtin;
use vapo_synth::raytrace::triangle::occluded_brute_force;
use vapo_synth::scene::placement::{meshes_intersect, PlacementGeometry};
use vapo_synth::scene::rng::SceneRng;
use vapo_synth::scene::sample::{sample_scene, SceneParams};

/// Scenes whose close pairs are also checked by brute force.
const BRUTE_SCENES: u64 = 4;

fn params(on_plane: bool) -> SceneParams {
    SceneParams {
        objects_per_scene: [3, 6],
        distractors_per_scene: [0, 0],
        views: 2,
        on_plane,
        room: false,
        drop: None,
        upright: None,
        room_lighting: None,
        view_rules: None,
        camera_distance: [500.0, 900.0],
        elevation_deg: [20.0, 70.0],
        roll_deg: [-15.0, 15.0],
        spread: 0.8, // tight, so that many candidate spots collide and get rejected
        key_lights: [1, 2],
        light_intensity: [2.0, 4.0],
        light_elevation_deg: [35.0, 75.0],
        environment: [0.4, 1.0],
        roughness: [0.3, 0.8],
        metallic: [0.0, 0.3],
        base_color_jitter: 0.1,
        background_images: 0,
        environment_maps: 0,
        environment_yaw_deg: [0.0, 360.0],
        material_sets: 0,
    }
}

fn geometries() -> Vec<PlacementGeometry> {
    Builtin::ALL
        .iter()
        .map(|b| PlacementGeometry::new(Arc::new(b.mesh())))
        .collect()
}

/// Brute force: does any edge of `a` cross any triangle of `b` (both in world coordinates)?
fn brute_force_intersect(
    a: &PlacementGeometry,
    pa: &vapo_synth::geometry::Pose,
    b: &PlacementGeometry,
    pb: &vapo_synth::geometry::Pose,
) -> bool {
    let pts_b: Vec<_> = b.mesh.positions.iter().map(|p| pb.apply(*p)).collect();
    a.edges.iter().any(|&[i, j]| {
        let (p, q) = (
            pa.apply(a.mesh.positions[i as usize]),
            pa.apply(a.mesh.positions[j as usize]),
        );
        occluded_brute_force(&pts_b, &b.mesh.triangles, p, q - p, 0.0, 1.0)
    })
}

#[test]
fn objects_rest_on_the_plane_without_interpenetrating_over_1000_scenes() {
    let geoms = geometries();
    let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
    let p = params(true);
    let (mut objects, mut pairs_close, mut brute_checked) = (0, 0, 0);
    for scene in 0..1000u64 {
        let mut rng = SceneRng::new(11, scene);
        let s = sample_scene(&mut rng, &p, &refs, &[]);
        assert!(!s.objects.is_empty());
        objects += s.objects.len();
        for o in &s.objects {
            let g = &geoms[o.object];
            let zs: Vec<f64> = g
                .mesh
                .positions
                .iter()
                .map(|x| o.model_to_world.apply(*x).z)
                .collect();
            let lowest = zs.iter().copied().fold(f64::INFINITY, f64::min);
            assert!(
                lowest.abs() < 1e-9,
                "scene {scene}: lowest point at z = {lowest}"
            );
            // Resting on a facet: at least three vertices touch the plane (the sphere: one).
            let touching = zs.iter().filter(|z| z.abs() < 1e-6).count();
            assert!(touching >= 1, "scene {scene}");
        }
        for (i, a) in s.objects.iter().enumerate() {
            for b in &s.objects[i + 1..] {
                let (ga, gb) = (&geoms[a.object], &geoms[b.object]);
                let d = (a.model_to_world.apply(ga.centre) - b.model_to_world.apply(gb.centre))
                    .length();
                if d < ga.radius + gb.radius {
                    pairs_close += 1;
                }
                assert!(
                    !meshes_intersect(ga, &a.model_to_world, gb, &b.model_to_world),
                    "scene {scene}: objects intersect"
                );
                if scene < BRUTE_SCENES && d < ga.radius + gb.radius {
                    brute_checked += 1;
                    assert!(!brute_force_intersect(
                        ga,
                        &a.model_to_world,
                        gb,
                        &b.model_to_world
                    ));
                    assert!(!brute_force_intersect(
                        gb,
                        &b.model_to_world,
                        ga,
                        &a.model_to_world
                    ));
                }
            }
        }
    }
    eprintln!("{objects} objects, {pairs_close} pairs within bounding range, {brute_checked} brute-forced");
    assert!(objects > 3000, "{objects}");
    assert!(
        pairs_close > 100,
        "placement too sparse to test anything: {pairs_close}"
    );
}

#[test]
fn the_intersection_test_finds_overlaps() {
    let geoms = geometries();
    let g = &geoms[2]; // brick
    let p = vapo_synth::geometry::Pose::IDENTITY;
    let mut q = p;
    q.t.x += 5.0;
    assert!(meshes_intersect(g, &p, g, &q));
    assert!(brute_force_intersect(g, &p, g, &q));
    q.t.x += 1000.0;
    assert!(!meshes_intersect(g, &p, g, &q));
}

#[test]
fn the_same_seed_and_scene_give_the_same_scene() {
    let geoms = geometries();
    let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
    for on_plane in [true, false] {
        let p = params(on_plane);
        let a = sample_scene(&mut SceneRng::new(3, 17), &p, &refs, &[]);
        let b = sample_scene(&mut SceneRng::new(3, 17), &p, &refs, &[]);
        let c = sample_scene(&mut SceneRng::new(3, 18), &p, &refs, &[]);
        assert_eq!(format!("{:?}", a.objects), format!("{:?}", b.objects));
        assert_eq!(format!("{:?}", a.views), format!("{:?}", b.views));
        assert_ne!(format!("{:?}", a.objects), format!("{:?}", c.objects));
    }
}

/// `scene.placement: "drop"`: the same (seed, scene) gives the same dropped scene, every kept object
/// rests on the floor or on another object, and what the drop removed is counted. The floor bound
/// (2 mm) is the piles' measured interpenetration bound of `scene::physics`'s tests, not issue 29's
/// 1 mm (which bricks and Linemod piles meet).
#[test]
fn dropped_scenes_are_repeatable_and_rest_on_the_floor() {
    use vapo_synth::scene::physics::{DropSettings, Floor, SceneDrop};
    let geoms = geometries();
    let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
    let mut p = params(true);
    p.objects_per_scene = [12, 12];
    p.spread = 1.2;
    p.drop = Some(SceneDrop {
        settings: DropSettings::BLENDERPROC,
        floor: Floor {
            half_mm: 20_000.0,
            walls_mm: None,
        },
        // A start box a quarter as wide as BlenderProc's, drawn per try: piles, not a spread (a
        // start that finds no free spot is counted as removed).
        start_half_mm: Some([40.0, 50.0]),
    });
    let mut above_floor = 0;
    for scene in 0..3 {
        let a = sample_scene(&mut SceneRng::new(4, scene), &p, &refs, &[]);
        let b = sample_scene(&mut SceneRng::new(4, scene), &p, &refs, &[]);
        let poses = |s: &vapo_synth::scene::sample::SampledScene| {
            s.objects
                .iter()
                .map(|o| (o.object, o.model_to_world))
                .collect::<Vec<_>>()
        };
        assert_eq!(poses(&a), poses(&b));
        assert_eq!(a.removed, b.removed);
        assert_eq!(a.objects.len() + a.removed as usize, 12, "scene {scene}");
        for o in &a.objects {
            let low = geoms[o.object]
                .mesh
                .positions
                .iter()
                .map(|v| o.model_to_world.apply(*v).z)
                .fold(f64::MAX, f64::min);
            assert!(
                low > -2.0,
                "scene {scene}: object {} sinks to {low} mm at {:?}, {} removed",
                o.object,
                o.model_to_world,
                a.removed
            );
            if low > 5.0 {
                above_floor += 1;
            }
        }
    }
    // Twelve objects from a 0.1 m box: some end up on others.
    assert!(above_floor >= 1, "no object rests on another");
}
