#!/usr/bin/env python3
"""PIL + numpy peer of `vapo-synth label`: keypoint labels for every instance of an existing BOP split.

Usage:
    OPENBLAS_NUM_THREADS=1 python bench/peers/label_dataset_pil.py ROOT SPLIT OUTDIR

Reads (BOP layout, never modified):
    ROOT/models_kp/obj_{id:06d}.npz            object cards: keypoints f32 (N,3), normals f32 (N,3),
                                               t_ppr f32 (N,N) (other keys ignored)
    ROOT/SPLIT/{scene:06d}/scene_gt.json       im_id -> [{obj_id, cam_R_m2c (9, row-major), cam_t_m2c (3, mm)}]
    ROOT/SPLIT/{scene:06d}/scene_camera.json   im_id -> {cam_K (9, row-major), depth_scale}
    ROOT/SPLIT/{scene:06d}/mask_visib/{im:06d}_{gt:06d}.png   8-bit visible masks (nonzero = visible)

Writes, per image, OUTDIR/{scene:06d}/kp/{im:06d}.npz (np.savez, uncompressed) with
    v_ex, v_in, v u8 (inst,N); importance f32 (inst,N); uv f32 (inst,N,2); selected i32 (inst,N//2);
    fallback u8 (inst,); gt_ids i32 (inst,) (index into scene_gt)
and, per scene, OUTDIR/{scene:06d}/scene_kp_info.json (im_id -> per instance n_ex, n_in, n_vis, fallback,
symmetry, cam_R_m2c_canon, cam_t_m2c_canon) so that the peer does the same work as the `label` command.

The label math is that of bench/peers/labels_numpy.py (DESIGN.md section 5). The objects are assumed
asymmetric: no symmetry canonicalisation, so the canonical pose is the annotated pose. An image with no
instances gets arrays with zero rows and N = 0.

Cards are loaded once up front (and converted to float64 then); that is not timed. Everything else is:
JSON parsing, mask decoding, label math and writing. Prints one JSON line:
    {"peer": "pil+numpy", "images": ..., "instances": ..., "seconds": ..., "images_per_s": ...}
"""

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

# labels_numpy.py sits next to this file; running `python bench/peers/label_dataset_pil.py` puts this
# folder on sys.path, but make the import work from anywhere.
sys.path.insert(0, str(Path(__file__).resolve().parent))
from labels_numpy import instance_labels  # noqa: E402

MIN_VISIBLE_FRACTION = 0.1  # DESIGN.md section 5 default
CARD_RE = re.compile(r"^obj_(\d{6})\.npz$")
SCENE_RE = re.compile(r"^\d{6}$")


def load_cards(root):
    """obj_id -> (keypoints f64 (N,3), normals f64 (N,3), t_ppr f64 (N,N)), from ROOT/models_kp/."""
    cards = {}
    kp_dir = Path(root) / "models_kp"
    for path in sorted(kp_dir.glob("obj_*.npz")):
        m = CARD_RE.match(path.name)
        if not m:
            continue
        with np.load(path, allow_pickle=False) as card:
            keypoints = np.ascontiguousarray(card["keypoints"], dtype=np.float64)
            normals = np.ascontiguousarray(card["normals"], dtype=np.float64)
            t_ppr = np.ascontiguousarray(card["t_ppr"], dtype=np.float64)
        n = keypoints.shape[0]
        if normals.shape != (n, 3) or t_ppr.shape != (n, n):
            sys.exit(f"{path}: inconsistent shapes keypoints {keypoints.shape}, normals {normals.shape}, "
                     f"t_ppr {t_ppr.shape}")
        cards[int(m.group(1))] = (keypoints, normals, t_ppr)
    if not cards:
        sys.exit(f"no object cards (obj_XXXXXX.npz) in {kp_dir}")
    return cards


def decode_mask(path):
    """Visible mask as a 2-D array (nonzero = visible), decoded with PIL."""
    with Image.open(path) as img:
        mask = np.asarray(img)
    if mask.ndim == 3:  # not BOP's 8-bit grey, but tolerate RGB(A) masks
        mask = mask.max(axis=2)
    return mask


def label_image(scene_dir, im_id, gts, cam, cards):
    """Labels of every instance of one image: (dict of stacked arrays for the npz, per-instance info)."""
    K = np.asarray(cam["cam_K"], dtype=np.float64).reshape(3, 3)
    rows, info = [], []
    for gt_id, gt in enumerate(gts):
        obj_id = int(gt["obj_id"])
        if obj_id not in cards:
            sys.exit(f"{scene_dir}/scene_gt.json: image {im_id} instance {gt_id}: no card for obj_id {obj_id}")
        keypoints, normals, t_ppr64 = cards[obj_id]
        R = np.asarray(gt["cam_R_m2c"], dtype=np.float64).reshape(3, 3)
        t = np.asarray(gt["cam_t_m2c"], dtype=np.float64).reshape(3)
        mask = decode_mask(scene_dir / "mask_visib" / f"{im_id:06d}_{gt_id:06d}.png")
        lab = instance_labels(keypoints, normals, t_ppr64, K, R, t, mask, MIN_VISIBLE_FRACTION)
        rows.append(lab)
        info.append({
            "n_ex": int(np.count_nonzero(lab["v_ex"])),
            "n_in": int(np.count_nonzero(lab["v_in"])),
            "n_vis": lab["n_vis"],
            "fallback": bool(lab["fallback"]),
            "symmetry": None,  # asymmetric objects: the annotated pose is canonical
            "cam_R_m2c_canon": [float(x) for x in R.reshape(-1)],
            "cam_t_m2c_canon": [float(x) for x in t],
        })
    if rows:
        n = {r["v"].shape[0] for r in rows}
        if len(n) != 1:
            sys.exit(f"{scene_dir}: image {im_id} mixes cards with different N {sorted(n)}")
        arrays = {
            "v_ex": np.stack([r["v_ex"] for r in rows]).astype(np.uint8),
            "v_in": np.stack([r["v_in"] for r in rows]).astype(np.uint8),
            "v": np.stack([r["v"] for r in rows]).astype(np.uint8),
            "importance": np.stack([r["importance"] for r in rows]).astype(np.float32),
            "uv": np.stack([r["uv"] for r in rows]).astype(np.float32),
            "selected": np.stack([r["selected"] for r in rows]).astype(np.int32),
            "fallback": np.array([r["fallback"] for r in rows], dtype=np.uint8),
            "gt_ids": np.arange(len(rows), dtype=np.int32),
        }
    else:
        arrays = {
            "v_ex": np.zeros((0, 0), np.uint8), "v_in": np.zeros((0, 0), np.uint8),
            "v": np.zeros((0, 0), np.uint8), "importance": np.zeros((0, 0), np.float32),
            "uv": np.zeros((0, 0, 2), np.float32), "selected": np.zeros((0, 0), np.int32),
            "fallback": np.zeros(0, np.uint8), "gt_ids": np.zeros(0, np.int32),
        }
    return arrays, info


def label_split(root, split, outdir, cards):
    """Label every scene of ROOT/SPLIT into OUTDIR; returns (images, instances)."""
    split_dir = Path(root) / split
    scenes = sorted(p for p in split_dir.iterdir() if SCENE_RE.match(p.name) and (p / "scene_gt.json").is_file())
    if not scenes:
        sys.exit(f"no scenes (NNNNNN/scene_gt.json) under {split_dir}")
    n_images = n_instances = 0
    for scene_dir in scenes:
        with open(scene_dir / "scene_gt.json") as f:
            scene_gt = json.load(f)
        with open(scene_dir / "scene_camera.json") as f:
            scene_camera = json.load(f)
        out_scene = Path(outdir) / scene_dir.name
        (out_scene / "kp").mkdir(parents=True, exist_ok=True)
        kp_info = {}
        for key in sorted(scene_gt, key=int):
            im_id = int(key)
            if key not in scene_camera:
                sys.exit(f"{scene_dir}/scene_camera.json: no entry for image {key}")
            arrays, info = label_image(scene_dir, im_id, scene_gt[key], scene_camera[key], cards)
            np.savez(out_scene / "kp" / f"{im_id:06d}.npz", **arrays)
            kp_info[str(im_id)] = info
            n_images += 1
            n_instances += len(info)
        with open(out_scene / "scene_kp_info.json", "w") as f:
            json.dump(kp_info, f, indent=2)
    return n_images, n_instances


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", help="BOP dataset root (holds models_kp/ and SPLIT/)")
    ap.add_argument("split", help="split folder, e.g. train_pbr or test")
    ap.add_argument("outdir", help="where OUTDIR/{scene:06d}/kp/*.npz are written")
    args = ap.parse_args(argv)

    cards = load_cards(args.root)  # not timed
    t0 = time.perf_counter()
    n_images, n_instances = label_split(args.root, args.split, args.outdir, cards)
    seconds = time.perf_counter() - t0
    print(json.dumps({
        "peer": "pil+numpy",
        "images": n_images,
        "instances": n_instances,
        "seconds": seconds,
        "images_per_s": n_images / seconds if seconds > 0 else None,
    }))


if __name__ == "__main__":
    main()
