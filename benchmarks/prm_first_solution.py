"""When does OMPL 1.7.0's PRM report its first solution? (Why its "samples to the first
solution" measure throughput.)

``python -m benchmarks.prm_first_solution [--runs 5] [--out benchmarks/results/prm_first_solution.json]``

PRM on an empty 100 x 100 space (start (2, 2), goal (97, 97): two samples would do), with OMPL's
own C++ validity checker (``AllValidStateValidityChecker``) and sampler, path-length objective
with an infinite cost threshold (stop at the first solution): wall time of ``solve`` and the
milestones PRM made by then. No Python callback is involved.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from benchmarks.probe_io import probe_parser, write_result
from lwplan_ompl import ob, og


def one_run() -> tuple[float, int]:
    """(seconds in solve, milestones) of one PRM run to its first solution."""
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0.0)
    bounds.setHigh(100.0)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(ob.AllValidStateValidityChecker(ss.getSpaceInformation()))
    start, goal = ob.State(space), ob.State(space)
    start()[0], start()[1], goal()[0], goal()[1] = 2.0, 2.0, 97.0, 97.0
    ss.setStartAndGoalStates(start, goal)
    objective = ob.PathLengthOptimizationObjective(ss.getSpaceInformation())
    objective.setCostThreshold(ob.Cost(math.inf))
    ss.setOptimizationObjective(objective)
    planner = og.PRM(ss.getSpaceInformation())
    ss.setPlanner(planner)
    ss.setup()
    t0 = time.perf_counter()
    ss.solve(3.0)
    return time.perf_counter() - t0, int(planner.milestoneCount())


def main(argv: list[str] | None = None) -> int:
    ap = probe_parser(
        "python -m benchmarks.prm_first_solution",
        __doc__,
        "benchmarks/results/prm_first_solution.json",
    )
    ap.add_argument("--runs", type=int, default=5, help="runs (default 5)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        print("prm_first_solution: error: --runs must be >= 1", file=sys.stderr)
        return 2
    runs = [one_run() for _ in range(args.runs)]
    secs, milestones = [r[0] for r in runs], [r[1] for r in runs]
    print(
        f"solve {min(secs) * 1e3:.1f}-{max(secs) * 1e3:.1f} ms, "
        f"milestones {min(milestones)}-{max(milestones)}"
    )
    write_result(
        args.out,
        {
            "command": "python -m benchmarks.prm_first_solution " + " ".join(argv or sys.argv[1:]),
            "seconds": secs,
            "milestones": milestones,
            "median_seconds": float(np.median(secs)),
            "median_milestones": float(np.median(milestones)),
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
