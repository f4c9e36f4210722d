#!/usr/bin/env bash
# The whole test suite, on a fresh machine: Rust unit and integration tests (the real binary on temp
# folders), then the Python tests (numpy, networkx, PIL) against the built binary.
# Tests that use ../shared/data (or $VAPO_TEST_DATA) skip with a message when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v cargo >/dev/null; then
  echo "cargo not found: install Rust (https://rustup.rs) first" >&2
  exit 1
fi
# The renderer's tests need a graphics adapter: Mesa's lavapipe (Vulkan) where there is no GPU.
if ! dpkg -s mesa-vulkan-drivers libvulkan1 >/dev/null 2>&1; then
  if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -q mesa-vulkan-drivers libvulkan1 ||
      { apt-get update -q && apt-get install -y -q mesa-vulkan-drivers libvulkan1; }
  else
    echo "note: mesa-vulkan-drivers/libvulkan1 not installed and not root: the GPU tests need an adapter" >&2
  fi
fi
if [[ ! -x .venv/bin/python ]]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
cargo test --all-targets
cargo test --doc
VAPO_BIN=target/debug/vapo-synth .venv/bin/python -m pytest -q tests/python
