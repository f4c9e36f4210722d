#!/usr/bin/env python3
"""Open3D (Embree) peer for triangle-mesh ray casting: occlusion (segment) queries and closest hits.

The Rust ray caster is benchmarked against this on the same input, and the per-ray results are written
out so that the two can be compared array by array.

Usage:
    python bench/peers/raycast_open3d.py INPUT.npz [--repeat R] [--out OUTPUT.npz] [--threads N]

INPUT.npz keys:
    vertices    f32 (V,3)        mesh vertex positions
    triangles   i32/u32 (F,3)    vertex indices per triangle
    origins     f32 (M,3)        ray origins
    directions  f32 (M,3)        ray directions, not necessarily unit length
    tfar        f32 (M,)         segment length in units of the direction vector: ray i is occluded iff the
                                 mesh has a hit with 0 < t < tfar[i] along origins[i] + t * directions[i]

OUTPUT.npz keys (uncompressed; only written with --out):
    occluded       u8  (M,)   1 = some hit with t in [0, tfar] (see the boundary note below), 0 = free
    t_hit          f32 (M,)   closest hit along the *unscaled* direction, in units of |direction|; inf = miss
    primitive_ids  u32 (M,)   triangle index of the closest hit; 4294967295 = miss

Prints one JSON line to stdout:
    {"peer": "open3d", "version": ..., "rays": M, "triangles": F, "build_s": ..., "occlusion_s": ...,
     "occlusion_rays_per_s": ..., "closest_s": ..., "closest_rays_per_s": ..., "threads": N, "cores": ...}
Both queries report the best of R repeats (default 3). build_s is a single build: RaycastingScene(),
add_triangles(), plus a one-ray cast_rays, because Open3D builds (commits) the Embree BVH lazily on the
first query. Loading, tensor conversion, the per-ray direction scaling and writing the output are not timed.
threads is the nthreads passed to Open3D; 0 means Open3D/Embree pick (all cores).

Occlusion with per-ray tfar: in Open3D 0.19/0.20, RaycastingScene.test_occlusions(rays, tnear=0.0,
tfar=inf, nthreads=0) takes tfar as a single float for all rays, not as a per-ray tensor. So, when the tfar
values differ, every finite-tfar ray gets its direction scaled by tfar[i] and the query runs with tfar=1.0:
origin + s * (tfar[i] * d) with s in [0, 1] covers exactly t in [0, tfar[i]]. Rays with tfar = +inf (if
any) go through a second call with tfar=inf and unscaled directions, and the timing covers both calls.
Rays with tfar <= 0 (or NaN) cannot be occluded by definition. They are still traced, unscaled, so that
the work is the same, but their result is forced to 0. If all tfar values are equal, that value is passed
directly and nothing is scaled.

Boundary note: Embree tests tnear <= t <= tfar with tnear = 0, so a hit exactly at t == 0 or t == tfar
counts as occluded here, while the spec is 0 < t < tfar. Only measure-zero cases (rays that start or end
exactly on a surface) are affected. Compare those with a tolerance.

Headless use needs no display or environment variable: only open3d.core and open3d.t.geometry are used.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

INVALID_ID = 4294967295


def load(path):
    z = np.load(path)
    V = np.ascontiguousarray(z["vertices"], dtype=np.float32)
    F = np.asarray(z["triangles"])
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        sys.exit(f"triangles index out of range [0, {len(V)})")
    F = np.ascontiguousarray(F, dtype=np.uint32)
    O = np.ascontiguousarray(z["origins"], dtype=np.float32)
    D = np.ascontiguousarray(z["directions"], dtype=np.float32)
    tfar = np.ascontiguousarray(z["tfar"], dtype=np.float32).reshape(-1)
    M = len(O)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        sys.exit("vertices must be (V,3) and triangles (F,3)")
    if O.shape != (M, 3) or D.shape != (M, 3) or tfar.shape != (M,):
        sys.exit("origins/directions must be (M,3) and tfar (M,)")
    return V, F, O, D, tfar


def occlusion_plan(O, D, tfar):
    """The test_occlusions calls that answer the per-ray segment query: a list of (rays (k,6) f32, tfar scalar,
    index array or None = all rays), plus a boolean mask of rays that are never occluded (tfar <= 0 or NaN)."""
    never = ~(tfar > 0)  # also catches NaN
    finite = np.isfinite(tfar) & ~never
    inf = np.isposinf(tfar)
    if len(tfar) == 0 or np.all(tfar == tfar[0]):
        # one scalar tfar for every ray: pass it through unchanged
        t0 = float(tfar[0]) if len(tfar) else float("inf")
        return [(np.hstack([O, D]).astype(np.float32), t0 if t0 > 0 else 0.0, None)], never
    calls = []
    # finite tfar (and, unscaled, the tfar <= 0 rays so that they cost the same): scale d by tfar, tfar = 1
    idx = np.nonzero(finite | never)[0]
    scale = np.where(finite[idx], tfar[idx], 1.0).astype(np.float32)
    calls.append((np.hstack([O[idx], D[idx] * scale[:, None]]).astype(np.float32), 1.0, idx))
    idx_inf = np.nonzero(inf)[0]
    if len(idx_inf):
        calls.append((np.hstack([O[idx_inf], D[idx_inf]]).astype(np.float32), float("inf"), idx_inf))
    return calls, never


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=None, help="write occluded / t_hit / primitive_ids here (npz)")
    ap.add_argument("--threads", type=int, default=0, help="nthreads for Open3D (0 = automatic, all cores)")
    args = ap.parse_args()

    import open3d as o3d  # imported here so that --help works without Open3D

    o3c = o3d.core
    V, F, O, D, tfar = load(args.input)
    M = len(O)
    nt = args.threads

    vt = o3c.Tensor(V, dtype=o3c.Dtype.Float32)
    ft = o3c.Tensor(F, dtype=o3c.Dtype.UInt32)
    probe = o3c.Tensor(np.array([[0, 0, 0, 0, 0, 1]], dtype=np.float32))

    t0 = time.perf_counter()
    scene = o3d.t.geometry.RaycastingScene(nthreads=nt)
    scene.add_triangles(vt, ft)
    scene.cast_rays(probe, nthreads=nt)  # forces the lazy Embree commit (BVH build)
    build_s = time.perf_counter() - t0

    # (a) occlusion
    calls, never = occlusion_plan(O, D, tfar)
    calls_t = [(o3c.Tensor(r), tf, idx) for r, tf, idx in calls]
    occ_best = float("inf")
    occluded = np.zeros(M, dtype=bool)
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        results = [scene.test_occlusions(r, tnear=0.0, tfar=tf, nthreads=nt) for r, tf, _ in calls_t]
        occ_best = min(occ_best, time.perf_counter() - t0)
    for (_, _, idx), res in zip(calls_t, results):
        res = res.numpy().astype(bool).reshape(-1)
        if idx is None:
            occluded[:] = res
        else:
            occluded[idx] = res
    occluded[never] = False

    # (b) closest hit, unscaled directions, so t_hit is in units of |direction|
    rays = o3c.Tensor(np.hstack([O, D]).astype(np.float32))
    cl_best = float("inf")
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        ans = scene.cast_rays(rays, nthreads=nt)
        cl_best = min(cl_best, time.perf_counter() - t0)
    t_hit = ans["t_hit"].numpy().astype(np.float32).reshape(-1)
    prim = ans["primitive_ids"].numpy().astype(np.uint32).reshape(-1)

    if args.out:
        np.savez(args.out, occluded=occluded.astype(np.uint8), t_hit=t_hit, primitive_ids=prim)

    print(json.dumps({
        "peer": "open3d",
        "version": o3d.__version__,
        "rays": M,
        "triangles": int(len(F)),
        "build_s": build_s,
        "occlusion_s": occ_best,
        "occlusion_rays_per_s": M / occ_best if occ_best > 0 else None,
        "closest_s": cl_best,
        "closest_rays_per_s": M / cl_best if cl_best > 0 else None,
        "threads": nt,
        "cores": os.cpu_count(),
    }))


if __name__ == "__main__":
    main()
