"""`vapo-synth demo` end to end, read with json, PIL and numpy only, as a BOP user would: the layout of
DESIGN.md section 8 and the consistency of every file with every other (poses, masks, depth, gt_info,
keypoint labels).
"""

import json
import re

import numpy as np
from PIL import Image

SPLIT = "train_pbr"


def test_demo_writes_a_consistent_bop_dataset(vapo, tmp_path):
    out = tmp_path / "demo"
    vapo("demo", "--out", out)
    assert (out / "contact_sheet.png").is_file()
    assert json.loads((out / "demo_job.json").read_text())["counts"]["images"] == 12
    cam = json.loads((out / "camera.json").read_text())
    assert {"cx", "cy", "fx", "fy", "width", "height", "depth_scale"} <= set(cam)
    w, h = cam["width"], cam["height"]
    infos = json.loads((out / "models" / "models_info.json").read_text())
    model_ids = sorted(int(k) for k in infos)
    for k in model_ids:
        assert (out / "models" / f"obj_{k:06d}.ply").is_file()
        card = np.load(out / "models_kp" / f"obj_{k:06d}.npz")
        assert card["keypoints"].shape == (256, 3)
    chunks = sorted(p for p in (out / SPLIT).iterdir())
    assert [c.name for c in chunks] == ["000000"]
    chunk = chunks[0]
    gt = json.loads((chunk / "scene_gt.json").read_text())
    cams = json.loads((chunk / "scene_camera.json").read_text())
    info = json.loads((chunk / "scene_gt_info.json").read_text())
    kp_info = json.loads((chunk / "scene_kp_info.json").read_text())
    assert sorted(gt, key=int) == [str(i) for i in range(12)]
    assert set(gt) == set(cams) == set(info) == set(kp_info)
    K = None
    for im_key, insts in gt.items():
        im = int(im_key)
        c = cams[im_key]
        K = np.array(c["cam_K"]).reshape(3, 3)
        assert c["depth_scale"] == cam["depth_scale"]
        rgb = np.array(Image.open(chunk / "rgb" / f"{im:06d}.jpg"))
        assert rgb.shape == (h, w, 3) and rgb.dtype == np.uint8
        depth = np.array(Image.open(chunk / "depth" / f"{im:06d}.png")).astype(np.float64) * c["depth_scale"]
        assert depth.shape == (h, w)
        # The world-to-camera pose composes with each model's pose: R_w2c is a rotation.
        Rw = np.array(c["cam_R_w2c"]).reshape(3, 3)
        assert np.allclose(Rw @ Rw.T, np.eye(3), atol=1e-9)
        kp = np.load(chunk / "kp" / f"{im:06d}.npz")
        assert kp["v"].shape == (len(insts), 256)
        assert list(kp["gt_ids"]) == list(range(len(insts)))
        union = np.zeros((h, w), bool)
        for gt_id, g in enumerate(insts):
            assert g["obj_id"] in model_ids
            R = np.array(g["cam_R_m2c"]).reshape(3, 3)
            t = np.array(g["cam_t_m2c"])
            assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and t[2] > 0
            mask = np.array(Image.open(chunk / "mask" / f"{im:06d}_{gt_id:06d}.png"))
            visib = np.array(Image.open(chunk / "mask_visib" / f"{im:06d}_{gt_id:06d}.png"))
            assert set(np.unique(mask)) <= {0, 255} and set(np.unique(visib)) <= {0, 255}
            mask, visib = mask > 0, visib > 0
            assert not (visib & ~mask).any(), "mask_visib outside mask"
            assert not (visib & union).any(), "mask_visib overlap"
            union |= visib
            e = info[im_key][gt_id]
            assert e["px_count_visib"] == visib.sum()
            assert e["px_count_all"] >= mask.sum()
            assert e["px_count_valid"] == (mask & (depth > 0)).sum()
            assert abs(e["visib_fract"] - (visib.sum() / e["px_count_all"] if e["px_count_all"] else 0)) < 1e-12
            if visib.any():
                ys, xs = np.nonzero(visib)
                assert e["bbox_visib"] == [xs.min(), ys.min(), xs.max() - xs.min(), ys.max() - ys.min()]
                # The object's centre (bbox centre of its model) projects near its visible mask's box.
                m = infos[str(g["obj_id"])]
                centre = np.array([m["min_x"] + m["size_x"] / 2, m["min_y"] + m["size_y"] / 2,
                                   m["min_z"] + m["size_z"] / 2])
                x = R @ centre + t
                u, v = K[0, 0] * x[0] / x[2] + K[0, 2], K[1, 1] * x[1] / x[2] + K[1, 2]
                bx, by, bw, bh = e["bbox_obj"]
                assert bx - 2 <= u <= bx + bw + 2 and by - 2 <= v <= by + bh + 2
                # Visible pixels have depth, and it is at the object's distance.
                d = depth[visib]
                assert (d > 0).all()
                assert abs(np.median(d) - x[2]) < m["diameter"]
            else:
                assert e["bbox_visib"] == [-1, -1, -1, -1] and e["bbox_obj"] == [-1, -1, -1, -1]
            # Keypoint labels: V_ex is set only where the visible mask is.
            uv = kp["uv"][gt_id]
            vex = kp["v_ex"][gt_id].astype(bool)
            px = np.floor(uv[vex]).astype(int)
            assert visib[px[:, 1], px[:, 0]].all()
            assert kp_info[im_key][gt_id]["n_vis"] == int(kp["v"][gt_id].sum())
        # The plane is everywhere below the horizon: most pixels have depth.
        assert (depth > 0).mean() > 0.3
