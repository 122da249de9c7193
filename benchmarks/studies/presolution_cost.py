"""What a guided RRT*-family run pays before its first solution, run by run.

``python -m benchmarks.studies.presolution_cost [--seeds 10] [--time 4] [--out benchmarks/results/presolution_cost.json]``

Written for the real suite's 2048 x 2048 street task (``benchmarks/results/real-x8/tasks.json``;
the default), where guided Informed RRT* failed some runs. Each run is its own process (OMPL's
seed can be set only once per process), with the shipped network's repaired map made before
planning (so that a seed fixes the whole run up to the time limit), OMPL's default range, bias
0.9, and ``--time`` seconds. Configurations:

* ``Guided-RRTstar`` and ``Guided-InformedRRTstar``: as the benchmark builds them
  (:func:`lwplan_ompl.make_planner`, ``use_guidance(..., planner=p)``, and ``informed=p`` for
  Informed RRT*);
* ``Guided-InformedRRTstar-rejection-only``: guided Informed RRT* without our informed set
  (``informed=None``): OMPL's rejection sampler alone in front of the guided sampler, which then
  draws exactly what it draws for RRT* (the informed set's sampler reads the best cost in
  shorter batches, so its draws differ);
* ``Uniform-RRTstar``: RRT* drawing uniformly through the same sampler (bias 0), as the
  benchmark's unguided RRT* does;
* ``Guided-RRTstar+density``: guided, with the rewiring radius sized for the guided samples'
  density (``density_radius=True``; ``use_guidance``'s default, while the
  other guided rows here pass ``density_radius=False`` and keep OMPL's radius).

Per run: whether it solved, the iteration and time of its first solution and that solution's
length, the time until the best path was within 1.05 x the near-optimal length, iterations per
second, motion checks per iteration (the segment motion validator's
count). Per configuration: successes, and medians over runs (a run with no solution counts as
never: its first-solution figures are infinite). ``same_first_solution`` lists, for the pairs
in :data:`SAME_BEFORE_FIRST` and per seed, whether both found their first solution at the same
iteration: before a first solution Informed RRT* is RRT* (pruning and the informed set start
with a solution), and RRT*'s rewiring radius changes the tree's edges but not which samples
join it (a sample joins when the motion from its nearest tree state is free), so from the same
samples they reach the goal at the same iteration.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from benchmarks.aggregate import json_safe
from benchmarks.probe_io import cpu_model, git_commit, probe_parser, write_result
from benchmarks.recorder import detach_solution_callback
from benchmarks.tasks import load_tasks_file
from lwplan_ompl import (
    GuidanceMap,
    LwplanError,
    make_planner,
    make_setup,
    ob,
    seed_everything,
    segment_validator,
    use_guidance,
)

ROOT = Path(__file__).resolve().parents[2]
TASKS = ROOT / "benchmarks" / "results" / "real-x8" / "tasks.json"
MAPS = ROOT / "benchmarks" / "suites" / "real"
CONFIGS = (
    "Guided-RRTstar",
    "Guided-InformedRRTstar",
    "Guided-InformedRRTstar-rejection-only",
    "Uniform-RRTstar",
    "Guided-RRTstar+density",
)
#: pairs that grow the same tree before their first solution, from the same samples
SAME_BEFORE_FIRST = (
    ("Guided-RRTstar", "Guided-InformedRRTstar-rejection-only"),
    ("Guided-RRTstar", "Guided-RRTstar+density"),
)
BIAS = 0.9
#: "near-optimal": within this factor of the task's near-optimal length (the benchmark's 1.05)
NEAR = 1.05


def _task(tasks: Path, maps: Path):
    return load_tasks_file(tasks, base=maps, oracle=False)[0]


def one_run(task, raw: np.ndarray, config: str, seed: int, limit: float) -> dict:
    """One run of ``config`` (see the module docstring); ``raw`` is the network's map."""
    canon = "InformedRRTstar" if "Informed" in config else "RRTstar"
    seed_everything(seed)
    ss = make_setup(task.grid, task.start, task.goal, check=False)
    si = ss.getSpaceInformation()
    p = make_planner(canon, si, guided=True, range_cells=None)
    if config.startswith("Uniform"):
        stats = use_guidance(ss, GuidanceMap.uniform(task.grid), 0.0, seed=seed)
    else:
        gm = GuidanceMap.from_array(raw, task.grid, task.start, task.goal)  # repaired
        stats = use_guidance(
            ss,
            gm,
            BIAS,
            seed=seed,
            repair=False,
            informed=p if config == "Guided-InformedRRTstar" else None,
            planner=p,
            density_radius=config.endswith("+density"),
        )
    mv = segment_validator(si)
    ss.setPlanner(p)
    first: list = []
    near: list = []
    near_length = NEAR * task.optimal_length

    def on_solution(planner, states, cost) -> None:
        if not first:
            first.extend([int(p.numIterations()), time.perf_counter() - t0, float(cost.value())])
        if not near and cost.value() <= near_length:
            near.append(time.perf_counter() - t0)

    ss.getProblemDefinition().setIntermediateSolutionCallback(
        ob.ReportIntermediateSolutionFn(on_solution)
    )
    t0 = time.perf_counter()
    ss.solve(limit)
    elapsed = time.perf_counter() - t0
    detach_solution_callback(ss.getProblemDefinition())  # on_solution holds the planner
    it = int(p.numIterations())
    solved = bool(ss.haveExactSolutionPath())
    return {
        "config": config,
        "seed": seed,
        "solved": solved,
        "first_iteration": first[0] if first else math.inf,
        "first_time_s": first[1] if first else math.inf,
        "first_length": first[2] if first else math.inf,
        "near_time_s": near[0] if near else math.inf,
        "iterations": it,
        "iterations_per_s": it / elapsed,
        "checks_per_iteration": (mv.checked / it) if (mv is not None and it) else math.nan,
        "samples": int(stats.samples),
        "guided_samples": int(stats.guided_samples),
    }


def _median(values: list[float]) -> float:
    return float(statistics.median(values)) if values else math.nan


def summarise(runs: list[dict]) -> dict:
    """Per configuration: successes and medians over runs (unsolved runs count as never)."""
    out = {}
    for config in CONFIGS:
        rs = [r for r in runs if r["config"] == config]
        if not rs:
            continue
        out[config] = {
            "runs": len(rs),
            "solved": sum(r["solved"] for r in rs),
            **{
                f"median_{k}": _median([r[k] for r in rs])
                for k in (
                    "first_iteration",
                    "first_time_s",
                    "near_time_s",
                    "iterations_per_s",
                    "checks_per_iteration",
                )
            },
        }
    return out


def same_first_solution(runs: list[dict]) -> dict[str, dict[int, bool | None]]:
    """For each pair of :data:`SAME_BEFORE_FIRST`, per seed: did both find their first solution
    at the same iteration (None: one of them found none)."""
    by = {(r["config"], r["seed"]): r for r in runs}
    out: dict[str, dict[int, bool | None]] = {}
    for a_name, b_name in SAME_BEFORE_FIRST:
        pair: dict[int, bool | None] = {}
        for seed in sorted({r["seed"] for r in runs}):
            a, b = by.get((a_name, seed)), by.get((b_name, seed))
            if a is None or b is None:
                continue
            both = a["solved"] and b["solved"]
            pair[seed] = a["first_iteration"] == b["first_iteration"] if both else None
        out[f"{a_name} / {b_name}"] = pair
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    ap = probe_parser(
        "python -m benchmarks.studies.presolution_cost",
        __doc__,
        "benchmarks/results/presolution_cost.json",
    )
    ap.add_argument("--tasks", type=Path, default=TASKS, help="tasks file; its first task runs")
    ap.add_argument("--maps", type=Path, default=MAPS, help="folder the tasks file's maps are in")
    ap.add_argument("--seeds", type=int, default=10, help="runs per configuration (default 10)")
    ap.add_argument("--time", type=float, default=4.0, help="time limit per run, s (default 4)")
    ap.add_argument(
        "--one",
        nargs=3,
        metavar=("CONFIG", "SEED", "MAP_NPY"),
        help="internal: one run of CONFIG for SEED with the network's map in MAP_NPY, as JSON",
    )
    args = ap.parse_args(argv)
    if args.seeds < 1 or not args.time > 0 or not args.tasks.is_file():
        print(
            "presolution_cost: error: needs an existing --tasks file, --seeds >= 1, --time > 0",
            file=sys.stderr,
        )
        return 2
    warnings.simplefilter("ignore", RuntimeWarning)
    try:
        task = _task(args.tasks, args.maps)
    except LwplanError as exc:
        print(f"presolution_cost: error: {exc}", file=sys.stderr)
        return 2
    if args.one:  # a child process: one run, one JSON line
        config, seed, npy = args.one
        # plain json: inf and NaN travel as Infinity / NaN, which json.loads reads back
        print(json.dumps(one_run(task, np.load(npy), config, int(seed), args.time)))
        return 0
    gm = GuidanceMap.from_model(task.grid, task.start, task.goal, repair=False)
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        npy = Path(tmp) / "map.npy"
        np.save(npy, gm.prob)
        for seed in range(args.seeds):
            for config in CONFIGS:  # interleaved, so that load hits every configuration alike
                cmd = [sys.executable, "-m", "benchmarks.studies.presolution_cost", "--one", config]
                cmd += [str(seed), str(npy), "--tasks", str(args.tasks), "--maps", str(args.maps)]
                cmd += ["--time", str(args.time)]
                done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True)
                run = json.loads(done.stdout.strip().splitlines()[-1])
                runs.append(run)
                print(config, seed, run["solved"], run["first_iteration"], flush=True)
    result = {
        "command": "python -m benchmarks.studies.presolution_cost "
        + " ".join(argv or sys.argv[1:]),
        "commit": git_commit(ROOT),
        "machine": cpu_model(),
        "task": task.name,
        "map_cells": list(task.grid.shape),
        "time_limit_s": args.time,
        "bias": BIAS,
        "summary": summarise(runs),
        "same_first_solution": same_first_solution(runs),
        "runs": runs,
    }
    print(json.dumps(json_safe(result["summary"]), indent=1))
    write_result(args.out, json_safe(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
