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
# The renderer's tests need a graphics adapter: Mesa's lavapipe (Vulkan) where there is no GPU. The JPEG
# encoder (libjpeg-turbo, built from source by the turbojpeg crate) needs cmake, and nasm for x86 SIMD.
packages=(mesa-vulkan-drivers libvulkan1 cmake nasm)
if ! dpkg -s "${packages[@]}" >/dev/null 2>&1; then
  if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -q "${packages[@]}" ||
      { apt-get update -q && apt-get install -y -q "${packages[@]}"; }
  else
    echo "note: not root: install ${packages[*]} (GPU tests need an adapter, the build needs cmake)" >&2
  fi
fi
if [[ ! -x .venv/bin/python ]]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
cargo test --all-targets
cargo test --doc
VAPO_BIN=target/debug/vapo-synth .venv/bin/python -m pytest -q tests/python
