"""Peer of `vapo-synth render-gt` (masks + scene_gt_info + PNG writes, no labels): bop_toolkit's
`calc_gt_masks.py` + `calc_gt_info.py` algorithm with pyrender as the renderer (what BlenderProc's BOP
writer uses for masks), on llvmpipe through EGL here.

Per image: the scene depth (all objects), then per object its depth alone at image size (mask; mask_visib
by bop_toolkit's bop19 rule against the scene depth, delta 15 mm) and alone on the 3x canvas
(px_count_all, bbox_obj), the gt_info fields, and the mask PNGs written with PIL.

    python render_gt_pyrender.py DATASET_ROOT SPLIT OUT_DIR
Prints one JSON line with the timing. Writes OUT_DIR/<scene>/{mask,mask_visib}/*.png and scene_gt_info.json.
"""

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import json
import sys
import time
from pathlib import Path

import numpy as np
import pyrender
import trimesh
from PIL import Image

DELTA = 15.0
# OpenCV camera axes (x right, y down, z forward) -> OpenGL (x right, y up, z backward).
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def dist_image(depth, K):
    h, w = depth.shape
    xs, ys = np.meshgrid(np.arange(w), np.arange(h))
    X = (xs - K[0, 2]) * depth / K[0, 0]
    Y = (ys - K[1, 2]) * depth / K[1, 1]
    return np.sqrt(X**2 + Y**2 + depth**2)


def bbox(ys, xs):
    return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min()), int(ys.max() - ys.min())]


def main():
    root, split, out = Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3])
    cam = json.loads((root / "camera.json").read_text())
    w, h = cam["width"], cam["height"]
    meshes = {}
    for p in sorted((root / "models").glob("obj_*.ply")):
        tm = trimesh.load(p, process=False)
        meshes[int(p.stem[4:])] = pyrender.Mesh.from_trimesh(tm, smooth=False)
    # One renderer (meshes bind to one GL context); the viewport switches to the 3x canvas and back.
    renderer = pyrender.OffscreenRenderer(w, h)
    flags = pyrender.RenderFlags.DEPTH_ONLY
    images = 0
    t0 = time.perf_counter()
    for scene_dir in sorted(p for p in (root / split).iterdir() if p.is_dir()):
        gts = json.loads((scene_dir / "scene_gt.json").read_text())
        cams = json.loads((scene_dir / "scene_camera.json").read_text())
        od = out / scene_dir.name
        (od / "mask").mkdir(parents=True, exist_ok=True)
        (od / "mask_visib").mkdir(parents=True, exist_ok=True)
        infos = {}
        for im_key, insts in gts.items():
            im = int(im_key)
            K = np.array(cams[im_key]["cam_K"], dtype=np.float64).reshape(3, 3)
            camera = pyrender.IntrinsicsCamera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], znear=1.0, zfar=20000.0)
            camera_large = pyrender.IntrinsicsCamera(
                K[0, 0], K[1, 1], K[0, 2] + w, K[1, 2] + h, znear=1.0, zfar=20000.0
            )
            poses = []
            for g in insts:
                m = np.eye(4)
                m[:3, :3] = np.array(g["cam_R_m2c"]).reshape(3, 3)
                m[:3, 3] = g["cam_t_m2c"]
                poses.append(CV_TO_GL @ m)

            def render(objs, cam_node, size):
                renderer.viewport_width, renderer.viewport_height = size
                s = pyrender.Scene()
                s.add(cam_node, pose=np.eye(4))
                for k in objs:
                    s.add(meshes[insts[k]["obj_id"]], pose=poses[k])
                return renderer.render(s, flags=flags)

            depth_scene = render(range(len(insts)), camera, (w, h))
            dist_scene = dist_image(depth_scene, K)
            entries = []
            for k in range(len(insts)):
                depth_gt = render([k], camera, (w, h))
                dist_gt = dist_image(depth_gt, K)
                visib = (dist_gt > 0) & ((dist_gt - dist_scene <= DELTA) | (dist_scene == 0))
                mask = depth_gt > 0
                large_mask = render([k], camera_large, (3 * w, 3 * h)) > 0
                px_all = int(large_mask.sum())
                px_visib = int(visib.sum())
                e = {"bbox_obj": [-1] * 4, "bbox_visib": [-1] * 4, "px_count_all": px_all,
                     "px_count_valid": int((depth_scene[mask] > 0).sum()), "px_count_visib": px_visib,
                     "visib_fract": px_visib / px_all if px_all > 0 else 0.0}
                if px_visib > 0:
                    ys, xs = large_mask.nonzero()
                    e["bbox_obj"] = bbox(ys - h, xs - w)
                    ys, xs = visib.nonzero()
                    e["bbox_visib"] = bbox(ys, xs)
                entries.append(e)
                Image.fromarray(mask.astype(np.uint8) * 255).save(od / "mask" / f"{im:06d}_{k:06d}.png")
                Image.fromarray(visib.astype(np.uint8) * 255).save(od / "mask_visib" / f"{im:06d}_{k:06d}.png")
            infos[im_key] = entries
            images += 1
        (od / "scene_gt_info.json").write_text(json.dumps(infos))
    dt = time.perf_counter() - t0
    print(json.dumps({"impl": "pyrender (bop_toolkit calc_gt_masks + calc_gt_info)", "renderer":
                      "llvmpipe (GL, EGL)", "images": images, "seconds": round(dt, 3),
                      "frames_per_s": round(images / dt, 2)}))


if __name__ == "__main__":
    main()
