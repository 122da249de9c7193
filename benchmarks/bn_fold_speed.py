"""CPU latency of the generators with and without BatchNorm folded, side by side.

:func:`nets.checkpoint.load_generator` folds every BatchNorm into the convolution before it
(:mod:`nets.models.fuse`; PyTorch eager runs each BatchNorm as its own pass over the feature
map). This measures what that saves, batch 1, channels-last, ``torch.inference_mode``, at 128
and 256 cells, for the shipped model (``lwplan_ompl/data/models/default.pt``, or ``--checkpoint``)
and the default original UNet (freshly built; its BatchNorms fold the same way).

Each round times the plain and the folded model ``--calls`` times each, interleaved call by
call after ``--warmup`` calls each; the figure per round is the median of its calls, the
reported one the median over ``--rounds`` rounds, and the ratio folded / plain. The largest
output difference (probabilities) is recorded too. Run it with nothing else on the machine.

Run: ``python -m benchmarks.bn_fold_speed [--rounds 5] [--calls 30] [--threads 2]``; result in
``benchmarks/results/bn_fold_speed.json`` (atomic write).
"""

from __future__ import annotations

import argparse
import copy
import datetime
import os
import statistics
import sys
import time
from pathlib import Path

import torch
from torch import nn

from benchmarks.probe_io import cpu_model, git_commit, write_result
from nets.checkpoint import CheckpointError, load_generator
from nets.models import UNet
from nets.models.fuse import fuse_batchnorm

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CKPT = ROOT / "lwplan_ompl" / "data" / "models" / "default.pt"
OUT = ROOT / "benchmarks" / "results" / "bn_fold_speed.json"
SIZES = (128, 256)


def pair(model: nn.Module) -> tuple[nn.Module, nn.Module, int]:
    """``(plain, folded, BatchNorms folded)``, both eval mode and channels-last."""
    model = model.eval()
    folded = copy.deepcopy(model)
    n = fuse_batchnorm(folded)
    layout = torch.channels_last
    return model.to(memory_format=layout), folded.to(memory_format=layout), n


def time_round(plain: nn.Module, folded: nn.Module, size: int, calls: int, warmup: int) -> dict:
    """Median milliseconds per call of each model in one interleaved round."""
    x = torch.rand(1, plain.in_channels, size, size).to(memory_format=torch.channels_last)
    times: dict[str, list[float]] = {"plain": [], "folded": []}
    with torch.inference_mode():
        for _ in range(warmup):
            plain(x)
            folded(x)
        for _ in range(calls):
            for key, m in (("plain", plain), ("folded", folded)):
                t0 = time.perf_counter()
                m(x)
                times[key].append((time.perf_counter() - t0) * 1e3)
    return {k: statistics.median(v) for k, v in times.items()}


def max_difference(plain: nn.Module, folded: nn.Module, size: int) -> float:
    """Largest absolute difference of the two models' probabilities on one random input."""
    torch.manual_seed(0)
    x = torch.rand(1, plain.in_channels, size, size).to(memory_format=torch.channels_last)
    with torch.inference_mode():
        return float((plain(x) - folded(x)).abs().max())


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bn_fold_speed",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--checkpoint", type=Path, default=DEFAULT_CKPT, help="generator (default: shipped)"
    )
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--calls", type=int, default=30, help="timed calls per model per round")
    ap.add_argument("--warmup", type=int, default=5, help="untimed calls per model per round")
    ap.add_argument("--threads", type=int, default=2, help="torch.set_num_threads (default 2)")
    ap.add_argument("--out", type=Path, default=OUT, help=f"result file (default {OUT})")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for name in ("rounds", "calls", "threads"):
        if getattr(args, name) < 1:
            print(f"bn_fold_speed: --{name} must be >= 1", file=sys.stderr)
            return 2
    if args.warmup < 0:
        print("bn_fold_speed: --warmup must be >= 0", file=sys.stderr)
        return 2
    if not args.out.parent.is_dir():
        print(f"bn_fold_speed: --out folder {args.out.parent} does not exist", file=sys.stderr)
        return 2
    try:
        ours, _ = load_generator(args.checkpoint, channels_last=False, fuse_bn=False)
    except CheckpointError as exc:
        print(f"bn_fold_speed: {exc}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    models = {"shipped": ours, "unet": UNet()}
    result: dict = {
        "benchmark": "bn_fold_speed",
        "command": "python -m benchmarks.bn_fold_speed " + " ".join(argv or sys.argv[1:]),
        "commit": git_commit(ROOT),
        "date": datetime.date.today().isoformat(),
        "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "load_avg": os.getloadavg()},
        "settings": {
            "checkpoint": str(args.checkpoint),
            "rounds": args.rounds,
            "calls": args.calls,
            "warmup": args.warmup,
            "threads": torch.get_num_threads(),
        },
        "models": {},
    }
    for label, model in models.items():
        plain, folded, n = pair(model)
        entry: dict = {"bn_folded": n}
        for size in SIZES:
            rounds = [
                time_round(plain, folded, size, args.calls, args.warmup) for _ in range(args.rounds)
            ]
            p = statistics.median(r["plain"] for r in rounds)
            f = statistics.median(r["folded"] for r in rounds)
            entry[str(size)] = {
                "plain_ms": round(p, 2),
                "folded_ms": round(f, 2),
                "ratio": round(f / p, 3),
                "max_abs_difference": max_difference(plain, folded, size),
                "rounds": [{k: round(v, 2) for k, v in r.items()} for r in rounds],
            }
            print(f"{label} {size}: plain {p:.2f} ms, folded {f:.2f} ms ({f / p:.2f}x)")
        result["models"][label] = entry
    result["machine"]["load_avg_end"] = os.getloadavg()
    write_result(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
