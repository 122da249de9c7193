"""Cost of one exact segment check with and without the clearance jumps, side by side.

:class:`lwplan_ompl.SegmentChecker` walks every grid cell a motion crosses; with ``skip`` (the
default) it jumps over stretches that its clearance bound proves free. Both give the same
answer (checked here on every segment, and in ``tests/test_segments.py``); this measures what
the jumps save per call, on shipped maps:

* ``paris-256`` (256 x 256 cells of 1 m) and the same map enlarged 8 times per axis (2048 x
  2048 cells of 12.5 cm, the real suite's large task, where the walk has 8 times more cells to
  step through);
* ``mp-forest`` (an MP dataset map, 201 x 201) and ``maze512-4`` (512 x 512, narrow passages).

Segments per map: ``--segments`` motions from random free points in random directions, of a
length uniform up to OMPL's default range for RRT* (a fifth of the map's diagonal), and as many
2-cell motions (the paper's step). Each configuration is timed ``--repeats`` times, interleaved
(jumps, steps, jumps, ...), and the figure is the median microseconds per call and the ratio of
the medians. Results go to ``benchmarks/results/segment_skip.json`` (atomic write).

Run: ``python -m benchmarks.studies.segment_skip [--segments 20000] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.tasks import upscale_grid
from lwplan_ompl import LwplanError, OccupancyGrid, SegmentChecker, load_map
from nets.fileio import atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
REAL = ROOT / "benchmarks" / "suites" / "real"
OUT = ROOT / "benchmarks" / "results" / "segment_skip.json"


def _maps() -> dict[str, OccupancyGrid]:
    paris = load_map(REAL / "paris-256.png")
    return {
        "paris-256": paris,
        "paris-256-x8": upscale_grid(paris, 8),
        "mp-forest": load_map(REAL / "mp-forest.png"),
        "maze512-4": load_map(REAL / "maze512-4.png"),
    }


def motions(grid: OccupancyGrid, n: int, max_cells: float, rng: np.random.Generator) -> list:
    """``n`` motions (x0, y0, x1, y1), metres: from random free cells (a random point inside
    each), random directions, lengths uniform in (0, ``max_cells``] cells, clipped to the map."""
    rows, cols = np.nonzero(grid.free)
    pick = rng.integers(0, len(rows), n)
    res = grid.resolution
    ox, oy = grid.origin
    x0 = ox + (cols[pick] + rng.random(n)) * res
    y0 = oy + (rows[pick] + rng.random(n)) * res
    ang = rng.uniform(-math.pi, math.pi, n)
    length = rng.uniform(0.0, 1.0, n) * max_cells * res
    x1 = np.clip(x0 + length * np.cos(ang), ox + 1e-6, ox + grid.width * res - 1e-6)
    y1 = np.clip(y0 + length * np.sin(ang), oy + 1e-6, oy + grid.height * res - 1e-6)
    return [tuple(map(float, s)) for s in np.column_stack([x0, y0, x1, y1])]


def _time_calls(checker: SegmentChecker, segs: list) -> tuple[float, list]:
    fh = checker.first_hit
    t0 = time.perf_counter()
    out = [fh(*s) for s in segs]
    return time.perf_counter() - t0, out


def measure(grid: OccupancyGrid, segs: list, repeats: int) -> dict:
    """Median microseconds per call with and without jumps, and their ratio.

    Raises:
        LwplanError: the two disagree on a segment (never expected).
    """
    jump, step = SegmentChecker(grid, skip=True), SegmentChecker(grid, skip=False)
    auto = SegmentChecker(grid)
    times: dict[str, list[float]] = {"jumps": [], "steps": []}
    for _ in range(repeats):
        tj, rj = _time_calls(jump, segs)
        ts, rs = _time_calls(step, segs)
        same = [
            a is b or (None not in (a, b) and abs(a - b) < 1e-12)
            for a, b in zip(rj, rs, strict=True)
        ]
        if not all(same):
            bad = same.index(False)
            raise LwplanError(
                f"jumps and steps disagree on segment {segs[bad]}: {rj[bad]} vs {rs[bad]}"
            )
        times["jumps"].append(tj)
        times["steps"].append(ts)
    med = {k: statistics.median(v) / len(segs) * 1e6 for k, v in times.items()}
    return {
        "us_per_call_jumps": round(med["jumps"], 2),
        "us_per_call_steps": round(med["steps"], 2),
        "ratio_jumps_over_steps": round(med["jumps"] / med["steps"], 3),
        "blocked_share": round(sum(r is not None for r in rj) / len(segs), 3),
        "jumps_by_default": auto.skips,
    }


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``python -m benchmarks.studies.segment_skip``; returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--segments", type=int, default=20000, help="motions per map and length (default 20000)"
    )
    ap.add_argument("--repeats", type=int, default=5, help="timings per configuration (default 5)")
    ap.add_argument("--seed", type=int, default=0, help="random seed of the motions (default 0)")
    ap.add_argument(
        "--out", default=str(OUT), help=f"result JSON (default {OUT.relative_to(ROOT)})"
    )
    args = ap.parse_args(argv)
    if args.segments < 1 or args.repeats < 1 or args.seed < 0:
        print("segment_skip: --segments and --repeats must be >= 1, --seed >= 0", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    rows = {}
    for name, grid in _maps().items():
        default_range = 0.2 * math.hypot(grid.width, grid.height)  # OMPL's, in cells
        for label, cells in (("default range", default_range), ("2-cell step", 2.0)):
            segs = motions(grid, args.segments, cells, rng)
            rows[f"{name}, {label}"] = {
                "map_cells": list(grid.shape),
                "max_motion_cells": round(cells, 1),
                **measure(grid, segs, args.repeats),
            }
            print(name, label, rows[f"{name}, {label}"], flush=True)
    result = {
        "command": "python -m benchmarks.studies.segment_skip "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "python": platform.python_version(),
        "segments": args.segments,
        "repeats": args.repeats,
        "seed": args.seed,
        "results": rows,
    }
    atomic_write_text(Path(args.out), json.dumps(result, indent=2) + "\n", make_parents=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
