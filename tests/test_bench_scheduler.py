"""``lwplan-bench --scheduler``: a Dask cluster gives the runs local workers give (issue 12)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from benchmarks import cli
from benchmarks.logdb import read_runs
from datagen.executor import run_fresh
from tests.conftest import quick_suite_subset, tiny_bench_argv

TASKS = ("maze-0", "corridor-0")
#: Per-run columns fixed by the seeds: RRT stops at its first solution, and the RRT* first
#: solution comes well before its time limit (its later improvements depend on timing; PRM,
#: which grows its roadmap in a thread of its own, is not reproducible even locally).
SEEDED = ("solved", "first_solution_samples", "first_solution_length")


def _bench(maps: Path, out: Path, *extra: str) -> int:
    argv = tiny_bench_argv(maps, out, "--planners", "RRT", "RRTstar", "--range", "default", "paper")
    return cli.main([*argv, *extra])


def _seeded(out: Path) -> dict[tuple, tuple]:
    runs = read_runs(out / "benchmark.db")
    index: dict[tuple, int] = {}
    table = {}
    for r in runs:
        k = (r["experiment"], r["planner"])
        index[k] = index.get(k, -1) + 1
        table[(*k, index[k])] = tuple(r[c] for c in SEEDED)
    return table


def test_a_local_dask_cluster_gives_the_local_workers_runs(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    maps = quick_suite_subset(tmp_path / "maps", TASKS)
    assert _bench(maps, tmp_path / "local", "--workers", "2") == 0
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        assert _bench(maps, tmp_path / "dask", "--scheduler", cluster.scheduler_address) == 0
    local, dask = _seeded(tmp_path / "local"), _seeded(tmp_path / "dask")
    # 2 tasks x 2 range settings x (RRT, RRT* and their Oracle- rows) x 2 runs, all solved;
    # 4 experiments on 2 Dask workers: each worker runs two, each in a fresh process
    assert len(local) == 2 * 2 * 4 * 2
    assert all(v[0] == 1 and v[2] > 0 for v in local.values())
    assert dask == local
    logs = sorted(p.name for p in (tmp_path / "dask" / "logs").iterdir())
    assert logs == sorted(f"{t}@{r}.log" for t in TASKS for r in ("default", "paper"))
    # the worker's recordings came back too, and the pictures were drawn from them
    assert sorted(p.name for p in (tmp_path / "dask" / "recordings").iterdir()) == sorted(
        p.name for p in (tmp_path / "local" / "recordings").iterdir()
    )
    assert (tmp_path / "dask" / "plots" / f"sampling_{TASKS[0]}.png").is_file()


def test_a_fresh_process_returns_the_result_the_error_or_why_it_died() -> None:
    assert run_fresh(math.sqrt, 6.25) == 2.5
    with pytest.raises(ValueError, match="math domain error"):
        run_fresh(math.sqrt, -1.0)
    with pytest.raises(RuntimeError, match="exited with code 3 without a result"):
        run_fresh(os._exit, 3)
