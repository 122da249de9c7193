"""The route as more than a band: its waypoints as the first guided samples.

``GuidanceMap.route`` puts every guided draw uniformly on the band along the taut shortest
route. This script measures one more use of the same route: the route's corners, with points
in between at most half the planner's range apart, served as the first guided draws (in order,
start to goal), then the band as before. A tree that grows towards those points in order has a
first solution after a few dozen iterations, and an informed planner's ellipse shrinks from
then on.

Compared per task (Informed RRT* at OMPL's default range, guided through the project's sampler
at bias 0.9, ``use_guidance(..., informed=p, planner=p)``), beside unguided Informed RRT* (OMPL's
direct informed sampler):

* ``band``: ``GuidanceMap.route`` as shipped;
* ``waypoints``: the same map, its waypoints served first.

Figures per run: seconds to the first solution and to within ``--tolerance`` (1.05) of the
task's near-optimal length, both incl. the route's set-up time for the guided rows (the median
of three warm ``GuidanceMap.route`` calls, the same for both guided rows), never = inf. Per
task the median over runs; then the per-task ratio of medians against the unguided planner
and of waypoints against band (``benchmarks.aggregate`` rules: never counts as never), median
over tasks and the worst task.

Run: ``python -m benchmarks.studies.route_waypoints [--suite quick|real] [--runs 5] [--time 0.5]``;
result in ``benchmarks/results/route_waypoints.json`` (``--out``; atomic write).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import aggregate as A
from lwplan_ompl import GuidanceMap, LwplanError
from nets.fileio import atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
RESULT = ROOT / "benchmarks" / "results" / "route_waypoints.json"
#: the default result file of ``--suite real``
RESULT_REAL = RESULT.with_name("route_waypoints_real.json")
VARIANTS = ("unguided", "band", "waypoints")
BIAS = 0.9


class EarlyWaypoints(GuidanceMap):
    """A route map whose first guided draws are given points (world (x, y), metres), in
    order; the band's draws follow. One object per run (it counts what it served)."""

    def __init__(self, base: GuidanceMap, points: np.ndarray) -> None:
        self.__dict__.update(base.__dict__)
        self._early = np.asarray(points, dtype=float).reshape(-1, 2)
        self._served = 0

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        k = min(n, len(self._early) - self._served)
        head = self._early[self._served : self._served + k]
        self._served += k
        if n == k:
            return head.copy()
        return np.concatenate([head, super().sample(n - k, rng)])


def waypoints(grid, start, goal, spacing: float) -> np.ndarray:
    """The taut route's corners (world metres, start to goal, start itself left out) with
    points in between at most ``spacing`` metres apart."""
    from lwplan_ompl.repair import route_band

    rep = route_band(grid, start, goal)
    cells = rep.corners if len(rep.corners) else rep.route
    xs, ys = grid.cell_to_world(cells[:, 0], cells[:, 1])
    pts = np.column_stack([xs, ys])
    pts[0], pts[-1] = start, goal
    out = []
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        k = max(1, math.ceil(float(np.hypot(*(b - a))) / spacing))
        out.extend(a + (b - a) * (i / k) for i in range(1, k + 1))
    return np.array(out)


def one_run(task, variant: str, seed: int, time_limit: float, tolerance: float, route):
    """(first-solution seconds, near-optimal seconds) of one run; inf = never."""
    from lwplan_ompl import (
        make_planner,
        make_setup,
        ob,
        seed_everything,
        set_objective,
        use_guidance,
    )

    seed_everything(seed)
    ss = make_setup(task.grid, task.start, task.goal, check=False)
    si = ss.getSpaceInformation()
    guided = variant != "unguided"
    set_objective(ss, "InformedRRTstar", guided)
    p = make_planner(
        "InformedRRTstar", si, guided=guided, range_cells=None, resolution=task.grid.resolution
    )
    ss.setPlanner(p)
    ss.setup()  # OMPL's self-configured range, which the waypoints' spacing follows
    added = 0.0
    if guided:
        gm, added = route
        if variant == "waypoints":
            gm = EarlyWaypoints(gm, waypoints(task.grid, task.start, task.goal, p.getRange() / 2))
        use_guidance(ss, gm, BIAS, seed=seed, repair=False, informed=p, planner=p)
    target = tolerance * task.optimal_length
    hits: dict[str, float] = {}
    t0 = time.perf_counter()

    def on_solution(planner, states, cost) -> None:
        t = time.perf_counter() - t0
        hits.setdefault("first", t)
        if float(cost.value()) <= target:
            hits.setdefault("near", t)

    pdef = ss.getProblemDefinition()
    pdef.setIntermediateSolutionCallback(ob.ReportIntermediateSolutionFn(on_solution))
    pdef.getOptimizationObjective().setCostThreshold(ob.Cost(0.0))
    t0 = time.perf_counter()
    ss.solve(float(time_limit))
    pdef.setIntermediateSolutionCallback(ob.ReportIntermediateSolutionFn(lambda *a: None))
    p.clear()
    ss.clear()
    return (
        hits.get("first", math.inf) + added,
        hits.get("near", math.inf) + added,
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.route_waypoints", description=__doc__
    )
    p.add_argument("--runs", type=int, default=5, help="seeds per task and variant, >= 1")
    p.add_argument("--time", type=float, default=0.5, help="seconds per run, > 0")
    p.add_argument("--tolerance", type=float, default=1.05, help="near optimal factor, >= 1")
    p.add_argument(
        "--suite",
        choices=("quick", "real"),
        default="quick",
        help="quick: the quick suite's 64-cell tasks (default); real: the real suite's planar "
        "tasks on maps of at most 512 cells (default part), --time scaled by each task's "
        "time factor",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"result JSON (default {RESULT.name}, with --suite real {RESULT_REAL.name}, "
        "in benchmarks/results/)",
    )
    args = p.parse_args(argv)
    default_out = RESULT_REAL if args.suite == "real" else RESULT
    out = args.out or default_out
    if args.runs < 1 or not args.time > 0 or not args.tolerance >= 1:
        print("route_waypoints: error: --runs >= 1, --time > 0, --tolerance >= 1", file=sys.stderr)
        return 2
    from benchmarks.tasks import quick_tasks, real_tasks

    try:
        if args.suite == "quick":
            tasks = quick_tasks(oracle=False)
        else:
            tasks = [
                t
                for t in real_tasks(oracle=False)
                if t.space == "realvector" and max(t.grid.shape) <= 512
            ]
    except LwplanError as exc:
        print(f"route_waypoints: error: {exc}", file=sys.stderr)
        return 2
    per_task: dict[str, dict[str, dict]] = {}
    runs_doc: dict[str, dict[str, list]] = {}
    for task in tasks:
        GuidanceMap.route(task.grid, task.start, task.goal)  # imports, the grid's labels
        warm = [GuidanceMap.route(task.grid, task.start, task.goal) for _ in range(3)]
        gm = sorted(warm, key=lambda g: g.info.inference_time_s)[1]  # the median call
        route = (gm, float(gm.info.inference_time_s))
        rows: dict[str, list] = {v: [] for v in VARIANTS}
        for k in range(args.runs):  # variants interleaved, so machine load hits all alike
            for v in VARIANTS:
                limit = args.time * task.time_factor
                rows[v].append(one_run(task, v, 1000 + k, limit, args.tolerance, route))
        runs_doc[task.name] = {v: [list(r) for r in rs] for v, rs in rows.items()}
        per_task[task.name] = {
            v: {
                "first_time": A.median_inf([r[0] for r in rs]),
                "near_time": A.median_inf([r[1] for r in rs]),
                "route_time_s": 0.0 if v == "unguided" else route[1],
            }
            for v, rs in rows.items()
        }
        print(task.name, json.dumps(A.json_safe(per_task[task.name])), file=sys.stderr)
    comparisons = {}
    for key in ("near_time", "first_time"):
        for a, b in (("band", "unguided"), ("waypoints", "unguided"), ("waypoints", "band")):
            per = {t: A.ratio_inf(by[a][key], by[b][key]) for t, by in per_task.items()}
            comparisons[f"{key}: {a} / {b}"] = A.headline(per).to_json()
    result = {
        "what": "Informed RRT* at OMPL's default range: unguided (OMPL's direct informed "
        "sampler), guided by the route band, guided by the route band with its waypoints as the "
        "first guided draws; bias 0.9; per-task medians over runs, route set-up time included",
        "command": "python -m benchmarks.studies.route_waypoints"
        + (f" --suite {args.suite}" if args.suite != "quick" else "")
        + (f" --runs {args.runs}" if args.runs != 5 else "")
        + (f" --time {args.time:g}" if args.time != 0.5 else "")
        + (f" --out {out}" if out.resolve() != default_out.resolve() else ""),
        "tolerance": args.tolerance,
        "time_limit_s": args.time,
        "per_task": per_task,
        "comparisons": comparisons,
        "runs": runs_doc,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_at_end": round(os.getloadavg()[0], 1),
        },
    }
    atomic_write_text(out, json.dumps(A.json_safe(result), indent=1) + "\n", make_parents=True)
    print(json.dumps(A.json_safe(comparisons), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
