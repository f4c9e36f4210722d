#!/usr/bin/env python3
"""Python peer of `vapo-synth bench pipeline` (issue 20): the CPU side of labelled BOP images, done the way
a Python user would (PIL encoders, numpy labels, json, tarfile, hashlib, one process per core), on the
same replayed render buffers.

Usage (Python >= 3.11 for hashlib.file_digest; numpy and pillow):
    vapo-synth bench pipeline --record 10 --images 10 --out WORK --dump DUMP --keep   # makes DUMP and WORK
    OPENBLAS_NUM_THREADS=1 python bench/peers/pipeline_python.py --dump DUMP \
        --cards WORK/recorded/models_kp --out PYOUT --images 200 [--processes P] [--keep]

Input (written by `bench pipeline --dump DUMP`), DUMP/view_{i:04d}.npz with
    rgb u8 (H,W,3); depth f32 (H,W) mm (0 = no surface, background already filled); ids i32 (H,W)
    (0 = none, k+1 = instance k; the first n are the targets, later ids are distractors or the plane);
    mask u8 (n,H,W) full silhouettes 0/255; silhouette i64 (n,5) = [px_count_all, bbox_obj x, y, w, h]
    (bbox -1s when empty); cam_R_m2c f64 (n,3,3); cam_t_m2c f64 (n,3) mm; obj_id i64 (n,); cam_K f64 (3,3);
    optionally cam_R_w2c f64 (3,3) and cam_t_w2c f64 (3,) mm (then written into scene_camera.json too, as
    vapo-synth writes them; a dump without them gives scene_camera entries of cam_K and depth_scale only).
and the object cards CARDS/obj_{id:06d}.npz (keypoints f32 (N,3), normals f32 (N,3), t_ppr f32 (N,N)).
Views and cards are loaded (cards converted to float64 once) before the clock starts; the worker processes
are forked after that and read them in place (the Rust replay likewise holds its recording in memory).

Work per image g (view g % views, so the views are cycled as the Rust replay cycles them), in its chunk c
with im_id = g - c * chunk_size, each step timed with time.process_time() as the stage named in brackets:
  [rgb_encode]    JPEG, quality 95, PIL, with the spec's chroma sampling (--jpeg-chroma: 420, the example's
                  and PIL's default, subsampling=2; 444 is subsampling=0; auto is 444 at quality >= 90).
  [depth_encode]  q = round(depth / depth_scale) in float64 (half up, which is Rust's f64::round for these
                  non-negative values), values outside 1..65535 written 0; 16-bit grey PNG with PIL at
                  compress_level=1.
  [masks_gt_info] per target k: the visible mask ids == k+1 (0/255), and its scene_gt_info entry with numpy
                  (bop_toolkit's calc_gt_info fields, src/dataset/gt_info.rs): bbox_obj = the dumped whole
                  silhouette's box, bbox_visib = [x_min, y_min, x_max - x_min, y_max - y_min] of the visible
                  mask, both [-1]*4 when px_count_visib = 0; px_count_all = the whole silhouette's count;
                  px_count_valid = pixels of the in-image full mask whose written depth is valid (1..65535);
                  px_count_visib; visib_fract = px_count_visib / px_count_all (0 when px_count_all = 0).
  [labels]        per target (DESIGN.md section 5; these Linemod objects are asymmetric, so the canonical
                  pose is the annotated one): X = P R^T + t; (u, v) = (fx X/Z + cx, fy Y/Z + cy);
                  V_ex = Z > 0, (floor u, floor v) inside the image and the visible mask set there;
                  V_in = d . n > 0 with d = -X, n = N_p R^T; V = V_ex V_in; s = V / N_vis;
                  r = T_ppr s (float64, r = 0 when N_vis = 0), stored as float32 importance; selected = the
                  N/2 keypoints of highest importance by (importance desc, index asc) (a stable argsort of
                  the float32 values), or the first N/2 with fallback = 1 when N_vis / N < 0.1;
                  uv float32 with NaN where Z <= 0; the scene_kp_info entry.
  [kp_npz]        np.savez into BytesIO: v_ex, v_in, v u8 (n,N); importance f32 (n,N); uv f32 (n,N,2);
                  selected i32 (n,N/2); fallback u8 (n,); gt_ids i32 (n,) (src/dataset/kp_files.rs).
  [mask_encode]   per target the full mask and the visible mask as 8-bit grey PNGs, PIL compress_level=1.
  [write_files]   rgb/{im:06d}.jpg, depth/{im:06d}.png, kp/{im:06d}.npz, mask/ and mask_visib/
                  {im:06d}_{k:06d}.png into the chunk's temporary folder train_pbr/.{c:06d}.tmp-{pid}/.
At the end of a chunk:
  [shard_finish]  scene_gt.json, scene_camera.json (cam_K, depth_scale[, cam_R_w2c, cam_t_w2c]),
                  scene_gt_info.json and scene_kp_info.json (BOP's layout: one image per line); a ustar tar
                  of the chunk with tarfile (members sorted, mtime 0, uid/gid 0, mode 0644) written as
                  tars/train_pbr_{c:06d}.tar under a temporary name, fsync'd and renamed; the chunk folder
                  renamed into place and its parent fsync'd; then (after hashing) manifests/shard-{c:06d}.json
                  written, fsync'd, renamed.
  [sha256]        hashlib.file_digest(sha256) of every file of the chunk and of the tar, read back from disk.
Without --keep the chunk's files and tar are then removed (as the Rust bench does by default); that removal
counts in the total CPU but in no stage. The dump already holds the filled background depth, so this peer
has no counterpart of the Rust side's `background_depth` stage (nor of `replay_copy`: it reads the views in
place).

PNG compression: vapo-synth's PNGs use the png crate's Compression::Fast (fdeflate's fast mode); zlib has
no such mode, and PIL's compress_level=1 (zlib level 1, PIL's default adaptive filtering) is the closest. The
bytes differ from vapo-synth's, the decoded arrays do not.

Parallelism: a multiprocessing Pool (fork) of --processes P workers (default os.cpu_count()), each worker
doing whole chunks (a chunk is the unit a BOP writer finishes, tars and hashes, so one process owns it from
its first image to its manifest). The chunk size is --chunk-size (default 1000, the spec's) or
ceil(images / processes) when that is smaller, so a small run still keeps every process busy.
OpenBLAS/MKL/OMP threads are pinned to 1 per process (one process per core).

Prints ONE JSON line:
  {"impl": "python (PIL, numpy, hashlib, tarfile)", "processes", "images", "wall_seconds", "images_per_s",
   "images_per_s_per_core" (images_per_s / processes), "ms_per_image_per_core" (user + system CPU seconds of
   the pool's processes, resource.getrusage(RUSAGE_CHILDREN), plus this process's own CPU during the run,
   times 1000, per image), "stage_cpu_ms_per_image": {rgb_encode, depth_encode, mask_encode, masks_gt_info,
   labels, kp_npz, write_files, shard_finish, sha256} (time.process_time per stage summed over the workers,
   per image), "stages_cpu_ms_per_image_total", "chunk_size", "chunks", "recorded_views", "width", "height",
   "instances_per_image", "peak_rss_mb" (the largest worker's), "python", "numpy", "pillow"}
"""

import os

# One process per core: no BLAS or OpenMP threads inside a worker (set before numpy is imported).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import hashlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tarfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import PIL  # noqa: E402
from PIL import Image  # noqa: E402

IMPL = "python (PIL, numpy, hashlib, tarfile)"
SPLIT = "train_pbr"
STAGES = ("rgb_encode", "depth_encode", "mask_encode", "masks_gt_info", "labels", "kp_npz",
          "write_files", "shard_finish", "sha256")
VIEW_RE = re.compile(r"^view_(\d{4,})\.npz$")
VIEW_KEYS = ("rgb", "depth", "ids", "mask", "silhouette", "cam_R_m2c", "cam_t_m2c", "obj_id", "cam_K")
OPTIONAL_KEYS = ("cam_R_w2c", "cam_t_w2c")  # f64 (3,3) and (3,): written into scene_camera.json if present

# Set in the parent before the pool forks; the workers read them in place.
VIEWS = []
CARDS = {}
CONFIG = {}


# ----------------------------------------------------------------------------------------------- loading

def load_views(dump):
    """The dumped views, in index order, as dicts of arrays (fully read into memory)."""
    paths = []
    for p in Path(dump).iterdir():
        m = VIEW_RE.match(p.name)
        if m:
            paths.append((int(m.group(1)), p))
    if not paths:
        sys.exit(f"{dump}: no view_XXXX.npz files (write them with `vapo-synth bench pipeline --dump`)")
    views = []
    for _, p in sorted(paths):
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in VIEW_KEYS if k not in z.files]
            if missing:
                sys.exit(f"{p}: missing arrays {missing}")
            v = {k: np.ascontiguousarray(z[k]) for k in VIEW_KEYS + OPTIONAL_KEYS if k in z.files}
        h, w = v["depth"].shape
        n = v["mask"].shape[0]
        checks = [
            (v["rgb"].shape == (h, w, 3) and v["rgb"].dtype == np.uint8, "rgb must be u8 (H,W,3)"),
            (v["ids"].shape == (h, w), "ids must be (H,W)"),
            (v["mask"].shape == (n, h, w) and v["mask"].dtype == np.uint8, "mask must be u8 (n,H,W)"),
            (v["silhouette"].shape == (n, 5), "silhouette must be (n,5)"),
            (v["cam_R_m2c"].shape == (n, 3, 3), "cam_R_m2c must be (n,3,3)"),
            (v["cam_t_m2c"].shape == (n, 3), "cam_t_m2c must be (n,3)"),
            (v["obj_id"].shape == (n,), "obj_id must be (n,)"),
            (v["cam_K"].shape == (3, 3), "cam_K must be (3,3)"),
        ]
        for ok, msg in checks:
            if not ok:
                sys.exit(f"{p}: {msg}")
        v["cam_R_m2c"] = v["cam_R_m2c"].astype(np.float64)
        v["cam_t_m2c"] = v["cam_t_m2c"].astype(np.float64)
        v["cam_K"] = v["cam_K"].astype(np.float64)
        if ("cam_R_w2c" in v) != ("cam_t_w2c" in v):
            sys.exit(f"{p}: cam_R_w2c and cam_t_w2c come together")
        for k in OPTIONAL_KEYS:
            if k in v:
                v[k] = v[k].astype(np.float64)
        views.append(v)
    return views


def load_cards(cards_dir, obj_ids):
    """obj_id -> (keypoints f64 (N,3), normals f64 (N,3), t_ppr f64 (N,N)), converted once."""
    cards = {}
    for oid in sorted(obj_ids):
        p = Path(cards_dir) / f"obj_{oid:06d}.npz"
        if not p.is_file():
            sys.exit(f"{p}: no object card for obj_id {oid}")
        with np.load(p, allow_pickle=False) as z:
            kp = np.ascontiguousarray(z["keypoints"], dtype=np.float64)
            nr = np.ascontiguousarray(z["normals"], dtype=np.float64)
            tp = np.ascontiguousarray(z["t_ppr"], dtype=np.float64)
        n = kp.shape[0]
        if kp.shape != (n, 3) or nr.shape != (n, 3) or tp.shape != (n, n):
            sys.exit(f"{p}: inconsistent shapes keypoints {kp.shape}, normals {nr.shape}, t_ppr {tp.shape}")
        cards[oid] = (kp, nr, tp)
    ns = {c[0].shape[0] for c in cards.values()}
    if len(ns) != 1:
        sys.exit(f"{cards_dir}: the cards have different keypoint counts {sorted(ns)}")
    return cards


# --------------------------------------------------------------------------------------------- the stages

def encode_rgb(rgb, quality, chroma):
    buf = io.BytesIO()
    # The spec's `output.jpeg_chroma`: "420" (PIL's default), "444", or "auto" (4:4:4 at quality >= 90).
    full = chroma == "444" or (chroma == "auto" and quality >= 90)
    subsampling = 0 if full else 2
    Image.fromarray(rgb).save(buf, format="JPEG", quality=quality, subsampling=subsampling)
    return buf.getvalue()


def depth_units(depth, depth_scale):
    """round(Z / depth_scale) as u16 (0 where it is outside 1..65535) and the valid-depth mask."""
    q = np.floor(depth.astype(np.float64) / depth_scale + 0.5)
    valid = (q >= 1) & (q <= 65535)
    return np.where(valid, q, 0).astype(np.uint16), valid


def encode_png(array, level):
    """An 8-bit (u8) or 16-bit (u16) grey PNG with PIL at zlib level `level`."""
    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG", compress_level=level)  # u16 -> "I;16", u8 -> "L"
    return buf.getvalue()


def masks_and_gt_info(view, valid):
    """Visible masks (u8 0/255, from the id buffer) and scene_gt_info entries of the view's targets."""
    ids = view["ids"]
    full = view["mask"]
    sil = view["silhouette"]
    visib_masks, infos = [], []
    for k in range(full.shape[0]):
        vis = ids == k + 1
        visib_masks.append(vis.astype(np.uint8) * 255)
        px_visib = int(np.count_nonzero(vis))
        px_valid = int(np.count_nonzero((full[k] != 0) & valid))
        px_all = int(sil[k, 0])
        if px_visib > 0:
            ys = np.flatnonzero(vis.any(axis=1))
            xs = np.flatnonzero(vis.any(axis=0))
            bbox_visib = [int(xs[0]), int(ys[0]), int(xs[-1] - xs[0]), int(ys[-1] - ys[0])]
            bbox_obj = [int(x) for x in sil[k, 1:5]]
        else:
            bbox_visib = [-1, -1, -1, -1]
            bbox_obj = [-1, -1, -1, -1]
        infos.append({
            "bbox_obj": bbox_obj,
            "bbox_visib": bbox_visib,
            "px_count_all": px_all,
            "px_count_valid": px_valid,
            "px_count_visib": px_visib,
            "visib_fract": px_visib / px_all if px_all > 0 else 0.0,
        })
    return visib_masks, infos


def instance_labels(card, K, R, t, visib, min_visible_fraction):
    """The labels of one instance (DESIGN.md section 5) from its visible mask (H,W), nonzero = visible."""
    keypoints, normals, t_ppr = card
    n = keypoints.shape[0]
    h, w = visib.shape
    X = keypoints @ R.T + t
    Z = X[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * X[:, 0] / Z + K[0, 2]
        v = K[1, 1] * X[:, 1] / Z + K[1, 2]
    inside = (Z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    v_ex = np.zeros(n, dtype=bool)
    idx = np.flatnonzero(inside)
    v_ex[idx] = visib[v[idx].astype(np.intp), u[idx].astype(np.intp)] != 0  # floor: u, v >= 0 here
    v_in = np.einsum("ij,ij->i", -X, normals @ R.T) > 0
    vis = v_ex & v_in
    n_vis = int(np.count_nonzero(vis))
    if n_vis > 0:
        importance = (t_ppr @ (vis / n_vis)).astype(np.float32)
    else:
        importance = np.zeros(n, dtype=np.float32)
    fallback = n_vis / n < min_visible_fraction
    if fallback:
        selected = np.arange(n // 2, dtype=np.int32)
    else:
        selected = np.argsort(-importance, kind="stable")[: n // 2].astype(np.int32)
    front = Z > 0
    uv = np.stack([np.where(front, u, np.nan), np.where(front, v, np.nan)], axis=1).astype(np.float32)
    return {
        "v_ex": v_ex, "v_in": v_in, "v": vis, "importance": importance, "uv": uv,
        "selected": selected, "fallback": fallback,
        "n_ex": int(np.count_nonzero(v_ex)), "n_in": int(np.count_nonzero(v_in)), "n_vis": n_vis,
    }


def kp_npz(labels):
    buf = io.BytesIO()
    np.savez(
        buf,
        v_ex=np.array([l["v_ex"] for l in labels], dtype=np.uint8),
        v_in=np.array([l["v_in"] for l in labels], dtype=np.uint8),
        v=np.array([l["v"] for l in labels], dtype=np.uint8),
        importance=np.array([l["importance"] for l in labels], dtype=np.float32),
        uv=np.array([l["uv"] for l in labels], dtype=np.float32),
        selected=np.array([l["selected"] for l in labels], dtype=np.int32),
        fallback=np.array([l["fallback"] for l in labels], dtype=np.uint8),
        gt_ids=np.arange(len(labels), dtype=np.int32),
    )
    return buf.getvalue()


def scene_json(entries):
    """A scene file as BOP writes it: keys in numeric order, one image per line."""
    lines = [f'  "{k}": {json.dumps(entries[k], separators=(",", ":"))}' for k in sorted(entries)]
    return "{\n" + ",\n".join(lines) + "\n}\n"


def fsync_dir(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_tar(dest, members):
    """A ustar tar of (arcname, path) members, canonical headers, under a temporary name, fsync'd, renamed."""
    tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}")

    def canonical(ti):
        ti.mtime = 0
        ti.uid = ti.gid = 0
        ti.uname = ti.gname = ""
        ti.mode = 0o644
        return ti

    with open(tmp, "wb") as f:
        with tarfile.open(fileobj=f, mode="w", format=tarfile.USTAR_FORMAT) as tar:
            for arcname, path in members:
                tar.add(path, arcname=arcname, recursive=False, filter=canonical)
        f.flush()
        os.fsync(f.fileno())
    os.rename(tmp, dest)
    fsync_dir(dest.parent)


def write_atomic(path, data):
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.rename(tmp, path)
    fsync_dir(path.parent)


# ------------------------------------------------------------------------------------------------ workers

def process_chunk(c):
    """Writes chunk c (images c*cs .. ) completely; returns (images, per-stage CPU seconds)."""
    cfg = CONFIG
    out = Path(cfg["out"])
    cs, total = cfg["chunk_size"], cfg["images"]
    first, end = c * cs, min((c + 1) * cs, total)
    stage = dict.fromkeys(STAGES, 0.0)
    clock = time.process_time
    chunk_rel = f"{SPLIT}/{c:06d}"
    tmp = out / SPLIT / f".{c:06d}.tmp-{os.getpid()}"
    for sub in ("rgb", "depth", "mask", "mask_visib", "kp"):
        (tmp / sub).mkdir(parents=True, exist_ok=True)
    scene_gt, scene_camera, scene_gt_info, scene_kp_info = {}, {}, {}, {}
    written = []
    level, depth_scale, mvf = cfg["png_level"], cfg["depth_scale"], cfg["min_visible_fraction"]

    for g in range(first, end):
        view = VIEWS[g % len(VIEWS)]
        im = g - first
        t0 = clock()
        rgb = encode_rgb(view["rgb"], cfg["jpeg_quality"], cfg["jpeg_chroma"])
        t1 = clock()
        units, valid = depth_units(view["depth"], depth_scale)
        depth_png = encode_png(units, level)
        t2 = clock()
        visib_masks, infos = masks_and_gt_info(view, valid)
        t3 = clock()
        K = view["cam_K"]
        labels, kp_info = [], []
        for k in range(view["mask"].shape[0]):
            oid = int(view["obj_id"][k])
            R, t = view["cam_R_m2c"][k], view["cam_t_m2c"][k]
            lab = instance_labels(CARDS[oid], K, R, t, visib_masks[k], mvf)
            labels.append(lab)
            kp_info.append({
                "gt_id": k, "obj_id": oid, "n_ex": lab["n_ex"], "n_in": lab["n_in"],
                "n_vis": lab["n_vis"], "fallback": bool(lab["fallback"]), "symmetry": {"kind": "none"},
                "cam_R_m2c_canon": R.reshape(9).tolist(), "cam_t_m2c_canon": t.tolist(),
            })
        t4 = clock()
        kp = kp_npz(labels)
        t5 = clock()
        members = [(f"rgb/{im:06d}.jpg", rgb), (f"kp/{im:06d}.npz", kp), (f"depth/{im:06d}.png", depth_png)]
        for k in range(view["mask"].shape[0]):
            members.append((f"mask/{im:06d}_{k:06d}.png", encode_png(view["mask"][k], level)))
            members.append((f"mask_visib/{im:06d}_{k:06d}.png", encode_png(visib_masks[k], level)))
        t6 = clock()
        for name, data in members:
            with open(tmp / name, "wb") as f:
                f.write(data)
            written.append(name)
        t7 = clock()
        scene_gt[im] = [
            {"cam_R_m2c": view["cam_R_m2c"][k].reshape(9).tolist(),
             "cam_t_m2c": view["cam_t_m2c"][k].tolist(), "obj_id": int(view["obj_id"][k])}
            for k in range(view["mask"].shape[0])
        ]
        scene_camera[im] = {"cam_K": K.reshape(9).tolist(), "depth_scale": depth_scale}
        if "cam_R_w2c" in view:  # the camera's world pose, when the dump has it
            scene_camera[im]["cam_R_w2c"] = view["cam_R_w2c"].reshape(9).tolist()
            scene_camera[im]["cam_t_w2c"] = view["cam_t_w2c"].reshape(3).tolist()
        scene_gt_info[im] = infos
        scene_kp_info[im] = kp_info
        stage["rgb_encode"] += t1 - t0
        stage["depth_encode"] += t2 - t1
        stage["masks_gt_info"] += t3 - t2
        stage["labels"] += t4 - t3
        stage["kp_npz"] += t5 - t4
        stage["mask_encode"] += t6 - t5
        stage["write_files"] += t7 - t6

    # The chunk's end: scene files, tar, rename, then hashes and the manifest.
    t0 = clock()
    for name, entries in (("scene_gt.json", scene_gt), ("scene_camera.json", scene_camera),
                          ("scene_gt_info.json", scene_gt_info), ("scene_kp_info.json", scene_kp_info)):
        with open(tmp / name, "w") as f:
            f.write(scene_json(entries))
        written.append(name)
    written.sort()
    tar_rel = f"tars/{SPLIT}_{c:06d}.tar"
    write_tar(out / tar_rel, [(f"{chunk_rel}/{r}", tmp / r) for r in written])
    os.rename(tmp, out / chunk_rel)
    fsync_dir(out / SPLIT)
    t1 = clock()
    files = []
    for rel in [f"{chunk_rel}/{r}" for r in written] + [tar_rel]:
        with open(out / rel, "rb") as f:
            digest = hashlib.file_digest(f, "sha256").hexdigest()
            size = f.tell()
        files.append({"path": rel, "size": size, "sha256": digest})
    t2 = clock()
    manifest = {"shard": c, "layout": "bop", "first_image": first, "images": end - first,
                "impl": IMPL, "tar": tar_rel, "files": files}
    write_atomic(out / f"manifests/shard-{c:06d}.json", (json.dumps(manifest, indent=2) + "\n").encode())
    t3 = clock()
    stage["shard_finish"] += (t1 - t0) + (t3 - t2)
    stage["sha256"] += t2 - t1
    if not cfg["keep"]:
        shutil.rmtree(out / chunk_rel)
        os.remove(out / tar_rel)
    return end - first, stage


# ------------------------------------------------------------------------------------------------- driver

def prepare_out(out):
    """Makes OUT hold fresh train_pbr/, tars/ and manifests/; refuses a folder holding anything else."""
    ours = {SPLIT, "tars", "manifests"}
    if out.exists():
        others = sorted(p.name for p in out.iterdir() if p.name not in ours)
        if others:
            sys.exit(f"{out}: holds {others[:5]} besides this peer's {sorted(ours)}: give an empty or new folder")
        for name in ours:
            if (out / name).exists():
                shutil.rmtree(out / name)
    for name in ours:
        (out / name).mkdir(parents=True)


def cpu_seconds(who):
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dump", required=True, help="folder of view_XXXX.npz (bench pipeline --dump)")
    ap.add_argument("--cards", required=True, help="models_kp folder with obj_XXXXXX.npz cards")
    ap.add_argument("--out", required=True, help="output folder (train_pbr/, tars/, manifests/)")
    ap.add_argument("--images", type=int, default=200, help="images to write, cycling over the views (200)")
    ap.add_argument("--processes", type=int, default=os.cpu_count() or 1,
                    help="worker processes (default: os.cpu_count())")
    ap.add_argument("--chunk-size", type=int, default=1000,
                    help="images per chunk (1000; ceil(images / processes) when smaller)")
    ap.add_argument("--keep", action="store_true", help="keep the chunks (default: removed when complete)")
    ap.add_argument("--depth-scale", type=float, default=0.1, help="mm per depth PNG unit (0.1)")
    ap.add_argument("--jpeg-quality", type=int, default=95)
    ap.add_argument("--jpeg-chroma", choices=["auto", "444", "420"], default="420",
                    help="output.jpeg_chroma of the replayed spec (examples/lm_pbr.json: 420)")
    ap.add_argument("--png-level", type=int, default=1, help="PIL compress_level of mask and depth PNGs (1)")
    ap.add_argument("--min-visible-fraction", type=float, default=0.1)
    a = ap.parse_args(argv)
    if a.images < 1 or a.processes < 1 or a.chunk_size < 1:
        ap.error("--images, --processes and --chunk-size must be >= 1")

    global VIEWS, CARDS, CONFIG
    VIEWS = load_views(a.dump)
    obj_ids = {int(o) for v in VIEWS for o in v["obj_id"]}
    CARDS = load_cards(a.cards, obj_ids)
    out = Path(a.out)
    prepare_out(out)
    chunk_size = min(a.chunk_size, -(-a.images // a.processes))
    chunks = -(-a.images // chunk_size)
    CONFIG = {
        "out": str(out), "images": a.images, "chunk_size": chunk_size, "keep": a.keep,
        "depth_scale": a.depth_scale, "jpeg_quality": a.jpeg_quality, "jpeg_chroma": a.jpeg_chroma, "png_level": a.png_level,
        "min_visible_fraction": a.min_visible_fraction,
    }

    stage = dict.fromkeys(STAGES, 0.0)
    done = 0
    ctx = multiprocessing.get_context("fork")
    self0, children0 = cpu_seconds(resource.RUSAGE_SELF), cpu_seconds(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    pool = ctx.Pool(a.processes)
    try:
        for n, st in pool.imap_unordered(process_chunk, range(chunks), chunksize=1):
            done += n
            for k in STAGES:
                stage[k] += st[k]
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()
    wall = time.perf_counter() - t0
    cpu = (cpu_seconds(resource.RUSAGE_SELF) - self0) + (cpu_seconds(resource.RUSAGE_CHILDREN) - children0)
    assert done == a.images, (done, a.images)

    def per_image_ms(seconds):
        return round(seconds * 1000.0 / done, 3)

    h, w = VIEWS[0]["depth"].shape
    ips = done / wall
    print(json.dumps({
        "impl": IMPL,
        "processes": a.processes,
        "images": done,
        "wall_seconds": round(wall, 3),
        "images_per_s": round(ips, 3),
        "images_per_s_per_core": round(ips / a.processes, 3),
        "ms_per_image_per_core": per_image_ms(cpu),
        "stage_cpu_ms_per_image": {k: per_image_ms(stage[k]) for k in STAGES},
        "stages_cpu_ms_per_image_total": per_image_ms(sum(stage.values())),
        "chunk_size": chunk_size,
        "chunks": chunks,
        "recorded_views": len(VIEWS),
        "width": w,
        "height": h,
        "instances_per_image": round(sum(v["mask"].shape[0] for v in VIEWS) / len(VIEWS), 3),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0, 3),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pillow": PIL.__version__,
    }))


if __name__ == "__main__":
    main()
