"""CPU latency of the generators as loaded for inference, against the plain model, side by side.

:func:`nets.checkpoint.load_generator` folds every BatchNorm into the convolution before it
and merges LWNet's full-resolution first layers into one convolution
(:func:`nets.models.fuse.fold_for_inference`; PyTorch eager runs each BatchNorm as its own pass
over the feature map, and one-channel convolutions on slow paths). This measures what each step
saves, batch 1, channels-last, ``torch.inference_mode``, at 128 and 256 cells, for the shipped
model (``lwplan_ompl/data/models/default.pt``, or ``--checkpoint``) and the default original
UNet (freshly built; its BatchNorms fold the same way, it has no stem to merge). Variants:
``plain`` (as loaded before), ``bn`` (BatchNorm folded), ``full`` (also the stem merged).

Each round times the variants ``--calls`` times each (``--unet-calls`` for the UNet),
interleaved call by call after ``--warmup`` calls each, the order rotated from round to round
(a multiple of 3 rounds gives each of the shipped model's three variants each place); the figure per round is the median of
its calls, the reported one the median over ``--rounds`` rounds, with each variant's ratio to
``plain`` and its largest output difference (probabilities). Run it with nothing else on the
machine.

Run: ``python -m benchmarks.studies.bn_fold_speed [--rounds 5] [--calls 30] [--threads 2]``; result in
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
from nets.models.fuse import count_batchnorm, fold_for_inference, fuse_batchnorm

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CKPT = ROOT / "lwplan_ompl" / "data" / "models" / "default.pt"
OUT = ROOT / "benchmarks" / "results" / "bn_fold_speed.json"
SIZES = (128, 256)


def variants(model: nn.Module) -> dict[str, nn.Module]:
    """The model as loaded before this change (``plain``), with BatchNorm folded (``bn``),
    and as :func:`nets.checkpoint.load_generator` now gives it (``full``: BatchNorm folded and
    the stem merged; only for a generator with ``merge_stem``). All eval mode, channels-last."""
    model = model.eval()
    out = {"plain": model}
    bn = copy.deepcopy(model)
    fuse_batchnorm(bn)
    out["bn"] = bn
    if hasattr(model, "merge_stem"):
        full = copy.deepcopy(model)
        fold = fold_for_inference(full)
        if fold.stem_merged:
            out["full"] = full
    return {k: m.to(memory_format=torch.channels_last) for k, m in out.items()}


def time_round(models: dict[str, nn.Module], size: int, calls: int, warmup: int) -> dict:
    """Median milliseconds per call of each model in one round, interleaved call by call."""
    some = next(iter(models.values()))
    x = torch.rand(1, some.in_channels, size, size).to(memory_format=torch.channels_last)
    times: dict[str, list[float]] = {k: [] for k in models}
    with torch.inference_mode():
        for _ in range(warmup):
            for m in models.values():
                m(x)
        for _ in range(calls):
            for key, m in models.items():
                t0 = time.perf_counter()
                m(x)
                times[key].append((time.perf_counter() - t0) * 1e3)
    return {k: statistics.median(v) for k, v in times.items()}


def max_difference(plain: nn.Module, other: nn.Module, size: int) -> float:
    """Largest absolute difference of two models' probabilities on one random input."""
    torch.manual_seed(0)
    x = torch.rand(1, plain.in_channels, size, size).to(memory_format=torch.channels_last)
    with torch.inference_mode():
        return float((plain(x) - other(x)).abs().max())


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.bn_fold_speed",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--checkpoint", type=Path, default=DEFAULT_CKPT, help="generator (default: shipped)"
    )
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--calls", type=int, default=30, help="timed calls per model per round")
    ap.add_argument(
        "--unet-calls", type=int, default=10, help="timed calls per UNet variant per round"
    )
    ap.add_argument("--warmup", type=int, default=5, help="untimed calls per model per round")
    ap.add_argument("--threads", type=int, default=2, help="torch.set_num_threads (default 2)")
    ap.add_argument("--out", type=Path, default=OUT, help=f"result file (default {OUT})")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for name in ("rounds", "calls", "unet_calls", "threads"):
        if getattr(args, name) < 1:
            opt = name.replace("_", "-")
            print(f"bn_fold_speed: --{opt} must be >= 1", file=sys.stderr)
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
        "command": "python -m benchmarks.studies.bn_fold_speed " + " ".join(argv or sys.argv[1:]),
        "commit": git_commit(ROOT),
        "date": datetime.date.today().isoformat(),
        "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "load_avg": os.getloadavg()},
        "settings": {
            "checkpoint": str(args.checkpoint),
            "rounds": args.rounds,
            "calls": args.calls,
            "unet_calls": args.unet_calls,
            "warmup": args.warmup,
            "threads": torch.get_num_threads(),
        },
        "models": {},
    }
    for label, model in models.items():
        models_v = variants(model)
        calls = args.calls if label == "shipped" else args.unet_calls
        entry: dict = {"bn_folded": count_batchnorm(model), "variants": sorted(models_v)}
        for size in SIZES:
            rounds = []
            for r in range(args.rounds):
                # the variant timed right after another is slower by up to a tenth on this
                # CPU (seen in probes), so each round starts the order at a different variant
                keys = sorted(models_v)
                keys = keys[r % len(keys) :] + keys[: r % len(keys)]
                order = {k: models_v[k] for k in keys}
                rounds.append(time_round(order, size, calls, args.warmup))
            med = {k: statistics.median(r[k] for r in rounds) for k in models_v}
            fig: dict = {f"{k}_ms": round(v, 2) for k, v in med.items()}
            for k in models_v:
                if k != "plain":
                    fig[f"{k}_ratio"] = round(med[k] / med["plain"], 3)
                    fig[f"{k}_max_abs_difference"] = max_difference(
                        models_v["plain"], models_v[k], size
                    )
            fig["rounds"] = [{k: round(v, 2) for k, v in r.items()} for r in rounds]
            entry[str(size)] = fig
            line = ", ".join(f"{k} {v:.2f} ms" for k, v in med.items())
            print(f"{label} {size}: {line}")
        result["models"][label] = entry
    result["machine"]["load_avg_end"] = os.getloadavg()
    write_result(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
