"""What test-time augmentation costs in the run-time plugin: guidance time with and without.

``python -m benchmarks.studies.tta_speed [--maps-root DIR] [--repeats 15] [--out FILE]``

``GuidanceMap.from_model(grid, start, goal, repair=False, backend=B, input_size=N, tta=T)`` on
the first MP-dataset image of each family (one far-apart task each), for both backends
(``onnx``, ``torch``), input sizes 128 and 256 and ``tta`` off / on, the four configurations of
a backend and size alternating call by call; the figure is ``info.inference_time_s``
(preprocessing, the forward pass or the batch of 8 views, mapping back), median over maps of
the median of ``--repeats``. Threads: the plugin's default (see :mod:`lwplan_ompl.backends`).
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

import numpy as np

from benchmarks.probe_io import cpu_model, git_commit, probe_parser, write_result
from benchmarks.tasks import random_tasks
from lwplan_ompl import GuidanceMap, load_map


def main(argv: list[str] | None = None) -> int:
    ap = probe_parser(
        "python -m benchmarks.studies.tta_speed", __doc__, "benchmarks/results/tta_speed.json"
    )
    ap.add_argument("--repeats", type=int, default=15, help="timed calls per setting (default 15)")
    args = ap.parse_args(argv)
    mp = args.maps_root / "mp_validation"
    if not mp.is_dir():
        print(f"tta_speed: error: no mp_validation/ under {args.maps_root}", file=sys.stderr)
        return 2
    if args.repeats < 1:
        print("tta_speed: error: --repeats must be >= 1", file=sys.stderr)
        return 2
    warnings.simplefilter("ignore", RuntimeWarning)
    files = [sorted(f.glob("*.png"))[0] for f in sorted(p for p in mp.iterdir() if p.is_dir())]
    tasks = []
    for i, path in enumerate(files):
        grid = load_map(path)
        ((s, g, _),) = random_tasks(grid, 1, np.random.default_rng([2, i]))
        tasks.append((grid, s, g))
    figures: dict[str, dict[str, float]] = {}
    for backend in ("onnx", "torch"):
        for size in (128, 256):
            per_map: dict[bool, list[float]] = {False: [], True: []}
            for grid, s, g in tasks:
                times: dict[bool, list[float]] = {False: [], True: []}
                for tta in (False, True):  # warm-up, untimed
                    GuidanceMap.from_model(
                        grid, s, g, repair=False, backend=backend, input_size=size, tta=tta
                    )
                for _ in range(args.repeats):
                    for tta in (False, True):
                        gm = GuidanceMap.from_model(
                            grid, s, g, repair=False, backend=backend, input_size=size, tta=tta
                        )
                        times[tta].append(gm.info.inference_time_s * 1e3)
                for tta in (False, True):
                    per_map[tta].append(float(np.median(times[tta])))
            key = f"{backend}/{size}"
            figures[key] = {
                "plain_ms": float(np.median(per_map[False])),
                "tta_ms": float(np.median(per_map[True])),
            }
            figures[key]["ratio"] = figures[key]["tta_ms"] / figures[key]["plain_ms"]
            print(
                f"{key:10s} plain {figures[key]['plain_ms']:6.1f} ms  tta {figures[key]['tta_ms']:6.1f}"
                f" ms  ({figures[key]['ratio']:.1f}x)",
                flush=True,
            )
    write_result(
        args.out,
        {
            "command": "python -m benchmarks.studies.tta_speed " + " ".join(argv or sys.argv[1:]),
            "commit": git_commit(Path(__file__).resolve().parents[2]),
            "cpu": cpu_model(),
            "cpu_count": os.cpu_count(),
            "maps": [f"{p.parent.name}/{p.name}" for p in files],
            "repeats": args.repeats,
            "figures": figures,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
