"""Native resolution vs the fixed 128-cell input: which input size should the network see?

The network is fully convolutional, so it can run on a map at the map's own resolution
(padded to multiples of 16) instead of a map scaled onto the 128 x 128 square it was trained
on. This script scores one or more generators both ways on evaluation datasets whose ground
truth is at the datasets' own resolution (``lwplan-eval-net``'s ``evaluate_accuracy``: each
prediction is brought back to the dataset's grid and scored there), so the two ways are
compared on the same ground truth.

Datasets (not committed; remake them with)::

    lwplan-datagen --out data/eval_mp201 --maps ../shared/data/mp_validation --tasks-per-map 2 \\
        --split test --size 201 --workers 1 --seed 0
    lwplan-datagen --out data/eval_gen64 --count 160 --size 64 --split test --workers 1 --seed 5

The MP maps are 201 x 201 cells (so ``--size 201`` is their own resolution); the generated
64-cell maps are the project's five scene families drawn at half the training size.

Usage::

    python -m benchmarks.studies.native_resolution --data data/eval_mp201 data/eval_gen64 \\
        --model shipped=lwplan_ompl/data/models/default.pt [--model new=runs/x/best.pt]

Result: ``benchmarks/results/native_resolution.json`` (per model, dataset and input mode:
mIoU, mDice, connectivity, n).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from benchmarks.probe_io import cpu_model, git_commit, probe_parser, write_result
from nets.checkpoint import CheckpointError, load_generator
from nets.training.evaluate import evaluate_accuracy
from nets.training.shards import ScenarioDataset, ShardError

ROOT = Path(__file__).resolve().parents[2]
#: (label, input_size, native): the fixed training-size square, and native with two limits.
MODES = (("fixed-128", 128, False), ("native-128", 128, True), ("native-256", 256, True))


def main(argv: Sequence[str] | None = None) -> int:
    """Score every --model on every --data in every input mode; write the JSON result."""
    ap = probe_parser(
        "python -m benchmarks.studies.native_resolution",
        __doc__.split("\n\n")[0],
        "benchmarks/results/native_resolution.json",
    )
    ap.add_argument("--data", nargs="+", required=True, help="evaluation dataset folders")
    ap.add_argument(
        "--model",
        action="append",
        required=True,
        metavar="LABEL=CKPT",
        help="a generator to score (repeatable)",
    )
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    args = ap.parse_args(argv)
    models, paths = {}, {}
    for spec in args.model:
        label, sep, path = spec.partition("=")
        if not sep or not label:
            print(f"native_resolution: error: --model {spec!r} is not LABEL=CKPT", file=sys.stderr)
            return 2
        try:
            models[label], paths[label] = load_generator(path)[0], path
        except CheckpointError as exc:
            print(f"native_resolution: error: {exc}", file=sys.stderr)
            return 2
    try:
        sets = {Path(d).name: ScenarioDataset(d, "test", return_points=True) for d in args.data}
    except ShardError as exc:
        print(f"native_resolution: error: {exc}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    t0 = time.time()
    rows = []
    for label, model in models.items():
        for name, ds in sets.items():
            for mode, size, native in MODES:
                m = evaluate_accuracy(model, ds, input_size=size, native=native)
                row = {"model": label, "data": name, "grid": list(ds.size), "mode": mode}
                row.update({k: round(float(m[k]), 4) for k in ("miou", "mdice", "connectivity")})
                row["n"] = int(m["n"])
                rows.append(row)
                print(
                    f"{label:>10} {name:>12} {mode:>10}  mIoU {row['miou']:.3f}  "
                    f"mDice {row['mdice']:.3f}  conn {row['connectivity']:.3f}  n {row['n']}",
                    flush=True,
                )
    result = {
        "benchmark": "native_resolution",
        "command": "python -m benchmarks.studies.native_resolution "
        + " ".join(argv or sys.argv[1:]),
        "commit": git_commit(ROOT),
        "machine": {"cpu": cpu_model(), "torch_threads": args.threads},
        "wall_s": round(time.time() - t0, 1),
        "models": paths,
        "rows": rows,
    }
    write_result(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
