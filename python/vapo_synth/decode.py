"""Decoders for the members vapo-synth writes (DESIGN section 8; docs/file-formats.md).

Each function takes the bytes of one file or tar member and returns numpy arrays / Python values:

- ``decode_rgb``: ``rgb/*.jpg|png`` and ``{key}.rgb.*`` -> uint8 (H, W, 3).
- ``decode_depth_png``: BOP 16-bit grey depth PNG holding ``round(Z / depth_scale)`` -> float32 mm.
- ``decode_depth_exr``: the float EXR depth (one FLOAT channel ``Z`` in mm) -> float32 mm (``OpenEXR`` extra).
- ``rle_to_mask`` / ``decode_masks``: COCO RLE masks (``{key}.mask.json``, ``{key}.mask_visib.json``).
- ``decode_kp_npz``: ``kp/{im:06d}.npz`` / ``{key}.kp.npz`` (DESIGN section 5) -> dict of arrays.
- ``decode_json``: the JSON members and files.

Every decoder raises ``ValueError`` naming what was wrong when its input is malformed.
"""

from __future__ import annotations

import io
import json
import math
import zipfile

import numpy as np

__all__ = [
    "decode_depth_png",
    "decode_depth_exr",
    "decode_rgb",
    "rle_to_mask",
    "decode_masks",
    "decode_kp_npz",
    "decode_json",
]


def _as_bytes(data, what):
    if isinstance(data, (bytes, bytearray, memoryview)):
        return bytes(data)
    raise ValueError(f"{what}: expected bytes, got {type(data).__name__}")


def _open_image(data, what):
    from PIL import Image, UnidentifiedImageError

    buf = _as_bytes(data, what)
    if not buf:
        raise ValueError(f"{what}: empty input")
    try:
        im = Image.open(io.BytesIO(buf))
        im.load()
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise ValueError(f"{what}: not a readable image ({e})") from e
    return im


def decode_rgb(data: bytes) -> np.ndarray:
    """Decodes an RGB image (JPEG or PNG bytes) to a uint8 array of shape (H, W, 3).

    Grey, palette and RGBA images are converted to RGB (alpha dropped); images with more than 8 bits per
    channel raise ``ValueError``.
    """
    im = _open_image(data, "rgb")
    if im.mode != "RGB":
        if im.mode in ("L", "LA", "P", "PA", "RGBA", "RGBX", "CMYK", "YCbCr", "1"):
            im = im.convert("RGB")
        else:
            raise ValueError(f"rgb: unsupported image mode {im.mode!r} (expected 8-bit RGB)")
    arr = np.asarray(im, dtype=np.uint8)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"rgb: decoded to shape {arr.shape}, expected (H, W, 3)")
    return np.ascontiguousarray(arr)


def decode_depth_png(data: bytes, depth_scale: float) -> np.ndarray:
    """Decodes a BOP depth PNG (16-bit, or 8-bit, grey) to float32 millimetres.

    The PNG holds ``round(Z / depth_scale)`` (src/dataset/depth_png.rs); the result is
    ``value * depth_scale`` computed in float64 and stored as float32, so 0 (no depth) stays 0.
    ``depth_scale`` is the image's ``scene_camera.json`` entry (or the sample's ``camera.json``).
    """
    try:
        scale = float(depth_scale)
    except (TypeError, ValueError) as e:
        raise ValueError(f"depth png: depth_scale {depth_scale!r} is not a number") from e
    if not math.isfinite(scale) or scale <= 0:
        raise ValueError(f"depth png: depth_scale must be a positive finite number, got {depth_scale!r}")
    im = _open_image(data, "depth png")
    if im.format != "PNG":
        raise ValueError(f"depth png: expected a PNG, got {im.format}")
    if im.mode not in ("I;16", "I;16B", "I;16L", "I", "L"):
        raise ValueError(f"depth png: depth must be a grey PNG, this one has mode {im.mode!r}")
    raw = np.asarray(im)
    if raw.ndim != 2:
        raise ValueError(f"depth png: decoded to shape {raw.shape}, expected (H, W)")
    if raw.dtype.kind == "i" and raw.size and (raw.min() < 0 or raw.max() > 65535):
        raise ValueError("depth png: values outside the 16-bit range")
    return (raw.astype(np.float64) * scale).astype(np.float32)


def decode_depth_exr(data: bytes) -> np.ndarray:
    """Decodes a depth EXR (src/dataset/depth_exr.rs: one FLOAT channel ``Z``, camera Z in mm, 0 =
    background) to a float32 (H, W) array. Needs the ``OpenEXR`` package: ``pip install "vapo-synth[exr]"``.
    """
    buf = _as_bytes(data, "depth exr")
    try:
        import OpenEXR  # noqa: N813
    except ImportError as e:
        raise ImportError(
            'decoding EXR depth needs the OpenEXR package: pip install "vapo-synth[exr]"'
        ) from e
    if buf[:4] != b"\x76\x2f\x31\x01":
        raise ValueError("depth exr: not an OpenEXR file (bad magic number)")
    try:
        channels = _exr_channels(OpenEXR, buf)
    except ValueError:
        raise
    except Exception as e:  # the binding raises RuntimeError / OSError on truncated files
        raise ValueError(f"depth exr: cannot read ({e})") from e
    if "Z" not in channels:
        raise ValueError(f"depth exr: no Z channel (channels {sorted(channels)})")
    z = np.asarray(channels["Z"])
    if z.ndim != 2:
        raise ValueError(f"depth exr: Z channel has shape {z.shape}, expected (H, W)")
    return np.ascontiguousarray(z, dtype=np.float32)


def _exr_channels(OpenEXR, buf):
    """The channels of a single-part EXR as ``{name: 2-D array}`` (OpenEXR >= 3.3 File API)."""
    if not hasattr(OpenEXR, "File"):
        raise ImportError(
            'decoding EXR depth needs OpenEXR >= 3.3 (the File API): pip install "vapo-synth[exr]"'
        )
    try:
        f = OpenEXR.File(io.BytesIO(buf), separate_channels=True)
    except TypeError:
        # Older bindings read only from a path.
        import os
        import tempfile

        fd, tmp = tempfile.mkstemp(suffix=".exr")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(buf)
            f = OpenEXR.File(tmp, separate_channels=True)
        finally:
            os.unlink(tmp)
    with f:
        return {name: np.array(ch.pixels) for name, ch in f.channels().items()}


def _int(x, what):
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)):
        raise ValueError(f"{what} must be an integer, got {x!r}")
    if x < 0:
        raise ValueError(f"{what} must not be negative, got {x}")
    return int(x)


def _coco_string_counts(s):
    """Counts of a COCO *compressed* RLE string (pycocotools' LEB128-like encoding)."""
    counts = []
    p = 0
    while p < len(s):
        x = 0
        k = 0
        more = True
        while more:
            if p >= len(s):
                raise ValueError("rle: truncated compressed counts string")
            c = ord(s[p]) - 48
            if c < 0 or c > 63:
                raise ValueError(f"rle: invalid character {s[p]!r} in compressed counts")
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p += 1
            k += 1
            if not more and (c & 0x10):
                x |= -1 << (5 * k)
        if len(counts) > 2:
            x += counts[-2]
        if x < 0:
            raise ValueError("rle: negative run in compressed counts")
        counts.append(x)
    return counts


def rle_to_mask(rle: dict) -> np.ndarray:
    """Decodes one COCO RLE mask ``{"size": [h, w], "counts": [...]}`` to a bool (h, w) array.

    Counts are read column-major (down each column, columns left to right) and the first run counts
    unset pixels (src/dataset/rle.rs, DESIGN section 8). Compressed (string) counts as written by
    pycocotools are accepted too.
    """
    if not isinstance(rle, dict):
        raise ValueError(f"rle: expected a dict with 'size' and 'counts', got {type(rle).__name__}")
    if "size" not in rle or "counts" not in rle:
        raise ValueError(f"rle: missing {'size' if 'size' not in rle else 'counts'!r}")
    size = rle["size"]
    if not isinstance(size, (list, tuple)) or len(size) != 2:
        raise ValueError(f"rle: size must be [h, w], got {size!r}")
    h, w = _int(size[0], "rle: size[0] (h)"), _int(size[1], "rle: size[1] (w)")
    counts = rle["counts"]
    if isinstance(counts, bytes):
        counts = counts.decode("ascii", errors="replace")
    if isinstance(counts, str):
        counts = _coco_string_counts(counts)
    elif not isinstance(counts, (list, tuple)):
        raise ValueError(f"rle: counts must be a list of integers, got {type(counts).__name__}")
    counts = [_int(c, f"rle: counts[{i}]") for i, c in enumerate(counts)]
    total = sum(counts)
    if total != h * w:
        raise ValueError(f"rle: counts sum to {total}, expected h*w = {h}*{w} = {h * w}")
    values = np.zeros(len(counts), dtype=bool)
    values[1::2] = True
    flat = np.repeat(values, counts)
    return np.ascontiguousarray(flat.reshape(w, h).T)


def decode_masks(data: bytes) -> list:
    """Decodes a ``.mask.json`` / ``.mask_visib.json`` member: a JSON object mapping each instance index
    (``"0"``, ``"1"``, ...; the order of the image's ``gt.json``) to a COCO RLE. Returns the bool (H, W)
    masks as a list ordered by instance index (so ``masks[k]`` is instance k). The indices must be
    0..n-1.
    """
    obj = decode_json(data)
    if not isinstance(obj, dict):
        raise ValueError(f"masks: expected a JSON object keyed by instance index, got {type(obj).__name__}")
    keyed = {}
    for k, v in obj.items():
        try:
            i = int(k)
        except (TypeError, ValueError):
            raise ValueError(f"masks: key {k!r} is not an instance index") from None
        if i < 0 or str(i) != str(k):
            raise ValueError(f"masks: key {k!r} is not an instance index")
        try:
            keyed[i] = rle_to_mask(v)
        except ValueError as e:
            raise ValueError(f"masks: instance {k}: {e}") from None
    if sorted(keyed) != list(range(len(keyed))):
        raise ValueError(f"masks: instance indices {sorted(keyed)} are not 0..{len(keyed) - 1}")
    return [keyed[i] for i in range(len(keyed))]


def decode_kp_npz(data: bytes) -> dict:
    """Decodes a keypoint-label npz (``kp/{im:06d}.npz``, src/dataset/kp_files.rs, DESIGN section 5) to a
    dict of arrays: ``v_ex``, ``v_in``, ``v`` (uint8 (M, N)), ``importance`` (float32 (M, N)), ``uv``
    (float32 (M, N, 2)), ``selected`` (int32 (M, N/2)), ``fallback`` (uint8 (M,)), ``gt_ids`` (int32 (M,)).
    Also reads any other npz (object cards). Pickled object arrays are refused.
    """
    buf = _as_bytes(data, "npz")
    if not buf:
        raise ValueError("npz: empty input")
    if buf[:6] == b"\x93NUMPY":
        raise ValueError("npz: input is a single .npy array, not an npz archive")
    if buf[:2] != b"PK":
        raise ValueError("npz: not an npz (zip) archive")
    try:
        z = np.load(io.BytesIO(buf), allow_pickle=False)
        with z:
            return {name: z[name] for name in z.files}
    except ValueError as e:
        raise ValueError(f"npz: cannot read ({e})") from e
    except (zipfile.BadZipFile, OSError, EOFError, KeyError) as e:
        raise ValueError(f"npz: not a readable npz archive ({e})") from e


def decode_json(data: bytes):
    """Decodes a JSON member or file (UTF-8 bytes, or str) to Python values."""
    if isinstance(data, str):
        text = data
    else:
        buf = _as_bytes(data, "json")
        try:
            text = buf.decode("utf-8")
        except UnicodeDecodeError as e:
            raise ValueError(f"json: not UTF-8 ({e})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"json: malformed at line {e.lineno} column {e.colno}: {e.msg}") from None
