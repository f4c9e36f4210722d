"""Shared helpers for the Python-side tests of vapo-synth.

The tests drive the compiled binary and check its outputs with numpy, networkx and PIL only.
    VAPO_BIN        path to the binary (default: <repo>/target/debug/vapo-synth). Tests skip when absent.
    VAPO_TEST_DATA  folder with the shared real test data (default: <repo>/../shared/data). Tests that
                    need it skip when absent.
Run with:  python -m pytest tests/python
"""

import os
import subprocess
from pathlib import Path

import pytest

# tests/python/conftest.py -> the repository root is two directories above this file's folder.
REPO_ROOT = Path(__file__).resolve().parents[2]


def pytest_configure(config):
    """Registers the markers the tests use (so that `-m "not slow"` works without an unknown-mark warning)."""
    config.addinivalue_line("markers", "slow: a long-running test (e.g. a package install); deselect with -m 'not slow'")


# Generous: a debug build prepares object cards (FPS, k-NN, a dense N x N inverse) unoptimised.
COMMAND_TIMEOUT_S = 600


def binary_path():
    """Where the vapo-synth binary should be (VAPO_BIN, relative paths against the cwd, then the repo)."""
    env = os.environ.get("VAPO_BIN")
    if env:
        p = Path(env)
        if not p.is_absolute() and not p.exists():
            p = REPO_ROOT / p
        return p
    exe = "vapo-synth.exe" if os.name == "nt" else "vapo-synth"
    return REPO_ROOT / "target" / "debug" / exe


@pytest.fixture(scope="session")
def vapo_bin():
    """The binary's path; skips the test with a clear message when it is not built."""
    p = binary_path()
    if not (p.is_file() and os.access(p, os.X_OK)):
        pytest.skip(f"vapo-synth binary not found at {p}: run `cargo build` or set VAPO_BIN")
    return p


def run_vapo(vapo_bin, *args, timeout=COMMAND_TIMEOUT_S):
    """Run `vapo_bin args...`; fails the test with the command's output when it exits non-zero."""
    cmd = [str(vapo_bin), *map(str, args)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"`{' '.join(cmd)}` did not finish within {timeout} s")
    if proc.returncode != 0:
        pytest.fail(
            f"`{' '.join(cmd)}` exited with {proc.returncode}\n"
            f"--- stdout ---\n{proc.stdout}\n--- stderr ---\n{proc.stderr}"
        )
    return proc


def shared_data_path():
    """The shared real-data folder (VAPO_TEST_DATA, else <repo>/../shared/data)."""
    env = os.environ.get("VAPO_TEST_DATA")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def test_data_dir():
    """The shared real-data folder; skips with a message when it is absent."""
    p = shared_data_path()
    if not p.is_dir():
        pytest.skip(f"shared test data not found at {p} (set VAPO_TEST_DATA to enable this test)")
    return p


@pytest.fixture(scope="session")
def vapo(vapo_bin):
    """A runner: `vapo("label", "--dataset", root)` runs the binary (skipping when it is not built)."""

    def run(*args, timeout=COMMAND_TIMEOUT_S):
        return run_vapo(vapo_bin, *args, timeout=timeout)

    return run


def render_once(vapo, tmp_path_factory, name, spec):
    """Renders `spec` (a dict) with `vapo-synth render` into a fresh temporary folder; returns the output."""
    import json

    d = tmp_path_factory.mktemp(name)
    path = d / "spec.json"
    path.write_text(json.dumps(spec))
    out = d / "out"
    vapo("render", path, "--out", out)
    return out
