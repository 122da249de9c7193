"""The configuration of a training run: :class:`TrainConfig`, one field per ``lwplan-train``
option (the option's ``dest``), and the one home of the options' defaults.

``lwplan-train``'s parser takes its defaults from here, so ``train(TrainConfig(data=...,
out=...))`` from Python and ``lwplan-train --data ... --out ...`` run the same training.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, dataclass, fields
from typing import Any

from nets.onnx_format import model_version_problem
from nets.training.factory import GENERATORS
from nets.training.losses import LossWeights
from nets.training.multiscale import DEFAULT_SIDES

__all__ = ["PRECISIONS", "PROG", "TrainConfig", "TrainingError", "UsageError", "defaults"]

#: The program these options belong to (named in its messages).
PROG = "lwplan-train"

#: ``--precision`` choices.
PRECISIONS: tuple[str, ...] = ("auto", "fp32", "bf16")


class UsageError(Exception):
    """Bad input; reported as one line on stderr with exit code 2."""


class TrainingError(Exception):
    """Training failed (e.g. diverged); one line on stderr, exit code 1."""


@dataclass
class TrainConfig:
    """What to train, how, and where (``lwplan-train --help`` explains each option).

    Attributes:
        data: dataset directory (``manifest.json`` and ``shards/``), or several of one map
            size, trained on together (:class:`nets.training.shards.ScenarioUnion`).
        out: run directory (``log.csv``, ``curves.png``, ``best.pt``, ``last.pt``,
            ``config.json``).
        model: generator name, a key of :data:`nets.models.GENERATORS` (``lwnet`` or a
            baseline of :data:`nets.models.BASELINES`).
        unet_width: baselines only (``--width``): channels of their first level (None: 64,
            full width).
        epochs: number of epochs; may be raised when resuming.
        batch_size: scenarios per batch.
        lr_g, lr_d: Adam learning rates of generator and discriminator.
        lr_schedule: ``constant`` or ``cosine`` (per-step decay to 0 at the end of ``epochs``).
            The defaults of ``lr_g``, ``lr_schedule`` and ``lambda_gan`` are the shipped
            model's recipe (L1 + Dice, no adversarial term, 0.001 on a cosine schedule); the
            paper's is ``lr_g=0.005, lr_schedule="constant", lambda_gan=1.0``.
        beta1: Adam beta1 of both networks (beta2 is 0.999).
        lambda_gan, lambda_l1, lambda_dice, lambda_cldice: weights of the generator
            objective's terms; ``lambda_gan`` 0 trains without a discriminator.
        gan_mode: adversarial loss, one of :data:`nets.training.losses.GAN_MODES`.
        d_every: the discriminator updates on every ``d_every``-th batch.
        label_smoothing: one-sided: D's target for real pairs is ``1 - label_smoothing``.
        instance_noise: standard deviation of the noise on the guidance map D sees, decaying
            linearly to 0 over the epochs.
        spectral_norm: spectral normalisation (and no batch norm) in the discriminator.
        init_from: checkpoint to warm-start the generator from (None: random init).
        teacher: distillation: one teacher folder (:mod:`nets.training.distill`) per
            ``data`` dataset, in its order, ``"none"`` for a dataset without one (None: train
            on the ground truth alone).
        teacher_weight: the teacher map's share ``w`` of the training target,
            ``(1 - w) * mask + w * teacher``: one value for every teacher, or one per
            teacher (a number is made a one-value tuple on construction).
        augment: random dihedral symmetry (quarter turns, flips) of each batch.
        multiscale: share in [0, 1] of the training batches rescaled to a map side drawn
            from ``multiscale_sides`` (:mod:`nets.training.multiscale`; 0: off).
        multiscale_sides: the map sides, cells, a rescaled batch is brought to.
        device: ``auto``, ``cpu`` or ``cuda``.
        precision: one of :data:`PRECISIONS`.
        seed: random seed in ``[0, 2**32)``.
        val_data: another dataset to validate on (its ``val`` split if it has one, else
            its ``train`` split); then every scenario of ``data``'s training split trains.
            For maps kept apart from every model trained on ``data`` before (e.g. a
            dataset that has grown since, which moves the held-out maps).
        val_fraction: share of the training maps held out for validation when the dataset
            has no ``val`` split and no ``val_data`` is given (0: refuse such a dataset).
        max_train, max_val: use only the first N training / validation scenarios (None: all).
        family_weights: ``(family, weight)`` pairs (or a mapping, made pairs on
            construction): each training scenario of that family is visited ``weight`` times
            per epoch on average (:class:`nets.training.sampling.EpochOrder`; families not
            named: once; empty: a plain permutation).
        workers: DataLoader worker processes (0: load in the main process).
        threads: torch CPU threads (0: torch's default).
        resume: continue the run in ``out`` from ``last.pt`` if there is one.
        force: discard an existing run in ``out`` and start over.
        progress: tqdm progress bar (None: only on a terminal).
        onnx: at the end, export ``best.pt`` to ``best.onnx`` beside it and check it in
            ONNX Runtime (False: leave the export to ``lwplan-export-onnx``).
        model_version: version label (e.g. ``"1.0"``) written into every checkpoint of the
            run, ``config.json`` and ``best.onnx`` (None: unversioned); letters, digits and
            ``. _ + -``, at most 32 characters (:func:`nets.onnx_format.model_version_problem`).
    """

    data: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]
    out: str | os.PathLike[str]
    model: str = "lwnet"
    unet_width: int | None = None
    epochs: int = 25
    batch_size: int = 16
    lr_g: float = 0.001
    lr_d: float = 0.001
    lr_schedule: str = "cosine"
    beta1: float = 0.5
    lambda_gan: float = 0.0
    lambda_l1: float = LossWeights.l1
    gan_mode: str = "bce"
    d_every: int = 1
    label_smoothing: float = 0.0
    instance_noise: float = 0.0
    spectral_norm: bool = False
    init_from: str | None = None
    teacher: Sequence[str | os.PathLike[str]] | None = None
    teacher_weight: float | Sequence[float] = (0.5,)
    lambda_cldice: float = 0.0
    augment: bool = True
    multiscale: float = 0.0
    multiscale_sides: tuple[int, ...] = DEFAULT_SIDES
    lambda_dice: float = LossWeights.dice
    device: str = "auto"
    precision: str = "auto"
    seed: int = 0
    val_data: str | None = None
    val_fraction: float = 0.1
    max_train: int | None = None
    max_val: int | None = None
    family_weights: Sequence[tuple[str, float]] | Mapping[str, float] = ()
    workers: int = 0
    threads: int = 0
    resume: bool = True
    force: bool = False
    progress: bool | None = None
    onnx: bool = True
    model_version: str | None = None

    def __post_init__(self) -> None:
        # from Python a mapping {"maze": 2.0} is as good as the option's (name, weight) pairs
        pairs = self.family_weights
        items = pairs.items() if isinstance(pairs, Mapping) else pairs
        self.family_weights = tuple((str(name), float(w)) for name, w in items)
        tw = self.teacher_weight
        self.teacher_weight = (
            (float(tw),) if isinstance(tw, (int, float)) else tuple(map(float, tw))
        )

    @classmethod
    def from_namespace(cls, args: argparse.Namespace) -> TrainConfig:
        """The configuration ``lwplan-train``'s parsed arguments describe (one ``--data``
        directory as a path, several as a list)."""
        values = vars(args).copy()
        if values.get("teacher_weight") is None:  # not given: the field's default
            values.pop("teacher_weight", None)
        elif not values.get("teacher"):
            raise UsageError("--teacher-weight needs --teacher (the teacher folders it weighs)")
        data = values.get("data")
        if isinstance(data, list) and len(data) == 1:
            values["data"] = data[0]
        values["family_weights"] = values.get("family_weights") or ()
        return cls(**values)

    def check(self) -> None:
        """Refuse values no run can use (the checks that need no file).

        Raises:
            UsageError: one line naming the first bad option, as ``--option``.
        """
        if self.model not in GENERATORS:
            raise UsageError(
                f"unknown model {self.model!r}; expected one of {', '.join(GENERATORS)}"
            )
        if self.epochs < 1:
            raise UsageError("--epochs must be >= 1")
        if self.batch_size < 1:
            raise UsageError("--batch-size must be >= 1")
        for name in ("lr_g", "lr_d"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise UsageError(f"--{name.replace('_', '-')} must be a positive number")
        if self.d_every < 1:
            raise UsageError("--d-every must be >= 1")
        if not (math.isfinite(self.label_smoothing) and 0 <= self.label_smoothing < 1):
            raise UsageError("--label-smoothing must be in [0, 1)")
        if not (math.isfinite(self.instance_noise) and self.instance_noise >= 0):
            raise UsageError("--instance-noise must be >= 0")
        for name in ("lambda_gan", "lambda_l1", "lambda_dice", "lambda_cldice"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise UsageError(f"--{name.replace('_', '-')} must be >= 0")
        if not 0 <= self.beta1 < 1:
            raise UsageError("--beta1 must be in [0, 1)")
        if not (math.isfinite(self.val_fraction) and 0 <= self.val_fraction < 1):
            raise UsageError("--val-fraction must be in [0, 1)")
        for name in ("max_train", "max_val"):
            v = getattr(self, name)
            if v is not None and v < 1:
                raise UsageError(f"--{name.replace('_', '-')} must be >= 1")
        seen: set[str] = set()
        for family, weight in self.family_weights:
            if family in seen:
                raise UsageError(f"--family-weight {family} is given twice")
            seen.add(family)
            if not (math.isfinite(weight) and 0 <= weight <= 100):
                raise UsageError(f"--family-weight {family}: the weight must be in [0, 100]")
        if not self.teacher_weight or not all(
            math.isfinite(w) and 0 <= w <= 1 for w in self.teacher_weight
        ):
            raise UsageError("--teacher-weight must be in [0, 1]")
        if not (math.isfinite(self.multiscale) and 0 <= self.multiscale <= 1):
            raise UsageError("--multiscale must be in [0, 1]")
        if self.workers < 0 or self.threads < 0:
            raise UsageError("--workers and --threads must be >= 0")
        if not 0 <= self.seed < 2**32:
            raise UsageError(f"--seed must be an integer in [0, 2^32), got {self.seed}")
        if self.model_version is not None:
            problem = model_version_problem(self.model_version)
            if problem:
                raise UsageError(f"--model-version {problem}")


def defaults() -> dict[str, Any]:
    """Each optional field's default, by field name (what the parser's options default to)."""
    return {f.name: f.default for f in fields(TrainConfig) if f.default is not MISSING}
