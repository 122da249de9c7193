"""Guided against unguided iteration rates of the same planner, set up as a user would.

``python -m benchmarks.iteration_rate [--seeds 3] [--time 1.0] [--out benchmarks/results/iteration_rate.json]``

For two real-suite tasks (the 256-cell street map and the MP gaps-and-forest map), each planner
is built straight from OMPL's constructor (``og.RRTstar(si)``: k-nearest rewiring, OMPL's
default; ``og.InformedRRTstar(si)``) or by :func:`lwplan_ompl.make_planner` (r-disc RRT*, as the
benchmark builds it), set on the setup and guided with one call, ``use_guidance(ss, guidance,
bias_factor=b)``, with a map made for the task beforehand (the route band,
:meth:`GuidanceMap.route`), so the figure is the sampler's and the planner's cost per
iteration, not the map's. Modes: unguided, bias 0 (the guided sampler drawing uniformly) and
bias 0.9. Per configuration: the median over seeds of iterations per second in a run of
``--time`` seconds, and the ratio to the unguided median; the modes alternate seed by seed. The
targets: within 5 % of unguided at bias 0 and within 10 % at bias 0.9.

Beside it, the same runs' tree states added per second (the planner's vertices at the end of
the run, over its time) and their share of the iterations. An iteration whose new state cannot
be joined to the tree (the motion to it collides) is cheap: it ends before the neighbourhood
search and rewiring. Uniform samples on a map hit obstacles often, guided ones rarely, so at
bias 0.9 more iterations do the full work; states added per second is the cost per unit of
the planner's real work, which the guided and unguided runs can be compared on.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from benchmarks.aggregate import json_safe
from benchmarks.probe_io import cpu_model, write_result
from benchmarks.tasks import load_tasks_file
from lwplan_ompl import (
    GuidanceMap,
    make_planner,
    make_setup,
    ob,
    og,
    seed_everything,
    use_guidance,
)

SUITE = Path(__file__).resolve().parent / "suites" / "real" / "tasks.json"
TASKS = ("paris-256-0", "mp-gaps-forest-0")
PLANNERS = {
    "og.RRTstar (k-nearest)": lambda si: og.RRTstar(si),
    "RRTstar (r-disc, make_planner)": lambda si: make_planner("RRTstar", si),
    "og.InformedRRTstar": lambda si: og.InformedRRTstar(si),
}
MODES = ("unguided", 0.0, 0.9)


def one_run(task, guidance, planner: str, mode, seed: int, limit: float) -> tuple[float, float]:
    """Iterations and tree states added per second of one run."""
    seed_everything(seed)
    ss = make_setup(task.grid, task.start, task.goal)
    p = PLANNERS[planner](ss.getSpaceInformation())
    ss.setPlanner(p)
    if mode != "unguided":
        use_guidance(ss, guidance, bias_factor=mode, seed=seed)
    ss.setup()
    t0 = time.perf_counter()
    ss.solve(limit)
    elapsed = time.perf_counter() - t0
    data = ob.PlannerData(ss.getSpaceInformation())
    p.getPlannerData(data)
    return p.numIterations() / elapsed, data.numVertices() / elapsed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.iteration_rate", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--time", type=float, default=1.0, help="seconds per run")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/iteration_rate.json"))
    args = ap.parse_args(argv)
    if args.seeds < 1 or not args.time > 0:
        ap.error("--seeds must be >= 1 and --time > 0")
    tasks = [t for t in load_tasks_file(SUITE, oracle=False) if t.name in TASKS]
    result: dict = {
        "settings": {"seeds": args.seeds, "time_s": args.time, "cpu": cpu_model()},
        "tasks": {},
    }
    for task in tasks:
        guidance = GuidanceMap.route(task.grid, task.start, task.goal)
        rates: dict = {p: {str(m): [] for m in MODES} for p in PLANNERS}
        states: dict = {p: {str(m): [] for m in MODES} for p in PLANNERS}
        for seed in range(args.seeds):
            order = MODES if seed % 2 == 0 else MODES[::-1]
            for planner in PLANNERS:
                for mode in order:
                    rate, added = one_run(task, guidance, planner, mode, seed, args.time)
                    rates[planner][str(mode)].append(rate)
                    states[planner][str(mode)].append(added)
        summary = {}
        for planner, by_mode in rates.items():
            base = statistics.median(by_mode["unguided"])
            base_states = statistics.median(states[planner]["unguided"])
            summary[planner] = {}
            for m, v in by_mode.items():
                added = states[planner][m]
                summary[planner][m] = {
                    "iterations_per_s": statistics.median(v),
                    "vs_unguided": statistics.median(v) / base,
                    "states_per_s": statistics.median(added),
                    "states_vs_unguided": statistics.median(added) / base_states,
                    "states_per_iteration": statistics.median(
                        a / r for a, r in zip(added, v, strict=True)
                    ),
                }
            row = summary[planner]
            print(
                f"{task.name} {planner}: unguided {base:.0f} it/s; iterations / states per s "
                f"vs unguided: bias 0 {row['0.0']['vs_unguided']:.2f}x / "
                f"{row['0.0']['states_vs_unguided']:.2f}x, bias 0.9 "
                f"{row['0.9']['vs_unguided']:.2f}x / {row['0.9']['states_vs_unguided']:.2f}x",
                flush=True,
            )
        result["tasks"][task.name] = {"runs": rates, "states": states, "summary": summary}
    result["targets"] = {"bias 0": "within 5 % (>= 0.95x)", "bias 0.9": "within 10 % (>= 0.90x)"}
    write_result(args.out, json_safe(result))
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
