"""The output-directory protocol of a job: the lock, the job file (``datagen.json``), the
manifest, the check that a directory can take a job (:func:`prepare_output`) and a dataset's
progress (:func:`dataset_status`)."""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from nets.training.integrity import verify_shard
from nets.training.shards import (
    FORMAT_VERSION,
    MANIFEST_NAME,
    SPLITS,
    ShardError,
    read_manifest,
)

from .errors import DatagenError
from .params import GENERATOR_VERSION, Params
from .plan import ShardSpec, shard_family_counts
from .sources import MapSource

JOB_FILE = "datagen.json"
LOCK_FILE = ".datagen.lock"


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise DatagenError(f"{path}: unreadable job file ({exc})") from None


def _dataset_files(out: Path) -> list[Path]:
    files = [out / JOB_FILE, out / MANIFEST_NAME]
    sd = out / "shards"
    if sd.is_dir():
        files += sorted(sd.glob("*.npy")) + sorted(sd.glob(".*.tmp"))
    return [f for f in files if f.exists()]


def _short(value: Any) -> str:
    if isinstance(value, list) and len(repr(value)) > 60:
        return f"<{len(value)} items>"
    text = repr(value)
    return text if len(text) <= 60 else text[:24] + "..."


def _diff_params(old: dict[str, Any], new: dict[str, Any]) -> str:
    keys = sorted(set(old) | set(new))
    diff = [k for k in keys if old.get(k) != new.get(k)]
    parts = []
    for k in diff[:4]:
        a, b = old.get(k), new.get(k)
        if k == "map_files" and isinstance(a, list) and isinstance(b, list):
            gone = [f for f in a if f not in b]
            added = [f for f in b if f not in a]
            what = ", ".join(
                x
                for x in (
                    f"{len(gone)} removed (e.g. {gone[0]})" if gone else "",
                    f"{len(added)} added (e.g. {added[0]})" if added else "",
                )
                if x
            )
            parts.append(f"map_files: {what or 'order changed'}")
        elif k == "maps_sha256":
            parts.append("map contents changed (maps_sha256)")
        else:
            parts.append(f"{k} {_short(a)} -> {_short(b)}")
    return ", ".join(parts)


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on the output directory (released when the process dies)."""
    import fcntl

    fh = open(out / LOCK_FILE, "a+")  # noqa: SIM115
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatagenError(
                f"{out}: another lwplan-datagen run is writing this directory"
            ) from None
        yield
    finally:
        fh.close()


def prepare_output(out: Path, params: Params, force: bool, wipe: bool = True) -> None:
    """Check that ``out`` can take this job; with ``force`` delete another dataset there.

    Args:
        out: the dataset directory (created if missing).
        params: the job's parameters.
        force: replace a dataset made with other parameters.
        wipe: actually delete it (only while holding the directory lock); False only checks.

    Raises:
        DatagenError: not a directory, not writable, or holding another dataset.
    """
    if out.exists() and not out.is_dir():
        raise DatagenError(f"--out {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DatagenError(f"cannot create output directory {out}: {exc.strerror or exc}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise DatagenError(f"output directory {out} is not writable")
    try:
        probe = out / f".datagen-probe-{os.getpid()}.tmp"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise DatagenError(
            f"output directory {out} is not writable: {exc.strerror or exc}"
        ) from None
    want = {"generator_version": GENERATOR_VERSION, "params": params.to_json()}
    job = _read_json(out / JOB_FILE)
    existing = _dataset_files(out)
    if (
        job is not None
        and job.get("generator_version") == want["generator_version"]
        and job.get("params") == want["params"]
    ):
        return
    if existing:
        if not force:
            if job is None:
                why = "a dataset without a datagen.json job file (made elsewhere?)"
            elif job.get("generator_version") != want["generator_version"]:
                why = f"a dataset from generator {job.get('generator_version')!r}"
            else:
                why = f"a dataset made with other parameters ({_diff_params(job.get('params', {}), want['params'])})"
            raise DatagenError(
                f"{out} already holds {why}; use --force to replace it, or another --out"
            )
        if wipe:  # only under the lock: another run may be writing here
            for f in existing:
                f.unlink()


def manifest(
    params: Params,
    plan: list[ShardSpec],
    done: set[int],
    source: MapSource,
    digests: dict[int, str] | None = None,
) -> dict[str, Any]:
    """The ``manifest.json`` document of a job whose shards ``done`` (plan indices) exist.

    It lists only those shards, in (split, number) order, with their family counts and, where
    ``digests`` (plan index -> hex SHA-256 of the file) has one, their checksum (``sha256``),
    and says ``"complete": false`` until every planned shard is there.
    """
    digests = digests or {}
    order = sorted(
        (s for s in plan if s.index in done),
        key=lambda s: (SPLITS.index(s.split), s.split_index),
    )
    counts = {split: dict.fromkeys(source.families, 0) for split in SPLITS}
    for s in order:
        for fam, n in shard_family_counts(params, s, source).items():
            counts[s.split][fam] += n
    planned = {split: sum(s.n_scenarios for s in plan if s.split == split) for split in SPLITS}
    return {
        "format_version": FORMAT_VERSION,
        "generator_version": GENERATOR_VERSION,
        "seed": params.seed,
        "params": params.to_json(),
        "size": [int(params.size[0]), int(params.size[1])],
        "runs": params.runs,
        "families": list(source.families),
        "shards": [
            {"file": s.file, "split": s.split, "count": s.n_scenarios}
            | ({"sha256": digests[s.index]} if s.index in digests else {})
            for s in order
        ],
        "counts": counts,
        "complete": len(done) == len(plan),
        "planned": {"shards": len(plan), "scenarios": params.count, **planned},
        **source.manifest_extra(),
    }


def recorded_digests(out: Path) -> dict[str, str]:
    """``{shard file: sha256}`` of the manifest already in ``out`` (empty when there is none,
    it is unreadable, or it records no checksums)."""
    try:
        m = read_manifest(out)
    except ShardError:
        return {}
    return {e["file"]: e["sha256"] for e in m["shards"] if isinstance(e.get("sha256"), str)}


def shard_ok(
    out: Path, params: Params, spec: ShardSpec, sha256: str | None = None, families: int = 256
) -> str | None:
    """The checksum of the shard file of ``spec`` when it exists and is sound, else None (a
    warning on stderr when it is there but must be made again).

    Sound: it reads, holds the planned number of records, matches ``sha256`` (the checksum
    the manifest recorded, when there is one) and its values are in range
    (:func:`nets.training.integrity.verify_shard`).

    Args:
        families: how many families the dataset draws (the bound of the ``family`` field).
    """
    from nets.training.integrity import file_sha256

    path = out / spec.file
    if not path.exists():
        return None
    try:
        verify_shard(path, params.size, spec.n_scenarios, params.runs, families, sha256)
        return sha256 if sha256 is not None else file_sha256(path)
    except ShardError as exc:
        print(f"lwplan-datagen: warning: {exc}; making it again", file=sys.stderr)
    except OSError as exc:
        print(f"lwplan-datagen: warning: shard {path}: {exc}; making it again", file=sys.stderr)
    return None


def dataset_status(out: str | os.PathLike[str]) -> dict[str, Any]:
    """Progress of a dataset directory: ``{"complete", "shards_done", "shards_total"}``.

    Raises:
        nets.training.shards.ShardError: when the manifest is missing or unreadable.
    """
    m = read_manifest(out)
    planned = m.get("planned", {})
    return {
        "complete": bool(m.get("complete", True)),
        "shards_done": len(m["shards"]),
        "shards_total": int(planned.get("shards", len(m["shards"]))),
    }
