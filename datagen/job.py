"""The generation job: parameters, the shard plan, resumable execution on local processes or a
Dask cluster.

Plan. ``count`` scenarios come from ``ceil(count / tasks_per_map)`` maps; map ``j`` belongs to
family ``families[j % len(families)]`` and holds ``tasks_per_map`` tasks (the last map fewer,
so the total is exactly ``count``). ``maps_per_shard`` consecutive maps make one shard, and
whole shards are assigned to the test split (evenly spaced, ``round(test_fraction * shards)``
of them, at least one when there are two shards or more; all of them with ``split="test"``),
so no map is in both splits. The maps come from a :class:`~datagen.sources.MapSource`: the scene
families above, or the user's map files (``--maps``: one map per file, ``tasks_per_map`` tasks
on each, ``count = files x tasks_per_map``); planning, making and writing shards are the same
for both.

Determinism. A shard is a pure function of the parameters and its index: map ``j``, attempt
``a`` draws everything (the map, its tasks, the OMPL seed of each task) from
``numpy.random.SeedSequence(seed, spawn_key=(j, a))``, and RRT runs are bounded by iterations,
not time (:mod:`datagen.groundtruth`); a file map is the same on every attempt, only its
tasks are drawn again. Which process makes a shard, and when, does not matter:
the same parameters give byte-identical shard files with any ``--workers`` or on a cluster.

Resume. ``DIR/datagen.json`` records the generator version and the parameters when a job
starts. Shards are written to a temporary name and renamed (:func:`nets.training.shards.write_shard`),
and ``manifest.json`` is rewritten atomically after every finished shard: it lists only the
shards that exist completely, with ``"complete": false`` until the last one is done. Running the
same command again skips the finished shards; a directory holding a dataset made with other
parameters is refused unless ``force`` (which deletes that dataset first), so two datasets are
never mixed. Only the coordinating process writes files; workers return records.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nets.fileio import atomic_write_json
from nets.training import shards as fmt

from .errors import DatagenError
from .executor import SchedulerError, imap_unordered
from .executor import connect_dask as _connect_dask
from .scenes import FAMILIES, MIN_SIZE
from .sources import (
    FILE_MAP_ATTEMPTS,
    MAX_FAMILIES,
    MAX_MAP_ATTEMPTS,
    MapFiles,
    MapSource,
    SceneFamilies,
    family_name,
    load_map_folder,
    source_for,
)
from .tasks import TaskSampler, default_min_distance

__all__ = [
    "FILE_MAP_ATTEMPTS",
    "GENERATOR_VERSION",
    "MAX_MAP_ATTEMPTS",
    "DatagenError",
    "JobResult",
    "MapFiles",
    "MapSource",
    "Params",
    "SceneFamilies",
    "ShardSpec",
    "ShardStats",
    "check_maps",
    "load_map_folder",
    "make_map_records",
    "make_shard",
    "map_params",
    "plan_shards",
    "run_job",
]

#: Bump when a change makes the generator produce different data for the same parameters.
GENERATOR_VERSION = "lwplan-datagen 2"

JOB_FILE = "datagen.json"
LOCK_FILE = ".datagen.lock"

#: Dataset splits a job can make: ``auto`` (``test_fraction`` of the shards to test) or ``test``
#: (everything in the test split: an evaluation set).
SPLIT_MODES = ("auto", "test")
#: Largest map side, cells: each scenario keeps several (H, W) arrays (map, counts, mask)
#: in memory and on disk; beyond this a typo such as ``--size 100000`` would try to allocate
#: tens of GB before failing.
MAX_SIZE = 2048


@dataclass(frozen=True)
class Params:
    """Everything that determines a dataset's bytes.

    Attributes:
        count: number of scenarios (>= 1); with ``map_files`` exactly
            ``len(map_files) * tasks_per_map``.
        size: (H, W) of every map, cells (square with ``map_files``).
        families: scene families used, cycled map by map; with ``map_files`` the families of
            the files (:func:`datagen.sources.family_name`), sorted.
        runs: RRT runs per task (1..255).
        seed: global seed (>= 0).
        tasks_per_map: start/goal tasks drawn on each map.
        maps_per_shard: maps per shard file.
        test_fraction: share of shards (so of maps) in the test split, in [0, 1).
        thickness: width in cells of each rasterised RRT path.
        min_distance: smallest start-goal distance in cells; None = a third of the diagonal.
        range_cells: RRT step size in cells (paper: 2).
        max_iterations: RRT iterations allowed per run.
        min_success_fraction: a task is dropped when fewer than this share of its runs succeed.
        map_files: the user's map files (POSIX paths relative to ``--maps``, sorted, index =
            map id); empty = scene families.
        maps_sha256: content hash of those maps as loaded (:func:`load_map_folder`).
        split: one of :data:`SPLIT_MODES`.

    ``map_files``, ``maps_sha256`` and ``split`` are left out of :meth:`to_json` at their
    defaults, so a scene-family dataset records the same parameters as before they existed.
    """

    count: int
    size: tuple[int, int] = (128, 128)
    families: tuple[str, ...] = FAMILIES
    runs: int = 50
    seed: int = 0
    tasks_per_map: int = 4
    maps_per_shard: int = 8
    test_fraction: float = 0.15
    thickness: int = 3
    min_distance: float | None = None
    range_cells: float = 2.0
    max_iterations: int = 20000
    min_success_fraction: float = 0.5
    map_files: tuple[str, ...] = ()
    maps_sha256: str = ""
    split: str = "auto"

    def validate(self) -> None:
        """Raise :class:`DatagenError` with a one-line message on the first bad value."""
        if not isinstance(self.count, int) or self.count < 1:
            raise DatagenError(f"--count must be at least 1, got {self.count}")
        h, w = self.size
        if h < 1 or w < 1:
            raise DatagenError(f"--size must be positive, got {h}x{w}")
        if self.map_files:
            self._validate_maps()
        else:
            self._validate_families()
        self.validate_common()

    def _validate_maps(self) -> None:
        h, w = self.size
        if h != w:
            raise DatagenError(
                f"--size {h}x{w}: with --maps the size must be square (the network input is)"
            )
        if h < 8:
            raise DatagenError(f"--size {h} is too small for map files (needs at least 8)")
        want = tuple(sorted({family_name(f) for f in self.map_files}))
        if self.families != want:
            raise DatagenError(
                f"families {','.join(self.families)} do not match the map files' folders "
                f"{','.join(want)}"
            )
        if len(want) > MAX_FAMILIES:
            raise DatagenError(f"{len(want)} map folders; at most {MAX_FAMILIES} families")
        if self.tasks_per_map >= 1 and self.count != len(self.map_files) * self.tasks_per_map:
            raise DatagenError(
                f"count {self.count} must be {len(self.map_files)} map files x "
                f"{self.tasks_per_map} tasks per map"
            )
        if not self.maps_sha256:
            raise DatagenError("maps_sha256 is missing (use map_params or load_map_folder)")

    def _validate_families(self) -> None:
        h, w = self.size
        if self.maps_sha256:
            raise DatagenError("maps_sha256 without map_files")
        if not self.families:
            raise DatagenError("--families is empty")
        for f in self.families:
            if f not in FAMILIES:
                raise DatagenError(f"unknown family {f!r}; choose from {','.join(FAMILIES)}")
        if len(set(self.families)) != len(self.families):
            raise DatagenError(f"--families lists a family twice: {','.join(self.families)}")
        for f in self.families:
            if min(h, w) < MIN_SIZE[f]:
                raise DatagenError(
                    f"--size {h}x{w} is too small for family {f!r} (needs at least "
                    f"{MIN_SIZE[f]}x{MIN_SIZE[f]})"
                )

    def validate_common(self) -> None:
        """The checks that hold for every map source (all but count, families, map files).

        Raises:
            DatagenError: one line naming the first bad value.
        """
        h, w = self.size
        if h < 1 or w < 1:
            raise DatagenError(f"--size must be positive, got {h}x{w}")
        if h > MAX_SIZE or w > MAX_SIZE:
            raise DatagenError(f"--size {h}x{w} is too large (at most {MAX_SIZE} cells a side)")
        if self.split not in SPLIT_MODES:
            raise DatagenError(
                f"--split must be one of {', '.join(SPLIT_MODES)}, got {self.split!r}"
            )
        if not 1 <= self.runs <= 255:
            raise DatagenError(
                f"--runs must be in 1..255 (counts are stored as uint8), got {self.runs}"
            )
        if self.seed < 0:
            raise DatagenError(f"--seed must be >= 0, got {self.seed}")
        if self.tasks_per_map < 1:
            raise DatagenError(f"--tasks-per-map must be at least 1, got {self.tasks_per_map}")
        if self.maps_per_shard < 1:
            raise DatagenError(f"--maps-per-shard must be at least 1, got {self.maps_per_shard}")
        if not 0.0 <= self.test_fraction < 1.0:
            raise DatagenError(f"--test-fraction must be in [0, 1), got {self.test_fraction}")
        if self.thickness < 1:
            raise DatagenError(f"--thickness must be at least 1 cell, got {self.thickness}")
        if self.min_distance is not None and not self.min_distance >= 0:
            raise DatagenError(f"--min-distance must be >= 0, got {self.min_distance}")
        if self.min_distance is not None and self.min_distance > math.hypot(h, w) * 0.9:
            raise DatagenError(
                f"--min-distance {self.min_distance:g} is too large for a {h}x{w} map"
            )
        if not self.range_cells > 0:
            raise DatagenError(f"--range must be > 0 cells, got {self.range_cells}")
        if self.max_iterations < 1:
            raise DatagenError(f"--max-iterations must be at least 1, got {self.max_iterations}")
        if not 0.0 < self.min_success_fraction <= 1.0:
            raise DatagenError(f"--min-success must be in (0, 1], got {self.min_success_fraction}")

    @property
    def resolved_min_distance(self) -> float:
        """Start-goal distance in cells actually used."""
        if self.min_distance is None:
            return round(default_min_distance(*self.size), 3)
        return float(self.min_distance)

    @property
    def min_successes(self) -> int:
        """Successful runs a task needs to be kept."""
        return max(1, math.ceil(self.runs * self.min_success_fraction - 1e-9))

    def to_json(self) -> dict[str, Any]:
        """The parameters as a JSON-ready dict (with the resolved min_distance)."""
        d = asdict(self)
        d["size"] = [int(self.size[0]), int(self.size[1])]
        d["families"] = list(self.families)
        d["min_distance"] = self.resolved_min_distance
        if self.map_files:
            d["map_files"] = list(self.map_files)
        else:
            del d["map_files"], d["maps_sha256"]
        if self.split == "auto":
            del d["split"]
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Params:
        """Inverse of :meth:`to_json`."""
        d = dict(d)
        d["size"] = tuple(d["size"])
        d["families"] = tuple(d["families"])
        d["map_files"] = tuple(d.get("map_files", ()))
        return cls(**d)


def map_params(source: MapFiles, maps_sha256: str, **kwargs: Any) -> Params:
    """Parameters of a job on map files (``count`` and ``families`` follow from the files).

    Args:
        source: the maps (:func:`load_map_folder`).
        maps_sha256: their content hash (:func:`load_map_folder`).
        **kwargs: the other :class:`Params` fields (not ``count``, ``families``, ``map_files``).

    Returns:
        The parameters (not yet validated).
    """
    tpm = int(kwargs.get("tasks_per_map", Params.__dataclass_fields__["tasks_per_map"].default))
    return Params(
        count=max(1, len(source.files) * tpm),
        families=source.families,
        map_files=source.files,
        maps_sha256=maps_sha256,
        **kwargs,
    )


@dataclass(frozen=True)
class ShardSpec:
    """One shard of the plan.

    Attributes:
        index: position in the plan (0-based, over both splits).
        split: "train" or "test".
        split_index: shard number within its split (its file name).
        first_map: id of its first map.
        n_maps: number of maps.
        n_scenarios: number of scenarios (records).
    """

    index: int
    split: str
    split_index: int
    first_map: int
    n_maps: int
    n_scenarios: int

    @property
    def file(self) -> str:
        """Path relative to the dataset directory."""
        return fmt.shard_filename(self.split, self.split_index)


def tasks_on_map(params: Params, map_id: int) -> int:
    """Number of tasks drawn on map ``map_id`` (``tasks_per_map`` except on the last map)."""
    return min(params.tasks_per_map, params.count - map_id * params.tasks_per_map)


def family_of(params: Params, map_id: int) -> str:
    """Scene family of map ``map_id`` (a scene-family job; see :meth:`MapSource.family`)."""
    return params.families[map_id % len(params.families)]


def plan_shards(params: Params, source: MapSource | None = None) -> list[ShardSpec]:
    """Split the job into shards (see the module docstring).

    Args:
        params: validated parameters.
        source: the maps (None = :func:`datagen.sources.source_for` ``(params)``, which needs
            no maps; the plan depends only on the number of maps).

    Returns:
        Shards in plan order.
    """
    n_maps = (
        source.n_maps()
        if source is not None
        else len(params.map_files) or math.ceil(params.count / params.tasks_per_map)
    )
    n_shards = math.ceil(n_maps / params.maps_per_shard)
    if params.split == "test":
        n_test = n_shards
    else:
        n_test = round(n_shards * params.test_fraction)
        if params.test_fraction > 0 and n_shards >= 2:
            n_test = max(1, n_test)
        n_test = min(n_test, n_shards - 1)
    test = {int((i + 0.5) * n_shards / n_test) for i in range(n_test)} if n_test else set()
    out: list[ShardSpec] = []
    counters = {"train": 0, "test": 0}
    for g in range(n_shards):
        first = g * params.maps_per_shard
        n = min(params.maps_per_shard, n_maps - first)
        scen = sum(tasks_on_map(params, j) for j in range(first, first + n))
        split = "test" if g in test else "train"
        out.append(ShardSpec(g, split, counters[split], first, n, scen))
        counters[split] += 1
    return out


def shard_family_counts(
    params: Params, spec: ShardSpec, source: MapSource | None = None
) -> dict[str, int]:
    """Scenarios per family in a shard (known from the plan, without reading it).

    Args:
        params: the parameters.
        spec: the shard.
        source: the maps (None = scene families of ``params``).
    """
    source = source if source is not None else SceneFamilies(params)
    counts = dict.fromkeys(source.families, 0)
    for j in range(spec.first_map, spec.first_map + spec.n_maps):
        counts[source.family(j)] += tasks_on_map(params, j)
    return counts


# ------------------------------------------------------------------------------ making data
@dataclass
class ShardStats:
    """What it took to make one shard (not part of the data; timings vary).

    Attributes:
        seconds: wall time.
        map_attempts: maps drawn (including redrawn ones).
        tasks_dropped: tasks dropped because their runs mostly failed or no task was found.
        rrt_runs: RRT runs made.
        iterations: RRT iterations over all runs.
    """

    seconds: float = 0.0
    map_attempts: int = 0
    tasks_dropped: int = 0
    rrt_runs: int = 0
    iterations: int = 0

    def add(self, other: ShardStats) -> None:
        """Accumulate another shard's stats."""
        for k in ("seconds", "map_attempts", "tasks_dropped", "rrt_runs", "iterations"):
            setattr(self, k, getattr(self, k) + getattr(other, k))


def make_map_records(
    params: Params,
    map_id: int,
    stats: ShardStats | None = None,
    source: MapSource | None = None,
) -> np.ndarray:
    """All scenarios of one map.

    Args:
        params: the parameters.
        map_id: global map id.
        stats: optional counters to update.
        source: the maps (None = scene families of ``params``).

    Returns:
        ``(tasks_on_map,)`` records of :func:`nets.training.shards.scenario_dtype`.

    Raises:
        DatagenError: if no map of this id yields enough solvable tasks in
            ``source.max_attempts`` attempts.
    """
    from .groundtruth import ground_truth  # imports OMPL; keep it out of plain imports

    stats = stats if stats is not None else ShardStats()
    source = source if source is not None else SceneFamilies(params)
    h, w = params.size
    fam_idx = source.family_index(map_id)
    n_tasks = tasks_on_map(params, map_id)
    min_dist = params.resolved_min_distance
    for attempt in range(source.max_attempts):
        stats.map_attempts += 1
        rng = np.random.default_rng(
            np.random.SeedSequence(params.seed, spawn_key=(map_id, attempt))
        )
        free = source.draw(map_id, attempt, rng)
        sampler = TaskSampler(free, min_dist)
        recs = fmt.empty_records(n_tasks, h, w)
        k = 0
        for _ in range(3 * n_tasks + 2):
            if k == n_tasks:
                break
            task = sampler.sample(rng)
            if task is None:
                stats.tasks_dropped += 1
                break  # this map has no pair far enough apart: redraw it
            ompl_seed = int(rng.integers(1, 2**31 - 1))
            gt = ground_truth(
                free,
                task.start,
                task.goal,
                runs=params.runs,
                seed=ompl_seed,
                thickness=params.thickness,
                range_cells=params.range_cells,
                max_iterations=params.max_iterations,
                min_successes=params.min_successes,
            )
            stats.rrt_runs += gt.runs
            stats.iterations += gt.iterations
            if not gt.kept:
                stats.tasks_dropped += 1
                continue
            r = recs[k]
            r["map"] = free
            r["start"] = task.start
            r["goal"] = task.goal
            r["mask"] = gt.mask
            r["counts"] = gt.counts
            r["family"] = fam_idx
            r["map_id"] = map_id
            r["task_id"] = map_id * params.tasks_per_map + k
            r["successes"] = gt.successes
            k += 1
        if k == n_tasks:
            return recs
    if isinstance(source, SceneFamilies):
        raise DatagenError(
            f"{source.describe(map_id)}: no map with {n_tasks} solvable tasks in "
            f"{source.max_attempts} attempts; lower --min-distance or raise --max-iterations"
        )
    raise DatagenError(
        f"{source.describe(map_id)}: no {n_tasks} tasks whose RRT runs mostly succeed in "
        f"{source.max_attempts * (3 * n_tasks + 2)} tries; lower --min-distance or "
        f"--tasks-per-map, raise --max-iterations, or remove the map"
    )


def check_maps(params: Params, source: MapSource) -> None:
    """Refuse map files on which no task can be drawn, before anything is written.

    A file map is fixed, so a map without two free cells in one free component at least
    ``min_distance`` apart (after resizing) can never give a task (:meth:`TaskSampler.has_task`).
    Scene families are redrawn instead and need no check.

    Raises:
        DatagenError: naming the first such file.
    """
    if not isinstance(source, MapFiles):
        return
    d = params.resolved_min_distance
    for j in range(source.n_maps()):
        if not TaskSampler(source.draw(j, 0, np.random.default_rng(0)), d).has_task():
            h, w = params.size
            raise DatagenError(
                f"{source.describe(j)}: no solvable task: no two free cells in one free "
                f"component at least {d:g} cells apart once the map is resized to {h}x{w}; "
                f"lower --min-distance or remove the map"
            )


_SHARD_LOCK = threading.Lock()  # OMPL's seed generator is process-global: one shard at a time


def make_shard(
    params: Params, spec: ShardSpec, source: MapSource | None = None
) -> tuple[np.ndarray, ShardStats]:
    """Make the records of one shard (deterministic; see the module docstring).

    Args:
        params: the parameters.
        spec: the shard.
        source: the maps (None = scene families of ``params``).

    Returns:
        ``(records, stats)``: ``(spec.n_scenarios,)`` records and what they took.
    """
    with _SHARD_LOCK:
        t0 = time.perf_counter()
        stats = ShardStats()
        parts = [
            make_map_records(params, j, stats, source)
            for j in range(spec.first_map, spec.first_map + spec.n_maps)
        ]
        recs = np.concatenate(parts) if parts else fmt.empty_records(0, *params.size)
        stats.seconds = time.perf_counter() - t0
        assert len(recs) == spec.n_scenarios
        return recs, stats


def _shard_task(
    params_json: dict[str, Any], spec_json: dict[str, Any], payload: Any = None
) -> tuple[int, np.ndarray, dict[str, Any]]:
    """Picklable entry point for process pools and Dask workers (``payload``: the shard's
    :meth:`MapSource.payload`)."""
    params = Params.from_json(params_json)
    spec = ShardSpec(**spec_json)
    recs, stats = make_shard(params, spec, source_for(params, spec, payload))
    return spec.index, recs, asdict(stats)


def _shard_task_star(
    args: tuple[dict[str, Any], dict[str, Any], Any],
) -> tuple[int, np.ndarray, dict[str, Any]]:
    return _shard_task(*args)


def _init_worker() -> None:
    """Process-pool initializer: one thread per worker, Ctrl-C handled by the parent only."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import cv2

        cv2.setNumThreads(1)
    except Exception:  # pragma: no cover - cv2 is a dependency
        pass


# ------------------------------------------------------------------------------ directory
def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise DatagenError(f"{path}: unreadable job file ({exc})") from None


def _dataset_files(out: Path) -> list[Path]:
    files = [out / JOB_FILE, out / fmt.MANIFEST_NAME]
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
def _locked(out: Path) -> Iterator[None]:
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
        for f in existing:
            f.unlink()


def _manifest(
    params: Params, plan: list[ShardSpec], done: set[int], source: MapSource
) -> dict[str, Any]:
    order = sorted(
        (s for s in plan if s.index in done),
        key=lambda s: (fmt.SPLITS.index(s.split), s.split_index),
    )
    counts = {split: dict.fromkeys(source.families, 0) for split in fmt.SPLITS}
    for s in order:
        for fam, n in shard_family_counts(params, s, source).items():
            counts[s.split][fam] += n
    planned = {split: sum(s.n_scenarios for s in plan if s.split == split) for split in fmt.SPLITS}
    return {
        "format_version": fmt.FORMAT_VERSION,
        "generator_version": GENERATOR_VERSION,
        "seed": params.seed,
        "params": params.to_json(),
        "size": [int(params.size[0]), int(params.size[1])],
        "runs": params.runs,
        "families": list(source.families),
        "shards": [{"file": s.file, "split": s.split, "count": s.n_scenarios} for s in order],
        "counts": counts,
        "complete": len(done) == len(plan),
        "planned": {"shards": len(plan), "scenarios": params.count, **planned},
        **source.manifest_extra(),
    }


def _shard_ok(out: Path, params: Params, spec: ShardSpec) -> bool:
    path = out / spec.file
    if not path.exists():
        return False
    try:
        arr = fmt.read_shard(path, params.size)
    except fmt.ShardError as exc:
        print(f"lwplan-datagen: warning: {exc}; making it again", file=sys.stderr)
        return False
    if len(arr) != spec.n_scenarios:
        print(
            f"lwplan-datagen: warning: shard {path} holds {len(arr)} records, expected {spec.n_scenarios}; making it again",
            file=sys.stderr,
        )
        return False
    return True


# ------------------------------------------------------------------------------ running
@dataclass
class JobResult:
    """Summary of one :func:`run_job` call.

    Attributes:
        out: dataset directory.
        shards_total: shards in the plan.
        shards_skipped: shards already finished before this call.
        shards_made: shards made by this call.
        scenarios_made: scenarios made by this call.
        seconds: wall time of this call's generation.
        stats: summed :class:`ShardStats` of the shards made.
    """

    out: Path
    shards_total: int
    shards_skipped: int
    shards_made: int
    scenarios_made: int
    seconds: float
    stats: ShardStats = field(default_factory=ShardStats)

    @property
    def scenarios_per_second(self) -> float:
        """Throughput of this call."""
        return self.scenarios_made / self.seconds if self.seconds > 0 else 0.0


def _iter_shards(
    params: Params, specs: list[ShardSpec], workers: int, client: Any, source: MapSource
) -> Iterator[tuple[int, np.ndarray, dict[str, Any]]]:
    """Make ``specs`` on local workers or the Dask ``client`` (:mod:`datagen.executor`)."""
    pj = params.to_json()
    jobs = [(pj, asdict(s), source.payload(s)) for s in specs]
    workers = workers if len(specs) > 1 else 1  # one shard: in this process
    if client is None and workers > 1:
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
    for _, made in imap_unordered(
        _shard_task_star,
        jobs,
        workers=workers,
        client=client,
        initializer=_init_worker,
        key="datagen-shard",
    ):
        yield made


def connect_dask(scheduler: Any) -> tuple[Any, bool]:
    """:func:`datagen.executor.connect_dask`, failing with a :class:`DatagenError`."""
    try:
        return _connect_dask(scheduler)
    except SchedulerError as exc:
        raise DatagenError(str(exc)) from None


def run_job(
    out: str | os.PathLike[str],
    params: Params,
    *,
    workers: int = 1,
    scheduler: Any = None,
    force: bool = False,
    progress: bool = True,
    on_shard: Callable[[ShardSpec], None] | None = None,
    source: MapSource | None = None,
) -> JobResult:
    """Make (or finish) a dataset.

    Args:
        out: dataset directory.
        params: the parameters (validated here).
        workers: local worker processes (1 = in this process); ignored with ``scheduler``.
        scheduler: Dask scheduler address (or a ``distributed.Client``) to run shards on.
        force: replace a dataset made with other parameters in ``out``.
        progress: show a tqdm progress bar on stderr.
        on_shard: called after each shard is written (tests use it to interrupt a job).
        source: the maps; needed (a :class:`MapFiles` from :func:`load_map_folder`) when
            ``params.map_files`` is set, else None = the scene families.

    Returns:
        A :class:`JobResult`.

    Raises:
        DatagenError: bad parameters, a map file without a possible task, or an unusable
            output directory (nothing is written); or, later, a map on which no task's RRT
            runs mostly succeed (the finished shards are kept).
    """
    params.validate()
    if workers < 1:
        raise DatagenError(f"--workers must be at least 1, got {workers}")
    if params.map_files:
        if not isinstance(source, MapFiles) or source.files != params.map_files:
            raise DatagenError("params.map_files need source=load_map_folder(...) of those files")
        if source.grids.shape[1:] != tuple(params.size) or source.first_map != 0:
            raise DatagenError(f"the maps are not all {params.size[0]}x{params.size[1]} grids")
    else:
        source = source if source is not None else SceneFamilies(params)
    check_maps(params, source)
    outp = Path(out)
    prepare_output(outp, params, force, wipe=False)  # refuse before anything is written
    client, owned = connect_dask(scheduler) if scheduler is not None else (None, False)
    try:
        return _run_locked(outp, params, workers, client, force, progress, on_shard, source)
    finally:
        if owned:
            client.close()


def _run_locked(
    outp: Path,
    params: Params,
    workers: int,
    client: Any,
    force: bool,
    progress: bool,
    on_shard: Callable[[ShardSpec], None] | None,
    source: MapSource,
) -> JobResult:
    with _locked(outp):
        prepare_output(outp, params, force)  # again, now that no one else can write
        plan = plan_shards(params, source)
        job = {"generator_version": GENERATOR_VERSION, "params": params.to_json()}
        atomic_write_json(outp / JOB_FILE, job)
        sd = outp / "shards"
        sd.mkdir(exist_ok=True)
        for tmp in list(sd.glob(".*.tmp")) + list(outp.glob(".*.tmp")):
            with contextlib.suppress(OSError):
                tmp.unlink()
        done = {s.index for s in plan if _shard_ok(outp, params, s)}
        fmt.write_manifest(outp, _manifest(params, plan, done, source))
        pending = [s for s in plan if s.index not in done]
        result = JobResult(outp, len(plan), len(done), 0, 0, 0.0)
        if not pending:
            return result
        from tqdm import tqdm

        by_index = {s.index: s for s in plan}
        bar = tqdm(
            total=params.count,
            initial=sum(s.n_scenarios for s in plan if s.index in done),
            unit="scen",
            desc="lwplan-datagen",
            disable=not progress,
            dynamic_ncols=True,
            smoothing=0.1,
        )
        t0 = time.perf_counter()
        it = _iter_shards(params, pending, workers, client, source)
        try:
            for index, recs, stats in it:
                spec = by_index[index]
                fmt.write_shard(outp / spec.file, recs)
                done.add(index)
                fmt.write_manifest(outp, _manifest(params, plan, done, source))
                result.shards_made += 1
                result.scenarios_made += spec.n_scenarios
                result.stats.add(ShardStats(**stats))
                bar.update(spec.n_scenarios)
                if on_shard is not None:
                    on_shard(spec)
        finally:
            result.seconds = time.perf_counter() - t0
            bar.close()
            close = getattr(it, "close", None)
            if close is not None:
                close()
        return result


def dataset_status(out: str | os.PathLike[str]) -> dict[str, Any]:
    """Progress of a dataset directory: ``{"complete", "shards_done", "shards_total"}``.

    Raises:
        nets.training.shards.ShardError: when the manifest is missing or unreadable.
    """
    m = fmt.read_manifest(out)
    planned = m.get("planned", {})
    return {
        "complete": bool(m.get("complete", True)),
        "shards_done": len(m["shards"]),
        "shards_total": int(planned.get("shards", len(m["shards"]))),
    }
