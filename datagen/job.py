"""The generation job: resumable execution of the shard plan on local processes or a Dask
cluster (:func:`run_job`).

Its parts live in modules of their own: the parameters (:mod:`datagen.params`), the shard plan
(:mod:`datagen.plan`), making the records (:mod:`datagen.records`), the output directory
(:mod:`datagen.outdir`) and where the work runs (:mod:`datagen.executor`); the names below
are re-exported here, the module callers import.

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

Windows. ``shards=(first, end)`` (``--shards A:B``) makes only the missing shards with plan
indices in that range: the same files a full run makes, so one job can be split over machines
(copy the shard files together; the next run lists them all in the manifest) or its later part
made first.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nets.fileio import atomic_write_json
from nets.training.shards import write_manifest, write_shard

from .errors import DatagenError
from .executor import SchedulerError, imap_unordered
from .executor import connect_dask as _connect_dask
from .outdir import (
    JOB_FILE,
    LOCK_FILE,
    dataset_status,
    locked,
    manifest,
    prepare_output,
    recorded_digests,
    shard_ok,
)
from .params import GENERATOR_VERSION, MAX_SIZE, SPLIT_MODES, Params, map_params
from .plan import ShardSpec, family_of, plan_shards, shard_family_counts, tasks_on_map
from .records import (
    ShardStats,
    check_maps,
    init_worker,
    make_map_records,
    make_shard,
    shard_task_star,
)
from .sources import (
    FILE_MAP_ATTEMPTS,
    MAX_MAP_ATTEMPTS,
    MapFiles,
    MapSource,
    SceneFamilies,
    load_map_folder,
)

__all__ = [
    "FILE_MAP_ATTEMPTS",
    "GENERATOR_VERSION",
    "JOB_FILE",
    "LOCK_FILE",
    "MAX_MAP_ATTEMPTS",
    "MAX_SIZE",
    "SPLIT_MODES",
    "DatagenError",
    "JobResult",
    "MapFiles",
    "MapSource",
    "Params",
    "SceneFamilies",
    "ShardSpec",
    "ShardStats",
    "check_maps",
    "connect_dask",
    "dataset_status",
    "family_of",
    "load_map_folder",
    "make_map_records",
    "make_shard",
    "map_params",
    "plan_shards",
    "prepare_output",
    "run_job",
    "shard_family_counts",
    "tasks_on_map",
]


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
        shard_task_star,
        jobs,
        workers=workers,
        client=client,
        initializer=init_worker,
        key="datagen-shard",
    ):
        yield made


def _shard_window(
    params: Params, source: MapSource, shards: tuple[int | None, int | None] | None
) -> range:
    """The plan indices to make (all without ``shards``); refuses a window outside the plan."""
    n = len(plan_shards(params, source))
    if shards is None:
        return range(n)
    lo, hi = shards
    lo = 0 if lo is None else lo
    hi = n if hi is None else hi
    if not 0 <= lo < hi <= n:
        raise DatagenError(f"--shards {lo}:{hi} is outside the plan's shards 0:{n}")
    return range(lo, hi)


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
    shards: tuple[int | None, int | None] | None = None,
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
        shards: ``(first, end)`` plan indices (None = open side): make only those missing
            shards; the others are neither made nor touched (the manifest lists every shard
            that exists). None = all.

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
    wanted = _shard_window(params, source, shards)
    outp = Path(out)
    prepare_output(outp, params, force, wipe=False)  # refuse before anything is written
    client, owned = connect_dask(scheduler) if scheduler is not None else (None, False)
    try:
        return _run_locked(outp, params, workers, client, force, progress, on_shard, source, wanted)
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
    wanted: range,
) -> JobResult:
    with locked(outp):
        prepare_output(outp, params, force)  # again, now that no one else can write
        plan = plan_shards(params, source)
        job = {"generator_version": GENERATOR_VERSION, "params": params.to_json()}
        atomic_write_json(outp / JOB_FILE, job)
        sd = outp / "shards"
        sd.mkdir(exist_ok=True)
        for tmp in list(sd.glob(".*.tmp")) + list(outp.glob(".*.tmp")):
            with contextlib.suppress(OSError):
                tmp.unlink()
        recorded = recorded_digests(outp)
        nfam = len(source.families)
        digests = {
            s.index: d
            for s in plan
            if (d := shard_ok(outp, params, s, recorded.get(s.file), nfam)) is not None
        }
        done = set(digests)
        write_manifest(outp, manifest(params, plan, done, source, digests))
        pending = [s for s in plan if s.index not in done and s.index in wanted]
        result = JobResult(outp, len(plan), len(done), 0, 0, 0.0)
        if not pending:
            return result
        from tqdm import tqdm

        by_index = {s.index: s for s in plan}
        bar = tqdm(
            total=sum(s.n_scenarios for s in plan if s.index in wanted),
            initial=sum(s.n_scenarios for s in plan if s.index in done and s.index in wanted),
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
                digests[index] = write_shard(outp / spec.file, recs)
                done.add(index)
                write_manifest(outp, manifest(params, plan, done, source, digests))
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
