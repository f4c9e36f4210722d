"""Peer of `vapo-synth render` (frames written per second): the pyrender pipeline a BlenderProc-style
BOP writer runs, on the scenes vapo-synth sampled (its scene_gt / scene_camera, models and cards), so both
sides render the same poses.

Per image: one shaded RGB + depth render of the scene (the objects with their vertex colours,
metallic-roughness materials, a ground plane, a directional key light with shadows, ambient light;
pyrender's 4x MSAA), then one depth pass per object at image size (mask, and mask_visib where the object
is the visible surface) and one on bop_toolkit's 3x canvas (px_count_all, bbox_obj), the gt_info fields,
the keypoint labels with numpy (bench/peers/labels_numpy.py via label_dataset_pil.label_image), and the
files written with PIL (rgb JPEG q95, 16-bit depth PNG, mask PNGs) and numpy (kp npz).

    python render_pbr_pyrender.py DATASET_ROOT OUT_DIR
Prints one JSON line with the timing.
"""

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import json
import sys
import time
from pathlib import Path

import numpy as np

# pyrender 0.1.45 still uses `np.infty`, which numpy 2 removed (its shadow pass needs scene bounds).
if not hasattr(np, "infty"):
    np.infty = np.inf
import pyrender
import trimesh
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from label_dataset_pil import label_image, load_cards  # noqa: E402

CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def pose4(R, t):
    m = np.eye(4)
    m[:3, :3] = np.asarray(R, dtype=np.float64).reshape(3, 3)
    m[:3, 3] = t
    return m


def main():
    root, out = Path(sys.argv[1]), Path(sys.argv[2])
    cam = json.loads((root / "camera.json").read_text())
    w, h = cam["width"], cam["height"]
    meshes = {}
    for p in sorted((root / "models").glob("obj_*.ply")):
        tm = trimesh.load(p, process=False)
        meshes[int(p.stem[4:])] = pyrender.Mesh.from_trimesh(tm, smooth=True)  # vertex colours
    plane_tm = trimesh.creation.box(extents=[4000.0, 4000.0, 1.0])
    plane_tm.apply_translation([0, 0, -0.5])
    plane = pyrender.Mesh.from_trimesh(
        plane_tm, material=pyrender.MetallicRoughnessMaterial(baseColorFactor=[0.5, 0.45, 0.4, 1.0]))
    cards = load_cards(root)
    renderer = pyrender.OffscreenRenderer(w, h)
    images = 0
    t0 = time.perf_counter()
    for chunk in sorted(p for p in (root / "train_pbr").iterdir() if p.is_dir()):
        gts = json.loads((chunk / "scene_gt.json").read_text())
        cams = json.loads((chunk / "scene_camera.json").read_text())
        od = out / chunk.name
        for sub in ("rgb", "depth", "mask", "mask_visib", "kp"):
            (od / sub).mkdir(parents=True, exist_ok=True)
        infos, kp_info = {}, {}
        for key in sorted(gts, key=int):
            im, insts, c = int(key), gts[key], cams[key]
            K = np.array(c["cam_K"]).reshape(3, 3)
            camera = pyrender.IntrinsicsCamera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], znear=1.0, zfar=50000.0)
            camera_large = pyrender.IntrinsicsCamera(K[0, 0], K[1, 1], K[0, 2] + w, K[1, 2] + h,
                                                     znear=1.0, zfar=50000.0)
            w2c = pose4(c["cam_R_w2c"], c["cam_t_w2c"])
            poses = [CV_TO_GL @ pose4(g["cam_R_m2c"], g["cam_t_m2c"]) for g in insts]
            # Shaded scene.
            s = pyrender.Scene(ambient_light=[0.3, 0.3, 0.3], bg_color=[0.6, 0.7, 0.9, 1.0])
            s.add(camera, pose=np.eye(4))
            for g, p in zip(insts, poses):
                s.add(meshes[g["obj_id"]], pose=p)
            s.add(plane, pose=CV_TO_GL @ w2c)
            light_world = pose4(trimesh.transformations.rotation_matrix(0.6, [1, 0.3, 0])[:3, :3], [0, 0, 0])
            s.add(pyrender.DirectionalLight(color=np.ones(3), intensity=3.0), pose=CV_TO_GL @ w2c @ light_world)
            renderer.viewport_width, renderer.viewport_height = w, h
            rgb, depth = renderer.render(s, flags=pyrender.RenderFlags.SHADOWS_DIRECTIONAL)
            Image.fromarray(rgb).save(od / "rgb" / f"{im:06d}.jpg", quality=95)
            d16 = np.round(depth / c["depth_scale"])
            d16[(d16 > 65535) | (d16 < 0)] = 0
            Image.fromarray(d16.astype(np.uint16)).save(od / "depth" / f"{im:06d}.png")
            entries = []
            for k, (g, p) in enumerate(zip(insts, poses)):
                def render_alone(cam_node, size):
                    renderer.viewport_width, renderer.viewport_height = size
                    so = pyrender.Scene()
                    so.add(cam_node, pose=np.eye(4))
                    so.add(meshes[g["obj_id"]], pose=p)
                    return renderer.render(so, flags=pyrender.RenderFlags.DEPTH_ONLY)

                d_obj = render_alone(camera, (w, h))
                mask = d_obj > 0
                visib = mask & (np.abs(d_obj - depth) < 1.0)
                large = render_alone(camera_large, (3 * w, 3 * h)) > 0
                px_all, px_visib = int(large.sum()), int(visib.sum())
                e = {"bbox_obj": [-1] * 4, "bbox_visib": [-1] * 4, "px_count_all": px_all,
                     "px_count_valid": int((mask & (d16 > 0)).sum()), "px_count_visib": px_visib,
                     "visib_fract": px_visib / px_all if px_all else 0.0}
                if px_visib:
                    ys, xs = large.nonzero()
                    xs, ys = xs - w, ys - h
                    e["bbox_obj"] = [int(xs.min()), int(ys.min()), int(xs.max() - xs.min()), int(ys.max() - ys.min())]
                    ys, xs = visib.nonzero()
                    e["bbox_visib"] = [int(xs.min()), int(ys.min()), int(xs.max() - xs.min()), int(ys.max() - ys.min())]
                entries.append(e)
                Image.fromarray(mask.astype(np.uint8) * 255).save(od / "mask" / f"{im:06d}_{k:06d}.png")
                Image.fromarray(visib.astype(np.uint8) * 255).save(od / "mask_visib" / f"{im:06d}_{k:06d}.png")
            infos[key] = entries
            arrays, info = label_image(od, im, insts, c, cards)
            np.savez(od / "kp" / f"{im:06d}.npz", **arrays)
            kp_info[key] = info
            images += 1
        (od / "scene_gt_info.json").write_text(json.dumps(infos))
        (od / "scene_kp_info.json").write_text(json.dumps(kp_info))
    dt = time.perf_counter() - t0
    print(json.dumps({"impl": "pyrender PBR pipeline (BlenderProc-style BOP writer)", "renderer": "llvmpipe (GL, EGL)",
                      "images": images, "seconds": round(dt, 3), "frames_per_s": round(images / dt, 3)}))


if __name__ == "__main__":
    main()
