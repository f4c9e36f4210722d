"""The Python package's HTTP client (python/vapo_synth/client.py) against the real `serve` on loopback
(docs/http-api.md): submit, wait with a progress bar, download with a resume after a cut connection
(a TCP proxy in the test closes the first shard download after a few KB), sha256 of every file equal to
the listing and to the server's own files, a second download that skips everything, a BOP job unpacked
into a dataset root, uploads, the visibility report with a 429 retried after `Retry-After`, cancel,
paging, and errors carrying the server's code, message and field. The token is checked to be in no URL
the client requested (the proxy's request lines, the server's request log) and in no process's argument
list (/proc/*/cmdline, scanned all through the module, and the test's own commands).
"""

import hashlib
import json
import re
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / "python"))

from vapo_synth.client import Client  # noqa: E402
from vapo_synth.errors import ApiError, JobError, ShardIntegrityError  # noqa: E402
from vapo_server import CAMERA, POISON_SEED, new_token, serve_behind_proxy  # noqa: E402

# Tiny specs (80 x 60, 32 keypoints): each job renders in a second or two on lavapipe.
SPEC_WDS = {
    "objects": [{"builtin": "mug"}, {"builtin": "can"}],
    "counts": {"images": 8, "views_per_scene": 2, "objects_per_scene": [1, 2]},
    "camera": CAMERA,
    "keypoints": {"n": 32, "k": 4},
    "output": {"layout": "webdataset", "chunk_size": 2},
    "seed": 3,
}
SPEC_BOP = {
    "objects": [{"builtin": "mug"}, {"builtin": "can"}],
    "counts": {"images": 4, "views_per_scene": 2, "objects_per_scene": [1, 2]},
    "camera": CAMERA,
    "keypoints": {"n": 32, "k": 4},
    "output": {"layout": "bop", "chunk_size": 2},
    "seed": 4,
}
SPEC_ONE_SHARD = dict(SPEC_WDS, counts=dict(SPEC_WDS["counts"], images=2), seed=9)


# -- harness (Server, Proxy and serve_behind_proxy are in vapo_server.py) -----------------------------


class CmdlineScanner(threading.Thread):
    """Reads every /proc/*/cmdline over and over while the tests run and records any that holds the
    needle."""

    def __init__(self, needle: str):
        super().__init__(daemon=True)
        self.needle = needle.encode()
        self.hits = []
        self.scans = 0
        self.processes_seen = set()
        self.stop = threading.Event()

    def run(self):
        while not self.stop.is_set():
            for d in Path("/proc").iterdir():
                if not d.name.isdigit():
                    continue
                try:
                    cmd = (d / "cmdline").read_bytes()
                except OSError:
                    continue
                self.processes_seen.add(d.name)
                if self.needle in cmd:
                    self.hits.append((d.name, cmd))
            self.scans += 1
            self.stop.wait(0.02)


def sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# -- fixtures -----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def env(vapo_bin, tmp_path_factory):
    """A server with a models root (for reports), a proxy in front of it, the client (through the
    proxy), and a /proc scanner looking for the token."""
    if not Path("/proc/self/cmdline").exists():
        pytest.skip("needs /proc to check process argument lists")
    tmp = tmp_path_factory.mktemp("pkg_client")
    token = new_token()
    scanner = CmdlineScanner(token)
    scanner.start()
    # A models folder for reports: the BOP output of a tiny render (models/ with PLYs and models_info).
    roots = tmp / "roots"
    spec_path = tmp / "models_spec.json"
    spec_path.write_text(json.dumps(dict(SPEC_BOP, counts=dict(SPEC_BOP["counts"], images=2))))
    render_cmd = [str(vapo_bin), "render", str(spec_path), "--out", str(roots / "ds")]
    subprocess.run(render_cmd, check=True, capture_output=True, timeout=600)
    with serve_behind_proxy(
        vapo_bin, tmp / "data", token, "--models-root", roots, "--max-concurrent-reports", 1
    ) as (server, proxy):
        client = Client(proxy.url, token=token)
        ns = type("Env", (), {})()
        ns.tmp, ns.token, ns.server, ns.proxy, ns.client, ns.scanner = tmp, token, server, proxy, client, scanner
        ns.commands = [render_cmd, server.cmd]
        ns.models = roots / "ds" / "models"
        ns.vapo_bin = vapo_bin
        try:
            yield ns
        finally:
            scanner.stop.set()


@pytest.fixture(scope="module")
def wds_job(env):
    """A finished webdataset job of 8 images in 4 shards."""
    return env.client.submit(SPEC_WDS).wait(progress=False, timeout=300)


def job_dir(env, job):
    return env.server.data / "jobs" / job.id


# -- tests --------------------------------------------------------------------------------------------


def test_submit_wait_shows_progress_and_the_listing_matches_the_server_files(env, capsys):
    job = env.client.submit(SPEC_WDS)
    assert job.state == "queued" and job.id
    assert job.wait(progress=True, timeout=300, poll_s=0.1) is job
    assert job.state == "done"
    err = capsys.readouterr().err
    assert f"job {job.id}" in err and "8/8 images" in err, err[-500:]
    shards = job.shards()
    assert [s["n"] for s in shards] == [0, 1, 2, 3]
    assert [s["name"] for s in shards] == [f"shard-{n:06d}.tar" for n in range(4)]
    for s in shards:
        assert s["url"] == f"{env.proxy.url}/v1/jobs/{job.id}/shards/{s['n']}"
        on_disk = job_dir(env, job) / s["name"]
        assert s["size"] == on_disk.stat().st_size and s["sha256"] == sha256(on_disk)
    paths = [f["path"] for f in job.files()]
    assert paths == sorted(paths)
    for required in ("camera.json", "job.json", "key_to_shard.json", "models/models_info.json"):
        assert required in paths, paths
    assert any(p.startswith("models_kp/") for p in paths)
    assert [f"manifests/shard-{n:06d}.json" for n in range(4)] == [p for p in paths if p.startswith("manifests/")]
    assert env.client.job(job.id).state == "done"


def test_download_resumes_after_a_cut_connection_and_skips_complete_files(env, wds_job):
    out = env.tmp / "dl"
    proxy = env.proxy
    # The first shard's download and a mesh file's are cut after 4 KB.
    proxy.cut_pattern = r"^GET /v1/jobs/[^/]+/(shards/\d+|files/models/obj_000001\.ply) "
    proxy.cut_after, proxy.cuts = 4096, 2
    before = len(proxy.heads)
    result = wds_job.download(out)
    assert proxy.cuts == 0 and len(proxy.cut_done) == 2, "the proxy did not cut the downloads"
    heads = proxy.heads[before:]
    for cut_line in proxy.cut_done:
        again = [h for h in heads if h.split("\r\n", 1)[0] == cut_line]
        assert len(again) == 2, heads
        m = re.search(r"(?im)^range: bytes=(\d+)-\r?$", again[1])
        assert m and 0 < int(m.group(1)) < 4096, again[1]
        assert not re.search(r"(?im)^range:", again[0])
    cut_path = proxy.cut_done[1].split(" ")[1]
    assert proxy.cut_done[0].split(" ")[1] == f"/v1/jobs/{wds_job.id}/files/models/obj_000001.ply"
    # Everything is there, complete, with the listing's sha256 and the server's bytes.
    listing = {f["path"]: f for f in wds_job.files()}
    listing.update({s["name"]: s for s in wds_job.shards()})
    assert sorted(result["downloaded"]) == sorted(listing) and result["skipped"] == []
    got = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert got == sorted(listing), "extra or missing files (a .part left behind?)"
    for rel, entry in listing.items():
        assert (out / rel).stat().st_size == entry["size"], rel
        assert sha256(out / rel) == entry["sha256"], rel
        assert (out / rel).read_bytes() == (job_dir(env, wds_job) / rel).read_bytes(), rel
    assert re.fullmatch(rf"/v1/jobs/{wds_job.id}/shards/\d", cut_path), cut_path
    # A second download skips every file: only the listings are requested.
    before = len(proxy.heads)
    result = wds_job.download(out)
    assert result["downloaded"] == [] and sorted(result["skipped"]) == sorted(listing)
    lines = [h.split("\r\n", 1)[0] for h in proxy.heads[before:]]
    assert all(re.match(rf"^GET /v1/jobs/{wds_job.id}(/shards|/files)? HTTP", x) for x in lines), lines


def test_a_part_left_by_a_broken_download_is_resumed_by_the_next_call(env, wds_job):
    out = env.tmp / "dl_part"
    proxy = env.proxy
    shard = wds_job.shards()[2]
    proxy.cut_pattern, proxy.cut_after, proxy.cuts = rf"^GET /v1/jobs/[^/]+/shards/2 ", 6000, 1
    with pytest.raises(ConnectionError, match="call download\\(\\) again"):
        wds_job.download(out, files=False, retries=0)
    part = out / (shard["name"] + ".part")
    assert part.is_file() and 0 < part.stat().st_size < shard["size"]
    have = part.stat().st_size
    assert not (out / shard["name"]).exists()
    before = len(proxy.heads)
    result = wds_job.download(out, files=False)
    assert shard["name"] in result["downloaded"]
    resumed = [h for h in proxy.heads[before:] if h.startswith("GET /v1/jobs/") and "/shards/2 " in h]
    assert len(resumed) == 1 and re.search(rf"(?im)^range: bytes={have}-\r?$", resumed[0]), resumed
    assert not part.exists()
    assert sha256(out / shard["name"]) == shard["sha256"]


def test_a_corrupt_file_raises_shard_integrity_error_and_leaves_no_part(env):
    job = env.client.submit(SPEC_ONE_SHARD).wait(progress=False, timeout=300)
    (shard,) = job.shards()
    served = job_dir(env, job) / shard["name"]
    data = bytearray(served.read_bytes())
    data[len(data) // 2] ^= 0xFF
    served.write_bytes(bytes(data))
    out = env.tmp / "dl_corrupt"
    with pytest.raises(ShardIntegrityError) as e:
        job.download(out, files=False)
    assert e.value.name == shard["name"] and e.value.expected == shard["sha256"]
    assert e.value.actual == hashlib.sha256(bytes(data)).hexdigest()
    assert not (out / shard["name"]).exists() and not (out / (shard["name"] + ".part")).exists()


def test_a_bop_job_downloads_into_a_dataset_root(env):
    job = env.client.submit(SPEC_BOP)
    out = env.tmp / "bop_root"
    result = job.download(out, extract=True)  # waits for the job first
    assert job.state == "done"
    assert sorted(result["extracted"]) == ["tars/train_pbr_000000.tar", "tars/train_pbr_000001.tar"]
    served = job_dir(env, job)

    # The extracted chunks equal the server's chunk folders file for file.
    def files_under(root, chunk):
        return sorted(p.relative_to(root).as_posix() for p in (root / "train_pbr" / chunk).rglob("*") if p.is_file())

    for chunk in ("000000", "000001"):
        want, got = files_under(served, chunk), files_under(out, chunk)
        assert got == want and want
        for rel in want:
            assert (out / rel).read_bytes() == (served / rel).read_bytes(), rel
    for rel in ("camera.json", "models/models_info.json", "models_kp/obj_000001.npz", "models/obj_000001.ply"):
        assert (out / rel).read_bytes() == (served / rel).read_bytes(), rel
    # Unpacking again finds everything in place.
    assert job.download(out, extract=True)["extracted"] == []
    if not (REPO_ROOT / "python" / "vapo_synth" / "bop.py").exists():
        pytest.skip("vapo_synth/bop.py (BopDataset) is not written yet")
    from vapo_synth.bop import BopDataset

    ds = BopDataset(out, "train_pbr")
    assert len(ds) == 4
    item = ds[3]
    scene = out / "train_pbr" / "000001"
    gt = json.loads((scene / "scene_gt.json").read_text())["1"]
    assert [int(x) for x in item["obj_id"]] == [g["obj_id"] for g in gt]
    assert (item["rgb"] == np.array(Image.open(scene / "rgb" / "000001.jpg"))).all()


def test_errors_carry_the_servers_code_message_and_field(env):
    def raw(method, path, body=None, token=env.token):
        """The server's own answer, read without the client."""
        req = urllib.request.Request(env.server.url + path, data=body, method=method)
        req.add_header("Authorization", f"Bearer {token}")
        req.add_header("Content-Type", "application/json")
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    cases = []
    wrong = Client(env.proxy.url, token="not-the-token")
    with pytest.raises(ApiError) as e:
        wrong.jobs()
    cases.append((e.value, raw("GET", "/v1/jobs", token="not-the-token"), 401, "unauthorized"))
    with pytest.raises(ApiError) as e:
        env.client.job("j999999-00000000")
    cases.append((e.value, raw("GET", "/v1/jobs/j999999-00000000"), 404, "not_found"))
    bad = dict(SPEC_WDS, counts=dict(SPEC_WDS["counts"], images=0))
    with pytest.raises(ApiError) as e:
        env.client.submit(bad)
    cases.append((e.value, raw("POST", "/v1/jobs", json.dumps(bad).encode()), 422, "invalid"))
    spec_file = env.tmp / "unknown_field.json"
    spec_file.write_text(json.dumps(dict(SPEC_WDS, bogus=1)))
    with pytest.raises(ApiError) as e:
        env.client.submit(spec_file)
    cases.append((e.value, raw("POST", "/v1/jobs", spec_file.read_bytes()), 422, "invalid"))
    for err, (status, body), want_status, want_code in cases:
        assert err.status == status == want_status
        assert err.code == body["code"] == want_code
        assert err.error == body["error"] and err.error
        assert err.field == body.get("field")
        assert err.request_id and err.request_id.startswith("req-")
        assert err.code in str(err) and err.error in str(err)
    assert cases[2][0].field == "counts.images", cases[2][0]
    assert cases[3][0].field == "bogus"
    assert cases[0][0].field is None
    with pytest.raises(ValueError, match="token is not sent there"):
        env.client.open("GET", f"http://127.0.0.2:{env.proxy.port}/v1/jobs")
    # The request id is the one the server logged for that request.
    rid = cases[1][0].request_id
    logged = env.server.requests_until(lambda rs: any(r["request_id"] == rid for r in rs))
    assert {r["request_id"]: r for r in logged}[rid]["status"] == 404


def test_cancel_wait_and_paging(env, wds_job):
    first = env.client.submit(dict(SPEC_WDS, counts=dict(SPEC_WDS["counts"], images=16), seed=11))
    second = env.client.submit(dict(SPEC_WDS, seed=12))
    assert second.cancel().state == "cancelled"  # queued behind `first`: never starts
    try:
        assert first.cancel().state == "cancelled"
    except ApiError as e:  # it finished first
        assert e.status == 409
    with pytest.raises(JobError) as e:
        second.wait(progress=False, timeout=60)
    assert e.value.state == "cancelled" and e.value.job_id == second.id
    assert second.shards() == []
    with pytest.raises(ApiError) as e:
        wds_job.cancel()
    assert e.value.status == 409 and e.value.code == "conflict"
    failed = env.client.submit(dict(SPEC_ONE_SHARD, seed=POISON_SEED))
    with pytest.raises(JobError) as e:
        failed.wait(progress=False, timeout=300, poll_s=0.1)
    assert e.value.state == "failed" and "poison" in e.value.error and failed.state == "failed"
    # jobs() follows the `next` pages: one job per page gives every job in submission order.
    every = env.client.jobs(page_size=1)
    ids = [j.id for j in every]
    assert ids == [j.id for j in env.client.jobs()]
    assert ids.index(wds_job.id) < ids.index(first.id) < ids.index(second.id)
    def pages_of(reqs):
        return [r for r in reqs if r["path"] == "/v1/jobs" and r["method"] == "GET"]

    pages = pages_of(env.server.requests_until(lambda rs: len(pages_of(rs)) >= len(ids)))
    assert len(pages) >= len(ids)


def test_upload_a_mesh_file_and_a_folder_bundle(env):
    mesh = env.models / "obj_000002.ply"
    one = env.client.upload_object(mesh)
    assert re.fullmatch(r"o[0-9a-f]{16}", one["id"]) and one["use"] == {"object": one["id"], "obj_id": 1}
    assert env.client.upload_object(mesh)["id"] == one["id"]  # the same content: the same id
    folder = env.tmp / "bundle"
    folder.mkdir()
    (folder / "mesh.ply").write_bytes(mesh.read_bytes())
    bundle = env.client.upload_object(folder)
    assert re.fullmatch(r"o[0-9a-f]{16}", bundle["id"])
    uploads = [r for r in env.server.requests_until(lambda rs: sum(r["path"] == "/v1/objects" for r in rs) >= 3)
               if r["path"] == "/v1/objects"]
    assert [r["status"] for r in uploads[-3:]] == [201, 200, 201 if bundle["id"] != one["id"] else 200]
    lines = [x for x in env.proxy.request_lines() if x.startswith("POST /v1/objects")]
    assert lines[-3].startswith("POST /v1/objects?filename=obj_000002.ply ")
    assert lines[-1].startswith("POST /v1/objects HTTP")
    with pytest.raises(ApiError) as e:
        env.client.upload_object(b"not a tar")
    assert e.value.status == 422 and e.value.field == "(body)"
    job = env.client.submit(
        dict(
            SPEC_ONE_SHARD,
            objects=[{"object": one["id"], "obj_id": 1}],
            counts=dict(SPEC_ONE_SHARD["counts"], objects_per_scene=[1, 1]),
            seed=21,
        )
    ).wait(progress=False, timeout=300)
    assert job.state == "done"


def test_visibility_report_is_retried_after_429(env):
    """With --max-concurrent-reports 1, a report asked while a heavier one runs gets 429 and
    Retry-After; the client waits and gets it. Its JSON equals the CLI's report for the same options."""
    heavy = urllib.request.Request(
        env.server.url + "/v1/reports/visibility",
        data=json.dumps({"models": str(env.models), "views": 64, "n": 1024}).encode(),
        method="POST",
    )
    heavy.add_header("Authorization", f"Bearer {env.token}")
    heavy.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(heavy, timeout=60) as r:
        assert r.status == 202
    impatient = Client(env.proxy.url, token=env.token, retries=0)
    with pytest.raises(ApiError) as e:
        impatient.visibility_report(env.models, views=2, n=32)
    assert e.value.status == 429 and e.value.code == "busy" and e.value.retry_after == 2
    report = env.client.visibility_report(env.models, views=2, n=32, timeout=300, poll_s=0.1)
    def posts_of(reqs):
        return [r for r in reqs if r["path"] == "/v1/reports/visibility"]

    posts = posts_of(env.server.requests_until(lambda rs: posts_of(rs) and posts_of(rs)[-1]["status"] != 429))
    assert [r["status"] for r in posts][:3] == [202, 429, 429] and posts[-1]["status"] in (200, 202), posts
    cli_out = env.tmp / "cli_report"
    cmd = [str(env.vapo_bin), "report", "visibility", "--models", str(env.models), "--views", "2",
           "--n", "32", "--out", str(cli_out)]
    env.commands.append(cmd)
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    assert report == json.loads((cli_out / "report.json").read_text())
    md = env.client.visibility_report(env.models, views=2, n=32, format="md")
    assert md == (cli_out / "report.md").read_text()
    with pytest.raises(ApiError) as e:
        env.client.visibility_report(env.tmp)  # a folder outside the --models-root folders
    assert e.value.status == 403 and e.value.code == "forbidden" and e.value.field == "models"


def test_the_token_is_in_no_url_and_no_process_argument_list(env):
    """Runs last: every request of this module went through the proxy or the raw helpers."""
    time.sleep(0.2)
    env.scanner.stop.set()
    env.scanner.join(timeout=5)
    assert env.scanner.scans > 10 and len(env.scanner.processes_seen) > 1
    assert env.scanner.hits == [], f"the token was in a process's arguments: {env.scanner.hits[:3]}"
    for cmd in env.commands:
        assert not any(env.token in str(a) for a in cmd), cmd
    heads = env.proxy.heads
    assert len(heads) > 50
    for head in heads:
        request_line, *headers = head.split("\r\n")
        assert env.token not in request_line, request_line
        for h in headers:
            if env.token in h:
                assert h == f"Authorization: Bearer {env.token}", h
    for head in heads:
        assert f"Authorization: Bearer {env.token}" in head or "Authorization: Bearer not-the-token" in head
    logged = env.server.requests_until(lambda rs: len(rs) >= len(heads))
    assert len(logged) >= len(heads)
    assert all(env.token not in line for line in env.server.lines)
    assert {r["path"] for r in logged} >= {"/v1/jobs", "/v1/objects", "/v1/reports/visibility"}
    assert env.token not in repr(env.client)
