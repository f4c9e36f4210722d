"""`vapo-synth demo` (and a CAD-free job) end to end, read with json, PIL and numpy only, as a BOP user would: the layout of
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
    check_bop_dataset(out, images=12, n_kp=256)


def check_bop_dataset(out, images, n_kp):
    """Checks a rendered BOP dataset with one chunk: layout, and every file against every other."""
    cam = json.loads((out / "camera.json").read_text())
    assert {"cx", "cy", "fx", "fy", "width", "height", "depth_scale"} <= set(cam)
    w, h = cam["width"], cam["height"]
    infos = json.loads((out / "models" / "models_info.json").read_text())
    model_ids = sorted(int(k) for k in infos)
    for k in model_ids:
        assert (out / "models" / f"obj_{k:06d}.ply").is_file()
        card = np.load(out / "models_kp" / f"obj_{k:06d}.npz")
        assert card["keypoints"].shape == (n_kp, 3)
    chunks = sorted(p for p in (out / SPLIT).iterdir())
    assert [c.name for c in chunks] == ["000000"]
    chunk = chunks[0]
    gt = json.loads((chunk / "scene_gt.json").read_text())
    cams = json.loads((chunk / "scene_camera.json").read_text())
    info = json.loads((chunk / "scene_gt_info.json").read_text())
    kp_info = json.loads((chunk / "scene_kp_info.json").read_text())
    assert sorted(gt, key=int) == [str(i) for i in range(images)]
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
        assert kp["v"].shape == (len(insts), n_kp)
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
    return gt


def torus_ply(path, R=40.0, r=15.0, nu=48, nv=24):
    """An ASCII PLY torus about z (non-convex: its inner side hides parts of itself)."""
    u = np.arange(nu) * 2 * np.pi / nu
    v = np.arange(nv) * 2 * np.pi / nv
    uu, vv = np.meshgrid(u, v, indexing="ij")
    pts = np.stack([(R + r * np.cos(vv)) * np.cos(uu), (R + r * np.cos(vv)) * np.sin(uu), r * np.sin(vv)], -1)
    pts = pts.reshape(-1, 3)
    idx = lambda i, j: (i % nu) * nv + (j % nv)
    faces = []
    for i in range(nu):
        for j in range(nv):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            faces += [(a, b, c), (a, c, d)]
    lines = ["ply", "format ascii 1.0", f"element vertex {len(pts)}", "property float x", "property float y",
             "property float z", f"element face {len(faces)}", "property list uchar int vertex_indices",
             "end_header"]
    lines += [f"{p[0]:.6f} {p[1]:.6f} {p[2]:.6f}" for p in pts]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return pts


def rotation_looking_along(d):
    z = d / np.linalg.norm(d)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def test_a_cad_free_job_loads_like_a_cad_dataset(vapo, tmp_path):
    """A reconstruction set (4 views of a torus, each written in its camera's frame with the similarity
    back into the object frame) rendered into a dataset that reads like a CAD one, plus the record of
    the nearest view per instance and each keypoint's source mesh."""
    set_dir = tmp_path / "torus"
    set_dir.mkdir()
    obj = torus_ply(tmp_path / "torus.ply")
    dirs = np.array([[0, 0, -1.0], [0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0]])
    views = []
    for i, d in enumerate(dirs):
        R = rotation_looking_along(d)
        text = (tmp_path / "torus.ply").read_text().splitlines()
        start = text.index("end_header") + 1
        for k, p in enumerate(obj):
            q = R @ p
            text[start + k] = f"{q[0]:.6f} {q[1]:.6f} {q[2]:.6f}"
        (set_dir / f"view_{i}.ply").write_text("\n".join(text) + "\n")
        views.append({"mesh": f"view_{i}.ply", "cam_R_m2c": R.reshape(-1).tolist(),
                      "mesh_to_object": {"rotation": R.T.reshape(-1).tolist(), "translation": [0, 0, 0]}})
    (set_dir / "set.json").write_text(json.dumps({"views": views}))
    spec = {"objects": [{"recon": "torus/set.json", "obj_id": 7}],
            "counts": {"images": 6, "views_per_scene": 3, "objects_per_scene": [1, 2]},
            "camera": {"fx": 300, "fy": 300, "cx": 160.5, "cy": 120.5, "width": 320, "height": 240},
            "scene": {"camera_distance": [300, 400]}, "keypoints": {"n": 64, "k": 8}, "seed": 9}
    (tmp_path / "job.json").write_text(json.dumps(spec))
    out = tmp_path / "out"
    vapo("render", tmp_path / "job.json", "--out", out)
    gt = check_bop_dataset(out, images=6, n_kp=64)
    card = np.load(out / "models_kp" / "obj_000007.npz")
    meta = json.loads((out / "models_kp" / "obj_000007.json").read_text())
    assert meta["recon"]["keypoints_per_view"] == [16, 16, 16, 16]
    assert sorted(np.bincount(card["source_mesh"])) == [16, 16, 16, 16]
    # Keypoints lie on the torus (the views are exact reconstructions) and face their source view.
    kp = card["keypoints"].astype(np.float64)
    rho = np.hypot(kp[:, 0], kp[:, 1])
    assert np.allclose(np.hypot(rho - 40.0, kp[:, 2]), 15.0, atol=0.05)
    view_dirs = dirs[card["source_mesh"]]
    assert ((card["normals"] * -view_dirs).sum(1) > 0).all()
    # The nearest view per instance: recomputed from scene_gt (bbox centre from models_info).
    chunk = out / "train_pbr" / "000000"
    rv = json.loads((chunk / "scene_recon_view.json").read_text())
    m = json.loads((out / "models" / "models_info.json").read_text())["7"]
    c = np.array([m["min_x"] + m["size_x"] / 2, m["min_y"] + m["size_y"] / 2, m["min_z"] + m["size_z"] / 2])
    for im, insts in gt.items():
        assert len(rv[im]) == len(insts)
        for g, e in zip(insts, rv[im]):
            R = np.array(g["cam_R_m2c"]).reshape(3, 3)
            x = R @ c + np.array(g["cam_t_m2c"])
            d = R.T @ (x / np.linalg.norm(x))
            assert e["view"] == int(np.argmax(dirs @ d))
            assert abs(e["angle_deg"] - np.degrees(np.arccos(np.clip((dirs @ d).max(), -1, 1)))) < 1e-6
