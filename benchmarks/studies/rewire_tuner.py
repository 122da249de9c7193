"""Does sizing the rewiring radius for the density of guided samples help? (``use_guidance(...,
density_radius=True)``, :class:`lwplan_ompl.informed.RewireTuner`)

``python -m benchmarks.studies.rewire_tuner [--tasks 1] [--seeds 3] [--time 2] [--out benchmarks/results/rewire_tuner.json]``

``--tasks`` far-apart tasks on each of four real maps (the Moving AI warehouse and street maps,
two MP dataset images), the shipped network's repaired guidance (made once per task, not
timed), OMPL's default range, bias 0.9. For RRT* and Informed RRT*: seconds until the best path
is within 1.05 x the near-optimal length (inf if not within ``--time``), median over seeds, for
the unguided planner, the guided one as ``use_guidance(..., planner=p)`` sets it up by default
(OMPL's radius; guided Informed RRT* samples its informed set, ``informed=p``, and its radius
shrinks with it) and the guided one with the density scaling on as well
(``density_radius=True``).

Summary per planner, each task counting once: the median over tasks of the per-task ratio
density / default and the worst task ('never': the density row never got there while the
default did; tasks where neither did are left out), and how many tasks each side alone reached.
"""

from __future__ import annotations

import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from benchmarks.aggregate import json_safe
from benchmarks.probe_io import probe_parser, write_result
from benchmarks.tasks import random_tasks
from lwplan_ompl import (
    INFORMED_PLANNERS,
    GuidanceMap,
    load_map,
    make_planner,
    make_setup,
    ob,
    seed_everything,
    use_guidance,
)

MAPS = (
    "movingai/warehouse-10-20-10-2-2.map",
    "movingai/Paris_1_256.map",
    "mp_validation/forest/800.png",
    "mp_validation/single_bugtrap/801.png",
)
MODES = ("unguided", "guided", "guided+density")


def time_to_near_optimal(task, gm, canon: str, density: bool, seed: int, limit: float) -> float:
    """Seconds until the planner's best path is within 1.05 x the near-optimal length."""
    grid, s, g, opt = task
    seed_everything(seed)
    ss = make_setup(grid, s, g)
    p = make_planner(canon, ss.getSpaceInformation(), guided=gm is not None, range_cells=None)
    if gm is not None:
        informed = p if canon in INFORMED_PLANNERS else None
        use_guidance(
            ss,
            gm,
            0.9,
            seed=seed,
            repair=False,
            informed=informed,
            planner=p,
            density_radius=density,
        )
    ss.setPlanner(p)
    pdef = ss.getProblemDefinition()
    pdef.getOptimizationObjective().setCostThreshold(ob.Cost(1.05 * opt))
    hit: list[float] = []

    def on_solution(planner, states, cost) -> None:
        if not hit and cost.value() <= 1.05 * opt:
            hit.append(time.perf_counter() - t0)

    pdef.setIntermediateSolutionCallback(ob.ReportIntermediateSolutionFn(on_solution))
    t0 = time.perf_counter()
    ss.solve(limit)
    return hit[0] if hit else math.inf


def tuner_summary(rows: list[dict]) -> dict[str, dict]:
    """Per planner: per-task ratio density / default (median over tasks, worst task) and the
    tasks only one side got within 1.05 x (see the module docstring)."""
    out = {}
    for canon in ("RRTstar", "InformedRRTstar"):
        ratios, only_density, only_default, neither = [], [], [], []
        for row in rows:
            a = row["seconds"][f"{canon}/guided+density"]
            b = row["seconds"][f"{canon}/guided"]
            name = row["task"]
            if math.isinf(a) and math.isinf(b):
                neither.append(name)
            elif math.isinf(a):
                only_default.append(name)
                ratios.append((math.inf, name))
            elif math.isinf(b):
                only_density.append(name)
                ratios.append((0.0, name))
            else:
                ratios.append((a / b, name))
        worst = max(ratios) if ratios else (math.nan, None)
        out[canon] = {
            "median_ratio_density_vs_default": (
                float(np.median([r for r, _ in ratios])) if ratios else math.nan
            ),
            "worst_ratio": worst[0],
            "worst_task": worst[1],
            "tasks_only_density_reached": only_density,
            "tasks_only_default_reached": only_default,
            "tasks_neither_reached": neither,
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = probe_parser(
        "python -m benchmarks.studies.rewire_tuner", __doc__, "benchmarks/results/rewire_tuner.json"
    )
    ap.add_argument("--tasks", type=int, default=1, help="tasks per map (default 1)")
    ap.add_argument("--seeds", type=int, default=3, help="runs per configuration (default 3)")
    ap.add_argument("--time", type=float, default=2.0, help="time limit per run, s (default 2)")
    args = ap.parse_args(argv)
    paths = [args.maps_root / m for m in MAPS]
    if not all(p.is_file() for p in paths) or args.seeds < 1 or args.tasks < 1 or not args.time > 0:
        print(
            "rewire_tuner: error: needs the maps under --maps-root, --tasks >= 1, --seeds >= 1, "
            "--time > 0",
            file=sys.stderr,
        )
        return 2
    warnings.simplefilter("ignore", RuntimeWarning)
    rows = []
    for i, path in enumerate(paths):
        grid = load_map(path)
        for t, (s, g, opt) in enumerate(
            random_tasks(grid, args.tasks, np.random.default_rng([0, i]))
        ):
            gm = GuidanceMap.from_model(grid, s, g)
            task = (grid, s, g, opt.length)
            row = {
                "map": MAPS[i],
                "task": f"{Path(MAPS[i]).stem}-{t}",
                "start": list(s),
                "goal": list(g),
                "near_optimal_length": opt.length,
                "seconds": {},
                "successes": {},
            }
            for canon in ("RRTstar", "InformedRRTstar"):
                for mode in MODES:
                    guidance = None if mode == "unguided" else gm
                    vals = [
                        time_to_near_optimal(
                            task, guidance, canon, mode == "guided+density", k, args.time
                        )
                        for k in range(args.seeds)
                    ]
                    row["seconds"][f"{canon}/{mode}"] = float(np.median(vals))
                    row["successes"][f"{canon}/{mode}"] = sum(math.isfinite(v) for v in vals)
            rows.append(row)
            print(
                row["task"],
                {
                    k: (round(v * 1e3) if math.isfinite(v) else "inf")
                    for k, v in row["seconds"].items()
                },
                flush=True,
            )
    summary = tuner_summary(rows)
    print(json.dumps(json_safe(summary), indent=1))
    write_result(
        args.out,
        json_safe(
            {
                "command": "python -m benchmarks.studies.rewire_tuner "
                + " ".join(argv or sys.argv[1:]),
                "unit": "seconds to 1.05 x near-optimal, median over seeds (inf: not within the limit)",
                "tasks_per_map": args.tasks,
                "seeds": args.seeds,
                "time_limit_s": args.time,
                "summary": summary,
                "rows": rows,
            }
        ),
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
