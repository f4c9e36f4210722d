"""`schemathesis --checks all` against the running service's generated `/openapi.json`: no 5xx, every
status code documented, every response body and content type as the schema says, every schema-valid
request accepted and every schema-violating one rejected. A real job is submitted and finished first, so
listings and job ids have something to return. The rules JSON Schema cannot state are applied to
generated bodies by the one hook `schemathesis_hooks.py` (beside this file).

`use_after_free` is the one check left out: it assumes a 2xx DELETE removes the resource, while
`DELETE /v1/jobs/{id}` cancels a job whose record and complete shards stay readable by design (docs/http-api.md:
the API table); `?purge=true` is the DELETE that removes, and a purged job answers 404.
"""

import json
import os
import subprocess
import sys
import threading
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
        # Small limits (stated in the generated document) keep the jobs schemathesis gets accepted
        # cheap for the worker: at most 2 images of at most 640 x 480 (the presets' size), path traced
        # with at most 4 samples of 80 x 60 pixels' worth.
        [
            str(vapo_bin), "serve", "--data", str(tmp_path / "data"), "--addr", "127.0.0.1:0",
            "--max-images", "2", "--max-pixels", str(640 * 480), "--min-free-mb", "1",
            "--max-path-work", str(4 * 80 * 60),
        ],
        stderr=subprocess.PIPE,
        text=True,
        env={"VAPO_TOKENS": "tok", "PATH": "/usr/bin:/bin"},
    )
    try:
        line = proc.stderr.readline()
        assert line.startswith("listening on http://"), line
        # The server logs every request on stderr: keep reading it so it never blocks on a full pipe.
        threading.Thread(target=lambda: [None for _ in proc.stderr], daemon=True).start()
        base = line.strip().removeprefix("listening on ")
        status, job = call(base, "POST", "/v1/jobs", json.dumps(SPEC).encode())
        assert status == 201
        deadline = time.time() + 300
        while call(base, "GET", f"/v1/jobs/{job['id']}")[1]["state"] != "done":
            assert time.time() < deadline, "the job did not finish"
            time.sleep(0.2)
        # The token reaches schemathesis through its config file and the environment, never its argv.
        # A `Range` header is schema-valid whatever the file's size; past its end the server answers 416
        # Range Not Satisfiable (RFC 9110), which positive_data_acceptance must accept as well.
        (tmp_path / "schemathesis.toml").write_text(
            'headers = { Authorization = "Bearer ${VAPO_TEST_TOKEN}" }\n'
            "[checks.positive_data_acceptance]\n"
            'expected-statuses = ["2xx", "3xx", "401", "403", "404", "409", "416", "429", "5xx"]\n'
        )
        run = subprocess.run(
            [
                str(cli), "run", base + "/openapi.json",
                "--checks", "all",
                "--exclude-checks", "use_after_free",
                "-n", "40",
                "--seed", "1",
                "--request-timeout", "30",
            ],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=tmp_path,  # schemathesis keeps a cache folder (and reads its config) here
            env=dict(
                os.environ,
                PYTHONPATH=str(Path(__file__).parent),
                SCHEMATHESIS_HOOKS="schemathesis_hooks",
                VAPO_TEST_TOKEN="tok",
            ),
        )
        assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-2000:]
        assert "passed" in run.stdout
    finally:
        proc.kill()
        proc.wait()
