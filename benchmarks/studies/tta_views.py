"""Which views should test-time augmentation average? Accuracy per set of views.

``python -m benchmarks.studies.tta_views CKPT --data DIR [--split train] [--out FILE]``

For every scenario of the split the generator is run once on each of the eight symmetric
views of the task (:data:`nets.tta.D8`), each map is turned back, and these view sets are
scored (mIoU / mDice / connectivity, :class:`nets.training.metrics.MetricAccumulator`):

* ``identity``: the network as it is;
* ``mirror2``: identity and the left-right mirror;
* ``transpose2``: identity and a mirror about a diagonal;
* ``halfturn4``: the four views that keep a non-square input's shape
  (:data:`nets.tta.SHAPE_KEEPING`: identity, both mirrors, the half-turn);
* ``turns4``: the four rotations;
* ``d8``: all eight (what ``tta=True`` uses on square inputs).

Run on validation data (``val16k``) to choose; the result file records the figures. Square
datasets only (every scenario of a ``datagen`` dataset has the same size).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from benchmarks.probe_io import (
    ProbeInputError,
    add_scoring_options,
    git_commit,
    open_models_and_split,
    write_result,
)

SETS: dict[str, tuple[tuple[int, bool], ...]] = {
    "identity": ((0, False),),
    "mirror2": ((0, False), (0, True)),
    "transpose2": ((0, False), (1, True)),
    "halfturn4": ((0, False), (2, False), (0, True), (2, True)),
    "turns4": ((0, False), (1, False), (2, False), (3, False)),
    "d8": tuple((k, m) for m in (False, True) for k in range(4)),
}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.tta_views",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("checkpoint", type=Path, help="generator checkpoint (.pt)")
    add_scoring_options(ap, "benchmarks/results/tta_views.json")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        (model,), dataset = open_models_and_split(
            [args.checkpoint], args.data, args.split, args.batch_size, return_points=True
        )
    except ProbeInputError as exc:
        print(f"tta_views: error: {exc}", file=sys.stderr)
        return 2
    import torch
    from torch.utils.data import DataLoader

    from nets.models import to_model_input
    from nets.training.metrics import MetricAccumulator
    from nets.tta import D8, forward_view, inverse_view

    accs = {name: MetricAccumulator() for name in SETS}
    with torch.inference_mode():
        for x, y, start, goal in DataLoader(dataset, batch_size=args.batch_size):
            xin = to_model_input(x, model.input_kind).numpy()
            maps = {}
            for v in D8:
                out = model(torch.from_numpy(np.ascontiguousarray(forward_view(xin, v))))
                maps[v] = inverse_view(out.numpy(), v)
            for name, views in SETS.items():
                mean = np.mean([maps[v] for v in views], axis=0).astype(np.float32)
                accs[name].update(torch.from_numpy(mean), y, start, goal)
    rows = {}
    for name, acc in accs.items():
        r = acc.compute()
        rows[name] = {k: float(r[k]) for k in ("miou", "mdice", "connectivity")}
        print(f"{name:11s} " + " ".join(f"{k} {v:.4f}" for k, v in rows[name].items()))
    write_result(
        args.out,
        {
            "command": "python -m benchmarks.studies.tta_views " + " ".join(argv or sys.argv[1:]),
            "commit": git_commit(Path(__file__).resolve().parents[2]),
            "checkpoint": str(args.checkpoint),
            "data": str(args.data),
            "split": args.split,
            "n": len(dataset),
            "sets": {k: [list(v) for v in vs] for k, vs in SETS.items()},
            "figures": rows,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
