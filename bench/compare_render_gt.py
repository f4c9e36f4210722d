"""Agreement of two render-gt outputs (vapo-synth vs the pyrender peer): IoU of the full silhouettes
(`mask`) and of `mask_visib` over all instances, and the share of scene_gt_info fields that are equal.
Prints one JSON line.

    python compare_render_gt.py SPLIT_DIR_A SPLIT_DIR_B
"""

import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image


def main():
    a_root, b_root = Path(sys.argv[1]), Path(sys.argv[2])
    inter = {"mask": 0, "mask_visib": 0}
    union = {"mask": 0, "mask_visib": 0}
    fields = equal = 0
    px_all_rel = []
    for b_scene in sorted(p for p in b_root.iterdir() if p.is_dir()):
        a_scene = a_root / b_scene.name
        for kind in ("mask", "mask_visib"):
            for p in sorted((b_scene / kind).glob("*.png")):
                x = np.array(Image.open(p)) > 0
                y = np.array(Image.open(a_scene / kind / p.name)) > 0
                inter[kind] += int((x & y).sum())
                union[kind] += int((x | y).sum())
        ia = json.loads((a_scene / "scene_gt_info.json").read_text())
        ib = json.loads((b_scene / "scene_gt_info.json").read_text())
        for im, entries in ib.items():
            for ea, eb in zip(ia[im], entries):
                for k in eb:
                    fields += 1
                    equal += ea[k] == eb[k]
                if eb["px_count_all"] > 0:
                    px_all_rel.append(abs(ea["px_count_all"] - eb["px_count_all"]) / eb["px_count_all"])
    print(json.dumps({"compare": "render-gt vs pyrender", "mask_iou": round(inter["mask"] / max(union["mask"], 1), 5),
                      "mask_visib_iou": round(inter["mask_visib"] / max(union["mask_visib"], 1), 5),
                      "gt_info_fields_equal": round(equal / max(fields, 1), 4),
                      "px_count_all_median_rel_diff": round(float(np.median(px_all_rel)), 5)}))


if __name__ == "__main__":
    main()
