#!/usr/bin/env python3
"""pybullet peer for the rigid-body drop: the same objects, shapes and settings that vapo-synth drops with
rapier3d (src/scene/physics.rs), dropped with Bullet the way BlenderProc's BOP-challenge scripts drop them
with Blender's Bullet.

Usage:
    python bench/peers/physics_pybullet.py INPUT.json [POSES_OUT.json]
        [--mass-props blender|rapier] [--solver blender|pybullet] [--share-shapes] [--sleep]

Needs pybullet (3.2.7 tested), numpy and scipy.

INPUT.json (metres, seconds, kilograms):
    {"settings": {"time_step_s": 0.041666, "substeps": 20, "solver_iterations": 25, "friction": 100.0,
                  "linear_damping": 0.99, "angular_damping": 0.99, "mass_kg": 1.0,
                  "min_time_s": 3.0, "max_time_s": 10.0, "check_interval_s": 1.0,
                  "rest_distance_m": 0.01, "rest_angle_rad": 0.1},
     "floor_half_m": 1.0,
     "walls": null | {"half_m": 1.0, "height_m": 1.5},
     "shapes": [{"parts": [[[x, y, z], ...], ...]}, ...],
     "scenes": [{"bodies": [{"shape": 0, "position": [x, y, z], "quaternion_xyzw": [x, y, z, w]}, ...]}, ...]}
A shape is a list of convex parts, each a list of points in the model frame: the part is their convex
hull (one part: BlenderProc's CONVEX_HULL; several: a convex decomposition, BlenderProc's COMPOUND). A
body's position and quaternion place its model frame in the world.

Prints ONE JSON line to stdout:
    {"peer": "pybullet", "version", "scenes", "ms_per_scene", "ms_per_scene_min", "prep_ms_mean",
     "create_ms_mean", "step_ms_mean", "simulated_s_mean", "steps_per_scene_mean", "bodies_per_scene_mean",
     "left_floor", "never_rested", "no_collider", "mass_props", "solver", "shared_shapes", "sleep"}
ms_per_scene is the mean over scenes of everything done for a scene (nothing is left out but the imports
and reading INPUT.json): prep (each distinct shape's hulls and mass properties, and the OBJ file of a
multi-part shape, made in the first scene that uses the shape), create (resetSimulation, engine parameters, floor, walls, collision shapes, bodies) and
step (stepping and the rest checks, up to the final poses). left_floor, never_rested and no_collider count
bodies over all scenes, as vapo-synth removes them: centre outside the floor square or below z = -1 mm;
still moving at the last check; a part with no 3D hull.
POSES_OUT.json, when given: {"scenes": [{"simulated_s", "poses": [{"position", "quaternion_xyzw",
"status"}, ...]}]} with the model-frame pose of every body in input order (null for no_collider) and
status "rested", "left_floor" or "never_rested".

What is reproduced of BlenderProc (blenderproc/python/types/MeshObjectUtility.py enable_rigidbody,
blenderproc/python/object/PhysicsSimulation.py, Blender's intern/rigidbody/rb_bullet_api.cpp and
blenkernel rigidbody.cc):
- Bodies are btRigidBody (useMaximalCoordinates=True). pybullet's default, a btMultiBody, damps with its
  own quadratic law and solves through Featherstone, not what Blender does.
- Collision shape: the convex hull of each part (pybullet's btConvexHullShape after optimizeConvexHull);
  several parts make a btCompoundShape. Margin 0.001 m, BlenderProc's collision_margin default with
  use_margin=True: Blender then builds the hull unshrunk (hull_margin stays 0 when use_margin is set) and
  puts the margin outside it, and pybullet's default margin for user shapes is the same 0.001 m, also
  outside the hull. So resting objects stand about 1 mm above the floor in both.
  pybullet 3.2.7's createCollisionShapeArray takes no vertices (only fileNames), so a multi-part shape is
  written as one OBJ file with one object per part, which pybullet loads as a compound of convex hulls.
- Mass mass_kg on each body. pybullet puts the centre of mass at the body's inertial frame, which defaults
  to the model origin (createMultiBody's baseInertialFramePosition = 0), not at the shape's centroid, and
  takes the inertia from Bullet's box approximation (calculateLocalInertia: the AABB of the shape in the
  inertial frame). BlenderProc moves each object's origin to its centre of mass before simulating
  (set_origin(mode="CENTER_OF_MASS"), Blender's surface-area-weighted centroid) and Blender then uses
  the same AABB box approximation. So the inertial frame is set explicitly:
    --mass-props blender (default): centre of mass = area-weighted centroid of the parts' hull surfaces,
      inertial axes = model axes, inertia = Bullet's box formula for the hull's AABB grown by the margin
      twice on each side (btPolyhedralConvexShape / btCompoundShape::calculateLocalInertia as Blender
      calls them), set with changeDynamics(localInertiaDiagonal).
    --mass-props rapier: what rapier computes for vapo-synth's colliders: centre of mass and exact inertia
      tensor of the solid hulls (uniform density; a compound sums its parts), inertial axes = principal
      axes.
  Either way poses are read back in the model frame: getBasePositionAndOrientation returns the inertial
  (centre-of-mass) frame of a body, createMultiBody takes the model frame.
- lateralFriction = friction on bodies, floor and walls; Bullet multiplies a contact's two coefficients and
  clamps the product to 10 (btManifoldResult::calculateCombinedFriction, MAX_FRICTION). Restitution,
  rolling and spinning friction 0, as in Blender.
- linearDamping / angularDamping = the damping values: btRigidBody::setDamping clamps them to [0, 1] and
  applyDamping does v *= (1 - d)^dt every step (btRigidBody.cpp, not BT_USE_OLD_DAMPING_METHOD), which is
  Blender's "fraction of velocity lost per second" (RB_body_set_damping calls setDamping).
- No deactivation (pybullet's rigid bodies get DISABLE_DEACTIVATION unless sleeping is enabled; Blender's
  use_deactivation is off by default); --sleep enables Bullet's deactivation with vapo-synth's threshold
  (half the rest speed, rest_distance_m / check_interval_s / 2, as sleepThreshold; Bullet's deactivation
  time is its global 2 s, which pybullet does not expose), gravity -9.81, a static floor box whose top face is z = 0 over
  [-floor_half_m, floor_half_m]^2, static walls (boxes 0.1 m thick outside x, y = +-half_m, from z = 0 to
  height_m) when given.
- Stepping: fixedTimeStep = time_step_s / substeps and numSolverIterations = solver_iterations, one
  stepSimulation per substep, as Blender steps its world substeps_per_frame times per frame.
  --solver blender (default) also undoes pybullet's changes to Bullet's btContactSolverInfo defaults,
  which Blender keeps (contact ERP 0.2 not 0.08, warm starting 0.85 not 0.1, linear slop 0 not 1e-5,
  residual threshold 0 not 1e-7, island batches of 128 not 0) and turns split impulse off (Blender's
  use_split_impulse default). --solver pybullet leaves pybullet's own defaults.
- The rest rule is vapo-synth's reading of BlenderProc's: run check_interval_s at a time; at each check
  a body is moving if its model origin moved more than rest_distance_m (Euclidean) or it turned more than
  rest_angle_rad (geodesic) since the last check; stop at the first check at or after min_time_s with
  nothing moving, or at max_time_s. BlenderProc itself checks at np.arange(min, max, interval) (3..9 s
  for the BOP settings: it never simulates the 10th second), always against the pose 1 s earlier, and
  compares location and Euler-angle differences per coordinate and one-sidedly (last - new > threshold),
  so motion in +x, +y or +z does not count as moving there.
- Deterministic: p.DIRECT, one thread, deterministicOverlappingPairs=1; each scene starts from
  resetSimulation (which also resets gravity and the solver parameters, so they are set again).
Not the same as Blender: pybullet's world is a btMultiBodyDynamicsWorld with btMultiBodyConstraintSolver
(the same sequential-impulse solve for rigid bodies; Blender: btDiscreteDynamicsWorld with
btSequentialImpulseConstraintSolver), and pybullet builds Bullet in double precision, Blender in single.
With split impulse off, as in Blender, bodies that start interpenetrating are pushed apart by velocity and
can fly off; BlenderProc samples start poses without overlap for that reason.
"""

import argparse
import contextlib
import importlib.metadata
import json
import math
import os
import sys
import tempfile
import time

import numpy as np
import pybullet as p
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

# BlenderProc's enable_rigidbody(collision_margin=0.001), use_margin=True. pybullet's default margin for
# createCollisionShape shapes (PhysicsServerCommandProcessor m_defaultCollisionMargin) is the same.
COLLISION_MARGIN_M = 0.001
GRAVITY = -9.81
# Thickness of the floor and wall boxes (m); vapo-synth's floor box is 0.1 m thick as well.
SLAB_HALF_M = 0.05
# A body whose model origin ends below this is counted as off the floor (vapo-synth: z < -1 mm).
BELOW_FLOOR_M = -0.001


@contextlib.contextmanager
def stdout_to_stderr():
    """Send file descriptor 1 to stderr while pybullet runs, so that anything its C code prints cannot
    get into the one JSON line on stdout."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


# ---------------------------------------------------------------------------------------------------
# Shapes: hulls and mass properties


def hull_triangles(points):
    """Outward-facing triangles (T, 3, 3) of the convex hull of `points`; None when it has no volume."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 4:
        return None
    try:
        hull = ConvexHull(pts)
    except QhullError:
        return None
    tri = pts[hull.simplices]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    inward = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
    tri[inward] = tri[inward][:, [0, 2, 1]]
    return tri


def solid_moments(tri):
    """Volume, first moment and second moment (integral of x x^T) of the solid bounded by the outward
    triangles `tri`, from the tetrahedra they span with the model origin."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    s = a + b + c
    first = (vol[:, None] * s).sum(0) / 4.0
    w = vol / 20.0
    second = np.einsum("i,ij,ik->jk", w, s, s)
    for v in (a, b, c):
        second += np.einsum("i,ij,ik->jk", w, v, v)
    return vol.sum(), first, second


class ShapeProps:
    """One input shape as the bodies use it: its parts, its inertial frame in the model frame and the
    diagonal of its inertia there (for mass 1 kg: scaled by the mass later)."""

    def __init__(self, parts, mode):
        self.parts = [np.asarray(part, dtype=np.float64) for part in parts]
        tris = [hull_triangles(part) for part in self.parts]
        self.ok = bool(self.parts) and all(t is not None for t in tris)
        self.obj_path = None
        self.com = np.zeros(3)
        self.orientation = np.array([0.0, 0.0, 0.0, 1.0])
        self.inertia_per_kg = np.zeros(3)
        if not self.ok:
            return
        if mode == "blender":
            # Blender's CENTER_OF_MASS origin: surface-area-weighted centroid (here of the hull surfaces).
            t = np.concatenate(tris)
            area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
            self.com = (area[:, None] * t.mean(axis=1)).sum(0) / area.sum()
            # Bullet's box inertia: the AABB in the inertial frame, its half extents grown by the margin
            # once in getAabb and once more in calculateLocalInertia (for a compound: the children's
            # margin and the compound's). Translation-invariant, so the origin shift does not matter.
            pts = np.concatenate(self.parts)
            lx, ly, lz = pts.max(0) - pts.min(0) + 4.0 * COLLISION_MARGIN_M
            self.inertia_per_kg = np.array([ly * ly + lz * lz, lx * lx + lz * lz, lx * lx + ly * ly]) / 12.0
        else:
            # rapier: solid hulls of uniform density (a compound's parts add up), principal axes.
            vol, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
            for t in tris:
                v, f, s = solid_moments(t)
                vol, first, second = vol + v, first + f, second + s
            self.com = first / vol
            second_c = second - vol * np.outer(self.com, self.com)
            inertia = (np.trace(second_c) * np.eye(3) - second_c) / vol  # per kg
            w, axes = np.linalg.eigh(inertia)
            if np.linalg.det(axes) < 0:
                axes[:, 2] = -axes[:, 2]
            self.inertia_per_kg = np.maximum(w, 0.0)
            self.orientation = Rotation.from_matrix(axes).as_quat()  # x, y, z, w

    def write_obj(self, path):
        """A multi-part shape as one OBJ file, one object per part: pybullet loads each object's vertices
        (those its faces use) as one convex hull of a compound. A triangle fan uses every vertex."""
        lines = []
        base = 1
        for k, part in enumerate(self.parts):
            lines.append(f"o part{k}")
            lines.extend(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in part)
            n = len(part)
            lines.extend(f"f {base} {base + j} {base + j + 1}" for j in range(1, n - 1))
            base += n
        with open(path, "w") as f:
            f.write("\n".join(lines) + "\n")
        self.obj_path = path


# ---------------------------------------------------------------------------------------------------
# The world


def configure_engine(s, solver):
    step = s["time_step_s"] / max(int(s["substeps"]), 1)
    params = dict(fixedTimeStep=step, numSubSteps=0, numSolverIterations=int(s["solver_iterations"]),
                  deterministicOverlappingPairs=1)
    if solver == "blender":
        # Bullet's btContactSolverInfo defaults (Blender keeps them), which pybullet's world overrides;
        # split impulse off as Blender's rigid-body world has it by default.
        params.update(contactERP=0.2, erp=0.2, frictionERP=0.2, contactSlop=0.0, warmStartingFactor=0.85,
                      solverResidualThreshold=0.0, minimumSolverIslandSize=128, useSplitImpulse=0)
    p.setPhysicsEngineParameter(**params)
    p.setGravity(0.0, 0.0, GRAVITY)
    return step


def static_box(half_extents, position, friction):
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half_extents)
    body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, basePosition=position,
                             useMaximalCoordinates=True)
    p.changeDynamics(body, -1, lateralFriction=friction, restitution=0.0, rollingFriction=0.0,
                     spinningFriction=0.0)
    return body


def build_statics(doc, friction):
    half = float(doc["floor_half_m"])
    static_box([half, half, SLAB_HALF_M], [0.0, 0.0, -SLAB_HALF_M], friction)
    walls = doc.get("walls")
    if walls:
        wh, height = float(walls["half_m"]), float(walls["height_m"])
        long = wh + 2.0 * SLAB_HALF_M
        for sign in (-1.0, 1.0):
            static_box([SLAB_HALF_M, long, height / 2], [sign * (wh + SLAB_HALF_M), 0.0, height / 2], friction)
            static_box([long, SLAB_HALF_M, height / 2], [0.0, sign * (wh + SLAB_HALF_M), height / 2], friction)


def create_collision_shape(props):
    if props.obj_path is not None:
        return p.createCollisionShape(p.GEOM_MESH, fileName=props.obj_path)
    return p.createCollisionShape(p.GEOM_MESH, vertices=props.parts[0].tolist())


def create_body(props, col, pos, quat, s, sleep):
    mass = float(s["mass_kg"])
    body = p.createMultiBody(baseMass=mass, baseCollisionShapeIndex=col, basePosition=pos,
                             baseOrientation=quat, baseInertialFramePosition=props.com.tolist(),
                             baseInertialFrameOrientation=props.orientation.tolist(),
                             useMaximalCoordinates=True)
    # mass goes with localInertiaDiagonal: the server sets both from the same command.
    p.changeDynamics(body, -1, mass=mass, localInertiaDiagonal=(props.inertia_per_kg * mass).tolist(),
                     lateralFriction=float(s["friction"]), restitution=0.0, rollingFriction=0.0,
                     spinningFriction=0.0, linearDamping=float(s["linear_damping"]),
                     angularDamping=float(s["angular_damping"]))
    if sleep:
        threshold = 0.5 * float(s["rest_distance_m"]) / max(float(s["check_interval_s"]), 1e-9)
        p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING, sleepThreshold=threshold)
    return body


def model_poses(bodies, inv_inertial):
    """Model-frame poses (position, quaternion xyzw) of `bodies` (None stays None)."""
    out = []
    for body, inv in zip(bodies, inv_inertial):
        if body is None:
            out.append(None)
            continue
        pos, orn = p.getBasePositionAndOrientation(body)
        out.append(p.multiplyTransforms(pos, orn, inv[0], inv[1]))
    return out


def motion(a, b):
    """How far the pose b is from a: distance (m) and rotation angle (rad)."""
    d = math.dist(a[0], b[0])
    dot = abs(sum(x * y for x, y in zip(a[1], b[1])))
    return d, 2.0 * math.acos(min(1.0, dot))


# ---------------------------------------------------------------------------------------------------
# One scene


def run_scene(doc, scene, args, tmpdir, props):
    s = doc["settings"]
    t0 = time.perf_counter()

    # prep: hulls and mass properties of the shapes this scene uses that no scene before it used (and OBJ
    # files of compounds), once per job as vapo-synth builds its rapier shapes.
    for b in scene["bodies"]:
        k = int(b["shape"])
        if k not in props:
            sp = ShapeProps(doc["shapes"][k]["parts"], args.mass_props)
            if sp.ok and len(sp.parts) > 1:
                sp.write_obj(os.path.join(tmpdir, f"shape{k}.obj"))
            props[k] = sp
    t1 = time.perf_counter()

    # create
    p.resetSimulation()
    step = configure_engine(s, args.solver)
    build_statics(doc, float(s["friction"]))
    shared = {}
    bodies, inv_inertial = [], []
    for b in scene["bodies"]:
        k = int(b["shape"])
        sp = props[k]
        if not sp.ok:
            bodies.append(None)
            inv_inertial.append(None)
            continue
        if args.share_shapes:
            if k not in shared:
                shared[k] = create_collision_shape(sp)
            col = shared[k]
        else:
            col = create_collision_shape(sp)
        bodies.append(create_body(sp, col, b["position"], b["quaternion_xyzw"], s, args.sleep))
        inv_inertial.append(p.invertTransform(sp.com.tolist(), sp.orientation.tolist()))
    t2 = time.perf_counter()

    # step until at rest
    interval = max(float(s["check_interval_s"]), step)
    steps_per_check = max(1, round(interval / step))
    min_t, max_t = float(s["min_time_s"]), float(s["max_time_s"])
    rest_d, rest_a = float(s["rest_distance_m"]), float(s["rest_angle_rad"])
    before = model_poses(bodies, inv_inertial)
    simulated, steps = 0.0, 0
    while True:
        for _ in range(steps_per_check):
            p.stepSimulation()
        steps += steps_per_check
        simulated += interval
        now = model_poses(bodies, inv_inertial)
        moving = []
        for a, b in zip(before, now):
            if a is None:
                moving.append(False)
                continue
            d, ang = motion(a, b)
            moving.append(not (d <= rest_d and ang <= rest_a))  # NaN (a blown-up body) is moving
        before = now
        if (not any(moving) and simulated >= min_t - 1e-9) or simulated >= max_t - 1e-9:
            break
    t3 = time.perf_counter()

    half = float(doc["floor_half_m"])
    poses, counts = [], {"left_floor": 0, "never_rested": 0, "no_collider": 0}
    for pose, mov in zip(before, moving):
        if pose is None:
            counts["no_collider"] += 1
            poses.append(None)
            continue
        (x, y, z), q = pose
        if abs(x) > half or abs(y) > half or z < BELOW_FLOOR_M:
            status = "left_floor"
        elif mov:
            status = "never_rested"
        else:
            status = "rested"
        if status != "rested":
            counts[status] += 1
        poses.append({"position": [x, y, z], "quaternion_xyzw": list(q), "status": status})
    return {
        "prep_ms": (t1 - t0) * 1e3, "create_ms": (t2 - t1) * 1e3, "step_ms": (t3 - t2) * 1e3,
        "total_ms": (t3 - t0) * 1e3, "simulated_s": simulated, "steps": steps,
        "bodies": sum(b is not None for b in bodies), "counts": counts, "poses": poses,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("input")
    ap.add_argument("poses_out", nargs="?")
    ap.add_argument("--mass-props", choices=("blender", "rapier"), default="blender",
                    help="centre of mass and inertia: BlenderProc/Blender's (default) or rapier's")
    ap.add_argument("--solver", choices=("blender", "pybullet"), default="blender",
                    help="Bullet's solver defaults as Blender keeps them (default) or pybullet's")
    ap.add_argument("--share-shapes", action="store_true",
                    help="one collision shape per shape and scene instead of one per body (Blender and "
                         "vapo-synth build one per object)")
    ap.add_argument("--sleep", action="store_true",
                    help="let Bullet deactivate bodies at rest, as vapo-synth lets rapier (Blender does not)")
    args = ap.parse_args()

    with open(args.input) as f:
        doc = json.load(f)

    results = []
    with stdout_to_stderr(), tempfile.TemporaryDirectory(prefix="physics_pybullet_") as tmpdir:
        client = p.connect(p.DIRECT)
        try:
            props = {}
            for scene in doc["scenes"]:
                results.append(run_scene(doc, scene, args, tmpdir, props))
        finally:
            p.disconnect(client)

    n = len(results)

    def mean(key):
        return sum(r[key] for r in results) / n if n else 0.0

    summary = {
        "peer": "pybullet",
        "version": importlib.metadata.version("pybullet"),
        "scenes": n,
        "ms_per_scene": mean("total_ms"),
        "ms_per_scene_min": min((r["total_ms"] for r in results), default=0.0),
        "prep_ms_mean": mean("prep_ms"),
        "create_ms_mean": mean("create_ms"),
        "step_ms_mean": mean("step_ms"),
        "simulated_s_mean": mean("simulated_s"),
        "steps_per_scene_mean": mean("steps"),
        "bodies_per_scene_mean": mean("bodies"),
        "left_floor": sum(r["counts"]["left_floor"] for r in results),
        "never_rested": sum(r["counts"]["never_rested"] for r in results),
        "no_collider": sum(r["counts"]["no_collider"] for r in results),
        "mass_props": args.mass_props,
        "solver": args.solver,
        "shared_shapes": args.share_shapes,
        "sleep": args.sleep,
    }
    if args.poses_out:
        with open(args.poses_out, "w") as f:
            json.dump({"scenes": [{"simulated_s": r["simulated_s"], "poses": r["poses"]} for r in results]}, f)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
