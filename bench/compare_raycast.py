"""Compares vapo-synth's ray-cast results (rust_output.npz) with the Open3D peer's (OUT.npz) on the same rays.

Usage: python bench/compare_raycast.py RUST.npz OPEN3D.npz
Prints one JSON line: occlusion disagreements, hit/miss disagreements and the largest |t| difference of
rays both hit. Open3D (Embree) works in f32 with inclusive segment ends; vapo-synth tests triangles in f64,
so a handful of grazing rays may differ.
"""
import json
import sys

import numpy as np

a = np.load(sys.argv[1])
b = np.load(sys.argv[2])
occ = int(np.count_nonzero(a["occluded"].astype(bool) != b["occluded"].astype(bool)))
ha, hb = np.isfinite(a["t_hit"]), np.isfinite(b["t_hit"])
both = ha & hb
dt = float(np.abs(a["t_hit"][both] - b["t_hit"][both]).max()) if both.any() else 0.0
print(json.dumps({"rays": int(a["occluded"].size), "occluded": int(a["occluded"].sum()),
                  "occlusion_disagreements": occ, "hit_disagreements": int(np.count_nonzero(ha != hb)),
                  "max_abs_t_diff": dt}))
