#!/usr/bin/env bash
# Path-traced frames/s at 640 x 480 and 64 samples (issue 30), for a machine with a discrete GPU: a room
# job of the built-in objects under a bundled HDRI, rendered once in each mode; prints one JSON line
# per mode with the adapter and images/s of rendering (job.json's last_run). Run on the GPU machine:
#
#   bash bench/gpu_path_fps.sh [IMAGES]     # default 16 images
set -euo pipefail
cd "$(dirname "$0")/.."
images=${1:-16}
out=${OUT:-bench/out/gpu_path_fps}
rm -rf "$out"
mkdir -p "$out"
cargo build --release --quiet
for mode in path raster; do
  cat >"$out/$mode.json" <<JSON
{"objects": [{"builtin": "mug"}, {"builtin": "can"}, {"builtin": "brick"}, {"builtin": "rock"}, {"builtin": "spool"}],
 "counts": {"images": $images, "views_per_scene": 4, "objects_per_scene": [5, 5]},
 "camera": {"preset": "lm"},
 "scene": {"placement": "room", "room": {}, "camera_distance": [600, 900], "elevation_deg": [35, 70]},
 "lights": {"environment_map": "bundled"}, "keypoints": {"n": 16, "k": 4}, "output": {"rgb": "png"}, "seed": 5,
 "render": {"appearance": "$mode", "samples": 64, "tone_curve": "standard"}}
JSON
  target/release/vapo-synth render "$out/$mode.json" --out "$out/$mode" 2>/dev/null
  python3 -c "import json; s=json.load(open('$out/$mode/job.json'))['last_run']; print(json.dumps({'mode': '$mode', 'adapter': s['adapter'], 'width': 640, 'height': 480, 'samples': 64, 'images_per_s': round(s['images'] / s['render_seconds'], 3)}))"
done
