"""The webdataset layout read by the real client: the `webdataset` package iterates the shard tars (with
the 16-bit depth decoder docs/file-formats.md documents), every member decodes (rgb with PIL, depth, json, COCO RLE
masks, `.kp.npz` with numpy) and equals the BOP layout rendered from the same spec.
"""

import hashlib
import io
import json

import numpy as np
import webdataset as wds
from PIL import Image

SPEC = {
    "objects": [{"builtin": "mug"}, {"builtin": "can"}, {"builtin": "spool"}],
    "distractors": [{"builtin": "rock"}],
    "counts": {"images": 6, "views_per_scene": 2, "objects_per_scene": [2, 3], "distractors_per_scene": [0, 1]},
    "camera": {"fx": 250, "fy": 250, "cx": 96, "cy": 72, "width": 192, "height": 144},
    "scene": {"camera_distance": [380, 520]},
    "keypoints": {"n": 64, "k": 8},
    "output": {"chunk_size": 4},
    "seed": 5,
}


def decode_depth_png(data):
    """The decoder of docs/file-formats.md: a 16-bit depth PNG as a uint16 array (webdataset's "pil" would make it 8-bit)."""
    return np.array(Image.open(io.BytesIO(data)))


def rle_to_mask(rle):
    """COCO uncompressed RLE (column-major, first run = background) to a boolean (h, w) array."""
    h, w = rle["size"]
    flat = np.zeros(h * w, dtype=bool)
    pos = 0
    for i, c in enumerate(rle["counts"]):
        if i % 2 == 1:
            flat[pos : pos + c] = True
        pos += c
    assert pos == h * w, "RLE counts do not cover the image"
    return flat.reshape(w, h).T


def render(vapo, tmp_path, layout):
    spec = dict(SPEC, output=dict(SPEC["output"], layout=layout))
    path = tmp_path / f"{layout}.json"
    path.write_text(json.dumps(spec))
    out = tmp_path / layout
    vapo("batch", path, "--out", out)
    return out


def test_webdataset_tars_decode_and_equal_the_bop_layout(vapo, tmp_path):
    wds_out = render(vapo, tmp_path, "webdataset")
    bop_out = render(vapo, tmp_path, "bop")
    key_to_shard = json.loads((wds_out / "key_to_shard.json").read_text())
    assert sorted(key_to_shard) == [f"{c:06d}_{i:06d}" for c, n in ((0, 4), (1, 2)) for i in range(n)]
    tars = sorted(str(p) for p in wds_out.glob("shard-*.tar"))
    assert [t.rsplit("/", 1)[1] for t in tars] == ["shard-000000.tar", "shard-000001.tar"]
    ds = wds.WebDataset(tars, shardshuffle=False).decode(
        wds.handle_extension("depth.png", decode_depth_png), "pil"
    )
    seen = []
    for sample in ds:
        key = sample["__key__"]
        seen.append(key)
        assert key_to_shard[key] == sample["__url__"].rsplit("/", 1)[1]
        chunk, im = (int(x) for x in key.split("_"))
        scene = bop_out / "train_pbr" / f"{chunk:06d}"
        # rgb: the same JPEG decoded the same way.
        rgb = np.array(sample["rgb.jpg"])
        assert rgb.dtype == np.uint8 and rgb.shape == (144, 192, 3)
        assert np.array_equal(rgb, np.array(Image.open(scene / "rgb" / f"{im:06d}.jpg")))
        # depth: 16 bits kept, equal to the BOP depth PNG.
        depth = sample["depth.png"]
        assert depth.dtype == np.uint16 and depth.max() > 255
        assert np.array_equal(depth, np.array(Image.open(scene / "depth" / f"{im:06d}.png")))
        # json members: the image's entries of the BOP scene files.
        for member, scene_file in [
            ("gt.json", "scene_gt.json"),
            ("camera.json", "scene_camera.json"),
            ("gt_info.json", "scene_gt_info.json"),
            ("kp_info.json", "scene_kp_info.json"),
        ]:
            want = json.loads((scene / scene_file).read_text())[str(im)]
            assert sample[member] == want, f"{key}.{member}"
        gt = sample["gt.json"]
        # RLE masks, keyed by instance index, equal to the mask PNGs.
        for member, folder in [("mask.json", "mask"), ("mask_visib.json", "mask_visib")]:
            rles = sample[member]
            assert sorted(rles, key=int) == [str(k) for k in range(len(gt))]
            for k, rle in rles.items():
                png = np.array(Image.open(scene / folder / f"{im:06d}_{int(k):06d}.png")) > 0
                assert rle["size"] == [144, 192]
                assert np.array_equal(rle_to_mask(rle), png), f"{key}.{member}[{k}]"
        # keypoint labels: the same arrays as the BOP kp file.
        kp = sample["kp.npz"]
        kp = np.load(io.BytesIO(kp)) if isinstance(kp, (bytes, bytearray)) else kp
        bop_kp = np.load(scene / "kp" / f"{im:06d}.npz")
        assert sorted(kp.keys()) == sorted(bop_kp.keys())
        for name in bop_kp.keys():
            assert np.array_equal(kp[name], bop_kp[name]), f"{key}.kp.npz[{name}]"
    assert seen == sorted(key_to_shard)
    # Each shard's manifest names its tar with the sha256 of its bytes.
    for n, t in enumerate(tars):
        m = json.loads((wds_out / "manifests" / f"shard-{n:06d}.json").read_text())
        with open(t, "rb") as f:
            data = f.read()
        digest = hashlib.sha256(data).hexdigest()
        assert m["files"] == [{"path": f"shard-{n:06d}.tar", "size": len(data), "sha256": digest}]
