"""``lwplan-train``: pix2pix-style training of a guidance-map generator.

Usage::

    lwplan-train --data DIR [DIR ...] --out RUNDIR [--model NAME] [--width C] [--epochs 25]
                 [--batch-size 16] [--lr-g 0.001] [--lr-d 0.001]
                 [--lr-schedule cosine|constant]
                 [--lambda-gan 0] [--lambda-l1 100] [--lambda-dice 10]
                 [--device auto|cpu|cuda] [--precision auto|fp32|bf16] [--seed 0]
                 [--val-data DIR | --val-fraction 0.1] [--max-train N] [--max-val N]
                 [--workers 0] [--threads N] [--resume/--no-resume] [--force]
                 [--init-from CKPT] [--gan-mode bce|lsgan|hinge] [--d-every K]
                 [--label-smoothing S] [--instance-noise SIGMA] [--spectral-norm]
                 [--lambda-cldice W] [--multiscale P] [--multiscale-sides S,S,...]
                 [--family-weight NAME=W ...] [--no-onnx] [--model-version V]

Training follows J. Li et al., "Lightweight Neural Path Planning" (Sec. III-C, IV-C):
Adam with ``betas = (0.5, 0.999)`` as in pix2pix; per batch one discriminator step (real
pair vs. detached generated pair, :class:`nets.training.losses.GANLoss`) then one generator
step on ``lambda_gan * GAN + lambda_l1 * L1 + lambda_dice * Dice``
(:class:`nets.training.losses.GeneratorObjective`). Targets are the dataset's binary
``mask``. The defaults are the shipped model's recipe: no adversarial term
(``--lambda-gan 0``, so no discriminator is trained), the generator at lr 0.001 decaying to 0
on a cosine schedule. The paper's recipe is ``--lambda-gan 1 --lr-g 0.005 --lr-schedule
constant`` (discriminator at ``--lr-d 0.001``); from scratch its adversarial term collapsed or
fell behind L1 + Dice on our data (MODEL_CARD.md).

cGAN remedies (all off by default): ``--init-from``
(warm start the generator from an L1 + Dice run's ``best.pt``), a small ``--lambda-gan``,
``--gan-mode lsgan|hinge``, a lower ``--lr-d`` and ``--d-every K`` (D updates on every K-th
batch only), ``--label-smoothing`` (one-sided), ``--instance-noise`` (on the guidance map
D sees, decaying to 0), ``--spectral-norm`` (in D, without its batch norm); and
``--lambda-cldice`` adds the soft-skeleton clDice connectivity term to the generator's
objective. The warm start, LSGAN with spectral norm and clDice were compared on the
validation maps (MODEL_CARD.md); the shipped model is warm-started and has no GAN term.

Multi-scale (``--multiscale P``, off by default): a share ``P`` of the batches is brought to
a map side drawn from ``--multiscale-sides`` (:mod:`nets.training.multiscale`), so that the
model also serves maps run at their own resolution (``native=True`` at run time).
Validation stays at the dataset's size.

Validation picks the epoch, never the test split: a dataset's ``val`` split when it has
one, else ``--val-fraction`` (default 10 %) of the *training maps*, held out by map
(:func:`nets.training.shards.split_by_map`: evenly spaced over the sorted map ids, so the same maps
in every run on that dataset; no map is in both parts). The test split is left for
``lwplan-eval-net``. ``--val-data DIR`` validates on another dataset instead (its ``val``
split, else its ``train`` split), e.g. one made with another seed, so that the validation
maps are apart from everything an earlier model (a warm start) trained on.

Several datasets (``--data A B ...``, all of one map size) train together, in the order
given (:class:`nets.training.shards.ScenarioUnion`): e.g. the generated scenes and a dataset
made from your own maps with ``lwplan-datagen --maps``, or datasets made by several jobs.
Without ``--val-data`` each one validates on its own ``val`` split or held-out maps and the
run picks its epoch on all of them together.

Family weights (``--family-weight maze=2``, repeatable, off by default): an epoch visits
each training scenario of that family ``W`` times on average
(:class:`nets.training.sampling.EpochOrder`), so a weak family is shown more often without
more data; the epoch's length changes by as much. Naming a family the training data lacks,
or leaving no scenario (every weight 0), is bad input.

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

From Python: ``train(TrainConfig(data=..., out=...))`` (:mod:`nets.training.loop`; the
:class:`nets.training.config.TrainConfig` fields are these options, with the same defaults)
runs the same training. This module holds the parser and ``main``; the run is checked and
assembled in :mod:`nets.training.setup`, trained in :mod:`nets.training.loop` (one step:
:mod:`nets.training.step`) and logged by :mod:`nets.training.runlog`.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from nets.cliargs import OneLineParser
from nets.models import BASELINES
from nets.training.config import (
    PRECISIONS,
    PROG,
    TrainConfig,
    TrainingError,
    UsageError,
    defaults,
)
from nets.training.loop import dihedral, set_cosine_lr, train
from nets.training.losses import GAN_MODES
from nets.training.multiscale import parse_sides
from nets.training.runlog import LOG_COLUMNS
from nets.training.setup import TrainingSetup, check_out_dir, prepare
from nets.training.step import cpu_has_bf16

#: What this module offers; the loop's pieces are re-exported from their homes
#: (:mod:`nets.training.config`, ``.setup``, ``.loop``, ``.runlog``, ``.step``).
__all__ = [
    "LOG_COLUMNS",
    "PRECISIONS",
    "PROG",
    "TrainConfig",
    "TrainingError",
    "TrainingSetup",
    "UsageError",
    "build_parser",
    "check_out_dir",
    "cpu_has_bf16",
    "dihedral",
    "main",
    "parse_config",
    "prepare",
    "set_cosine_lr",
    "train",
]

#: The options' defaults: :class:`nets.training.config.TrainConfig`'s.
_D = defaults()

AUTO_PRECISION_NOTE = (
    "bf16 on CPUs that have it (0-19 %% less CPU time per step measured), else fp32"
)


class _Parser(OneLineParser):
    usage_error = UsageError


def _sides(text: str) -> tuple[int, ...]:
    try:
        return parse_sides(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _family_weight(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        weight = float(value)
    except ValueError:
        weight = math.nan
    if not sep or not name.strip() or not math.isfinite(weight):
        raise argparse.ArgumentTypeError(f"expected NAME=W (e.g. maze=2), got {text!r}")
    return name.strip(), weight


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
        nargs="+",
        metavar="DIR",
        help="dataset directory holding manifest.json and shards/; several (all of one map "
        "size) train together, e.g. generated scenes and a dataset of your own maps: each "
        "one validates on its own 'val' split or held-out maps unless --val-data is given, "
        "and --max-train / --max-val count over all of them in the order given",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="RUNDIR",
        help="run directory for log.csv, curves.png, best.pt, last.pt, config.json",
    )
    p.add_argument(
        "--model",
        default=_D["model"],
        help="generator: lwnet (the paper's lightweight dual-input net, default) or one of the "
        f"comparison's single-input baselines {', '.join(BASELINES)} (Orig-UNet, Res-UNet, "
        "Nest-UNet, Fast-FCN)",
    )
    p.add_argument(
        "--width",
        "--unet-width",
        dest="unet_width",
        type=int,
        default=_D["unet_width"],
        metavar="C",
        help="baselines only: channels of the first level, every level scaling with it "
        "(default 64, full width: the original UNet's 31 M parameters; 8 gives width-reduced "
        "baselines of 0.5-1 M that train on a CPU)",
    )
    p.add_argument(
        "--epochs",
        type=int,
        default=_D["epochs"],
        help=f"number of epochs (default: {_D['epochs']}, as in the paper); may be raised when "
        "resuming",
    )
    p.add_argument(
        "--batch-size",
        type=int,
        default=_D["batch_size"],
        help=f"batch size (default: {_D['batch_size']})",
    )
    p.add_argument(
        "--lr-g",
        type=float,
        default=_D["lr_g"],
        help=f"generator Adam learning rate (default: {_D['lr_g']}, the shipped model's; "
        "the paper's is 0.005)",
    )
    p.add_argument(
        "--lr-d",
        type=float,
        default=_D["lr_d"],
        help=f"discriminator Adam learning rate (default: {_D['lr_d']}, the paper's)",
    )
    p.add_argument(
        "--lr-schedule",
        choices=("constant", "cosine"),
        default=_D["lr_schedule"],
        help="learning rates over the run: cosine (default, the shipped model's: both decay "
        "step by step from --lr-g/--lr-d to 0 at the end of --epochs; raising --epochs on "
        "resume stretches the rest of the curve) or constant (the paper's)",
    )
    p.add_argument(
        "--beta1",
        type=float,
        default=_D["beta1"],
        help=f"Adam beta1 for both networks (default: {_D['beta1']}, as in pix2pix)",
    )
    p.add_argument(
        "--lambda-gan",
        type=float,
        default=_D["lambda_gan"],
        help=f"weight of the adversarial loss (default: {_D['lambda_gan']:g}: no discriminator, "
        "as in the shipped model; the paper's recipe uses 1)",
    )
    p.add_argument(
        "--lambda-l1",
        type=float,
        default=_D["lambda_l1"],
        help=f"weight of the L1 loss (default: {_D['lambda_l1']}, as in pix2pix)",
    )
    p.add_argument(
        "--gan-mode",
        default=_D["gan_mode"],
        choices=GAN_MODES,
        help="adversarial loss: bce (the paper's, default), lsgan (least squares) or hinge",
    )
    p.add_argument(
        "--d-every",
        type=int,
        default=_D["d_every"],
        metavar="K",
        help="update the discriminator on every K-th batch only "
        f"(default: {_D['d_every']} = every batch)",
    )
    p.add_argument(
        "--label-smoothing",
        type=float,
        default=_D["label_smoothing"],
        metavar="S",
        help="one-sided label smoothing: D's target for real pairs is 1 - S (bce, lsgan; "
        f"default: {_D['label_smoothing']:g})",
    )
    p.add_argument(
        "--instance-noise",
        type=float,
        default=_D["instance_noise"],
        metavar="SIGMA",
        help="Gaussian noise of this standard deviation added to the guidance map D sees "
        "(real and generated), decaying linearly to 0 over the epochs "
        f"(default: {_D['instance_noise']:g})",
    )
    p.add_argument(
        "--spectral-norm",
        action="store_true",
        help="spectral normalisation in the discriminator's convolutions (with no batch norm in D)",
    )
    p.add_argument(
        "--init-from",
        default=_D["init_from"],
        metavar="CKPT",
        help="warm start: the generator's weights from this checkpoint (e.g. the best.pt of "
        "an L1 + Dice run) before the first epoch; its model must match --model",
    )
    p.add_argument(
        "--teacher",
        nargs="+",
        default=_D["teacher"],
        metavar="TDIR",
        help="distillation: train towards (1 - A) * ground truth + A * a teacher's map, "
        "A = --teacher-weight; one teacher folder made by lwplan-distill per --data dataset, "
        "in the same order, or 'none' for a dataset trained on its ground truth alone "
        "(validation stays on the ground truth) (default: none)",
    )
    p.add_argument(
        "--teacher-weight",
        type=float,
        nargs="+",
        default=None,  # TrainConfig's (0.5,) when not given, so giving it alone can be refused
        metavar="A",
        help="--teacher only: the teacher map's share A in [0, 1] of the training target, "
        "one value for every teacher or one per teacher in --teacher's order (e.g. 0 for "
        "a dataset with RRT ground truth, 1 for maps labelled by the teacher alone; a dataset "
        "at weight 1 does not validate, all of it trains) (default: 0.5)",
    )
    p.add_argument(
        "--lambda-cldice",
        type=float,
        default=_D["lambda_cldice"],
        help="weight of the clDice (soft-skeleton) connectivity loss "
        f"(default: {_D['lambda_cldice']:g} = off)",
    )
    p.add_argument(
        "--augment",
        action=argparse.BooleanOptionalAction,
        default=_D["augment"],
        help="random rotations by quarter turns and flips of each batch (map, points "
        "and target together; default on)",
    )
    p.add_argument(
        "--multiscale",
        type=float,
        default=_D["multiscale"],
        metavar="P",
        help="share in [0, 1] of the training batches rescaled to another map side (map, "
        "start/goal discs and target together, so the network also learns maps run at their "
        "own resolution; validation stays at the dataset's size) "
        f"(default: {_D['multiscale']:g} = off)",
    )
    p.add_argument(
        "--multiscale-sides",
        type=_sides,
        default=_D["multiscale_sides"],
        metavar="S,S,...",
        help="the longer map sides, cells (multiples of 16), a rescaled batch is brought to, "
        "one drawn at random per batch (default: "
        f"{','.join(str(v) for v in _D['multiscale_sides'])})",
    )
    p.add_argument(
        "--lambda-dice",
        type=float,
        default=_D["lambda_dice"],
        help=f"weight of the soft Dice loss (default: {_D['lambda_dice']})",
    )
    p.add_argument(
        "--device",
        default=_D["device"],
        choices=("auto", "cpu", "cuda"),
        help="where to train: auto = cuda if available, else cpu (default: auto)",
    )
    p.add_argument(
        "--precision",
        default=_D["precision"],
        choices=PRECISIONS,
        help="fp32, or bf16 = forward passes under torch.autocast in bfloat16 (CPUs with "
        "AVX512-BF16/AMX-BF16, CUDA devices with bf16); auto (default) = "
        f"{AUTO_PRECISION_NOTE}; bf16 without hardware support falls back to fp32 with a warning",
    )
    p.add_argument(
        "--seed", type=int, default=_D["seed"], help=f"random seed (default: {_D['seed']})"
    )
    p.add_argument(
        "--val-data",
        default=_D["val_data"],
        metavar="DIR",
        help="validate on another dataset of the same map size (its 'val' split if it has "
        "one, else its 'train' split; never its test split), and train on all of --data's "
        "training split; e.g. maps no earlier model trained on (default: validate on --data)",
    )
    p.add_argument(
        "--val-fraction",
        type=float,
        default=_D["val_fraction"],
        metavar="F",
        help="when the dataset has no 'val' split: hold out this share of the training maps "
        "(by map, the same maps every run) to validate on and pick the best epoch "
        f"(default: {_D['val_fraction']}; 0 = refuse a dataset without a 'val' split)",
    )
    p.add_argument(
        "--max-train",
        type=int,
        default=_D["max_train"],
        metavar="N",
        help="use only the first N training scenarios",
    )
    p.add_argument(
        "--max-val",
        "--max-test",
        dest="max_val",
        type=int,
        default=_D["max_val"],
        metavar="N",
        help="validate on only the first N validation scenarios (--max-test: old name)",
    )
    p.add_argument(
        "--family-weight",
        dest="family_weights",
        action="append",
        type=_family_weight,
        default=None,
        metavar="NAME=W",
        help="visit each training scenario of family NAME (maze, corridor, rooms, junction, "
        "objects, shelves, or a family of your dataset's manifest) W times per epoch on "
        "average, W in [0, 100]: 2 doubles its share, 0.5 halves it, 0 leaves it out; "
        "the fraction of W is a share of the scenarios of that weight, drawn anew each epoch; "
        "repeat the option for several families (default: every scenario once per epoch)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=_D["workers"],
        help=f"DataLoader worker processes (default: {_D['workers']} = load in the main process)",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=_D["threads"],
        help=f"torch CPU threads (default: {_D['threads']} = torch's default)",
    )
    p.add_argument(
        "--resume",
        action=argparse.BooleanOptionalAction,
        default=_D["resume"],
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
        default=_D["progress"],
        help="show a tqdm progress bar (default: only on a terminal)",
    )
    p.add_argument(
        "--onnx",
        action=argparse.BooleanOptionalAction,
        default=_D["onnx"],
        help="at the end, export best.pt to best.onnx beside it (what ONNX Runtime runs "
        "without PyTorch) and check it against PyTorch (default); --no-onnx skips that "
        "step, which lwplan-export-onnx RUNDIR/best.pt does later",
    )
    p.add_argument(
        "--model-version",
        default=_D["model_version"],
        metavar="V",
        help="version label of the model this run makes, e.g. 1.0 (letters, digits and "
        ". _ + -, at most 32 characters): written into best.pt, last.pt, best.onnx and "
        "config.json and shown at run time beside the model (default: unversioned)",
    )
    return p


def parse_config(argv: Sequence[str] | None = None) -> TrainConfig:
    """The :class:`TrainConfig` that ``lwplan-train`` arguments ``argv`` describe.

    Raises:
        UsageError: a bad or missing option (one line). ``--help`` exits (SystemExit).
    """
    return TrainConfig.from_namespace(build_parser().parse_args(argv))


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit code (0 ok, 1 failed, 2 bad input, a damaged
    shard, out of memory or a failed write (one line), 130 Ctrl-C or SIGTERM: the last
    finished epoch is kept and the same command resumes)."""
    from nets.cliargs import OUT_OF_MEMORY
    from nets.fileio import os_error_message
    from nets.processes import sigterm_as_interrupt

    try:
        cfg = parse_config(argv)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    try:
        with sigterm_as_interrupt():
            train(cfg)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{PROG}: error: {OUT_OF_MEMORY}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{PROG}: error: {os_error_message(exc)}", file=sys.stderr)
        return 2
    except TrainingError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(
            f"{PROG}: interrupted; rerun the same command to resume from "
            f"{Path(cfg.out) / 'last.pt'}",
            file=sys.stderr,
        )
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
