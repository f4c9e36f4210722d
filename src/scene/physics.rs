//! The rigid-body drop (rapier3d), as BlenderProc's BOP-challenge scripts drop objects into a scene:
//! objects start above the floor with uniform random rotations and no overlap, fall under gravity onto
//! a static floor (and walls), and are simulated until at rest by BlenderProc's rule (at least
//! `min_time_s`, at most `max_time_s`, checked every `check_interval_s`: no object moved more than
//! `rest_distance_m` or turned more than `rest_angle_rad` over the last interval). An object that
//! leaves the floor area or never comes to rest is removed and reported, never silently kept.
//!
//! Units: the scene is in millimetres, z up, the floor the plane z = 0; rapier runs in metres and
//! seconds (its tolerances are tuned for metres), single-threaded with its `enhanced-determinism`
//! feature, so the same inputs give the same poses bit for bit on every machine and thread count.
//!
//! Colliders are convex hulls of the meshes (BlenderProc's default `CONVEX_HULL`); the floor is a box
//! whose top face is z = 0.

use crate::geometry::Pose;
use glam::{DMat3, DQuat, DVec3};
use rapier3d::prelude as rp;

/// Millimetres per metre.
const MM: f64 = 1000.0;

/// How far two colliders may overlap at a resting contact (m).
const ALLOWED_OVERLAP_M: f64 = 0.0005;

/// Bullet's clamp of a contact's combined friction (`MAX_FRICTION` in `btManifoldResult.cpp`).
pub const MAX_COMBINED_FRICTION: f64 = 10.0;

/// The settings of a drop. [`DropSettings::BLENDERPROC`] holds the BOP-challenge scripts' values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropSettings {
    /// One frame (s): BlenderProc steps Blender's rigid-body world at 24 frames per second.
    pub time_step_s: f64,
    /// Physics steps per frame (`substeps_per_frame` = 20 in the BOP scripts).
    pub substeps: u32,
    /// Constraint solver iterations per step (`solver_iters` = 25).
    pub solver_iterations: u32,
    /// Friction coefficient of every object and of the floor (`friction` = 100). Bullet (Blender's
    /// engine) multiplies the two coefficients of a contact and clamps the product to
    /// [`MAX_COMBINED_FRICTION`]; each collider here gets `min(friction, √10)` and rapier multiplies
    /// them, so every contact has Bullet's friction.
    pub friction: f64,
    /// Fraction of linear / angular velocity lost per second, Blender's damping (`0.99`); converted to
    /// rapier's coefficient `c` with `(1 - d)^t = exp(-c t)`.
    pub linear_damping: f64,
    pub angular_damping: f64,
    /// Mass of every object (`mass` = 1.0 kg).
    pub mass_kg: f64,
    /// BlenderProc's `min_simulation_time`, `max_simulation_time` and `check_object_interval` (s).
    pub min_time_s: f64,
    pub max_time_s: f64,
    pub check_interval_s: f64,
    /// `object_stopped_location_threshold` (m) and `object_stopped_rotation_threshold` (rad).
    pub rest_distance_m: f64,
    pub rest_angle_rad: f64,
}

impl DropSettings {
    /// BlenderProc's `examples/datasets/bop_challenge/main_*_random.py`: `enable_rigidbody(True,
    /// mass=1.0, friction=100.0, linear_damping=0.99, angular_damping=0.99)` and
    /// `simulate_physics_and_fix_final_poses(min_simulation_time=3, max_simulation_time=10,
    /// check_object_interval=1, substeps_per_frame=20, solver_iters=25)` with its default stop
    /// thresholds (1 cm, 0.1 rad).
    pub const BLENDERPROC: DropSettings = DropSettings {
        time_step_s: 1.0 / 24.0,
        substeps: 20,
        solver_iterations: 25,
        friction: 100.0,
        linear_damping: 0.99,
        angular_damping: 0.99,
        mass_kg: 1.0,
        min_time_s: 3.0,
        max_time_s: 10.0,
        check_interval_s: 1.0,
        rest_distance_m: 0.01,
        rest_angle_rad: 0.1,
    };

    /// The physics step (s).
    pub fn step_s(&self) -> f64 {
        self.time_step_s / self.substeps.max(1) as f64
    }
}

/// rapier's damping coefficient for Blender's "fraction of velocity lost per second".
fn damping_coefficient(fraction_per_second: f64) -> f64 {
    -(1.0 - fraction_per_second.clamp(0.0, 1.0 - 1e-9)).ln()
}

/// One object to drop: the points of its collider (model frame, mm; their convex hull is the shape)
/// and its pose at the start.
#[derive(Debug, Clone)]
pub struct DropBody<'a> {
    pub points: &'a [DVec3],
    pub start: Pose,
}

/// Why an object was taken out of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Removal {
    /// Its centre left the floor area (fell off the edge).
    LeftFloor,
    /// Still moving at `max_time_s`.
    NeverRested,
    /// Its points have no convex hull (fewer than four points off one plane).
    NoCollider,
}

/// The end of a drop: each object's final pose, or why it was removed.
#[derive(Debug, Clone, PartialEq)]
pub struct DropOutcome {
    pub poses: Vec<Result<Pose, Removal>>,
    /// Simulated time (s).
    pub simulated_s: f64,
}

/// Tries per object for a free start (BlenderProc's `max_tries` is 1000 with a cheaper test; the
/// exact mesh test here costs more, and a box too small for the objects should fail fast).
const START_ATTEMPTS: u32 = 200;

/// A scene's drop: the settings and the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneDrop {
    pub settings: DropSettings,
    pub floor: Floor,
}

/// Places `geoms` by a drop (`scene.placement: "drop"`): start poses in BlenderProc's box (the BOP
/// scripts' `[-0.2, -0.2, 0]..[0.2, 0.2, 0.6]` m, its width scaled by `spread / 1.2`, raised by half
/// the largest object so that none starts in the floor), then [`drop_bodies`]. Returns (index into
/// `geoms`, model-to-world pose) of the objects kept, and how many were removed (no free start, off
/// the floor, or never at rest).
pub fn drop_placement(
    rng: &mut crate::scene::rng::SceneRng,
    geoms: &[&crate::scene::placement::PlacementGeometry],
    spread: f64,
    d: &SceneDrop,
) -> (Vec<(usize, Pose)>, u32) {
    let largest = geoms.iter().map(|g| g.radius).fold(0.0, f64::max);
    let half = 200.0 * spread / 1.2;
    let starts = start_poses(
        rng,
        geoms,
        DVec3::new(-half, -half, largest),
        DVec3::new(half, half, largest + 600.0),
        START_ATTEMPTS,
    );
    let bodies: Vec<DropBody> = starts
        .iter()
        .map(|&(k, start)| DropBody {
            points: &geoms[k].mesh.positions,
            start,
        })
        .collect();
    let out = drop_bodies(&bodies, d.floor, &d.settings);
    let kept: Vec<(usize, Pose)> = starts
        .iter()
        .zip(out.poses)
        .filter_map(|(&(k, _), p)| p.ok().map(|p| (k, p)))
        .collect();
    let removed = (geoms.len() - kept.len()) as u32;
    (kept, removed)
}

/// The floor: the square `[-half_mm, half_mm]²` of the plane z = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    pub half_mm: f64,
}

fn to_rapier_pose(p: &Pose) -> rp::Pose {
    let q = DQuat::from_mat3(&p.r).normalize();
    rp::Pose::from_parts(
        rp::Vector::new(
            (p.t.x / MM) as f32,
            (p.t.y / MM) as f32,
            (p.t.z / MM) as f32,
        ),
        rp::Rotation::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32),
    )
}

fn from_rapier_pose(p: &rp::Pose) -> Pose {
    let (t, q) = (p.translation, p.rotation);
    let q = DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64).normalize();
    Pose::new(
        DMat3::from_quat(q),
        DVec3::new(t.x as f64, t.y as f64, t.z as f64) * MM,
    )
}

/// A rapier world of the floor and the bodies, stepped by [`DropWorld::run`].
struct DropWorld {
    world: rp::PhysicsWorld,
    handles: Vec<Option<rp::RigidBodyHandle>>,
}

impl DropWorld {
    fn new(bodies: &[DropBody], floor: Floor, s: &DropSettings) -> DropWorld {
        let mut world = rp::PhysicsWorld {
            gravity: rp::Vector::new(0.0, 0.0, -9.81),
            integration_parameters: rp::IntegrationParameters {
                dt: s.step_s() as f32,
                num_solver_iterations: s.solver_iterations.max(1) as usize,
                // Contacts may overlap by 0.5 mm (rapier's default, 5 mm, is visible at BOP scales;
                // Bullet's collision margin in BlenderProc is 1 mm).
                normalized_allowed_linear_error: ALLOWED_OVERLAP_M as f32,
                ..Default::default()
            },
            ..Default::default()
        };
        let friction = s.friction.clamp(0.0, MAX_COMBINED_FRICTION.sqrt()) as f32;
        let half = (floor.half_mm / MM) as f32;
        let thickness = 0.05f32;
        world.insert(
            rp::RigidBodyBuilder::fixed().translation(rp::Vector::new(0.0, 0.0, -thickness)),
            rp::ColliderBuilder::cuboid(half, half, thickness)
                .friction(friction)
                .friction_combine_rule(rp::CoefficientCombineRule::Multiply),
        );
        let handles = bodies
            .iter()
            .map(|b| {
                let points: Vec<rp::Vector> = b
                    .points
                    .iter()
                    .map(|p| {
                        rp::Vector::new((p.x / MM) as f32, (p.y / MM) as f32, (p.z / MM) as f32)
                    })
                    .collect();
                let collider = rp::ColliderBuilder::convex_hull(&points)?
                    .mass(s.mass_kg as f32)
                    .friction(friction)
                    .friction_combine_rule(rp::CoefficientCombineRule::Multiply);
                let body = rp::RigidBodyBuilder::dynamic()
                    .pose(to_rapier_pose(&b.start))
                    .linear_damping(damping_coefficient(s.linear_damping) as f32)
                    .angular_damping(damping_coefficient(s.angular_damping) as f32)
                    .can_sleep(false);
                Some(world.insert(body, collider).0)
            })
            .collect();
        DropWorld { world, handles }
    }

    fn poses(&self) -> Vec<Option<Pose>> {
        self.handles
            .iter()
            .map(|h| h.map(|h| from_rapier_pose(self.world.bodies[h].position())))
            .collect()
    }

    /// Steps `seconds` of simulated time.
    fn advance(&mut self, seconds: f64, step_s: f64) {
        let steps = (seconds / step_s).round().max(1.0) as u64;
        for _ in 0..steps {
            self.world.step();
        }
    }
}

/// How far `b` moved and turned from `a` (mm, rad).
fn motion(a: &Pose, b: &Pose) -> (f64, f64) {
    let rel = a.r.transpose() * b.r;
    let cos = ((rel.x_axis.x + rel.y_axis.y + rel.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0);
    ((b.t - a.t).length(), cos.acos())
}

/// Drops `bodies` onto `floor` and simulates them until at rest (BlenderProc's rule, see the module
/// doc); objects that fall off the floor or never rest are removed.
pub fn drop_bodies(bodies: &[DropBody], floor: Floor, s: &DropSettings) -> DropOutcome {
    run_drop(&mut DropWorld::new(bodies, floor, s), floor, s)
}

/// [`drop_bodies`] on a world made for it (the tests go on stepping it).
fn run_drop(w: &mut DropWorld, floor: Floor, s: &DropSettings) -> DropOutcome {
    let step_s = s.step_s();
    let interval = s.check_interval_s.max(step_s);
    let mut before = w.poses();
    let mut simulated = 0.0;
    let moving = |a: &[Option<Pose>], b: &[Option<Pose>]| -> Vec<bool> {
        a.iter()
            .zip(b)
            .map(|(a, b)| match (a, b) {
                (Some(a), Some(b)) => {
                    let (d, angle) = motion(a, b);
                    d > s.rest_distance_m * MM || angle > s.rest_angle_rad
                }
                _ => false,
            })
            .collect()
    };
    let mut still_moving;
    loop {
        w.advance(interval, step_s);
        simulated += interval;
        let now = w.poses();
        still_moving = moving(&before, &now);
        before = now;
        let at_rest = !still_moving.iter().any(|m| *m);
        if (at_rest && simulated >= s.min_time_s - 1e-9) || simulated >= s.max_time_s - 1e-9 {
            break;
        }
    }
    let poses = before
        .into_iter()
        .zip(still_moving)
        .map(|(p, moving)| {
            let p = p.ok_or(Removal::NoCollider)?;
            let off = p.t.x.abs() > floor.half_mm || p.t.y.abs() > floor.half_mm || p.t.z < -1.0;
            match () {
                _ if off => Err(Removal::LeftFloor),
                _ if moving => Err(Removal::NeverRested),
                _ => Ok(p),
            }
        })
        .collect();
    DropOutcome {
        poses,
        simulated_s: simulated,
    }
}

/// Start poses for a drop, as BlenderProc samples them: a uniform random rotation and a position
/// uniform in the box `lo..hi` (mm; the position of the object's centre), redrawn (up to `attempts`
/// times) until the object overlaps none placed before it. Returns (index into `geoms`, pose) of the
/// objects that found a free spot.
pub fn start_poses(
    rng: &mut crate::scene::rng::SceneRng,
    geoms: &[&crate::scene::placement::PlacementGeometry],
    lo: DVec3,
    hi: DVec3,
    attempts: u32,
) -> Vec<(usize, Pose)> {
    use crate::geometry::so3::rotation_from_uniforms;
    crate::scene::placement::place_without_overlap(rng, geoms, attempts, |rng, g| {
        let r = rotation_from_uniforms(rng.uniform(), rng.uniform(), rng.uniform());
        let at = DVec3::new(
            rng.range([lo.x, hi.x]),
            rng.range([lo.y, hi.y]),
            rng.range([lo.z, hi.z]),
        );
        Pose::new(r, at - r * g.centre)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;
    use crate::scene::placement::PlacementGeometry;
    use crate::scene::rng::SceneRng;
    use std::sync::Arc;

    /// Half extents of the built-in brick (mm).
    const BRICK: DVec3 = DVec3::new(40.0, 25.0, 15.0);

    fn geometry(b: Builtin) -> PlacementGeometry {
        PlacementGeometry::new(Arc::new(b.mesh()))
    }

    /// `n` objects of `kinds` (cycled) started in BlenderProc's box, scaled to mm, from `seed`.
    fn scene(kinds: &[Builtin], n: usize, seed: u64) -> (Vec<PlacementGeometry>, Vec<Pose>) {
        let geoms: Vec<PlacementGeometry> =
            (0..n).map(|i| geometry(kinds[i % kinds.len()])).collect();
        let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
        let mut rng = SceneRng::new(seed, 0);
        let starts = start_poses(
            &mut rng,
            &refs,
            DVec3::new(-200.0, -200.0, 50.0),
            DVec3::new(200.0, 200.0, 600.0),
            1000,
        );
        assert_eq!(starts.len(), n, "every object finds a free start");
        let starts = starts.into_iter().map(|(_, p)| p).collect();
        (geoms, starts)
    }

    fn bodies<'a>(geoms: &'a [PlacementGeometry], starts: &[Pose]) -> Vec<DropBody<'a>> {
        geoms
            .iter()
            .zip(starts)
            .map(|(g, s)| DropBody {
                points: &g.mesh.positions,
                start: *s,
            })
            .collect()
    }

    const FLOOR: Floor = Floor { half_mm: 1000.0 };

    #[test]
    fn the_same_drop_gives_the_same_poses_on_any_thread() {
        let (geoms, starts) = scene(&[Builtin::Brick, Builtin::Can, Builtin::Mug], 9, 7);
        let b = bodies(&geoms, &starts);
        let s = DropSettings::BLENDERPROC;
        let first = drop_bodies(&b, FLOOR, &s);
        let again = drop_bodies(&b, FLOOR, &s);
        let on_threads: Vec<DropOutcome> = std::thread::scope(|scope| {
            let hs: Vec<_> = (0..2)
                .map(|_| scope.spawn(|| drop_bodies(&b, FLOOR, &s)))
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(first, again);
        for o in &on_threads {
            assert_eq!(&first, o);
        }
        // The drop moved them: every start is above the floor, every kept pose is lower.
        let kept = first.poses.iter().filter(|p| p.is_ok()).count();
        assert!(kept >= 8, "{:?}", first.poses);
        for (p, s0) in first.poses.iter().zip(&starts) {
            if let Ok(p) = p {
                assert!(p.t.z < s0.t.z, "{p:?} from {s0:?}");
            }
        }
        // Another seed gives other poses.
        let (g2, s2) = scene(&[Builtin::Brick, Builtin::Can, Builtin::Mug], 9, 8);
        assert_ne!(drop_bodies(&bodies(&g2, &s2), FLOOR, &s).poses, first.poses);
    }

    /// Bricks: their hull is the mesh, so contacts can be measured on the meshes exactly.
    #[test]
    fn bricks_come_to_rest_in_piles_without_interpenetrating_or_floating() {
        let (geoms, starts) = scene(&[Builtin::Brick], 20, 3);
        let b = bodies(&geoms, &starts);
        let s = DropSettings::BLENDERPROC;
        let out = drop_bodies(&b, FLOOR, &s);
        assert!(out.simulated_s >= s.min_time_s && out.simulated_s <= s.max_time_s + 1e-9);
        let kept: Vec<Pose> = out.poses.iter().filter_map(|p| p.ok()).collect();
        assert_eq!(kept.len(), 20, "{:?}", out.poses);
        let corners: Vec<DVec3> = (0..8)
            .map(|i| {
                DVec3::new(
                    if i & 1 == 0 { -BRICK.x } else { BRICK.x },
                    if i & 2 == 0 { -BRICK.y } else { BRICK.y },
                    if i & 4 == 0 { -BRICK.z } else { BRICK.z },
                )
            })
            .collect();
        let lowest = |p: &Pose| {
            corners
                .iter()
                .map(|c| p.apply(*c).z)
                .fold(f64::MAX, f64::min)
        };
        // Nothing sinks into the floor by more than 1 mm.
        for p in &kept {
            assert!(lowest(p) > -1.0, "{p:?}: {}", lowest(p));
        }
        // No brick's corner lies more than 1 mm inside another brick.
        for (i, a) in kept.iter().enumerate() {
            for (j, bp) in kept.iter().enumerate() {
                if i == j {
                    continue;
                }
                for c in &corners {
                    let local = bp.r.transpose() * (a.apply(*c) - bp.t);
                    let depth = (BRICK - local.abs()).min_element();
                    assert!(
                        depth < 1.0,
                        "brick {i}'s corner {depth} mm inside brick {j}"
                    );
                }
            }
        }
        // Piles: some bricks rest on others, not on the floor.
        let stacked = kept.iter().filter(|p| lowest(p) > 5.0).count();
        assert!(stacked >= 2, "only {stacked} bricks off the floor");
        // Every stacked brick is supported: its lowest corner is within 2 mm of the top of a brick
        // below it (none floats).
        for (i, a) in kept.iter().enumerate().filter(|(_, p)| lowest(p) > 5.0) {
            let low = lowest(a);
            let supported = kept.iter().enumerate().any(|(j, bp)| {
                let top = corners
                    .iter()
                    .map(|c| bp.apply(*c).z)
                    .fold(f64::MIN, f64::max);
                j != i
                    && top <= low + 2.0
                    && top >= low - 15.0
                    && (bp.t - a.t).truncate().length() < 100.0
            });
            assert!(supported, "brick {i} at {low} mm floats");
        }
        // At rest: one more second of the same simulation moves no brick more than 1 mm.
        let mut w = DropWorld::new(&b, FLOOR, &s);
        assert_eq!(run_drop(&mut w, FLOOR, &s), out);
        w.advance(1.0, s.step_s());
        for (p, q) in kept.iter().zip(w.poses()) {
            let (d, angle) = motion(p, &q.expect("a collider"));
            assert!(d < 1.0, "moved {d} mm, {angle} rad");
        }
    }

    #[test]
    fn objects_off_the_floor_are_removed_and_named() {
        let (geoms, mut starts) = scene(&[Builtin::Brick], 3, 5);
        // The second starts beyond the floor's edge and falls past it.
        starts[1].t.x += 5000.0;
        let out = drop_bodies(&bodies(&geoms, &starts), FLOOR, &DropSettings::BLENDERPROC);
        assert_eq!(out.poses[1], Err(Removal::LeftFloor));
        assert!(
            out.poses[0].is_ok() && out.poses[2].is_ok(),
            "{:?}",
            out.poses
        );
    }

    #[test]
    fn blender_damping_is_the_fraction_lost_per_second() {
        let c = damping_coefficient(0.99);
        assert!(((-c).exp() - 0.01).abs() < 1e-12);
        assert_eq!(damping_coefficient(0.0), 0.0);
        let s = DropSettings::BLENDERPROC;
        assert!((s.step_s() - 1.0 / 480.0).abs() < 1e-15);
    }
}
