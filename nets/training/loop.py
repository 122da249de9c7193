"""The training loop of ``lwplan-train``, callable from Python::

    from nets.training.loop import TrainConfig, train
    train(TrainConfig(data="data/ds", out="runs/r1", epochs=5))

:func:`train` runs :func:`nets.training.setup.prepare`, restores a resumable run, then for each
epoch :func:`train_epoch` (one pass of :func:`nets.training.step.train_step` over the
shuffled training set), validation, and the epoch's files in RUNDIR (``best.pt``, ``last.pt``
with the full resume state, ``log.csv``, ``curves.png``). See :mod:`nets.training.train` for
the files and the resume contract.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import random
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from nets.checkpoint import save_checkpoint
from nets.fileio import atomic_write_json
from nets.processes import loader_worker_init
from nets.training.config import PROG, TrainConfig, TrainingError, UsageError
from nets.training.evaluate import evaluate_accuracy
from nets.training.losses import GANLoss, GeneratorObjective, LossWeights
from nets.training.multiscale import rescale_batch
from nets.training.runlog import plot_curves, write_log
from nets.training.setup import RUN_FILES, TrainingSetup, prepare
from nets.training.step import Amp, DiscriminatorSchedule, _set_requires_grad, train_step

__all__ = [
    "Networks",
    "Progress",
    "TrainConfig",
    "dihedral",
    "set_cosine_lr",
    "train",
    "train_epoch",
]

#: Memory format of the networks and batches.
CHANNELS_LAST = torch.channels_last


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


@dataclass
class Networks:
    """The two networks with their optimisers and losses, as a training step uses them.

    Attributes:
        G, D: generator and discriminator (on the training device, channels-last).
        opt_g, opt_d: their Adam optimisers.
        objective: the generator objective; gan_loss: the discriminator's loss.
        use_d: whether the discriminator is trained and judges (the GAN weight is > 0).
        amp: precision of the forward passes.
    """

    G: nn.Module
    D: nn.Module
    opt_g: torch.optim.Optimizer
    opt_d: torch.optim.Optimizer
    objective: GeneratorObjective
    gan_loss: GANLoss
    use_d: bool
    amp: Amp

    @classmethod
    def build(cls, setup: TrainingSetup, cfg: TrainConfig) -> Networks:
        """Move ``setup``'s networks to its device and give them optimisers and losses."""
        G, D = setup.G, setup.D
        G.to(device=setup.device, memory_format=CHANNELS_LAST)
        D.to(device=setup.device, memory_format=CHANNELS_LAST)
        betas = (cfg.beta1, 0.999)
        weights = LossWeights(
            cfg.lambda_gan,
            cfg.lambda_l1,
            cfg.lambda_dice,
            cldice=cfg.lambda_cldice,
            gan_mode=cfg.gan_mode,
        )
        return cls(
            G=G,
            D=D,
            opt_g=torch.optim.Adam(G.parameters(), lr=cfg.lr_g, betas=betas),
            opt_d=torch.optim.Adam(D.parameters(), lr=cfg.lr_d, betas=betas),
            objective=GeneratorObjective(weights),
            gan_loss=GANLoss(real_label=1.0 - cfg.label_smoothing, mode=cfg.gan_mode),
            use_d=weights.gan > 0,
            amp=Amp(setup.device, setup.config["precision"]),
        )


@dataclass
class Progress:
    """How far a run is: the epoch rows so far and the best validation mIoU's epoch.

    Attributes:
        history: one ``log.csv`` row per completed epoch.
        best_miou: the best validation mIoU so far (-inf before the first epoch).
        best_epoch: its epoch (1-based; 0 before the first epoch).
        start_epoch: completed epochs when this invocation began (0-based index of the next).
    """

    history: list[dict[str, float]] = field(default_factory=list)
    best_miou: float = -math.inf
    best_epoch: int = 0
    start_epoch: int = 0

    def resume_extra(self, nets: Networks) -> dict[str, Any]:
        """The ``extra`` of ``last.pt``: what a resumed run needs beyond G's weights."""
        return {
            "disc_state_dict": {k: v.detach().cpu() for k, v in nets.D.state_dict().items()},
            "opt_g": nets.opt_g.state_dict(),
            "opt_d": nets.opt_d.state_dict(),
            "rng": _rng_state(),
            "history": self.history,
            "best_miou": self.best_miou,
            "best_epoch": self.best_epoch,
        }


def _start(setup: TrainingSetup, nets: Networks) -> Progress:
    """Clear a discarded run, or restore the resumed one (weights, optimisers, RNG states)."""
    out = setup.out
    if setup.discard:
        for f in RUN_FILES:
            with contextlib.suppress(FileNotFoundError):
                (out / f).unlink()
    state = setup.resume
    if state is None:
        return Progress()
    extra = state["extra"]
    try:
        nets.G.load_state_dict(state["state_dict"])
        nets.D.load_state_dict(extra["disc_state_dict"])
        nets.opt_g.load_state_dict(extra["opt_g"])
        nets.opt_d.load_state_dict(extra["opt_d"])
    except (RuntimeError, ValueError, KeyError) as exc:
        raise UsageError(
            f"{out / 'last.pt'}: does not fit this configuration "
            f"({str(exc).splitlines()[0]}); use --force"
        ) from None
    _set_rng_state(extra["rng"])
    return Progress(
        history=list(extra["history"]),
        best_miou=float(extra.get("best_miou", -math.inf)),
        best_epoch=int(extra.get("best_epoch", 0)),
        start_epoch=int(state["epoch"]),
    )


def train_epoch(
    cfg: TrainConfig,
    nets: Networks,
    loader: torch.utils.data.DataLoader,
    epoch: int,
    device: torch.device,
) -> tuple[dict[str, float], int]:
    """One pass over the training set (epoch ``epoch``, 0-based): a training step per batch.

    Per batch, in this order (the RNG draws a resumed run repeats): the cosine learning rates
    (``cfg.lr_schedule``), a random rescaling (``cfg.multiscale``), a random dihedral
    symmetry (``cfg.augment``), then
    :func:`nets.training.step.train_step` with this batch's discriminator schedule.

    Returns:
        ``(sums, iters)``: each loss summed over the batches (``loss_d``, ``loss_g``,
        ``loss_gan``, ``loss_l1``, ``loss_dice``, ``loss_cldice``) and the number of batches.

    Raises:
        TrainingError: a non-finite loss (the run diverged).
    """
    from tqdm import tqdm

    nets.G.train()
    nets.D.train()
    pin = device.type == "cuda"
    total_steps = cfg.epochs * len(loader)
    sums = dict.fromkeys(
        ("loss_d", "loss_g", "loss_gan", "loss_l1", "loss_dice", "loss_cldice"), 0.0
    )
    iters = 0
    point_radius = float(loader.dataset.point_radius)
    bar = tqdm(
        loader,
        desc=f"epoch {epoch + 1}/{cfg.epochs}",
        leave=False,
        disable=None if cfg.progress is None else not cfg.progress,
        file=sys.stderr,
    )
    for batch in bar:
        x, y = batch[0], batch[1]
        if cfg.lr_schedule == "cosine":
            set_cosine_lr(nets.opt_g, cfg.lr_g, epoch * len(loader) + iters, total_steps)
            set_cosine_lr(nets.opt_d, cfg.lr_d, epoch * len(loader) + iters, total_steps)
        # no draw when off, so runs without --multiscale keep their RNG streams
        if cfg.multiscale > 0 and float(torch.rand(())) < cfg.multiscale:
            side = cfg.multiscale_sides[int(torch.randint(len(cfg.multiscale_sides), ()))]
            x, y = rescale_batch(x, y, batch[2], batch[3], side, point_radius)
        if cfg.augment:
            x, y = dihedral(x, y, int(torch.randint(0, 8, (1,)).item()))
        x = x.to(device, non_blocking=pin).contiguous(memory_format=CHANNELS_LAST)
        y = y.to(device, non_blocking=pin).contiguous(memory_format=CHANNELS_LAST)
        schedule = DiscriminatorSchedule(
            update=iters % cfg.d_every == 0,
            noise=cfg.instance_noise * (1.0 - epoch / cfg.epochs),
        )
        loss_d, parts = train_step(
            nets.G,
            nets.D,
            nets.opt_g,
            nets.opt_d,
            x,
            y,
            nets.objective,
            nets.gan_loss,
            use_d=nets.use_d,
            amp=nets.amp,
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
    return sums, iters


def _end_epoch(
    setup: TrainingSetup,
    nets: Networks,
    progress: Progress,
    epoch: int,
    row: dict[str, float],
    val: dict[str, float],
) -> None:
    """Record a finished epoch: its row, ``best.pt`` if it is the best, ``last.pt``,
    ``log.csv`` and ``curves.png``."""
    out, config = setup.out, setup.config
    version = config.get("model_version")  # --model-version, in every checkpoint of the run
    progress.history.append(row)
    metrics = {
        "miou": val["miou"],
        "mdice": val["mdice"],
        "connectivity": val["connectivity"],
        "n": int(val["n"]),
    }
    if val["miou"] > progress.best_miou:
        progress.best_miou, progress.best_epoch = val["miou"], epoch + 1
        save_checkpoint(
            out / "best.pt",
            nets.G,
            train_config=config,
            metrics=metrics,
            epoch=epoch + 1,
            model_version=version,
        )
    save_checkpoint(
        out / "last.pt",
        nets.G,
        train_config=config,
        metrics=metrics,
        epoch=epoch + 1,
        extra=progress.resume_extra(nets),
        model_version=version,
    )
    write_log(out / "log.csv", progress.history)
    plot_curves(out / "curves.png", progress.history)


def train(cfg: TrainConfig | argparse.Namespace) -> dict[str, Any]:
    """Run (or resume) the training ``cfg`` describes; returns the final config record.

    Args:
        cfg: the run's configuration (an ``lwplan-train`` argument namespace is accepted too).

    Returns:
        The run's ``config.json`` record with its ``result`` (completed epochs, best epoch
        and its validation mIoU).

    Raises:
        UsageError: bad input (nothing written). TrainingError: the run diverged.
    """
    from torch.utils.data import DataLoader

    if isinstance(cfg, argparse.Namespace):
        cfg = TrainConfig.from_namespace(cfg)
    setup = prepare(cfg)
    config, device, out = setup.config, setup.device, setup.out
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    nets = Networks.build(setup, cfg)
    progress = _start(setup, nets)

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "config.json", config, make_parents=True)
    if progress.history:
        write_log(out / "log.csv", progress.history)

    order = setup.order
    loader = DataLoader(
        setup.train_set,
        batch_size=cfg.batch_size,
        sampler=order,
        num_workers=cfg.workers,
        drop_last=False,
        pin_memory=device.type == "cuda",
        persistent_workers=cfg.workers > 0,
        worker_init_fn=loader_worker_init if cfg.workers > 0 else None,
    )

    start_epoch = progress.start_epoch
    if start_epoch >= cfg.epochs:
        print(f"{PROG}: {out} already completed {start_epoch} epochs (>= --epochs {cfg.epochs})")

    for epoch in range(start_epoch, cfg.epochs):
        order.epoch = epoch
        t0 = time.perf_counter()
        sums, iters = train_epoch(cfg, nets, loader, epoch, device)
        train_seconds = time.perf_counter() - t0
        _set_requires_grad(nets.D, True)
        val = evaluate_accuracy(nets.G, setup.val_set, device, cfg.batch_size, cfg.workers)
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
        _end_epoch(setup, nets, progress, epoch, row, val)
        print(
            f"epoch {epoch + 1}/{cfg.epochs}  G {row['loss_g']:.4f}  D {row['loss_d']:.4f}  "
            f"val mIoU {val['miou']:.4f}  mDice {val['mdice']:.4f}  "
            f"conn {val['connectivity']:.3f}  {row['sec_per_iter']:.2f} s/it",
            flush=True,
        )

    history = progress.history
    if history and not (out / "curves.png").exists():
        plot_curves(out / "curves.png", history)
    config["result"] = {
        "completed_epochs": max(start_epoch, len(history)),
        "best_epoch": progress.best_epoch,
        "best_val_miou": progress.best_miou if math.isfinite(progress.best_miou) else None,
    }
    atomic_write_json(out / "config.json", config, make_parents=True)
    if cfg.onnx and (out / "best.pt").is_file():  # the deployable model, for ONNX Runtime
        from nets.export import export_beside

        export_beside(out / "best.pt")
    return config
