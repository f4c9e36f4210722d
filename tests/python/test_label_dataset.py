"""End to end: `vapo-synth fixture` writes a small BOP dataset, `vapo-synth label` labels it, and every
label is recomputed here independently with json, PIL and numpy (DESIGN.md sections 3-5 and 8).

Variants:
    builtin  the fixture's own generated objects (always runs when the binary is built);
    lm       the fixture on real Linemod CAD models 1, 5, 6 from the shared test data (VAPO_TEST_DATA or
             <repo>/../shared/data; skipped when absent).
"""

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

SPLIT = "train"
N_SCENES = 2
N_IMAGES = 6  # per scene
N_OBJECTS = 3
FIXTURE_ARGS = ["--split", SPLIT, "--scenes", N_SCENES, "--images", N_IMAGES, "--objects", N_OBJECTS,
                "--seed", 7]
LM_IDS = (1, 5, 6)
MIN_VISIBLE_FRACTION = 0.1  # DESIGN.md section 5 default

# Tolerances (see the individual checks).
UV_TOL_PX = 1e-3
IMPORTANCE_ATOL = 1e-5
TANGENT_COS = 1e-6  # V_in is not compared where |d.n| / (|d||n|) is below this (sign is rounding noise)

SCENE_RE = re.compile(r"^\d{6}$")


# ---------------------------------------------------------------------------------------------------------
# Running the binary


def sha256_tree(root):
    """Relative posix path -> sha256 of every file under root."""
    out = {}
    for p in sorted(Path(root).rglob("*")):
        if p.is_file():
            out[p.relative_to(root).as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module", params=["builtin", "lm"])
def labelled(request, vapo, tmp_path_factory):
    """A fixture dataset, labelled: (Dataset, hashes before labelling, hashes after)."""
    root = tmp_path_factory.mktemp(f"bop_{request.param}") / "dataset"
    args = ["fixture", "--out", root, *FIXTURE_ARGS]
    if request.param == "lm":
        models = request.getfixturevalue("test_data_dir") / "lm" / "models"
        if not models.is_dir():
            pytest.skip(f"Linemod models not found at {models}")
        args += ["--models", models, "--ids", ",".join(map(str, LM_IDS))]
    vapo(*args)
    before = sha256_tree(root)
    vapo("label", "--dataset", root, "--split", SPLIT)
    after = sha256_tree(root)
    return Dataset(root, request.param), before, after


# ---------------------------------------------------------------------------------------------------------
# Reading the dataset


def load_json(path):
    with open(path) as f:
        return json.load(f)


def read_mask(path):
    """An 8-bit mask PNG as a bool array (nonzero = set)."""
    with Image.open(path) as img:
        m = np.asarray(img)
    assert m.ndim == 2, f"{path}: expected a single-channel mask, got shape {m.shape}"
    return m != 0


class Dataset:
    """Lazy, cached access to the labelled dataset."""

    def __init__(self, root, variant):
        self.root = Path(root)
        self.variant = variant
        self.split_dir = self.root / SPLIT
        self.models_info = load_json(self.root / "models" / "models_info.json")
        self.scene_dirs = sorted(p for p in self.split_dir.iterdir() if p.is_dir() and SCENE_RE.match(p.name))
        self._cards = {}

    def card_path(self, obj_id):
        return self.root / "models_kp" / f"obj_{obj_id:06d}.npz"

    def card(self, obj_id):
        """The object card's arrays as stored, plus f64 copies for recomputation."""
        if obj_id not in self._cards:
            with np.load(self.card_path(obj_id), allow_pickle=False) as z:
                c = {k: z[k] for k in z.files}
            c["kp64"] = c["keypoints"].astype(np.float64)
            c["nrm64"] = c["normals"].astype(np.float64)
            c["ppr64"] = c["t_ppr"].astype(np.float64)
            self._cards[obj_id] = c
        return self._cards[obj_id]

    def symmetric(self, obj_id):
        """True when models_info lists any (non-empty) symmetries_* entry for the object."""
        info = self.models_info[str(obj_id)]
        return any(k.startswith("symmetries_") and len(v) > 0 for k, v in info.items())

    def obj_ids(self):
        ids = set()
        for scene_dir in self.scene_dirs:
            for gts in load_json(scene_dir / "scene_gt.json").values():
                ids.update(int(g["obj_id"]) for g in gts)
        return sorted(ids)

    def images(self):
        """Yield one dict per image: scene_dir, im_id, gts, K, kp (npz arrays), info (scene_kp_info entry)."""
        for scene_dir in self.scene_dirs:
            scene_gt = load_json(scene_dir / "scene_gt.json")
            scene_camera = load_json(scene_dir / "scene_camera.json")
            kp_info_path = scene_dir / "scene_kp_info.json"
            kp_info = load_json(kp_info_path) if kp_info_path.is_file() else {}
            for key in sorted(scene_gt, key=int):
                im_id = int(key)
                kp_path = scene_dir / "kp" / f"{im_id:06d}.npz"
                with np.load(kp_path, allow_pickle=False) as z:
                    kp = {k: z[k] for k in z.files}
                yield {
                    "scene_dir": scene_dir,
                    "im_id": im_id,
                    "where": f"{scene_dir.name}/kp/{im_id:06d}.npz",
                    "gts": scene_gt[key],
                    "K": np.asarray(scene_camera[key]["cam_K"], dtype=np.float64).reshape(3, 3),
                    "kp": kp,
                    "info": kp_info.get(str(im_id)),
                }

    def instances(self):
        """Yield (image, row index i, gt dict, card) for every labelled instance."""
        for img in self.images():
            for i, gt_id in enumerate(img["kp"]["gt_ids"]):
                gt = img["gts"][int(gt_id)]
                yield img, i, gt, self.card(int(gt["obj_id"]))


# ---------------------------------------------------------------------------------------------------------
# Independent label math (float64, DESIGN.md sections 3 and 5)


def project(K, R, t, points):
    """Camera-frame points X = R p + t and their (u, v) = (fx X/Z + cx, fy Y/Z + cy)."""
    X = points @ R.T + t
    u = K[0, 0] * X[:, 0] / X[:, 2] + K[0, 2]
    v = K[1, 1] * X[:, 1] / X[:, 2] + K[1, 2]
    return X, np.stack([u, v], axis=1)


def external_from_uv(uv, mask):
    """V_ex from pixel coordinates: pixel (floor u, floor v) inside the image and mask set there."""
    h, w = mask.shape
    out = np.zeros(uv.shape[0], dtype=bool)
    finite = np.all(np.isfinite(uv), axis=1)
    cols = np.full(uv.shape[0], -1, dtype=np.int64)
    rows = np.full(uv.shape[0], -1, dtype=np.int64)
    cols[finite] = np.floor(uv[finite, 0]).astype(np.int64)
    rows[finite] = np.floor(uv[finite, 1]).astype(np.int64)
    inside = finite & (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    out[inside] = mask[rows[inside], cols[inside]]
    return out


def near_pixel_boundary(uv, band):
    """Keypoints with u or v within `band` of an integer, where floor() is ambiguous at that precision."""
    return np.any(np.abs(uv - np.round(uv)) <= band, axis=1)


def pose_of(gt):
    return (np.asarray(gt["cam_R_m2c"], dtype=np.float64).reshape(3, 3),
            np.asarray(gt["cam_t_m2c"], dtype=np.float64).reshape(3))


def canonical_pose_of(img, i):
    entry = img["info"][i]
    return (np.asarray(entry["cam_R_m2c_canon"], dtype=np.float64).reshape(3, 3),
            np.asarray(entry["cam_t_m2c_canon"], dtype=np.float64).reshape(3))


def describe(img, i, idx):
    return f"{img['where']} instance {i} (gt {int(img['kp']['gt_ids'][i])}), keypoints {idx[:10].tolist()}"


# ---------------------------------------------------------------------------------------------------------
# Tests


def test_fixture_layout(labelled):
    """The fixture wrote a BOP dataset with official names (a sanity check of the input)."""
    ds, before, _ = labelled
    used = ds.obj_ids()
    assert used, "scene_gt.json lists no instances"
    if ds.variant == "lm":
        assert set(used) <= set(LM_IDS), f"scene_gt uses objects {used}, expected a subset of {LM_IDS}"
    for obj_id in used:
        assert str(obj_id) in ds.models_info, f"models_info.json has no entry {obj_id}"
        assert f"models/obj_{obj_id:06d}.ply" in before, f"models/obj_{obj_id:06d}.ply missing"
    assert [p.name for p in ds.scene_dirs] == [f"{s:06d}" for s in range(1, N_SCENES + 1)]
    for scene_dir in ds.scene_dirs:
        scene_gt = load_json(scene_dir / "scene_gt.json")
        scene_camera = load_json(scene_dir / "scene_camera.json")
        # --images counts images per scene.
        assert len(scene_gt) == N_IMAGES, f"{scene_dir.name}: {len(scene_gt)} images, expected {N_IMAGES}"
        assert set(scene_camera) == set(scene_gt)
        for key, gts in scene_gt.items():
            assert key == str(int(key)), f"{scene_dir.name}/scene_gt.json: key {key!r} is padded"
            # --objects counts instances per image.
            assert len(gts) == N_OBJECTS, f"{scene_dir.name}/{key}: {len(gts)} instances, expected {N_OBJECTS}"
            for gt_id in range(len(gts)):
                for kind in ("mask_visib", "mask"):
                    rel = f"{SPLIT}/{scene_dir.name}/{kind}/{int(key):06d}_{gt_id:06d}.png"
                    assert rel in before, f"{rel} missing"


def test_originals_untouched(labelled):
    """`label` adds models_kp/, kp/ and scene_kp_info.json and leaves every original file byte-identical."""
    _, before, after = labelled
    changed = [p for p, h in before.items() if after.get(p) != h]
    assert not changed, f"labelling changed or removed original files: {changed[:10]}"
    allowed = re.compile(rf"^(models_kp/.+|{SPLIT}/\d{{6}}/kp/.+|{SPLIT}/\d{{6}}/scene_kp_info\.json)$")
    unexpected = [p for p in after if p not in before and not allowed.match(p)]
    assert not unexpected, f"labelling wrote files outside models_kp/, kp/, scene_kp_info.json: {unexpected[:10]}"


def test_cards_exist(labelled):
    ds, _, _ = labelled
    for obj_id in ds.obj_ids():
        path = ds.card_path(obj_id)
        assert path.is_file(), f"no object card {path.relative_to(ds.root)}"
        c = ds.card(obj_id)
        n = c["keypoints"].shape[0]
        assert c["keypoints"].dtype == np.float32 and c["keypoints"].shape == (n, 3)
        assert c["normals"].dtype == np.float32 and c["normals"].shape == (n, 3)
        assert c["t_ppr"].dtype == np.float32 and c["t_ppr"].shape == (n, n)


def test_kp_files_layout(labelled):
    """Keys, dtypes and shapes of DESIGN section 5, one kp file per image and a row per instance."""
    ds, _, _ = labelled
    for scene_dir in ds.scene_dirs:
        expected = {f"{int(k):06d}.npz" for k in load_json(scene_dir / "scene_gt.json")}
        found = {p.name for p in (scene_dir / "kp").glob("*.npz")}
        assert found == expected, f"{scene_dir.name}/kp: missing {sorted(expected - found)}, extra {sorted(found - expected)}"
    for img in ds.images():
        kp, where = img["kp"], img["where"]
        missing = {"v_ex", "v_in", "v", "importance", "uv", "selected", "fallback", "gt_ids"} - set(kp)
        assert not missing, f"{where}: missing keys {sorted(missing)}"
        inst = len(img["gts"])
        assert kp["gt_ids"].dtype == np.int32 and kp["gt_ids"].shape == (inst,), f"{where}: gt_ids"
        assert np.array_equal(kp["gt_ids"], np.arange(inst)), f"{where}: gt_ids {kp['gt_ids']} != 0..{inst - 1}"
        n = kp["v"].shape[1] if kp["v"].ndim == 2 else -1
        if inst:
            ns = {ds.card(int(g["obj_id"]))["keypoints"].shape[0] for g in img["gts"]}
            assert ns == {n}, f"{where}: N = {n} but the cards have N = {sorted(ns)}"
        shapes = {
            "v_ex": (np.uint8, (inst, n)), "v_in": (np.uint8, (inst, n)), "v": (np.uint8, (inst, n)),
            "importance": (np.float32, (inst, n)), "uv": (np.float32, (inst, n, 2)),
            "selected": (np.int32, (inst, n // 2)), "fallback": (np.uint8, (inst,)),
        }
        for key, (dtype, shape) in shapes.items():
            assert kp[key].dtype == dtype, f"{where}: {key} is {kp[key].dtype}, expected {np.dtype(dtype)}"
            assert kp[key].shape == shape, f"{where}: {key} has shape {kp[key].shape}, expected {shape}"
        for key in ("v_ex", "v_in", "v", "fallback"):
            assert kp[key].size == 0 or kp[key].max() <= 1, f"{where}: {key} is not 0/1"


def test_overall_visibility_is_the_product(labelled):
    ds, _, _ = labelled
    for img in ds.images():
        kp = img["kp"]
        assert np.array_equal(kp["v"], kp["v_ex"] & kp["v_in"]), f"{img['where']}: v != v_ex & v_in"


def test_external_visibility_from_uv_and_mask(labelled):
    """V_ex recomputed from the stored uv and the mask_visib PNG (Z > 0 holds in the fixture).

    uv is stored as f32; where u or v lies within two f32 ulps of an integer, rounding may have moved it
    across a pixel boundary, so such keypoints are not compared (those recomputed from the pose in f64 are,
    in test_uv_and_internal_visibility_from_pose).
    """
    ds, _, _ = labelled
    some_outside = False
    for img, i, gt, _ in ds.instances():
        gt_id = int(img["kp"]["gt_ids"][i])
        mask = read_mask(img["scene_dir"] / "mask_visib" / f"{img['im_id']:06d}_{gt_id:06d}.png")
        uv32 = img["kp"]["uv"][i]
        ve = external_from_uv(uv32.astype(np.float64), mask)
        ambiguous = near_pixel_boundary(uv32.astype(np.float64), 2 * np.spacing(np.abs(uv32)).astype(np.float64))
        bad = np.flatnonzero((ve != img["kp"]["v_ex"][i].astype(bool)) & ~ambiguous)
        assert bad.size == 0, f"v_ex disagrees with uv + mask_visib at {describe(img, i, bad)}"
        some_outside |= bool((~ve).any())
    assert some_outside, "fixture has no externally invisible keypoint: the check is vacuous"


def test_uv_and_internal_visibility_from_pose(labelled):
    """uv, V_in (and V_ex in f64) recomputed from the pose and the card's keypoints/normals.

    Asymmetric objects: from scene_gt's pose, which must also be the recorded canonical pose.
    Symmetric objects: from the canonical pose recorded in scene_kp_info.json (a proper rotation).
    """
    ds, _, _ = labelled
    n_asym = 0
    for img, i, gt, card in ds.instances():
        obj_id = int(gt["obj_id"])
        R, t = pose_of(gt)
        if ds.symmetric(obj_id):
            assert img["info"] is not None, f"{img['where']}: no scene_kp_info.json entry"
            R, t = canonical_pose_of(img, i)
            assert np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0, (
                f"{img['where']} instance {i}: cam_R_m2c_canon is not a rotation")
        else:
            n_asym += 1
            if img["info"] is not None:
                Rc, tc = canonical_pose_of(img, i)
                assert np.allclose(Rc, R, rtol=0, atol=1e-6) and np.allclose(tc, t, rtol=1e-6, atol=1e-6), (
                    f"{img['where']} instance {i}: asymmetric object {obj_id} got a canonical pose != its pose")
        X, uv = project(img["K"], R, t, card["kp64"])
        assert np.all(X[:, 2] > 0), f"{img['where']} instance {i}: keypoints behind the camera"

        err = np.abs(img["kp"]["uv"][i].astype(np.float64) - uv).max(axis=1)
        bad = np.flatnonzero(err > UV_TOL_PX)
        assert bad.size == 0, f"uv off by up to {err.max():.3g} px at {describe(img, i, bad)}"

        d = -X
        nrm = card["nrm64"] @ R.T
        dn = np.einsum("ij,ij->i", d, nrm)
        cos = dn / (np.linalg.norm(d, axis=1) * np.linalg.norm(nrm, axis=1))
        bad = np.flatnonzero(((dn > 0) != img["kp"]["v_in"][i].astype(bool)) & (np.abs(cos) >= TANGENT_COS))
        assert bad.size == 0, f"v_in != [d.n > 0] at {describe(img, i, bad)}"

        gt_id = int(img["kp"]["gt_ids"][i])
        mask = read_mask(img["scene_dir"] / "mask_visib" / f"{img['im_id']:06d}_{gt_id:06d}.png")
        ve = external_from_uv(uv, mask)
        bad = np.flatnonzero((ve != img["kp"]["v_ex"][i].astype(bool)) & ~near_pixel_boundary(uv, 1e-9))
        assert bad.size == 0, f"v_ex disagrees with the f64 projection + mask_visib at {describe(img, i, bad)}"
    if ds.variant == "lm":
        assert n_asym > 0, "Linemod objects 1, 5, 6 are asymmetric: expected instances to check"


def check_selection(selected, r_ref, where):
    """Selection = first N/2 of a stable argsort of -importance, i.e. by (importance desc, index asc).

    The binary ranks its own f64 importance, which may differ from ours (computed from the card's f32
    t_ppr) by rounding: up to ~1e-7 relative if it used t_ppr before the f32 rounding. Where values tie
    to within that, their order is not decidable here. So require the exact stable-argsort order, except
    that positions may differ where the values there agree to 2e-7 relative (exchanges among ties).
    """
    n_sel = selected.shape[0]
    expected = np.argsort(-r_ref, kind="stable")[:n_sel]
    assert np.unique(selected).size == n_sel, f"{where}: selected has repeated keypoints"
    assert selected.min() >= 0 and selected.max() < r_ref.shape[0], f"{where}: selected out of range"
    if np.array_equal(selected, expected):
        return
    tol = 1e-12 + 2e-7 * np.abs(r_ref[expected])
    diff = np.abs(r_ref[selected] - r_ref[expected])
    bad = np.flatnonzero(diff > tol)
    assert bad.size == 0, (
        f"{where}: selected keypoints are not ordered by (importance desc, index): position {bad[0]} holds "
        f"{selected[bad[0]]} (r = {r_ref[selected[bad[0]]]!r}), expected {expected[bad[0]]} "
        f"(r = {r_ref[expected[bad[0]]]!r})"
    )


def test_importance_selection_fallback(labelled):
    """importance = t_ppr @ (v / n_vis) (0 when n_vis = 0); selection; fallback = n_vis / N < 0.1."""
    ds, _, _ = labelled
    n_selected = n_fallback = 0
    for img, i, _, card in ds.instances():
        kp, where = img["kp"], f"{img['where']} instance {i}"
        vis = kp["v"][i].astype(bool)
        n = vis.shape[0]
        n_vis = int(vis.sum())
        r_ref = card["ppr64"] @ (vis / n_vis) if n_vis else np.zeros(n)
        err = np.abs(kp["importance"][i].astype(np.float64) - r_ref)
        assert err.max() <= IMPORTANCE_ATOL, f"{where}: importance off by {err.max():.3g} at {int(err.argmax())}"

        fallback = n_vis / n < MIN_VISIBLE_FRACTION
        assert bool(kp["fallback"][i]) == fallback, f"{where}: fallback = {kp['fallback'][i]}, n_vis = {n_vis}"
        if fallback:
            n_fallback += 1
            assert np.array_equal(kp["selected"][i], np.arange(n // 2)), f"{where}: fallback selection != 0..N/2-1"
        else:
            n_selected += 1
            check_selection(kp["selected"][i], r_ref, where)
    assert n_selected > 0, "no instance above the visibility threshold: the selection check is vacuous"


def test_scene_kp_info(labelled):
    """Per image (unpadded keys), per instance (npz row order): counts equal the npz sums, canonical pose."""
    ds, _, _ = labelled
    for scene_dir in ds.scene_dirs:
        path = scene_dir / "scene_kp_info.json"
        assert path.is_file(), f"{path.relative_to(ds.root)} missing"
        info = load_json(path)
        assert set(info) == set(load_json(scene_dir / "scene_gt.json")), f"{path.name}: image keys differ from scene_gt"
    for img in ds.images():
        info, kp, where = img["info"], img["kp"], img["where"]
        assert isinstance(info, list) and len(info) == kp["gt_ids"].shape[0], (
            f"{where}: scene_kp_info entry is not a list with one item per instance: {info!r:.200}")
        for i, entry in enumerate(info):
            for key in ("n_ex", "n_in", "n_vis", "fallback", "cam_R_m2c_canon", "cam_t_m2c_canon"):
                assert key in entry, f"{where} instance {i}: scene_kp_info lacks {key!r}"
            assert entry["n_ex"] == int(kp["v_ex"][i].sum()), f"{where} instance {i}: n_ex"
            assert entry["n_in"] == int(kp["v_in"][i].sum()), f"{where} instance {i}: n_in"
            assert entry["n_vis"] == int(kp["v"][i].sum()), f"{where} instance {i}: n_vis"
            assert bool(entry["fallback"]) == bool(kp["fallback"][i]), f"{where} instance {i}: fallback"
            assert len(entry["cam_R_m2c_canon"]) == 9 and len(entry["cam_t_m2c_canon"]) == 3
