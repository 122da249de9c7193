"""Dataset integrity: a SHA-256 checksum per shard, and the values a shard may hold.

``lwplan-datagen`` records each shard's checksum in the manifest (``"sha256"`` in its entry of
``shards``); :func:`verify_shard` checks a shard against it and checks the values themselves,
so a same-size overwrite, garbage bytes or a NaN start are refused with the shard named
before any training or evaluation starts, and a rerun of ``lwplan-datagen`` makes such a
shard again. The value checks (see :func:`check_values`) also cover manifests written
before checksums existed; for those :func:`note_missing_checksums` says once that only they
were made.

Cost: one sequential read of each shard (hashing runs at roughly 1 GB/s) the first time a
process opens it; later openings of the unchanged file (same size, modification time and
inode) are not checked again.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

import numpy as np

from nets.training.shards import ShardError, read_shard

__all__ = ["check_values", "file_sha256", "note_missing_checksums", "verify_shard"]

#: Bytes read per step while hashing.
_CHUNK = 1 << 20

#: Files verified in this process: (path, size, mtime_ns, inode, checksum, runs, families).
_VERIFIED: set[tuple] = set()
_NOTED: set[str] = set()


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB steps)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _first(bad: np.ndarray) -> str:
    idx = np.flatnonzero(bad)
    return f"{idx.size} record(s), the first is record {int(idx[0])}"


def check_values(arr: np.ndarray, name: str, runs: int, families: int) -> None:
    """Refuse records whose values no generator writes.

    ``map`` and ``mask`` must be 0 or 1; ``counts`` and ``successes`` at most ``runs``;
    ``start`` and ``goal`` finite and inside the map (``0 <= x <= W``, ``0 <= y <= H``, cells);
    ``family`` below ``families``.

    Args:
        arr: the shard's records (:func:`nets.training.shards.scenario_dtype`).
        name: the shard's file name, for the message.
        runs: RRT runs per scenario (the manifest's ``runs``).
        families: how many families the manifest lists.

    Raises:
        ShardError: one line naming the shard, the field and the first bad record.
    """
    if len(arr) == 0:
        return
    h, w = arr.dtype["map"].shape
    checks = []
    for field in ("map", "mask"):
        values = np.asarray(arr[field]).reshape(len(arr), -1)
        checks.append((values.max(axis=1) > 1, f"'{field}' values other than 0 and 1"))
    counts = np.asarray(arr["counts"]).reshape(len(arr), -1).max(axis=1)
    checks.append((counts > runs, f"'counts' above the {runs} runs"))
    checks.append((np.asarray(arr["successes"]) > runs, f"'successes' above the {runs} runs"))
    for field in ("start", "goal"):
        xy = np.asarray(arr[field], dtype=np.float64)
        finite = np.isfinite(xy).all(axis=1)
        with np.errstate(invalid="ignore"):
            inside = (xy[:, 0] >= 0) & (xy[:, 0] <= w) & (xy[:, 1] >= 0) & (xy[:, 1] <= h)
        checks.append((~finite, f"a NaN or infinite '{field}'"))
        checks.append((finite & ~inside, f"a '{field}' outside the {h}x{w} map"))
    checks.append((np.asarray(arr["family"]) >= families, f"a 'family' index >= {families}"))
    for bad, what in checks:
        if bad.any():
            raise ShardError(
                f"shard {name}: {_first(bad)} with {what}; the shard is damaged (make it "
                "again: rerun lwplan-datagen on its folder)"
            )


def verify_shard(
    path: str | os.PathLike[str],
    size: tuple[int, int],
    count: int,
    runs: int,
    families: int,
    sha256: str | None = None,
) -> np.ndarray:
    """Open a shard (:func:`~nets.training.shards.read_shard`) and check it completely.

    Args:
        path: the shard file.
        size: the manifest's ``(H, W)``.
        count: records the manifest says it holds.
        runs: the manifest's ``runs``.
        families: how many families the manifest lists.
        sha256: the checksum the manifest records, or None (older manifests): then only the
            layout, the count and the values are checked.

    Returns:
        The memory-mapped records.

    Raises:
        ShardError: one line naming the shard: missing, truncated, wrong layout or count,
            checksum mismatch, or bad values.
    """
    name = os.fspath(path)
    arr = read_shard(path, size)
    if len(arr) != count:
        raise ShardError(f"shard {name}: holds {len(arr)} records but the manifest says {count}")
    st = os.stat(name)
    key = (os.path.realpath(name), st.st_size, st.st_mtime_ns, st.st_ino, sha256, runs, families)
    if key in _VERIFIED:
        return arr
    if sha256 is not None:
        try:
            found = file_sha256(name)
        except OSError as exc:
            raise ShardError(f"shard {name}: unreadable ({exc.strerror or exc})") from None
        if found != sha256:
            raise ShardError(
                f"shard {name}: checksum mismatch (the file changed after it was written); "
                "the shard is damaged (make it again: rerun lwplan-datagen on its folder)"
            )
    check_values(arr, name, runs, families)
    _VERIFIED.add(key)
    return arr


def note_missing_checksums(manifest_path: str | os.PathLike[str], entries: list[dict]) -> None:
    """Say once per manifest (on stderr) that it records no checksums for some shards."""
    missing = sum(1 for e in entries if not isinstance(e.get("sha256"), str))
    key = os.fspath(Path(manifest_path).resolve())
    if missing and key not in _NOTED:
        _NOTED.add(key)
        print(
            f"note: {manifest_path} records no checksum for {missing} shard(s) (made by an "
            "older lwplan-datagen); they are checked for layout and values only",
            file=sys.stderr,
        )
