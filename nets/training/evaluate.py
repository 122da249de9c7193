"""``lwplan-eval-net``: accuracy, size and speed of a trained generator vs. UNet.

Usage::

    lwplan-eval-net [CKPT] [--data DIR] [--split train|val|test] [--val-fraction 0.1]
                    [--max N] [--json] [--repeats 30] [--warmup 5] [--threads 2]
                    [--baseline CKPT] [--input-size 128] [--native] [--tta]

For the generator in ``CKPT`` (default: the shipped model
``lwplan_ompl/data/models/default.pt`` of this repository) it reports

* ``miou``, ``mdice``, ``connectivity`` on a dataset split (``--data``; see
  :mod:`nets.training.metrics` for the definitions; ``null`` without ``--data``), each
  prediction made as the run-time plugin makes it (``--input-size``, ``--native``) and scored
  on the dataset's own grid; ``per_family`` (and, for a dataset made from map files,
  ``per_map``): the same three figures and ``n`` per scene family (map file), with
  ``worst_family`` (``worst_map``), the one of lowest mIoU;
* ``params`` and ``gflops_128`` (``FlopCounterMode``, 2 FLOPs per multiply-add, one
  128x128 forward; see :mod:`nets.training.flops`) and ``gmacs_128``;
* ``cpu_ms_128`` / ``cpu_ms_256``: CPU latency in milliseconds, batch 1,
  ``torch.inference_mode``, channels-last, BatchNorm folded and the stem merged (as the
  run-time plugin loads a ``.pt``; the UNet baseline's BatchNorm likewise), median of ``--repeats`` runs after
  ``--warmup`` runs, with ``torch.set_num_threads(--threads)`` (reported as
  ``cpu_threads``);
* ``cuda_ms_128`` / ``cuda_ms_256`` when a CUDA GPU is present (synchronised timing);
* ``views``: 1, or with ``--tta`` 8: accuracy is then that of the mean map over each task's
  symmetric views (:mod:`nets.tta`) and the latencies are those of a batch of 8 (the
  baseline stays at 1); ``tta`` records the flag;

and the same keys under ``baseline`` for the original UNet: latency, params and FLOPs
always (from a freshly built UNet, or from the ``--baseline`` checkpoint's
architecture), accuracy only when ``--baseline CKPT`` is given. ``--json`` prints one
JSON object; otherwise a small table. Bad input: one line on stderr, exit code 2.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from nets.checkpoint import CheckpointError, load_generator
from nets.cliargs import OneLineParser, UsageError
from nets.input_limit import input_size_problem
from nets.models import UNet, to_model_input
from nets.models.fuse import fold_for_inference
from nets.resize import DEFAULT_INPUT_SIZE, network_shape, prepare_input, restore_output
from nets.training.flops import model_cost
from nets.training.metrics import MetricAccumulator
from nets.training.shards import (
    FAMILIES,
    ScenarioDataset,
    ShardError,
    has_split,
    held_out_maps,
    read_manifest,
)
from nets.tta import D8, predict_tta

#: The shipped default model, relative to the repository root.
DEFAULT_MODEL: Path = Path(__file__).resolve().parents[2] / "lwplan_ompl/data/models/default.pt"

PROG = "lwplan-eval-net"


def evaluate_accuracy(
    model: nn.Module,
    dataset: ScenarioDataset,
    device: torch.device | str = "cpu",
    batch_size: int = 16,
    workers: int = 0,
    input_size: int = DEFAULT_INPUT_SIZE,
    native: bool = False,
    groups: dict[str, Sequence[str]] | None = None,
    tta: bool = False,
) -> dict[str, Any]:
    """mIoU, mDice and connectivity of ``model`` on ``dataset``.

    Each scenario goes to the network as the run-time plugin sends it
    (:func:`nets.resize.prepare_input` with ``input_size`` and ``native``) and the prediction
    comes back to the dataset's grid (:func:`nets.resize.restore_output`), where it is scored
    against the ground truth. When that is the identity (a square dataset of ``input_size``
    cells, or native with sides that are multiples of 16 and at most ``input_size``: the
    training case) the scenarios go in batches.

    Args:
        model: generator (its train/eval mode is restored afterwards).
        dataset: a :class:`ScenarioDataset` built with ``encoding="dual"`` and
            ``return_points=True``.
        device: where to run the model.
        batch_size: evaluation batch size.
        workers: DataLoader worker processes.
        input_size: fixed: the side of the square input; native: the largest longer side
            kept at its own resolution; cells, a multiple of 16.
        native: native-resolution mode (see :mod:`nets.resize`).
        groups: optional labellings of the scenarios, one label per scenario in dataset
            order (e.g. :func:`scenario_groups`); each adds ``"per_<name>"``: the same
            figures per label.
        tta: score the mean map over the task's symmetric views (:mod:`nets.tta`), as the
            run-time plugin's ``tta=True`` makes it.

    Returns:
        ``{"miou", "mdice", "connectivity", "n"}`` (NaN for an empty dataset), plus
        ``"per_<name>": {label: {"miou", "mdice", "connectivity", "n"}}`` per group.
    """
    from torch.utils.data import DataLoader

    from nets.processes import loader_worker_init

    device = torch.device(device)
    h, w = dataset.size
    identity = network_shape((h, w), input_size, native) == (h, w, h, w)
    was_training = model.training
    model.eval()
    acc = MetricAccumulator()
    loader = DataLoader(
        dataset,
        batch_size=batch_size if identity else 1,
        shuffle=False,
        num_workers=workers,
        worker_init_fn=loader_worker_init if workers > 0 else None,
    )

    def run_np(a: np.ndarray) -> np.ndarray:
        return model(torch.from_numpy(a).to(device)).cpu().numpy()

    try:
        with torch.inference_mode():
            for x, y, start, goal in loader:
                if identity:
                    xin = to_model_input(x.to(device), model.input_kind)
                    if tta:
                        pred = torch.from_numpy(predict_tta(run_np, xin.cpu().numpy()))
                    else:
                        pred = model(xin)
                else:
                    inp = prepare_input(
                        x[0, 0].numpy() > 0.5,
                        start[0].tolist(),
                        goal[0].tolist(),
                        input_size,
                        model.input_kind,
                        native,
                    )
                    out = predict_tta(run_np, inp.x) if tta else run_np(inp.x)
                    pred = torch.from_numpy(restore_output(out, inp))[None, None]
                acc.update(pred, y, start, goal)
    finally:
        model.train(was_training)
    result: dict[str, Any] = dict(acc.compute())
    for name, labels in (groups or {}).items():
        result[f"per_{name}"] = acc.by_group(labels)
    return result


def scenario_groups(dataset: ScenarioDataset) -> dict[str, list[str]]:
    """Each scenario's family name (``"family"``) and, for a dataset made from map files
    (``lwplan-datagen --maps``), its map file (``"map"``), in dataset order: the breakdowns
    ``lwplan-eval-net`` reports, so a user sees the worst family or map, not just the mean."""
    manifest = dataset.manifest
    families = list(manifest.get("families") or FAMILIES)
    files = manifest.get("map_files")
    out: dict[str, list[str]] = {"family": []}
    if files:
        out["map"] = []
    for i in range(len(dataset)):
        rec = dataset.record(i)
        out["family"].append(families[int(rec["family"])])
        if files:
            out["map"].append(str(files[int(rec["map_id"])]))
    return out


def worst(per_group: dict[str, dict[str, float]]) -> str | None:
    """The label with the lowest mIoU (ties: the first in sorted order)."""
    return min(per_group, key=lambda k: (per_group[k]["miou"], k)) if per_group else None


def measure_latency(
    model: nn.Module,
    size: int,
    device: torch.device | str = "cpu",
    repeats: int = 30,
    warmup: int = 5,
    batch: int = 1,
) -> float:
    """Median inference latency of one batch (of 1 by default) in milliseconds.

    Args:
        model: generator with ``in_channels``.
        size: input height = width.
        device: ``"cpu"`` (model and input channels-last) or a CUDA device.
        repeats: timed runs.
        warmup: untimed runs first.
        batch: inputs per pass (8: the test-time augmentation's views of one task).

    Returns:
        Median latency in ms.
    """
    device = torch.device(device)
    layout = torch.channels_last
    model = model.to(device=device, memory_format=layout).eval()
    x = torch.rand(batch, model.in_channels, size, size, device=device).to(memory_format=layout)
    cuda = device.type == "cuda"
    times: list[float] = []
    with torch.inference_mode():
        for i in range(warmup + repeats):
            if cuda:
                torch.cuda.synchronize(device)
            t0 = time.perf_counter()
            model(x)
            if cuda:
                torch.cuda.synchronize(device)
            if i >= warmup:
                times.append((time.perf_counter() - t0) * 1e3)
    return float(statistics.median(times))


def profile_model(
    model: nn.Module,
    dataset: ScenarioDataset | None,
    *,
    repeats: int,
    warmup: int,
    batch_size: int,
    with_accuracy: bool = True,
    input_size: int = DEFAULT_INPUT_SIZE,
    native: bool = False,
    tta: bool = False,
) -> dict[str, Any]:
    """All figures of one model (see module docstring for the keys); with ``tta`` accuracy is
    that of the mean map over the symmetric views and latency that of their batch of 8."""
    out: dict[str, Any] = {"model": model.model_name, "input_kind": model.input_kind}
    acc_device = "cuda" if torch.cuda.is_available() else "cpu"
    if dataset is not None and with_accuracy:
        model.to(acc_device)
        groups = scenario_groups(dataset)
        metrics = evaluate_accuracy(
            model,
            dataset,
            acc_device,
            batch_size,
            input_size=input_size,
            native=native,
            groups=groups,
            tta=tta,
        )
        out.update({k: metrics[k] for k in ("miou", "mdice", "connectivity")})
        out["n"] = int(metrics["n"])
        for name in groups:
            out[f"per_{name}"] = metrics[f"per_{name}"]
            out[f"worst_{name}"] = worst(metrics[f"per_{name}"])
    else:
        out.update({"miou": None, "mdice": None, "connectivity": None, "n": 0})
    model.to("cpu")
    cost = model_cost(model, 128)
    out["params"] = int(cost["params"])
    out["gflops_128"] = cost["gflops"]
    out["gmacs_128"] = cost["gmacs"]
    # timed as the run-time plugin runs it: BatchNorm folded, the stem merged
    timed = copy.deepcopy(model).eval()
    fold_for_inference(timed)
    batch = len(D8) if tta else 1
    out["views"] = batch
    for size in (128, 256):
        out[f"cpu_ms_{size}"] = measure_latency(timed, size, "cpu", repeats, warmup, batch)
    if torch.cuda.is_available():
        for size in (128, 256):
            out[f"cuda_ms_{size}"] = measure_latency(timed, size, "cuda", repeats, warmup, batch)
    return out


def build_parser() -> argparse.ArgumentParser:
    """The ``lwplan-eval-net`` argument parser."""
    p = OneLineParser(
        prog=PROG,
        description="Evaluate a trained guidance-map generator (accuracy, size, CPU/GPU "
        "latency) next to the original-UNet baseline.",
    )
    p.add_argument(
        "checkpoint",
        nargs="?",
        default=None,
        help=f"generator checkpoint (.pt); default: the shipped model {DEFAULT_MODEL}",
    )
    p.add_argument(
        "--data",
        default=None,
        help="dataset directory (manifest.json + shards/); "
        "without it only size and latency are reported",
    )
    p.add_argument(
        "--split",
        default="test",
        choices=("train", "val", "test"),
        help="dataset split to score (default: test); val = the dataset's 'val' split, or "
        "when it has none the training maps lwplan-train holds out for validation "
        "(--val-fraction of them, by map, the same rule)",
    )
    p.add_argument(
        "--val-fraction",
        type=float,
        default=0.1,
        metavar="F",
        help="--split val on a dataset without a 'val' split: the share of training maps "
        "held out, as lwplan-train's --val-fraction (default: 0.1, its default)",
    )
    p.add_argument(
        "--max",
        type=int,
        default=None,
        metavar="N",
        help="score only the first N scenarios of the split",
    )
    p.add_argument(
        "--batch-size", type=int, default=16, help="batch size for the accuracy pass (default: 16)"
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=30,
        help="timed runs per latency figure; the median is reported (default: 30)",
    )
    p.add_argument(
        "--warmup", type=int, default=5, help="untimed warm-up runs before timing (default: 5)"
    )
    p.add_argument(
        "--threads",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="torch CPU threads for the CPU latency (default: min(2, CPUs))",
    )
    p.add_argument(
        "--baseline",
        default=None,
        metavar="CKPT",
        help="UNet baseline checkpoint; adds its accuracy (latency, params and "
        "FLOPs of a default UNet are always reported)",
    )
    p.add_argument(
        "--input-size",
        type=int,
        default=DEFAULT_INPUT_SIZE,
        metavar="N",
        help="how maps reach the network, as in the run-time plugin: scaled (up or down, "
        f"aspect kept) onto an N x N input (default: {DEFAULT_INPUT_SIZE}, the plugin's); "
        "predictions are scored on the dataset's grid",
    )
    p.add_argument(
        "--native",
        action="store_true",
        help="native resolution instead: maps whose longer side is at most N cells keep "
        "their own resolution (padded to multiples of 16), larger ones are shrunk to N",
    )
    p.add_argument(
        "--tta",
        action="store_true",
        help="test-time augmentation, as the plugin's tta=True: score the mean map over the "
        "eight symmetric views of each task (four for non-square native inputs) and time "
        "the model on their batch of 8 (the UNet baseline stays at batch 1)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    return p


def _fmt(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec)


def _table(result: dict[str, Any]) -> str:
    rows = [
        ("lwnet" if result["model"] == "lwnet" else result["model"], result),
        ("baseline " + result["baseline"]["model"], result["baseline"]),
    ]
    cols = [
        ("miou", ".3f"),
        ("mdice", ".3f"),
        ("connectivity", ".3f"),
        ("params", ",d"),
        ("gflops_128", ".3f"),
        ("cpu_ms_128", ".1f"),
        ("cpu_ms_256", ".1f"),
    ]
    if "cuda_ms_128" in result:
        cols += [("cuda_ms_128", ".2f"), ("cuda_ms_256", ".2f")]
    head = f"{'model':<16}" + "".join(f"{c:>14}" for c, _ in cols)
    lines = [head]
    for name, r in rows:
        lines.append(f"{name:<16}" + "".join(f"{_fmt(r.get(c), s):>14}" for c, s in cols))
    for group in ("family", "map"):
        per = result.get(f"per_{group}") or {}
        if group == "map" and len(per) > 12:
            lines.append(f"per map: {len(per)} maps in --json; worst {result['worst_map']}")
            continue
        width = max((len(label) for label in per), default=0)
        for label, r in per.items():
            figures = "".join(f"{_fmt(r.get(c), s):>14}" for c, s in cols[:3])
            lines.append(f"  {group} {label:<{width}}   {figures}   n={int(r['n'])}")
    lines.append(
        f"checkpoint {result['checkpoint']}; split {result['split']} (n={result['n']}); "
        f"CPU threads {result['cpu_threads']}; median of {result['repeats']} runs"
    )
    return "\n".join(lines)


def _scored_split(args: argparse.Namespace) -> ScenarioDataset:
    """The split ``--split`` names; ``val`` without a 'val' split: the held-out training maps."""
    data = args.data
    if args.split != "val" or has_split(read_manifest(Path(data)), "val"):
        return ScenarioDataset(data, args.split, return_points=True, limit=args.max)
    if not 0 < args.val_fraction < 1:
        raise UsageError("--val-fraction must be in (0, 1)")
    held = held_out_maps(ScenarioDataset(data, "train"), args.val_fraction)[1]
    return ScenarioDataset(data, "train", return_points=True, indices=held, limit=args.max)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate per parsed arguments; raises :class:`UsageError` on bad input."""
    for name in ("repeats", "batch_size", "threads"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1")
    if args.warmup < 0:
        raise UsageError("--warmup must be >= 0")
    if args.max is not None and args.max < 1:
        raise UsageError("--max must be >= 1")
    if args.input_size < 16 or args.input_size % 16:
        raise UsageError(f"--input-size must be a positive multiple of 16, got {args.input_size}")
    try:  # the run-time plugin's limit: a huge input is refused before any work
        problem = input_size_problem(args.input_size)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if problem:
        raise UsageError(problem)
    ckpt = Path(args.checkpoint) if args.checkpoint else DEFAULT_MODEL
    if args.checkpoint is None and not ckpt.is_file():
        raise UsageError(f"no checkpoint given and the default model {ckpt} does not exist yet")
    try:
        # unfolded: parameters are counted on the trained architecture (latency is timed
        # on a folded copy, see profile_model)
        model, info = load_generator(ckpt, fuse_bn=False)
        baseline_info: dict[str, Any] | None = None
        if args.baseline:
            baseline, baseline_info = load_generator(args.baseline, fuse_bn=False)
        else:
            baseline = UNet()
    except CheckpointError as exc:
        raise UsageError(str(exc)) from None
    dataset = None
    if args.data is not None:
        if not Path(args.data).is_dir():
            raise UsageError(f"data directory {args.data} does not exist")
        try:
            dataset = _scored_split(args)
        except ShardError as exc:
            raise UsageError(str(exc)) from None
        if len(dataset) == 0:
            raise UsageError(f"dataset {args.data} has no {args.split} scenarios")

    torch.set_num_threads(args.threads)
    kw = {
        "repeats": args.repeats,
        "warmup": args.warmup,
        "batch_size": args.batch_size,
        "input_size": args.input_size,
        "native": args.native,
    }
    result = profile_model(model, dataset, tta=args.tta, **kw)
    result.update(
        {
            "checkpoint": str(ckpt),
            "epoch": info.get("epoch"),
            "split": args.split,
            "input_size": args.input_size,
            "input_mode": "native" if args.native else "fixed",
            "cpu_threads": torch.get_num_threads(),
            "repeats": args.repeats,
            "tta": args.tta,
            "device_name": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        }
    )
    base = profile_model(baseline, dataset, with_accuracy=baseline_info is not None, **kw)
    base["checkpoint"] = baseline_info["path"] if baseline_info else None
    base["model_config"] = baseline.config.to_dict()
    result["baseline"] = base
    if base["cpu_ms_128"] > 0:
        result["cpu_ratio_128"] = result["cpu_ms_128"] / base["cpu_ms_128"]
        result["cpu_ratio_256"] = result["cpu_ms_256"] / base["cpu_ms_256"]
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit code (0 done, 2 bad input, a damaged shard or out
    of memory, one line; 130 interrupted)."""
    from nets.cliargs import OUT_OF_MEMORY

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        result = run(args)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{PROG}: error: {OUT_OF_MEMORY}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    if args.json:
        print(json.dumps(_clean(result), sort_keys=True))
    else:
        print(_table(result))
    return 0


def _clean(o: Any) -> Any:
    """Replace NaN/inf by ``None`` so that the output is strict JSON."""
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


if __name__ == "__main__":
    sys.exit(main())
