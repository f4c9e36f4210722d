"""`schemathesis` against the running service's `/openapi.json`: no 5xx, every status code documented,
every response body and content type as the schema says. A real job is submitted and finished first, so
listings and job ids have something to return.
"""

import json
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

SPEC = {
    "objects": [{"builtin": "mug"}],
    "counts": {"images": 2, "views_per_scene": 2, "objects_per_scene": [1, 1]},
    "camera": {"fx": 150, "fy": 150, "cx": 40, "cy": 30, "width": 80, "height": 60},
    "keypoints": {"n": 32, "k": 4},
    "output": {"layout": "webdataset"},
}


def call(base, method, path, body=None):
    req = urllib.request.Request(base + path, method=method, data=body)
    req.add_header("Authorization", "Bearer tok")
    req.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(req, timeout=60) as r:
        return r.status, json.loads(r.read())


def test_schemathesis_finds_no_server_error_and_no_schema_violation(vapo_bin, tmp_path):
    cli = Path(sys.executable).parent / "schemathesis"
    if not cli.exists():
        pytest.skip("schemathesis is not installed in this Python (tests/python/requirements.txt)")
    proc = subprocess.Popen(
        [str(vapo_bin), "serve", "--data", str(tmp_path / "data"), "--addr", "127.0.0.1:0"],
        stderr=subprocess.PIPE,
        text=True,
        env={"VAPO_TOKENS": "tok", "PATH": "/usr/bin:/bin"},
    )
    try:
        line = proc.stderr.readline()
        assert line.startswith("listening on http://"), line
        base = line.strip().removeprefix("listening on ")
        status, job = call(base, "POST", "/v1/jobs", json.dumps(SPEC).encode())
        assert status == 201
        deadline = time.time() + 300
        while call(base, "GET", f"/v1/jobs/{job['id']}")[1]["state"] != "done":
            assert time.time() < deadline, "the job did not finish"
            time.sleep(0.2)
        run = subprocess.run(
            [
                str(cli), "run", base + "/openapi.json",
                "-H", "Authorization: Bearer tok",
                "-c", "not_a_server_error,status_code_conformance,content_type_conformance,"
                "response_schema_conformance",
                "-n", "40",
                "--seed", "1",
            ],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=tmp_path,  # schemathesis keeps a cache folder in its working directory
        )
        assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-2000:]
        assert "passed" in run.stdout
    finally:
        proc.kill()
        proc.wait()
