"""Readers for vapo-synth's other outputs: object cards, the visibility report, shard manifests.

- :func:`read_card`: ``models_kp/obj_{id:06d}.npz`` + ``.json`` (DESIGN section 4; src/objects/card.rs;
  docs/file-formats.md "Object cards").
- :func:`read_report`: ``report.json`` of ``vapo-synth report visibility`` or ``GET /v1/reports/{id}``
  (DESIGN section 9; src/report/visibility.rs; docs/visibility-report.md).
- :func:`read_manifest` / :func:`verify_shard` / :func:`verify_output`: ``manifests/shard-{n:06d}.json``
  (DESIGN section 8; src/dataset/manifest.rs): every file of a shard with its size and sha256, paths
  relative to the output root.
"""

from __future__ import annotations

import hashlib
import os
import re
import tarfile
from dataclasses import dataclass, field
from pathlib import Path

from .decode import decode_json, decode_kp_npz
from .errors import ShardIntegrityError

__all__ = [
    "CARD_FORMAT_VERSIONS",
    "read_card",
    "TopK",
    "VisibilityStats",
    "VisibilityReport",
    "read_report",
    "ManifestFile",
    "Manifest",
    "read_manifest",
    "FileMismatch",
    "ShardVerification",
    "ShardVerificationError",
    "verify_shard",
    "verify_output",
]

#: Card format versions this reader understands (src/objects/card.rs ``CARD_FORMAT_VERSION``).
CARD_FORMAT_VERSIONS = (1, 2)

_CARD_NAME = re.compile(r"^obj_(\d{6})\.(npz|json)$")


# --------------------------------------------------------------------------------------------- cards


def read_card(path_or_dir, obj_id=None) -> dict:
    """Reads an object card (DESIGN section 4): ``obj_{id:06d}.npz`` and its ``.json``.

    ``path_or_dir`` is the ``.npz`` or ``.json`` file of the card, or a folder with ``obj_id``: the
    ``models_kp/`` folder or a dataset / job output root that holds one.

    Returns a dict with the npz's arrays -- ``keypoints`` f32 (N, 3) (mm, model frame), ``normals`` f32
    (N, 3), ``vertex_ids`` i64 (N,) (-1 for surface samples), ``knn`` i32 (N, k), ``t_ppr`` f32 (N, N),
    and when present ``p_sym`` i32 (M,) and ``source_mesh`` i32 (N,) -- plus ``obj_id`` (int), ``json``
    (the card JSON: ``card_format_version``, ``source``, ``n``, ``k``, ``c``, ``diameter``,
    ``model_info`` with the symmetries, ``keypoints_from_samples``, ``p_sym_view``, ...), ``npz_path`` and
    ``json_path``. Raises ``FileNotFoundError`` for a missing file and ``ValueError`` naming the file for
    a card of an unknown version or with arrays that do not fit its JSON.
    """
    p = Path(path_or_dir)
    if p.is_dir():
        if obj_id is None:
            raise ValueError(f"{p}: is a folder: give obj_id to read a card from it")
        d = p / "models_kp" if (p / "models_kp").is_dir() and not (p / f"obj_{int(obj_id):06d}.npz").exists() else p
        npz_path = d / f"obj_{int(obj_id):06d}.npz"
        json_path = d / f"obj_{int(obj_id):06d}.json"
    else:
        m = _CARD_NAME.match(p.name)
        if not m:
            raise ValueError(f"{p}: not a card file (expected obj_XXXXXX.npz or .json) nor a folder")
        if obj_id is not None and int(obj_id) != int(m.group(1)):
            raise ValueError(f"{p}: is the card of object {int(m.group(1))}, not {obj_id}")
        obj_id = int(m.group(1))
        npz_path = p.with_suffix(".npz")
        json_path = p.with_suffix(".json")
    obj_id = int(obj_id)
    for f in (npz_path, json_path):
        if not f.is_file():
            raise FileNotFoundError(f"{f}: no such card file")
    try:
        js = decode_json(json_path.read_bytes())
    except ValueError as e:
        raise ValueError(f"{json_path}: {e}") from None
    if not isinstance(js, dict):
        raise ValueError(f"{json_path}: expected a JSON object")
    version = js.get("card_format_version")
    if version not in CARD_FORMAT_VERSIONS:
        raise ValueError(
            f"{json_path}: card format version {version!r} (this reader knows {list(CARD_FORMAT_VERSIONS)})"
        )
    if js.get("obj_id") != obj_id:
        raise ValueError(f"{json_path}: obj_id is {js.get('obj_id')!r}, the file name says {obj_id}")
    try:
        arrays = decode_kp_npz(npz_path.read_bytes())
    except ValueError as e:
        raise ValueError(f"{npz_path}: {e}") from None
    n, k = js.get("n"), js.get("k")
    shapes = {
        "keypoints": (n, 3),
        "normals": (n, 3),
        "vertex_ids": (n,),
        "knn": (n, k),
        "t_ppr": (n, n),
    }
    for name, shape in shapes.items():
        if name not in arrays:
            raise ValueError(f"{npz_path}: array {name!r} is missing")
        if arrays[name].shape != shape:
            raise ValueError(f"{npz_path}: {name} has shape {arrays[name].shape}, the JSON says {shape}")
    if "source_mesh" in arrays and arrays["source_mesh"].shape != (n,):
        raise ValueError(f"{npz_path}: source_mesh has shape {arrays['source_mesh'].shape}, expected ({n},)")
    out = dict(arrays)
    out["obj_id"] = obj_id
    out["json"] = js
    out["npz_path"] = str(npz_path)
    out["json_path"] = str(json_path)
    return out


# -------------------------------------------------------------------------------- visibility report


@dataclass
class TopK:
    """Precision of the top-k keypoints by PPR importance (``k`` is ``"N_in/2"``, ``"N'"`` or ``"128"``)."""

    k: str
    selected: int
    truly_visible: int
    precision: float

    @classmethod
    def from_dict(cls, d):
        return cls(k=str(d["k"]), selected=int(d["selected"]), truly_visible=int(d["truly_visible"]),
                   precision=float(d["precision"]))


@dataclass
class VisibilityStats:
    """One object's row of the report (or the overall row, ``obj_id`` ``None``): confusion counts of the
    back-face rule against ray tracing over its views, binary precision / accuracy / recall, top-k PPR
    precisions and the paper's values where known (src/report/visibility.rs ``VisibilityStats``)."""

    obj_id: int | None
    name: str | None
    views: int
    keypoints: int
    true_positive: int
    false_positive: int
    true_negative: int
    false_negative: int
    binary_precision: float
    binary_accuracy: float
    binary_recall: float
    ppr_top_k: list
    paper_binary: float | None = None
    paper_ppr: float | None = None

    @classmethod
    def from_dict(cls, d):
        try:
            return cls(
                obj_id=None if d.get("obj_id") is None else int(d["obj_id"]),
                name=d.get("name"),
                views=int(d["views"]),
                keypoints=int(d["keypoints"]),
                true_positive=int(d["true_positive"]),
                false_positive=int(d["false_positive"]),
                true_negative=int(d["true_negative"]),
                false_negative=int(d["false_negative"]),
                binary_precision=float(d["binary_precision"]),
                binary_accuracy=float(d["binary_accuracy"]),
                binary_recall=float(d["binary_recall"]),
                ppr_top_k=[TopK.from_dict(t) for t in d.get("ppr_top_k", [])],
                paper_binary=d.get("paper_binary"),
                paper_ppr=d.get("paper_ppr"),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"visibility report: malformed statistics ({e!r})") from None

    def top_k(self, k):
        """The :class:`TopK` entry named ``k`` (``"N_in/2"``, ``"N'"``, ``"128"``)."""
        for t in self.ppr_top_k:
            if t.k == k:
                return t
        raise KeyError(k)


@dataclass
class VisibilityReport:
    """The visibility report (DESIGN section 9): ``options`` (``views``, ``eps_fraction``), one
    :class:`VisibilityStats` per object and ``overall``; ``raw`` is the JSON as read. ``report[obj_id]``
    gives an object's row; ``report.to_dict()`` the JSON."""

    options: dict
    objects: list
    overall: VisibilityStats
    raw: dict = field(repr=False, default_factory=dict)

    @classmethod
    def from_dict(cls, d):
        """Builds the report from its JSON (as a dict), e.g. the body of ``GET /v1/reports/{id}``."""
        if not isinstance(d, dict):
            raise ValueError(f"visibility report: expected a JSON object, got {type(d).__name__}")
        for key in ("options", "objects", "overall"):
            if key not in d:
                raise ValueError(f"visibility report: no {key!r}")
        if not isinstance(d["objects"], list):
            raise ValueError("visibility report: 'objects' is not a list")
        return cls(
            options=dict(d["options"]),
            objects=[VisibilityStats.from_dict(o) for o in d["objects"]],
            overall=VisibilityStats.from_dict(d["overall"]),
            raw=d,
        )

    def __getitem__(self, obj_id):
        for o in self.objects:
            if o.obj_id == obj_id:
                return o
        raise KeyError(obj_id)

    def to_dict(self):
        return self.raw


def read_report(path) -> VisibilityReport:
    """Reads a visibility report: ``report.json``, or the folder ``vapo-synth report visibility --out``
    wrote (holding ``report.json``). Returns a :class:`VisibilityReport`."""
    p = Path(path)
    if p.is_dir():
        p = p / "report.json"
    try:
        d = decode_json(p.read_bytes())
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from None
    try:
        return VisibilityReport.from_dict(d)
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from None


# ----------------------------------------------------------------------------------------- manifests


@dataclass(frozen=True)
class ManifestFile:
    """One file of a shard: ``path`` relative to the output root, ``size`` in bytes, ``sha256`` hex."""

    path: str
    size: int
    sha256: str


@dataclass
class Manifest:
    """A shard manifest (src/dataset/manifest.rs): shard number, layout (``bop`` / ``webdataset``), the
    job's images ``first_image .. first_image + images``, the spec's and inputs' sha256, the asset
    ``inputs``, the binary version, the adapter, the canonical ``tar`` and every ``files`` entry (paths
    relative to the output root; the tar is listed too). ``raw`` is the JSON as read."""

    shard: int
    layout: str
    first_image: int
    images: int
    spec_sha256: str
    inputs_sha256: str
    binary_version: str
    adapter: object
    tar: str
    files: list
    inputs: list = field(default_factory=list)
    raw: dict = field(repr=False, default_factory=dict)
    path: str | None = None

    @classmethod
    def from_dict(cls, d, path=None):
        """Builds a manifest from its JSON (as a dict)."""
        where = f"{path}: " if path else ""
        if not isinstance(d, dict):
            raise ValueError(f"{where}manifest: expected a JSON object")
        try:
            files = [ManifestFile(str(f["path"]), int(f["size"]), str(f["sha256"]).lower()) for f in d["files"]]
            m = cls(
                shard=int(d["shard"]),
                layout=str(d["layout"]),
                first_image=int(d["first_image"]),
                images=int(d["images"]),
                spec_sha256=str(d["spec_sha256"]),
                inputs_sha256=str(d.get("inputs_sha256", "")),
                binary_version=str(d["binary_version"]),
                adapter=d.get("adapter"),
                tar=str(d["tar"]),
                files=files,
                inputs=list(d.get("inputs", [])),
                raw=d,
                path=None if path is None else str(path),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{where}manifest: missing or malformed field ({e!r})") from None
        for f in files:
            if f.path.startswith("/") or ".." in f.path.split("/"):
                raise ValueError(f"{where}manifest: file path {f.path!r} leaves the output root")
        return m

    def file(self, path):
        """The :class:`ManifestFile` of ``path`` (relative to the output root)."""
        for f in self.files:
            if f.path == path:
                return f
        raise KeyError(path)

    @property
    def tar_file(self):
        """The entry of the shard's canonical tar."""
        return self.file(self.tar)

    @property
    def chunk_prefix(self):
        """``train_pbr/{n:06d}/`` for a BOP shard (the folder its non-tar files live in), else ``None``."""
        if self.layout != "bop":
            return None
        others = [f.path for f in self.files if f.path != self.tar]
        if not others:
            return None
        parts = [p.split("/") for p in others]
        common = []
        for segs in zip(*[p[:-1] for p in parts]):
            if all(s == segs[0] for s in segs):
                common.append(segs[0])
            else:
                break
        return "/".join(common) + "/" if common else None


def read_manifest(path) -> Manifest:
    """Reads ``manifests/shard-{n:06d}.json`` (a path, or bytes / a dict are accepted by
    :meth:`Manifest.from_dict` and :func:`verify_shard`). Returns a :class:`Manifest`."""
    p = Path(path)
    try:
        d = decode_json(p.read_bytes())
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from None
    return Manifest.from_dict(d, path=p)


@dataclass(frozen=True)
class FileMismatch:
    """A listed file whose ``what`` (``size`` or ``sha256``) differs: ``expected`` from the manifest,
    ``actual`` from the bytes."""

    path: str
    what: str
    expected: str
    actual: str


@dataclass
class ShardVerification:
    """What :func:`verify_shard` found. ``kind`` is what was checked (``root``, ``chunk`` or ``tar``);
    ``checked``: the listed files that were present and equal; ``missing``: listed files absent;
    ``mismatched``: :class:`FileMismatch` entries; ``extra``: files in the checked chunk folder or tar
    that the manifest does not list; ``skipped``: listed files outside what was given (the tar, when a
    chunk folder was given); ``errors``: other problems (an unreadable tar). ``ok`` is true when nothing
    is missing, mismatched, extra or in error. All paths are the manifest's (relative to the output
    root)."""

    manifest: Manifest
    target: str
    kind: str
    checked: list = field(default_factory=list)
    missing: list = field(default_factory=list)
    mismatched: list = field(default_factory=list)
    extra: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    errors: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not (self.missing or self.mismatched or self.extra or self.errors)

    @property
    def bad_files(self) -> list:
        """Every path at fault (missing, mismatched, extra), sorted."""
        return sorted(set(self.missing) | {m.path for m in self.mismatched} | set(self.extra))

    def problems(self) -> list:
        """One line per problem, for people."""
        lines = [f"{p}: missing" for p in self.missing]
        lines += [f"{m.path}: {m.what} differs (manifest {m.expected}, file {m.actual})" for m in self.mismatched]
        lines += [f"{p}: not listed in the manifest" for p in self.extra]
        lines += list(self.errors)
        return lines

    def raise_for_errors(self):
        """Raises :class:`ShardVerificationError` unless :attr:`ok`."""
        if not self.ok:
            raise ShardVerificationError(self)
        return self


class ShardVerificationError(ShardIntegrityError):
    """A shard that does not verify against its manifest (a :class:`~vapo_synth.errors.ShardIntegrityError`).
    ``result`` is the :class:`ShardVerification`; ``name`` the first path at fault."""

    def __init__(self, result: ShardVerification):
        self.result = result
        first = result.mismatched[0] if result.mismatched else None
        bad = result.bad_files
        name = first.path if first else (bad[0] if bad else result.target)
        what = first.what if first else ("file" if bad else "shard")
        expected = first.expected if first else "listed"
        actual = first.actual if first else ("missing" if result.missing else "unlisted")
        super().__init__(name, expected, actual, url=result.target, what=what)

    def __str__(self):
        r = self.result
        lines = r.problems()
        head = f"shard {r.manifest.shard} ({r.kind} {r.target}) does not verify against its manifest"
        shown = lines[:20] + ([f"... and {len(lines) - 20} more"] if len(lines) > 20 else [])
        return head + ": " + "; ".join(shown)

    def __reduce__(self):
        return (ShardVerificationError, (self.result,))


def _sha256_file(path):
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        while True:
            b = f.read(1 << 20)
            if not b:
                break
            h.update(b)
            size += len(b)
    return size, h.hexdigest()


def _check(result, entry, size, sha):
    if size is None:
        result.missing.append(entry.path)
    elif size != entry.size:
        result.mismatched.append(FileMismatch(entry.path, "size", str(entry.size), str(size)))
    elif sha != entry.sha256:
        result.mismatched.append(FileMismatch(entry.path, "sha256", entry.sha256, sha))
    else:
        result.checked.append(entry.path)


def _check_file(result, entry, path):
    p = Path(path)
    if not p.is_file():
        _check(result, entry, None, None)
        return
    size = p.stat().st_size
    if size != entry.size:
        _check(result, entry, size, None)
        return
    _check(result, entry, *_sha256_file(p))


def _files_under(d: Path):
    out = []
    for dirpath, dirnames, filenames in os.walk(d):
        dirnames.sort()
        rel = Path(dirpath).relative_to(d).as_posix()
        for n in filenames:
            out.append(n if rel == "." else f"{rel}/{n}")
    return sorted(out)


def _as_manifest(m):
    if isinstance(m, Manifest):
        return m
    if isinstance(m, dict):
        return Manifest.from_dict(m)
    if isinstance(m, (bytes, bytearray)):
        return Manifest.from_dict(decode_json(bytes(m)))
    return read_manifest(m)


def verify_shard(manifest, shard, strict: bool = False) -> ShardVerification:
    """Checks a shard against its manifest: every listed file's size and sha256, and no unlisted files.

    ``manifest`` is the manifest's path, its JSON dict (or bytes) or a :class:`Manifest`. ``shard`` is
    one of:

    - the job's output root (the folder holding ``manifests/``): every listed file is checked where the
      manifest says (the BOP chunk's files and the tar; a webdataset shard's tar), and files in the
      BOP chunk folder that the manifest does not list are ``extra``;
    - a BOP chunk folder (``root/train_pbr/{n:06d}``, or a copy of it anywhere): the listed files of the
      chunk, relative to it; the tar is ``skipped``;
    - a tar file (the shard's canonical tar, possibly moved or renamed): its size and sha256 against
      the manifest's ``tar`` entry, and, for BOP, every listed chunk file against the tar member of the
      same name (``extra`` = members not listed).

    Returns a :class:`ShardVerification`; with ``strict=True`` raises :class:`ShardVerificationError`
    (a :class:`~vapo_synth.errors.ShardIntegrityError`) when it does not verify.
    """
    m = _as_manifest(manifest)
    target = Path(shard)
    tar_entry = None
    try:
        tar_entry = m.tar_file
    except KeyError:
        pass
    non_tar = [f for f in m.files if f.path != m.tar]
    prefix = m.chunk_prefix
    if target.is_file():
        result = ShardVerification(m, str(target), "tar")
        if tar_entry is None:
            result.errors.append(f"manifest lists no entry for its tar {m.tar}")
        else:
            _check_file(result, tar_entry, target)
        _verify_tar_members(result, target, non_tar)
    elif target.is_dir():
        is_root = (target / "manifests").is_dir() or (target / m.tar).exists() or (
            prefix is not None and (target / prefix).is_dir()
        )
        if not is_root and prefix is None:
            is_root = True
        if is_root:
            result = ShardVerification(m, str(target), "root")
            for f in m.files:
                _check_file(result, f, target / f.path)
            if prefix is not None and (target / prefix).is_dir():
                listed = {f.path for f in m.files}
                for rel in _files_under(target / prefix):
                    if prefix + rel not in listed:
                        result.extra.append(prefix + rel)
        else:
            result = ShardVerification(m, str(target), "chunk")
            listed = set()
            for f in m.files:
                if f.path.startswith(prefix):
                    rel = f.path[len(prefix):]
                    listed.add(rel)
                    _check_file(result, f, target / rel)
                else:
                    result.skipped.append(f.path)
            for rel in _files_under(target):
                if rel not in listed:
                    result.extra.append(prefix + rel)
    else:
        result = ShardVerification(m, str(target), "missing")
        result.errors.append(f"{target}: no such file or folder")
        result.missing.extend(f.path for f in m.files)
    if strict:
        result.raise_for_errors()
    return result


def _verify_tar_members(result, tar_path, listed):
    """Checks the listed (non-tar) files against the members of ``tar_path`` with the same names."""
    want = {f.path: f for f in listed}
    seen = set()
    try:
        with tarfile.open(tar_path, "r:") as tf:
            for member in tf:
                name = member.name
                if name.startswith("./"):
                    name = name[2:]
                if member.isdir():
                    continue
                if not member.isfile():
                    result.errors.append(f"{name}: tar member is not a regular file")
                    continue
                entry = want.get(name)
                if entry is None:
                    result.extra.append(name)
                    continue
                if name in seen:
                    result.errors.append(f"{name}: tar member appears twice")
                    continue
                seen.add(name)
                f = tf.extractfile(member)
                h = hashlib.sha256()
                size = 0
                while True:
                    b = f.read(1 << 20)
                    if not b:
                        break
                    h.update(b)
                    size += len(b)
                _check(result, entry, size, h.hexdigest())
    except (tarfile.TarError, OSError, EOFError) as e:
        result.errors.append(f"{tar_path}: unreadable tar ({e})")
    for path in want:
        if path not in seen and path not in result.missing and not any(
            x.path == path for x in result.mismatched
        ):
            result.missing.append(path)


def verify_output(root, strict: bool = False) -> list:
    """Verifies every shard of an output root (``root/manifests/shard-*.json``, in order) with
    :func:`verify_shard`; returns the :class:`ShardVerification` list (``strict=True`` raises at the
    first shard that does not verify)."""
    root = Path(root)
    mdir = root / "manifests"
    if not mdir.is_dir():
        raise FileNotFoundError(f"{mdir}: no manifests folder")
    out = []
    for p in sorted(mdir.glob("shard-*.json")):
        out.append(verify_shard(p, root, strict=strict))
    return out
