"""The peer of `vapo-synth report recon`: Chamfer distance of each single-view reconstruction of a set
against a CAD mesh, with trimesh (area-uniform surface samples) and scipy (cKDTree nearest neighbours),
as a user without vapo-synth would compute it.

Usage: python bench/peers/chamfer_trimesh.py SET.json CAD.ply [--samples 10000] [--seed 0]
Prints one JSON line: per view the symmetric Chamfer distance (mean of the two mean nearest-neighbour
distances) in % of the CAD diameter (exact maximum vertex distance), the floor (CAD against itself) and
the seconds taken. Handles manifests with explicit `mesh_to_object` transforms or the wonder3d preset.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, cKDTree
from scipy.spatial.distance import pdist

SWAP = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])


def diameter(points):
    hull = points[ConvexHull(points).vertices]
    return float(pdist(hull).max())


def to_object(view, verts, manifest):
    R = np.array(view["cam_R_m2c"], dtype=np.float64).reshape(3, 3)
    if manifest.get("preset") == "wonder3d":
        y = verts @ (R.T @ SWAP).T
        c = 0.5 * (y.min(0) + y.max(0))
        s = manifest["diameter"] / diameter(y) if "diameter" in manifest else manifest["scale"]
        return c + s * (y - c)
    m = view["mesh_to_object"]
    L = np.array(m["rotation"], dtype=np.float64).reshape(3, 3)
    return m.get("scale", 1.0) * verts @ L.T + np.array(m["translation"], dtype=np.float64)


def samples(mesh, n, seed):
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return np.asarray(pts, dtype=np.float64)


def chamfer(a, b):
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return 0.5 * (da.mean() + db.mean())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("set")
    ap.add_argument("cad")
    ap.add_argument("--samples", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    t0 = time.perf_counter()
    set_path = Path(a.set)
    manifest = json.loads(set_path.read_text())
    cad = trimesh.load(a.cad, process=False, force="mesh")
    d = diameter(np.asarray(cad.vertices, dtype=np.float64))
    cad_s = samples(cad, a.samples, a.seed)
    floor = chamfer(samples(cad, a.samples, a.seed + 1), cad_s)
    views = []
    for i, v in enumerate(manifest["views"]):
        m = trimesh.load(set_path.parent / v["mesh"], process=False, force="mesh")
        verts = to_object(v, np.asarray(m.vertices, dtype=np.float64), manifest)
        m = trimesh.Trimesh(verts, np.asarray(m.faces), process=False)
        views.append(100.0 * chamfer(samples(m, a.samples, a.seed + 2 + i), cad_s) / d)
    print(json.dumps({"impl": "trimesh + scipy cKDTree", "views_percent": views,
                      "sampling_floor_percent": 100.0 * floor / d, "cad_diameter": d,
                      "seconds": round(time.perf_counter() - t0, 3)}))


if __name__ == "__main__":
    main()
