"""Reading an output that ``vapo-synth render``/``batch``/``demo`` wrote to object storage
(``--out s3://bucket/prefix``; docs/scaling-out.md), without the server: ``pip install "vapo-synth[cloud]"``
(fsspec with s3fs; ``gs://`` and ``az://`` need gcsfs or adlfs, untested here).

Credentials and the endpoint come from the store's usual environment (``AWS_ACCESS_KEY_ID``,
``AWS_PROFILE``, ``AWS_ENDPOINT_URL`` for S3-compatible servers, ...) or from ``storage_options``, which
is passed to fsspec as is.

The completeness rule is the writer's: a shard is complete exactly when ``manifests/shard-NNNNNN.json``
exists (it is written last) and its tar has the listed size; its sha256 is checked while the tar
streams (:class:`VerifiedFile`), so a shard whose bytes differ raises
:class:`~vapo_synth.errors.ShardIntegrityError` at the end of its stream.

- :func:`complete_shards` lists the complete shards of a prefix (their manifests).
- ``webdataset_pipeline("s3://bucket/prefix")`` streams the complete shards of a webdataset output
  (``streaming.py`` registers the ``vapo+s3://`` opener from here).
- ``BopDataset("s3://bucket/prefix", cache_dir=...)`` fetches a BOP output's complete chunks (each chunk's
  tar, verified while it streams, unpacked) and its ``models/``, ``models_kp/`` and ``camera.json``
  into ``cache_dir`` (:func:`fetch_bop`), then reads it as a local dataset.
"""

from __future__ import annotations

import json
import os
import tarfile
import urllib.parse
from pathlib import Path

from .verified_stream import VerifyingStream

__all__ = ["CLOUD_SCHEMES", "is_cloud_url", "complete_shards", "open_verified", "fetch_bop", "VerifiedFile"]

#: The URL schemes read through fsspec.
CLOUD_SCHEMES = ("s3", "gs", "gcs", "az", "abfs")

#: The largest manifest read (the writer's own limit).
MANIFEST_LIMIT = 64 << 20


def is_cloud_url(url) -> bool:
    return isinstance(url, str) and urllib.parse.urlsplit(url).scheme.lower() in CLOUD_SCHEMES


def _fs(url: str, storage_options=None):
    """(fsspec filesystem, path without the scheme) of ``url``."""
    try:
        import fsspec
    except ImportError as e:
        raise ImportError(f'{url}: reading object storage needs: pip install "vapo-synth[cloud]"') from e
    fs, path = fsspec.core.url_to_fs(url, **(storage_options or {}))
    return fs, path.rstrip("/")


def complete_shards(url: str, storage_options=None) -> list:
    """The manifests (dicts) of the complete shards under ``url``, by shard index, each with ``"url"``
    (the full URL of its tar). A manifest whose tar is missing or has another size is left out."""
    scheme = urllib.parse.urlsplit(url).scheme
    fs, root = _fs(url, storage_options)
    try:
        names = fs.ls(f"{root}/manifests", detail=False, refresh=True)
    except FileNotFoundError:
        return []
    out = []
    for name in sorted(names):
        base = name.rsplit("/", 1)[-1]
        if not (base.startswith("shard-") and base.endswith(".json")):
            continue
        info = fs.info(name)
        if int(info.get("size", 0)) > MANIFEST_LIMIT:
            raise ValueError(f"{scheme}://{name}: {info['size']} bytes, more than a manifest may have")
        m = json.loads(fs.cat_file(name))
        tar = next((f for f in m["files"] if f["path"] == m["tar"]), None)
        if tar is None:
            raise ValueError(f"{scheme}://{name}: the manifest does not list its tar {m['tar']}")
        try:
            size = int(fs.info(f"{root}/{m['tar']}")["size"])
        except FileNotFoundError:
            continue
        if size != int(tar["size"]):
            continue
        m["url"] = f"{scheme}://{root}/{m['tar']}"
        m["tar_size"] = int(tar["size"])
        m["tar_sha256"] = tar["sha256"]
        out.append(m)
    out.sort(key=lambda m: int(m["shard"]))
    return out


class VerifiedFile(VerifyingStream):
    """A readable stream over an object that computes its sha256 on the fly and raises
    :class:`ShardIntegrityError` at its end (or at :meth:`finish`) when size or digest differ."""

    def __init__(self, fileobj, name: str, size: int, sha256: str, url: str):
        super().__init__(name, size, sha256, url)
        self._f = fileobj

    def read(self, n: int = -1) -> bytes:
        if self._verified:
            return b""
        data = self._f.read() if n is None or n < 0 else self._f.read(n)
        if not data:
            self._verify()
            return b""
        self._take(data)
        if self._count > self.size:
            self._verify()
        return data

    def close(self):
        try:
            self._f.close()
        finally:
            super().close()


def open_verified(url: str, size: int, sha256: str, storage_options=None) -> VerifiedFile:
    """Opens the object ``url`` for streaming with its size and sha256 checked (see :class:`VerifiedFile`)."""
    fs, path = _fs(url, storage_options)
    return VerifiedFile(fs.open(path, "rb", block_size=8 << 20), url.rsplit("/", 1)[-1], size, sha256, url)


def vapo_cloud_url(m: dict) -> str:
    """The ``vapo+s3://`` URL of a complete shard (``complete_shards``): its name, size and sha256 ride
    in the fragment, so the opener verifies without another listing."""
    frag = urllib.parse.urlencode({"name": m["tar"], "size": m["tar_size"], "sha256": m["tar_sha256"]})
    return "vapo+" + m["url"] + "#" + frag


def open_vapo_cloud_url(url: str, storage_options=None) -> VerifiedFile:
    """Opens a :func:`vapo_cloud_url`."""
    base, _, frag = url[len("vapo+"):].partition("#")
    p = dict(urllib.parse.parse_qsl(frag))
    if "size" not in p or "sha256" not in p:
        raise ValueError(f"{base}: a vapo+ cloud URL needs size and sha256 in its fragment")
    return open_verified(base, int(p["size"]), p["sha256"], storage_options)


def _copy_tree(fs, src: str, dest: Path, scheme: str):
    for path in fs.find(src):
        rel = path[len(src):].lstrip("/")
        if not rel or any(part in ("", ".", "..") for part in rel.split("/")):
            raise ValueError(f"{scheme}://{path}: not a plain relative name")
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        fs.get_file(path, str(target))


def fetch_bop(url: str, dest, split: str = "train_pbr", storage_options=None) -> Path:
    """Copies a BOP output's complete chunks (from their tars, each verified while it streams and
    unpacked into ``dest``), ``models/``, ``models_kp/`` and ``camera.json`` from ``url`` to ``dest``.
    Chunks already in ``dest`` with their ``scene_gt.json`` are kept. Returns ``dest``."""
    scheme = urllib.parse.urlsplit(url).scheme
    fs, root = _fs(url, storage_options)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for sub in ("models", "models_kp"):
        if fs.exists(f"{root}/{sub}"):
            _copy_tree(fs, f"{root}/{sub}", dest / sub, scheme)
    if fs.exists(f"{root}/camera.json"):
        fs.get_file(f"{root}/camera.json", str(dest / "camera.json"))
    for m in complete_shards(url, storage_options):
        if m.get("layout") != "bop":
            raise ValueError(f"{url}: shard {m['shard']} is in the {m.get('layout')} layout; use webdataset_pipeline")
        chunk = dest / split / f"{int(m['shard']):06d}"
        if (chunk / "scene_gt.json").is_file():
            continue
        stream = open_verified(m["url"], m["tar_size"], m["tar_sha256"], storage_options)
        tmp = dest / f".{split}-{int(m['shard']):06d}.partial"
        with stream, tarfile.open(fileobj=stream, mode="r|") as tar:
            for member in tar:
                name = member.name
                if not member.isfile() or not name.startswith(f"{split}/") or ".." in name.split("/"):
                    raise ValueError(f"{m['url']}: unexpected member {name!r}")
                target = tmp / name
                target.parent.mkdir(parents=True, exist_ok=True)
                with tar.extractfile(member) as src, open(target, "wb") as out:
                    while True:
                        block = src.read(1 << 20)
                        if not block:
                            break
                        out.write(block)
            stream.finish()
        # Only a verified chunk is moved into place.
        chunk.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp / split / f"{int(m['shard']):06d}", chunk)
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
    return dest
