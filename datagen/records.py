"""Making the data: the scenarios of one map (:func:`make_map_records`), of one shard
(:func:`make_shard`) and the picklable entry point that worker processes and Dask run."""

from __future__ import annotations

import threading
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from nets.training.shards import empty_records

from .errors import DatagenError
from .params import Params
from .plan import ShardSpec, tasks_on_map
from .sources import MapFiles, MapSource, SceneFamilies, source_for
from .tasks import TaskSampler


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
        recs = empty_records(n_tasks, h, w)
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
        recs = np.concatenate(parts) if parts else empty_records(0, *params.size)
        stats.seconds = time.perf_counter() - t0
        assert len(recs) == spec.n_scenarios
        return recs, stats


def shard_task(
    params_json: dict[str, Any], spec_json: dict[str, Any], payload: Any = None
) -> tuple[int, np.ndarray, dict[str, Any]]:
    """Picklable entry point for process pools and Dask workers (``payload``: the shard's
    :meth:`MapSource.payload`)."""
    params = Params.from_json(params_json)
    spec = ShardSpec(**spec_json)
    recs, stats = make_shard(params, spec, source_for(params, spec, payload))
    return spec.index, recs, asdict(stats)


def shard_task_star(
    args: tuple[dict[str, Any], dict[str, Any], Any],
) -> tuple[int, np.ndarray, dict[str, Any]]:
    """:func:`shard_task` on one ``(params_json, spec_json, payload)`` tuple."""
    return shard_task(*args)


def init_worker() -> None:
    """Process-pool initializer: one thread per worker, Ctrl-C handled by the parent only."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import cv2

        cv2.setNumThreads(1)
    except Exception:  # pragma: no cover - cv2 is a dependency
        pass
