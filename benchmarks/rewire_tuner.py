"""Does sizing the rewiring radius for guided samples help? (:class:`lwplan_ompl.informed.RewireTuner`)

``python -m benchmarks.rewire_tuner [--seeds 3] [--time 2] [--out benchmarks/results/rewire_tuner.json]``

One far-apart task on each of four real maps (the Moving AI warehouse and street maps, two MP
dataset images), the shipped network's repaired guidance (made once per task, not timed), OMPL's
default range, bias 0.9. For RRT* and Informed RRT*: seconds until the best path is within
1.05 x the near-optimal length (inf if not within ``--time``), median over seeds, for the
unguided planner, the guided one with OMPL's rewiring radius (``use_guidance(..., planner=None)``)
and the guided one with the tuner (``planner=p``). Guided Informed RRT* samples its informed
set (``informed=p``) in both guided rows.
"""

from __future__ import annotations

import math
import sys
import time
import warnings

import numpy as np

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
MODES = ("unguided", "guided", "guided+tuner")


def time_to_near_optimal(task, gm, canon: str, tune: bool, seed: int, limit: float) -> float:
    """Seconds until the planner's best path is within 1.05 x the near-optimal length."""
    grid, s, g, opt = task
    seed_everything(seed)
    ss = make_setup(grid, s, g)
    p = make_planner(canon, ss.getSpaceInformation(), guided=gm is not None, range_cells=None)
    if gm is not None:
        informed = p if canon in INFORMED_PLANNERS else None
        use_guidance(
            ss, gm, 0.9, seed=seed, repair=False, informed=informed, planner=p if tune else None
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


def main(argv: list[str] | None = None) -> int:
    ap = probe_parser(
        "python -m benchmarks.rewire_tuner", __doc__, "benchmarks/results/rewire_tuner.json"
    )
    ap.add_argument("--seeds", type=int, default=3, help="runs per configuration (default 3)")
    ap.add_argument("--time", type=float, default=2.0, help="time limit per run, s (default 2)")
    args = ap.parse_args(argv)
    paths = [args.maps_root / m for m in MAPS]
    if not all(p.is_file() for p in paths) or args.seeds < 1 or not args.time > 0:
        print(
            "rewire_tuner: error: needs the maps under --maps-root, --seeds >= 1, --time > 0",
            file=sys.stderr,
        )
        return 2
    warnings.simplefilter("ignore", RuntimeWarning)
    rows = []
    for i, path in enumerate(paths):
        grid = load_map(path)
        ((s, g, opt),) = random_tasks(grid, 1, np.random.default_rng([0, i]))
        gm = GuidanceMap.from_model(grid, s, g)
        task = (grid, s, g, opt.length)
        row = {"map": MAPS[i], "near_optimal_length": opt.length, "seconds": {}}
        for canon in ("RRTstar", "InformedRRTstar"):
            for mode in MODES:
                guidance = None if mode == "unguided" else gm
                vals = [
                    time_to_near_optimal(
                        task, guidance, canon, mode == "guided+tuner", k, args.time
                    )
                    for k in range(args.seeds)
                ]
                row["seconds"][f"{canon}/{mode}"] = float(np.median(vals))
        rows.append(row)
        print(
            MAPS[i],
            {k: (round(v * 1e3) if math.isfinite(v) else "inf") for k, v in row["seconds"].items()},
            flush=True,
        )
    write_result(
        args.out,
        {
            "command": "python -m benchmarks.rewire_tuner " + " ".join(argv or sys.argv[1:]),
            "unit": "seconds to 1.05 x near-optimal, median over seeds (inf: not within the limit)",
            "seeds": args.seeds,
            "time_limit_s": args.time,
            "rows": rows,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
