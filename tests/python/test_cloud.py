"""The ``cloud`` extra against a real S3-compatible server (moto's, started here on loopback): what a
2-worker ``batch`` array wrote to ``s3://`` reads back without the server, through
``webdataset_pipeline("s3://...")`` and ``BopDataset("s3://...")``, equal to a local run's files; a
shard whose bytes were changed raises ShardIntegrityError while it streams; an incomplete shard (no
manifest) is not listed."""

import hashlib
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import REPO_ROOT, run_vapo

sys.path.insert(0, str(REPO_ROOT / "python"))

boto3 = pytest.importorskip("boto3")
pytest.importorskip("moto")
pytest.importorskip("s3fs")

from vapo_synth import BopDataset, ShardIntegrityError, webdataset_pipeline  # noqa: E402
from vapo_synth.cloud import complete_shards  # noqa: E402

SPEC = """{
  "objects": [{"builtin": "can"}, {"builtin": "spool"}],
  "counts": {"images": 8, "views_per_scene": 2, "objects_per_scene": [1, 2]},
  "camera": {"fx": 200, "fy": 200, "cx": 80, "cy": 60, "width": 160, "height": 120},
  "scene": {"camera_distance": [400, 550]},
  "keypoints": {"n": 64, "k": 8},
  "output": {"chunk_size": 2, "layout": "LAYOUT"},
  "seed": 9
}"""

CREDS = {"AWS_ACCESS_KEY_ID": "py-test-key", "AWS_SECRET_ACCESS_KEY": "py-test-secret", "AWS_REGION": "us-east-1"}


@pytest.fixture(scope="module")
def s3(tmp_path_factory):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = open(tmp_path_factory.mktemp("moto") / "moto.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
                            stdout=log, stderr=log)
    endpoint = f"http://127.0.0.1:{port}"
    t0 = time.monotonic()
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            assert time.monotonic() - t0 < 60, "moto did not start"
            time.sleep(0.1)
    old = {k: os.environ.get(k) for k in [*CREDS, "AWS_ENDPOINT_URL"]}
    os.environ.update(CREDS, AWS_ENDPOINT_URL=endpoint)
    client = boto3.client("s3", endpoint_url=endpoint, region_name="us-east-1")
    client.create_bucket(Bucket="array")
    yield endpoint, client
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    proc.kill()
    proc.wait()


def _env(endpoint):
    return {**os.environ, **CREDS, "AWS_ENDPOINT": endpoint, "AWS_ALLOW_HTTP": "true"}


def _local_and_array(vapo_bin, tmp_path, layout, url, endpoint):
    """The spec in ``layout``, one local ``batch`` run of it, and a 2-worker ``batch`` array into ``url``;
    returns the local output folder."""
    spec = tmp_path / f"{layout}.json"
    spec.write_text(SPEC.replace("LAYOUT", layout))
    local = tmp_path / "local"
    run_vapo(vapo_bin, "batch", spec, "--out", local)
    for w in ("0", "1"):
        p = subprocess.run([str(vapo_bin), "batch", str(spec), "--out", url, "--worker", w, "--workers", "2"],
                           capture_output=True, text=True, env=_env(endpoint), timeout=600)
        assert p.returncode == 0, p.stderr
    return local


def test_webdataset_pipeline_streams_a_batch_array_from_s3_verified(vapo_bin, s3, tmp_path):
    endpoint, client = s3
    local = _local_and_array(vapo_bin, tmp_path, "webdataset", "s3://array/wds", endpoint)

    shards = complete_shards("s3://array/wds")
    assert [m["shard"] for m in shards] == [0, 1, 2, 3]
    for m in shards:
        want = hashlib.sha256((local / m["tar"]).read_bytes()).hexdigest()
        assert m["tar_sha256"] == want

    local_samples = {s["__key__"]: s for s in webdataset_pipeline(sorted(str(p) for p in local.glob("shard-*.tar")))}
    got = list(webdataset_pipeline("s3://array/wds"))
    assert sorted(s["__key__"] for s in got) == sorted(local_samples)
    for s in got:
        ref = local_samples[s["__key__"]]
        assert s["__shard__"].startswith("shard-")
        assert np.array_equal(s["rgb"], ref["rgb"])
        assert np.array_equal(s["depth"], ref["depth"])
        assert s["gt"] == ref["gt"]
        assert np.array_equal(s["kp"]["v"], ref["kp"]["v"])

    # A shard changed in the store (same size; its last byte, in the tar's closing zero blocks, which a
    # tar reader does not look at): the stream raises at its end.
    key = "wds/shard-000001.tar"
    body = bytearray(client.get_object(Bucket="array", Key=key)["Body"].read())
    body[-1] ^= 0xFF
    client.put_object(Bucket="array", Key=key, Body=bytes(body))
    with pytest.raises(ShardIntegrityError):
        for _ in webdataset_pipeline("s3://array/wds"):
            pass
    # A shard without its manifest (an upload that did not finish) is not listed.
    client.delete_object(Bucket="array", Key="wds/manifests/shard-000003.json")
    assert [m["shard"] for m in complete_shards("s3://array/wds")] == [0, 1, 2]


def test_bop_dataset_reads_a_batch_array_from_s3(vapo_bin, s3, tmp_path):
    endpoint, _ = s3
    local = _local_and_array(vapo_bin, tmp_path, "bop", "s3://array/bop", endpoint)

    ref = BopDataset(local)
    ds = BopDataset("s3://array/bop", cache_dir=tmp_path / "cache")
    assert len(ds) == len(ref) == 8
    assert ds.scene_ids == ref.scene_ids == [0, 1, 2, 3]
    for i in range(len(ds)):
        a, b = ds[i], ref[i]
        assert (a["scene_id"], a["im_id"]) == (b["scene_id"], b["im_id"])
        for k in ("rgb", "depth", "mask_visib", "v", "importance", "keypoints_3d", "R", "t"):
            assert np.array_equal(a[k], b[k]), k
    # The cache holds the chunks exactly as the local run wrote them.
    for chunk in (local / "train_pbr").iterdir():
        for f in chunk.rglob("*"):
            if f.is_file():
                rel = f.relative_to(local)
                assert (tmp_path / "cache" / rel).read_bytes() == f.read_bytes(), rel
