"""`report recon` against an independent Chamfer computation (trimesh surface samples + scipy cKDTree,
the peer script bench/peers/chamfer_trimesh.py), on sets written by `recon-fixture` from a torus, in
both manifest forms (explicit transforms and the wonder3d preset). The two sides draw different random
samples, so their values agree to sampling noise, not bit for bit.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from test_demo_dataset import torus_ply

REPO = Path(__file__).resolve().parents[2]


def peer(set_json, cad):
    out = subprocess.run([sys.executable, REPO / "bench/peers/chamfer_trimesh.py", set_json, cad],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


@pytest.mark.parametrize("wonder3d", [False, True])
def test_report_recon_agrees_with_trimesh_and_scipy(vapo, tmp_path, wonder3d):
    cad = tmp_path / "torus.ply"
    torus_ply(cad, nu=96, nv=48)
    args = ["recon-fixture", "--mesh", cad, "--views", "6", "--corrupt", "0.1", "--out", tmp_path / "set"]
    vapo(*(args + (["--wonder3d"] if wonder3d else [])))
    vapo("report", "recon", "--set", tmp_path / "set" / "set.json", "--cad", cad, "--out", tmp_path / "rep")
    ours = json.loads((tmp_path / "rep" / "report_recon.json").read_text())
    theirs = peer(tmp_path / "set" / "set.json", cad)
    assert abs(ours["cad_diameter"] - theirs["cad_diameter"]) < 1e-6
    mine = [v["chamfer_percent"] for v in ours["views"]]
    for a, b in zip(mine, theirs["views_percent"], strict=True):
        assert abs(a - b) < 0.05 * b, (mine, theirs["views_percent"])
    assert abs(ours["sampling_floor_percent"] - theirs["sampling_floor_percent"]) < 0.1 * theirs["sampling_floor_percent"]
    # The corruption shows, and the combined visible parts are better than every single view.
    assert min(mine) > 2 * ours["sampling_floor_percent"]
    assert ours["combined"]["chamfer_percent"] < min(mine)
