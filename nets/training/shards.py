"""Dataset file format: scenario shards plus a JSON manifest (pure numpy, no torch).

The dataset generator (``datagen``) writes datasets with this module and the training
code (``nets.training.train``) reads them. The names below are a stable API.

Layout of a dataset directory ``DIR``::

    DIR/manifest.json
    DIR/shards/train-00000.npy
    DIR/shards/train-00001.npy
    DIR/shards/test-00000.npy
    ...

Each shard is a 1-D numpy structured array saved with ``np.save`` (uncompressed, no
pickles), so ``np.load(path, mmap_mode="r")`` maps it without unpacking. Its dtype is
:func:`scenario_dtype` ``(H, W)`` with the fields:

=============  =======  =========  ===================================================
field          dtype    shape      meaning
=============  =======  =========  ===================================================
``map``        uint8    (H, W)     1 free, 0 obstacle
``start``      float32  (2,)       start ``(x, y)`` in cells (x = column, y = row)
``goal``       float32  (2,)       goal ``(x, y)`` in cells
``mask``       uint8    (H, W)     1 where at least one RRT path passed the cell
``counts``     uint8    (H, W)     number of RRT runs whose path passed the cell
                                   (0..``runs``)
``family``     uint8    ()         index into ``manifest["families"]``
``map_id``     int64    ()         id of the map the scenario was drawn from
``task_id``    int64    ()         id of the task (start/goal pair)
``successes``  uint8    ()         number of RRT runs that succeeded
=============  =======  =========  ===================================================

Coordinates follow :mod:`nets.encoding`: cell ``(r, c)`` covers x in ``[c, c+1)``
and y in ``[r, r+1)``.

``manifest.json`` holds at least (see :data:`MANIFEST_KEYS`)::

    {
      "format_version": 1,
      "generator_version": "...",        # free-form string of the generator
      "seed": 0,
      "params": {...},                    # generator parameters
      "size": [H, W],
      "runs": 50,                         # RRT runs per scenario
      "families": ["maze", "corridor", "rooms", "junction", "objects"],
      "shards": [{"file": "shards/train-00000.npy", "split": "train", "count": 1000,
                  "sha256": "..."},  # checksum (nets.training.integrity); older: none
                 ...],
      "counts": {"train": {"maze": n, ...}, "test": {"maze": n, ...}}
    }

API:

* :func:`scenario_dtype` ``(h, w)``, :func:`empty_records` ``(n, h, w)``,
  :func:`shard_filename` ``(split, index)``
* :func:`write_shard` ``(path, records)`` -- atomic (:func:`nets.fileio.atomic_writer`)
* :func:`read_shard` ``(path, size=None)`` -- memory-mapped, validated; raises
  :class:`ShardError`
* :func:`write_manifest` ``(dir, manifest)`` (atomic) and :func:`read_manifest` ``(dir)``
* :class:`ScenarioDataset` ``(dir, split)`` -- map-style dataset over a split
* :class:`ScenarioUnion` ``(parts)`` -- several datasets of one map size read as one
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nets.encoding import DEFAULT_POINT_RADIUS, encode_task, single_from_dual
from nets.fileio import PlainWriter, atomic_write_json, atomic_writer

#: Version of this on-disk format; bump on incompatible changes.
FORMAT_VERSION: int = 1

#: Scenario family names in index order (``family`` field indexes this list); the one
#: definition: ``datagen.scenes`` draws these families and imports this tuple.
FAMILIES: tuple[str, ...] = ("maze", "corridor", "rooms", "junction", "objects", "shelves")

#: The families a generated dataset draws by default (``lwplan-datagen --families``), and
#: all that a manifest lists unless the job draws another: a dataset of these five is
#: recorded exactly as before ``shelves`` existed.
DEFAULT_FAMILIES: tuple[str, ...] = FAMILIES[:5]

#: Dataset splits.
SPLITS: tuple[str, ...] = ("train", "test")

#: Keys every manifest must have.
MANIFEST_KEYS: tuple[str, ...] = (
    "format_version",
    "generator_version",
    "seed",
    "params",
    "size",
    "runs",
    "families",
    "shards",
    "counts",
)

MANIFEST_NAME: str = "manifest.json"


class ShardError(ValueError):
    """A shard or manifest is missing, corrupt, truncated or has the wrong layout."""


def scenario_dtype(h: int, w: int) -> np.dtype:
    """Structured dtype of one scenario record for ``(h, w)`` maps.

    Args:
        h: map height in cells.
        w: map width in cells.

    Returns:
        The numpy structured dtype described in the module docstring.
    """
    h, w = int(h), int(w)
    if h < 1 or w < 1:
        raise ValueError(f"map size must be positive, got {h}x{w}")
    return np.dtype(
        [
            ("map", np.uint8, (h, w)),
            ("start", np.float32, (2,)),
            ("goal", np.float32, (2,)),
            ("mask", np.uint8, (h, w)),
            ("counts", np.uint8, (h, w)),
            ("family", np.uint8),
            ("map_id", np.int64),
            ("task_id", np.int64),
            ("successes", np.uint8),
        ]
    )


def empty_records(n: int, h: int, w: int) -> np.ndarray:
    """Zero-filled record array of ``n`` scenarios, ready to be filled and written.

    Args:
        n: number of records.
        h: map height in cells.
        w: map width in cells.

    Returns:
        ``(n,)`` structured array with dtype :func:`scenario_dtype` ``(h, w)``.
    """
    return np.zeros(int(n), dtype=scenario_dtype(h, w))


def shard_filename(split: str, index: int) -> str:
    """Relative path of a shard inside a dataset directory.

    Args:
        split: ``"train"`` or ``"test"``.
        index: shard number (>= 0).

    Returns:
        ``"shards/{split}-{index:05d}.npy"``.
    """
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    return f"shards/{split}-{int(index):05d}.npy"


def _size_of(dtype: np.dtype) -> tuple[int, int] | None:
    if dtype.names is None or "map" not in dtype.names:
        return None
    shape = dtype["map"].shape
    if len(shape) != 2:
        return None
    return int(shape[0]), int(shape[1])


def write_shard(path: str | os.PathLike[str], records: np.ndarray) -> str:
    """Write scenario records to a shard file atomically.

    Args:
        path: destination ``.npy`` file (its directory is created if needed).
        records: ``(n,)`` structured array with dtype :func:`scenario_dtype`.

    Returns:
        The file's hex SHA-256, for the manifest's entry.

    Raises:
        ValueError: if ``records`` does not have the scenario dtype.
    """
    records = np.asarray(records)
    size = _size_of(records.dtype)
    if records.ndim != 1 or size is None or records.dtype != scenario_dtype(*size):
        raise ValueError(
            f"records for {os.fspath(path)} must be a 1-D array of scenario_dtype(h, w), "
            f"got dtype {records.dtype} with shape {records.shape}"
        )
    records = np.ascontiguousarray(records)
    with atomic_writer(path, make_parents=True) as fh:
        # through Python's write (numpy's own short-write error carries no errno to report)
        np.save(PlainWriter(fh), records, allow_pickle=False)
    from nets.training.integrity import file_sha256

    return file_sha256(path)


def read_shard(path: str | os.PathLike[str], size: Sequence[int] | None = None) -> np.ndarray:
    """Open a shard read-only (memory-mapped) and validate its layout.

    Args:
        path: shard ``.npy`` file.
        size: expected ``(H, W)``; ``None`` accepts any size.

    Returns:
        ``(n,)`` read-only memory-mapped structured array.

    Raises:
        ShardError: one-line message naming the file if it is missing, truncated,
            corrupt, pickled or has a dtype other than :func:`scenario_dtype`.
    """
    name = os.fspath(path)
    try:
        arr = np.load(name, mmap_mode="r", allow_pickle=False)
    except FileNotFoundError:
        raise ShardError(f"shard {name}: file not found") from None
    except (ValueError, OSError, EOFError, TypeError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ShardError(f"shard {name}: corrupt or truncated ({msg})") from None
    if not isinstance(arr, np.ndarray):
        raise ShardError(f"shard {name}: not a single numpy array")
    found = _size_of(arr.dtype)
    if arr.ndim != 1 or found is None or arr.dtype != scenario_dtype(*found):
        raise ShardError(f"shard {name}: wrong layout (dtype {arr.dtype}, shape {arr.shape})")
    if size is not None and tuple(int(s) for s in size) != found:
        raise ShardError(
            f"shard {name}: map size {found[0]}x{found[1]} does not match "
            f"manifest size {int(size[0])}x{int(size[1])}"
        )
    return arr


def write_manifest(directory: str | os.PathLike[str], manifest: dict[str, Any]) -> Path:
    """Validate and write ``manifest.json`` atomically.

    Args:
        directory: dataset directory.
        manifest: dict with at least :data:`MANIFEST_KEYS`.

    Returns:
        Path of the written manifest.

    Raises:
        ValueError: if a required key is missing or not JSON-serialisable.
    """
    missing = [k for k in MANIFEST_KEYS if k not in manifest]
    if missing:
        raise ValueError(f"manifest is missing keys: {', '.join(missing)}")
    return atomic_write_json(Path(directory) / MANIFEST_NAME, manifest, make_parents=True)


def read_manifest(directory: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate ``manifest.json`` of a dataset directory.

    Args:
        directory: dataset directory.

    Returns:
        The manifest dict.

    Raises:
        ShardError: one-line message naming the file if it is missing, not JSON, has
            an unsupported ``format_version`` or lacks required keys.
    """
    path = Path(directory) / MANIFEST_NAME
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ShardError(f"manifest {path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ShardError(f"manifest {path}: unreadable ({exc})") from None
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ShardError(f"manifest {path}: invalid JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise ShardError(f"manifest {path}: top level is not an object")
    missing = [k for k in MANIFEST_KEYS if k not in manifest]
    if missing:
        raise ShardError(f"manifest {path}: missing keys {', '.join(missing)}")
    if manifest["format_version"] != FORMAT_VERSION:
        raise ShardError(
            f"manifest {path}: format_version {manifest['format_version']!r} "
            f"is not supported (expected {FORMAT_VERSION})"
        )
    size = manifest["size"]
    if not (
        isinstance(size, list)
        and len(size) == 2
        and all(isinstance(s, int) and s > 0 for s in size)
    ):
        raise ShardError(f"manifest {path}: size must be [H, W], got {size!r}")
    shards = manifest["shards"]
    if not isinstance(shards, list) or not all(
        isinstance(s, dict) and {"file", "split", "count"} <= set(s) for s in shards
    ):
        raise ShardError(f"manifest {path}: shards must be a list of {{file, split, count}}")
    runs = manifest["runs"]
    if not isinstance(runs, int) or runs < 1:
        raise ShardError(f"manifest {path}: runs must be a positive integer, got {runs!r}")
    return manifest


def split_shards(manifest: dict[str, Any], split: str) -> list[dict[str, Any]]:
    """Shard entries of one split in manifest order.

    Args:
        manifest: as returned by :func:`read_manifest`.
        split: ``"train"`` or ``"test"``.

    Returns:
        List of ``{"file", "split", "count"}`` dicts.
    """
    return [s for s in manifest["shards"] if s["split"] == split]


class ScenarioDataset:
    """Map-style dataset over all shards of one split (usable with ``DataLoader``).

    It implements the ``torch.utils.data.Dataset`` protocol (``__len__`` /
    ``__getitem__``) without importing torch, so this module stays importable by the
    numpy-only dataset generator; ``DataLoader``'s default collation turns the
    returned numpy arrays into tensors. Shards are opened lazily (memory-mapped) in
    the process that reads them, so the dataset pickles cheaply to loader workers.

    Each item is a tuple:

    * ``input``: ``(2, H, W)`` float32 from :func:`nets.encoding.encode_task`
      (``encoding="dual"``) or ``(1, H, W)`` from the single-image encoding
      (``encoding="single"``);
    * ``target``: ``(1, H, W)`` float32 ``mask`` (1 on any RRT path); with a ``teacher``,
      ``(1 - teacher_weight) * mask + teacher_weight * teacher map`` (distillation);
    * if ``soft_target``: ``(1, H, W)`` float32 ``counts / runs`` in [0, 1];
    * if ``return_points``: ``start`` and ``goal``, each ``(2,)`` float32 ``(x, y)``.

    Args:
        directory: dataset directory holding ``manifest.json``.
        split: ``"train"`` or ``"test"``.
        encoding: ``"dual"`` or ``"single"``.
        soft_target: also return the soft target.
        return_points: also return the start and goal coordinates.
        point_radius: disc radius in cells of the encoded points.
        limit: use only the first ``limit`` scenarios of the split (``None`` = all).
        validate: open and check every shard now (layout, count, checksum, values:
            :func:`nets.training.integrity.verify_shard`), so damage surfaces at construction.
        indices: use only these scenarios of the split (positions in the split, before
            ``limit``; e.g. from :func:`split_by_map`); ``None`` = all.
        teacher: ``(N_split, H, W)`` uint8 ``.npy`` file of teacher maps (probability x
            255) of the whole split, in split order (:mod:`nets.training.distill`), opened
            memory-mapped where it is read; ``None`` = the mask alone.
        teacher_weight: the teacher map's share of the target, in [0, 1].

    Raises:
        ShardError: on a bad manifest, a missing split or a bad shard.
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        split: str,
        *,
        encoding: str = "dual",
        soft_target: bool = False,
        return_points: bool = False,
        point_radius: float = DEFAULT_POINT_RADIUS,
        limit: int | None = None,
        validate: bool = True,
        indices: Sequence[int] | None = None,
        teacher: str | os.PathLike[str] | None = None,
        teacher_weight: float = 0.0,
    ) -> None:
        if encoding not in ("dual", "single"):
            raise ValueError(f"encoding must be 'dual' or 'single', got {encoding!r}")
        self.directory = Path(directory)
        self.split = split
        self.encoding = encoding
        self.soft_target = soft_target
        self.return_points = return_points
        self.point_radius = float(point_radius)
        self.manifest = read_manifest(self.directory)
        self.size: tuple[int, int] = (int(self.manifest["size"][0]), int(self.manifest["size"][1]))
        self.runs: int = int(self.manifest["runs"])
        entries = split_shards(self.manifest, split)
        self.files: list[Path] = [self.directory / e["file"] for e in entries]
        counts = [int(e["count"]) for e in entries]
        self._arrays: dict[int, np.ndarray] = {}
        if validate:  # layout, count, checksum and values (nets.training.integrity)
            from nets.training.integrity import note_missing_checksums, verify_shard

            note_missing_checksums(self.directory / MANIFEST_NAME, entries)
            n_families = len(self.manifest["families"])
            for i, f in enumerate(self.files):
                sha = entries[i].get("sha256")
                sha = sha if isinstance(sha, str) else None
                self._arrays[i] = verify_shard(f, self.size, counts[i], self.runs, n_families, sha)
        self._offsets = np.concatenate([[0], np.cumsum(counts, dtype=np.int64)])
        total = int(self._offsets[-1])
        self._index: np.ndarray | None = None
        if indices is not None:
            idx = np.asarray(indices, dtype=np.int64).reshape(-1)
            if idx.size and (idx.min() < 0 or idx.max() >= total):
                raise ShardError(f"scenario indices out of range 0..{total - 1} of split {split}")
            self._index = idx
            total = int(idx.size)
        self._len = total if limit is None else max(0, min(total, int(limit)))
        self.teacher = None if teacher is None else Path(teacher)
        self.teacher_weight = float(teacher_weight)
        self._teacher: np.ndarray | None = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_arrays"] = {}
        state["_teacher"] = None
        return state

    def __len__(self) -> int:
        return self._len

    def _shard(self, i: int) -> np.ndarray:
        arr = self._arrays.get(i)
        if arr is None:
            arr = read_shard(self.files[i], self.size)
            self._arrays[i] = arr
        return arr

    def position(self, index: int) -> int:
        """Scenario ``index``'s position in the whole split (after ``indices``)."""
        if index < 0:
            index += self._len
        if not 0 <= index < self._len:
            raise IndexError(f"index {index} out of range for {self._len} scenarios")
        return index if self._index is None else int(self._index[index])

    def record(self, index: int) -> np.void:
        """The raw structured record of scenario ``index`` (see module docstring)."""
        index = self.position(index)
        shard = int(np.searchsorted(self._offsets, index, side="right") - 1)
        return self._shard(shard)[index - int(self._offsets[shard])]

    def split_field(self, name: str) -> np.ndarray:
        """Record field ``name`` of every scenario of the whole split, in split order (before
        ``indices`` and ``limit``; reads only that field of the memory-mapped shards)."""
        arrays = [np.asarray(self._shard(i)[name]) for i in range(len(self.files))]
        return np.concatenate(arrays) if arrays else np.zeros(0, scenario_dtype(*self.size)[name])

    def field(self, name: str) -> np.ndarray:
        """``(len(self),)`` values of record field ``name`` of every item, in item order."""
        values = self.split_field(name)
        if self._index is not None:
            values = values[self._index]
        return values[: self._len]

    def __getitem__(self, index: int) -> tuple[np.ndarray, ...]:
        rec = self.record(int(index))
        x = encode_task(rec["map"], rec["start"], rec["goal"], self.point_radius)
        if self.encoding == "single":
            x = single_from_dual(x)
        target = (rec["mask"] != 0).astype(np.float32)
        if self.teacher is not None:
            if self._teacher is None:
                self._teacher = np.load(self.teacher, mmap_mode="r")
            soft = self._teacher[self.position(int(index))].astype(np.float32) / 255.0
            target = (1.0 - self.teacher_weight) * target + self.teacher_weight * soft
        items: list[np.ndarray] = [x, target[None]]
        if self.soft_target:
            items.append((rec["counts"].astype(np.float32) / self.runs)[None])
        if self.return_points:
            items.append(np.asarray(rec["start"], dtype=np.float32).copy())
            items.append(np.asarray(rec["goal"], dtype=np.float32).copy())
        return tuple(items)

    def __iter__(self) -> Iterator[tuple[np.ndarray, ...]]:
        for i in range(len(self)):
            yield self[i]


class ScenarioUnion:
    """Several :class:`ScenarioDataset` parts of one map size read as one, in order.

    ``lwplan-train --data A B ...`` trains on all of them (e.g. generated scenes and your
    own maps, or datasets made in several jobs). Items are the parts' items; index ``i`` is
    part ``k``'s item ``i - offset[k]``.

    Args:
        parts: at least one dataset, all with one ``size`` and one item layout
            (``encoding``, ``soft_target``, ``return_points``, ``point_radius``).
        limit: use only the first ``limit`` scenarios of the concatenation (None: all).

    Raises:
        ShardError: no parts, or parts of different map sizes or item layouts.
    """

    def __init__(self, parts: Sequence[ScenarioDataset], *, limit: int | None = None) -> None:
        if not parts:
            raise ShardError("a union of datasets needs at least one dataset")
        first = parts[0]
        for part in parts[1:]:
            if part.size != first.size:
                raise ShardError(
                    f"dataset {part.directory}: maps of {part.size[0]}x{part.size[1]} cells, but "
                    f"{first.directory}'s are {first.size[0]}x{first.size[1]}"
                )
            layout = ("encoding", "soft_target", "return_points", "point_radius")
            if any(getattr(part, a) != getattr(first, a) for a in layout):
                raise ShardError(f"dataset {part.directory}: items of another layout")
        self.parts: list[ScenarioDataset] = list(parts)
        self.size: tuple[int, int] = first.size
        self.point_radius: float = first.point_radius
        self.return_points: bool = first.return_points
        self._offsets = np.concatenate([[0], np.cumsum([len(p) for p in parts], dtype=np.int64)])
        total = int(self._offsets[-1])
        self._len = total if limit is None else max(0, min(total, int(limit)))

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, index: int) -> tuple[np.ndarray, ...]:
        index = int(index)
        if index < 0:
            index += self._len
        if not 0 <= index < self._len:
            raise IndexError(f"index {index} out of range for {self._len} scenarios")
        k = int(np.searchsorted(self._offsets, index, side="right") - 1)
        return self.parts[k][index - int(self._offsets[k])]


def map_ids(dataset: ScenarioDataset) -> np.ndarray:
    """(N,) int64 ``map_id`` of every scenario of ``dataset``'s whole split, in order (reads
    only that field of the memory-mapped shards)."""
    return dataset.split_field("map_id").astype(np.int64, copy=False)


def has_split(manifest: dict[str, Any], split: str) -> bool:
    """Whether ``manifest`` lists at least one shard of ``split``."""
    return any(e.get("split") == split for e in manifest.get("shards", []))


def held_out_maps(train: ScenarioDataset, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """``(keep, held_out)`` positions in ``train``: ``fraction`` of its maps held out for
    validation by :func:`split_by_map` (the rule ``lwplan-train`` and ``lwplan-eval-net
    --split val`` share, so both see the same validation maps)."""
    return split_by_map(map_ids(train), fraction)


def split_by_map(ids: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """Split scenarios into two parts by map, so that no map is in both.

    The held-out maps are ``round(fraction * n_maps)`` (at least 1, at most ``n_maps - 1``,
    when there are two maps or more) of the sorted distinct map ids, evenly spaced over them (as the generator spaces its test shards), so the choice depends on the
    data alone, not on a seed, and is the same in every run on that dataset.

    Args:
        ids: (N,) map id of each scenario.
        fraction: share of the maps to hold out, in (0, 1).

    Returns:
        ``(keep, held_out)``: sorted scenario positions; ``held_out`` is empty when there
        are fewer than two maps or ``fraction`` is 0.
    """
    ids = np.asarray(ids, dtype=np.int64)
    maps = np.unique(ids)
    n_out = min(max(int(round(float(fraction) * len(maps))), 1), len(maps) - 1)
    if fraction <= 0 or n_out <= 0:
        return np.arange(len(ids)), np.zeros(0, np.int64)
    pick = np.unique(np.floor((np.arange(n_out) + 0.5) * len(maps) / n_out).astype(np.int64))
    held = np.isin(ids, maps[pick])
    return np.flatnonzero(~held), np.flatnonzero(held)


def family_counts(
    records: np.ndarray, families: Sequence[str] = DEFAULT_FAMILIES
) -> dict[str, int]:
    """Count records per family name (helper for the manifest's ``counts``).

    Args:
        records: structured array with a ``family`` field.
        families: names in index order.

    Returns:
        ``{name: count}`` for every family (zero counts included).
    """
    idx = np.asarray(records["family"], dtype=np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= len(families)):
        raise ValueError(f"family index out of range 0..{len(families) - 1}")
    binc = np.bincount(idx, minlength=len(families))
    return {name: int(binc[i]) for i, name in enumerate(families)}
