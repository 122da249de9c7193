"""Speed of the guidance repair (:mod:`lwplan_ompl.repair`) at 128 and 512 cells.

``python -m benchmarks.studies.repair_speed [--repeats 9] [--out benchmarks/results/repair_speed.json]``

Maps: the first MP-dataset image of each family resized to 128 x 128, and the Moving AI maps
resized to 512 x 512 (``../shared/data``). On each, one far-apart task and the shipped
network's raw guidance (not timed). Timed, median of ``--repeats``: the connectivity check
alone (``check``: ``RepairConfig(always=False)``), and the full repair with the route search forced (``RepairConfig(always=
True)``: the worst case, what a disconnected map costs), each building the repaired
:class:`~lwplan_ompl.GuidanceMap` as :meth:`GuidanceMap.connected` does; beside it the same
with the band along the grid route (``grid_repair_ms``: ``taut=False``, the default before the
taut band), so the straightening's cost shows. Targets: <= 5 ms at 128, <= 60 ms at
512 on this machine.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

import cv2
import numpy as np

from benchmarks.probe_io import git_commit, probe_parser, write_result
from benchmarks.tasks import random_tasks
from lwplan_ompl import GuidanceMap, OccupancyGrid, RepairConfig, load_map

TARGET_MS = {128: 5.0, 512: 60.0}


def maps(root: Path) -> list[tuple[int, Path]]:
    """(size, file) pairs: one MP image per family at 128, every Moving AI map at 512."""
    mp = sorted(p for p in (root / "mp_validation").iterdir() if p.is_dir())
    out = [(128, sorted(f.glob("*.png"))[0]) for f in mp]
    out += [(512, p) for p in sorted((root / "movingai").glob("*.map"))]
    return out


def timed(fn, repeats: int) -> float:
    """Median seconds of ``repeats`` calls."""
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main(argv: list[str] | None = None) -> int:
    ap = probe_parser(
        "python -m benchmarks.studies.repair_speed", __doc__, "benchmarks/results/repair_speed.json"
    )
    ap.add_argument("--repeats", type=int, default=9, help="timed repeats per map (default 9)")
    args = ap.parse_args(argv)
    if not (args.maps_root / "mp_validation").is_dir() or args.repeats < 1:
        print(f"repair_speed: error: no mp_validation/ under {args.maps_root}", file=sys.stderr)
        return 2
    warnings.simplefilter("ignore", RuntimeWarning)
    rows = []
    for i, (size, path) in enumerate(maps(args.maps_root)):
        src = load_map(path)
        free = (
            cv2.resize(src.free.astype(np.uint8), (size, size), interpolation=cv2.INTER_NEAREST) > 0
        )
        grid = OccupancyGrid(free, name=path.stem)
        ((s, g, _),) = random_tasks(grid, 1, np.random.default_rng([1, i]))
        raw = GuidanceMap.from_model(grid, s, g, repair=False)

        def check(raw=raw, s=s, g=g):
            return GuidanceMap(raw.prob, raw.grid).connected(s, g, RepairConfig(always=False))

        def repair(raw=raw, s=s, g=g):
            return GuidanceMap(raw.prob, raw.grid).connected(s, g, RepairConfig(always=True))

        def grid_repair(raw=raw, s=s, g=g):
            cfg = RepairConfig(always=True, taut=False)
            return GuidanceMap(raw.prob, raw.grid).connected(s, g, cfg)

        base = timed(lambda raw=raw: GuidanceMap(raw.prob, raw.grid), args.repeats)
        row = {
            "map": f"{path.parent.name}/{path.name}",
            "size": size,
            "connected_raw": not check().info.repaired,
            "check_ms": (timed(check, args.repeats) - base) * 1e3,
            "repair_ms": (timed(repair, args.repeats) - base) * 1e3,
            "grid_repair_ms": (timed(grid_repair, args.repeats) - base) * 1e3,
        }
        rows.append(row)
        print(
            f"{row['map']:36s} {size:4d}  check {row['check_ms']:6.1f} ms  "
            f"repair {row['repair_ms']:6.1f} ms  grid band {row['grid_repair_ms']:6.1f} ms",
            flush=True,
        )
    summary = {}
    for size, target in TARGET_MS.items():
        rep = [r["repair_ms"] for r in rows if r["size"] == size]
        grid_rep = [r["grid_repair_ms"] for r in rows if r["size"] == size]
        summary[str(size)] = {
            "median_repair_ms": float(np.median(rep)),
            "max_repair_ms": float(np.max(rep)),
            "median_grid_repair_ms": float(np.median(grid_rep)),
            "target_ms": target,
            "met": bool(np.median(rep) <= target),
        }
        print(
            f"{size}: median {np.median(rep):.1f} ms, max {np.max(rep):.1f} ms "
            f"(target {target:g} ms)"
        )
    out = {
        "command": "python -m benchmarks.studies.repair_speed " + " ".join(argv or sys.argv[1:]),
        "cpu_count": os.cpu_count(),
        "load_avg": os.getloadavg(),
        "rows": rows,
        "summary": summary,
        "commit": git_commit(Path(__file__).resolve().parents[2]),
        "note": "times exclude building the GuidanceMap itself (measured and subtracted)",
    }
    write_result(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
