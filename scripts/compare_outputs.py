#!/usr/bin/env python3
"""Compare two output trees of the same jobs (scripts/compare_outputs.sh writes them).

    python3 scripts/compare_outputs.py BASE_DIR NEW_DIR

Every file must be byte for byte identical, except:
- `job.json`: equal after dropping `last_run` (the run's timings);
- `kp/*.npz` (and `.kp.npz` tar members): member by member, `v_ex`, `v_in`, `v`, `selected`, `fallback`
  and every other member identical, `importance` within 1e-6 relative (another build may regroup f64
  sums);
- tars: the same members in the same order, each member compared by these rules;
- manifests: equal except the size and sha256 of `.npz` and `.tar` entries, whose contents are compared
  by the rules above.
Log files next to the job folders are not compared. Exits 1 on any difference.
"""
import io
import json
import pathlib
import sys
import tarfile
import zipfile

import numpy as np

EXACT_NPZ = {"v_ex", "v_in", "v", "selected", "fallback"}


def npz_diff(a: bytes, b: bytes) -> str | None:
    za, zb = np.load(io.BytesIO(a)), np.load(io.BytesIO(b))
    if sorted(za.files) != sorted(zb.files):
        return f"members {sorted(za.files)} != {sorted(zb.files)}"
    for k in za.files:
        x, y = za[k], zb[k]
        if x.shape != y.shape or x.dtype != y.dtype:
            return f"{k}: {x.dtype}{x.shape} != {y.dtype}{y.shape}"
        if k == "importance":
            scale = np.maximum(np.abs(x), np.abs(y))
            bad = np.abs(x - y) > 1e-6 * np.where(scale > 0, scale, 1)
            if bad.any():
                return f"importance: {bad.sum()} values differ by more than 1e-6 relative"
        elif not np.array_equal(x, y):
            return f"{k}: differs"
    return None


def member_diff(name: str, a: bytes, b: bytes) -> str | None:
    if a == b:
        return None
    if name.endswith(".npz"):
        return npz_diff(a, b)
    return "bytes differ"


def tar_diff(a: pathlib.Path, b: pathlib.Path) -> list[str]:
    out = []
    with tarfile.open(a) as ta, tarfile.open(b) as tb:
        ma, mb = ta.getmembers(), tb.getmembers()
        if [m.name for m in ma] != [m.name for m in mb]:
            return ["member lists differ"]
        for x, y in zip(ma, mb):
            if (x.mode, x.uid, x.gid, x.mtime, x.type) != (y.mode, y.uid, y.gid, y.mtime, y.type):
                out.append(f"{x.name}: header differs")
            d = member_diff(x.name, ta.extractfile(x).read(), tb.extractfile(y).read())
            if d:
                out.append(f"{x.name}: {d}")
    return out


def manifest_diff(a: bytes, b: bytes) -> str | None:
    ja, jb = json.loads(a), json.loads(b)
    for j in (ja, jb):
        for f in j.get("files", []):
            if f["path"].endswith((".npz", ".tar")):
                f.pop("size"), f.pop("sha256")
    return None if ja == jb else "differs beyond npz/tar hashes"


def file_diff(rel: str, a: pathlib.Path, b: pathlib.Path) -> list[str]:
    ba, bb = a.read_bytes(), b.read_bytes()
    if rel.endswith(".tar"):
        return [] if ba == bb else tar_diff(a, b)
    if ba == bb:
        return []
    name = pathlib.PurePosixPath(rel).name
    if name == "job.json":
        ja, jb = json.loads(ba), json.loads(bb)
        ja.pop("last_run", None), jb.pop("last_run", None)
        return [] if ja == jb else ["differs beyond last_run"]
    if "/manifests/" in f"/{rel}":
        d = manifest_diff(ba, bb)
        return [d] if d else []
    d = member_diff(rel, ba, bb)
    return [d] if d else []


def main() -> int:
    base, new = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
    files = lambda root: {
        p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and p.parent != root
    }
    fa, fb = files(base), files(new)
    problems = [f"only in base: {r}" for r in sorted(fa - fb)]
    problems += [f"only in new: {r}" for r in sorted(fb - fa)]
    exact = 0
    for rel in sorted(fa & fb):
        d = file_diff(rel, base / rel, new / rel)
        problems += [f"{rel}: {x}" for x in d]
        exact += (base / rel).read_bytes() == (new / rel).read_bytes()
    for job in sorted({r.split("/")[0] for r in fa | fb}):
        n = sum(1 for r in fa & fb if r.startswith(job + "/"))
        print(f"{job}: {n} files compared")
    print(f"{len(fa & fb)} files in both, {exact} byte-identical")
    if problems:
        print(f"{len(problems)} differences:")
        for p in problems[:50]:
            print("  " + p)
        return 1
    print("outputs identical (job.json without last_run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
