"""vapo-synth's Python side: submit render jobs, stream their shards into training, read every output.

- :class:`Client` / :class:`Job` — the HTTP job API of ``vapo-synth serve`` (``client.py``).
- :func:`webdataset_pipeline` — a ``webdataset.WebDataset`` over a job's shards, read straight from the
  server with their sha256 checked while streaming, decoded into documented sample dicts
  (``streaming.py``; needs the ``webdataset`` extra).
- :class:`BopDataset` / :func:`collate_instances` — map-style dataset over BOP chunks written by
  vapo-synth or BlenderProc (``bop.py``).
- :mod:`vapo_synth.cloud` — outputs that ``render``/``batch`` wrote to object storage (``s3://``), read
  without the server: complete shards listed from ``manifests/``, sha256 checked while streaming (the
  ``cloud`` extra: fsspec with s3fs).
- Readers: object cards, the visibility report, shard manifests (``readers.py``), and the member
  decoders (``decode.py``): 16-bit depth PNG, EXR depth, COCO RLE masks, ``.kp.npz``.

Only numpy and pillow are required; webdataset, torch and OpenEXR are imported when used.
"""

from .errors import ApiError, JobError, ShardIntegrityError, VapoError
from .client import Client, Job
from .decode import (
    decode_depth_exr,
    decode_depth_png,
    decode_json,
    decode_kp_npz,
    decode_masks,
    decode_rgb,
    rle_to_mask,
)
from .bop import BopDataset, collate_instances
from .readers import read_card, read_manifest, read_report, verify_output, verify_shard
from .streaming import decode_sample, webdataset_pipeline

#: Equal to the binary's version (``vapo-synth --version``): the package is versioned with it.
__version__ = "0.1.0"

__all__ = [
    "ApiError",
    "BopDataset",
    "Client",
    "Job",
    "JobError",
    "ShardIntegrityError",
    "VapoError",
    "collate_instances",
    "decode_depth_exr",
    "decode_depth_png",
    "decode_json",
    "decode_kp_npz",
    "decode_masks",
    "decode_rgb",
    "decode_sample",
    "read_card",
    "read_manifest",
    "read_report",
    "rle_to_mask",
    "verify_output",
    "verify_shard",
    "webdataset_pipeline",
    "__version__",
]
