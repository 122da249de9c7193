"""The paper's Table I, measured here: four segmentation baselines beside our network.

Usage::

    python -m benchmarks.table_one --data DIR [--runs runs/table1] [--shipped CKPT]
        [--checkpoint NAME=CKPT ...] [--models unet,resunet,nestunet,fastfcn,lwnet]
        [--sizes 128,256] [--threads 1] [--repeats 10] [--warmup 2] [--device auto|cpu|cuda]
        [--out benchmarks/results/table_one]
    python -m benchmarks.table_one train --data DIR [--runs runs/table1] [--budget 330]
        [--width 8] [--models ...] [--threads 1] [--seed 0]

J. Li et al., "Lightweight Neural Path Planning" (Table I) compare Orig-UNet, Res-UNet,
Nest-UNet and Fast-FCN (``nets.models``: ``unet``, ``resunet``, ``nestunet``, ``fastfcn``) with
their network (``lwnet``) on mIoU, mDice, GFLOPs, parameters and GPU and CPU inference time at
128 x 128 and 256 x 256. The table command measures, in one run:

* **full width** (the paper's sizes: baselines at ``base_channels`` 64, lwnet at its default,
  the shipped architecture): parameters; GFLOPs of one 128 x 128 forward pass counted with
  ``torch.utils.flop_counter.FlopCounterMode`` for every model alike (2 FLOPs per
  multiply-add of convolutions, transposed convolutions and matrix products; element-wise
  ops not counted; ``gmacs`` is half of it, the convention of thop/ptflops-style counters);
  CPU latency at each ``--sizes`` side, batch 1, ``--threads`` torch threads, BatchNorm
  folded and channels-last as the run-time plugin runs a ``.pt`` file, the median of
  ``--repeats`` passes after ``--warmup``; the models take turns pass by pass
  (round-robin), so that load changes on the machine hit them alike; CUDA latency likewise
  when a CUDA device is present (``--device auto``);
* **trained checkpoints** (``RUNS/<model>/best.pt`` from the ``train`` command, or
  ``--checkpoint NAME=CKPT``) and the shipped model (``--shipped``, default
  ``lwplan_ompl/data/models/default.pt``): mIoU, mDice and connectivity on the *test* split
  of ``--data`` (:func:`nets.training.evaluate.evaluate_accuracy`, threshold 0.5, as
  ``lwplan-eval-net``), each model scoring the split once; their own size and latency.

It writes ``OUT.json`` and ``OUT.md`` (the table with the paper's figures beside ours) and
prints the Markdown. The ``train`` command trains every model with ``lwplan-train`` at an
equal wall-time budget, ``--budget`` seconds of training steps each (validation not counted),
with ``lwplan-train``'s recipe without the GAN term (:func:`train_one`); baselines at
``--width`` (width-reduced, for a CPU), lwnet at its own width. A rerun resumes an interrupted
run at its last validation.

Bad input (an unknown model, a missing dataset or checkpoint, bad sizes, ``--device cuda``
without CUDA): one line on stderr, exit code 2.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from torch import nn

from nets.checkpoint import CheckpointError, load_generator
from nets.cliargs import OneLineParser, UsageError
from nets.fileio import atomic_write_json
from nets.models import BASELINES, GENERATORS
from nets.models.fuse import fold_for_inference
from nets.training.evaluate import DEFAULT_MODEL, evaluate_accuracy, scenario_groups
from nets.training.flops import model_cost
from nets.training.shards import ScenarioDataset, ShardError, read_manifest

PROG = "python -m benchmarks.table_one"

#: Rows in the paper's order, ours last.
ORDER: tuple[str, ...] = (*BASELINES, "lwnet")
#: The paper's names of the rows.
LABELS: dict[str, str] = {
    "unet": "Orig-UNet",
    "resunet": "Res-UNet",
    "nestunet": "Nest-UNet",
    "fastfcn": "Fast-FCN",
    "lwnet": "Ours (lwnet)",
}
#: Table I of the paper: mIoU, mDice, GFLOPs at 128, parameters (millions), inference
#: time in ms on an RTX 3090 and an i9-10940X CPU at 128 and 256.
PAPER: dict[str, dict[str, float]] = {
    "unet": dict(miou=0.57, mdice=0.72, gflops=16.15, params_m=34.17, gpu_128=4.0,
                 gpu_256=8.8, cpu_128=79.4, cpu_256=258.2),
    "resunet": dict(miou=0.61, mdice=0.75, gflops=17.17, params_m=44.67, gpu_128=4.1,
                    gpu_256=9.5, cpu_128=73.1, cpu_256=257.9),
    "nestunet": dict(miou=0.67, mdice=0.79, gflops=34.68, params_m=36.63, gpu_128=5.4,
                     gpu_256=18.5, cpu_128=118.6, cpu_256=476.7),
    "fastfcn": dict(miou=0.56, mdice=0.70, gflops=65.66, params_m=85.31, gpu_128=13.1,
                    gpu_256=16.9, cpu_128=80.2, cpu_256=262.0),
    "lwnet": dict(miou=0.72, mdice=0.82, gflops=3.22, params_m=4.42, gpu_128=4.5,
                  gpu_256=5.7, cpu_128=54.5, cpu_256=192.0),
}  # fmt: skip
DEFAULT_RUNS = Path("runs/table1")
DEFAULT_OUT = Path("benchmarks/results/table_one")
#: Width (``base_channels``) of the baselines trained on a CPU.
DEFAULT_WIDTH = 8
#: Training wall-time budget per model, seconds (training + validation epochs).
DEFAULT_BUDGET = 330.0
#: Share of the training maps held out for validation (by map), as ``lwplan-train``.
VAL_FRACTION = 0.1
#: Validations per training run (after every ``budget / VAL_POINTS`` seconds of training).
VAL_POINTS = 4


# ----------------------------------------------------------------------------- parsing


def _names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in GENERATORS]
    if unknown or not names:
        raise UsageError(
            f"unknown model {', '.join(unknown) or repr(text)}; registered: {', '.join(GENERATORS)}"
        )
    return names


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise UsageError(f"--sizes must be comma-separated integers, got {text!r}") from None
    if not sizes or any(s < 16 or s % 16 or s > 2048 for s in sizes):
        raise UsageError(f"--sizes must be multiples of 16 in 16..2048, got {text!r}")
    return sizes


def build_parser(train: bool) -> argparse.ArgumentParser:
    """The table command's parser, or the ``train`` command's."""
    p = OneLineParser(prog=f"{PROG} train" if train else PROG, description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, type=Path, help="lwplan-datagen dataset folder")
    p.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help="one run folder per model")
    p.add_argument("--models", default=",".join(ORDER), help="comma-separated registry names")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    if train:
        p.add_argument("--budget", type=float, default=DEFAULT_BUDGET, help="seconds per model")
        p.add_argument("--width", type=int, default=DEFAULT_WIDTH, help="baselines' width")
        p.add_argument("--seed", type=int, default=0)
        return p
    p.add_argument("--checkpoint", action="append", default=[], metavar="NAME=CKPT")
    p.add_argument("--shipped", type=Path, default=DEFAULT_MODEL, help="the shipped model")
    p.add_argument("--sizes", default="128,256", help="latency sides (default 128,256)")
    p.add_argument("--repeats", type=int, default=10, help="timed passes per figure")
    p.add_argument("--warmup", type=int, default=2, help="untimed passes first")
    p.add_argument("--batch-size", type=int, default=16, help="evaluation batch size")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto",
                   help="auto: CUDA latency too when a GPU is present")  # fmt: skip
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="OUT.json and OUT.md")
    return p


def _test_split(data: Path) -> ScenarioDataset:
    if not (data / "manifest.json").is_file():
        raise UsageError(f"--data {data}: no dataset there (manifest.json missing)")
    try:
        ds = ScenarioDataset(data, "test", return_points=True)
    except (ShardError, OSError, ValueError) as exc:
        raise UsageError(f"--data {data}: {exc}") from None
    if len(ds) == 0:
        raise UsageError(f"--data {data} has no test scenarios")
    return ds


# ----------------------------------------------------------------------------- training


def _log_rows(run: Path) -> list[dict[str, Any]]:
    log = run / "log.json"
    return json.loads(log.read_text())["history"] if log.is_file() else []


def training_record(run: Path) -> dict[str, Any]:
    """Steps, training seconds and the validation pick of the run in ``run``."""
    rows = _log_rows(run)
    if not rows:
        return {}
    best = max(reversed(rows), key=lambda r: r["val_miou"])  # ties: the latest, as saved
    last = rows[-1]
    return {
        "budget_s": last["budget_s"],
        "train_seconds": round(last["train_s"], 1),
        "steps": last["step"],
        "epochs": round(last["epochs"], 2),
        "best_step": best["step"],
        "best_val_miou": round(best["val_miou"], 4),
        "val_scenarios": last["val_n"],
    }


def _train_sets(data: Path) -> tuple[ScenarioDataset, ScenarioDataset]:
    """The training maps and the held-out validation maps (10 %, by map, as lwplan-train)."""
    from nets.training.shards import held_out_maps

    keep, held = held_out_maps(ScenarioDataset(data, "train"), VAL_FRACTION)
    train = ScenarioDataset(data, "train", indices=keep)
    val = ScenarioDataset(data, "train", indices=held, return_points=True)
    return train, val


def train_one(name: str, args: argparse.Namespace, train: ScenarioDataset,
              val: ScenarioDataset) -> dict[str, Any]:  # fmt: skip
    """Train ``name`` for ``args.budget`` seconds of training steps (validation not counted).

    The recipe of ``lwplan-train --lambda-gan 0``: Adam (lr 0.005, betas 0.5 / 0.999), batch
    16, ``100 * L1 + 10 * Dice``, a random dihedral symmetry per batch. Validation on the
    held-out maps after every quarter of the budget picks ``best.pt``; ``last.pt`` (weights,
    optimiser, clock) lets an interrupted run resume at its last validation.

    Returns:
        :func:`training_record` of the run.
    """
    from torch.utils.data import DataLoader

    from nets.checkpoint import save_checkpoint
    from nets.models import to_model_input
    from nets.training.loop import dihedral
    from nets.training.losses import GeneratorObjective, LossWeights

    run = args.runs / name
    run.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(args.seed)
    width = {"base_channels": args.width} if name in BASELINES else {}
    G = GENERATORS[name](**width)
    opt = torch.optim.Adam(G.parameters(), lr=0.005, betas=(0.5, 0.999))
    objective = GeneratorObjective(LossWeights(gan=0.0))
    history: list[dict[str, Any]] = []
    step, train_s = 0, 0.0
    if (run / "last.pt").is_file():
        state = torch.load(run / "last.pt", weights_only=True)
        G.load_state_dict(state["model"])
        opt.load_state_dict(state["optim"])
        step, train_s, history = int(state["step"]), float(state["train_s"]), _log_rows(run)
    rng = torch.Generator().manual_seed(args.seed * 1000 + len(history))
    loader = DataLoader(train, batch_size=16, shuffle=True, generator=rng, drop_last=False)
    checks = [args.budget * (i + 1) / VAL_POINTS for i in range(VAL_POINTS)]
    while len(history) < VAL_POINTS:
        due = checks[len(history)]
        G.train()
        t0 = time.perf_counter()
        for x, y in loader:
            k = int(torch.randint(8, (1,), generator=rng))
            x, y = dihedral(x, y, k)
            loss, _ = objective(G(to_model_input(x, G.input_kind)), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            now = time.perf_counter()
            train_s, t0 = train_s + (now - t0), now
            if train_s >= due:
                break
        if train_s < due:  # the epoch ended first: another one
            continue
        v = evaluate_accuracy(G, val, "cpu", 16)
        history.append({"step": step, "train_s": train_s, "epochs": step * 16 / len(train),
                        "budget_s": args.budget, "val_n": int(v["n"]),
                        "val_miou": v["miou"], "val_mdice": v["mdice"],
                        "val_connectivity": v["connectivity"]})  # fmt: skip
        if v["miou"] >= max(r["val_miou"] for r in history):
            save_checkpoint(run / "best.pt", G, metrics={k: v[k] for k in ("miou", "mdice")},
                            train_config={"budget_s": args.budget, "step": step})  # fmt: skip
        torch.save({"model": G.state_dict(), "optim": opt.state_dict(), "step": step,
                    "train_s": train_s}, run / "last.pt.tmp")  # fmt: skip
        os.replace(run / "last.pt.tmp", run / "last.pt")
        atomic_write_json(run / "log.json", {"model": name, "history": history})
        print(f"{name}: step {step}, {train_s:.0f} s, val mIoU {v['miou']:.4f}", flush=True)
    return training_record(run)


def train_all(args: argparse.Namespace) -> int:
    """The ``train`` command: each model in turn at the same wall-time budget."""
    names = _names(args.models)
    if not args.budget > 0 or not 1 <= args.width <= 256 or args.threads < 1:
        raise UsageError("--budget must be > 0, --width in 1..256, --threads >= 1")
    _test_split(args.data)
    torch.set_num_threads(args.threads)
    train, val = _train_sets(args.data)
    if len(train) == 0 or len(val) == 0:
        raise UsageError(f"--data {args.data}: too few training maps to hold some out")
    for name in names:
        print(f"{name}: {json.dumps(train_one(name, args, train, val))}", flush=True)
    return 0


# ----------------------------------------------------------------------------- measuring


def latencies(
    models: dict[str, nn.Module],
    sizes: Sequence[int],
    device: torch.device,
    repeats: int,
    warmup: int,
) -> dict[str, dict[int, float]]:
    """Median batch-1 latency in ms of each model at each side, the models taking turns.

    Args:
        models: generators, each timed as the run-time plugin runs it: BatchNorm folded (in
            place: afterwards they are inference-only) and channels-last.
        sizes: input sides, cells.
        device: CPU or a CUDA device (synchronised timing).
        repeats: timed passes per model and size.
        warmup: untimed passes per model and size first.

    Returns:
        ``{key: {size: ms}}``.
    """
    layout = torch.channels_last
    cuda = device.type == "cuda"
    ready = {}
    for key, m in models.items():
        m.eval()
        fold_for_inference(m)
        ready[key] = m.to(device=device, memory_format=layout)
    times: dict[tuple[str, int], list[float]] = {(k, s): [] for k in ready for s in sizes}
    with torch.inference_mode():
        for rep in range(warmup + repeats):
            for size in sizes:
                for key, m in ready.items():
                    x = torch.rand(1, m.in_channels, size, size, device=device)
                    x = x.to(memory_format=layout)
                    if cuda:
                        torch.cuda.synchronize(device)
                    t0 = time.perf_counter()
                    m(x)
                    if cuda:
                        torch.cuda.synchronize(device)
                    if rep >= warmup:
                        times[(key, size)].append((time.perf_counter() - t0) * 1e3)
    return {k: {s: round(statistics.median(times[(k, s)]), 2) for s in sizes} for k in ready}


def _cost(model: nn.Module) -> dict[str, Any]:
    """Config, parameters and FLOPs at 128 of a model (on the ``meta`` device: the same count
    as on real weights, without computing anything)."""
    if next(model.parameters()).device.type != "meta":
        model = copy.deepcopy(model).to("meta")
    c = model_cost(model, 128)
    return {
        "config": model.config.to_dict(),
        "params": int(c["params"]),
        "gflops_128": round(c["gflops"], 3),
        "gmacs_128": round(c["gmacs"], 3),
    }


def _load(path: Path, name: str | None) -> tuple[nn.Module, dict[str, Any]]:
    if not path.is_file():
        raise UsageError(f"checkpoint {path} does not exist")
    try:
        model, info = load_generator(path, fuse_bn=False, channels_last=False)
    except CheckpointError as exc:
        raise UsageError(str(exc)) from None
    if name is not None and info["model_name"] != name:
        raise UsageError(f"checkpoint {path} holds a {info['model_name']!r}, not a {name!r}")
    return model, info


def _accuracy(model: nn.Module, ds: ScenarioDataset, batch: int) -> dict[str, Any]:
    acc_device = "cuda" if torch.cuda.is_available() else "cpu"
    m = evaluate_accuracy(model.to(acc_device), ds, acc_device, batch,
                          groups={"family": scenario_groups(ds)["family"]})  # fmt: skip
    model.to("cpu")
    return {
        "miou": round(m["miou"], 4),
        "mdice": round(m["mdice"], 4),
        "connectivity": round(m["connectivity"], 4),
        "n": int(m["n"]),
        "per_family": {
            f: {k: round(v, 4) if isinstance(v, float) else v for k, v in d.items()}
            for f, d in m["per_family"].items()
        },
    }


def _targets(rows: dict[str, dict[str, Any]], shipped: dict[str, Any] | None) -> dict[str, Any]:
    """The paper's claim, tested: ours >= best baseline mIoU - 0.01 at <= 0.1x its parameters
    and <= 0.3x its CPU latency at 256 (full width)."""
    base = [n for n in BASELINES if n in rows and rows[n].get("trained")]
    if "lwnet" not in rows or not base:
        return {}
    best = max(base, key=lambda n: rows[n]["trained"]["miou"])
    ours, other = rows["lwnet"]["full_width"], rows[best]["full_width"]
    out: dict[str, Any] = {
        "best_baseline": best,
        "best_baseline_miou": rows[best]["trained"]["miou"],
        "params_ratio": round(ours["params"] / other["params"], 4),
        "cpu_256_ratio": (
            round(ours["cpu_ms_256"] / other["cpu_ms_256"], 4) if "cpu_ms_256" in ours else None
        ),
    }
    out["params_met"] = out["params_ratio"] <= 0.1
    out["cpu_256_met"] = out["cpu_256_ratio"] is not None and out["cpu_256_ratio"] <= 0.3
    for key, row in (("equal_budget", rows["lwnet"].get("trained")), ("shipped", shipped)):
        if row:
            out[f"miou_{key}"] = row["miou"]
            out[f"miou_{key}_met"] = row["miou"] >= out["best_baseline_miou"] - 0.01
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    """The table command; raises :class:`UsageError` on bad input."""
    names = _names(args.models)
    sizes = _sizes(args.sizes)
    for opt in ("threads", "repeats", "batch_size"):
        if getattr(args, opt) < 1:
            raise UsageError(f"--{opt.replace('_', '-')} must be >= 1")
    if args.warmup < 0:
        raise UsageError("--warmup must be >= 0")
    if args.device == "cuda" and not torch.cuda.is_available():
        raise UsageError("--device cuda: no CUDA device on this machine")
    given: dict[str, Path] = {}
    for item in args.checkpoint:
        name, sep, path = item.partition("=")
        if not sep:
            raise UsageError(f"--checkpoint wants NAME=CKPT, got {item!r}")
        _names(name)
        given[name] = Path(path)
    ds = _test_split(args.data)
    ckpts = {n: given.get(n, args.runs / n / "best.pt") for n in names}
    trained = {n: _load(p, n) for n, p in ckpts.items()}
    shipped = _load(args.shipped, "lwnet") if "lwnet" in names else None
    torch.set_num_threads(args.threads)

    rows: dict[str, dict[str, Any]] = {}
    timed: dict[str, nn.Module] = {}
    for n in names:
        with torch.device("meta"):
            cost = _cost(GENERATORS[n]())
        torch.manual_seed(0)
        timed[f"{n}/full"] = GENERATORS[n]()
        rows[n] = {"model": n, "label": LABELS.get(n, n), "paper": PAPER.get(n),
                   "full_width": cost}  # fmt: skip
    for n, (model, _) in trained.items():
        rows[n]["trained"] = {"checkpoint": str(ckpts[n]), **_cost(model),
                              "training": training_record(ckpts[n].parent)}  # fmt: skip
        timed[f"{n}/trained"] = model
    ship_row = None
    if shipped is not None:
        ship_row = {"checkpoint": str(args.shipped), **_cost(shipped[0])}
        timed["lwnet/shipped"] = shipped[0]
    # accuracy: the test split, once per model
    for n, (model, _) in trained.items():
        rows[n]["trained"].update(_accuracy(model, ds, args.batch_size))
    if ship_row is not None and shipped is not None:
        ship_row.update(_accuracy(shipped[0], ds, args.batch_size))

    devices = [torch.device("cpu")]
    if args.device != "cpu" and torch.cuda.is_available():
        devices.append(torch.device("cuda"))
    for dev in devices:
        ms = latencies(timed, sizes, dev, args.repeats, args.warmup)
        tag = "cpu" if dev.type == "cpu" else "cuda"
        for key, by_size in ms.items():
            n, kind = key.split("/")
            target = ship_row if kind == "shipped" else rows[n][
                "full_width" if kind == "full" else "trained"]  # fmt: skip
            assert target is not None
            target.update({f"{tag}_ms_{s}": v for s, v in by_size.items()})

    manifest = read_manifest(args.data)
    result: dict[str, Any] = {
        "benchmark": "table_one",
        "command": getattr(args, "command", PROG),
        "flops": "torch.utils.flop_counter.FlopCounterMode, 2 FLOPs per multiply-add of "
        "conv/transposed conv/matmul, one 128x128 forward, element-wise ops not counted; "
        "gmacs = gflops / 2",
        "latency": f"batch 1, BatchNorm folded, channels-last, median of {args.repeats} after "
        f"{args.warmup} warm-up passes, models round-robin in one run",
        "machine": {
            "cpu": _cpu_name(),
            "cores": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "torch": torch.__version__,
            "cuda": torch.cuda.get_device_name(0) if len(devices) > 1 else None,
            "load_avg_end": [round(v, 2) for v in os.getloadavg()],
        },
        "dataset": {
            "path": str(args.data),
            "size": manifest.get("size"),
            "seed": manifest.get("seed"),
            "runs": manifest.get("runs"),
            "counts": manifest.get("counts"),
            "test_scenarios": len(ds),
        },
        "rows": [rows[n] for n in names],
        "shipped": ship_row,
        "targets": _targets(rows, ship_row),
    }
    return result


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


# ----------------------------------------------------------------------------- output


def _f(v: Any, spec: str = ".3f") -> str:
    return "-" if v is None else format(v, spec)


def _params(n: int | None) -> str:
    return "-" if n is None else f"{n / 1e6:.2f} M"


def to_markdown(result: dict[str, Any]) -> str:
    """The Markdown tables of a :func:`run` result."""
    rows, ship = result["rows"], result["shipped"]
    sizes = sorted(int(k.rsplit("_", 1)[1]) for k in rows[0]["full_width"] if "cpu_ms_" in k)
    cuda = any("cuda_ms_" + str(s) in r["full_width"] for r in rows for s in sizes)
    lat = [f"CPU ms @{s}" for s in sizes] + ([f"GPU ms @{s}" for s in sizes] if cuda else [])
    head = ["Network", "Params", "GFLOPs @128", "GMACs @128", *lat,
            "paper: Params", "GFLOPs", "CPU ms @128", "CPU ms @256"]  # fmt: skip
    out = ["**Size and speed at full width** (the paper's sizes; this machine: "
           f"{result['machine']['cpu']}, {result['machine']['torch_threads']} torch thread(s)"
           + (f", GPU {result['machine']['cuda']}" if cuda else ", no GPU") + ")", "",
           "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]  # fmt: skip
    for r in rows:
        fw, p = r["full_width"], r["paper"] or {}
        cells = [r["label"], _params(fw["params"]), _f(fw["gflops_128"], ".2f"),
                 _f(fw["gmacs_128"], ".2f")]  # fmt: skip
        cells += [_f(fw.get(f"cpu_ms_{s}"), ".1f") for s in sizes]
        cells += [_f(fw.get(f"cuda_ms_{s}"), ".1f") for s in sizes] if cuda else []
        cells += [f"{p.get('params_m', '-')} M", _f(p.get("gflops"), ".2f"),
                  _f(p.get("cpu_128"), ".1f"), _f(p.get("cpu_256"), ".1f")]  # fmt: skip
        out.append("| " + " | ".join(cells) + " |")
    ds = result["dataset"]
    out += ["", f"**Accuracy on the test split** of `{ds['path']}` ({ds['test_scenarios']} "
            "scenarios; trained on CPU at an equal wall-time budget, baselines width-reduced)",
            "", "| Network | trained as | Params | CPU ms @256 | epochs | train s | mIoU | mDice "
            "| connectivity | paper: mIoU | mDice |", "|" + "---|" * 11]  # fmt: skip
    for r in rows:
        t, p = r.get("trained") or {}, r["paper"] or {}
        tr = t.get("training", {})
        width = t.get("config", {}).get("base_channels")
        what = f"width {width}" if width is not None else "own width"
        cells = [r["label"], what, _params(t.get("params")), _f(t.get("cpu_ms_256"), ".1f"),
                 str(tr.get("epochs", "-")), _f(tr.get("train_seconds"), ".0f"),
                 _f(t.get("miou")), _f(t.get("mdice")), _f(t.get("connectivity")),
                 _f(p.get("miou"), ".2f"), _f(p.get("mdice"), ".2f")]  # fmt: skip
        out.append("| " + " | ".join(cells) + " |")
    if ship:
        cells = ["Ours, shipped model", "own width, full training", _params(ship["params"]),
                 _f(ship.get("cpu_ms_256"), ".1f"), "-", "-", _f(ship["miou"]),
                 _f(ship["mdice"]), _f(ship["connectivity"]), "0.72", "0.82"]  # fmt: skip
        out.append("| " + " | ".join(cells) + " |")
    t = result["targets"]
    if t:

        def yes(ok: bool | None) -> str:
            return "met" if ok else "not met"

        out += ["", f"Targets (best baseline by mIoU: {LABELS.get(t['best_baseline'])}, "
                f"{t['best_baseline_miou']:.3f}): parameters {t['params_ratio']:.3f}x "
                f"(<= 0.1x: {yes(t['params_met'])}), CPU latency at 256 "
                f"{_f(t['cpu_256_ratio'])}x (<= 0.3x: {yes(t['cpu_256_met'])})"]  # fmt: skip
        for key, label in (("equal_budget", "equal budget"), ("shipped", "shipped model")):
            if f"miou_{key}" in t:
                out[-1] += (f"; mIoU {label} {t[f'miou_{key}']:.3f} (>= best - 0.01: "
                            f"{yes(t[f'miou_{key}_met'])})")  # fmt: skip
        out[-1] += "."
    return "\n".join(out) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    is_train = bool(argv) and argv[0] == "train"
    try:
        args = build_parser(is_train).parse_args(argv[1:] if is_train else argv)
        args.command = " ".join([PROG, *argv])
        if is_train:
            return train_all(args)
        result = run(args)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help, or an argparse error already reported in one line
        return int(exc.code or 0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out.with_suffix(".json"), result)
    md = to_markdown(result)
    args.out.with_suffix(".md").write_text(md)
    print(md, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
