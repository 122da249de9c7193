"""``lwplan-bench --scheduler``: a Dask cluster gives the runs local workers give."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from benchmarks import cli
from benchmarks.logdb import read_runs
from datagen.executor import run_fresh
from tests.conftest import quick_suite_subset, tiny_bench_argv

#: One task at two range settings: two experiments, one for each of the two workers.
TASKS = ("maze-0",)
#: Per-run columns fixed by the seeds once a run has found its first solution: RRT stops at
#: it, and RRT* finds it well before its time limit on an idle machine (its later improvements
#: depend on timing; PRM, which grows its roadmap in a thread of its own, is not reproducible
#: even locally).
SEEDED = ("first_solution_samples", "first_solution_length")


def _bench(maps: Path, out: Path, *extra: str) -> int:
    argv = tiny_bench_argv(maps, out, "--planners", "RRT", "RRTstar", "--range", "default", "paper")
    return cli.main([*argv, *extra])


def _runs(out: Path) -> dict[tuple, dict]:
    """Each run by (experiment, planner, run number)."""
    index: dict[tuple, int] = {}
    table = {}
    for r in read_runs(out / "benchmark.db"):
        k = (r["experiment"], r["planner"])
        index[k] = index.get(k, -1) + 1
        table[(*k, index[k])] = r
    return table


def _same_seeded_runs(local: dict[tuple, dict], dask: dict[tuple, dict]) -> set[str]:
    """Check that each pair of runs with the same seeds agrees; returns the planners with at
    least one pair that both found a solution (the pairs compared in full).

    A run whose time limit came before its first solution (a busy machine) is the same run cut
    short: it drew no more samples than its twin needed for that solution."""
    assert sorted(dask) == sorted(local)
    compared = set()
    for key, a in local.items():
        b = dask[key]
        if a["success"] and b["success"]:
            assert a["first_solution_length"] > 0, key
            assert [a[c] for c in SEEDED] == [b[c] for c in SEEDED], key
            compared.add(key[1])
        elif a["success"] or b["success"]:
            done, cut = (a, b) if a["success"] else (b, a)
            if cut["samples_drawn"] is not None:
                assert cut["samples_drawn"] <= done["first_solution_samples"], key
    return compared


@pytest.mark.slow
def test_a_local_dask_cluster_gives_the_local_workers_runs(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    maps = quick_suite_subset(tmp_path / "maps", TASKS)
    assert _bench(maps, tmp_path / "local", "--workers", "2") == 0
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        assert _bench(maps, tmp_path / "dask", "--scheduler", cluster.scheduler_address) == 0
    local, dask = _runs(tmp_path / "local"), _runs(tmp_path / "dask")
    # 1 task x 2 range settings x (RRT, RRT* and their Oracle- rows) x 2 runs;
    # 2 experiments on 2 Dask workers, each in a fresh process
    assert len(local) == len(TASKS) * 2 * 4 * 2
    planners = {k[1] for k in local}
    assert len(planners) == 4
    # the same first solutions, run by run (every planner compared on solved runs)
    assert _same_seeded_runs(local, dask) == planners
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
