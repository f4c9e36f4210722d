"""The environment-map readers (`exr` crate for OpenEXR, `image` crate for Radiance HDR) against
independent decoders: every bundled map of `assets/hdri` through the `OpenEXR` Python package, and a
`.hdr` this test writes byte by byte (flat RGBE scanlines), decoded by the format's definition.

`vapo-synth check-input exr|hdr FILE` prints the decoded map's per-channel mean and maximum and four probe
pixels as JSON after its size.
"""

import json

import numpy as np
import OpenEXR

from conftest import REPO_ROOT

MAPS = sorted((REPO_ROOT / "assets" / "hdri").glob("*.exr"))


def stats(vapo, kind, path):
    out = vapo("check-input", kind, path).stdout.strip()
    head, _, js = out.partition(" {")
    w, h = head.split(": ")[1].split("x")
    return int(w), int(h), json.loads("{" + js)


def read_exr_rgb(path):
    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            rgb = np.asarray(ch["RGB"].pixels, dtype=np.float32)
        else:
            rgb = np.stack([np.asarray(ch[c].pixels, dtype=np.float32) for c in "RGB"], -1)
    # The reader sets non-finite and negative values to 0 (the bundled maps have none).
    return np.where(np.isfinite(rgb) & (rgb > 0), rgb, 0).astype(np.float32)


def check(w, h, s, rgb):
    assert (h, w) == rgb.shape[:2]
    mean = rgb.reshape(-1, 3).astype(np.float64).mean(0)
    assert np.allclose(s["mean"], mean, rtol=1e-6, atol=1e-9), (s["mean"], mean)
    assert np.allclose(s["max"], rgb.reshape(-1, 3).max(0), rtol=1e-7), (s["max"], rgb.max((0, 1)))
    for x, y, r, g, b in s["probe"]:
        assert np.allclose([r, g, b], rgb[int(y), int(x)], rtol=1e-7, atol=0), (x, y)


def test_bundled_maps_decode_as_openexr_reads_them(vapo):
    assert len(MAPS) >= 8
    for path in MAPS:
        w, h, s = stats(vapo, "exr", path)
        check(w, h, s, read_exr_rgb(path))


def test_a_hdr_written_byte_by_byte_decodes_to_its_rgbe_values(vapo, tmp_path):
    w, h = 17, 9
    rng = np.random.default_rng(4)
    rgbe = rng.integers(0, 256, (h, w, 4), dtype=np.uint8)
    rgbe[..., 3] = rng.integers(120, 140, (h, w))
    rgbe[0, 0] = [0, 0, 0, 0]  # e = 0: black
    path = tmp_path / "map.hdr"
    path.write_bytes(f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode() + rgbe.tobytes())
    # The format's definition: mantissa * 2^(e - 136), 0 where e = 0.
    f = np.ldexp(1.0, rgbe[..., 3].astype(np.int32) - 136)
    rgb = np.where(rgbe[..., 3:4] == 0, 0, rgbe[..., :3] * f[..., None]).astype(np.float32)
    ww, hh, s = stats(vapo, "hdr", path)
    check(ww, hh, s, rgb)
