"""Speed of the core plugin, measured side by side in one process.

1. RRT* iterations per second with the guided hybrid sampler (bias 0.9, a band guidance) vs
   OMPL's own C++ sampler, on the same map with the same validity checker and segment motion
   validator. Target: >= 0.9x. Guided samples cluster, which changes the planner's own work
   per iteration (more rewiring neighbours within the 2-cell radius), so the same run also
   reports the guided code path at bias 0.9 on a guidance map that is uniform over the free
   cells, and the hybrid sampler at bias 0: both draw (nearly) OMPL's distribution, so those
   ratios are the sampler's own overhead.
2. Planning iterations per second with the segment motion validator vs OMPL's default
   ``DiscreteMotionValidator`` calling the same Python state checker (states a quarter cell
   apart, so that it rarely steps over a one-cell wall), both with OMPL's own sampler.
   Target: >= 1.5x. Measured for RRT* (iterations; edges of at most 2 cells) and for PRM
   (milestones; roadmap edges are long, where per-state checking costs most).

Each configuration runs ``--repeats`` times for ``--time`` seconds, interleaved (A, B, A, B, ...)
so that load on this shared machine hits both alike; the figure is the ratio of the medians.
Iterations are RRT*'s own ``numIterations()`` count. Results go to
``benchmarks/results/core_speed.json`` (atomic write).

Run: ``python -m benchmarks.core_speed [--time 2] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from lwplan_ompl import (
    GuidanceMap,
    LwplanError,
    OccupancyGrid,
    load_map,
    make_planner,
    make_setup,
    seed_everything,
    use_guidance,
)
from nets.fileio import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MAP = ROOT / "lwplan_ompl" / "data" / "maps" / "demo_rooms.png"
START, GOAL = (10.0, 10.0), (118.0, 118.0)


def _guidance(grid: OccupancyGrid) -> GuidanceMap:
    """A band guidance along the free space diagonal (any mass will do for a speed test)."""
    prob = np.zeros(grid.shape, np.float32)
    h, w = grid.shape
    yy, xx = np.mgrid[0:h, 0:w]
    prob[np.abs(yy - xx * h / w) < 12] = 1.0
    return GuidanceMap(prob, grid)


def iterations_per_s(
    grid: OccupancyGrid, planner: str, sampler: str, motion: str, seconds: float, seed: int
) -> float:
    """Iterations (RRT*) or milestones (PRM) per second of one run.

    Args:
        planner: "RRTstar" or "PRM".
        sampler: "guided" (hybrid, bias 0.9, band guidance), "guided_flat" (hybrid, bias 0.9,
            guidance uniform over free cells), "hybrid0" (hybrid, bias 0) or "ompl" (OMPL's
            default C++ sampler).
        motion: "segment" or "discrete".

    The maps are used as given (``repair=False``): this measures the sampler, and the route
    band of the connected-guidance repair would change what is sampled.
    """
    seed_everything(seed)
    ss = make_setup(grid, START, GOAL, motion=motion)
    if sampler == "guided":
        use_guidance(ss, _guidance(grid), 0.9, seed=seed, valid_sampler=False, repair=False)
    elif sampler == "guided_flat":
        use_guidance(
            ss, GuidanceMap.uniform(grid), 0.9, seed=seed, valid_sampler=False, repair=False
        )
    elif sampler == "hybrid0":
        use_guidance(ss, _guidance(grid), 0.0, seed=seed, valid_sampler=False, repair=False)
    p = make_planner(planner, ss.getSpaceInformation(), sampler.startswith("guided"), 2.0)
    ss.setPlanner(p)
    t0 = time.perf_counter()
    ss.solve(seconds)
    dt = time.perf_counter() - t0
    count = p.numIterations() if planner == "RRTstar" else p.milestoneCount()
    return count / dt


def _atomic_json(path: Path, obj: dict) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2) + "\n", make_parents=True)


def main(argv: list[str] | None = None) -> int:
    """Run both comparisons and write the JSON result; returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--map", default=str(DEFAULT_MAP), help="map file (default: shipped demo_rooms)"
    )
    ap.add_argument("--time", type=float, default=2.0, help="seconds per run (default 2)")
    ap.add_argument("--repeats", type=int, default=5, help="runs per configuration (default 5)")
    ap.add_argument(
        "--out",
        default=str(ROOT / "benchmarks" / "results" / "core_speed.json"),
        help="result JSON path",
    )
    args = ap.parse_args(argv)
    if args.time <= 0 or args.repeats < 1:
        print("core_speed: error: --time must be > 0 and --repeats >= 1", file=sys.stderr)
        return 2
    try:
        grid = load_map(args.map)
    except LwplanError as exc:
        print(f"core_speed: error: {exc}", file=sys.stderr)
        return 2
    configs = {
        "rrtstar_guided_segment": ("RRTstar", "guided", "segment"),
        "rrtstar_guided_flat_segment": ("RRTstar", "guided_flat", "segment"),
        "rrtstar_hybrid0_segment": ("RRTstar", "hybrid0", "segment"),
        "rrtstar_ompl_segment": ("RRTstar", "ompl", "segment"),
        "rrtstar_ompl_discrete": ("RRTstar", "ompl", "discrete"),
        "prm_ompl_segment": ("PRM", "ompl", "segment"),
        "prm_ompl_discrete": ("PRM", "ompl", "discrete"),
    }
    runs: dict[str, list[float]] = {k: [] for k in configs}
    for r in range(args.repeats):
        for name, (planner, sampler, motion) in configs.items():
            runs[name].append(
                iterations_per_s(grid, planner, sampler, motion, args.time, seed=r + 1)
            )
    med = {k: statistics.median(v) for k, v in runs.items()}
    result = {
        "command": "python -m benchmarks.core_speed "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "map": Path(args.map).name,
        "seconds_per_run": args.time,
        "repeats": args.repeats,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
        },
        "iterations_per_s": runs,
        "median_iterations_per_s": med,
        "ratios": {
            "rrtstar_guided_sampler_vs_ompl_sampler": med["rrtstar_guided_segment"]
            / med["rrtstar_ompl_segment"],
            "rrtstar_guided_flat_map_vs_ompl_sampler": med["rrtstar_guided_flat_segment"]
            / med["rrtstar_ompl_segment"],
            "rrtstar_hybrid_bias0_vs_ompl_sampler": med["rrtstar_hybrid0_segment"]
            / med["rrtstar_ompl_segment"],
            "rrtstar_segment_vs_discrete": med["rrtstar_ompl_segment"]
            / med["rrtstar_ompl_discrete"],
            "prm_segment_vs_discrete": med["prm_ompl_segment"] / med["prm_ompl_discrete"],
        },
        "targets": {"guided_sampler_vs_ompl_sampler": 0.9, "segment_validator_vs_discrete": 1.5},
    }
    _atomic_json(Path(args.out), result)
    print(json.dumps({k: result[k] for k in ("median_iterations_per_s", "ratios")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
