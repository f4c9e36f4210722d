//! The rigid-body drop (rapier3d), as BlenderProc's BOP-challenge scripts drop objects into a scene:
//! objects start above the floor with uniform random rotations and no overlap, fall under gravity onto
//! a static floor (and walls), and are simulated until at rest by BlenderProc's rule (at least
//! `min_time_s`, at most `max_time_s`, checked every `check_interval_s`: no object moved more than
//! `rest_distance_m` or turned more than `rest_angle_rad` over the last interval), to which the drop
//! adds that no object's fastest point still moves faster than a tenth of that rest speed at the
//! check (BlenderProc's rule alone ends drops as objects begin to slide or topple). An object that
//! leaves the floor area or never comes to rest is removed and reported, never silently kept; a
//! pile still creeping at `max_time_s` is reported ([`DropOutcome::unsettled`]) and dropped again.
//!
//! Units: the scene is in millimetres, z up, the floor the plane z = 0; rapier runs in metres and
//! seconds (its tolerances are tuned for metres), single-threaded with its `enhanced-determinism`
//! feature, so the same inputs give the same poses bit for bit on every machine and thread count.
//!
//! Colliders are convex parts ([`crate::scene::collider`]: a decomposition, or the hull BlenderProc
//! uses), each the corners of its hull given to rapier as a [`crate::scene::contact_hull::ContactHull`]
//! (contacts on whole faces); the floor is a box whose top face is z = 0, and in a room four static
//! walls stand around it. Between two decomposed objects the contacts are measured on their meshes
//! ([`crate::scene::surface_contacts`]: the parts say where and in which direction, the meshes how
//! far).
//! Rapier's contact defaults are tuned for games: piles of 1 kg objects sank millimetres into each
//! other, so contacts here are stiffer, corrected by four passes in each substep, never clustered across a
//! compound's parts, made only within 1 mm and recomputed after 2 mm of motion (docs/job-spec.md,
//! "The drop's contacts"), and, as in Blender's Bullet, there is no continuous collision detection
//! ([`CCD_SUBSTEPS`]).
//! An object whose fastest point is slower than the settle speed for half a check interval sleeps
//! until something it touches moves ([`activation`]); each collider's rapier shape is built once per job.

use crate::geometry::Pose;
use crate::scene::collider::ColliderShape;
use crate::scene::mesh_depth::{deepest_pair, PosedMesh, MAX_DROP_DEPTH_MM};
use crate::scene::surface_contacts::{Surface, SurfaceCompound, SurfaceDispatcher};
use glam::{DMat3, DQuat, DVec3};
use rapier3d::parry::query::QueryDispatcher;
use rapier3d::prelude as rp;

/// Millimetres per metre.
const MM: f64 = 1000.0;

/// How far two colliders may overlap at a resting contact (m).
const ALLOWED_OVERLAP_M: f64 = 0.0002;

/// How far apart (m) two colliders get contact points before they touch (rapier's speculative
/// contacts). rapier's default, 2 cm, gave the drop's solver four times as many contacts (80% of them
/// over 0.5 mm apart) and took 3x as long, with piles no better (docs/job-spec.md,
/// "The drop's contacts, measured").
const PREDICTION_M: f64 = 0.001;

/// rapier's continuous collision detection is off, as Bullet's is in Blender (BlenderProc's engine;
/// pybullet's too unless asked): rapier sweeps every object moving more than half its thinnest part
/// in a step against the floor and walls, which took a fifth of a `bop_ycbv` drop, and nothing in a
/// drop is fast enough to pass through them: they are 100 mm thick, an object less than halfway in
/// is pushed back out of the side it came in by, and getting halfway in within one 1/480 s step (BOP's
/// settings) takes 24 m/s, where a fall from the top of BlenderProc's start box (600 mm above the
/// largest object's radius) reaches about 4 m/s (docs/job-spec.md, "The drop's cost").
const CCD_SUBSTEPS: usize = 0;

/// Natural frequency of contacts (Hz); rapier's default, 30 Hz, lets a pile of 1 kg objects sink
/// into each other by millimetres.
const CONTACT_HZ: f32 = 240.0;

/// Position-correction passes over the contacts after each of rapier's velocity passes (rapier's
/// default, one, leaves piles interpenetrating by millimetres under friction 10).
const STABILIZATION_PASSES: usize = 4;

/// rapier's substeps for Bullet's `solver_iters`: the same number of passes over the contacts per
/// step. Bullet (Blender's engine) sweeps the contacts `solver_iters` times per step (BlenderProc:
/// 25); rapier's solver splits each step into `num_solver_iterations` substeps of one velocity pass
/// and [`STABILIZATION_PASSES`] position passes each, so 25 iterations are 5 substeps of 5 passes.
/// (Giving rapier 25 substeps, 125 passes, took 1.7x (hulls) to 3x (decomposition) as long and left
/// the piles no better: docs/job-spec.md, "The drop's contacts, measured".)
fn rapier_substeps(solver_iterations: u32) -> usize {
    ((solver_iterations as f64 / (1 + STABILIZATION_PASSES) as f64).round() as usize).max(1)
}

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

    /// The rest rule's check interval (s), at least one step.
    fn interval_s(&self) -> f64 {
        self.check_interval_s.max(self.step_s())
    }

    /// How fast (m/s) an object's fastest point may still move at a check for the pile to be at
    /// rest: [`SETTLE_FRACTION`] of BlenderProc's rest speed (`rest_distance_m / check_interval_s`),
    /// 1 mm/s at the BOP settings.
    fn settle_speed_m_s(&self) -> f64 {
        SETTLE_FRACTION * self.rest_distance_m / self.interval_s()
    }
}

/// The fraction of BlenderProc's rest speed an object may still have at the check that ends a drop.
/// BlenderProc's rule alone (moved less than 1 cm over the last second) ended drops while an object
/// had just begun to slide or topple: of 1,024 mixed piles, 8 moved 1 to 21 mm in one more second
/// with every object awake; with this speed added to the rule (and objects sleeping only below it),
/// one did, and it was still creeping at `max_time_s`, so it is dropped again (docs/job-spec.md,
/// "When a pile is at rest").
const SETTLE_FRACTION: f64 = 0.1;

/// When rapier may put an object to sleep (stop simulating it until something it touches moves):
/// once no point of it has moved faster than the settle speed ([`DropSettings::settle_speed_m_s`],
/// 1 mm/s at the BOP settings) for half a check interval. rapier sleeps a body whose fastest point
/// moves slower than twice its threshold, so the threshold is half the settle speed. An object that
/// sleeps is at rest by the drop's rule, so the rule's outcome is kept, and a pile that came to rest
/// costs nothing more to simulate.
fn activation(s: &DropSettings) -> rp::RigidBodyActivation {
    let interval = s.interval_s();
    let mut a = rp::RigidBodyActivation::active();
    a.normalized_linear_threshold = (0.5 * s.settle_speed_m_s()) as f32;
    // Only gates bodies without colliders in rapier; kept at the same tenth of the rule's turn.
    a.angular_threshold = (SETTLE_FRACTION * s.rest_angle_rad / interval) as f32;
    a.time_until_sleep = (0.5 * interval) as f32;
    a
}

/// rapier's damping coefficient for Blender's "fraction of velocity lost per second".
fn damping_coefficient(fraction_per_second: f64) -> f64 {
    -(1.0 - fraction_per_second.clamp(0.0, 1.0 - 1e-9)).ln()
}

/// One object to drop: its collider ([`crate::scene::collider`]) and its pose at the start.
#[derive(Debug, Clone)]
pub struct DropBody<'a> {
    pub collider: &'a ColliderShape,
    pub start: Pose,
}

/// Why an object was taken out of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Removal {
    /// Its centre left the floor area (fell off the edge).
    LeftFloor,
    /// Still moving at `max_time_s`.
    NeverRested,
    /// Its parts have no convex hull (fewer than four points off one plane).
    NoCollider,
}

/// The end of a drop: each object's final pose, or why it was removed.
#[derive(Debug, Clone, PartialEq)]
pub struct DropOutcome {
    pub poses: Vec<Result<Pose, Removal>>,
    /// Simulated time (s).
    pub simulated_s: f64,
    /// Objects kept (at rest by BlenderProc's rule) still creeping at `max_time_s`: their fastest
    /// point moved faster than the settle speed and their centre farther than the settle speed
    /// allows over the last interval (1 mm at the BOP settings; one jittering in place is kept).
    pub unsettled: usize,
}

/// Tries per object for a free start (BlenderProc's `max_tries` is 1000 with a cheaper test; the
/// exact mesh test here costs more, and a box too small for the objects should fail fast).
pub const START_ATTEMPTS: u32 = 200;

/// BlenderProc's `sample_pose_func` box, drawn per try: the corners `U(-b, -a)` and `U(a, b)` in x
/// and y for `ab = [a, b]` (mm), z from 0 to `U(400, 600)` mm, all raised by `lift` (the largest
/// object's radius, so that none starts in the floor).
pub fn blenderproc_start_box(
    rng: &mut crate::scene::rng::SceneRng,
    ab: [f64; 2],
    lift: f64,
) -> (DVec3, DVec3) {
    let lo = DVec3::new(-rng.range(ab), -rng.range(ab), lift);
    let hi = DVec3::new(
        rng.range(ab),
        rng.range(ab),
        lift + rng.range([400.0, 600.0]),
    );
    (lo, hi)
}

/// A scene's drop: the settings, the floor (and walls), and the start box's half-width range (mm,
/// drawn per try as BlenderProc does; `None`: a fixed box of 200 mm x spread / 1.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneDrop {
    pub settings: DropSettings,
    pub floor: Floor,
    pub start_half_mm: Option<[f64; 2]>,
}

/// Drops done again, from where the scene's stream stands, because the pile held two meshes more
/// than [`MAX_DROP_DEPTH_MM`] deep or never settled ([`drop_placement`]).
pub const DROP_REDRAWS: u32 = 3;

/// What [`drop_placement`] placed: (index into `geoms`, model-to-world pose) of the objects kept,
/// how many were removed (no free start, off the floor, never at rest, or, after the last redraw,
/// interpenetrating another), and how many times the drop was done again.
#[derive(Debug, Clone, PartialEq)]
pub struct DropPlacement {
    pub placed: Vec<(usize, Pose)>,
    pub removed: u32,
    pub redraws: u32,
}

/// Places `geoms` by a drop (`scene.placement: "drop"`): start poses in BlenderProc's box (the BOP
/// scripts' `[-0.2, -0.2, 0]..[0.2, 0.2, 0.6]` m, its width scaled by `spread / 1.2`, raised by half
/// the largest object so that none starts in the floor), then [`drop_bodies`]. The pile at rest is
/// measured on the meshes ([`crate::scene::mesh_depth`]): where two of them interpenetrate more than
/// [`MAX_DROP_DEPTH_MM`], or where an object was still creeping at `max_time_s`
/// ([`DropOutcome::unsettled`]), the drop is done again from new start poses, up to
/// [`DROP_REDRAWS`] times; after the last, the later object of each pair still too deep is removed
/// (and counted), and objects at rest by BlenderProc's rule alone are kept.
pub fn drop_placement(
    rng: &mut crate::scene::rng::SceneRng,
    geoms: &[&crate::scene::placement::PlacementGeometry],
    spread: f64,
    d: &SceneDrop,
) -> DropPlacement {
    drop_placement_within(rng, geoms, spread, d, MAX_DROP_DEPTH_MM)
}

/// [`drop_placement`] with the bound on interpenetration `max_depth_mm` (mm).
fn drop_placement_within(
    rng: &mut crate::scene::rng::SceneRng,
    geoms: &[&crate::scene::placement::PlacementGeometry],
    spread: f64,
    d: &SceneDrop,
    max_depth_mm: f64,
) -> DropPlacement {
    let mut redraws = 0;
    loop {
        let (mut placed, mut removed, unsettled) = drop_once(rng, geoms, spread, d);
        let mut posed: Vec<PosedMesh> = placed
            .iter()
            .map(|&(k, p)| PosedMesh::new(geoms[k], p))
            .collect();
        let too_deep =
            |posed: &[PosedMesh]| deepest_pair(posed).filter(|&(depth, _, _)| depth > max_depth_mm);
        // Measured once per drop; again only after an object is taken out.
        let mut worst = too_deep(&posed);
        if (worst.is_some() || unsettled > 0) && redraws < DROP_REDRAWS {
            redraws += 1;
            continue;
        }
        while let Some((_, _, j)) = worst {
            posed.remove(j);
            placed.remove(j);
            removed += 1;
            worst = too_deep(&posed);
        }
        return DropPlacement {
            placed,
            removed,
            redraws,
        };
    }
}

/// One drop of [`drop_placement`], not checked on the meshes: the objects kept, how many were
/// removed, and how many of those kept never settled.
fn drop_once(
    rng: &mut crate::scene::rng::SceneRng,
    geoms: &[&crate::scene::placement::PlacementGeometry],
    spread: f64,
    d: &SceneDrop,
) -> (Vec<(usize, Pose)>, u32, usize) {
    let largest = geoms.iter().map(|g| g.radius).fold(0.0, f64::max);
    let starts = match d.start_half_mm {
        None => {
            let half = 200.0 * spread / 1.2;
            start_poses(
                rng,
                geoms,
                DVec3::new(-half, -half, largest),
                DVec3::new(half, half, largest + 600.0),
                START_ATTEMPTS,
            )
        }
        Some(ab) => start_poses_in(
            rng,
            geoms,
            |rng| blenderproc_start_box(rng, ab, largest),
            START_ATTEMPTS,
        ),
    };
    let out = drop_bodies(&drop_bodies_at(geoms, &starts), d.floor, &d.settings);
    let kept: Vec<(usize, Pose)> = starts
        .iter()
        .zip(out.poses)
        .filter_map(|(&(k, _), p)| p.ok().map(|p| (k, p)))
        .collect();
    let removed = (geoms.len() - kept.len()) as u32;
    (kept, removed, out.unsettled)
}

/// The bodies of a drop from start poses as [`start_poses`] returns them: (index into `geoms`, pose).
pub fn drop_bodies_at<'a>(
    geoms: &[&'a crate::scene::placement::PlacementGeometry],
    starts: &[(usize, Pose)],
) -> Vec<DropBody<'a>> {
    starts
        .iter()
        .map(|&(k, start)| DropBody {
            collider: geoms[k].collider(),
            start,
        })
        .collect()
}

/// The floor: the square `[-half_mm, half_mm]²` of the plane z = 0, and static walls of that height
/// (mm) around it in a room.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    pub half_mm: f64,
    pub walls_mm: Option<f64>,
}

pub(crate) fn to_rapier_pose(p: &Pose) -> rp::Pose {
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

pub(crate) fn from_rapier_pose(p: &rp::Pose) -> Pose {
    let (t, q) = (p.translation, p.rotation);
    let q = DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64).normalize();
    Pose::new(
        DMat3::from_quat(q),
        DVec3::new(t.x as f64, t.y as f64, t.z as f64) * MM,
    )
}

/// A collider's rapier shape (metres) and its mass properties at unit density, built once per
/// collider ([`crate::scene::collider::ColliderShape::rigid`]) and shared by every object using it.
#[derive(Debug, Clone)]
pub struct RigidShape {
    shape: rp::SharedShape,
    unit_density: rp::MassProperties,
}

impl RigidShape {
    /// One convex hull, or a compound of hulls, of convex `parts` (mm); with a `surface`, the
    /// compound's contacts with other such shapes are measured on the meshes
    /// ([`crate::scene::surface_contacts`]). `None` when a part has no hull.
    pub fn new(
        parts: &[Vec<DVec3>],
        surface: Option<std::sync::Arc<Surface>>,
    ) -> Option<RigidShape> {
        let hull = |part: &[DVec3]| {
            let points: Vec<rp::Vector> = part
                .iter()
                .map(|p| rp::Vector::new((p.x / MM) as f32, (p.y / MM) as f32, (p.z / MM) as f32))
                .collect();
            crate::scene::contact_hull::ContactHull::from_points(&points).map(rp::SharedShape::new)
        };
        let compound = || {
            let shapes = parts
                .iter()
                .map(|p| Some((rp::Pose::IDENTITY, hull(p)?)))
                .collect::<Option<Vec<_>>>()?;
            Some(rp::Compound::new(shapes))
        };
        let shape = match (parts, surface) {
            (_, _) if parts.is_empty() => return None,
            (_, Some(surface)) => rp::SharedShape::new(SurfaceCompound::new(compound()?, surface)),
            ([one], None) => hull(one)?,
            (_, None) => rp::SharedShape::new(compound()?),
        };
        let unit_density = shape.mass_properties(1.0);
        Some(RigidShape {
            shape,
            unit_density,
        })
    }

    /// The mass properties of a solid of uniform density and mass `kg`.
    fn mass_properties(&self, kg: f64) -> rp::MassProperties {
        let mut m = self.unit_density;
        m.set_mass(kg as f32, true);
        m
    }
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
                num_solver_iterations: rapier_substeps(s.solver_iterations),
                // Contacts may overlap by 0.2 mm (rapier's default, 5 mm, is visible at BOP scales;
                // Bullet's collision margin in BlenderProc is 1 mm).
                normalized_allowed_linear_error: ALLOWED_OVERLAP_M as f32,
                num_internal_stabilization_iterations: STABILIZATION_PASSES,
                // A contact is recomputed once its pair moved 10x the allowed overlap (rapier's
                // ratio; its default, 5 cm, lets stale contacts sink curved objects by millimetres).
                normalized_contact_recycle_distance: 10.0 * ALLOWED_OVERLAP_M as f32,
                contact_softness: rp::SpringCoefficients::new(CONTACT_HZ, 10.0),
                static_contact_softness: rp::SpringCoefficients::new(2.0 * CONTACT_HZ, 10.0),
                // One manifold per pair of convex parts: clustering a compound's manifolds into
                // one let decomposed objects sink millimetres into each other.
                contact_clustering: false,
                normalized_prediction_distance: PREDICTION_M as f32,
                max_ccd_substeps: CCD_SUBSTEPS,
                ..Default::default()
            },
            narrow_phase: rp::NarrowPhase::with_query_dispatcher(
                SurfaceDispatcher.chain(rapier3d::parry::query::DefaultQueryDispatcher),
            ),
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
        if let Some(h) = floor.walls_mm {
            let hz = (h / MM / 2.0) as f32;
            for (x, y, hx, hy) in [
                (half + thickness, 0.0, thickness, half),
                (-half - thickness, 0.0, thickness, half),
                (0.0, half + thickness, half, thickness),
                (0.0, -half - thickness, half, thickness),
            ] {
                world.insert(
                    rp::RigidBodyBuilder::fixed().translation(rp::Vector::new(x, y, hz)),
                    rp::ColliderBuilder::cuboid(hx, hy, hz)
                        .friction(friction)
                        .friction_combine_rule(rp::CoefficientCombineRule::Multiply),
                );
            }
        }
        let handles = bodies
            .iter()
            .map(|b| {
                let rigid = b.collider.rigid()?;
                let collider = rp::ColliderBuilder::new(rigid.shape.clone())
                    .mass_properties(rigid.mass_properties(s.mass_kg))
                    .friction(friction)
                    .friction_combine_rule(rp::CoefficientCombineRule::Multiply);
                let body = rp::RigidBodyBuilder::dynamic()
                    .pose(to_rapier_pose(&b.start))
                    .linear_damping(damping_coefficient(s.linear_damping) as f32)
                    .angular_damping(damping_coefficient(s.angular_damping) as f32);
                let h = world.insert(body, collider).0;
                *world.bodies[h].activation_mut() = activation(s);
                Some(h)
            })
            .collect();
        DropWorld { world, handles }
    }

    /// For each object, whether its fastest point moves faster than the settle speed
    /// ([`DropSettings::settle_speed_m_s`]; a sleeping object does not move).
    fn too_fast(&self, s: &DropSettings) -> Vec<bool> {
        let limit = s.settle_speed_m_s();
        self.handles
            .iter()
            .map(|h| {
                h.is_some_and(|h| {
                    let b = &self.world.bodies[h];
                    let fastest = b.linvel().length()
                        + b.angvel().length() * b.mass_properties().max_extent();
                    !b.is_sleeping() && fastest as f64 > limit
                })
            })
            .collect()
    }

    fn poses(&self) -> Vec<Option<Pose>> {
        self.handles
            .iter()
            .map(|h| h.map(|h| from_rapier_pose(self.world.bodies[h].position())))
            .collect()
    }

    /// Wakes every object and keeps it awake (the tests' re-simulation of a pile at rest must move
    /// what would move, not what sleeping froze).
    #[cfg(test)]
    fn wake_all(&mut self) {
        for h in self.handles.iter().flatten() {
            let body = &mut self.world.bodies[*h];
            body.activation_mut().normalized_linear_threshold = -1.0;
            body.wake_up(true);
        }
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
    let interval = s.interval_s();
    let mut before = w.poses();
    let mut simulated = 0.0;
    let off_floor =
        |p: &Pose| p.t.x.abs() > floor.half_mm || p.t.y.abs() > floor.half_mm || p.t.z < -1.0;
    // Each object's motion over the last interval (mm, rad). An object that fell off the floor has
    // none: it is removed whatever it does, so it does not keep the others simulating.
    let (mut moved, mut too_fast): (Vec<Option<(f64, f64)>>, Vec<bool>);
    let beyond_rest = |m: &Option<(f64, f64)>| {
        m.is_some_and(|(d, angle)| d > s.rest_distance_m * MM || angle > s.rest_angle_rad)
    };
    loop {
        w.advance(interval, step_s);
        simulated += interval;
        let now = w.poses();
        moved = before
            .iter()
            .zip(&now)
            .map(|(a, b)| match (a, b) {
                (Some(a), Some(b)) if !off_floor(b) => Some(motion(a, b)),
                _ => None,
            })
            .collect();
        too_fast = w
            .too_fast(s)
            .into_iter()
            .zip(&moved)
            .map(|(fast, m)| fast && m.is_some())
            .collect();
        before = now;
        let at_rest = !moved.iter().any(beyond_rest) && !too_fast.iter().any(|f| *f);
        if (at_rest && simulated >= s.min_time_s - 1e-9) || simulated >= s.max_time_s - 1e-9 {
            break;
        }
    }
    let poses: Vec<Result<Pose, Removal>> = before
        .into_iter()
        .zip(&moved)
        .map(|(p, m)| {
            let p = p.ok_or(Removal::NoCollider)?;
            match () {
                _ if off_floor(&p) => Err(Removal::LeftFloor),
                _ if beyond_rest(m) => Err(Removal::NeverRested),
                _ => Ok(p),
            }
        })
        .collect();
    // Still too fast and its centre moved more than the settle distance over the last interval:
    // creeping, not jittering in place.
    let settle_mm = s.settle_speed_m_s() * interval * MM;
    let unsettled = poses
        .iter()
        .zip(too_fast.iter().zip(&moved))
        .filter(|(p, (fast, m))| p.is_ok() && **fast && m.is_some_and(|(d, _)| d > settle_mm))
        .count();
    DropOutcome {
        poses,
        simulated_s: simulated,
        unsettled,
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
    start_poses_in(rng, geoms, |_| (lo, hi), attempts)
}

/// [`start_poses`] with the box drawn by `draw_box` on every try (BlenderProc's BOP scripts draw its
/// corners per try).
pub fn start_poses_in(
    rng: &mut crate::scene::rng::SceneRng,
    geoms: &[&crate::scene::placement::PlacementGeometry],
    mut draw_box: impl FnMut(&mut crate::scene::rng::SceneRng) -> (DVec3, DVec3),
    attempts: u32,
) -> Vec<(usize, Pose)> {
    use crate::geometry::so3::rotation_from_uniforms;
    use crate::scene::placement::{place_without_overlap, solids_overlap};
    place_without_overlap(rng, geoms, attempts, solids_overlap, |rng, g| {
        let (lo, hi) = draw_box(rng);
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
    use crate::raytrace::MeshBvh;
    use crate::scene::collider::ColliderKind;
    use crate::scene::mesh_depth::brute_distance;
    use crate::scene::placement::PlacementGeometry;
    use crate::scene::rng::SceneRng;
    use std::sync::Arc;

    fn geometry(b: Builtin) -> PlacementGeometry {
        PlacementGeometry::new(Arc::new(b.mesh()))
    }

    /// `n` objects of `kinds` (cycled) started in BlenderProc's box, scaled to mm, from `seed`.
    fn scene(kinds: &[Builtin], n: usize, seed: u64) -> (Vec<PlacementGeometry>, Vec<Pose>) {
        scene_in(kinds, n, seed, 200.0)
    }

    /// [`scene`] in a start box `half` mm wide each way.
    fn scene_in(
        kinds: &[Builtin],
        n: usize,
        seed: u64,
        half: f64,
    ) -> (Vec<PlacementGeometry>, Vec<Pose>) {
        let geoms: Vec<PlacementGeometry> =
            (0..n).map(|i| geometry(kinds[i % kinds.len()])).collect();
        let starts = free_starts(&geoms, seed, half, 50.0);
        (geoms, starts)
    }

    /// A free start for every one of `geoms` in the box `±half` mm wide, `z_lo` to 600 mm high.
    fn free_starts(geoms: &[PlacementGeometry], seed: u64, half: f64, z_lo: f64) -> Vec<Pose> {
        let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
        let starts = start_poses(
            &mut SceneRng::new(seed, 0),
            &refs,
            DVec3::new(-half, -half, z_lo),
            DVec3::new(half, half, 600.0),
            1000,
        );
        assert_eq!(starts.len(), geoms.len(), "every object finds a free start");
        starts.into_iter().map(|(_, p)| p).collect()
    }

    fn bodies<'a>(geoms: &'a [PlacementGeometry], starts: &[Pose]) -> Vec<DropBody<'a>> {
        let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
        drop_bodies_at(
            &refs,
            &starts.iter().copied().enumerate().collect::<Vec<_>>(),
        )
    }

    const FLOOR: Floor = Floor {
        half_mm: 1000.0,
        walls_mm: None,
    };

    /// The drop of `b` run on two threads at once.
    fn drops_on_two_threads(b: &[DropBody], s: &DropSettings) -> Vec<DropOutcome> {
        std::thread::scope(|scope| {
            let hs: Vec<_> = (0..2)
                .map(|_| scope.spawn(|| drop_bodies(b, FLOOR, s)))
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        })
    }

    #[test]
    fn the_same_drop_gives_the_same_poses_on_any_thread() {
        let (geoms, starts) = scene(&[Builtin::Brick, Builtin::Can, Builtin::Mug], 9, 7);
        let b = bodies(&geoms, &starts);
        let s = DropSettings::BLENDERPROC;
        let first = drop_bodies(&b, FLOOR, &s);
        let again = drop_bodies(&b, FLOOR, &s);
        assert_eq!(first, again);
        for o in &drops_on_two_threads(&b, &s) {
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

    /// Decomposed objects, whose contacts are measured on their meshes, drop the same on any thread.
    #[test]
    fn decomposed_objects_drop_the_same_on_any_thread() {
        let geoms = mixed_pile(6);
        let starts = free_starts(&geoms, 2, 100.0, 80.0);
        let b = bodies(&geoms, &starts);
        let s = DropSettings::BLENDERPROC;
        let first = drop_bodies(&b, FLOOR, &s);
        for o in &drops_on_two_threads(&b, &s) {
            assert_eq!(&first, o);
        }
        assert!(first.poses.iter().all(|p| p.is_ok()), "{:?}", first.poses);
    }

    /// Bricks with hull colliders (BlenderProc's shape; the hull is the mesh) dropped in a box half as
    /// wide as BlenderProc's: a pile.
    #[test]
    fn bricks_come_to_rest_in_piles_without_interpenetrating_or_floating() {
        let geoms: Vec<PlacementGeometry> = (0..20).map(|_| geometry(Builtin::Brick)).collect();
        // Seed 0 sank a brick 6.8 mm into another while its hull had the mesh's 726 vertices (a
        // rocking one-point contact); seed 3 is a pile of 6 on others.
        for seed in [0, 3] {
            let on_others = check_contacts(&geoms, seed, 100.0, 1.0, ISSUE_DEPTH_MM);
            assert!(on_others >= 2, "only {on_others} bricks on others");
        }
    }

    /// The issue's bound on interpenetration (mm). Brick piles (hull colliders, their 8 corners:
    /// [`crate::scene::contact_hull`]) stay under 0.35 mm on every seed of [`contact_sweep`]; the
    /// decomposed piles checked here are within it, but 8 of 1,024 mixed piles of the sweep come to
    /// rest with a pair 1.02-1.77 mm deep, which [`drop_placement`]'s check on the meshes drops again
    /// (docs/job-spec.md, "Every pile checked on its meshes").
    const ISSUE_DEPTH_MM: f64 = 1.0;

    /// Whether `q` lies inside the closed mesh of `bvh`: an odd number of crossings along at least two
    /// of three skew rays.
    fn inside(bvh: &MeshBvh, q: DVec3) -> bool {
        let skew = [
            DVec3::new(0.13, 0.21, 0.97),
            DVec3::new(-0.71, 0.37, -0.6),
            DVec3::new(0.58, -0.8, 0.15),
        ];
        let odd = skew.iter().filter(|d| {
            let d = d.normalize();
            let (mut t, mut n) = (0.0, 0);
            while let Some((hit, _)) = bvh.closest(q, d, t) {
                n += 1;
                t = hit + 1e-6;
            }
            n % 2 == 1
        });
        odd.count() >= 2
    }

    /// The pile the diagnostics follow: `TRACE_SEED` (default 0).
    fn trace_seed() -> u64 {
        std::env::var("TRACE_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0)
    }

    /// The objects a drop kept, with their poses.
    fn kept_poses(out: &DropOutcome) -> Vec<(usize, Pose)> {
        out.poses
            .iter()
            .enumerate()
            .filter_map(|(i, p)| p.ok().map(|p| (i, p)))
            .collect()
    }

    /// Contact of two posed closed meshes, measured on the meshes (not the colliders): (the largest
    /// depth of a vertex of either inside the other, its exact distance to the other's surface; the
    /// smallest distance from a vertex of either to the other's surface outside it, bounded from
    /// above by the nearest hit of rays in 26 directions).
    fn mesh_contact(
        a: &PlacementGeometry,
        pa: &Pose,
        b: &PlacementGeometry,
        pb: &Pose,
    ) -> (f64, f64) {
        let dirs: Vec<DVec3> = crate::scene::hull::cube_directions()
            .map(|d| d.normalize())
            .collect();
        let one_way = |x: &PlacementGeometry, px: &Pose, y: &PlacementGeometry, py: &Pose| {
            let (centre, radius) = (y.centre, y.radius);
            let (x, y) = (x.solid(), y.solid());
            let rel = py.inverse().compose(px);
            let (mut depth, mut gap) = (0f64, f64::INFINITY);
            for v in &x.mesh.positions {
                let q = rel.apply(*v);
                if (q - centre).length() > radius + 5.0 {
                    continue;
                }
                let nearest = dirs
                    .iter()
                    .filter_map(|d| y.bvh.closest(q, *d, 0.0).map(|h| h.0))
                    .fold(f64::INFINITY, f64::min);
                if inside(&y.bvh, q) {
                    depth = depth.max(nearest.min(brute_distance(&y.mesh, q)));
                } else {
                    gap = gap.min(nearest);
                }
            }
            (depth, gap)
        };
        let (d1, g1) = one_way(a, pa, b, pb);
        let (d2, g2) = one_way(b, pb, a, pa);
        (d1.max(d2), g1.min(g2))
    }

    /// What a drop of a test pile gives, measured on the meshes.
    #[derive(Debug)]
    struct PileContacts {
        /// Objects removed, and of those kept, those resting higher than 2 mm above the floor (on
        /// others).
        removed: usize,
        on_others: usize,
        /// Deepest interpenetration of two meshes, and the deepest sink into the floor (mm).
        deepest: f64,
        floor_sink: f64,
        /// The largest gap between an object and its nearest support, floor or object (mm).
        widest_gap: f64,
        /// The farthest an object moved in one more second, all of them awake (mm).
        creep: f64,
        /// The deepest pair as the drop's own check measures it ([`crate::scene::mesh_depth`]).
        checked_depth: f64,
        /// Wall time of the drop (ms) and the time it simulated (s).
        drop_ms: f64,
        simulated_s: f64,
        /// Objects that never settled ([`DropOutcome::unsettled`]; the product drops such piles again).
        unsettled: usize,
    }

    /// Drops `geoms` (one body each) from BlenderProc's box with their colliders and measures the
    /// contacts on the meshes, then wakes every object and simulates one more second.
    fn measure_contacts(geoms: &[PlacementGeometry], seed: u64, half: f64) -> PileContacts {
        let starts = free_starts(geoms, seed, half, 80.0);
        let b = bodies(geoms, &starts);
        let s = DropSettings::BLENDERPROC;
        let clock = std::time::Instant::now();
        let mut w = DropWorld::new(&b, FLOOR, &s);
        let out = run_drop(&mut w, FLOOR, &s);
        let drop_ms = clock.elapsed().as_secs_f64() * 1e3;
        let kept = kept_poses(&out);
        let mut m = PileContacts {
            removed: geoms.len() - kept.len(),
            on_others: 0,
            deepest: 0.0,
            floor_sink: 0.0,
            widest_gap: 0.0,
            creep: 0.0,
            checked_depth: 0.0,
            drop_ms,
            simulated_s: out.simulated_s,
            unsettled: out.unsettled,
        };
        let posed: Vec<PosedMesh> = kept
            .iter()
            .map(|&(i, p)| PosedMesh::new(&geoms[i], p))
            .collect();
        m.checked_depth = deepest_pair(&posed).map_or(0.0, |d| d.0);
        for &(i, pi) in &kept {
            let low = geoms[i].lowest_z(&pi.r) + pi.t.z;
            m.floor_sink = m.floor_sink.max(-low);
            let mut gap = low.max(0.0);
            for &(j, pj) in &kept {
                if i != j {
                    let (depth, g) = mesh_contact(&geoms[i], &pi, &geoms[j], &pj);
                    m.deepest = m.deepest.max(depth);
                    gap = gap.min(g);
                }
            }
            m.widest_gap = m.widest_gap.max(gap);
            m.on_others += (low > 2.0) as usize;
        }
        w.wake_all();
        w.advance(1.0, s.step_s());
        let now = w.poses();
        for &(i, p) in &kept {
            m.creep = m.creep.max(motion(&p, &now[i].unwrap()).0);
        }
        eprintln!("seed {seed}: {m:?}");
        m
    }

    /// [`measure_contacts`], checked: no pair interpenetrates more than `depth_mm`, nothing
    /// sinks more than 2 mm into the floor, every object lies within 2 mm of a support (none floats),
    /// one more second moves nothing more than `creep_mm`. Returns how many rest on others.
    fn check_contacts(
        geoms: &[PlacementGeometry],
        seed: u64,
        half: f64,
        creep_mm: f64,
        depth_mm: f64,
    ) -> usize {
        let m = measure_contacts(geoms, seed, half);
        assert!(m.removed <= 1, "objects removed: {m:?}");
        assert!(m.deepest <= depth_mm, "interpenetration: {m:?}");
        assert!(m.floor_sink < 2.0, "into the floor: {m:?}");
        assert!(m.widest_gap <= 2.0, "an object floats: {m:?}");
        assert!(
            m.creep < creep_mm,
            "an object moved after coming to rest: {m:?}"
        );
        m.on_others
    }

    /// Not a check: the contact measures of several piles, to compare settings
    /// (`cargo test --lib contact_sweep -- --ignored --nocapture`; `SWEEP_SEEDS=k`: seeds k.. (default
    /// 0), `SWEEP_COUNT=n` of them (default 4), or `SWEEP_LIST=a,b,c`: those seeds; `SWEEP_PILES=mixed`:
    /// only the mixed piles), on two threads.
    #[test]
    #[ignore]
    fn contact_sweep() {
        let var = |name: &str, default: u64| {
            std::env::var(name)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(default)
        };
        let (first, count) = (var("SWEEP_SEEDS", 0), var("SWEEP_COUNT", 4));
        let seeds: Vec<u64> = match std::env::var("SWEEP_LIST") {
            Ok(list) => list
                .split(',')
                .filter_map(|k| k.trim().parse().ok())
                .collect(),
            Err(_) => (first..first + count).collect(),
        };
        let bricks: Vec<PlacementGeometry> = (0..20).map(|_| geometry(Builtin::Brick)).collect();
        let mixed = mixed_pile(20);
        let mut piles = vec![("mixed", &mixed, 150.0)];
        if std::env::var("SWEEP_PILES").as_deref() != Ok("mixed") {
            piles.insert(0, ("bricks", &bricks, 100.0));
        }
        let jobs: Vec<(&str, &Vec<PlacementGeometry>, f64, u64)> = piles
            .iter()
            .flat_map(|&(name, g, half)| seeds.iter().map(move |&k| (name, g, half, k)))
            .collect();
        let runs: Vec<(&str, u64, PileContacts)> = std::thread::scope(|sc| {
            let handles: Vec<_> = (0..2)
                .map(|t| {
                    let jobs = &jobs;
                    sc.spawn(move || {
                        jobs.iter()
                            .skip(t)
                            .step_by(2)
                            .map(|&(name, g, half, k)| (name, k, measure_contacts(g, k, half)))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().unwrap())
                .collect()
        });
        for (name, seed, m) in runs {
            println!(
                "SWEEP {name} {seed} removed {} on_others {} deepest {:.3} sink {:.3} gap {:.3} creep {:.3} checked {:.3} drop_ms {:.0} simulated_s {:.0} unsettled {}",
                m.removed, m.on_others, m.deepest, m.floor_sink, m.widest_gap, m.creep, m.checked_depth, m.drop_ms, m.simulated_s, m.unsettled
            );
        }
    }

    /// Not a check: follows the deepest pair of one pile frame by frame (mesh depth, rapier's deepest
    /// contact, the pair's speeds), to see whether the depth arrives at impact or grows at rest
    /// (`cargo test --lib trace_deepest_pair -- --ignored --nocapture`).
    #[test]
    #[ignore]
    fn trace_deepest_pair() {
        let seed = trace_seed();
        let mixed = std::env::var("TRACE_PILE").is_ok_and(|p| p == "mixed");
        let geoms: Vec<PlacementGeometry> = if mixed {
            mixed_pile(20)
        } else {
            (0..20).map(|_| geometry(Builtin::Brick)).collect()
        };
        let starts = free_starts(&geoms, seed, if mixed { 150.0 } else { 100.0 }, 80.0);
        let b = bodies(&geoms, &starts);
        let s = DropSettings::BLENDERPROC;
        let out = drop_bodies(&b, FLOOR, &s);
        let mut worst = (0.0, 0, 0);
        for i in 0..geoms.len() {
            for j in i + 1..geoms.len() {
                if let (Ok(pi), Ok(pj)) = (&out.poses[i], &out.poses[j]) {
                    let (d, _) = mesh_contact(&geoms[i], pi, &geoms[j], pj);
                    if d > worst.0 {
                        worst = (d, i, j);
                    }
                }
            }
        }
        let (_, i, j) = worst;
        println!(
            "TRACE worst pair {i} {j} depth {:.3} after {} s",
            worst.0, out.simulated_s
        );
        let mut w = DropWorld::new(&b, FLOOR, &s);
        let (hi, hj) = (w.handles[i].unwrap(), w.handles[j].unwrap());
        let (ci, cj) = (
            w.world.bodies[hi].colliders()[0],
            w.world.bodies[hj].colliders()[0],
        );
        for frame in 0..(out.simulated_s * 24.0).round() as usize + 24 {
            w.advance(s.time_step_s, s.step_s());
            let p = w.poses();
            let (d, g) = mesh_contact(&geoms[i], &p[i].unwrap(), &geoms[j], &p[j].unwrap());
            let rapier = w.world.contact_pair(ci, cj).map(|pair| {
                let n = pair
                    .manifolds()
                    .iter()
                    .map(|m| m.points.len())
                    .sum::<usize>();
                let deep = pair.find_deepest_contact().map(|(_, c)| c.dist * 1000.0);
                (pair.manifolds().len(), n, deep)
            });
            if frame % 20 == 0 {
                for pair in w.world.contact_pairs_with(ci) {
                    let other = if pair.collider1 == ci {
                        pair.collider2
                    } else {
                        pair.collider1
                    };
                    let ob = w.world.colliders[other].parent();
                    let k = w.handles.iter().position(|h| h.is_some() && *h == ob);
                    for m in pair.manifolds() {
                        let pts: Vec<String> = m
                            .points
                            .iter()
                            .map(|c| format!("{:.2}", c.dist * 1000.0))
                            .collect();
                        println!("TRACE   with {k:?} normal {:?} pts {pts:?}", m.data.normal);
                    }
                }
            }
            let (bi, bj) = (&w.world.bodies[hi], &w.world.bodies[hj]);
            println!(
                "TRACE {frame:4} depth {d:7.3} gap {g:7.3} rapier {rapier:?} v {:.4} {:.4} w {:.3} {:.3} sleep {} {} z {:.1} {:.1}",
                bi.linvel().length(), bj.linvel().length(), bi.angvel().length(), bj.angvel().length(),
                bi.is_sleeping(), bj.is_sleeping(), p[i].unwrap().t.z, p[j].unwrap().t.z
            );
        }
    }

    /// Not a check: the widest gap of one mixed pile (`TRACE_SEED`) measured by [`mesh_contact`]'s rays
    /// and exactly (every vertex against every triangle, both ways), to see how far the rays' upper
    /// bound lies above the gap (`cargo test --lib exact_widest_gap -- --ignored --nocapture`).
    #[test]
    #[ignore]
    fn exact_widest_gap() {
        let seed = trace_seed();
        let geoms = mixed_pile(20);
        let starts = free_starts(&geoms, seed, 150.0, 80.0);
        let out = drop_bodies(&bodies(&geoms, &starts), FLOOR, &DropSettings::BLENDERPROC);
        let kept = kept_poses(&out);
        let exact = |x: &PlacementGeometry, px: &Pose, y: &PlacementGeometry, py: &Pose| {
            let rel = py.inverse().compose(px);
            x.mesh
                .positions
                .iter()
                .map(|v| rel.apply(*v))
                .filter(|q| (*q - y.centre).length() <= y.radius + 10.0)
                .map(|q| brute_distance(&y.mesh, q))
                .fold(f64::INFINITY, f64::min)
        };
        for &(i, pi) in &kept {
            let low = (geoms[i].lowest_z(&pi.r) + pi.t.z).max(0.0);
            let (mut rays, mut true_gap) = (low, low);
            for &(j, pj) in &kept {
                if i != j {
                    rays = rays.min(mesh_contact(&geoms[i], &pi, &geoms[j], &pj).1);
                    true_gap = true_gap
                        .min(exact(&geoms[i], &pi, &geoms[j], &pj))
                        .min(exact(&geoms[j], &pj, &geoms[i], &pi));
                }
            }
            if rays > 1.0 {
                println!(
                    "GAP seed {seed} object {i} (kind {}) rays {rays:.3} exact {true_gap:.3}",
                    i % 3
                );
            }
        }
    }

    /// How far each decomposition part's hull stands outside its mesh (hull surface sampled every
    /// 0.5 mm, the exact distance of samples outside the mesh to it): where a part bulges into a
    /// cavity, what rests there floats by as much.
    #[test]
    #[ignore]
    fn decomposition_bulge() {
        use crate::objects::builtin::{bowl, torus};
        use crate::scene::collider::hull_mesh;
        use crate::scene::part_growth::surface_samples;
        for (name, mesh) in [
            ("bowl", bowl(60.0, 40.0, 4.0)),
            ("torus", torus(40.0, 12.0, 32, 16)),
        ] {
            let g = decomposed(mesh);
            let bvh = MeshBvh::new(&g.mesh.positions, &g.mesh.triangles);
            let parts = g.collider().parts.clone();
            let mut bulges = Vec::new();
            for (k, part) in parts.iter().enumerate() {
                let Some((v, t)) = hull_mesh(part) else {
                    continue;
                };
                let worst = surface_samples(&v, &t, 0.5)
                    .into_iter()
                    .filter(|q| !inside(&bvh, *q))
                    .map(|q| brute_distance(&g.mesh, q))
                    .fold(0.0f64, f64::max);
                println!("BULGE {name} part {k}/{}: {worst:.2} mm", parts.len());
                bulges.push(worst);
            }
            bulges.sort_by(f64::total_cmp);
            if let (Some(m), Some(w)) = (bulges.get(bulges.len() / 2), bulges.last()) {
                println!(
                    "BULGE {name}: {} parts, median {m:.2} mm, largest {w:.2} mm",
                    bulges.len()
                );
            }
        }
    }

    fn decomposed(mesh: crate::objects::Mesh) -> PlacementGeometry {
        PlacementGeometry::new(Arc::new(mesh)).with_collider(ColliderKind::Decomposition)
    }

    /// `n` decomposed bowls, tori and bricks in turn (concave supports, holes, flat faces).
    fn mixed_pile(n: usize) -> Vec<PlacementGeometry> {
        use crate::objects::builtin::{bowl, torus};
        (0..n)
            .map(|k| {
                decomposed(match k % 3 {
                    0 => bowl(60.0, 40.0, 4.0),
                    1 => torus(40.0, 12.0, 32, 16),
                    _ => Builtin::Brick.mesh(),
                })
            })
            .collect()
    }

    /// Bowls, tori and boxes (concave supports, holes, flat faces) with decomposed colliders: contacts
    /// measured on the meshes, and piles.
    #[test]
    fn decomposed_bowls_tori_and_boxes_rest_on_their_meshes_in_piles() {
        let geoms = mixed_pile(20);
        let on_others = check_contacts(&geoms, 13, 150.0, 1.0, ISSUE_DEPTH_MM);
        assert!(on_others >= 2, "only {on_others} objects on others");
    }

    /// The failure BlenderProc users report with convex hulls: a ball dropped into a bowl rests on the
    /// hull's lid, far above the bowl's inside; with the decomposition it falls in and touches it.
    #[test]
    fn a_ball_hovers_over_a_bowls_hull_and_falls_into_its_decomposition() {
        use crate::objects::builtin::bowl;
        let rest_height = |kind: ColliderKind| {
            let geoms = [
                PlacementGeometry::new(Arc::new(bowl(80.0, 60.0, 4.0))).with_collider(kind),
                PlacementGeometry::new(Arc::new(Builtin::Sphere.mesh())).with_collider(kind),
            ];
            let starts = [
                Pose::IDENTITY,
                Pose::new(DMat3::IDENTITY, DVec3::new(3.0, 2.0, 200.0)),
            ];
            let out = drop_bodies(&bodies(&geoms, &starts), FLOOR, &DropSettings::BLENDERPROC);
            let (bowl, ball) = (out.poses[0].unwrap(), out.poses[1].unwrap());
            let (depth, gap) = mesh_contact(&geoms[0], &bowl, &geoms[1], &ball);
            (ball.t.z, depth, gap)
        };
        let (z_hull, _, gap_hull) = rest_height(ColliderKind::Hull);
        let (z_parts, depth, gap) = rest_height(ColliderKind::Decomposition);
        assert!(
            gap_hull > 10.0,
            "the hull's ball touches the bowl ({gap_hull} mm)"
        );
        assert!(gap <= 2.0 && depth <= 1.0, "gap {gap} mm, depth {depth} mm");
        assert!(z_parts < z_hull - 10.0, "{z_parts} vs {z_hull}");
    }

    /// The Linemod models (when present) with decomposed colliders.
    #[test]
    fn decomposed_linemod_models_rest_on_their_meshes() {
        let Some(dir) = crate::util::test_data::test_data_path(
            "decomposed_linemod_models_rest_on_their_meshes",
            "lm/models",
        ) else {
            return;
        };
        let mut geoms = Vec::new();
        for id in [1, 5, 6, 8, 9, 10, 11, 14, 1, 5, 6, 8] {
            let mesh = crate::objects::source::MeshSource::Cad {
                path: dir.join(format!("obj_{id:06}.ply")),
                scale: 1.0,
            }
            .load()
            .unwrap()
            .mesh;
            geoms.push(decomposed(mesh));
        }
        // One more second moves nothing more than the issue's 1 mm (0.0004 mm; 1.4 mm before the
        // parts grew into each other). Deepest pair 0.22 mm (0.90 mm with contacts on the parts).
        check_contacts(&geoms, 4, 150.0, 1.0, ISSUE_DEPTH_MM);
    }

    /// The drop checks its pile on the meshes. With a bound tighter than resting contacts' own
    /// overlap (0.001 mm) every drop of a brick pile fails it, so the drop is done again
    /// [`DROP_REDRAWS`] times and then the objects still too deep are taken out; what is kept
    /// holds no pair deeper, as the tests' own measure (three-ray parity, every triangle's
    /// distance) finds, and the default bound keeps more of the same pile.
    #[test]
    fn a_pile_too_deep_is_dropped_again_and_what_is_kept_holds_the_bound() {
        let geoms: Vec<PlacementGeometry> = (0..12).map(|_| geometry(Builtin::Brick)).collect();
        let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
        let d = SceneDrop {
            settings: DropSettings::BLENDERPROC,
            floor: FLOOR,
            start_half_mm: Some([60.0, 80.0]),
        };
        let tight = 0.001;
        let out = drop_placement_within(&mut SceneRng::new(5, 0), &refs, 1.0, &d, tight);
        assert_eq!(out.redraws, DROP_REDRAWS, "{out:?}");
        assert!(out.removed >= 1, "{out:?}");
        assert_eq!(out.placed.len() + out.removed as usize, geoms.len());
        for (n, &(i, pi)) in out.placed.iter().enumerate() {
            for &(j, pj) in &out.placed[n + 1..] {
                let (depth, _) = mesh_contact(&geoms[i], &pi, &geoms[j], &pj);
                assert!(depth <= tight + 1e-9, "{i} and {j} {depth} mm deep");
            }
        }
        let default = drop_placement_within(&mut SceneRng::new(5, 0), &refs, 1.0, &d, 1.0);
        assert!(default.removed < out.removed, "{default:?}");
        assert!(default.redraws < DROP_REDRAWS, "{default:?}");
    }

    /// A pile stopped while its objects still fall (a rest rule of 1 m and 10 rad per 0.25 s, under which
    /// BlenderProc's displacement alone calls them at rest) never settled: every object is counted,
    /// and the drop is done again [`DROP_REDRAWS`] times, then what it has is kept.
    #[test]
    fn a_pile_still_moving_at_the_end_is_counted_and_dropped_again() {
        let geoms: Vec<PlacementGeometry> = (0..8).map(|_| geometry(Builtin::Brick)).collect();
        let hasty = DropSettings {
            min_time_s: 0.25,
            max_time_s: 0.25,
            check_interval_s: 0.25,
            rest_distance_m: 1.0,
            rest_angle_rad: 10.0,
            ..DropSettings::BLENDERPROC
        };
        // From 500-600 mm up, 0.25 s of fall: 306 mm at 2.45 m/s, over the settle distance (100 mm)
        // and speed (0.4 m/s), under the rest distance.
        let starts = free_starts(&geoms, 3, 100.0, 500.0);
        let out = drop_bodies(&bodies(&geoms, &starts), FLOOR, &hasty);
        assert!(out.poses.iter().all(|p| p.is_ok()), "{out:?}");
        assert_eq!(out.unsettled, geoms.len(), "{out:?}");
        let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
        let scene = |settings| SceneDrop {
            settings,
            floor: FLOOR,
            start_half_mm: Some([60.0, 80.0]),
        };
        // No bound on depth: objects caught in mid-impact are not what this is about.
        let unbounded = f64::INFINITY;
        let placed = drop_placement_within(
            &mut SceneRng::new(5, 0),
            &refs,
            1.0,
            &scene(hasty),
            unbounded,
        );
        assert_eq!(placed.redraws, DROP_REDRAWS, "{placed:?}");
        assert_eq!((placed.placed.len(), placed.removed), (geoms.len(), 0));
        let settled = drop_placement(
            &mut SceneRng::new(5, 0),
            &refs,
            1.0,
            &scene(DropSettings::BLENDERPROC),
        );
        assert_eq!(settled.redraws, 0, "{settled:?}");
    }

    /// Mixed pile 173 passes BlenderProc's rule at 3 s while an object has begun to slide (with
    /// that rule alone, one more second with every object awake moves it 21 mm): the settle speed
    /// keeps it simulating until it has come to rest (5 s), and one more second moves nothing 1 mm.
    /// (Pile 676 was this case until the drop's CCD went off: it now rests at 3 s.)
    #[test]
    fn a_pile_beginning_to_slide_at_the_check_is_simulated_until_it_settles() {
        let m = measure_contacts(&mixed_pile(20), 173, 150.0);
        assert!(
            m.simulated_s > DropSettings::BLENDERPROC.min_time_s,
            "{m:?}"
        );
        assert_eq!(m.unsettled, 0, "{m:?}");
        assert!(m.creep < 1.0, "{m:?}");
    }

    #[test]
    fn without_ccd_nothing_passes_through_the_floor_or_a_wall() {
        // Thrown at 20 m/s, five times the fastest fall from BlenderProc's start box, a brick
        // straight down at the floor and a thin plate (a brick squashed to under 5 mm) edge first at
        // a wall: each gets less than halfway into the 100 mm of either in a step and is pushed back.
        let brick = geometry(Builtin::Brick);
        let mut thin = Builtin::Brick.mesh();
        for p in &mut thin.positions {
            p.z *= 0.15;
        }
        let (lo, hi) = crate::objects::mesh::bbox_of(&thin.positions);
        assert!(hi.z - lo.z < 5.0, "{}", hi.z - lo.z);
        let plate = PlacementGeometry::new(Arc::new(thin));
        let s = DropSettings::BLENDERPROC;
        let floor = Floor {
            half_mm: 300.0,
            walls_mm: Some(400.0),
        };
        for (geom, start, v) in [
            (
                &brick,
                DVec3::new(0.0, 0.0, 150.0),
                rp::Vector::new(0.0, 0.0, -20.0),
            ),
            (
                &plate,
                DVec3::new(200.0, 0.0, 100.0),
                rp::Vector::new(20.0, 0.0, 0.0),
            ),
        ] {
            let b = bodies(
                std::slice::from_ref(geom),
                &[Pose::new(DMat3::IDENTITY, start)],
            );
            let mut w = DropWorld::new(&b, floor, &s);
            let h = w.handles[0].unwrap();
            w.world.bodies[h].set_linvel(v, true);
            let out = run_drop(&mut w, floor, &s);
            let p = out.poses[0].as_ref().expect("kept");
            assert!(p.t.z > 0.0 && p.t.x.abs() < 300.0, "{:?}", p.t);
        }
    }

    /// A room's walls keep objects on a small floor that they would otherwise roll off.
    #[test]
    fn walls_keep_objects_on_the_floor() {
        let (geoms, starts) = scene_in(&[Builtin::Can, Builtin::Sphere], 12, 9, 60.0);
        let b = bodies(&geoms, &starts);
        let small = |walls_mm| Floor {
            half_mm: 130.0,
            walls_mm,
        };
        let s = DropSettings::BLENDERPROC;
        let open = drop_bodies(&b, small(None), &s);
        let walled = drop_bodies(&b, small(Some(300.0)), &s);
        let left = |o: &DropOutcome| {
            o.poses
                .iter()
                .filter(|p| **p == Err(Removal::LeftFloor))
                .count()
        };
        assert!(left(&open) > 0, "{:?}", open.poses);
        assert_eq!(left(&walled), 0, "{:?}", walled.poses);
        for p in walled.poses.iter().flatten() {
            assert!(p.t.x.abs() < 130.0 && p.t.y.abs() < 130.0);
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

    /// Bullet's iterations become rapier substeps with as many passes over the contacts, to within
    /// half a substep's passes, never none.
    #[test]
    fn rapier_gets_as_many_contact_passes_as_bullets_iterations() {
        assert_eq!(rapier_substeps(25), 5);
        for it in 1..=100u32 {
            let passes = rapier_substeps(it) * (1 + STABILIZATION_PASSES);
            let off = (passes as f64 - it as f64).abs();
            assert!(
                off <= (1 + STABILIZATION_PASSES) as f64 / 2.0 || it < 3,
                "{it}: {passes}"
            );
            assert!(rapier_substeps(it) >= 1);
        }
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
