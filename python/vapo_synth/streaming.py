"""Streaming a job's webdataset shards into training (DESIGN section 8; docs/file-formats.md, "webdataset").

:func:`webdataset_pipeline` returns a ``webdataset.WebDataset`` (``pip install "vapo-synth[webdataset]"``)
that reads the shard tars straight from the server — no ``curl``, no local copy::

    from vapo_synth import Client, webdataset_pipeline
    job = Client("http://gpu-box:8080").submit("job.json")        # layout "webdataset"
    for sample in webdataset_pipeline(job, shuffle=1000):           # may start while the job runs
        sample["rgb"], sample["depth"], sample["mask_visib"], sample["kp"]["uv"], ...

How the shards are read:

- The package registers an opener with webdataset's ``gopen`` for the URL schemes ``vapo+http://`` and
  ``vapo+https://``. A shard URL is the server's ``/v1/jobs/{id}/shards/{n}`` URL with that scheme and a
  fragment holding the shard's name, size and sha256 and the id of the :class:`~vapo_synth.Client`
  whose token is used. The token itself is looked up in the process's client registry: it is never in
  a URL, and no subprocess is started.
- Every shard's sha256 is computed while it streams. A mismatch raises
  :class:`~vapo_synth.errors.ShardIntegrityError` at the end of that shard's stream (so the samples of a
  corrupt shard before its end may already have been yielded; the error stops the epoch before the next
  shard). A broken connection resumes with ``Range`` (bounded).
- With a job that is still queued or running and ``wait=True``, the shard list yields the complete
  shards first, then each shard as it completes (the listing is polled every ``poll_s`` seconds), until
  the job is done; a job that ends ``failed`` or ``cancelled`` raises :class:`~vapo_synth.errors.JobError`
  after its complete shards.
- Shards are split by shard index ``n``: node ``n % world_size`` and, on that node, DataLoader worker
  ``(n // world_size) % num_workers`` read shard ``n``, so every shard is read by exactly one
  (node, worker). The node comes from ``torch.distributed`` when it is available and initialised, else
  from the ``RANK`` / ``WORLD_SIZE`` environment variables; the worker from
  ``torch.utils.data.get_worker_info()`` (one worker without torch).
- A job in the BOP layout is refused with a ``ValueError``: its chunk tars (``tars/train_pbr_*.tar``)
  are not webdataset samples; use ``Job.download(dir, extract=True)`` and ``vapo_synth.BopDataset``.

One decoded sample (``decode=True``) is a dict with these keys (:func:`decode_sample`):

=================  ==============================================================================
key                value
=================  ==============================================================================
``__key__``        ``"{shard:06d}_{im:06d}"``: image ``im`` of shard (BOP chunk) ``shard``
``__url__``        the shard's URL (``vapo+http://.../v1/jobs/{id}/shards/{n}#...``, no token)
``__shard__``      the shard's name, ``shard-{n:06d}.tar`` (as in ``key_to_shard.json``)
``rgb``            ``numpy.uint8`` (H, W, 3), from ``.rgb.jpg`` / ``.rgb.png``
``depth``          ``numpy.float32`` (H, W), camera Z in millimetres, 0 where there is no depth: the
                   16-bit ``.depth.png`` times the sample's ``camera["depth_scale"]``, or ``.depth.exr``
                   (needs the ``exr`` extra)
``mask``           list of ``numpy.bool_`` (H, W), one per instance in ``gt`` order: the full silhouette
``mask_visib``     list of ``numpy.bool_`` (H, W), one per instance: the visible part
``camera``         dict, the image's ``scene_camera.json`` entry: ``cam_K`` (9, row-major),
                   ``depth_scale``, ``cam_R_w2c``, ``cam_t_w2c``
``gt``             list (one per instance) of ``{"obj_id", "cam_R_m2c" (9), "cam_t_m2c" (3, mm)}``
``gt_info``        list of bop_toolkit's ``scene_gt_info`` entries (``bbox_obj``, ``bbox_visib``,
                   ``px_count_*``, ``visib_fract``)
``kp_info``        list of ``scene_kp_info`` entries (``n_ex``, ``n_in``, ``n_vis``, ``fallback``,
                   ``symmetry``, ``cam_R_m2c_canon``, ``cam_t_m2c_canon``)
``kp``             dict of arrays (DESIGN section 5): ``v_ex``, ``v_in``, ``v`` (uint8 (M, N)),
                   ``importance`` (float32 (M, N)), ``uv`` (float32 (M, N, 2)), ``selected``
                   (int32 (M, N/2)), ``fallback`` (uint8 (M,)), ``gt_ids`` (int32 (M,))
``recon_view``     only for jobs with reconstruction sets: the image's ``scene_recon_view.json`` entry
=================  ==============================================================================

Any other member is kept as bytes under its extension. With ``decode=False`` the samples are
webdataset's raw ``{"__key__", "__url__", "rgb.jpg": bytes, ...}`` dicts.
"""

from __future__ import annotations

import http.client
import os
import re
import time
import urllib.parse

from .client import FINAL_STATES, Client, Job, lookup_client
from .errors import JobError
from .verified_stream import VerifyingStream

__all__ = [
    "webdataset_pipeline",
    "decode_sample",
    "register_opener",
    "shard_url",
    "open_shard",
    "VerifiedShardStream",
    "ShardSource",
    "node_info",
    "worker_info",
]

SCHEMES = ("vapo+http", "vapo+https")
#: Object-store shard URLs (``cloud.vapo_cloud_url``): fsspec, verified against the manifest.
CLOUD_SCHEMES = tuple("vapo+" + s for s in ("s3", "gs", "gcs", "az", "abfs"))
# storage_options of webdataset_pipeline, by the prefix URL its shards came from.
_STORAGE_OPTIONS = {}
_SHARD_PATH = re.compile(r"^(?P<prefix>.*)/v1/jobs/(?P<job>[^/]+)/shards/(?P<n>\d+)$")
_BOP_MESSAGE = (
    "job {job} is in the BOP layout: its shards are chunk tars (tars/train_pbr_NNNNNN.tar), not webdataset "
    "samples. Download and unpack it with job.download(dir, extract=True) and read it with "
    'vapo_synth.BopDataset(dir, "train_pbr"), or submit the spec with "output": {{"layout": "webdataset"}}.'
)


def _need_webdataset():
    try:
        import webdataset
    except ImportError as e:
        raise ImportError(
            'webdataset_pipeline needs the webdataset package: pip install "vapo-synth[webdataset]"'
        ) from e
    return webdataset


# -- URLs and the registered opener ----------------------------------------------------------------------


def shard_url(client: Client, shard: dict) -> str:
    """The ``vapo+http(s)://`` URL of a shard of the listing (``Job.shards()``), with its name, size,
    sha256 and the client's registry key in the fragment (never the token)."""
    url = client.absolute(shard["url"])
    frag = urllib.parse.urlencode(
        {"name": shard["name"], "size": int(shard["size"]), "sha256": shard["sha256"], "client": client.key}
    )
    return "vapo+" + url + "#" + frag


def _split_vapo_url(url: str):
    """(http url, fragment params) of a ``vapo+http(s)://`` URL."""
    if not url.lower().startswith(tuple(s + "://" for s in SCHEMES)):
        raise ValueError(f"not a vapo+http(s) URL: {url!r}")
    base, _, frag = url[len("vapo+"):].partition("#")
    params = dict(urllib.parse.parse_qsl(frag)) if frag else {}
    return base, params


def _listing_entry(client: Client, http_url: str):
    """The listing's entry for a ``/v1/jobs/{id}/shards/{n}`` URL (for URLs without a fragment)."""
    path = urllib.parse.urlsplit(http_url).path
    m = _SHARD_PATH.match(path)
    if not m:
        raise ValueError(f"{http_url}: not a /v1/jobs/{{id}}/shards/{{n}} URL, cannot find its sha256")
    job = Job(client, {"id": urllib.parse.unquote(m["job"]), "state": "unknown"})
    for s in job.shards():
        if s["n"] == int(m["n"]):
            return s
    raise ValueError(f"{http_url}: shard {m['n']} of job {m['job']} is not complete (not in the listing)")


class VerifiedShardStream(VerifyingStream):
    """A shard's HTTP body as a readable binary stream that computes its sha256 on the fly.

    When the last byte (``size``) has been read — or at end of stream — the digest is compared with
    ``sha256`` and :class:`ShardIntegrityError` is raised on a mismatch (or on a wrong size). A body cut
    short is resumed with ``Range: bytes=N-`` up to ``max_resumes`` times. :meth:`finish` reads what is
    left (a tar reader may stop before the archive's last zero blocks) and verifies.
    """

    def __init__(self, client: Client, url: str, name: str, size: int, sha256: str, max_resumes: int = 3):
        super().__init__(name, size, sha256, url)
        self.client = client
        self.max_resumes = max_resumes
        self.resumes = 0
        self._resp = client.open("GET", url)

    def _reopen(self, why):
        if self.resumes >= self.max_resumes:
            raise ConnectionError(
                f"{self.name}: {why} after {self._count} of {self.size} bytes ({self.resumes} resumes)"
            )
        self.resumes += 1
        try:
            self._resp.close()
        except Exception:
            pass
        resp = self.client.open("GET", self.url, headers={"Range": f"bytes={self._count}-"})
        cr = resp.headers.get("Content-Range", "")
        if resp.status != 206 or not cr.startswith(f"bytes {self._count}-"):
            resp.close()
            raise ConnectionError(f"{self.name}: the server did not resume at byte {self._count} ({cr!r})")
        self._resp = resp

    def read(self, n: int = -1) -> bytes:
        if self._failure is not None:
            raise self._failure
        if self._verified or n == 0:
            return b""
        left = self.size - self._count
        want = left if n is None or n < 0 else min(n, left)
        if want <= 0:
            # Everything announced has arrived: anything more would be a size mismatch.
            extra = self._resp.read(1)
            if extra:
                self._count += len(extra)
            self._verify()
            return b""
        while True:
            try:
                data = self._resp.read(want)
            except (OSError, http.client.HTTPException) as e:
                self._reopen(f"the connection broke ({e})")
                continue
            if data:
                break
            self._reopen("the connection closed early")
        self._take(data)
        if self._count >= self.size:
            self._verify()
        return data

    def readall(self) -> bytes:
        return self.read(-1)

    def close(self):
        try:
            self._resp.close()
        finally:
            super().close()


def open_shard(url: str, client: Client | None = None) -> VerifiedShardStream:
    """Opens a ``vapo+http(s)://`` shard URL as a :class:`VerifiedShardStream`.

    The client (for the token) is the one named in the fragment, else ``client``, else the last one
    created for the URL's host and port, else a new one with ``VAPO_TOKEN``. Without a fragment the
    shard's size and sha256 come from the job's shard listing.
    """
    http_url, params = _split_vapo_url(url)
    c = lookup_client(key=params.get("client")) or client or lookup_client(url=http_url)
    if c is None:
        parts = urllib.parse.urlsplit(http_url)
        m = _SHARD_PATH.match(parts.path)
        base = f"{parts.scheme}://{parts.netloc}{m['prefix'] if m else ''}"
        c = Client(base)
    if "sha256" in params and "size" in params:
        name, size, sha = params.get("name") or http_url.rsplit("/", 1)[-1], int(params["size"]), params["sha256"]
    else:
        entry = _listing_entry(c, http_url)
        name, size, sha = entry["name"], int(entry["size"]), entry["sha256"]
    return VerifiedShardStream(c, http_url, name, size, sha)


def _gopen_vapo(url, mode="rb", bufsize=8192, **kw):
    """webdataset ``gopen`` handler of the ``vapo+http(s)`` schemes."""
    if mode != "rb":
        raise ValueError(f"{url.split('#')[0]}: vapo shards are read-only (mode {mode!r})")
    return open_shard(url)


def _gopen_vapo_cloud(url, mode="rb", bufsize=8192, **kw):
    """webdataset ``gopen`` handler of the ``vapo+s3`` (and gs, az) schemes."""
    from .cloud import open_vapo_cloud_url

    if mode != "rb":
        raise ValueError(f"{url.split('#')[0]}: vapo shards are read-only (mode {mode!r})")
    base = url[len("vapo+"):].split("#", 1)[0]
    options = next((o for prefix, o in _STORAGE_OPTIONS.items() if base.startswith(prefix + "/")), None)
    return open_vapo_cloud_url(url, options)


def register_opener():
    """Registers the ``vapo+http`` / ``vapo+https`` schemes (and ``vapo+s3``, ``vapo+gs``, ``vapo+az``)
    with webdataset's ``gopen`` (idempotent)."""
    import importlib

    wds = _need_webdataset()
    gopen = importlib.import_module("webdataset.gopen")  # the module (webdataset.gopen is also a function)
    for s in SCHEMES:
        gopen.gopen_schemes[s] = _gopen_vapo
    for s in CLOUD_SCHEMES:
        gopen.gopen_schemes[s] = _gopen_vapo_cloud
    return wds


def _finish_streams(sources):
    """Pipeline stage after webdataset's opener: once the tar reader moves to the next shard, the
    previous stream is read to its end and verified, then closed."""
    prev = None
    try:
        for src in sources:
            if prev is not None:
                _finish_one(prev)
            prev = src
            yield src
        if prev is not None:
            p, prev = prev, None
            _finish_one(p)
    finally:
        if prev is not None:
            try:
                prev["stream"].close()
            except Exception:
                pass


def _finish_one(src):
    from .cloud import VerifiedFile

    stream = src.get("stream")
    try:
        if isinstance(stream, (VerifiedShardStream, VerifiedFile)):
            stream.finish()
    finally:
        if stream is not None:
            stream.close()


# -- node / worker splitting --------------------------------------------------------------------------


def node_info():
    """``(rank, world_size)``: from ``torch.distributed`` when available and initialised, else from the
    ``RANK`` and ``WORLD_SIZE`` environment variables, else ``(0, 1)``."""
    try:
        import torch.distributed as dist

        if dist.is_available() and dist.is_initialized():
            return dist.get_rank(), dist.get_world_size()
    except ImportError:
        pass
    if "RANK" in os.environ and "WORLD_SIZE" in os.environ:
        rank, world = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
        if world < 1 or not 0 <= rank < world:
            raise ValueError(f"RANK={rank} WORLD_SIZE={world}: need 0 <= RANK < WORLD_SIZE")
        return rank, world
    return 0, 1


def worker_info():
    """``(worker, num_workers)`` of the current ``torch.utils.data.DataLoader`` worker; ``(0, 1)``
    outside a worker or without torch."""
    try:
        from torch.utils.data import get_worker_info
    except ImportError:
        return 0, 1
    wi = get_worker_info()
    if wi is None:
        return 0, 1
    return wi.id, wi.num_workers


def _mine(index: int, rank: int, world: int, worker: int, workers: int) -> bool:
    return index % world == rank and (index // world) % workers == worker


class ShardSource:
    """The first stage of :func:`webdataset_pipeline`: yields ``{"url": ...}`` for this node's and this
    worker's shards, lazily.

    For a job with ``wait``, the listing is polled every ``poll_s`` seconds until the job is final, so
    shards are yielded as they complete. ``yielded`` records ``(n, job state seen with the listing)`` for
    every shard this source yielded (in the current process).
    """

    def __init__(self, job=None, urls=None, wait=True, poll_s=1.0, timeout=None,
                 split_by_node=True, split_by_worker=True):
        self.job = job
        self.urls = urls
        self.wait = wait
        self.poll_s = poll_s
        self.timeout = timeout
        self.split_by_node = split_by_node
        self.split_by_worker = split_by_worker
        self.yielded = []

    def _split(self):
        rank, world = node_info() if self.split_by_node else (0, 1)
        worker, workers = worker_info() if self.split_by_worker else (0, 1)
        return rank, world, worker, workers

    def __call__(self):
        return iter(self)

    def __iter__(self):
        rank, world, worker, workers = self._split()
        if self.job is None:
            for i, url in enumerate(self.urls):
                if _mine(i, rank, world, worker, workers):
                    self.yielded.append((i, None))
                    yield {"url": url}
            return
        job = self.job
        seen = set()
        deadline = None if self.timeout is None else time.monotonic() + self.timeout
        while True:
            state = job.refresh().state if self.wait else None
            for s in job.shards():
                n = int(s["n"])
                if n in seen:
                    continue
                if s["name"].startswith("tars/"):
                    raise ValueError(_BOP_MESSAGE.format(job=job.id))
                seen.add(n)
                if _mine(n, rank, world, worker, workers):
                    self.yielded.append((n, state))
                    yield {"url": shard_url(job.client, s)}
            if not self.wait or state in FINAL_STATES:
                if state in ("failed", "cancelled"):
                    raise JobError(job.id, state, job.error)
                return
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"job {job.id} still {state} after {self.timeout} s")
            time.sleep(self.poll_s)


# -- decoding ---------------------------------------------------------------------------------------------


def decode_sample(sample: dict) -> dict:
    """Decodes one raw webdataset sample of a vapo-synth shard into the documented dict (see the module
    docstring): arrays for rgb, depth (mm), masks and keypoint labels, parsed JSON for the rest."""
    from . import decode as d

    out = {}
    raw = dict(sample)
    for k in [k for k in raw if k.startswith("__")]:
        out[k] = raw.pop(k)
    url = out.get("__url__")
    if isinstance(url, str) and "#" in url:
        out["__shard__"] = dict(urllib.parse.parse_qsl(url.split("#", 1)[1])).get("name")
    elif isinstance(url, str):
        out["__shard__"] = url.rsplit("/", 1)[-1]
    key = out.get("__key__", "?")

    def take(*names):
        for n in names:
            if n in raw:
                return n, raw.pop(n)
        return None, None

    try:
        for field in ("camera", "gt", "gt_info", "kp_info", "recon_view"):
            _, data = take(f"{field}.json")
            if data is not None:
                out[field] = d.decode_json(data)
        name, data = take("rgb.jpg", "rgb.png", "rgb.jpeg")
        if data is not None:
            out["rgb"] = d.decode_rgb(data)
        name, data = take("depth.png", "depth.exr")
        if name == "depth.png":
            camera = out.get("camera")
            if not isinstance(camera, dict) or "depth_scale" not in camera:
                raise ValueError("depth.png needs the sample's camera.json with depth_scale")
            out["depth"] = d.decode_depth_png(data, camera["depth_scale"])
        elif name == "depth.exr":
            out["depth"] = d.decode_depth_exr(data)
        for field in ("mask", "mask_visib"):
            _, data = take(f"{field}.json")
            if data is not None:
                out[field] = d.decode_masks(data)
        _, data = take("kp.npz")
        if data is not None:
            out["kp"] = d.decode_kp_npz(data)
    except ValueError as e:
        raise ValueError(f"sample {key} of {out.get('__shard__')}: {e}") from e
    out.update(raw)
    return out


# -- the pipeline --------------------------------------------------------------------------------------


def _vapo_webdataset_class():
    """``VapoWebDataset``: a ``webdataset.WebDataset`` whose shard list is a lazy :class:`ShardSource`
    (WebDataset itself would turn an iterable of URLs into a list first). Created on first use so that
    importing this module does not import webdataset; reachable as ``vapo_synth.streaming.VapoWebDataset``
    (so it pickles)."""
    cls = globals().get("_VapoWebDataset")
    if cls is not None:
        return cls
    wds = _need_webdataset()

    class VapoWebDataset(wds.WebDataset):
        """webdataset.WebDataset over a :class:`ShardSource` (see :func:`webdataset_pipeline`)."""

        def create_url_iterator(self, args):
            if isinstance(args.urls, ShardSource):
                self.source = args.urls
                self.append(args.urls)
                return
            super().create_url_iterator(args)

    VapoWebDataset.__module__ = __name__
    VapoWebDataset.__qualname__ = "VapoWebDataset"
    globals()["_VapoWebDataset"] = VapoWebDataset
    return VapoWebDataset


def __getattr__(name):
    if name == "VapoWebDataset":
        return _vapo_webdataset_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _as_url(item, client: Client | None) -> str:
    """A shard URL for the source: listing dicts and this server's http(s) shard URLs become
    ``vapo+`` URLs (verified); other strings (local tars, other schemes) are used as given."""
    if isinstance(item, dict):
        c = client or lookup_client(url=item["url"])
        if c is None:
            raise ValueError("webdataset_pipeline: a shard dict needs client=")
        return shard_url(c, item)
    if not isinstance(item, (str, os.PathLike)):
        raise TypeError(f"webdataset_pipeline: cannot use {type(item).__name__} as a shard URL")
    url = os.fspath(item)
    scheme = urllib.parse.urlsplit(url).scheme.lower()
    if scheme in ("http", "https") and _SHARD_PATH.match(urllib.parse.urlsplit(url).path):
        c = client or lookup_client(url=url)
        frag = "#" + urllib.parse.urlencode({"client": c.key}) if c is not None else ""
        return "vapo+" + url.split("#", 1)[0] + frag
    return url


def webdataset_pipeline(
    job_or_urls,
    client: Client | None = None,
    shuffle: int = 0,
    split_by_node: bool = True,
    split_by_worker: bool = True,
    wait: bool = True,
    decode: bool = True,
    shard_shuffle: int | bool = False,
    seed: int | None = None,
    poll_s: float = 1.0,
    timeout: float | None = None,
    handler=None,
    storage_options: dict | None = None,
    **webdataset_kwargs,
):
    """A ``webdataset.WebDataset`` over a job's shards, read from the server (see the module docstring).

    Args:
        job_or_urls: a :class:`~vapo_synth.Job`, a job id (with ``client``), an object-store prefix that
            ``render``/``batch`` wrote (``s3://bucket/prefix``: its complete shards, listed from
            ``manifests/`` and verified while streaming; needs the ``cloud`` extra), or a list of shard
            URLs (``vapo+http(s)://`` URLs, this server's ``http(s)://.../v1/jobs/{id}/shards/{n}``
            URLs, entries of ``Job.shards()``, or local tar paths, which are read unverified).
        client: the client for job ids and plain URLs (default: the one registered for the URL's host).
        shuffle: sample shuffle buffer size (0 = the shards' order).
        split_by_node, split_by_worker: split the shards by shard index across nodes
            (torch.distributed / ``RANK``, ``WORLD_SIZE``) and DataLoader workers.
        wait: for a job not finished yet, keep polling and yield each shard as it completes.
        decode: decode every sample with :func:`decode_sample` (else raw webdataset samples).
        shard_shuffle: shuffle the shard order with a buffer of this many shards (False = off; with a
            running job the buffer fills as shards complete).
        seed: seed of the shufflers (None = random).
        poll_s: seconds between listings while waiting for a job.
        timeout: seconds to wait for a running job (None = no limit).
        handler: webdataset's exception handler (default: re-raise).
        storage_options: for an object-store prefix: fsspec's options (endpoint, credentials), else the
            store's environment (``AWS_*``) is used.
        webdataset_kwargs: passed on to ``webdataset.WebDataset``.

    Raises ValueError for a job in the BOP layout; ShardIntegrityError while iterating, for a shard whose
    bytes do not match the listing's sha256; JobError for a job that failed or was cancelled.
    """
    wds = register_opener()
    if isinstance(job_or_urls, str) and not _looks_like_url(job_or_urls):
        if client is None:
            raise ValueError("webdataset_pipeline: a job id needs client=")
        job_or_urls = client.job(job_or_urls)
    from .cloud import complete_shards, is_cloud_url, vapo_cloud_url

    if is_cloud_url(job_or_urls) and not job_or_urls.endswith(".tar"):
        prefix = job_or_urls.rstrip("/")
        shards = complete_shards(prefix, storage_options)
        bop = [m for m in shards if m.get("layout") != "webdataset"]
        if bop:
            raise ValueError(
                f"{prefix}: the output is in the BOP layout (chunk tars are not webdataset samples); "
                f"read it with vapo_synth.BopDataset({prefix!r}, cache_dir=...)"
            )
        _STORAGE_OPTIONS[prefix] = storage_options
        source = ShardSource(urls=[vapo_cloud_url(m) for m in shards],
                             split_by_node=split_by_node, split_by_worker=split_by_worker)
    elif isinstance(job_or_urls, Job):
        job = job_or_urls
        if job.layout == "bop":
            raise ValueError(_BOP_MESSAGE.format(job=job.id))
        source = ShardSource(job=job, wait=wait, poll_s=poll_s, timeout=timeout,
                             split_by_node=split_by_node, split_by_worker=split_by_worker)
    else:
        items = [job_or_urls] if isinstance(job_or_urls, str) else list(job_or_urls)
        urls = [_as_url(u, client) for u in items]
        source = ShardSource(urls=urls, split_by_node=split_by_node, split_by_worker=split_by_worker)
    if handler is None:
        handler = wds.reraise_exception
    kwargs = dict(
        handler=handler,
        shardshuffle=shard_shuffle if shard_shuffle else False,
        nodesplitter=None,
        workersplitter=None,
        empty_check=False,
        seed=seed,
    )
    kwargs.update(webdataset_kwargs)
    ds = _vapo_webdataset_class()(source, **kwargs)
    # After webdataset's opener: read each stream to its end and verify it before the next shard.
    import importlib

    cache = importlib.import_module("webdataset.cache")
    for i, stage in enumerate(ds.pipeline):
        if isinstance(stage, (cache.StreamingOpen, cache.FileCache)):
            ds.pipeline.insert(i + 1, _finish_streams)
            break
    if decode:
        ds = ds.map(decode_sample, handler=handler)
    if shuffle and shuffle > 0:
        ds = ds.shuffle(shuffle, seed=seed) if seed is not None else ds.shuffle(shuffle)
    return ds


def _looks_like_url(s: str) -> bool:
    return "://" in s or s.endswith(".tar") or "/" in s
