#!/usr/bin/env python3
"""numpy peer for per-instance VAPO keypoint labels (DESIGN.md section 5).

This is the reference a Python data loader would run: one Python iteration per object instance,
vectorised over the N keypoints with numpy. The Rust `labels` module is benchmarked against it on the
same input, and its outputs are written so the two can be compared array by array.

Usage:
    OPENBLAS_NUM_THREADS=1 python bench/peers/labels_numpy.py INPUT.npz OUTPUT.npz [--repeat R]

INPUT.npz keys:
    keypoints            f64 (N,3)    model-frame keypoints, mm
    normals              f64 (N,3)    model-frame unit normals
    t_ppr                f32 (N,N)    Personalized-PageRank matrix (column-stochastic)
    K                    f64 (3,3)    camera intrinsics
    R                    f64 (M,3,3)  model-to-camera rotations
    t                    f64 (M,3)    model-to-camera translations, mm
    masks                u8 (Mm,H,W)  visible masks; instance i uses masks[i % Mm], nonzero = set
    min_visible_fraction f64 ()       fallback threshold on N_vis / N

OUTPUT.npz keys (uncompressed):
    v_ex u8 (M,N), v_in u8 (M,N), importance f32 (M,N), selected i32 (M,N//2), fallback u8 (M,)

Prints one JSON line to stdout:
    {"peer": "numpy", "instances": M, "n": N, "seconds": best, "instances_per_s": M / best,
     "openblas_threads": $OPENBLAS_NUM_THREADS}
Only the instance loop is timed (best of R repeats); loading, the one-off f32 -> f64 conversion of
t_ppr and writing the output are not.

The label math (DESIGN.md sections 3 and 5, paper equations named in brackets):
    X = R p + t (camera frame);  u = fx X/Z + cx,  v = fy Y/Z + cy
    V_ex = 1 iff Z > 0, (floor u, floor v) inside [0,W) x [0,H) and mask set there   [visib_external]
    V_in = 1 iff d . n > 0 (strictly), d = -(R p + t), n = R n_p    [visib_inner, direction_vector,
                                                                     normal_camera_space]
    V = V_ex V_in;  s = V / N_vis;  r = T_ppr s  (r = 0 when N_vis = 0)
    selection: the N//2 keypoints of highest r ordered by (r desc, index asc); when
    N_vis / N < min_visible_fraction, the first N//2 keypoints (FPS order) and fallback = 1.
"""

import argparse
import json
import os
import sys
import time

import numpy as np


def project(X, K):
    """Pixel coordinates (u, v) of camera-frame points X (N,3), bop_toolkit's convention.

    u = fx X/Z + cx, v = fy Y/Z + cy (skew ignored, as in DESIGN.md section 3). Points with Z <= 0 get
    whatever the division gives (inf/nan/behind-camera values); callers must test Z > 0 themselves.
    """
    Z = X[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * X[:, 0] / Z + K[0, 2]
        v = K[1, 1] * X[:, 1] / Z + K[1, 2]
    return u, v


def external_visibility(Z, u, v, mask):
    """V_ex as a bool array (Eq. visib_external).

    A point's pixel is (floor u, floor v); floor(u) lies in [0, W) iff 0 <= u < W, so the inside test is
    done on the floats (comparisons with nan are False, so non-finite projections are never inside).
    """
    H, W = mask.shape
    inside = (Z > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    v_ex = np.zeros(Z.shape[0], dtype=bool)
    idx = np.flatnonzero(inside)
    cols = np.floor(u[idx]).astype(np.intp)
    rows = np.floor(v[idx]).astype(np.intp)
    v_ex[idx] = mask[rows, cols] != 0
    return v_ex


def internal_visibility(X, normals_cam):
    """V_in as a bool array: d . n > 0 strictly, d = -(R p + t) (Eqs. visib_inner, direction_vector)."""
    return np.einsum("ij,ij->i", -X, normals_cam) > 0


def importance_and_selection(vis, t_ppr64, min_visible_fraction):
    """r = T_ppr s with s = V / N_vis (r = 0 if N_vis = 0) and the selected keypoints.

    Returns (r f64 (N,), selected intp (N//2,), fallback bool, n_vis int). The selection is the first
    N//2 entries of a *stable* argsort of -r, i.e. ordered by (r desc, index asc); in fallback it is
    arange(N//2), the first keypoints in FPS order (evenly distributed).
    """
    n = vis.shape[0]
    n_sel = n // 2
    n_vis = int(np.count_nonzero(vis))
    if n_vis > 0:
        s = vis / n_vis  # float64 restart vector
        r = t_ppr64 @ s
    else:
        r = np.zeros(n, dtype=np.float64)
    fallback = (n_vis / n) < min_visible_fraction if n > 0 else True
    if fallback:
        selected = np.arange(n_sel)
    else:
        selected = np.argsort(-r, kind="stable")[:n_sel]
    return r, selected, fallback, n_vis


def instance_labels(keypoints, normals, t_ppr64, K, R, t, mask, min_visible_fraction):
    """All labels of one instance (pose R, t; camera K; visible mask (H,W), nonzero = set).

    keypoints, normals: f64 (N,3) in the model frame; t_ppr64: f64 (N,N).
    Returns a dict with v_ex, v_in, v (bool (N,)), importance (f64 (N,)), uv (f64 (N,2)),
    selected (intp (N//2,)), fallback (bool), n_vis (int).
    """
    X = keypoints @ R.T + t  # x_c = R x_m + t, row-wise
    u, v = project(X, K)
    v_ex = external_visibility(X[:, 2], u, v, mask)
    v_in = internal_visibility(X, normals @ R.T)  # n = R n_p
    vis = v_ex & v_in
    r, selected, fallback, n_vis = importance_and_selection(vis, t_ppr64, min_visible_fraction)
    return {
        "v_ex": v_ex,
        "v_in": v_in,
        "v": vis,
        "importance": r,
        "uv": np.stack([u, v], axis=1),
        "selected": selected,
        "fallback": fallback,
        "n_vis": n_vis,
    }


def load_input(path):
    """Read and validate INPUT.npz; returns a dict of arrays in the dtypes the loop uses."""
    with np.load(path, allow_pickle=False) as data:
        missing = {"keypoints", "normals", "t_ppr", "K", "R", "t", "masks", "min_visible_fraction"} - set(
            data.files
        )
        if missing:
            sys.exit(f"{path}: missing keys {sorted(missing)}")
        arrays = {k: data[k] for k in data.files}
    keypoints = np.ascontiguousarray(arrays["keypoints"], dtype=np.float64)
    normals = np.ascontiguousarray(arrays["normals"], dtype=np.float64)
    t_ppr = np.asarray(arrays["t_ppr"])
    K = np.asarray(arrays["K"], dtype=np.float64)
    R = np.ascontiguousarray(arrays["R"], dtype=np.float64)
    t = np.ascontiguousarray(arrays["t"], dtype=np.float64)
    masks = np.asarray(arrays["masks"])
    mvf = float(arrays["min_visible_fraction"])
    n = keypoints.shape[0]
    m = R.shape[0]
    checks = [
        (keypoints.shape == (n, 3), f"keypoints has shape {keypoints.shape}, expected (N,3)"),
        (normals.shape == (n, 3), f"normals has shape {normals.shape}, expected ({n},3)"),
        (t_ppr.shape == (n, n), f"t_ppr has shape {t_ppr.shape}, expected ({n},{n})"),
        (K.shape == (3, 3), f"K has shape {K.shape}, expected (3,3)"),
        (R.shape == (m, 3, 3), f"R has shape {R.shape}, expected (M,3,3)"),
        (t.shape == (m, 3), f"t has shape {t.shape}, expected ({m},3)"),
        (masks.ndim == 3 and masks.shape[0] > 0, f"masks has shape {masks.shape}, expected (Mm,H,W), Mm>0"),
    ]
    for ok, msg in checks:
        if not ok:
            sys.exit(f"{path}: {msg}")
    return {"keypoints": keypoints, "normals": normals, "t_ppr": t_ppr, "K": K, "R": R, "t": t,
            "masks": masks, "min_visible_fraction": mvf}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("input", help="INPUT.npz")
    ap.add_argument("output", help="OUTPUT.npz")
    ap.add_argument("--repeat", type=int, default=3, help="time the loop R times and keep the best (default 3)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")

    d = load_input(args.input)
    keypoints, normals, K, R, t, masks = d["keypoints"], d["normals"], d["K"], d["R"], d["t"], d["masks"]
    mvf = d["min_visible_fraction"]
    m, n = R.shape[0], keypoints.shape[0]
    n_sel = n // 2
    n_masks = masks.shape[0]

    # r is computed in float64 (DESIGN.md section 3: label math in f64) from the stored f32 matrix. The
    # f32 -> f64 conversion is done ONCE here, outside the timed loop, as a data loader would do when it
    # loads an object card; the loop then runs a float64 matrix-vector product per instance.
    t_ppr64 = d["t_ppr"].astype(np.float64)

    v_ex = np.zeros((m, n), dtype=np.uint8)
    v_in = np.zeros((m, n), dtype=np.uint8)
    importance = np.zeros((m, n), dtype=np.float32)
    selected = np.zeros((m, n_sel), dtype=np.int32)
    fallback = np.zeros(m, dtype=np.uint8)

    best = float("inf")
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        for i in range(m):  # one instance at a time, as a data loader would
            lab = instance_labels(keypoints, normals, t_ppr64, K, R[i], t[i], masks[i % n_masks], mvf)
            v_ex[i] = lab["v_ex"]
            v_in[i] = lab["v_in"]
            importance[i] = lab["importance"]
            selected[i] = lab["selected"]
            fallback[i] = lab["fallback"]
        best = min(best, time.perf_counter() - t0)

    np.savez(args.output, v_ex=v_ex, v_in=v_in, importance=importance, selected=selected, fallback=fallback)
    print(json.dumps({
        "peer": "numpy",
        "instances": m,
        "n": n,
        "seconds": best,
        "instances_per_s": (m / best) if best > 0 else None,
        "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
    }))


if __name__ == "__main__":
    main()
