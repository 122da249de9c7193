"""``lwplan-train``: pix2pix-style training of a guidance-map generator.

Usage::

    lwplan-train --data DIR --out RUNDIR [--model lwnet|unet] [--epochs 25]
                 [--batch-size 16] [--lr-g 0.005] [--lr-d 0.001]
                 [--lambda-gan 1] [--lambda-l1 100] [--lambda-dice 10]
                 [--device auto|cpu|cuda] [--precision auto|fp32|bf16] [--seed 0]
                 [--val-fraction 0.1] [--max-train N] [--max-val N]
                 [--workers 0] [--threads N] [--resume/--no-resume] [--force]
                 [--init-from CKPT] [--gan-mode bce|lsgan|hinge] [--d-every K]
                 [--label-smoothing S] [--instance-noise SIGMA] [--spectral-norm]
                 [--lambda-cldice W]

Training follows J. Li et al., "Lightweight Neural Path Planning" (Sec. III-C, IV-C):
Adam for generator (lr 0.005) and discriminator (lr 0.001), ``betas = (0.5, 0.999)`` as
in pix2pix; per batch one discriminator step (real pair vs. detached generated pair,
:class:`nets.training.losses.GANLoss`) then one generator step on
``lambda_gan * GAN + lambda_l1 * L1 + lambda_dice * Dice``
(:class:`nets.training.losses.GeneratorObjective`). ``--lambda-gan 0`` trains without a
discriminator. Targets are the dataset's binary ``mask``.

cGAN remedies (all off by default, so the paper's recipe is unchanged): ``--init-from``
(warm start the generator from an L1 + Dice run's ``best.pt``), a small ``--lambda-gan``,
``--gan-mode lsgan|hinge``, a lower ``--lr-d`` and ``--d-every K`` (D updates on every K-th
batch only), ``--label-smoothing`` (one-sided), ``--instance-noise`` (on the guidance map
D sees, decaying to 0), ``--spectral-norm`` (in D, without its batch norm); and
``--lambda-cldice`` adds the soft-skeleton clDice connectivity term to the generator's
objective. None of them has been trained to a shipped model yet.

Validation picks the epoch, never the test split: a dataset's ``val`` split when it has
one, else ``--val-fraction`` (default 10 %) of the *training maps*, held out by map
(:func:`nets.training.shards.split_by_map`: evenly spaced over the sorted map ids, so the same maps
in every run on that dataset; no map is in both parts). The test split is left for
``lwplan-eval-net``.

Speed: channels-last tensors; ``--precision bf16`` runs the forward passes under
``torch.autocast`` in bfloat16 (losses and optimiser state stay float32), on CPUs with
AVX512-BF16/AMX-BF16 and on CUDA devices that support it; ``auto`` (default) uses it on
such CPUs (0-19 % less CPU time per step than fp32 on this project's AMX-BF16 Xeon in
three interleaved runs, never more; same losses; ``benchmarks/results/train_speed.json``) and fp32 on CUDA until measured there; a
bf16 request on hardware without it falls back to float32 with one warning. On CUDA batches are pinned and copied
asynchronously.

Each epoch appends a row (losses, validation mIoU/mDice/connectivity) to
``RUNDIR/log.csv``, redraws ``RUNDIR/curves.png``, keeps ``RUNDIR/best.pt`` (best
validation mIoU; what gets shipped) and ``RUNDIR/last.pt`` (full resume state: weights,
optimisers, RNG states, history). ``RUNDIR/config.json`` holds the training
configuration (updated with the result at the end). All files are written atomically.

Resuming: rerunning the same command continues from ``last.pt`` (the end of the last
complete epoch). The shuffling order of epoch ``e`` is drawn from ``(seed, e)`` and RNG
states are restored, so a resumed run reproduces an uninterrupted one on the same
device and thread count. ``--epochs`` may be raised to extend a finished run; any other
configuration change needs ``--force`` (which starts over).

Bad input -- missing data directory or manifest, corrupt shard, epochs or batch size
< 1, unknown model, no validation split and ``--val-fraction 0``, ``--device cuda``
without CUDA, a RUNDIR that cannot be created or written (a file in its path, ``/proc``),
RUNDIR holding a different run -- prints one line on stderr and exits with code 2 before
anything is written.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import math
import os
import random
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from nets.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from nets.cliargs import OneLineParser
from nets.fileio import atomic_write_bytes, atomic_write_json, atomic_write_text
from nets.training.evaluate import evaluate_accuracy
from nets.training.factory import GENERATORS, define_D, define_G
from nets.training.losses import GAN_MODES, GANLoss, GeneratorObjective, LossWeights
from nets.training.seeding import seed_torch
from nets.training.shards import ScenarioDataset, ShardError, map_ids, read_manifest, split_by_map
from nets.training.step import (  # noqa: F401 (re-exported: the step's home is nets.training.step)
    Amp,
    DiscriminatorSchedule,
    _noisy,
    _set_requires_grad,
    cpu_has_bf16,
    resolve_precision,
    train_step,
)

PROG = "lwplan-train"

#: Configuration keys that may change between a run and its resumption.
RESUMABLE_KEYS: frozenset[str] = frozenset(
    {"epochs", "workers", "device", "data", "threads", "result", "progress", "precision"}
)

#: ``--precision`` choices.
PRECISIONS: tuple[str, ...] = ("auto", "fp32", "bf16")

#: Files a run owns inside RUNDIR.
RUN_FILES: tuple[str, ...] = ("last.pt", "best.pt", "log.csv", "curves.png", "config.json")

LOG_COLUMNS: tuple[str, ...] = (
    "epoch",
    "loss_d",
    "loss_g",
    "loss_gan",
    "loss_l1",
    "loss_dice",
    "loss_cldice",
    "val_miou",
    "val_mdice",
    "val_connectivity",
    "seconds",
    "sec_per_iter",
)


AUTO_PRECISION_NOTE = (
    "bf16 on CPUs that have it (0-19 %% less CPU time per step measured), else fp32"
)


class UsageError(Exception):
    """Bad input; reported as one line on stderr with exit code 2."""


class TrainingError(Exception):
    """Training failed (e.g. diverged); one line on stderr, exit code 1."""


class _Parser(OneLineParser):
    usage_error = UsageError


def build_parser() -> argparse.ArgumentParser:
    """The ``lwplan-train`` argument parser."""
    p = _Parser(
        prog=PROG,
        description="Train a guidance-map generator (pix2pix-style GAN with L1 + Dice) on "
        "a dataset written by the lwplan dataset generator.",
    )
    p.add_argument(
        "--data",
        required=True,
        metavar="DIR",
        help="dataset directory holding manifest.json and shards/",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="RUNDIR",
        help="run directory for log.csv, curves.png, best.pt, last.pt, config.json",
    )
    p.add_argument(
        "--model",
        default="lwnet",
        help="generator: lwnet (the paper's lightweight "
        "dual-input net, default) or unet (original UNet baseline)",
    )
    p.add_argument(
        "--unet-width",
        type=int,
        default=None,
        metavar="C",
        help="--model unet only: width of its first level (default 64, the original UNet's "
        "31 M parameters; 8 gives a width-reduced baseline of about 0.5 M that trains on a CPU)",
    )
    p.add_argument(
        "--epochs",
        type=int,
        default=25,
        help="number of epochs (default: 25, as in the paper); may be raised when resuming",
    )
    p.add_argument("--batch-size", type=int, default=16, help="batch size (default: 16)")
    p.add_argument(
        "--lr-g",
        type=float,
        default=0.005,
        help="generator Adam learning rate (default: 0.005, the paper's)",
    )
    p.add_argument(
        "--lr-d",
        type=float,
        default=0.001,
        help="discriminator Adam learning rate (default: 0.001, the paper's)",
    )
    p.add_argument(
        "--lr-schedule",
        choices=("constant", "cosine"),
        default="constant",
        help="learning rates over the run: constant (default, the paper's) or cosine (both "
        "decay step by step from --lr-g/--lr-d to 0 at the end of --epochs; suits a short "
        "fine-tuning run; raising --epochs on resume stretches the rest of the curve)",
    )
    p.add_argument(
        "--beta1",
        type=float,
        default=0.5,
        help="Adam beta1 for both networks (default: 0.5, as in pix2pix)",
    )
    p.add_argument(
        "--lambda-gan",
        type=float,
        default=LossWeights.gan,
        help=f"weight of the adversarial loss (default: {LossWeights.gan}); "
        "0 trains without a discriminator",
    )
    p.add_argument(
        "--lambda-l1",
        type=float,
        default=LossWeights.l1,
        help=f"weight of the L1 loss (default: {LossWeights.l1}, as in pix2pix)",
    )
    p.add_argument(
        "--gan-mode",
        default="bce",
        choices=GAN_MODES,
        help="adversarial loss: bce (the paper's, default), lsgan (least squares) or hinge",
    )
    p.add_argument(
        "--d-every",
        type=int,
        default=1,
        metavar="K",
        help="update the discriminator on every K-th batch only (default: 1 = every batch)",
    )
    p.add_argument(
        "--label-smoothing",
        type=float,
        default=0.0,
        metavar="S",
        help="one-sided label smoothing: D's target for real pairs is 1 - S (bce, lsgan; "
        "default: 0)",
    )
    p.add_argument(
        "--instance-noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="Gaussian noise of this standard deviation added to the guidance map D sees "
        "(real and generated), decaying linearly to 0 over the epochs (default: 0)",
    )
    p.add_argument(
        "--spectral-norm",
        action="store_true",
        help="spectral normalisation in the discriminator's convolutions (with no batch norm in D)",
    )
    p.add_argument(
        "--init-from",
        default=None,
        metavar="CKPT",
        help="warm start: the generator's weights from this checkpoint (e.g. the best.pt of "
        "an L1 + Dice run) before the first epoch; its model must match --model",
    )
    p.add_argument(
        "--lambda-cldice",
        type=float,
        default=0.0,
        help="weight of the clDice (soft-skeleton) connectivity loss (default: 0 = off)",
    )
    p.add_argument(
        "--augment",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="random rotations by quarter turns and flips of each batch (map, points "
        "and target together; default on)",
    )
    p.add_argument(
        "--lambda-dice",
        type=float,
        default=LossWeights.dice,
        help=f"weight of the soft Dice loss (default: {LossWeights.dice})",
    )
    p.add_argument(
        "--device",
        default="auto",
        choices=("auto", "cpu", "cuda"),
        help="where to train: auto = cuda if available, else cpu (default: auto)",
    )
    p.add_argument(
        "--precision",
        default="auto",
        choices=PRECISIONS,
        help="fp32, or bf16 = forward passes under torch.autocast in bfloat16 (CPUs with "
        "AVX512-BF16/AMX-BF16, CUDA devices with bf16); auto (default) = "
        f"{AUTO_PRECISION_NOTE}; bf16 without hardware support falls back to fp32 with a warning",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument(
        "--val-fraction",
        type=float,
        default=0.1,
        metavar="F",
        help="when the dataset has no 'val' split: hold out this share of the training maps "
        "(by map, the same maps every run) to validate on and pick the best epoch "
        "(default: 0.1; 0 = refuse a dataset without a 'val' split)",
    )
    p.add_argument(
        "--max-train",
        type=int,
        default=None,
        metavar="N",
        help="use only the first N training scenarios",
    )
    p.add_argument(
        "--max-val",
        "--max-test",
        dest="max_val",
        type=int,
        default=None,
        metavar="N",
        help="validate on only the first N validation scenarios (--max-test: old name)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=0,
        help="DataLoader worker processes (default: 0 = load in the main process)",
    )
    p.add_argument(
        "--threads", type=int, default=0, help="torch CPU threads (default: 0 = torch's default)"
    )
    p.add_argument(
        "--resume",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="continue the run in RUNDIR from last.pt if there is one (default); "
        "--no-resume refuses to touch an existing run unless --force",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="discard an existing run in RUNDIR (even with a different "
        "configuration) and start over",
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="show a tqdm progress bar (default: only on a terminal)",
    )
    return p


# ----------------------------------------------------------------------------- helpers


def write_log(path: Path, history: list[dict[str, float]]) -> None:
    """Rewrite ``log.csv`` from the epoch history (atomic)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(LOG_COLUMNS), extrasaction="ignore")
    writer.writeheader()
    for row in history:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    atomic_write_text(path, buf.getvalue(), make_parents=True)


def plot_curves(path: Path, history: list[dict[str, float]]) -> None:
    """Draw loss and validation curves per epoch to ``path`` (PNG, atomic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [r["epoch"] for r in history]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for key, label in (
        ("loss_g", "G total"),
        ("loss_d", "D"),
        ("loss_gan", "G GAN"),
        ("loss_l1", "L1"),
        ("loss_dice", "Dice"),
    ):
        ax1.plot(ep, [r[key] for r in history], marker="o", label=label)
    ax1.set_yscale("symlog", linthresh=1e-2)
    ax1.set_xlabel("epoch")
    ax1.set_title("training losses (epoch means)")
    ax1.legend()
    for key, label in (
        ("val_miou", "mIoU"),
        ("val_mdice", "mDice"),
        ("val_connectivity", "connectivity"),
    ):
        ax2.plot(ep, [r[key] for r in history], marker="o", label=label)
    ax2.set_ylim(0, 1)
    ax2.set_xlabel("epoch")
    ax2.set_title("validation (held-out maps or val split)")
    ax2.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue(), make_parents=True)


def _rng_state() -> dict[str, Any]:
    np_state = np.random.get_state()
    state: dict[str, Any] = {
        "python": random.getstate(),
        "numpy": {
            "name": np_state[0],
            "keys": torch.from_numpy(np.asarray(np_state[1], dtype=np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    n = state["numpy"]
    np.random.set_state(
        (
            n["name"],
            n["keys"].numpy().astype(np.uint32),
            n["pos"],
            n["has_gauss"],
            n["cached_gaussian"],
        )
    )
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        with contextlib.suppress(RuntimeError):
            torch.cuda.set_rng_state_all(state["cuda"])


def _resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise UsageError("--device cuda requested but no CUDA device is available")
    return torch.device(name)


def check_out_dir(out: Path) -> None:
    """Refuse a RUNDIR that cannot be created or written, before any work.

    Finds the nearest existing directory on the path (a file there is an error), then
    creates and removes a temporary directory in it: the one test that also holds for root
    and for pseudo file systems such as ``/proc``. Leaves nothing behind.

    Raises:
        UsageError: one line naming the problem.
    """
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        if probe == out:
            raise UsageError(f"--out {out} exists and is not a directory")
        raise UsageError(f"--out {out}: {probe} is a file, not a directory")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".lwplan-train-probe-", dir=probe))
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise UsageError(f"--out {out}: cannot create a directory in {probe} ({why})") from None


def _identity(config: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in config.items() if k not in RESUMABLE_KEYS}


def _diff(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


class _EpochOrder:
    """Sampler: a permutation of ``range(n)`` drawn from ``(seed, epoch)``."""

    def __init__(self, n: int, seed: int) -> None:
        self.n, self.seed, self.epoch = n, seed, 0

    def __iter__(self) -> Any:
        rng = np.random.default_rng([self.seed, self.epoch])
        return iter(rng.permutation(self.n).tolist())

    def __len__(self) -> int:
        return self.n


def set_cosine_lr(opt: torch.optim.Optimizer, base: float, step: int, total: int) -> float:
    """Set ``opt``'s learning rate to the cosine schedule's value at ``step`` of ``total``.

    The rate follows ``base * (1 + cos(pi * step / total)) / 2``: ``base`` at step 0, 0 at the
    end. It is a function of the step alone, so a resumed run continues the same curve.

    Returns:
        The learning rate set.
    """
    lr = base * 0.5 * (1.0 + math.cos(math.pi * min(step, total) / max(total, 1)))
    for group in opt.param_groups:
        group["lr"] = lr
    return lr


def dihedral(x: torch.Tensor, y: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Apply symmetry ``k`` in 0..7 of the square's dihedral group to a batch.

    Map, points and target move together, so the task stays consistent (a start/goal disc is
    rotated with the map). Bits 0-1 give the number of quarter turns (square maps only),
    bit 2 a left-right flip.

    Args:
        x: (N, C, H, W) inputs; y: (N, 1, H, W) targets.
        k: which symmetry.
    """
    turns = k % 4 if x.shape[-1] == x.shape[-2] else 0
    if turns:
        x = torch.rot90(x, turns, dims=(2, 3))
        y = torch.rot90(y, turns, dims=(2, 3))
    if k & 4:
        x = torch.flip(x, dims=(3,))
        y = torch.flip(y, dims=(3,))
    return x, y


# ----------------------------------------------------------------------------- training


def _load_splits(
    data: Path, args: argparse.Namespace
) -> tuple[ScenarioDataset, ScenarioDataset, dict[str, Any]]:
    """The training and validation sets (see the module docstring) and how validation was
    chosen (for ``config.json``)."""
    try:
        manifest = read_manifest(data)
        has_val = any(e.get("split") == "val" for e in manifest.get("shards", []))
        full = ScenarioDataset(data, "train")
        if len(full) == 0:
            raise UsageError(f"dataset {data} has no train scenarios")
        h, w = full.size
        if h % 16 or w % 16:
            raise UsageError(f"dataset map size {h}x{w} is not divisible by 16")
        if has_val:
            keep, held = np.arange(len(full)), None
            val_set = ScenarioDataset(data, "val", return_points=True, limit=args.max_val)
            validation = {"split": "val", "maps_held_out": None}
        else:
            if args.val_fraction <= 0:
                raise UsageError(
                    f"dataset {data} has no 'val' split; use --val-fraction F (> 0) to hold "
                    "out F of its training maps for validation"
                )
            ids = map_ids(full)
            keep, held = split_by_map(ids, args.val_fraction)
            if len(held) == 0 or len(keep) == 0:
                raise UsageError(
                    f"dataset {data} has no 'val' split and only one training map: nothing "
                    "to hold out for validation"
                )
            val_set = ScenarioDataset(
                data, "train", return_points=True, indices=held, limit=args.max_val
            )
            validation = {
                "split": "train maps held out",
                "maps_held_out": int(len(np.unique(ids[held]))),
            }
        train_set = ScenarioDataset(data, "train", indices=keep, limit=args.max_train)
    except ShardError as exc:
        raise UsageError(str(exc)) from None
    if len(val_set) == 0:
        raise UsageError(f"dataset {data} has an empty 'val' split")
    return train_set, val_set, validation


def prepare(args: argparse.Namespace) -> dict[str, Any]:
    """Validate inputs and assemble everything needed; writes nothing."""
    if args.model not in GENERATORS:
        raise UsageError(f"unknown model {args.model!r}; expected one of {', '.join(GENERATORS)}")
    if args.epochs < 1:
        raise UsageError("--epochs must be >= 1")
    if args.batch_size < 1:
        raise UsageError("--batch-size must be >= 1")
    for name in ("lr_g", "lr_d"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            raise UsageError(f"--{name.replace('_', '-')} must be a positive number")
    if args.d_every < 1:
        raise UsageError("--d-every must be >= 1")
    if not (math.isfinite(args.label_smoothing) and 0 <= args.label_smoothing < 1):
        raise UsageError("--label-smoothing must be in [0, 1)")
    if not (math.isfinite(args.instance_noise) and args.instance_noise >= 0):
        raise UsageError("--instance-noise must be >= 0")
    for name in ("lambda_gan", "lambda_l1", "lambda_dice", "lambda_cldice"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v >= 0):
            raise UsageError(f"--{name.replace('_', '-')} must be >= 0")
    if not 0 <= args.beta1 < 1:
        raise UsageError("--beta1 must be in [0, 1)")
    if not (math.isfinite(args.val_fraction) and 0 <= args.val_fraction < 1):
        raise UsageError("--val-fraction must be in [0, 1)")
    for name in ("max_train", "max_val"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1")
    if args.workers < 0 or args.threads < 0:
        raise UsageError("--workers and --threads must be >= 0")
    if not 0 <= args.seed < 2**32:
        raise UsageError(f"--seed must be an integer in [0, 2^32), got {args.seed}")
    out = Path(args.out)
    check_out_dir(out)
    data = Path(args.data)
    if not data.is_dir():
        raise UsageError(f"data directory {data} does not exist")
    device = _resolve_device(args.device)
    train_set, val_set, validation = _load_splits(data, args)
    h, w = train_set.size

    if args.unet_width is not None and (args.model != "unet" or not 1 <= args.unet_width <= 256):
        raise UsageError("--unet-width needs --model unet and a width in 1..256")
    seed_torch(args.seed)
    G = define_G(
        args.model, **({} if args.unet_width is None else {"base_channels": args.unet_width})
    )
    D = define_D(**({"spectral_norm": True, "norm": "none"} if args.spectral_norm else {}))
    init_from = None
    if args.init_from is not None:
        init_from = str(Path(args.init_from).resolve())
        try:
            warm = load_checkpoint(args.init_from, map_location="cpu")
        except CheckpointError as exc:
            raise UsageError(f"--init-from: {exc}") from None
        if warm.get("model_name") != args.model or warm.get("model_config") != G.config.to_dict():
            raise UsageError(
                f"--init-from {args.init_from}: holds a {warm.get('model_name')!r} generator "
                f"with another configuration than --model {args.model}"
            )
        G.load_state_dict(warm["state_dict"])
    manifest = train_set.manifest
    config: dict[str, Any] = {
        "model": args.model,
        "model_config": G.config.to_dict(),
        "input_kind": G.input_kind,
        "disc_config": D.config.to_dict(),
        "epochs": args.epochs,
        "batch_size": args.batch_size,
        "lr_g": args.lr_g,
        "lr_d": args.lr_d,
        "lr_schedule": args.lr_schedule,
        "betas": [args.beta1, 0.999],
        "lambda_gan": args.lambda_gan,
        "lambda_l1": args.lambda_l1,
        "lambda_dice": args.lambda_dice,
        "lambda_cldice": args.lambda_cldice,
        "gan_mode": args.gan_mode,
        "d_every": args.d_every,
        "label_smoothing": args.label_smoothing,
        "instance_noise": args.instance_noise,
        "spectral_norm": args.spectral_norm,
        "init_from": init_from,
        "augment": args.augment,
        "dice_smooth": LossWeights.dice_smooth,
        "point_radius": train_set.point_radius,
        "target": "mask",
        "seed": args.seed,
        "max_train": args.max_train,
        "max_val": args.max_val,
        "val_fraction": args.val_fraction,
        "validation": validation,
        "dataset": {
            "generator_version": manifest.get("generator_version"),
            "seed": manifest.get("seed"),
            "size": [h, w],
            "runs": manifest.get("runs"),
            "n_train": len(train_set),
            "n_val": len(val_set),
        },
        "data": str(data.resolve()),
        "device": device.type,
        "precision": resolve_precision(args.precision, device, PROG),
        "workers": args.workers,
        "threads": args.threads,
    }

    resume_state = None
    has_run = out.is_dir() and any((out / f).exists() for f in RUN_FILES)
    if has_run and not args.force:
        if not args.resume:
            raise UsageError(
                f"{out} already holds a run; use --resume to continue it or --force to discard it"
            )
        old_path = out / "config.json"
        if old_path.is_file():
            try:
                old = json.loads(old_path.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError) as exc:
                raise UsageError(
                    f"{old_path}: unreadable ({exc}); use --force to start over"
                ) from None
            diff = _diff(_identity(old), _identity(config))
            if diff:
                raise UsageError(
                    f"{out} holds a run with a different configuration "
                    f"({', '.join(diff)}); use --force to discard it"
                )
        last = out / "last.pt"
        if last.is_file():
            try:
                resume_state = load_checkpoint(last, map_location="cpu")
            except CheckpointError as exc:
                raise UsageError(f"{exc}; use --force to start over") from None
            stored = resume_state.get("train_config") or {}
            diff = _diff(_identity(stored), _identity(config))
            if diff:
                raise UsageError(
                    f"{last} was trained with a different configuration "
                    f"({', '.join(diff)}); use --force to discard it"
                )
            extra = resume_state.get("extra") or {}
            for key in ("disc_state_dict", "opt_g", "opt_d", "rng", "history"):
                if key not in extra:
                    raise UsageError(
                        f"{last}: not a resumable checkpoint (no {key}); use --force to start over"
                    )
    return {
        "config": config,
        "G": G,
        "D": D,
        "train_set": train_set,
        "val_set": val_set,
        "device": device,
        "out": out,
        "resume": resume_state,
        "discard": has_run and args.force,
    }


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Run training per parsed arguments; returns the final config (with ``result``)."""
    from torch.utils.data import DataLoader
    from tqdm import tqdm

    ctx = prepare(args)
    config, G, D = ctx["config"], ctx["G"], ctx["D"]
    device, out = ctx["device"], ctx["out"]
    if args.threads:
        torch.set_num_threads(args.threads)

    fmt = torch.channels_last
    G.to(device=device, memory_format=fmt)
    D.to(device=device, memory_format=fmt)
    betas = (args.beta1, 0.999)
    opt_g = torch.optim.Adam(G.parameters(), lr=args.lr_g, betas=betas)
    opt_d = torch.optim.Adam(D.parameters(), lr=args.lr_d, betas=betas)
    weights = LossWeights(
        args.lambda_gan,
        args.lambda_l1,
        args.lambda_dice,
        cldice=args.lambda_cldice,
        gan_mode=args.gan_mode,
    )
    objective = GeneratorObjective(weights)
    gan_loss = GANLoss(real_label=1.0 - args.label_smoothing, mode=args.gan_mode)
    use_d = weights.gan > 0

    history: list[dict[str, float]] = []
    best_miou = -math.inf
    best_epoch = 0
    start_epoch = 0
    if ctx["discard"]:
        for f in RUN_FILES:
            with contextlib.suppress(FileNotFoundError):
                (out / f).unlink()
    state = ctx["resume"]
    if state is not None:
        extra = state["extra"]
        try:
            G.load_state_dict(state["state_dict"])
            D.load_state_dict(extra["disc_state_dict"])
            opt_g.load_state_dict(extra["opt_g"])
            opt_d.load_state_dict(extra["opt_d"])
        except (RuntimeError, ValueError, KeyError) as exc:
            raise UsageError(
                f"{out / 'last.pt'}: does not fit this configuration "
                f"({str(exc).splitlines()[0]}); use --force"
            ) from None
        _set_rng_state(extra["rng"])
        history = list(extra["history"])
        best_miou = float(extra.get("best_miou", -math.inf))
        best_epoch = int(extra.get("best_epoch", 0))
        start_epoch = int(state["epoch"])

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "config.json", config, make_parents=True)
    if history:
        write_log(out / "log.csv", history)

    train_set: ScenarioDataset = ctx["train_set"]
    order = _EpochOrder(len(train_set), args.seed)
    pin = device.type == "cuda"
    amp = Amp(device, config["precision"])
    loader = DataLoader(
        train_set,
        batch_size=args.batch_size,
        sampler=order,
        num_workers=args.workers,
        drop_last=False,
        pin_memory=pin,
        persistent_workers=args.workers > 0,
    )
    progress = args.progress if args.progress is not None else None

    if start_epoch >= args.epochs:
        print(f"{PROG}: {out} already completed {start_epoch} epochs (>= --epochs {args.epochs})")

    total_steps = args.epochs * len(loader)
    for epoch in range(start_epoch, args.epochs):
        order.epoch = epoch
        G.train()
        D.train()
        sums = dict.fromkeys(
            ("loss_d", "loss_g", "loss_gan", "loss_l1", "loss_dice", "loss_cldice"), 0.0
        )
        iters = 0
        t0 = time.perf_counter()
        bar = tqdm(
            loader,
            desc=f"epoch {epoch + 1}/{args.epochs}",
            leave=False,
            disable=None if progress is None else not progress,
            file=sys.stderr,
        )
        for x, y in bar:
            if args.lr_schedule == "cosine":
                set_cosine_lr(opt_g, args.lr_g, epoch * len(loader) + iters, total_steps)
                set_cosine_lr(opt_d, args.lr_d, epoch * len(loader) + iters, total_steps)
            if args.augment:
                x, y = dihedral(x, y, int(torch.randint(0, 8, (1,)).item()))
            x = x.to(device, non_blocking=pin).contiguous(memory_format=fmt)
            y = y.to(device, non_blocking=pin).contiguous(memory_format=fmt)
            schedule = DiscriminatorSchedule(
                update=iters % args.d_every == 0,
                noise=args.instance_noise * (1.0 - epoch / args.epochs),
            )
            loss_d, parts = train_step(
                G,
                D,
                opt_g,
                opt_d,
                x,
                y,
                objective,
                gan_loss,
                use_d=use_d,
                amp=amp,
                schedule=schedule,
            )
            if not (math.isfinite(parts["total"]) and math.isfinite(loss_d)):
                raise TrainingError(
                    f"training diverged (non-finite loss) in epoch {epoch + 1}; last.pt keeps "
                    f"epoch {epoch}; try a lower --lr-g"
                )
            sums["loss_d"] += loss_d
            sums["loss_g"] += parts["total"]
            sums["loss_gan"] += parts["gan"]
            sums["loss_l1"] += parts["l1"]
            sums["loss_dice"] += parts["dice"]
            sums["loss_cldice"] += parts["cldice"]
            iters += 1
            bar.set_postfix(g=f"{parts['total']:.3f}", d=f"{loss_d:.3f}")
        bar.close()
        train_seconds = time.perf_counter() - t0
        _set_requires_grad(D, True)
        val = evaluate_accuracy(G, ctx["val_set"], device, args.batch_size, args.workers)
        row: dict[str, float] = {"epoch": epoch + 1}
        row.update({k: v / max(iters, 1) for k, v in sums.items()})
        row.update(
            {
                "val_miou": val["miou"],
                "val_mdice": val["mdice"],
                "val_connectivity": val["connectivity"],
                "seconds": time.perf_counter() - t0,
                "sec_per_iter": train_seconds / max(iters, 1),
            }
        )
        history.append(row)
        metrics = {
            "miou": val["miou"],
            "mdice": val["mdice"],
            "connectivity": val["connectivity"],
            "n": int(val["n"]),
        }
        if val["miou"] > best_miou:
            best_miou, best_epoch = val["miou"], epoch + 1
            save_checkpoint(
                out / "best.pt", G, train_config=config, metrics=metrics, epoch=epoch + 1
            )
        extra = {
            "disc_state_dict": {k: v.detach().cpu() for k, v in D.state_dict().items()},
            "opt_g": opt_g.state_dict(),
            "opt_d": opt_d.state_dict(),
            "rng": _rng_state(),
            "history": history,
            "best_miou": best_miou,
            "best_epoch": best_epoch,
        }
        save_checkpoint(
            out / "last.pt", G, train_config=config, metrics=metrics, epoch=epoch + 1, extra=extra
        )
        write_log(out / "log.csv", history)
        plot_curves(out / "curves.png", history)
        print(
            f"epoch {epoch + 1}/{args.epochs}  G {row['loss_g']:.4f}  D {row['loss_d']:.4f}  "
            f"val mIoU {val['miou']:.4f}  mDice {val['mdice']:.4f}  "
            f"conn {val['connectivity']:.3f}  {row['sec_per_iter']:.2f} s/it",
            flush=True,
        )

    if history and not (out / "curves.png").exists():
        plot_curves(out / "curves.png", history)
    config["result"] = {
        "completed_epochs": max(start_epoch, len(history)),
        "best_epoch": best_epoch,
        "best_val_miou": best_miou if math.isfinite(best_miou) else None,
    }
    atomic_write_json(out / "config.json", config, make_parents=True)
    if (out / "best.pt").is_file():  # the deployable model, for ONNX Runtime (no PyTorch)
        from nets.export import export_beside

        export_beside(out / "best.pt")
    return config


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit code (0 ok, 1 failed, 2 bad input, 130 ^C)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    try:
        train(args)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except TrainingError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(
            f"{PROG}: interrupted; rerun the same command to resume from "
            f"{Path(args.out) / 'last.pt'}",
            file=sys.stderr,
        )
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
