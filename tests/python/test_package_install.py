"""The Python package installs into a fresh virtual environment from `python/` (`pip install ./python`)
with only its required dependencies (numpy and pillow), and `vapo_synth.__version__` equals the binary's
`--version` (the package is versioned with the binary). Needs PyPI (or a wheel mirror pip is configured
for): skips with a message when pip cannot reach an index.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]

# pip's messages when it cannot reach an index (no network, no proxy, DNS failure).
OFFLINE_MARKERS = (
    "Temporary failure in name resolution",
    "Failed to establish a new connection",
    "Network is unreachable",
    "No matching distribution found",
    "Could not find a version that satisfies the requirement",
    "ProxyError",
    "Connection refused",
    "Read timed out",
)


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=900, **kw)


@pytest.mark.slow
def test_the_package_installs_into_a_fresh_venv_with_only_numpy_and_pillow(vapo_bin, tmp_path):
    src = REPO_ROOT / "python"
    assert (src / "pyproject.toml").is_file(), "python/pyproject.toml is missing"
    # A copy, so that the build's egg-info and build/ folders never land in the repository.
    pkg = tmp_path / "src"
    shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info", "dist"))
    venv = tmp_path / "venv"
    made = run([sys.executable, "-m", "venv", venv])
    assert made.returncode == 0, made.stderr
    py = venv / "bin" / "python"
    install = run([py, "-m", "pip", "install", "--disable-pip-version-check", "--no-input", pkg], cwd=tmp_path)
    if install.returncode != 0:
        out = install.stdout + install.stderr
        if any(m in out for m in OFFLINE_MARKERS):
            pytest.skip(f"pip cannot reach a package index: {out.strip().splitlines()[-1]}")
        pytest.fail(f"pip install ./python failed:\n{out[-4000:]}")

    listed = run([py, "-m", "pip", "list", "--format", "json", "--disable-pip-version-check"])
    assert listed.returncode == 0, listed.stderr
    names = {p["name"].lower().replace("_", "-") for p in json.loads(listed.stdout)}
    # pip (and, before Python 3.12, setuptools) come with every venv.
    assert names - {"pip", "setuptools", "wheel"} == {"vapo-synth", "numpy", "pillow"}, names

    probe = r"""
import importlib.metadata as md, importlib.util, json, sys
import vapo_synth
from vapo_synth import Client, BopDataset, webdataset_pipeline, decode_depth_png
reqs = [r for r in (md.requires("vapo-synth") or []) if "extra ==" not in r]
try:
    webdataset_pipeline("http://127.0.0.1:1/v1/jobs/j/shards/0")
    missing_message = None
except ImportError as e:
    missing_message = str(e)
print(json.dumps({
    "version": vapo_synth.__version__,
    "dist_version": md.version("vapo-synth"),
    "file": vapo_synth.__file__,
    "requires": reqs,
    "optional_present": [m for m in ("webdataset", "torch", "OpenEXR", "tqdm", "requests")
                         if importlib.util.find_spec(m) is not None],
    "missing_message": missing_message,
}))
"""
    # Run outside the repository, so that only the installed package can be imported.
    res = run([py, "-c", probe], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert Path(info["file"]).resolve().is_relative_to(venv.resolve()), info["file"]
    binary = run([vapo_bin, "--version"])
    assert binary.returncode == 0
    binary_version = binary.stdout.split()[-1]
    assert info["version"] == info["dist_version"] == binary_version, (info, binary.stdout)
    assert sorted(r.split(">")[0].split("=")[0].split("<")[0].strip().lower() for r in info["requires"]) == [
        "numpy",
        "pillow",
    ], info["requires"]
    assert info["optional_present"] == [], info["optional_present"]
    assert 'pip install "vapo-synth[webdataset]"' in (info["missing_message"] or ""), info
