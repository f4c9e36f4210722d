"""`vapo_synth.readers` (issue 19, point 6) and `vapo_synth.decode` on outputs of the real binary.

- `read_card` returns exactly what `numpy.load` / `json` read from `models_kp/obj_{id:06d}.npz|json`.
- `verify_shard` passes on a rendered output root, a chunk folder and its tar (`tars/`), and fails naming
  the file after a byte is flipped, a file is deleted or one is added (on copies); `strict=True` raises
  `ShardIntegrityError`.
- `read_report` reads what `vapo-synth report visibility` wrote (tiny built-in objects).
- The decoders agree with PIL / hand-made COCO RLE and raise `ValueError` on malformed bytes.
"""

import hashlib
import io
import json
import shutil
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest

from conftest import render_once
from PIL import Image

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / "python"))

from vapo_synth import decode  # noqa: E402
from vapo_synth.errors import ShardIntegrityError  # noqa: E402
from vapo_synth.readers import (  # noqa: E402
    read_card,
    read_manifest,
    read_report,
    verify_output,
    verify_shard,
)

SPEC = {
    "objects": [{"builtin": "mug"}, {"builtin": "can"}],
    "counts": {"images": 4, "views_per_scene": 2, "objects_per_scene": [1, 2]},
    "camera": {"fx": 150, "fy": 150, "cx": 40, "cy": 30, "width": 80, "height": 60},
    "keypoints": {"n": 32, "k": 4},
    "output": {"layout": "bop", "chunk_size": 3},
    "seed": 3,
}


@pytest.fixture(scope="module")
def rendered(vapo, tmp_path_factory):
    return render_once(vapo, tmp_path_factory, "readers", SPEC)


def test_read_card_equals_numpy_load_of_the_files(rendered):
    cards = rendered / "models_kp"
    ids = sorted(int(p.stem[4:]) for p in cards.glob("obj_*.npz"))
    assert ids == [1, 2]
    for obj_id in ids:
        npz = cards / f"obj_{obj_id:06d}.npz"
        want = np.load(npz)
        js = json.loads((cards / f"obj_{obj_id:06d}.json").read_text())
        for card in (read_card(cards, obj_id), read_card(rendered, obj_id), read_card(npz),
                     read_card(cards / f"obj_{obj_id:06d}.json")):
            assert card["obj_id"] == obj_id and card["json"] == js
            arrays = {k for k, v in card.items() if isinstance(v, np.ndarray)}
            assert arrays == set(want.files)
            for name in want.files:
                assert card[name].dtype == want[name].dtype and np.array_equal(card[name], want[name]), name
        assert card["keypoints"].shape == (js["n"], 3) and card["knn"].shape == (js["n"], js["k"])
    with pytest.raises(ValueError, match="obj_id"):
        read_card(cards)
    with pytest.raises(FileNotFoundError):
        read_card(cards, 99)


def test_read_card_rejects_an_unknown_version_and_wrong_shapes(rendered, tmp_path):
    d = tmp_path / "models_kp"
    shutil.copytree(rendered / "models_kp", d)
    js = json.loads((d / "obj_000001.json").read_text())
    js["card_format_version"] = 99
    (d / "obj_000001.json").write_text(json.dumps(js))
    with pytest.raises(ValueError, match="version 99"):
        read_card(d, 1)
    js = json.loads((rendered / "models_kp" / "obj_000002.json").read_text())
    js["n"] = 16
    (d / "obj_000002.json").write_text(json.dumps(js))
    with pytest.raises(ValueError, match="keypoints has shape"):
        read_card(d, 2)


def test_manifests_read_and_verify_on_root_chunk_and_tar(rendered):
    for n in (0, 1):
        mp = rendered / "manifests" / f"shard-{n:06d}.json"
        raw = json.loads(mp.read_text())
        m = read_manifest(mp)
        assert m.shard == n and m.layout == "bop" and m.tar == f"tars/train_pbr_{n:06d}.tar"
        assert [(f.path, f.size, f.sha256) for f in m.files] == [(f["path"], f["size"], f["sha256"]) for f in raw["files"]]
        # the manifest's own claims, checked independently
        for f in raw["files"]:
            data = (rendered / f["path"]).read_bytes()
            assert len(data) == f["size"] and hashlib.sha256(data).hexdigest() == f["sha256"]
        with tarfile.open(rendered / m.tar) as tf:
            members = sorted(x.name for x in tf.getmembers() if x.isfile())
        assert members == sorted(f["path"] for f in raw["files"] if f["path"] != m.tar)
        for target, kind in ((rendered, "root"), (rendered / "train_pbr" / f"{n:06d}", "chunk"),
                             (rendered / m.tar, "tar")):
            for man in (mp, raw, m):
                r = verify_shard(man, target, strict=True)
                assert r.ok and r.kind == kind, (kind, r.problems())
                assert not r.missing and not r.mismatched and not r.extra
            expected_checked = len(raw["files"]) - (1 if kind == "chunk" else 0)
            assert len(r.checked) == expected_checked
            if kind == "chunk":
                assert r.skipped == [m.tar]
    assert all(r.ok for r in verify_output(rendered))
    # shard 1's manifest does not fit shard 0's tar
    bad = verify_shard(rendered / "manifests" / "shard-000001.json", rendered / "tars" / "train_pbr_000000.tar")
    assert not bad.ok and "tars/train_pbr_000001.tar" in bad.bad_files


def _flip(path, offset):
    b = bytearray(path.read_bytes())
    b[offset] ^= 0x01
    path.write_bytes(bytes(b))


def test_flipped_byte_deleted_or_added_file_fails_naming_it(rendered, tmp_path):
    mp = rendered / "manifests" / "shard-000000.json"
    # a chunk folder copy: flip one byte of an rgb image
    chunk = tmp_path / "chunk"
    shutil.copytree(rendered / "train_pbr" / "000000", chunk)
    _flip(chunk / "rgb" / "000001.jpg", 200)
    r = verify_shard(mp, chunk)
    assert not r.ok and [x.path for x in r.mismatched] == ["train_pbr/000000/rgb/000001.jpg"]
    assert r.mismatched[0].what == "sha256"
    with pytest.raises(ShardIntegrityError, match=r"train_pbr/000000/rgb/000001\.jpg") as e:
        verify_shard(mp, chunk, strict=True)
    assert e.value.name == "train_pbr/000000/rgb/000001.jpg" and e.value.result is not None
    # delete a mask, add a stray file
    (chunk / "mask_visib" / "000000_000001.png").unlink()
    (chunk / "kp" / "stray.npz").write_bytes(b"x")
    r = verify_shard(mp, chunk)
    assert r.missing == ["train_pbr/000000/mask_visib/000000_000001.png"]
    assert r.extra == ["train_pbr/000000/kp/stray.npz"]
    with pytest.raises(ShardIntegrityError, match="mask_visib/000000_000001.png"):
        verify_shard(mp, chunk, strict=True)
    # an output root copy: truncate the depth file (size differs), delete the tar
    root = tmp_path / "root"
    shutil.copytree(rendered, root)
    depth = root / "train_pbr" / "000000" / "depth" / "000000.png"
    depth.write_bytes(depth.read_bytes()[:-1])
    (root / "tars" / "train_pbr_000000.tar").unlink()
    r = verify_shard(mp, root)
    assert r.kind == "root" and r.missing == ["tars/train_pbr_000000.tar"]
    assert [(x.path, x.what) for x in r.mismatched] == [("train_pbr/000000/depth/000000.png", "size")]
    assert [v.ok for v in verify_output(root)] == [False, True]
    # a tar copy: flip one byte inside the data of a member
    tar = tmp_path / "copy.tar"
    shutil.copy(rendered / "tars" / "train_pbr_000000.tar", tar)
    with tarfile.open(tar) as tf:
        member = tf.getmember("train_pbr/000000/scene_gt.json")
        offset = member.offset_data + 5
    _flip(tar, offset)
    r = verify_shard(mp, tar)
    assert sorted(x.path for x in r.mismatched) == ["tars/train_pbr_000000.tar", "train_pbr/000000/scene_gt.json"]
    with pytest.raises(ShardIntegrityError, match="scene_gt.json"):
        verify_shard(mp, tar, strict=True)


def test_read_report_reads_the_visibility_report(vapo, rendered, tmp_path):
    out = tmp_path / "report"
    vapo("report", "visibility", "--models", rendered / "models", "--views", "2", "--n", "32", "--k", "4",
         "--out", out)
    raw = json.loads((out / "report.json").read_text())
    for rep in (read_report(out), read_report(out / "report.json")):
        assert rep.to_dict() == raw
        assert rep.options == raw["options"] and rep.options["views"] == 2
        assert [o.obj_id for o in rep.objects] == [o["obj_id"] for o in raw["objects"]] == [1, 2]
        for o, ro in zip(rep.objects + [rep.overall], raw["objects"] + [raw["overall"]]):
            for key in ("name", "views", "keypoints", "true_positive", "false_positive", "true_negative",
                        "false_negative", "binary_precision", "binary_accuracy", "binary_recall",
                        "paper_binary", "paper_ppr"):
                assert getattr(o, key) == ro[key], key
            assert [(t.k, t.selected, t.truly_visible, t.precision) for t in o.ppr_top_k] == [
                (t["k"], t["selected"], t["truly_visible"], t["precision"]) for t in ro["ppr_top_k"]]
            tp, fp = ro["true_positive"], ro["false_positive"]
            assert o.binary_precision == pytest.approx(tp / (tp + fp) if tp + fp else 0.0)
        assert rep[2].name == raw["objects"][1]["name"] and rep.overall.obj_id is None
        assert rep[1].top_k("N'").selected == raw["objects"][0]["ppr_top_k"][1]["selected"]
    (tmp_path / "bad.json").write_text('{"options": {}}')
    with pytest.raises(ValueError, match="objects"):
        read_report(tmp_path / "bad.json")


def test_decoders_agree_with_pil_and_hand_made_rle_and_reject_malformed_bytes(rendered):
    chunk = rendered / "train_pbr" / "000000"
    cam = json.loads((chunk / "scene_camera.json").read_text())["0"]
    png = (chunk / "depth" / "000000.png").read_bytes()
    raw = np.array(Image.open(io.BytesIO(png)))
    assert raw.dtype == np.uint16
    depth = decode.decode_depth_png(png, cam["depth_scale"])
    assert depth.dtype == np.float32 and np.array_equal(depth, (raw * cam["depth_scale"]).astype(np.float32))
    assert np.array_equal(depth == 0, raw == 0)
    rgb = (chunk / "rgb" / "000000.jpg").read_bytes()
    assert np.array_equal(decode.decode_rgb(rgb), np.array(Image.open(io.BytesIO(rgb))))
    kp = decode.decode_kp_npz((chunk / "kp" / "000000.npz").read_bytes())
    want = np.load(chunk / "kp" / "000000.npz")
    assert sorted(kp) == sorted(want.files) and all(np.array_equal(kp[k], want[k]) for k in want.files)
    # COCO RLE: 3 wide, 2 high, row 0 = [1, 0, 0], row 1 = [1, 1, 0] (src/dataset/rle.rs's example)
    m = decode.rle_to_mask({"size": [2, 3], "counts": [0, 2, 1, 1, 2]})
    assert m.dtype == bool and m.tolist() == [[True, False, False], [True, True, False]]
    # a mask PNG through an RLE made here, keyed by instance index out of order
    mask = np.array(Image.open(chunk / "mask_visib" / "000000_000000.png")) > 0
    flat = mask.T.reshape(-1)
    change = np.flatnonzero(np.diff(flat.astype(np.int8))) + 1
    bounds = np.concatenate([[0], change, [flat.size]])
    counts = np.diff(bounds).tolist()
    if flat[0]:
        counts = [0] + counts
    doc = {"1": {"size": list(mask.shape), "counts": [mask.size]}, "0": {"size": list(mask.shape), "counts": counts}}
    masks = decode.decode_masks(json.dumps(doc).encode())
    assert len(masks) == 2 and np.array_equal(masks[0], mask) and not masks[1].any()
    assert decode.decode_json(b'{"a": [1, 2]}') == {"a": [1, 2]}
    for fn, bad, what in [
        (decode.decode_depth_png, (b"\x89PNG garbage", 0.1), "depth png"),
        (decode.decode_depth_png, (png, -1.0), "depth_scale"),
        (decode.decode_depth_png, (rgb, 0.1), "PNG"),
        (decode.decode_rgb, (b"",), "rgb"),
        (decode.rle_to_mask, ({"size": [2, 3], "counts": [1, 2]},), "sum to 3"),
        (decode.rle_to_mask, ({"size": [2], "counts": [6]},), "size"),
        (decode.decode_masks, (b'{"0": {"size": [1, 1], "counts": [1]}, "2": {"size": [1, 1], "counts": [1]}}',), "0..1"),
        (decode.decode_masks, (b"[1]",), "masks"),
        (decode.decode_kp_npz, (b"PK\x03\x04 truncated",), "npz"),
        (decode.decode_kp_npz, (png,), "npz"),
        (decode.decode_json, (b"{not json",), "json"),
        (decode.decode_json, (b"\xff\xfe",), "UTF-8"),
        (decode.decode_depth_exr, (b"not exr",), "exr"),
    ]:
        with pytest.raises(ValueError, match=what):
            fn(*bad)


def test_decode_depth_exr_reads_the_z_channel(tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR")
    z = np.arange(12, dtype=np.float32).reshape(3, 4) * 1.25
    p = tmp_path / "z.exr"
    OpenEXR.File({"compression": OpenEXR.NO_COMPRESSION}, {"Z": z}).write(str(p))
    got = decode.decode_depth_exr(p.read_bytes())
    assert got.dtype == np.float32 and np.array_equal(got, z)
    with pytest.raises(ValueError, match="exr"):
        decode.decode_depth_exr(p.read_bytes()[:60])
