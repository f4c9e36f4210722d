"""A client of the vapo-synth HTTP job service (``vapo-synth serve``; DESIGN section 10, docs/http-api.md).

Standard library only (``urllib``)::

    from vapo_synth import Client
    client = Client("http://127.0.0.1:8080")          # token from VAPO_TOKEN, or Client(url, token=...)
    job = client.submit("job.json")                   # a job spec (docs/job-spec.md): a dict or a path
    job.wait()                                        # progress bar on stderr; JobError if it fails
    job.download("out/")                              # resumes, verifies sha256, skips complete files

Tokens: the bearer token comes from the ``token`` argument or the ``VAPO_TOKEN`` environment variable. It is
only ever sent as an ``Authorization: Bearer`` header (not carried over redirects), never put in a URL, and
no subprocess is started. Every non-2xx answer raises :class:`~vapo_synth.errors.ApiError` with the
server's ``code``, ``error``, ``field`` and ``request_id``; 429 and 503 answers are retried after their
``Retry-After`` (a bounded number of times).
"""

from __future__ import annotations

import email.utils
import hashlib
import http.client
import io
import json
import os
import re
import secrets
import socket
import sys
import tarfile
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path, PurePosixPath

from .errors import ApiError, JobError, ShardIntegrityError

__all__ = ["Client", "Job", "FINAL_STATES"]

#: Job states after which nothing changes any more.
FINAL_STATES = ("done", "failed", "cancelled")

_CHUNK = 1 << 20

# Clients by their key and by their origin, so that the webdataset opener (streaming.py) finds the token
# of a shard URL without the token ever being in the URL. Unpickling a client (in a DataLoader worker
# process) registers it again.
_REGISTRY_LOCK = threading.Lock()
_BY_KEY: dict[str, "Client"] = {}
_BY_ORIGIN: dict[str, "Client"] = {}


def _origin(url: str) -> str:
    """``scheme://host:port`` of an http(s) URL, lower-cased, with the default port made explicit."""
    p = urllib.parse.urlsplit(url)
    scheme = p.scheme.lower()
    port = p.port or (443 if scheme == "https" else 80)
    host = (p.hostname or "").lower()
    if ":" in host:
        host = f"[{host}]"
    return f"{scheme}://{host}:{port}"


def lookup_client(key: str | None = None, url: str | None = None) -> "Client | None":
    """The registered client with this key, else the last one created for the URL's origin, else None."""
    with _REGISTRY_LOCK:
        if key and key in _BY_KEY:
            return _BY_KEY[key]
        if url:
            return _BY_ORIGIN.get(_origin(url))
    return None


class _NoRedirect(urllib.request.HTTPRedirectHandler):
    """The service never redirects; a redirect is answered as the error it is (and carries no token)."""

    def redirect_request(self, req, fp, code, msg, headers, newurl):
        return None


def _retry_after_seconds(value: str | None) -> float | None:
    """Seconds of a ``Retry-After`` header (delta-seconds or an HTTP date), or None."""
    if not value:
        return None
    value = value.strip()
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


def _safe_relpath(rel: str, what: str) -> PurePosixPath:
    """A listing's relative path, refused when it could leave the download folder."""
    if not isinstance(rel, str) or not rel or "\\" in rel or "\x00" in rel:
        raise ValueError(f"{what}: unsafe path {rel!r} in the server's listing")
    p = PurePosixPath(rel)
    if p.is_absolute() or any(part in ("", ".", "..") for part in rel.split("/")):
        raise ValueError(f"{what}: unsafe path {rel!r} in the server's listing")
    return p


def _confined(root: Path, rel: str, what: str) -> Path:
    """``root / rel``, checked to stay inside ``root`` after resolving links."""
    p = _safe_relpath(rel, what)
    dest = root.joinpath(*p.parts)
    root_r = root.resolve()
    parent = dest.parent.resolve()
    if parent != root_r and root_r not in parent.parents:
        raise ValueError(f"{what}: {rel!r} resolves outside {root}")
    return dest


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


class Client:
    """A connection to one vapo-synth server (docs/http-api.md).

    Args:
        url: the server's base URL, ``http://host:port`` (what ``serve`` prints as ``listening on ...``).
        token: the bearer token; ``None`` reads ``VAPO_TOKEN`` from the environment (a server without
            tokens, on loopback, needs none).
        timeout: seconds for connecting and for each read of an answer.
        retries: how many times a 429 / 503 answer is retried after its ``Retry-After`` (and an idempotent
            request after a broken connection) before giving up.
        max_retry_wait: the longest ``Retry-After`` honoured, in seconds.

    The token is sent only as an ``Authorization: Bearer`` header; ``repr(client)`` does not show it.
    """

    def __init__(
        self,
        url: str,
        token: str | None = None,
        timeout: float = 60,
        retries: int = 5,
        max_retry_wait: float = 60.0,
    ):
        parts = urllib.parse.urlsplit(url)
        if parts.scheme.lower() not in ("http", "https") or not parts.netloc:
            raise ValueError(f"Client: url must be http://host:port or https://host:port, got {url!r}")
        if parts.query or parts.fragment or parts.username or parts.password:
            raise ValueError("Client: the url must not hold a query, a fragment or credentials")
        self.url = urllib.parse.urlunsplit((parts.scheme.lower(), parts.netloc, parts.path.rstrip("/"), "", ""))
        if token is None:
            token = os.environ.get("VAPO_TOKEN") or None
        if token is not None and (not isinstance(token, str) or any(c in token for c in "\r\n")):
            raise ValueError("Client: the token must be a one-line string")
        self._token = token
        self.timeout = timeout
        self.retries = int(retries)
        self.max_retry_wait = float(max_retry_wait)
        self._key = secrets.token_hex(8)
        self._opener = urllib.request.build_opener(_NoRedirect())
        self._register()

    # -- registry and pickling (DataLoader workers) --------------------------------------------------

    def _register(self):
        with _REGISTRY_LOCK:
            _BY_KEY[self._key] = self
            _BY_ORIGIN[_origin(self.url)] = self

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_opener", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._opener = urllib.request.build_opener(_NoRedirect())
        self._register()

    def __repr__(self) -> str:
        return f"Client({self.url!r}, token={'<set>' if self._token else None})"

    @property
    def key(self) -> str:
        """The random id the webdataset opener finds this client by (never the token)."""
        return self._key

    # -- HTTP ---------------------------------------------------------------------------------------------

    def absolute(self, url: str) -> str:
        """An absolute URL for a server path (``/v1/...``, as listings give them) or an absolute URL."""
        if urllib.parse.urlsplit(url).scheme:
            return url
        if not url.startswith("/"):
            url = "/" + url
        return self.url + url

    def _error(self, method: str, url: str, status: int, headers, body: bytes) -> ApiError:
        code = field = request_id = None
        text = body.decode("utf-8", errors="replace").strip()
        try:
            obj = json.loads(text) if text else None
        except json.JSONDecodeError:
            obj = None
        if isinstance(obj, dict):
            code = obj.get("code")
            text = obj.get("error", text)
            field = obj.get("field")
            request_id = obj.get("request_id")
        if request_id is None and headers is not None:
            request_id = headers.get("x-request-id")
        retry_after = _retry_after_seconds(headers.get("Retry-After")) if headers is not None else None
        return ApiError(
            status,
            code,
            text or http.client.responses.get(status, "error"),
            field=field,
            request_id=request_id,
            method=method,
            url=url,
            retry_after=retry_after,
        )

    def open(
        self,
        method: str,
        url: str,
        body: bytes | None = None,
        content_type: str | None = None,
        headers: dict | None = None,
        timeout: float | None = None,
        ok_statuses: tuple = (),
    ):
        """Sends one request and returns the open ``http.client.HTTPResponse`` of a 2xx answer (or of a
        status in ``ok_statuses``). Raises :class:`ApiError` for any other status, after retrying 429
        and 503 answers after their ``Retry-After``; an idempotent request (GET, HEAD, DELETE) is also
        retried after a refused or broken connection. The token goes only into the Authorization header,
        and only to this client's server (a URL on another host or port is refused).
        """
        url = self.absolute(url)
        if _origin(url) != _origin(self.url):
            # The token is for this server only; the API's listings give paths on the same server.
            raise ValueError(f"{url}: not on this client's server {self.url}; the token is not sent there")
        idempotent = method in ("GET", "HEAD", "DELETE")
        attempt = 0
        while True:
            req = urllib.request.Request(url, data=body, method=method)
            if self._token:
                # Unredirected: never forwarded to another location.
                req.add_unredirected_header("Authorization", f"Bearer {self._token}")
            req.add_header("User-Agent", "vapo-synth-python")
            if content_type:
                req.add_header("Content-Type", content_type)
            for k, v in (headers or {}).items():
                req.add_header(k, v)
            try:
                return self._opener.open(req, timeout=timeout or self.timeout)
            except urllib.error.HTTPError as e:
                if e.code in ok_statuses:
                    return e
                try:
                    data = e.read()
                except (OSError, http.client.HTTPException):
                    data = b""
                finally:
                    e.close()
                err = self._error(method, url, e.code, e.headers, data)
                if e.code in (429, 503) and attempt < self.retries:
                    wait = err.retry_after if err.retry_after is not None else min(2.0**attempt * 0.5, 8.0)
                    time.sleep(min(wait, self.max_retry_wait))
                    attempt += 1
                    continue
                raise err from None
            except (urllib.error.URLError, ConnectionError, socket.timeout, http.client.HTTPException) as e:
                if idempotent and attempt < self.retries:
                    time.sleep(min(2.0**attempt * 0.25, 4.0))
                    attempt += 1
                    continue
                reason = getattr(e, "reason", e)
                raise ConnectionError(f"{method} {url}: {reason}") from e

    def request_json(self, method: str, url: str, payload=None, body: bytes | None = None,
                     content_type: str | None = None, timeout: float | None = None):
        """Sends a request (``payload`` as JSON, or raw ``body``) and returns ``(status, parsed JSON)``."""
        if payload is not None:
            body = json.dumps(payload).encode()
            content_type = "application/json"
        with self.open(method, url, body=body, content_type=content_type, timeout=timeout) as r:
            data = r.read()
            status = r.status
        try:
            return status, json.loads(data) if data else None
        except json.JSONDecodeError as e:
            raise ApiError(status, None, f"the answer is not JSON: {e}", method=method, url=self.absolute(url))

    # -- API --------------------------------------------------------------------------------------------

    def submit(self, spec) -> "Job":
        """``POST /v1/jobs``: submits a ``batch`` job spec (docs/job-spec.md) — a dict, or the path of a
        JSON file (sent as it is). Returns the :class:`Job` (state ``queued``)."""
        if isinstance(spec, (str, os.PathLike)):
            raw = Path(spec).read_bytes()
            try:
                parsed = json.loads(raw)
            except json.JSONDecodeError as e:
                raise ValueError(f"{spec}: not a JSON job spec ({e})") from None
            body = raw
        elif isinstance(spec, dict):
            parsed = spec
            body = json.dumps(spec).encode()
        else:
            raise TypeError(f"submit: spec must be a dict or a path, got {type(spec).__name__}")
        _, view = self.request_json("POST", "/v1/jobs", body=body, content_type="application/json")
        return Job(self, view, spec=parsed)

    def job(self, job_id: str) -> "Job":
        """``GET /v1/jobs/{id}``: the job with this id (ApiError ``not_found`` when unknown)."""
        job_id = str(job_id)
        _, view = self.request_json("GET", f"/v1/jobs/{urllib.parse.quote(job_id, safe='')}")
        return Job(self, view)

    def jobs(self, page_size: int = 100) -> list:
        """``GET /v1/jobs``: every job in submission order, following the ``next`` pages."""
        out = []
        url = f"/v1/jobs?limit={int(page_size)}"
        while url:
            _, page = self.request_json("GET", url)
            out.extend(Job(self, v) for v in page.get("jobs", []))
            url = page.get("next")
        return out

    def upload_object(self, path_or_bundle, filename: str | None = None) -> dict:
        """``POST /v1/objects``: uploads a mesh (docs/http-api.md, "Uploads").

        ``path_or_bundle`` is one mesh file (sent as ``application/octet-stream`` with ``?filename=``),
        a folder (its regular files packed with :mod:`tarfile` into an ``application/x-tar`` bundle:
        OBJ + MTL + textures, glTF + bin + images, optionally ``models_info.json``, or a reconstruction
        set), a ``.tar`` file, or the bytes of a tar. Returns the server's answer: ``{"id", "mesh",
        "use": {"object": id, "obj_id": 1}}``.
        """
        if isinstance(path_or_bundle, (bytes, bytearray)):
            body, ctype, query = bytes(path_or_bundle), "application/x-tar", ""
        else:
            p = Path(path_or_bundle)
            if p.is_dir():
                body, ctype, query = _tar_folder(p), "application/x-tar", ""
            elif p.is_file():
                if p.suffix.lower() == ".tar" and filename is None:
                    body, ctype, query = p.read_bytes(), "application/x-tar", ""
                else:
                    name = filename or p.name
                    body, ctype = p.read_bytes(), "application/octet-stream"
                    query = "?" + urllib.parse.urlencode({"filename": name})
            else:
                raise FileNotFoundError(f"upload_object: {p} is neither a file nor a folder")
        _, answer = self.request_json("POST", "/v1/objects" + query, body=body, content_type=ctype)
        return answer

    def delete_object(self, object_id: str) -> dict:
        """``DELETE /v1/objects/{id}``: deletes an uploaded object (409 while a job names it)."""
        _, answer = self.request_json("DELETE", f"/v1/objects/{urllib.parse.quote(object_id, safe='')}")
        return answer

    def visibility_report(
        self,
        models,
        ids=None,
        views: int | None = None,
        eps: float | None = None,
        n: int | None = None,
        k: int | None = None,
        c: float | None = None,
        format: str = "json",
        timeout: float | None = 600,
        poll_s: float = 0.5,
    ):
        """``POST /v1/reports/visibility``, then polls ``GET /v1/reports/{id}`` until the report is done
        (DESIGN section 9, docs/visibility-report.md).

        ``models`` is a models folder inside one of the server's ``--models-root`` folders; ``ids``,
        ``views``, ``eps``, ``n``, ``k``, ``c`` are sent only when given (the server's defaults
        otherwise). Returns the parsed JSON report for ``format="json"``, the text for ``"md"`` and
        ``"svg"``. A failed report raises ApiError ``report_failed``; ``timeout`` (seconds, None = no
        limit) raises TimeoutError. 429 answers (``--max-concurrent-reports``) are retried after their
        ``Retry-After``.
        """
        if format not in ("json", "md", "markdown", "svg"):
            raise ValueError(f"visibility_report: format must be json, md or svg, got {format!r}")
        req = {"models": str(models)}
        for key, value in (("ids", ids), ("views", views), ("eps", eps), ("n", n), ("k", k), ("c", c)):
            if value is not None:
                req[key] = [int(i) for i in value] if key == "ids" else value
        _, state = self.request_json("POST", "/v1/reports/visibility", payload=req)
        rid = state["id"]
        url = f"/v1/reports/{urllib.parse.quote(rid, safe='')}?format={format}"
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            with self.open("GET", url) as r:
                status, data = r.status, r.read()
            if status == 200:
                if format == "json":
                    return json.loads(data)
                return data.decode("utf-8")
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"visibility report {rid} not done after {timeout} s")
            time.sleep(poll_s)


def _tar_folder(folder: Path) -> bytes:
    """The regular files under ``folder`` as an in-memory ustar archive (names relative to the folder,
    sorted, mode 0644, mtime 0); links to regular files are stored as the files they point at."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for path in sorted(folder.rglob("*")):
            if not path.is_file():
                continue
            rel = path.relative_to(folder).as_posix()
            data = path.read_bytes()
            info = tarfile.TarInfo(rel)
            info.size = len(data)
            info.mode = 0o644
            info.mtime = 0
            tar.addfile(info, io.BytesIO(data))
    return buf.getvalue()


class Job:
    """One job of the service (docs/http-api.md: ``GET /v1/jobs/{id}``).

    ``view`` is the server's last answer (``id``, ``state``, ``images_done``, ``images_total``,
    ``shards_done``, ``shards_total``, ``adapter``, ``error``, ``links``, ...); :meth:`refresh` fetches it
    again. ``spec`` is the job spec when this client submitted it.
    """

    def __init__(self, client: Client, view: dict, spec: dict | None = None):
        self.client = client
        self.view = dict(view)
        self.spec = spec
        self._layout = None

    def __repr__(self) -> str:
        return (
            f"Job({self.id!r}, state={self.state!r}, images {self.view.get('images_done')}"
            f"/{self.view.get('images_total')})"
        )

    @property
    def id(self) -> str:
        """The job's id."""
        return self.view["id"]

    @property
    def state(self) -> str:
        """``queued``, ``running``, ``done``, ``failed`` or ``cancelled`` (as of the last refresh)."""
        return self.view["state"]

    @property
    def error(self) -> str | None:
        """The server's error text of a failed job."""
        return self.view.get("error")

    @property
    def _path(self) -> str:
        return f"/v1/jobs/{urllib.parse.quote(self.id, safe='')}"

    def refresh(self) -> "Job":
        """Fetches the job's view again; returns the job."""
        _, self.view = self.client.request_json("GET", self._path)
        return self

    def wait(self, progress: bool = True, timeout: float | None = None, poll_s: float = 0.5) -> "Job":
        """Polls the job until it is ``done``; returns the job.

        With ``progress``, a bar of images done / images total is drawn on stderr (``tqdm`` when it is
        importable, else a plain text bar). Raises :class:`JobError` when the job ends ``failed`` or
        ``cancelled`` and TimeoutError after ``timeout`` seconds (None = no limit).
        """
        bar = _Progress(self, sys.stderr) if progress else None
        deadline = None if timeout is None else time.monotonic() + timeout
        try:
            while True:
                self.refresh()
                if bar:
                    bar.update()
                if self.state in FINAL_STATES:
                    break
                if deadline is not None and time.monotonic() > deadline:
                    raise TimeoutError(f"job {self.id} still {self.state} after {timeout} s")
                time.sleep(poll_s)
        finally:
            if bar:
                bar.close()
        if self.state != "done":
            raise JobError(self.id, self.state, self.error)
        return self

    def cancel(self) -> "Job":
        """``DELETE /v1/jobs/{id}``: a queued job never starts, a running one stops at its next image;
        complete shards stay. A ``done`` job answers 409 (ApiError ``conflict``)."""
        _, self.view = self.client.request_json("DELETE", self._path)
        return self

    def purge(self) -> dict:
        """``DELETE /v1/jobs/{id}?purge=true``: deletes a finished job, its records and its files."""
        _, answer = self.client.request_json("DELETE", self._path + "?purge=true")
        return answer

    def shards(self) -> list:
        """``GET /v1/jobs/{id}/shards``: every complete shard as a dict ``n``, ``name``
        (``shard-000000.tar``, or ``tars/train_pbr_000000.tar`` in the BOP layout), ``size``, ``sha256``
        and ``url`` (absolute), ordered by ``n``."""
        return self._listing("shards", "n")

    def files(self) -> list:
        """``GET /v1/jobs/{id}/files``: the job's shared files (``job.json``, ``camera.json``,
        ``key_to_shard.json``, ``models/...``, ``models_kp/...``, ``manifests/...``) as dicts ``path``,
        ``size``, ``sha256``, ``url`` (absolute), sorted by path; only complete files."""
        return self._listing("files", "path")

    def _listing(self, what: str, order: str) -> list:
        """``GET /v1/jobs/{id}/{what}``: the entries with absolute URLs, sorted by ``order``."""
        _, listing = self.client.request_json("GET", f"{self._path}/{what}")
        out = []
        for entry in listing.get(what, []):
            entry = dict(entry)
            entry["url"] = self.client.absolute(entry["url"])
            out.append(entry)
        out.sort(key=lambda e: e[order])
        return out

    def read_file(self, path: str) -> bytes:
        """The bytes of one of the job's files (``GET /v1/jobs/{id}/files/{path}``), unverified."""
        _safe_relpath(path, "read_file")
        with self.client.open("GET", self._path + "/files/" + urllib.parse.quote(path)) as r:
            return r.read()

    @property
    def layout(self) -> str | None:
        """``"bop"`` or ``"webdataset"``: from the spec this client submitted, else the job's
        ``job.json``, else the names of its complete shards; None while nothing tells."""
        if self._layout:
            return self._layout
        if self.spec is not None:
            self._layout = (self.spec.get("output") or {}).get("layout", "bop")
            return self._layout
        try:
            info = json.loads(self.read_file("job.json"))
            self._layout = info.get("layout") or (info.get("spec", {}).get("output") or {}).get("layout", "bop")
            return self._layout
        except (ApiError, ValueError, KeyError, AttributeError):
            pass
        shards = self.shards()
        if shards:
            self._layout = "bop" if shards[0]["name"].startswith("tars/") else "webdataset"
        return self._layout

    def download(
        self,
        dir,
        files: bool = True,
        shards: bool = True,
        extract: bool = False,
        wait: bool = True,
        retries: int = 3,
        progress: bool = False,
    ) -> dict:
        """Downloads the job into ``dir``: shards under their names (``shard-000000.tar``,
        ``tars/train_pbr_000000.tar``) and the shared files under their paths, all confined to ``dir``.

        - With ``wait`` (default) a job still queued or running is waited for first (JobError if it
          fails); without, what is complete now is fetched.
        - A file already present with the listing's size and sha256 is skipped.
        - A file is written as ``<name>.part`` and renamed when complete; a broken connection resumes
          with ``Range: bytes=N-`` (up to ``retries`` times per file; a ``.part`` left by an earlier call
          is resumed too).
        - Every file's sha256 is checked against the listing: a mismatch deletes the ``.part`` and raises
          :class:`ShardIntegrityError`.
        - ``extract`` (BOP layout): unpacks each chunk tar (members ``train_pbr/{n:06d}/...``) into
          ``dir``, so that ``dir`` is a BOP dataset root (``models/``, ``models_kp/``, ``camera.json``,
          ``train_pbr/``) that :class:`vapo_synth.bop.BopDataset` reads.

        Returns ``{"downloaded": [...], "skipped": [...], "extracted": [...]}`` (relative paths).
        """
        root = Path(dir)
        root.mkdir(parents=True, exist_ok=True)
        if wait and self.refresh().state not in FINAL_STATES:
            self.wait(progress=progress)
        entries = []
        if files:
            entries += [(f["path"], f) for f in self.files()]
        shard_list = self.shards() if (shards or extract) else []
        if shards or extract:
            entries += [(s["name"], s) for s in shard_list]
        result = {"downloaded": [], "skipped": [], "extracted": []}
        for rel, entry in entries:
            dest = _confined(root, rel, "download")
            fetched = _fetch(self.client, entry["url"], dest, int(entry["size"]), entry["sha256"], rel, retries)
            result["downloaded" if fetched else "skipped"].append(rel)
        if extract:
            for s in shard_list:
                if not s["name"].startswith("tars/"):
                    raise ValueError(
                        f"download(extract=True): shard {s['name']} is not a BOP chunk tar (a webdataset "
                        "job's shards are read as they are: see webdataset_pipeline)"
                    )
                tar_path = _confined(root, s["name"], "extract")
                if _extract_chunk(tar_path, root):
                    result["extracted"].append(s["name"])
        return result


def _fetch(client: Client, url: str, dest: Path, size: int, sha256: str, name: str, retries: int) -> bool:
    """Downloads ``url`` into ``dest`` (via ``dest.part``, resuming with Range) and checks size and sha256.
    Returns False when ``dest`` was already complete."""
    if dest.is_file() and dest.stat().st_size == size and _sha256_file(dest) == sha256:
        return False
    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".part")
    attempts = 0
    while True:
        have = part.stat().st_size if part.is_file() else 0
        if have > size:
            part.unlink()
            have = 0
        if have < size:
            headers = {"Range": f"bytes={have}-"} if have else {}
            try:
                resp = client.open("GET", url, headers=headers, ok_statuses=(416,))
            except ConnectionError:
                if attempts >= retries:
                    raise
                attempts += 1
                continue
            with resp:
                if resp.status == 416:
                    # The part is not a prefix the server can continue: start again.
                    part.unlink(missing_ok=True)
                    attempts += 1
                    if attempts > retries:
                        raise ConnectionError(f"{name}: the server refused to resume at byte {have}")
                    continue
                if resp.status == 206:
                    cr = resp.headers.get("Content-Range", "")
                    if not cr.startswith(f"bytes {have}-"):
                        raise ConnectionError(f"{name}: asked for bytes {have}-, got Content-Range {cr!r}")
                    mode = "ab"
                else:
                    have, mode = 0, "wb"
                with open(part, mode) as out:
                    try:
                        while True:
                            block = resp.read(_CHUNK)
                            if not block:
                                break
                            out.write(block)
                    except (OSError, http.client.HTTPException):
                        pass  # a cut connection: what arrived is kept and resumed below
            got = part.stat().st_size
            if got < size:
                if attempts >= retries:
                    raise ConnectionError(
                        f"{name}: the connection broke after {got} of {size} bytes "
                        f"({retries} resumes); call download() again to resume from {part.name}"
                    )
                attempts += 1
                continue
            if got > size:
                part.unlink()
                raise ShardIntegrityError(name, str(size), str(got), url, what="size")
        digest = _sha256_file(part)
        if digest != sha256:
            part.unlink()
            raise ShardIntegrityError(name, sha256, digest, url)
        os.replace(part, dest)
        return True


_CHUNK_TAR = re.compile(r"^(?P<split>[A-Za-z0-9_.-]+)_(?P<n>\d{6})\.tar$")


def _extract_chunk(tar_path: Path, root: Path) -> bool:
    """Unpacks a BOP chunk tar ``tars/{split}_{n:06d}.tar`` (docs/file-formats.md: members
    ``{split}/{n:06d}/...``, regular files only) into ``root``; a member outside its chunk folder is
    refused. Returns False when every member is already there with its size."""
    m = _CHUNK_TAR.match(tar_path.name)
    if not m:
        raise ValueError(f"{tar_path.name}: not a BOP chunk tar name ({{split}}_{{n:06d}}.tar)")
    prefix = f"{m['split']}/{m['n']}/"
    root_r = root.resolve()
    with tarfile.open(tar_path, mode="r:") as tar:
        members = tar.getmembers()
        todo = []
        for m in members:
            if m.isdir():
                continue
            if not m.isfile():
                raise ValueError(f"{tar_path.name}: member {m.name} is not a regular file")
            _safe_relpath(m.name, tar_path.name)
            if not m.name.startswith(prefix):
                raise ValueError(f"{tar_path.name}: member {m.name} is outside its chunk folder {prefix}")
            dest = _confined(root, m.name, tar_path.name)
            if not dest.is_file() or dest.stat().st_size != m.size:
                todo.append((m, dest))
        for m, dest in todo:
            dest.parent.mkdir(parents=True, exist_ok=True)
            if root_r not in dest.parent.resolve().parents and dest.parent.resolve() != root_r:
                raise ValueError(f"{tar_path.name}: member {m.name} resolves outside {root}")
            src = tar.extractfile(m)
            tmp = dest.with_name(dest.name + ".part")
            with open(tmp, "wb") as out:
                for block in iter(lambda: src.read(_CHUNK), b""):
                    out.write(block)
            os.replace(tmp, dest)
    return bool(todo)


class _Progress:
    """images_done / images_total of a job on a stream: tqdm when importable, else a text bar."""

    def __init__(self, job: Job, stream):
        self.job = job
        self.stream = stream
        self.last = 0
        self.tqdm = None
        try:
            from tqdm import tqdm  # optional

            self.tqdm = tqdm(total=job.view.get("images_total") or None, unit="img", file=stream,
                             desc=f"job {job.id}")
        except Exception:
            self.tqdm = None
        self.drawn = False

    def update(self):
        v = self.job.view
        done, total = int(v.get("images_done") or 0), int(v.get("images_total") or 0)
        if self.tqdm is not None:
            if total and self.tqdm.total != total:
                self.tqdm.total = total
            self.tqdm.update(max(0, done - self.last))
            self.tqdm.set_postfix_str(v.get("state", ""))
            self.last = done
            return
        width = 30
        filled = int(width * done / total) if total else 0
        bar = "#" * filled + "-" * (width - filled)
        self.stream.write(f"\rjob {self.job.id} [{bar}] {done}/{total} images ({v.get('state')})")
        self.stream.flush()
        self.drawn = True

    def close(self):
        if self.tqdm is not None:
            self.tqdm.close()
        elif self.drawn:
            self.stream.write("\n")
            self.stream.flush()
