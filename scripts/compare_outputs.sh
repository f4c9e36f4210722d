#!/usr/bin/env bash
# Outputs unchanged: build BASE (a commit) and the working tree, run the same jobs with each on this
# machine's adapter, and compare every output file (scripts/compare_outputs.py says how).
#
#   bash scripts/compare_outputs.sh BASE_COMMIT [WORK_DIR]
#
# Jobs: `demo`, examples/lm_pbr.json (skipped without ../shared/data), examples/webdataset.json
# (shards 0 and 7 of 8, via `batch`), and `label` (back-face and ray-traced) on a `fixture` dataset. The
# base binary is cached under target/compare-bin/<sha>/.
set -euo pipefail
cd "$(dirname "$0")/.."
base=${1:?usage: compare_outputs.sh BASE_COMMIT [WORK_DIR]}
work=${2:-$(mktemp -d /tmp/vapo-compare.XXXXXX)}
sha=$(git rev-parse "$base^{commit}")
cache="target/compare-bin/$sha"
if [[ ! -x $cache/vapo-synth ]]; then
  tree=$(mktemp -d /tmp/vapo-base.XXXXXX)
  git worktree add --detach "$tree" "$sha" >/dev/null
  # A target folder of its own, seeded with this one's dependency builds: only the crate itself is
  # rebuilt (its freshly checked-out sources are newer than every copied artifact). Sharing this
  # target folder would not do: both trees' crate artifacts have the same name, and cargo judges
  # them by file times.
  mkdir -p "$tree-target/debug"
  for d in deps build .fingerprint; do
    [[ -d target/debug/$d ]] && cp -a "target/debug/$d" "$tree-target/debug/"
  done
  (cd "$tree" && CARGO_TARGET_DIR="$tree-target" cargo build --quiet --bin vapo-synth)
  mkdir -p "$cache"
  cp "$tree-target/debug/vapo-synth" "$cache/"
  git worktree remove --force "$tree"
  rm -rf "$tree-target"
fi
cargo build --quiet --bin vapo-synth
mkdir -p "$work/bin-new"
cp target/debug/vapo-synth "$work/bin-new/"
run_jobs() { # $1 binary, $2 output root
  local bin=$1 out=$2
  rm -rf "$out" && mkdir -p "$out"
  "$bin" demo --out "$out/demo" >"$out/demo.log" 2>&1
  if [[ -d ../shared/data/lm/models ]]; then
    "$bin" render examples/lm_pbr.json --out "$out/lm_pbr" >"$out/lm_pbr.log" 2>&1
  else
    echo "note: ../shared/data absent, examples/lm_pbr.json skipped" >&2
  fi
  "$bin" batch examples/webdataset.json --out "$out/webdataset" --shards 0,7 >"$out/webdataset.log" 2>&1
  # `label` on a fixture dataset written by the NEW binary (the same input for both), once with the
  # back-face rule and once ray-traced into a second copy.
  cp -r "$fixture" "$out/label" && cp -r "$fixture" "$out/label_raytraced"
  "$bin" label --dataset "$out/label" --split train >"$out/label.log" 2>&1
  "$bin" label --dataset "$out/label_raytraced" --split train --visibility raytraced \
    >"$out/label_raytraced.log" 2>&1
}
fixture="$work/fixture"
rm -rf "$fixture"
"$work/bin-new/vapo-synth" fixture --out "$fixture" --scenes 2 --images 4 --objects 3 --seed 1 \
  >"$work/fixture.log" 2>&1
run_jobs "$PWD/$cache/vapo-synth" "$work/base"
run_jobs "$work/bin-new/vapo-synth" "$work/new"
py=python3
[[ -x .venv/bin/python ]] && py=.venv/bin/python  # numpy, from tests/python/requirements.txt
"$py" scripts/compare_outputs.py "$work/base" "$work/new"
