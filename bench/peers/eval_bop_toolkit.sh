#!/usr/bin/env bash
# `vapo-synth eval` next to bop_toolkit's own `scripts/eval_bop19_pose.py` (vispy renderer, EGL) on the same
# lm-named test split and results file, both on core 0; prints both scores files and the times.
#
# usage: bench/peers/eval_bop_toolkit.sh BOP_TOOLKIT_CHECKOUT PYTHON WORK [VAPO_BIN]
#   BOP_TOOLKIT_CHECKOUT  a checkout of github.com/thodan/bop_toolkit (scripts/ and bop_toolkit_lib/)
#   PYTHON                a Python with its requirements (numpy<2, vispy, pyopengl, pypng, scipy,
#                         scikit-image, opencv-python-headless, imageio, matplotlib, tqdm, webdataset)
#   WORK                  a scratch folder (replaced)
# The split: bench/eval_lm_split.json (the Linemod models of ../shared/data, Linemod's camera), its scenes
# renumbered from 1 as BOP's lm test split is, models_eval/ holding the models the scenes use (and, for
# the lm ids ../shared/data lacks, a stand-in mesh no scene uses: bop_toolkit loads all 15), targets
# written as test_targets_bop19.json from visib_fract >= 0.1, results = ground truth shifted by 0.05 d.
set -euo pipefail
here="$(cd "$(dirname "$0")/../.." && pwd)"
toolkit="$(cd "$1" && pwd)"; python="$2"; work="$3"; bin="${4:-$here/target/release/vapo-synth}"
rm -rf "$work"; mkdir -p "$work"
"$bin" render "$here/bench/eval_lm_split.json" --out "$work/render" >/dev/null 2>&1
"$python" - "$work" "$here/../shared/data/lm" <<'PY'
import json, os, shutil, sys
work, lm = sys.argv[1], sys.argv[2]
src, ds = os.path.join(work, "render"), os.path.join(work, "bop", "lm")
os.makedirs(os.path.join(ds, "test"))
shutil.copy(os.path.join(src, "camera.json"), ds)
scenes = sorted(d for d in os.listdir(os.path.join(src, "train_pbr")) if d.isdigit())
targets = []
for k, s in enumerate(scenes):
    dst = os.path.join(ds, "test", f"{k + 1:06d}")
    shutil.copytree(os.path.join(src, "train_pbr", s), dst)
    gt = json.load(open(os.path.join(dst, "scene_gt.json")))
    info = json.load(open(os.path.join(dst, "scene_gt_info.json")))
    for im, insts in gt.items():
        count = {}
        for g, i in zip(insts, info[im]):
            if i["visib_fract"] >= 0.1:
                count[g["obj_id"]] = count.get(g["obj_id"], 0) + 1
        targets += [{"im_id": int(im), "inst_count": n, "obj_id": o, "scene_id": k + 1} for o, n in sorted(count.items())]
json.dump(targets, open(os.path.join(ds, "test_targets_bop19.json"), "w"))
me = os.path.join(ds, "models_eval"); os.makedirs(me)
shutil.copy(os.path.join(lm, "models_eval", "models_info.json"), me)
have = {int(f[4:10]) for f in os.listdir(os.path.join(src, "models")) if f.endswith(".ply")}
stand_in = os.path.join(src, "models", f"obj_{min(have):06d}.ply")
for i in range(1, 16):
    shutil.copy(os.path.join(src, "models", f"obj_{i:06d}.ply") if i in have else stand_in, os.path.join(me, f"obj_{i:06d}.ply"))
print(f"{len(scenes)} scenes, {sum(t['inst_count'] for t in targets)} targets", file=sys.stderr)
PY
"$python" "$here/bench/eval_shifted_results.py" "$work/bop/lm" test 0.05 "$work/shift_lm-test.csv"
echo "== vapo-synth eval"
/usr/bin/time -f "vapo-synth: %e s wall, %U s user, %M KiB peak" taskset -c 0 "$bin" eval --dataset "$work/bop/lm" \
  --split test --results "$work/shift_lm-test.csv" --out "$work/vapo"
echo "== bop_toolkit eval_bop19_pose.py"
mkdir -p "$work/results" && cp "$work/shift_lm-test.csv" "$work/results/"
( cd "$toolkit" && EGL_PLATFORM=surfaceless PATH="$(dirname "$python"):$PATH" PYTHONPATH="$toolkit" BOP_PATH="$work/bop" BOP_RESULTS_PATH="$work/results" BOP_EVAL_PATH="$work/bop_eval" \
  /usr/bin/time -f "bop_toolkit: %e s wall, %U s user, %M KiB peak" taskset -c 0 "$python" scripts/eval_bop19_pose.py \
  --renderer_type=vispy --result_filenames=shift_lm-test.csv --num_workers=1 > "$work/bop_toolkit.log" 2>&1 ) || { tail -30 "$work/bop_toolkit.log"; exit 1; }
tail -1 "$work/bop_toolkit.log"
echo "vapo-synth:"; "$python" -c "import json,sys; d=json.load(open(sys.argv[1])); print(json.dumps(d['bop19']))" "$work/vapo/eval.json"
echo "bop_toolkit:"; cat "$work/bop_eval/shift_lm-test/scores_bop19.json"
