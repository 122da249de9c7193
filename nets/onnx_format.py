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
  :data:`META_MODEL_NAME` the architecture, :data:`META_MODEL_VERSION` the model's version
  (e.g. ``"1.0"``; absent for an unversioned checkpoint).

A model version is a short label such as ``"1.0"`` (:func:`model_version_problem` says which
labels are allowed); the same rule holds for a checkpoint's ``model_version``
(:mod:`nets.checkpoint`), so an export never carries a label the checkpoint could not.
"""

from __future__ import annotations

import hashlib
import os
import re

INPUT_NAME = "task"
OUTPUT_NAME = "guidance"
KIND = "lwplan-guidance-onnx-v1"
META_KIND = "lwplan_kind"
META_INPUT_KIND = "lwplan_input_kind"
META_MODEL_NAME = "lwplan_model_name"
META_SOURCE_SHA256 = "lwplan_source_sha256"
META_MODEL_VERSION = "lwplan_model_version"

#: Longest model version, characters (a label such as "1.0" or "1.1-rc1", not a description).
MAX_MODEL_VERSION_LEN = 32
_VERSION_RE = re.compile(r"[0-9A-Za-z][0-9A-Za-z._+-]*")


def model_version_problem(value: object) -> str | None:
    """What is wrong with ``value`` as a model version, or None when it is one.

    A model version is a non-empty string of at most :data:`MAX_MODEL_VERSION_LEN` characters:
    letters, digits and ``. _ + -``, starting with a letter or digit (``"1.0"``, ``"2.1-rc1"``).
    It is printed in one line beside the model's name, so spaces and control characters are
    refused.
    """
    if not isinstance(value, str):
        return f"must be a string such as '1.0', got {type(value).__name__}"
    if not value:
        return "must not be empty"
    if len(value) > MAX_MODEL_VERSION_LEN:
        return f"is {len(value)} characters long (at most {MAX_MODEL_VERSION_LEN})"
    if not _VERSION_RE.fullmatch(value):
        return (
            f"{value!r} may hold only letters, digits and . _ + - "
            "and must start with a letter or digit"
        )
    return None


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
