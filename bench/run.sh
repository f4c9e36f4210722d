#!/usr/bin/env bash
# Benchmarks vapo-synth against the peers a user would otherwise pick, on the same input in the same run.
# Results: one JSON object per line in bench/out/results.jsonl (and on stdout). See BENCHMARKS.md.
#
#   bash bench/run.sh            # all
#   bash bench/run.sh labels     # per-instance labels vs numpy (one core)
#   bash bench/run.sh label      # `label` on a 1000-image BOP dataset vs PIL + numpy
#   bash bench/run.sh raycast    # occlusion / closest-hit rays/s vs Open3D, and the visibility report time
#   bash bench/run.sh prepare    # FPS, k-NN, t_ppr for N = 512 .. 4096
#   bash bench/run.sh render-gt  # geometry frames/s (masks, gt_info, labels) vs pyrender
#   bash bench/run.sh render     # PBR frames written/s (rgb, depth, masks, gt_info, labels) vs pyrender
#   bash bench/run.sh batch      # batch images/s on 1 core vs 2 (taskset), peak RSS 1,000 vs 10,000 images
#   bash bench/run.sh serve      # the HTTP service under 200 polling clients and 20 submitted jobs
#   bash bench/run.sh recon      # `report recon` (Chamfer per view + combined) vs trimesh + scipy, per model
#   bash bench/run.sh pipeline   # CPU ms per labelled image (replayed render outputs) vs PIL + numpy + hashlib
#   bash bench/run.sh physics    # the drop of a bop_ycbv scene (27 objects) on one core vs pybullet
#   bash bench/run.sh recipe     # a bop_ycbv recipe job's images/s next to room placement, and its
#                                # sample stage alone on 1 and all cores (the images/s it feeds a GPU)
#   bash bench/run.sh store      # a webdataset job into a local S3 server (moto) vs local disk; peak RSS
#                                # of uploads at chunk_size 1,000 vs 10,000
#   bash bench/run.sh cycles     # path and raster modes vs Blender Cycles on 3 exported room scenes
#                                # (320 x 240): ꟻLIP and MAE against Cycles at 1024 samples, seconds per
#                                # image; needs BPY (a Python 3.13 with bpy, numpy and pillow) and
#                                # flip-evaluator in PYTHON
#
# Needs: a Python with numpy and pillow (PYTHON, default .venv/bin/python; `bash scripts/test.sh` makes it);
# for raycast also open3d (`apt-get install -y libusb-1.0-0 && .venv/bin/pip install open3d`);
# for render-gt also pyrender (`.venv/bin/pip install pyrender`). `render` with BEFORE_BIN=path also times
# that binary (built before issue 18) on the example with the procedural sky.
set -euo pipefail
cd "$(dirname "$0")/.."
what=${1:-all}
DATA=${VAPO_TEST_DATA:-../shared/data}
PY=${PYTHON:-.venv/bin/python}
OUT=bench/out
mkdir -p "$OUT"
cargo build --release --quiet
B=target/release/vapo-synth
MESH_ARGS=()
MODELS_ARGS=()
if [[ -f $DATA/lm/models/obj_000001.ply ]]; then
  MESH_ARGS=(--mesh "$DATA/lm/models/obj_000001.ply")
  MODELS_ARGS=(--models "$DATA/lm/models" --ids 1,5,6,8,9)
else
  echo "note: no Linemod data at $DATA; using built-in objects" >&2
  MODELS_ARGS=(--ids 1,2,3,4,5)
fi
results=$OUT/results.jsonl
: >"$results"
emit() { echo "$1" | tee -a "$results"; }
machine=$(printf '{"machine": "%s", "cores": %s, "date": "%s"}' "$(lscpu | sed -n 's/^Model name: *//p' | head -1)" "$(nproc)" "$(date -u +%F)")
emit "$machine"

# lm_pbr_spec IMAGES OUT [LAYOUT CHUNK]: examples/lm_pbr.json with the Linemod models (or the built-in
# objects without the data), IMAGES images, and optionally an output layout and shard size.
lm_pbr_spec() {
  "$PY" - "$DATA" "$@" <<'PYEOF'
import json, sys
from pathlib import Path
data, images, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
spec = json.loads(Path("examples/lm_pbr.json").read_text())
models = Path(data) / "lm" / "models"
if models.is_dir():
    spec["objects"] = [{"models": str(models.resolve()), "ids": [1, 5, 6, 8, 9]}]
else:
    spec["objects"] = [{"builtin": b} for b in ("mug", "can", "brick", "rock", "spool")]
spec["counts"]["images"] = images
if len(sys.argv) > 4 and sys.argv[4] == "sky":
    # The example before issue 18: the procedural sky and 1-2 key lights, and no `output.jpeg_chroma`
    # (issue 20's field, which that binary does not know: its rule, 4:4:4 at q95).
    spec["lights"] = {"key_lights": [1, 2], "intensity": [2.0, 4.0], "environment": [0.4, 1.0]}
    spec["output"].pop("jpeg_chroma", None)
elif len(sys.argv) > 4:
    spec["output"]["layout"] = sys.argv[4]
    spec["output"]["chunk_size"] = int(sys.argv[5])
Path(out).write_text(json.dumps(spec))
PYEOF
}

if [[ $what == all || $what == labels ]]; then
  # Warm (4 distinct masks, ~1.2 MB) and cold (64 distinct masks, ~20 MB: mask look-ups miss L2).
  # This VM is noisy (steal time): three interleaved rounds, each best of 10 repeats, both on core 1.
  for distinct in 4 64; do
    d=$OUT/labels_$distinct
    for round in 1 2 3; do
      emit "$(taskset -c 1 $B bench labels "${MESH_ARGS[@]}" --instances 2000 --distinct $distinct --repeat 10 --out "$d" | sed "s/^{/{\"distinct\": $distinct, \"round\": $round, /")"
      emit "$(OPENBLAS_NUM_THREADS=1 taskset -c 1 "$PY" bench/peers/labels_numpy.py "$d/input.npz" "$d/numpy_output.npz" --repeat 10 | sed "s/^{/{\"distinct\": $distinct, \"round\": $round, /")"
    done
    emit "$("$PY" bench/compare_labels.py "$d/rust_output.npz" "$d/numpy_output.npz")"
  done
fi

if [[ $what == all || $what == label ]]; then
  ds=$OUT/label_ds
  rm -rf "$ds" "$OUT/label_peer"
  $B fixture "${MODELS_ARGS[@]}" --scenes 1 --images 1000 --objects 5 --seed 3 --out "$ds" 2>/dev/null
  $B label --dataset "$ds" --split train 2>/dev/null # prepares the cards (not timed)
  for threads in 2 1; do
    t0=$(date +%s.%N)
    RAYON_NUM_THREADS=$threads $B label --dataset "$ds" --split train 2>/dev/null
    t1=$(date +%s.%N)
    emit "$(python3 -c "print('{\"impl\": \"vapo-synth label\", \"threads\": $threads, \"images\": 1000, \"seconds\": %.3f, \"images_per_s\": %.1f}' % ($t1 - $t0, 1000 / ($t1 - $t0)))")"
  done
  emit "$(OPENBLAS_NUM_THREADS=1 "$PY" bench/peers/label_dataset_pil.py "$ds" train "$OUT/label_peer")"
fi

if [[ $what == all || $what == raycast ]]; then
  # 1M segments from 2 x diameter to mesh vertices (the keypoint-visibility query); both on all cores.
  d=$OUT/raycast
  # The portable kernels (what a CPU without AVX2 runs) first, then the AVX2 ones whose output is compared.
  emit "$($B bench raycast "${MESH_ARGS[@]}" --rays 1000000 --repeat 3 --portable --out "$d" | sed 's/^{/{"kernels": "portable", /')"
  emit "$($B bench raycast "${MESH_ARGS[@]}" --rays 1000000 --repeat 3 --out "$d")"
  emit "$("$PY" bench/peers/raycast_open3d.py "$d/input.npz" --repeat 3 --out "$d/open3d_output.npz")"
  emit "$("$PY" bench/compare_raycast.py "$d/rust_output.npz" "$d/open3d_output.npz")"
  t0=$(date +%s.%N)
  $B report visibility --models "$DATA/lm/models" --out "$OUT/report" 2>/dev/null || true
  t1=$(date +%s.%N)
  emit "$(python3 -c "print('{\"impl\": \"vapo-synth report visibility\", \"seconds\": %.3f}' % ($t1 - $t0))")"
fi

if [[ $what == all || $what == prepare ]]; then
  $B bench prepare "${MESH_ARGS[@]}" --n 512,1024,2048,4096 | while read -r line; do emit "$line"; done
fi

if [[ $what == all || $what == render-gt ]]; then
  # Geometry frames/s: 5 Linemod objects per 640x480 image, id + depth, silhouettes (3x canvas where they
  # leave the image), gt_info, mask PNG writes; with and without the keypoint labels. The pyrender peer
  # (bop_toolkit's calc_gt_masks + calc_gt_info algorithm, llvmpipe over EGL) on the same dataset.
  ds=$OUT/render_gt_ds
  images=${RENDER_GT_IMAGES:-60}
  rm -rf "$ds" "$OUT/render_gt_peer"
  $B fixture "${MODELS_ARGS[@]}" --scenes 1 --images "$images" --objects 5 --seed 5 --out "$ds" 2>/dev/null
  $B render-gt --dataset "$ds" --split train --overwrite --ignore-depth 2>/dev/null # prepares the cards
  for backend in vulkan gl; do
    for labels in no yes; do
      extra=()
      [[ $labels == no ]] && extra=(--no-labels)
      t0=$(date +%s.%N)
      log=$(WGPU_BACKEND=$backend $B render-gt --dataset "$ds" --split train --overwrite --ignore-depth "${extra[@]}" 2>&1 | grep '^rendered')
      t1=$(date +%s.%N)
      adapter=$(echo "$log" | sed 's/.* on //')
      emit "$(python3 -c "import json,sys; print(json.dumps({'impl': 'vapo-synth render-gt', 'labels': '$labels' == 'yes', 'adapter': sys.argv[1], 'images': $images, 'seconds': round($t1 - $t0, 3), 'frames_per_s': round($images / ($t1 - $t0), 2)}))" "$adapter")"
    done
  done
  emit "$(PYOPENGL_PLATFORM=egl "$PY" bench/peers/render_gt_pyrender.py "$ds" train "$OUT/render_gt_peer")"
  emit "$("$PY" bench/compare_render_gt.py "$ds/train" "$OUT/render_gt_peer")"
fi

if [[ $what == all || $what == render ]]; then
  # Frames written per second: 5 Linemod objects per scene, 640x480, rgb jpg + depth png + masks +
  # gt_info + labels. vapo-synth renders the Linemod PBR-style example job; the pyrender peer renders the
  # same poses (scene_gt / scene_camera of that output) with the BlenderProc-style pipeline.
  images=${RENDER_IMAGES:-40}
  spec=$OUT/render_spec.json
  d=$OUT/render_ds
  rm -rf "$d" "$OUT/render_peer"
  # The example as shipped (bundled environment maps) and with the procedural sky it had before issue 18;
  # with BEFORE_BIN=path, also a binary built before issue 18 on the sky spec ("before").
  runs="sky bundled"
  [[ -n ${BEFORE_BIN:-} ]] && runs="before sky bundled"
  for lights in $runs; do
    rm -rf "$d"
    if [[ $lights == bundled ]]; then lm_pbr_spec "$images" "$spec"; else lm_pbr_spec "$images" "$spec" sky; fi
    bin=$B
    [[ $lights == before ]] && bin=$BEFORE_BIN
    t0=$(date +%s.%N)
    $bin render "$spec" --out "$d" 2>/dev/null
    t1=$(date +%s.%N)
    emit "$("$PY" -c "import json,sys; s=json.load(open('$d/job.json'))['last_run']; print(json.dumps({'impl': 'vapo-synth render', 'lights': '$lights', 'adapter': s['adapter']['name'] + ' (' + s['adapter']['backend'] + ')', 'images': s['images'], 'wall_seconds': round($t1 - $t0, 3), 'frames_per_s_wall': round(s['images'] / ($t1 - $t0), 3), 'frames_per_s_loop': round(s['images'] / s['render_seconds'], 3)}))")"
  done
  emit "$(PYOPENGL_PLATFORM=egl "$PY" bench/peers/render_pbr_pyrender.py "$d" "$OUT/render_peer")"
fi

if [[ $what == all || $what == batch ]]; then
  # Overlap: the Linemod PBR job (5 objects, 640x480, webdataset shards) on core 0 alone vs cores 0 and 1.
  images=${BATCH_IMAGES:-32}
  spec=$OUT/batch_spec.json
  lm_pbr_spec "$images" "$spec" webdataset 8
  for round in 1 2; do
    for cpus in 0 0,1; do
      d=$OUT/batch_cpus_${cpus/,/_}
      rm -rf "$d"
      t0=$(date +%s.%N)
      taskset -c "$cpus" $B batch "$spec" --out "$d" 2>/dev/null
      t1=$(date +%s.%N)
      emit "$("$PY" -c "import json; s=json.load(open('$d/job.json'))['last_run']; print(json.dumps({'impl': 'vapo-synth batch', 'round': $round, 'cpus': '$cpus', 'images': s['images'], 'wall_seconds': round($t1 - $t0, 3), 'images_per_s': round(s['images'] / ($t1 - $t0), 3)}))")"
    done
  done
  # Memory: the same small job (160x120, built-in objects, 1000-image webdataset shards) at 1,000 and
  # 10,000 images; peak RSS from the run's summary (VmHWM).
  # (BATCH_MEM=0 skips it: the 10,000-image run takes about 20 minutes here.)
  [[ ${BATCH_MEM:-1} == 1 ]] && for n in 1000 ${BATCH_BIG:-10000}; do
    spec=$OUT/batch_mem_$n.json
    cat >"$spec" <<EOF
{
  "objects": [{"builtin": "mug"}, {"builtin": "can"}, {"builtin": "brick"}, {"builtin": "rock"}, {"builtin": "spool"}],
  "counts": {"images": $n, "views_per_scene": 4, "objects_per_scene": [2, 4]},
  "camera": {"fx": 150, "fy": 150, "cx": 80, "cy": 60, "width": 160, "height": 120},
  "scene": {"camera_distance": [450, 700]},
  "keypoints": {"n": 128},
  "output": {"chunk_size": 1000, "layout": "webdataset"},
  "seed": 3
}
EOF
    d=$OUT/batch_mem_$n
    rm -rf "$d"
    $B batch "$spec" --out "$d" 2>/dev/null
    emit "$("$PY" -c "import json; s=json.load(open('$d/job.json'))['last_run']; print(json.dumps({'impl': 'vapo-synth batch (memory)', 'images': s['images'], 'seconds': round(s['seconds'], 1), 'peak_rss_mib': round(s['peak_rss_bytes'] / 2**20, 1)}))")"
    rm -rf "$d"
  done
fi

if [[ $what == all || $what == store ]]; then
  # Issue 31. moto's S3 server on core 1; vapo-synth on core 0 for both outputs (local disk, then S3), two
  # interleaved rounds; the server's own CPU time (utime + stime from /proc) per run.
  port=${STORE_PORT:-5199}
  taskset -c 1 "$PY" -m moto.server -H 127.0.0.1 -p "$port" >/dev/null 2>&1 &
  moto=$!
  trap 'kill $moto 2>/dev/null || true' EXIT
  until "$PY" -c "import socket; socket.create_connection(('127.0.0.1', $port), 1)" 2>/dev/null; do sleep 0.2; done
  export AWS_ACCESS_KEY_ID=bench AWS_SECRET_ACCESS_KEY=bench AWS_REGION=us-east-1 \
    AWS_ENDPOINT=http://127.0.0.1:$port AWS_ALLOW_HTTP=true AWS_ENDPOINT_URL=http://127.0.0.1:$port
  "$PY" -c "import boto3; boto3.client('s3').create_bucket(Bucket='bench')"
  ticks() { awk '{print $14 + $15}' /proc/$moto/stat; }
  hz=$(getconf CLK_TCK)
  images=${STORE_IMAGES:-48}
  spec=$OUT/store_spec.json
  lm_pbr_spec "$images" "$spec" webdataset 8
  # STORE_RENDER=0: the memory runs only.
  [[ ${STORE_RENDER:-1} == 1 ]] && for round in 1 2; do
    for target in local s3; do
      if [[ $target == local ]]; then d=$OUT/store_local; rm -rf "$d"; else d=s3://bench/round-$round; fi
      c0=$(ticks); t0=$(date +%s.%N)
      taskset -c 0 $B render "$spec" --out "$d" --scratch "$OUT" 2>/dev/null
      t1=$(date +%s.%N); c1=$(ticks)
      emit "$("$PY" -c "import json; w = $t1 - $t0; print(json.dumps({'impl': 'vapo-synth render -> $target', 'round': $round, 'images': $images, 'wall_seconds': round(w, 3), 'images_per_s': round($images / w, 3), 's3_server_cpu_seconds': round(($c1 - $c0) / $hz, 2)}))")"
    done
  done
  # Memory of the upload path: the CPU stages replayed (bench pipeline) into S3 and to disk, 10,000 images
  # of a small job (160x120, built-in objects) in shards of 1,000 and of 10,000, each in its own process.
  for chunk in 1000 10000; do
    mspec=$OUT/store_mem_$chunk.json
    "$PY" - "$chunk" "$mspec" <<'PYEOF'
import json, sys
chunk, out = int(sys.argv[1]), sys.argv[2]
spec = {
    "objects": [{"builtin": b} for b in ("mug", "can", "brick", "rock", "spool")],
    "counts": {"images": 20, "views_per_scene": 4, "objects_per_scene": [2, 4]},
    "camera": {"fx": 150, "fy": 150, "cx": 80, "cy": 60, "width": 160, "height": 120},
    "scene": {"camera_distance": [450, 700]},
    "keypoints": {"n": 128},
    "output": {"chunk_size": chunk, "layout": "webdataset"},
    "seed": 3,
}
open(out, "w").write(json.dumps(spec))
PYEOF
    for target in local s3; do
      up=(); [[ $target == s3 ]] && up=(--upload "s3://bench/mem-$chunk")
      emit "$($B bench pipeline --spec "$mspec" --record 20 --images "${STORE_MEM_IMAGES:-10000}" --threads 2 \
        --out "$OUT/store_mem" "${up[@]}" 2>/dev/null | tail -1 | sed "s/^{/{\"store\": \"$target\", \"chunk_size\": $chunk, /")"
    done
  done
  rm -rf "$OUT/store_mem" "$OUT/store_local"
  kill $moto 2>/dev/null || true
  trap - EXIT
fi

if [[ $what == all || $what == pipeline ]]; then
  # The CPU side of a labelled image (issue 20): the Linemod PBR example with 5 objects per scene, 20
  # views rendered once and replayed through the encode, label and write stages into real BOP shards
  # (fsync, tars, manifests) on 1 thread pinned to core 0 and on 2 threads on cores 0 and 1 (1 vs 2
  # cores: unpinned, the 1-thread run's producer, main thread and file-system work would use the idle
  # second core); then the Python peer on the same dumped buffers with 1 process on core 0 and 2 on both;
  # then the replay's peak RSS at 1,000 and 10,000 images (2 threads).
  w=$OUT/pipeline
  rm -rf "$w" "$OUT/pipeline_dump" "$OUT/pipeline_py"
  images=${PIPELINE_IMAGES:-400}
  taskset -c 0 $B bench pipeline --record 20 --images "$images" --threads 1 --out "$w" --dump "$OUT/pipeline_dump" 2>/dev/null |
    while read -r line; do emit "$line"; done
  taskset -c 0,1 $B bench pipeline --record 20 --images "$images" --threads 2 --out "$w" 2>/dev/null | tail -1 |
    while read -r line; do emit "$line"; done
  for p in 1 2; do
    rm -rf "$OUT/pipeline_py"
    cpus=0
    [[ $p == 2 ]] && cpus=0,1
    emit "$(taskset -c $cpus "$PY" bench/peers/pipeline_python.py --dump "$OUT/pipeline_dump" --cards "$w/recorded/models_kp" \
      --out "$OUT/pipeline_py" --images "$images" --processes $p --jpeg-chroma 420)"
  done
  [[ ${PIPELINE_MEM:-1} == 1 ]] && for n in 1000 ${PIPELINE_BIG:-10000}; do
    $B bench pipeline --record 20 --images "$n" --threads 2 --out "$w" 2>/dev/null | tail -1 |
      while read -r line; do emit "$line"; done
  done
  rm -rf "$w" "$OUT/pipeline_py"
fi

if [[ $what == all || $what == recon ]]; then
  # CAD-free: per Linemod model, an 8-view fixture set (unseen parts displaced by up to 15% of the
  # diameter), then `report recon` (visibility, combined parts, 9 Chamfer distances) against the peer
  # computing the 8 single-view Chamfer distances with trimesh + scipy.
  for ply in "$DATA"/lm/models/obj_*.ply; do
    [[ -f $ply ]] || continue
    name=$(basename "$ply" .ply)
    d=$OUT/recon/$name
    rm -rf "$d"
    $B recon-fixture --mesh "$ply" --views 8 --corrupt 0.15 --out "$d/set" >/dev/null
    t0=$(date +%s.%N)
    $B report recon --name "$name" --set "$d/set/set.json" --cad "$ply" --out "$d/report" 2>/dev/null
    t1=$(date +%s.%N)
    emit "$("$PY" -c "import json; r=json.load(open('$d/report/report_recon.json')); print(json.dumps({'impl': 'vapo-synth report recon', 'object': '$name', 'seconds': round($t1 - $t0, 3), 'views_percent': [round(v['chamfer_percent'], 2) for v in r['views']], 'combined_percent': round(r['combined']['chamfer_percent'], 2), 'floor_percent': round(r['sampling_floor_percent'], 2)}))")"
    emit "$("$PY" bench/peers/chamfer_trimesh.py "$d/set/set.json" "$ply" | "$PY" -c "import json,sys; r=json.load(sys.stdin); r['object']='$name'; r['views_percent']=[round(v, 2) for v in r['views_percent']]; print(json.dumps(r))")"
  done
fi

if [[ $what == all || $what == physics ]]; then
  # The drop of a bop_ycbv scene (21 Linemod targets cycling over the models, 6 built-in distractors, the
  # 4 m room's walls, BlenderProc's start box and settings) on one core, with each collider, against
  # pybullet dropping the same collider parts from the same starts with the same settings, as Blender
  # runs it (no deactivation) and with Bullet's deactivation (vapo-synth lets rapier put resting objects
  # to sleep). Needs pybullet (`.venv/bin/pip install pybullet`).
  for collider in decomposition hull; do
    d=$OUT/physics/$collider
    emit "$(taskset -c 0 $B bench physics --collider "$collider" --scenes "${PHYSICS_SCENES:-5}" --out "$d")"
    for sleep in "" --sleep; do
      emit "$(taskset -c 0 "$PY" bench/peers/physics_pybullet.py "$d/physics_input.json" --mass-props rapier $sleep |
        "$PY" -c "import json,sys; r=json.load(sys.stdin); r['collider']='$collider'; print(json.dumps(r))")"
    done
  done
fi

if [[ $what == all || $what == recipe ]]; then
  # A recipe job's images/s next to `room` placement: examples/bop_ycbv.json (the Linemod models, or the
  # built-in objects without the data) and the same spec with `scene.placement: "room"`, 50 images each
  # on the machine's adapter; then the job's sample stage alone (`bench sample`: scenes, the drop, the
  # camera rules) one scene at a time and sampled ahead on every core, as `render` does: the images/s
  # it can feed a GPU.
  d=$OUT/recipe
  rm -rf "$d"
  mkdir -p "$d"
  "$PY" - "$DATA" "$d" <<'PYEOF'
import json, sys
from pathlib import Path
data, out = sys.argv[1], Path(sys.argv[2])
spec = json.loads(Path("examples/bop_ycbv.json").read_text())
models = Path(data) / "lm" / "models"
if models.is_dir():
    spec["objects"][0]["models"] = str(models.resolve())
else:
    spec["objects"] = [{"builtin": b} for b in ("mug", "can", "brick", "rock", "spool")]
(out / "drop.json").write_text(json.dumps(spec))
spec["scene"]["placement"] = "room"
(out / "room.json").write_text(json.dumps(spec))
PYEOF
  for job in drop room; do
    $B render "$d/$job.json" --out "$d/$job" 2>/dev/null
    emit "$("$PY" - "$d/$job/job.json" "$job" <<'PYEOF'
import json, sys
s = json.load(open(sys.argv[1]))["last_run"]
h = s["visib_fract_histogram"]
print(json.dumps({"bench": "recipe", "job": "bop_ycbv" if sys.argv[2] == "drop" else "room placement",
                  "adapter": s["adapter"]["name"], "images": s["images"], "seconds": round(s["seconds"], 1),
                  "images_per_s": round(s["images"] / s["seconds"], 3),
                  "first_scene_wait_s": round(s.get("first_scene_wait_seconds", 0), 2),
                  "scene_wait_s": round(s.get("scene_wait_seconds", 0), 2),
                  "visib_fract_histogram": h, "share_0.1_to_0.7": round(sum(h[1:7]) / max(sum(h), 1), 3)}))
PYEOF
)"
  done
  for threads in 1 "$(nproc)"; do
    emit "$(RAYON_NUM_THREADS=$threads $B bench sample "$d/drop.json" --scenes "${SAMPLE_SCENES:-6}")"
  done
fi

if [[ $what == all || $what == serve ]]; then
  # Load: 20 jobs submitted at once, 200 clients polling status for 60 s; errors, lost jobs, p50/p99.
  emit "$("$PY" bench/load_serve.py "$B" --clients 200 --jobs 20 --seconds 60)"
fi

if [[ $what == all || $what == cycles ]]; then
  # Three scenes of Linemod objects (the built-ins without the data) in BlenderProc's room under a
  # bundled HDRI, 320 x 240, the Standard view; vapo-synth renders them in both modes, exports them, and
  # Cycles renders the exports with BlenderProc's settings (50 samples) and 1024 samples (the reference).
  BPY=${BPY:-/tmp/bpyvenv/bin/python}
  d=$OUT/cycles
  rm -rf "$d"
  mkdir -p "$d"
  "$PY" - "$DATA" "$d" <<'PYEOF'
import json, sys
from pathlib import Path
data, d = Path(sys.argv[1]), Path(sys.argv[2])
models = data / "lm" / "models"
objects = ([{"models": str(models.resolve()), "ids": [1, 5, 6, 8, 9]}] if models.is_dir()
           else [{"builtin": b} for b in ("mug", "can", "brick", "rock", "spool")])
spec = {"objects": objects, "counts": {"images": 3, "views_per_scene": 1, "objects_per_scene": [5, 5]},
        "camera": {"fx": 286.2, "fy": 286.9, "cx": 162.7, "cy": 121.2, "width": 320, "height": 240},
        "scene": {"placement": "room", "room": {}, "camera_distance": [600, 900], "elevation_deg": [35, 70]},
        "lights": {"environment_map": "bundled"}, "keypoints": {"n": 16, "k": 4},
        "output": {"rgb": "png"}, "seed": 11}
for mode, render in [("path", {"appearance": "path", "tone_curve": "standard", "denoise": "atrous"}),
                     ("raster", {"tone_curve": "standard"})]:
    (d / f"{mode}.json").write_text(json.dumps({**spec, "render": render}))
PYEOF
  for mode in path raster; do
    $B render "$d/$mode.json" --out "$d/$mode" 2>/dev/null
    emit "$("$PY" -c "import json; s=json.load(open('$d/$mode/job.json'))['last_run']; print(json.dumps({'impl': 'vapo-synth $mode', 'adapter': s['adapter'], 'seconds_per_image': round(s['render_seconds'] / s['images'], 2)}))")"
    for k in 0 1 2; do cp "$d/$mode/train_pbr/000000/rgb/00000$k.png" "$d/${mode}_$k.png"; done
  done
  # The timed renders first, the references (untimed) after them.
  for k in 0 1 2; do
    $B export-scene "$d/path.json" --image $k --out "$d/export_$k" 2>/dev/null
    emit "$("$BPY" bench/peers/cycles_render.py "$d/export_$k" --out "$d/cycles_50_$k" --samples 50 2>/dev/null | tail -1)"
  done
  for k in 0 1 2; do
    "$BPY" bench/peers/cycles_render.py "$d/export_$k" --out "$d/cycles_ref_$k" --samples 1024 --reference >/dev/null 2>&1
  done
  "$PY" bench/compare_cycles.py "$d" 3 | while read -r line; do emit "$line"; done
fi
