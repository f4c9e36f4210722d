"""A BOP19 results file from a split's ground truth, every translation shifted by FRACTION of the object's
diameter in a random direction (seeded), with random scores: the input of BENCHMARKS.md's `eval` run.

usage: python3 bench/eval_shifted_results.py DATASET SPLIT FRACTION OUT.csv
"""
import glob
import json
import math
import os
import random
import sys

root, split, frac, out = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
models = "models_eval" if os.path.isdir(os.path.join(root, "models_eval")) else "models"
info = json.load(open(os.path.join(root, models, "models_info.json")))
random.seed(1)
lines = ["scene_id,im_id,obj_id,score,R,t,time"]
for scene_dir in sorted(glob.glob(os.path.join(root, split, "*", ""))):
    scene = int(os.path.basename(scene_dir.rstrip("/")))
    gt = json.load(open(os.path.join(scene_dir, "scene_gt.json")))
    for im, instances in gt.items():
        for g in instances:
            d = info[str(g["obj_id"])]["diameter"] * frac
            v = [random.gauss(0, 1) for _ in range(3)]
            n = math.sqrt(sum(x * x for x in v))
            t = [a + d * b / n for a, b in zip(g["cam_t_m2c"], v)]
            r = " ".join(map(repr, g["cam_R_m2c"]))
            lines.append(f"{scene},{im},{g['obj_id']},{random.random():.3f},{r},{' '.join(map(repr, t))},0.1")
with open(out, "w") as f:
    f.write("\n".join(lines) + "\n")
