"""Is overlapped inference real on this machine? Arrival time and planner slowdown.

``python -m benchmarks.studies.overlap [--runs 5] [--out benchmarks/results/overlap.json]``

For one far-apart task on the first MP-dataset image of each family (201 x 201) and on the
Moving AI street map, with the shipped network (``--backend``, default auto = ONNX Runtime):

* ``alone``: :meth:`GuidanceMap.from_model` (inference and repair) with nothing else running,
  warm, median of ``--runs``;
* ``arrival``: the same started with :meth:`GuidanceMap.from_model_async` right before an RRT*
  run (OMPL's default range, bias 0.9); seconds from the start of ``solve`` until the samplers
  switched to the map. ``arrival / alone`` near 1 means the network really ran on the second
  core while the planner ran on the first;
* ``slowdown``: RRT* samples drawn in the first ``--window`` seconds with a pending future at
  bias 0 (the map arrives but is never drawn from) against the same run without one, interleaved:
  what the concurrent inference costs the planner.

All runs are single-process; the result file holds per-task medians and the medians over tasks.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from benchmarks.probe_io import probe_parser, write_result
from benchmarks.tasks import random_tasks
from lwplan_ompl import GuidanceMap, load_map, make_setup, og, seed_everything, use_guidance


def task_maps(root: Path) -> list[Path]:
    """The first MP image of each family and the Moving AI street map."""
    mp = sorted(p for p in (root / "mp_validation").iterdir() if p.is_dir())
    return [sorted(f.glob("*.png"))[0] for f in mp] + [root / "movingai" / "Paris_1_256.map"]


def rrtstar_run(grid, s, g, guidance, bias: float, seed: int, limit: float) -> tuple:
    """(samples drawn, seconds until the map reached the samplers or None)."""
    seed_everything(seed)
    ss = make_setup(grid, s, g, check=False)
    stats = use_guidance(ss, guidance, bias, seed=seed)
    planner = og.RRTstar(ss.getSpaceInformation())  # OMPL's default range
    planner.setKNearest(False)
    ss.setPlanner(planner)
    ss.setup()
    t0 = time.perf_counter()
    ss.solve(limit)
    ready = None if stats.guidance_ready_at is None else stats.guidance_ready_at - t0
    return stats.samples, ready


def main(argv: list[str] | None = None) -> int:
    ap = probe_parser(
        "python -m benchmarks.studies.overlap", __doc__, "benchmarks/results/overlap.json"
    )
    ap.add_argument("--runs", type=int, default=5, help="repeats per task (default 5)")
    ap.add_argument(
        "--window", type=float, default=0.2, help="planning time per run, s (default 0.2)"
    )
    ap.add_argument(
        "--backend", default="auto", help="network backend: auto, onnx or torch (default auto)"
    )
    args = ap.parse_args(argv)
    if not (args.maps_root / "mp_validation").is_dir() or args.runs < 1 or args.window <= 0:
        print("overlap: error: needs ../shared/data, --runs >= 1, --window > 0", file=sys.stderr)
        return 2
    warnings.simplefilter("ignore", RuntimeWarning)
    rows = []
    for i, path in enumerate(task_maps(args.maps_root)):
        grid = load_map(path)
        ((s, g, _),) = random_tasks(grid, 1, np.random.default_rng([2, i]))
        kw = {"backend": args.backend}
        gm = GuidanceMap.from_model(grid, s, g, **kw)  # warm-up
        alone, arrival, base_n, over_n = [], [], [], []
        for k in range(args.runs):
            t0 = time.perf_counter()
            GuidanceMap.from_model(grid, s, g, **kw)
            alone.append(time.perf_counter() - t0)
            fut = GuidanceMap.from_model_async(grid, s, g, **kw)
            _, ready = rrtstar_run(grid, s, g, fut, 0.9, k, args.window)
            fut.result()
            arrival.append(np.inf if ready is None else ready)
            n0, _ = rrtstar_run(grid, s, g, GuidanceMap.uniform(grid), 0.0, k, args.window)
            fut = GuidanceMap.from_model_async(grid, s, g, **kw)
            n1, _ = rrtstar_run(grid, s, g, fut, 0.0, k, args.window)
            fut.result()
            base_n.append(n0)
            over_n.append(n1)
        row = {
            "map": f"{path.parent.name}/{path.name}",
            "backend": gm.info.backend,
            "alone_ms": float(np.median(alone)) * 1e3,
            "arrival_ms": float(np.median(arrival)) * 1e3,
            "arrival_over_alone": float(np.median(arrival) / np.median(alone)),
            "samples_alone": float(np.median(base_n)),
            "samples_with_inference": float(np.median(over_n)),
            "planner_throughput_ratio": float(np.median(over_n) / np.median(base_n)),
        }
        rows.append(row)
        print(
            f"{row['map']:32s} alone {row['alone_ms']:6.1f} ms  arrival {row['arrival_ms']:6.1f}"
            f" ms (x{row['arrival_over_alone']:.2f})  planner x{row['planner_throughput_ratio']:.2f}",
            flush=True,
        )
    summary = {
        key: float(np.median([r[key] for r in rows]))
        for key in ("alone_ms", "arrival_ms", "arrival_over_alone", "planner_throughput_ratio")
    }
    print("median over tasks:", {k: round(v, 2) for k, v in summary.items()})
    out = {
        "command": "python -m benchmarks.studies.overlap " + " ".join(argv or sys.argv[1:]),
        "cpu_count": os.cpu_count(),
        "load_avg_at_end": os.getloadavg(),
        "window_s": args.window,
        "runs": args.runs,
        "rows": rows,
        "summary": summary,
    }
    write_result(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
