"""`vapo_synth.BopDataset` and `collate_instances` (issue 19, point 5) over chunks rendered by the real binary.

Every array an item holds is compared with an independent read of the files (json, PIL, numpy.load): the
BOP scene files, rgb/depth/mask PNGs and JPEGs, `kp/{im:06d}.npz` rows mapped to instances through their
`gt_ids`, `scene_kp_info.json` entries through their `gt_id`, and the object cards' keypoints. Items are
fetched by 2 worker processes (multiprocessing, spawn: the dataset is pickled to them; torch is not needed).
A BlenderProc-style copy (no `kp/`, `scene_kp_info.json` or `models_kp/`) gives `None` labels and the same
image fields.
"""

import json
import multiprocessing
import pickle
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import render_once
from PIL import Image

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / "python"))

from vapo_synth.bop import BopDataset, collate_instances  # noqa: E402

SPEC = {
    "objects": [{"builtin": "mug"}, {"builtin": "can"}, {"builtin": "spool"}],
    "counts": {"images": 5, "views_per_scene": 2, "objects_per_scene": [1, 3]},
    "camera": {"fx": 150, "fy": 150, "cx": 40, "cy": 30, "width": 80, "height": 60},
    "keypoints": {"n": 32, "k": 4},
    "output": {"layout": "bop", "chunk_size": 3},
    "seed": 11,
}
H, W, N_KP = 60, 80, 32
LABELS = ("v_ex", "v_in", "v", "importance", "uv", "selected", "fallback", "gt_ids", "kp_valid",
          "R_canon", "t_canon", "symmetry", "kp_info", "keypoints_3d")


@pytest.fixture(scope="module")
def rendered(vapo, tmp_path_factory):
    return render_once(vapo, tmp_path_factory, "bop", SPEC)


@pytest.fixture(scope="module")
def blenderproc_style(rendered, tmp_path_factory):
    """A copy of the rendered chunks with only what BlenderProc's BOP writer produces."""
    root = tmp_path_factory.mktemp("bproc") / "ds"
    (root / "train_pbr").mkdir(parents=True)
    shutil.copy(rendered / "camera.json", root / "camera.json")
    shutil.copytree(rendered / "models", root / "models")
    for chunk in sorted((rendered / "train_pbr").iterdir()):
        dst = root / "train_pbr" / chunk.name
        dst.mkdir()
        for sub in ("rgb", "depth", "mask", "mask_visib"):
            shutil.copytree(chunk / sub, dst / sub)
        for f in ("scene_gt.json", "scene_camera.json", "scene_gt_info.json"):
            shutil.copy(chunk / f, dst / f)
    return root


def expected(root, scene, im):
    """The per-image fields read independently of the package (json, PIL, numpy.load)."""
    d = Path(root) / "train_pbr" / f"{scene:06d}"
    gt = json.loads((d / "scene_gt.json").read_text())[str(im)]
    cam = json.loads((d / "scene_camera.json").read_text())[str(im)]
    n = len(gt)
    rgb = next((d / "rgb").glob(f"{im:06d}.*"))
    e = {
        "scene_id": scene,
        "im_id": im,
        "rgb": np.array(Image.open(rgb)),
        "depth": (np.array(Image.open(d / "depth" / f"{im:06d}.png")).astype(np.float64) * cam["depth_scale"]).astype(np.float32),
        "K": np.array(cam["cam_K"], dtype=np.float64).reshape(3, 3),
        "depth_scale": cam["depth_scale"],
        "R_w2c": np.array(cam["cam_R_w2c"]).reshape(3, 3),
        "t_w2c": np.array(cam["cam_t_w2c"]),
        "inst_id": np.arange(n),
        "obj_id": np.array([g["obj_id"] for g in gt]),
        "R": np.array([g["cam_R_m2c"] for g in gt]).reshape(n, 3, 3),
        "t": np.array([g["cam_t_m2c"] for g in gt]).reshape(n, 3),
        "mask": np.array([np.array(Image.open(d / "mask" / f"{im:06d}_{k:06d}.png")) > 0 for k in range(n)]),
        "mask_visib": np.array([np.array(Image.open(d / "mask_visib" / f"{im:06d}_{k:06d}.png")) > 0 for k in range(n)]),
        "gt_info": json.loads((d / "scene_gt_info.json").read_text())[str(im)],
    }
    kp_path = d / "kp" / f"{im:06d}.npz"
    if kp_path.exists():
        kp = np.load(kp_path)
        rows = [int(np.flatnonzero(kp["gt_ids"] == k)[0]) for k in range(n)]
        for name in ("v_ex", "v_in", "v", "importance", "uv", "selected", "fallback"):
            e[name] = kp[name][rows]
        e["gt_ids"] = kp["gt_ids"][rows]
        e["kp_valid"] = np.ones(n, dtype=bool)
        info = {x["gt_id"]: x for x in json.loads((d / "scene_kp_info.json").read_text())[str(im)]}
        e["kp_info"] = [info[k] for k in range(n)]
        e["symmetry"] = [info[k]["symmetry"] for k in range(n)]
        e["R_canon"] = np.array([info[k]["cam_R_m2c_canon"] for k in range(n)]).reshape(n, 3, 3)
        e["t_canon"] = np.array([info[k]["cam_t_m2c_canon"] for k in range(n)]).reshape(n, 3)
        cards = Path(root) / "models_kp"
        e["keypoints_3d"] = np.array([np.load(cards / f"obj_{g['obj_id']:06d}.npz")["keypoints"] for g in gt])
    return e


def assert_item_equals(item, want, where):
    for key, w in want.items():
        assert key in item, f"{where}: no {key}"
        got = item[key]
        if isinstance(w, np.ndarray):
            assert isinstance(got, np.ndarray), f"{where}: {key} is {type(got).__name__}"
            assert got.shape == w.shape, f"{where}: {key} shape {got.shape} != {w.shape}"
            assert np.array_equal(got, w), f"{where}: {key} differs"
        else:
            assert got == w, f"{where}: {key}: {got!r} != {w!r}"


# Worker side (spawned processes: the dataset arrives pickled).
_DS = None


def _init(blob):
    global _DS
    _DS = pickle.loads(blob)


def _fetch(i):
    return i, _DS[i], "torch" in sys.modules


def test_items_fetched_by_two_worker_processes_equal_the_files(rendered):
    ds = BopDataset(rendered, "train_pbr")
    sids_ims = [(s, i) for s in (0, 1) for i in sorted(int(k) for k in json.loads(
        (rendered / "train_pbr" / f"{s:06d}" / "scene_gt.json").read_text()))]
    assert ds.images == sids_ims and len(ds) == 5
    counts = {len(json.loads((rendered / "train_pbr" / f"{s:06d}" / "scene_gt.json").read_text())[str(i)])
              for s, i in sids_ims}
    assert len(counts) > 1, "the spec should give images with different instance counts"
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2, initializer=_init, initargs=(pickle.dumps(ds),)) as pool:
        results = pool.map(_fetch, range(len(ds)), chunksize=1)
    assert [i for i, _, _ in results] == list(range(len(ds)))
    assert not any(t for _, _, t in results), "a worker imported torch"
    for i, item, _ in results:
        scene, im = sids_ims[i]
        want = expected(rendered, scene, im)
        assert_item_equals(item, want, f"item {i} ({scene}/{im})")
        n = len(want["obj_id"])
        assert item["rgb"].dtype == np.uint8 and item["rgb"].shape == (H, W, 3)
        assert item["depth"].dtype == np.float32 and item["depth"].max() > 0
        assert item["mask"].dtype == bool and item["mask"].shape == (n, H, W)
        assert item["v_ex"].shape == (n, N_KP) and item["selected"].shape == (n, N_KP // 2)
        assert item["keypoints_3d"].shape == (n, N_KP, 3) and item["fallback"].dtype == bool
        # the visible mask lies inside the full one, and V = V_ex * V_in.
        assert not (item["mask_visib"] & ~item["mask"]).any()
        assert np.array_equal(item["v"], item["v_ex"] & item["v_in"])
    # the same items in this process, and a DataLoader-style index protocol.
    assert_item_equals(ds[-1], expected(rendered, *sids_ims[-1]), "ds[-1]")
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_per_instance_items_agree_with_per_image_items(rendered):
    per_image = BopDataset(rendered)
    per_inst = BopDataset(rendered, per="instance")
    total = sum(len(per_image[i]["obj_id"]) for i in range(len(per_image)))
    assert len(per_inst) == total
    j = 0
    for i in range(len(per_image)):
        img = per_image[i]
        for k in range(len(img["obj_id"])):
            it = per_inst[j]
            assert per_inst.index(j) == (img["scene_id"], img["im_id"], k)
            assert it["inst_id"] == k and it["obj_id"] == img["obj_id"][k]
            for key in ("scene_id", "im_id", "depth_scale"):
                assert it[key] == img[key]
            for key in ("rgb", "depth", "K"):
                assert np.array_equal(it[key], img[key])
            for key in ("R", "t", "mask", "mask_visib", "v_ex", "v_in", "v", "importance", "uv", "selected",
                        "R_canon", "t_canon", "keypoints_3d"):
                assert it[key].shape == img[key].shape[1:], key
                assert np.array_equal(it[key], img[key][k]), f"instance {j}: {key}"
            for key in ("gt_info", "kp_info", "symmetry"):
                assert it[key] == img[key][k]
            assert it["fallback"] == bool(img["fallback"][k]) and it["gt_ids"] == k
            j += 1


def test_a_blenderproc_style_chunk_has_none_labels_and_the_image_fields(rendered, blenderproc_style):
    ours = BopDataset(rendered)
    theirs = BopDataset(blenderproc_style)
    assert len(theirs) == len(ours)
    label_keys = set(LABELS)
    for i in range(len(ours)):
        a, b = ours[i], theirs[i]
        for key in label_keys:
            assert b[key] is None, f"item {i}: {key} should be None without kp/"
        want = expected(blenderproc_style, b["scene_id"], b["im_id"])
        assert_item_equals(b, want, f"blenderproc item {i}")
        for key in set(a) - label_keys:
            if isinstance(a[key], np.ndarray):
                assert np.array_equal(a[key], b[key]), key
            else:
                assert a[key] == b[key], key
    inst = BopDataset(blenderproc_style, per="instance")[0]
    assert inst["v_ex"] is None and inst["keypoints_3d"] is None and inst["mask"].shape == (H, W)
    # only some fields asked for
    light = BopDataset(blenderproc_style, load=("mask_visib",), scene_ids=[1])
    assert len(light) == 2 and "rgb" not in light[0] and "v_ex" not in light[0]
    assert light[0]["mask_visib"].shape[1:] == (H, W)


def test_collate_instances_concatenates_varying_instance_counts(rendered, blenderproc_style):
    ds = BopDataset(rendered)
    items = [ds[i] for i in range(len(ds))]
    counts = [len(x["obj_id"]) for x in items]
    b = collate_instances(items)
    total = sum(counts)
    assert b["rgb"].shape == (len(items), H, W, 3) and b["depth"].shape == (len(items), H, W)
    assert b["K"].shape == (len(items), 3, 3) and b["scene_id"].tolist() == [x["scene_id"] for x in items]
    assert b["num_instances"].tolist() == counts
    assert b["batch_index"].tolist() == [i for i, c in enumerate(counts) for _ in range(c)]
    assert b["mask"].shape == (total, H, W) and b["uv"].shape == (total, N_KP, 2)
    assert b["keypoints_3d"].shape == (total, N_KP, 3) and len(b["gt_info"]) == total
    for key in ("obj_id", "R", "t", "mask", "mask_visib", "v_ex", "importance", "selected", "R_canon"):
        assert np.array_equal(b[key], np.concatenate([x[key] for x in items])), key
    for row in range(total):
        i = b["batch_index"][row]
        k = row - sum(counts[:i])
        assert np.array_equal(b["mask_visib"][row], items[i]["mask_visib"][k])
        assert b["gt_info"][row] == items[i]["gt_info"][k]
    # per-instance items: one row each
    inst = BopDataset(rendered, per="instance")
    bi = collate_instances([inst[0], inst[3], inst[4]])
    assert bi["batch_index"].tolist() == [0, 1, 2] and bi["R"].shape == (3, 3, 3)
    assert np.array_equal(bi["v"][1], inst[3]["v"]) and bi["fallback"].dtype == bool
    # BlenderProc items: labels stay None
    bp = BopDataset(blenderproc_style)
    bb = collate_instances([bp[0], bp[3]])
    assert bb["v_ex"] is None and bb["keypoints_3d"] is None
    assert bb["mask"].shape[0] == counts[0] + counts[3]
    with pytest.raises(ValueError):
        collate_instances([items[0], inst[0]])
    try:
        import torch  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match=r"vapo-synth\[torch\]"):
            collate_instances(items, as_torch=True)
    else:
        t = collate_instances(items, as_torch=True)
        assert tuple(t["mask"].shape) == (total, H, W)


def test_bad_arguments_and_broken_files_raise_clear_errors(rendered, tmp_path):
    with pytest.raises(ValueError, match="per"):
        BopDataset(rendered, per="scene")
    with pytest.raises(ValueError, match="unknown"):
        BopDataset(rendered, load=("rgb", "normals"))
    with pytest.raises(FileNotFoundError, match="no split"):
        BopDataset(rendered, split="test")
    root = tmp_path / "ds"
    shutil.copytree(rendered / "train_pbr", root / "train_pbr")
    shutil.copytree(rendered / "models_kp", root / "models_kp")
    (root / "train_pbr" / "000000" / "kp" / "000001.npz").write_bytes(b"not an npz")
    ds = BopDataset(root)
    with pytest.raises(ValueError, match="000001.npz"):
        ds[1]


def test_exr_depth_and_png_rgb_chunks_are_read_too(vapo, rendered, tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR")
    spec = dict(SPEC, output=dict(SPEC["output"], depth="exr", rgb="png"))
    p = tmp_path / "spec.json"
    p.write_text(json.dumps(spec))
    out = tmp_path / "exr"
    vapo("render", p, "--out", out)
    exr_ds, png_ds = BopDataset(out, load=("rgb", "depth")), BopDataset(rendered, load=("depth",))
    assert len(exr_ds) == len(png_ds)
    for i in range(len(exr_ds)):
        item = exr_ds[i]
        d = out / "train_pbr" / f"{item['scene_id']:06d}"
        with OpenEXR.File(str(d / "depth" / f"{item['im_id']:06d}.exr")) as f:
            z = np.asarray(f.channels()["Z"].pixels)
        assert item["depth"].dtype == np.float32 and np.array_equal(item["depth"], z)
        assert np.array_equal(item["rgb"], np.array(Image.open(d / "rgb" / f"{item['im_id']:06d}.png")))
        # the same scene as the PNG-depth render: equal to the 16-bit quantisation (depth_scale 0.1 mm)
        png = png_ds[i]["depth"]
        assert np.array_equal(png == 0, z == 0)
        assert np.abs(png - z).max() <= 0.05 + 1e-3
