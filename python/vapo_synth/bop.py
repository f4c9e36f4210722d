"""A map-style dataset over BOP chunks (DESIGN sections 5 and 8; docs/file-formats.md), and a collate
function for batches whose images hold different numbers of instances.

:class:`BopDataset` reads the BOP layout written by ``vapo-synth render``/``batch``/``label`` and by
BlenderProc's BOP writer. A dataset root holds ``SPLIT/{scene:06d}/`` folders with ``rgb/``, ``depth/``,
``mask/``, ``mask_visib/``, ``scene_gt.json``, ``scene_camera.json`` and (usually) ``scene_gt_info.json``;
vapo-synth adds ``kp/{im:06d}.npz`` and ``scene_kp_info.json`` per scene and ``models_kp/`` (object cards)
in the root. Where those are absent (BlenderProc) the label fields are ``None``.

It needs only numpy and pillow; it works as is with ``torch.utils.data.DataLoader`` (pass
``collate_fn=collate_instances``), with ``multiprocessing`` workers (it pickles without its caches), or in
a plain loop. torch is imported only by :func:`collate_instances` with ``as_torch=True``.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict
from pathlib import Path

import numpy as np

from .decode import decode_depth_exr, decode_depth_png, decode_kp_npz, decode_rgb

__all__ = ["BopDataset", "collate_instances", "IMAGE_KEYS", "INSTANCE_KEYS", "LOADABLE"]

#: What ``load=`` may name.
LOADABLE = ("rgb", "depth", "mask", "mask_visib", "kp")

#: Keys of an item that describe the image (one value per image).
IMAGE_KEYS = (
    "split",
    "scene_id",
    "im_id",
    "rgb",
    "depth",
    "K",
    "depth_scale",
    "R_w2c",
    "t_w2c",
)

#: Keys of an item that hold one entry per instance (leading axis N in per-image items).
INSTANCE_KEYS = (
    "inst_id",
    "obj_id",
    "R",
    "t",
    "mask",
    "mask_visib",
    "gt_info",
    "v_ex",
    "v_in",
    "v",
    "importance",
    "uv",
    "selected",
    "fallback",
    "gt_ids",
    "kp_valid",
    "R_canon",
    "t_canon",
    "symmetry",
    "kp_info",
    "keypoints_3d",
)

_KP_ARRAYS = ("v_ex", "v_in", "v", "importance", "uv", "selected", "fallback")
_LABEL_KEYS = _KP_ARRAYS + ("gt_ids", "kp_valid", "R_canon", "t_canon", "symmetry", "kp_info")
_RGB_EXTS = (".jpg", ".png", ".jpeg", ".tif", ".tiff")
_DEPTH_EXTS = (".png", ".exr", ".tif", ".tiff")
_SCENE_CACHE_SIZE = 4
# Instance fields that are Python scalars in a per-instance item.
_SCALAR_KEYS = ("inst_id", "obj_id", "fallback", "kp_valid", "gt_ids")


def _read_json(path):
    try:
        with open(path, "rb") as f:
            return json.loads(f.read().decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: malformed JSON ({e})") from None


def _read_mask(path, shape=None):
    """A BOP mask PNG (0 / 255 grey) as a bool (H, W) array (set = non-zero)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            a = np.asarray(im)
    except FileNotFoundError:
        raise
    except OSError as e:
        raise ValueError(f"{path}: not a readable mask PNG ({e})") from None
    if a.ndim == 3:  # an RGB(A) mask: any channel set
        a = a[..., :3].max(axis=2)
    m = a > 0
    if shape is not None and m.shape != tuple(shape):
        raise ValueError(f"{path}: mask is {m.shape[1]}x{m.shape[0]}, the image is {shape[1]}x{shape[0]}")
    return m


class _Scene:
    """What one scene folder holds, read lazily and cached per process."""

    def __init__(self, scene_dir: Path):
        self.dir = scene_dir
        self.camera = _read_json(scene_dir / "scene_camera.json")
        p = scene_dir / "scene_gt_info.json"
        self.gt_info = _read_json(p) if p.is_file() else None
        p = scene_dir / "scene_kp_info.json"
        self.kp_info = _read_json(p) if p.is_file() else None
        self.has_kp = (scene_dir / "kp").is_dir()
        self.has_mask = (scene_dir / "mask").is_dir()
        self.has_mask_visib = (scene_dir / "mask_visib").is_dir()
        self.rgb = self._names("rgb", _RGB_EXTS)
        self.depth = self._names("depth", _DEPTH_EXTS)

    def _names(self, sub, exts):
        d = self.dir / sub
        out = {}
        if not d.is_dir():
            return out
        for name in sorted(os.listdir(d)):
            stem, ext = os.path.splitext(name)
            if ext.lower() in exts and stem.isdigit():
                out.setdefault(int(stem), name)
        return out


class BopDataset:
    """A map-style dataset over a BOP split: ``len(ds)``, ``ds[i]`` -> a dict of numpy arrays.

    Args:
        root: the dataset root (the folder holding ``split/`` and, for labels, ``models_kp/``).
        split: the split folder, ``train_pbr`` by default.
        per: ``"image"`` (one item per image, per-instance arrays with a leading axis N) or
            ``"instance"`` (one item per (image, instance), the same fields for that instance only).
        load: what to read besides poses, K and ``gt_info``: any of ``"rgb"``, ``"depth"``, ``"mask"``,
            ``"mask_visib"``, ``"kp"`` (labels, canonical pose and the card's 3D keypoints). Fields not
            requested are left out of the items.
        scene_ids: only these scene (chunk) ids; all by default.
        models_kp: the object-card folder; ``root/models_kp`` by default.
        cache_dir: for a ``root`` in object storage (``s3://bucket/prefix``, written by ``render`` or
            ``batch``; needs the ``cloud`` extra): where its complete chunks are fetched to, each
            chunk's tar verified against its manifest while it streams (:func:`vapo_synth.cloud.fetch_bop`);
            a new temporary folder by default.
        storage_options: fsspec's options for such a root (else the store's environment, ``AWS_*``).

    At construction every scene folder ``root/split/NNNNNN/`` (sorted) has its ``scene_gt.json`` read
    once; the other scene files are read when an item of the scene is first asked for (cached for a few
    scenes per process), and object cards once per object per process.

    A per-image item holds (N instances, H x W image, K keypoints per object):

    - ``split``, ``scene_id``, ``im_id``; ``rgb`` uint8 (H, W, 3); ``depth`` float32 (H, W) in mm
      (16-bit PNG x ``depth_scale``, or the EXR's Z; 0 = no depth); ``K`` float64 (3, 3) from ``cam_K``;
      ``depth_scale`` (float); ``R_w2c`` (3, 3) / ``t_w2c`` (3,) or ``None`` (from ``scene_camera.json``).
    - ``inst_id`` int64 (N,) (the index into ``scene_gt``), ``obj_id`` int64 (N,); ``R`` float64 (N, 3, 3)
      and ``t`` float64 (N, 3) (mm): ``cam_R_m2c`` / ``cam_t_m2c``; ``mask`` / ``mask_visib`` bool
      (N, H, W) from ``mask*/{im:06d}_{inst:06d}.png``; ``gt_info``: list of the ``scene_gt_info.json``
      dicts (``None`` when the file is absent).
    - Labels (DESIGN section 5), from ``kp/{im:06d}.npz`` rows mapped to instances through its
      ``gt_ids``: ``v_ex``, ``v_in``, ``v`` uint8 (N, K); ``importance`` float32 (N, K); ``uv`` float32
      (N, K, 2) (projections under the canonical pose); ``selected`` int32 (N, K/2); ``fallback`` bool
      (N,); ``gt_ids`` int32 (N,) (the instance index, -1 where the file has no row for it);
      ``kp_valid`` bool (N,) (whether the instance has labels). From ``scene_kp_info.json``: ``R_canon``
      float64 (N, 3, 3), ``t_canon`` float64 (N, 3) (``cam_R_m2c_canon`` / ``cam_t_m2c_canon``),
      ``symmetry`` (list of the chosen-symmetry dicts) and ``kp_info`` (list of the raw entries). From
      the object cards (``models_kp/obj_{id:06d}.npz`` ``keypoints``): ``keypoints_3d`` float32 (N, K, 3).
      Every label field is ``None`` when the scene has no ``kp/`` folder (BlenderProc) -- the canonical
      pose and symmetry when it has no ``scene_kp_info.json``, ``keypoints_3d`` when there is no
      ``models_kp/`` folder.

    A per-instance item has the image fields and the same instance fields without the leading axis
    (``inst_id``, ``obj_id`` ints, ``R`` (3, 3), ``mask`` (H, W), ``gt_info`` a dict, ``fallback`` a bool,
    ...). Only that instance's masks are read.
    """

    def __init__(
        self,
        root,
        split: str = "train_pbr",
        per: str = "image",
        load=("rgb", "depth", "mask", "mask_visib", "kp"),
        scene_ids=None,
        models_kp=None,
        cache_dir=None,
        storage_options=None,
    ):
        from .cloud import fetch_bop, is_cloud_url

        self.source = str(root)
        if is_cloud_url(root):
            if cache_dir is None:
                import tempfile

                cache_dir = tempfile.mkdtemp(prefix="vapo-bop-")
            root = fetch_bop(root, cache_dir, split, storage_options)
        self.root = Path(root)
        self.split = split
        if per not in ("image", "instance"):
            raise ValueError(f'per must be "image" or "instance", got {per!r}')
        self.per = per
        if isinstance(load, str):
            load = (load,)
        load = tuple(load)
        unknown = [x for x in load if x not in LOADABLE]
        if unknown:
            raise ValueError(f"load: unknown field(s) {unknown}; choose from {list(LOADABLE)}")
        self.load = load
        self.models_kp = Path(models_kp) if models_kp is not None else self.root / "models_kp"
        split_dir = self.root / split
        if not split_dir.is_dir():
            raise FileNotFoundError(f"{split_dir}: is not a folder: no split {split!r} in this dataset")
        self.split_dir = split_dir
        wanted = None if scene_ids is None else {int(s) for s in scene_ids}
        scenes = []
        for name in os.listdir(split_dir):
            p = split_dir / name
            if len(name) == 6 and name.isdigit() and p.is_dir():
                sid = int(name)
                if wanted is None or sid in wanted:
                    scenes.append(sid)
        scenes.sort()
        if wanted is not None:
            missing = sorted(wanted - set(scenes))
            if missing:
                raise FileNotFoundError(f"{split_dir}: no scene folder for scene ids {missing}")
        self.scene_ids = scenes
        # Per image: (scene_id, im_id, instances as [(obj_id, R 9, t 3)]).
        self._gt = {}
        self.images = []
        for sid in scenes:
            path = split_dir / f"{sid:06d}" / "scene_gt.json"
            raw = _read_json(path)
            if not isinstance(raw, dict):
                raise ValueError(f"{path}: expected an object keyed by image id")
            per_image = {}
            for key, insts in raw.items():
                try:
                    im = int(key)
                except ValueError:
                    raise ValueError(f'{path}: key "{key}": image ids must be integers') from None
                if not isinstance(insts, list):
                    raise ValueError(f'{path}: key "{key}": expected a list of instances')
                parsed = []
                for k, inst in enumerate(insts):
                    try:
                        parsed.append(
                            (
                                int(inst["obj_id"]),
                                np.asarray(inst["cam_R_m2c"], dtype=np.float64).reshape(3, 3),
                                np.asarray(inst["cam_t_m2c"], dtype=np.float64).reshape(3),
                            )
                        )
                    except (KeyError, TypeError, ValueError) as e:
                        raise ValueError(f'{path}: key "{key}" instance {k}: {e!r}') from None
                per_image[im] = parsed
            self._gt[sid] = per_image
            self.images.extend((sid, im) for im in sorted(per_image))
        if per == "image":
            self._items = [(i, None) for i in range(len(self.images))]
        else:
            self._items = [
                (i, k) for i, (sid, im) in enumerate(self.images) for k in range(len(self._gt[sid][im]))
            ]
        self._scenes = OrderedDict()
        self._cards = {}

    # Pickling (DataLoader / multiprocessing workers): the caches stay behind.
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_scenes"] = OrderedDict()
        state["_cards"] = {}
        return state

    def __len__(self):
        return len(self._items)

    def __repr__(self):
        return (
            f"BopDataset({str(self.root)!r}, split={self.split!r}, per={self.per!r}: "
            f"{len(self.scene_ids)} scenes, {len(self.images)} images, {len(self)} items)"
        )

    def index(self, i):
        """``(scene_id, im_id, inst_id)`` of item ``i`` (``inst_id`` is ``None`` per image)."""
        img, inst = self._items[self._norm(i)]
        sid, im = self.images[img]
        return sid, im, inst

    def _norm(self, i):
        if isinstance(i, (np.integer,)):
            i = int(i)
        if not isinstance(i, int):
            raise TypeError(f"BopDataset indices must be integers, got {type(i).__name__}")
        n = len(self._items)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"BopDataset index {i} out of range ({n} items)")
        return i

    def _scene(self, sid):
        s = self._scenes.get(sid)
        if s is None:
            s = _Scene(self.split_dir / f"{sid:06d}")
            self._scenes[sid] = s
            while len(self._scenes) > _SCENE_CACHE_SIZE:
                self._scenes.popitem(last=False)
        else:
            self._scenes.move_to_end(sid)
        return s

    def card(self, obj_id):
        """The object card of ``obj_id`` (:func:`vapo_synth.readers.read_card`), cached; ``None`` when
        the dataset has no ``models_kp/`` folder."""
        obj_id = int(obj_id)
        if obj_id in self._cards:
            return self._cards[obj_id]
        if not self.models_kp.is_dir():
            card = None
        else:
            from .readers import read_card

            card = read_card(self.models_kp, obj_id)
        self._cards[obj_id] = card
        return card

    def __getitem__(self, i):
        img, inst = self._items[self._norm(i)]
        sid, im = self.images[img]
        return self._load(sid, im, inst)

    def _load(self, sid, im, only):
        scene = self._scene(sid)
        d = scene.dir
        insts = self._gt[sid][im]
        ks = list(range(len(insts))) if only is None else [only]
        cam = scene.camera.get(str(im))
        if cam is None:
            raise ValueError(f"{d / 'scene_camera.json'}: no entry for image {im} (present in scene_gt.json)")
        try:
            K = np.asarray(cam["cam_K"], dtype=np.float64).reshape(3, 3)
        except (KeyError, ValueError, TypeError) as e:
            raise ValueError(f"{d / 'scene_camera.json'}: image {im}: bad cam_K ({e!r})") from None
        depth_scale = float(cam.get("depth_scale", 1.0))
        out = {"split": self.split, "scene_id": sid, "im_id": im}
        shape = None
        if "rgb" in self.load:
            name = scene.rgb.get(im)
            if name is None:
                raise FileNotFoundError(f"{d / 'rgb'}: no image {im:06d}.jpg|png")
            p = d / "rgb" / name
            try:
                out["rgb"] = decode_rgb(p.read_bytes())
            except ValueError as e:
                raise ValueError(f"{p}: {e}") from None
            shape = out["rgb"].shape[:2]
        if "depth" in self.load:
            name = scene.depth.get(im)
            if name is None:
                raise FileNotFoundError(f"{d / 'depth'}: no depth {im:06d}.png|exr")
            p = d / "depth" / name
            try:
                if name.lower().endswith(".exr"):
                    out["depth"] = decode_depth_exr(p.read_bytes())
                else:
                    out["depth"] = decode_depth_png(p.read_bytes(), depth_scale)
            except ValueError as e:
                raise ValueError(f"{p}: {e}") from None
            shape = shape or out["depth"].shape
        out["K"] = K
        out["depth_scale"] = depth_scale
        out["R_w2c"] = (
            np.asarray(cam["cam_R_w2c"], dtype=np.float64).reshape(3, 3) if "cam_R_w2c" in cam else None
        )
        out["t_w2c"] = np.asarray(cam["cam_t_w2c"], dtype=np.float64).reshape(3) if "cam_t_w2c" in cam else None

        inst = {
            "inst_id": np.asarray(ks, dtype=np.int64),
            "obj_id": np.asarray([insts[k][0] for k in ks], dtype=np.int64),
            "R": np.asarray([insts[k][1] for k in ks], dtype=np.float64).reshape(len(ks), 3, 3),
            "t": np.asarray([insts[k][2] for k in ks], dtype=np.float64).reshape(len(ks), 3),
        }
        for kind in ("mask", "mask_visib"):
            if kind not in self.load:
                continue
            if not (scene.has_mask if kind == "mask" else scene.has_mask_visib):
                inst[kind] = None
                continue
            masks = [_read_mask(d / kind / f"{im:06d}_{k:06d}.png", shape) for k in ks]
            if masks:
                shape = shape or masks[0].shape
                inst[kind] = np.stack(masks)
            else:
                h, w = shape if shape is not None else (0, 0)
                inst[kind] = np.zeros((0, h, w), dtype=bool)
        if scene.gt_info is None:
            inst["gt_info"] = None
        else:
            entries = scene.gt_info.get(str(im))
            if entries is None or len(entries) != len(insts):
                raise ValueError(
                    f"{d / 'scene_gt_info.json'}: image {im} has "
                    f"{'no entry' if entries is None else f'{len(entries)} entries'}, scene_gt.json {len(insts)}"
                )
            inst["gt_info"] = [entries[k] for k in ks]
        if "kp" in self.load:
            inst.update(self._labels(scene, im, insts, ks))
        if only is None:
            out.update(inst)
        else:
            for key, val in inst.items():
                if val is None:
                    out[key] = None
                elif isinstance(val, list):
                    out[key] = val[0]
                elif isinstance(val, np.ndarray):
                    x = val[0]
                    out[key] = x.item() if x.ndim == 0 and key in _SCALAR_KEYS else x
                else:
                    out[key] = val
        return out

    def _labels(self, scene, im, insts, ks):
        """The label fields of instances ``ks`` of image ``im``: kp npz rows mapped through ``gt_ids``,
        the ``scene_kp_info.json`` entries mapped through ``gt_id``, and the cards' keypoints."""
        d = scene.dir
        out = {k: None for k in _LABEL_KEYS}
        out["keypoints_3d"] = None
        if not scene.has_kp:
            return out
        m = len(ks)
        p = d / "kp" / f"{im:06d}.npz"
        try:
            kp = decode_kp_npz(p.read_bytes())
        except ValueError as e:
            raise ValueError(f"{p}: {e}") from None
        missing = [x for x in _KP_ARRAYS + ("gt_ids",) if x not in kp]
        if missing:
            raise ValueError(f"{p}: missing arrays {missing}")
        gt_ids = np.asarray(kp["gt_ids"]).reshape(-1)
        rows_n = gt_ids.shape[0]
        for name in _KP_ARRAYS:
            if kp[name].shape[:1] != (rows_n,):
                raise ValueError(f"{p}: {name} has shape {kp[name].shape}, gt_ids has {rows_n} rows")
        row_of = {}
        for r, g in enumerate(gt_ids.tolist()):
            if not 0 <= g < len(insts):
                raise ValueError(f"{p}: gt_ids[{r}] = {g} is not an instance of scene_gt.json ({len(insts)})")
            if g in row_of:
                raise ValueError(f"{p}: gt_ids lists instance {g} twice")
            row_of[g] = r
        rows = [row_of.get(k, -1) for k in ks]
        valid = np.asarray([r >= 0 for r in rows], dtype=bool)
        take = np.asarray([max(r, 0) for r in rows], dtype=np.int64)
        for name in _KP_ARRAYS:
            a = kp[name]
            if rows_n == 0:
                sel = np.zeros((m,) + a.shape[1:], dtype=a.dtype)
            else:
                sel = a[take]
                if not valid.all():
                    sel = sel.copy()
                    sel[~valid] = 0
            out[name] = sel.astype(bool) if name == "fallback" else sel
        out["gt_ids"] = np.where(valid, np.asarray(ks, dtype=np.int32), -1).astype(np.int32)
        out["kp_valid"] = valid
        if scene.kp_info is not None:
            entries = scene.kp_info.get(str(im), [])
            by_gt = {}
            for e in entries:
                try:
                    by_gt[int(e["gt_id"])] = e
                except (KeyError, TypeError, ValueError):
                    raise ValueError(f"{d / 'scene_kp_info.json'}: image {im}: an entry has no gt_id") from None
            R = np.full((m, 3, 3), np.nan)
            t = np.full((m, 3), np.nan)
            info = []
            for j, k in enumerate(ks):
                e = by_gt.get(k)
                info.append(e)
                if e is not None:
                    R[j] = np.asarray(e["cam_R_m2c_canon"], dtype=np.float64).reshape(3, 3)
                    t[j] = np.asarray(e["cam_t_m2c_canon"], dtype=np.float64).reshape(3)
            out["R_canon"], out["t_canon"] = R, t
            out["kp_info"] = info
            out["symmetry"] = [None if e is None else e.get("symmetry") for e in info]
        if self.models_kp.is_dir():
            kps = []
            for k in ks:
                card = self.card(insts[k][0])
                kps.append(card["keypoints"])
            n = out["v"].shape[1] if out["v"] is not None and out["v"].ndim == 2 else None
            if kps and all(x.shape == kps[0].shape for x in kps):
                out["keypoints_3d"] = np.stack(kps)
            elif not kps:
                out["keypoints_3d"] = np.zeros((0, n or 0, 3), dtype=np.float32)
            else:
                raise ValueError(f"{d}: image {im}: the objects' cards have different numbers of keypoints")
            if n is not None and out["keypoints_3d"].shape[1] != n:
                raise ValueError(
                    f"{p}: labels for {n} keypoints, the cards in {self.models_kp} have "
                    f"{out['keypoints_3d'].shape[1]}"
                )
        return out


def _is_array(x):
    return isinstance(x, np.ndarray)


def _combine(values, how):
    """``np.stack`` / ``np.concatenate`` arrays of equal trailing shape, else the list as is."""
    if all(v is None for v in values):
        return None
    if all(_is_array(v) for v in values):
        try:
            return np.stack(values) if how == "stack" else np.concatenate(values)
        except ValueError:
            return list(values)
    if how == "stack" and all(isinstance(v, (bool, int, float, np.generic)) for v in values):
        return np.asarray(values)
    return list(values)


def collate_instances(batch, as_torch: bool = False):
    """Collates :class:`BopDataset` items into one dict, for batches whose images hold different numbers
    of instances (``torch.utils.data.DataLoader(ds, collate_fn=collate_instances)``).

    - Image fields (``IMAGE_KEYS``: rgb, depth, K, depth_scale, scene_id, im_id, ...) are stacked into
      arrays with a leading batch axis B (a list when their shapes differ).
    - Instance fields (``INSTANCE_KEYS``: obj_id, R, t, masks, labels, keypoints_3d, ...) of per-image
      items are concatenated along the instance axis; ``batch_index`` int64 (total instances,) gives the
      item each instance row came from and ``num_instances`` int64 (B,) the count per item. Per-instance
      items are stacked (one row each, ``batch_index = arange(B)``). Lists of dicts (``gt_info``,
      ``kp_info``, ``symmetry``) are concatenated lists.
    - A field that is ``None`` in every item is ``None``; one present in some items only, or whose
      arrays do not fit together, is the list of the items' values.

    numpy only; with ``as_torch=True`` every numpy array becomes a ``torch.Tensor`` (needs torch:
    ``pip install "vapo-synth[torch]"``).
    """
    batch = list(batch)
    if not batch:
        raise ValueError("collate_instances: empty batch")
    per_instance = ["inst_id" in b and not isinstance(b.get("inst_id"), np.ndarray) for b in batch]
    if any(per_instance) and not all(per_instance):
        raise ValueError("collate_instances: the batch mixes per-image and per-instance items")
    per_instance = per_instance[0]
    keys = []
    for b in batch:
        for k in b:
            if k not in keys:
                keys.append(k)
    if per_instance:
        counts = [1] * len(batch)
    else:
        counts = [len(b["obj_id"]) if "obj_id" in b and b["obj_id"] is not None else 0 for b in batch]
    out = {}
    for k in keys:
        values = [b.get(k) for b in batch]
        if k in INSTANCE_KEYS:
            if per_instance:
                out[k] = _combine(values, "stack")
            elif all(v is None or isinstance(v, list) for v in values) and any(isinstance(v, list) for v in values):
                if any(v is None for v in values):
                    out[k] = values
                else:
                    out[k] = [x for v in values for x in v]
            else:
                out[k] = _combine(values, "concat")
        else:
            out[k] = _combine(values, "stack") if k != "split" else values
    out["batch_index"] = np.repeat(np.arange(len(batch), dtype=np.int64), counts)
    out["num_instances"] = np.asarray(counts, dtype=np.int64)
    if as_torch:
        try:
            import torch
        except ImportError as e:
            raise ImportError('collate_instances(as_torch=True) needs torch: pip install "vapo-synth[torch]"') from e

        def conv(x):
            if isinstance(x, np.ndarray):
                return torch.from_numpy(np.ascontiguousarray(x))
            if isinstance(x, list):
                return [conv(y) for y in x]
            return x

        out = {k: conv(v) for k, v in out.items()}
    return out
