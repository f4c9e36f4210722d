"""Compares the path-traced and raster modes and Cycles at 50 samples with Cycles' 1024-sample reference
(issue 30): mean ꟻLIP (flip-evaluator, LDR, sRGB inputs) and mean absolute error in linear radiance,
both on the 8-bit images of the Standard view (linear values decoded from sRGB, so clipped at 1, as the
dataset's images are). Writes a contact sheet per scene (reference | Cycles 50 | path | raster) and one
JSON line per scene and method.

    python compare_cycles.py DIR SCENES
DIR holds, for scene k: cycles_ref_k.png, cycles_50_k.png, path_k.png, raster_k.png.
"""

import json
import sys
from pathlib import Path

import flip_evaluator
import numpy as np
from PIL import Image


def load(p):
    return np.asarray(Image.open(p).convert("RGB"), dtype=np.float32) / 255.0


def linear(srgb):
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def main():
    d, scenes = Path(sys.argv[1]), int(sys.argv[2])
    for k in range(scenes):
        ref = load(d / f"cycles_ref_{k}.png")
        row = [ref]
        for name in ("cycles_50", "path", "raster"):
            img = load(d / f"{name}_{k}.png")
            _, flip, _ = flip_evaluator.evaluate(ref, img, "LDR", applyMagma=False)
            mae = float(np.abs(linear(img) - linear(ref)).mean())
            print(json.dumps({"bench": "cycles_compare", "scene": k, "method": name, "flip": round(float(flip), 4),
                              "mae_linear": round(mae, 4)}))
            row.append(img)
        sheet = np.concatenate(row, axis=1)
        Image.fromarray((sheet * 255 + 0.5).astype(np.uint8)).save(d / f"sheet_{k}.png")


if __name__ == "__main__":
    main()
