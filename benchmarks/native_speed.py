"""Compiled vs Python validity checks, side by side: Informed RRT* on the real suite.

``python -m benchmarks.native_speed [--seeds 5] [--time 1.0] [--out benchmarks/results/native_speed.json]``

For every task of the real suite (``benchmarks/suites/real/tasks.json``) and every seed, an
unguided Informed RRT* at OMPL's default range (:func:`lwplan_ompl.make_planner` with
``range_cells=None``, OMPL's direct informed sampler) runs once with the Python checks
(``make_setup(..., native=False)``) and once with the compiled ones (``native=True``), the
order alternating from seed to seed, everything else equal (the same C++-made path-length
objective, the same seed). Per run: iterations per second and the time until the best path is
within ``--tolerance`` (1.05) times the task's near-optimal length (never: infinite). Per task:
medians over seeds and the ratios compiled / Python; over tasks: the median of the per-task
ratios and the worst task. The targets: iterations per second >= 2x, time to 1.05x <= 0.5x
(per-task medians).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

from benchmarks.aggregate import json_safe
from benchmarks.probe_io import cpu_model, write_result
from benchmarks.recorder import detach_solution_callback
from benchmarks.tasks import load_tasks_file
from lwplan_ompl import make_planner, make_setup, native, ob, seed_everything

SUITE = Path(__file__).resolve().parent / "suites" / "real" / "tasks.json"
PATHS = ("python", "compiled")


def one_run(task, path: str, seed: int, limit: float, tolerance: float) -> dict:
    """One Informed RRT* run; ``path`` picks the checks."""
    seed_everything(seed)
    ss = make_setup(task.grid, task.start, task.goal, native=path == "compiled")
    si = ss.getSpaceInformation()
    planner = make_planner("InformedRRTstar", si, range_cells=None)
    ss.setPlanner(planner)
    ss.setup()
    target = tolerance * task.optimal_length
    near: list[float] = []

    def on_solution(_planner, _states, cost) -> None:
        if not near and cost.value() <= target:
            near.append(time.perf_counter() - t0)

    ss.getProblemDefinition().setIntermediateSolutionCallback(
        ob.ReportIntermediateSolutionFn(on_solution)
    )
    t0 = time.perf_counter()
    ss.solve(limit)
    elapsed = time.perf_counter() - t0
    detach_solution_callback(ss.getProblemDefinition())
    return {
        "path": path,
        "seed": seed,
        "iterations_per_s": planner.numIterations() / elapsed,
        "near_time_s": near[0] if near else math.inf,
    }


def per_task(rows: list[dict]) -> dict:
    """Medians per path and the compiled / Python ratios of one task's runs."""
    out: dict = {}
    for p in PATHS:
        mine = [r for r in rows if r["path"] == p]
        out[p] = {
            "iterations_per_s": statistics.median(r["iterations_per_s"] for r in mine),
            "near_time_s": statistics.median(r["near_time_s"] for r in mine),
            "never": sum(not math.isfinite(r["near_time_s"]) for r in mine),
        }
    a, b = out["python"], out["compiled"]
    out["iterations_ratio"] = b["iterations_per_s"] / a["iterations_per_s"]
    if math.isfinite(b["near_time_s"]) and math.isfinite(a["near_time_s"]):
        out["near_time_ratio"] = b["near_time_s"] / a["near_time_s"]
    else:  # one path never got there: 0 when only the compiled one did, inf the other way
        out["near_time_ratio"] = 0.0 if math.isfinite(b["near_time_s"]) else math.inf
        if not math.isfinite(b["near_time_s"]) and not math.isfinite(a["near_time_s"]):
            out["near_time_ratio"] = math.nan
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.native_speed", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--time", type=float, default=1.0, help="seconds per run (x task factor)")
    ap.add_argument("--tolerance", type=float, default=1.05)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/native_speed.json"))
    args = ap.parse_args(argv)
    if args.seeds < 1 or not args.time > 0 or not args.tolerance >= 1.0:
        ap.error("--seeds must be >= 1, --time > 0 and --tolerance >= 1")
    st = native.status()
    if not st.available:
        ap.exit(2, f"native_speed: {st.reason}\n")
    tasks = load_tasks_file(SUITE, oracle=False)
    result: dict = {
        "settings": {
            "planner": "InformedRRTstar (OMPL's default range, direct informed sampler)",
            "seeds": args.seeds,
            "time_s": args.time,
            "tolerance": args.tolerance,
            "cpu": cpu_model(),
        },
        "tasks": {},
    }
    for task in tasks:
        rows = []
        for seed in range(args.seeds):
            order = PATHS if seed % 2 == 0 else PATHS[::-1]
            for p in order:
                rows.append(one_run(task, p, seed, args.time * task.time_factor, args.tolerance))
        summary = per_task(rows)
        result["tasks"][task.name] = {"runs": rows, "summary": summary}
        print(
            f"{task.name}: {summary['python']['iterations_per_s']:.0f} -> "
            f"{summary['compiled']['iterations_per_s']:.0f} it/s "
            f"({summary['iterations_ratio']:.2f}x), time to {args.tolerance}x "
            f"{summary['python']['near_time_s']:.3f} -> {summary['compiled']['near_time_s']:.3f} s",
            flush=True,
        )
    sums = [t["summary"] for t in result["tasks"].values()]
    it_ratios = [s["iterations_ratio"] for s in sums]
    near = [s["near_time_ratio"] for s in sums if not math.isnan(s["near_time_ratio"])]
    result["overall"] = {
        "iterations_ratio_median": statistics.median(it_ratios),
        "iterations_ratio_worst": min(it_ratios),
        "near_time_ratio_median": statistics.median(near) if near else math.nan,
        "near_time_ratio_worst": max(near) if near else math.nan,
        "tasks_both_never": len(sums) - len(near),
        "targets": {"iterations_ratio_median": ">= 2", "near_time_ratio_median": "<= 0.5"},
    }
    write_result(args.out, json_safe(result))
    o = result["overall"]
    print(
        f"median over tasks: {o['iterations_ratio_median']:.2f}x iterations per second, "
        f"{o['near_time_ratio_median']:.2f}x time to {args.tolerance}x (worst "
        f"{o['near_time_ratio_worst']:.2f}x); written to {args.out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
