"""Rendered depth files round-trip in the readers users have: the 16-bit PNG with PIL, the float EXR with
the `OpenEXR` package (DESIGN.md section 7: depth = round(Z / depth_scale), or float32 Z in mm).

`vapo-synth render-gt --write-depth png|exr` writes the renderer's scene depth into `depth_rendered/`.
The two files of the same frame must agree to the PNG's quantisation, the EXR must be zero exactly off
the rendered masks, and both must match the independent CPU rasteriser's depth of the fixture.
"""

import json

import numpy as np
import OpenEXR
from PIL import Image

SCENE = "train/000001"
IMAGES = 3


def read_exr_z(path):
    with OpenEXR.File(str(path)) as f:
        channels = f.channels()
        assert list(channels) == ["Z"], f"{path}: channels {list(channels)}"
        z = np.asarray(channels["Z"].pixels)
    assert z.dtype == np.float32
    return z


def test_rendered_depth_png_and_exr_round_trip(vapo, tmp_path):
    root = tmp_path / "ds"
    vapo("fixture", "--out", root, "--images", IMAGES, "--objects", 3, "--seed", 3)
    scene = root / SCENE
    common = ["render-gt", "--dataset", root, "--split", "train", "--no-labels", "--ignore-depth"]
    vapo(*common, "--overwrite", "--write-depth", "png")
    png = {im: np.array(Image.open(scene / "depth_rendered" / f"{im:06d}.png")) for im in range(IMAGES)}
    vapo(*common, "--overwrite", "--write-depth", "exr")
    cams = json.loads((scene / "scene_camera.json").read_text())
    gts = json.loads((scene / "scene_gt.json").read_text())
    for im in range(IMAGES):
        z = read_exr_z(scene / "depth_rendered" / f"{im:06d}.exr")
        assert z.shape == (480, 640)
        d = png[im]
        assert d.dtype == np.uint16 or d.dtype == np.int32, d.dtype  # PIL opens 16-bit grey as I;16 / I
        scale = cams[str(im)]["depth_scale"]
        mm = d.astype(np.float64) * scale
        # Same foreground; the PNG is the EXR's Z quantised to depth_scale.
        assert np.array_equal(d > 0, z > 0)
        assert np.abs(mm[z > 0] - z[z > 0]).max() <= scale / 2 + 1e-3
        # Z > 0 exactly on the union of the rendered visible masks.
        union = np.zeros((480, 640), bool)
        for gt_id in range(len(gts[str(im)])):
            union |= np.array(Image.open(scene / "mask_visib" / f"{im:06d}_{gt_id:06d}.png")) > 0
        assert np.array_equal(union, z > 0)
        # The fixture's own depth (CPU rasteriser, same pixel-centre convention).
        cpu = np.array(Image.open(scene / "depth" / f"{im:06d}.png")).astype(np.float64) * scale
        both = (cpu > 0) & (z > 0)
        assert both.sum() > 1000
        close = np.abs(cpu[both] - z[both]) <= 0.5
        assert close.mean() >= 0.999, f"image {im}: only {close.mean():.4%} within 0.5 mm"
