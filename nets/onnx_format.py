"""What an lwplan guidance network looks like as an ONNX file (no imports beyond the stdlib).

:mod:`nets.export` writes files of this form and the run-time plugin
(:mod:`lwplan_ompl.backends`) checks them against it, so the two cannot disagree:

* one input named :data:`INPUT_NAME`, ``(batch, C, H, W)`` float32 with ``C`` = 2 for the dual
  encoding (:func:`nets.encoding.encode_task`) or 1 for the single image, ``H`` and ``W``
  dynamic (multiples of 16);
* one output named :data:`OUTPUT_NAME`, ``(batch, 1, H, W)`` probabilities in [0, 1];
* metadata (``metadata_props``): :data:`META_KIND` = :data:`KIND` marks the file as ours,
  :data:`META_INPUT_KIND` the encoding, :data:`META_SOURCE_SHA256` the SHA-256 of the
  checkpoint it was exported from (so a stale export beside a retrained ``.pt`` is noticed),
  :data:`META_MODEL_NAME` the architecture.
"""

from __future__ import annotations

import hashlib
import os

INPUT_NAME = "task"
OUTPUT_NAME = "guidance"
KIND = "lwplan-guidance-onnx-v1"
META_KIND = "lwplan_kind"
META_INPUT_KIND = "lwplan_input_kind"
META_MODEL_NAME = "lwplan_model_name"
META_SOURCE_SHA256 = "lwplan_source_sha256"


def channels_of(input_kind: str) -> int:
    """Input channels of an encoding: 2 for "dual", 1 for "single"."""
    return 1 if input_kind == "single" else 2


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
