"""`webdataset_pipeline` (python/vapo_synth/streaming.py) against the real `serve` on loopback: a job's
shards are streamed through the opener the package registers with webdataset (sha256 checked while
streaming), also from a job still queued and running (complete shards first, then each as it completes),
and every decoded sample equals the BOP layout of the same spec rendered by `vapo-synth render` (rgb,
depth in mm, masks, poses, labels); split by node and worker, shuffled, resumed after a cut connection;
a corrupted shard raises ShardIntegrityError, a BOP job and a failed job are refused clearly.
"""

import json
import re
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

wds = pytest.importorskip("webdataset")

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / "python"))

from vapo_synth import streaming  # noqa: E402
from vapo_synth.client import Client  # noqa: E402
from vapo_synth.errors import JobError, ShardIntegrityError  # noqa: E402
from vapo_synth.streaming import open_shard, shard_url, webdataset_pipeline  # noqa: E402
from vapo_server import CAMERA, POISON_SEED, new_token, serve_behind_proxy  # noqa: E402

# 12 images in 6 shards of 2 (80 x 60, 32 keypoints), with a distractor, so that shards complete one by
# one while the pipeline reads.
SPEC = {
    "objects": [{"builtin": "mug"}, {"builtin": "can"}, {"builtin": "spool"}],
    "distractors": [{"builtin": "rock"}],
    "counts": {"images": 12, "views_per_scene": 2, "objects_per_scene": [1, 3], "distractors_per_scene": [0, 1]},
    "camera": CAMERA,
    "keypoints": {"n": 32, "k": 4},
    "output": {"layout": "webdataset", "chunk_size": 2},
    "seed": 5,
}
SMALL = dict(SPEC, counts=dict(SPEC["counts"], images=8), seed=6)  # 4 shards


# -- fixtures ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def env(vapo_bin, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pkg_stream")
    token = new_token()
    with serve_behind_proxy(vapo_bin, tmp / "data", token) as (server, proxy):
        ns = type("Env", (), {})()
        ns.tmp, ns.token, ns.server, ns.proxy, ns.vapo_bin = tmp, token, server, proxy, vapo_bin
        ns.client = Client(server.url, token=token)
        yield ns


@pytest.fixture(scope="module")
def small_job(env):
    """A finished webdataset job: 8 images in 4 shards."""
    return env.client.submit(SMALL).wait(progress=False, timeout=300)


def render_bop(env, spec, name):
    """The BOP layout of the same spec, rendered by the CLI."""
    path = env.tmp / f"{name}.json"
    path.write_text(json.dumps(dict(spec, output=dict(spec["output"], layout="bop"))))
    out = env.tmp / name
    subprocess.run([str(env.vapo_bin), "render", str(path), "--out", str(out)], check=True,
                   capture_output=True, timeout=600)
    return out


def bop_keys(bop):
    keys = []
    for scene in sorted((bop / "train_pbr").iterdir()):
        for im in sorted(json.loads((scene / "scene_gt.json").read_text()), key=int):
            keys.append(f"{scene.name}_{int(im):06d}")
    return keys


def assert_sample_equals_bop(sample, bop):
    """Every decoded field against an independent read of the BOP files (PIL, numpy, json)."""
    key = sample["__key__"]
    chunk, im = (int(x) for x in key.split("_"))
    scene = bop / "train_pbr" / f"{chunk:06d}"
    camera = json.loads((scene / "scene_camera.json").read_text())[str(im)]
    gt = json.loads((scene / "scene_gt.json").read_text())[str(im)]
    assert sample["camera"] == camera, key
    assert sample["gt"] == gt, key
    assert sample["gt_info"] == json.loads((scene / "scene_gt_info.json").read_text())[str(im)], key
    assert sample["kp_info"] == json.loads((scene / "scene_kp_info.json").read_text())[str(im)], key
    rgb = np.array(Image.open(scene / "rgb" / f"{im:06d}.jpg"))
    assert sample["rgb"].dtype == np.uint8 and sample["rgb"].shape == (60, 80, 3)
    assert np.array_equal(sample["rgb"], rgb), key
    raw = np.array(Image.open(scene / "depth" / f"{im:06d}.png"))
    assert raw.dtype == np.uint16
    depth = sample["depth"]
    assert depth.dtype == np.float32 and depth.shape == (60, 80)
    assert np.array_equal(depth, (raw.astype(np.float64) * camera["depth_scale"]).astype(np.float32)), key
    assert depth.max() > 100  # millimetres, not PNG units cut to 8 bits
    for field in ("mask", "mask_visib"):
        masks = sample[field]
        assert isinstance(masks, list) and len(masks) == len(gt), key
        for k, m in enumerate(masks):
            png = np.array(Image.open(scene / field / f"{im:06d}_{k:06d}.png")) > 0
            assert m.dtype == np.bool_ and np.array_equal(m, png), f"{key} {field}[{k}]"
    kp = np.load(scene / "kp" / f"{im:06d}.npz")
    assert sorted(sample["kp"]) == sorted(kp.files), key
    for name in kp.files:
        assert sample["kp"][name].dtype == kp[name].dtype
        assert np.array_equal(sample["kp"][name], kp[name], equal_nan=kp[name].dtype.kind == "f"), f"{key} {name}"


def keys_of(ds):
    return [s["__key__"] for s in ds]


# -- tests --------------------------------------------------------------------------------------------------


def test_stream_a_running_job_and_compare_every_sample_to_the_bop_layout(env):
    bop = render_bop(env, SPEC, "bop_ref")
    # A job ahead in the queue, so the streamed one is still queued when the pipeline starts.
    blocker = env.client.submit(dict(SPEC, counts=dict(SPEC["counts"], images=16), seed=77))
    job = env.client.submit(SPEC)
    ds = webdataset_pipeline(job, poll_s=0.05, timeout=300)
    assert isinstance(ds, wds.WebDataset)
    assert job.refresh().state == "queued"
    samples = list(ds)
    assert blocker.refresh().state == "done" and job.refresh().state == "done"
    yielded = ds.source.yielded
    assert [n for n, _ in yielded] == list(range(6))
    # At least the first shard was handed out while the job was still rendering the rest.
    assert yielded[0][1] == "running", yielded
    assert [s["__key__"] for s in samples] == bop_keys(bop)
    key_to_shard = json.loads(job.read_file("key_to_shard.json"))
    for sample in samples:
        assert sample["__shard__"] == key_to_shard[sample["__key__"]]
        assert env.token not in sample["__url__"]
        assert sample["__url__"].startswith(f"vapo+{env.server.url}/v1/jobs/{job.id}/shards/")
        assert_sample_equals_bop(sample, bop)


def test_shard_lists_urls_and_raw_samples(env, small_job):
    shards = small_job.shards()
    want = keys_of(webdataset_pipeline(small_job))
    assert len(want) == 8
    assert keys_of(webdataset_pipeline(shards, client=env.client)) == want
    assert keys_of(webdataset_pipeline([s["url"] for s in shards])) == want
    assert keys_of(webdataset_pipeline(small_job.id, client=env.client)) == want
    # The registered opener serves a plain webdataset.WebDataset too.
    plain = wds.WebDataset([shard_url(env.client, s) for s in shards], shardshuffle=False)
    raw = list(plain)
    assert [s["__key__"] for s in raw] == want
    # decode=False: the members' bytes, equal to the server's tars read with tarfile.
    undecoded = list(webdataset_pipeline(small_job, decode=False))
    for sample in undecoded:
        n = int(sample["__key__"].split("_")[0])
        with tarfile.open(env.server.data / "jobs" / small_job.id / f"shard-{n:06d}.tar") as t:
            for ext in ("rgb.jpg", "depth.png", "kp.npz", "mask.json"):
                assert sample[ext] == t.extractfile(f"{sample['__key__']}.{ext}").read()
    # Local tars work too (unverified): the downloaded shards.
    out = env.tmp / "local"
    small_job.download(out, files=False)
    assert keys_of(webdataset_pipeline(sorted(str(p) for p in out.glob("shard-*.tar")))) == want


def test_split_by_node_and_worker_gives_every_shard_to_exactly_one(env, small_job, monkeypatch):
    whole = {s["__key__"]: s["__shard__"] for s in webdataset_pipeline(small_job)}
    for world, workers in ((2, 1), (1, 3), (2, 2)):
        seen = {}
        for rank in range(world):
            for worker in range(workers):
                monkeypatch.setenv("RANK", str(rank))
                monkeypatch.setenv("WORLD_SIZE", str(world))
                monkeypatch.setattr(streaming, "worker_info", lambda w=worker: (w, workers))
                for s in webdataset_pipeline(small_job):
                    n = int(s["__key__"].split("_")[0])
                    assert n % world == rank and (n // world) % workers == worker
                    assert s["__key__"] not in seen, "a sample read twice"
                    seen[s["__key__"]] = s["__shard__"]
        assert seen == whole, (world, workers)
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("WORLD_SIZE", "2")
    assert len(keys_of(webdataset_pipeline(small_job, split_by_node=False, split_by_worker=False))) == 8
    monkeypatch.setattr(streaming, "worker_info", lambda: (0, 1))
    assert keys_of(webdataset_pipeline(small_job)) == [k for k in whole if int(k[:6]) % 2 == 1]


def test_shuffle_keeps_every_sample(env, small_job):
    want = keys_of(webdataset_pipeline(small_job))
    shuffled = keys_of(webdataset_pipeline(small_job, shuffle=6, seed=3))
    assert sorted(shuffled) == sorted(want) and shuffled != want
    by_shard = keys_of(webdataset_pipeline(small_job, shard_shuffle=4, seed=1))
    assert sorted(by_shard) == sorted(want)


def test_a_cut_stream_resumes_with_range(env, small_job):
    proxy = env.proxy
    proxy.cut_pattern, proxy.cut_after, proxy.cuts = r"^GET /v1/jobs/[^/]+/shards/1 ", 5000, 1
    via_proxy = Client(proxy.url, token=env.token)
    job = via_proxy.job(small_job.id)
    samples = list(webdataset_pipeline(job))
    assert proxy.cut_done, "the proxy did not cut the stream"
    assert [s["__key__"] for s in samples] == keys_of(webdataset_pipeline(small_job))
    shard1 = [h for h in proxy.heads if h.startswith(f"GET /v1/jobs/{job.id}/shards/1 ")]
    assert len(shard1) == 2 and re.search(r"(?im)^range: bytes=\d+-\r?$", shard1[1]), shard1


def test_a_corrupted_shard_raises_shard_integrity_error(env):
    job = env.client.submit(dict(SMALL, counts=dict(SMALL["counts"], images=4), seed=8)).wait(progress=False)
    shards = job.shards()
    assert len(shards) == 2
    # The last byte of shard 1 (in the tar's end blocks: the tar still parses, only the digest tells).
    served = env.server.data / "jobs" / job.id / shards[1]["name"]
    data = bytearray(served.read_bytes())
    data[-1] ^= 0x01
    served.write_bytes(bytes(data))
    seen = []
    with pytest.raises(ShardIntegrityError) as e:
        for s in webdataset_pipeline(job):
            seen.append(s["__key__"])
    assert e.value.name == "shard-000001.tar" and e.value.expected == shards[1]["sha256"]
    assert seen[:2] == ["000000_000000", "000000_000001"]  # shard 0 is intact
    with pytest.raises(ShardIntegrityError):
        list(wds.WebDataset([shard_url(env.client, shards[1])], shardshuffle=False))
    # A reader that stops early: finish() reads the rest and verifies.
    stream = open_shard(shard_url(env.client, shards[1]))
    assert len(stream.read(1000)) == 1000 and stream.read(0) == b""
    with pytest.raises(ShardIntegrityError):
        stream.finish()
    stream.close()
    intact = open_shard(shard_url(env.client, shards[0]))
    intact.read(10)
    intact.finish()
    assert intact.read() == b""
    intact.close()
    # A byte inside a member: the samples decode (decode=False), the digest does not match.
    data[-1] ^= 0x01
    data[600] ^= 0x40
    served.write_bytes(bytes(data))
    with pytest.raises(ShardIntegrityError):
        list(webdataset_pipeline([shards[1]], client=env.client, decode=False))
    # The intact shard alone streams without error.
    assert len(list(webdataset_pipeline([shards[0]], client=env.client))) == 2


def test_a_bop_job_and_a_failed_job_are_refused_clearly(env):
    bop_job = env.client.submit(dict(SMALL, counts=dict(SMALL["counts"], images=2), output={"layout": "bop"}))
    with pytest.raises(ValueError, match=r"BOP layout.*download\(dir, extract=True\).*BopDataset"):
        webdataset_pipeline(bop_job)
    bop_job.wait(progress=False)
    # Found from the server's job.json / shard names when this client did not submit it.
    with pytest.raises(ValueError, match="BOP layout"):
        webdataset_pipeline(bop_job.id, client=env.client)
    poison = env.client.submit(dict(SMALL, seed=POISON_SEED))
    with pytest.raises(JobError) as e:
        list(webdataset_pipeline(poison, poll_s=0.05, timeout=300))
    assert e.value.state == "failed" and "poison" in (e.value.error or "")


def test_a_torch_dataloader_with_two_workers_reads_every_shard_once(env, small_job):
    torch = pytest.importorskip("torch", reason="torch is an optional extra (not installed in CI)")
    loader = torch.utils.data.DataLoader(
        webdataset_pipeline(small_job), num_workers=2, batch_size=None, collate_fn=lambda x: x
    )
    keys = [s["__key__"] for s in loader]
    assert sorted(keys) == sorted(keys_of(webdataset_pipeline(small_job)))
