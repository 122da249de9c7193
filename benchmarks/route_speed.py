"""Set-up time of the learning-free route guidance (``GuidanceMap.route``).

What a planner pays before its first sample when guided by the route band: validating start
and goal (free, one free component), the shortest-route search, pulling it taut and painting
the band (the sampling table is made at the first guided draw, not here). Measured on

* the real suite's 201-512-cell maps, one task each (``benchmarks/suites/real``);
* the 4000 x 4000 ROS floor of :mod:`benchmarks.large_map` (200 m at 5 cm), its task.

Two figures per map: ``cold`` on a fresh copy of the grid (its free-component labels, which
``make_setup`` also computes and caches on the grid, are computed inside the call) and
``warm`` on a grid whose labels are already there (what the call costs after ``make_setup``).
Each is the median and the minimum of ``--repeats`` calls, wall clock and process CPU time (CPU
time is less sensitive to other jobs on a shared machine). Both route searches are timed side
by side on each map: ``compiled`` (the extension's A*, the default where the compiled part is in
use) and ``scikit-image`` (``MCP_Geometric``, the fallback without it), each map's two
searches in turns of one call each, so that both see the same machine. Set-up targets:
<= 10 ms on a 256 x 256 map; the large map within the setup budget of
:mod:`benchmarks.large_map` (1 s).

Run: ``python -m benchmarks.route_speed [--repeats 15]``; result in
``benchmarks/results/route_speed.json`` (atomic write).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from unittest import mock

from nets.fileio import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "benchmarks" / "results" / "route_speed.json"


#: The route searches timed: name -> whether the compiled one is used.
SEARCHES = {"compiled": True, "scikit-image": False}


@contextlib.contextmanager
def _search(compiled: bool):
    """Within the block the repair uses the compiled search (``compiled``; the default) or
    scikit-image's, as it does where the compiled part is not in use."""
    from lwplan_ompl import native

    if compiled:
        yield
        return
    with mock.patch.object(native, "route_search", lambda: None):
        yield


def _summary(ms: list[float]) -> tuple[float, float]:
    return round(1e3 * statistics.median(ms), 2), round(1e3 * min(ms), 2)


def _time(fns: dict, repeats: int) -> dict:
    """Per search: median and minimum wall and CPU milliseconds of ``repeats`` calls of its
    ``fn()``, the searches taking turns call by call."""
    wall = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            with _search(SEARCHES[name]):
                c0, t0 = time.process_time(), time.perf_counter()
                fn()
                wall[name].append(time.perf_counter() - t0)
                cpu[name].append(time.process_time() - c0)
    out = {}
    for name in fns:
        wm, wn = _summary(wall[name])
        cm, cn = _summary(cpu[name])
        out[name] = {"wall_ms_median": wm, "wall_ms_min": wn, "cpu_ms_median": cm, "cpu_ms_min": cn}
    return out


def measure(grid, start, goal, repeats: int) -> dict:
    """``cold`` and ``warm`` timings of ``GuidanceMap.route`` on one task with each search,
    and the band's cells with each."""
    from lwplan_ompl import GuidanceMap, OccupancyGrid

    def cold():
        fresh = OccupancyGrid(grid.free, grid.resolution, grid.origin)
        GuidanceMap.route(fresh, start, goal)

    def warm():
        GuidanceMap.route(grid, start, goal)

    bands = {}
    for name, compiled in SEARCHES.items():
        with _search(compiled):
            bands[name] = int(GuidanceMap.route(grid, start, goal).band.sum())  # warms up
    cold_t = _time(dict.fromkeys(SEARCHES, cold), repeats)
    warm_t = _time(dict.fromkeys(SEARCHES, warm), repeats)
    return {
        "shape": list(grid.shape),
        "band_cells": bands,
        **{name: {"cold": cold_t[name], "warm": warm_t[name]} for name in SEARCHES},
    }


def real_tasks_to_time() -> list[tuple[str, object, tuple, tuple]]:
    """(name, grid, start, goal) of the real suite's planar tasks on maps up to 512 cells."""
    from benchmarks.tasks import REAL_DIR
    from lwplan_ompl import load_map

    doc = json.loads((REAL_DIR / "tasks.json").read_text())
    out, seen = [], set()
    for t in doc["tasks"]:
        if t.get("upscale") or t.get("space", "realvector") != "realvector" or t["map"] in seen:
            continue
        seen.add(t["map"])
        out.append((t["name"], load_map(REAL_DIR / t["map"]), tuple(t["start"]), tuple(t["goal"])))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.route_speed", description=__doc__)
    p.add_argument("--repeats", type=int, default=15, help="calls per figure, >= 1")
    p.add_argument("--large-repeats", type=int, default=3, help="calls on the 4000-cell map")
    p.add_argument("--out", type=Path, default=RESULT, help="result JSON (default %(default)s)")
    args = p.parse_args(argv)
    if args.repeats < 1 or args.large_repeats < 1:
        print("route_speed: error: --repeats and --large-repeats must be >= 1", file=sys.stderr)
        return 2
    from benchmarks.large_map import GOAL, ORIGIN, RES, START, make_floor
    from lwplan_ompl import OccupancyGrid, native

    if native.route_search() is None:
        print(
            f"route_speed: error: no compiled route search ({native.status().reason})",
            file=sys.stderr,
        )
        return 2

    maps = {}
    for name, grid, start, goal in real_tasks_to_time():
        maps[name] = measure(grid, start, goal, args.repeats)
        print(name, json.dumps(maps[name]), file=sys.stderr)
    floor = OccupancyGrid(make_floor()[::-1] > 127, RES, ORIGIN, "floor-4000")
    maps["floor-4000"] = measure(floor, START, GOAL, args.large_repeats)
    print("floor-4000", json.dumps(maps["floor-4000"]), file=sys.stderr)
    result = {
        "what": "GuidanceMap.route set-up time (validation, shortest route, taut band); cold: on a fresh grid (free-component labels computed in the call), warm: "
        "labels already cached on the grid (as after make_setup); compiled: the extension's "
        "route search, scikit-image: MCP_Geometric (the fallback), timed in turns",
        "command": "python -m benchmarks.route_speed"
        + (f" --repeats {args.repeats}" if args.repeats != 15 else "")
        + (f" --large-repeats {args.large_repeats}" if args.large_repeats != 3 else ""),
        "targets_ms": {"256x256": 10.0, "4000x4000": 1000.0},
        "maps": maps,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_at_end": round(os.getloadavg()[0], 1),
        },
    }
    atomic_write_text(args.out, json.dumps(result, indent=1) + "\n", make_parents=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
