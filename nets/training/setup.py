"""Before a training run: check its inputs and assemble what it needs, writing nothing.

:func:`prepare` turns a :class:`nets.training.config.TrainConfig` into a
:class:`TrainingSetup` (networks, datasets, device, the run's ``config.json`` record and the
state to resume from) or refuses with a one-line :class:`nets.training.config.UsageError`.
Checks run in a fixed order (options, RUNDIR, data, device, splits, networks, an existing
run), so the same bad input always names the same problem.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from nets.checkpoint import CheckpointError, load_checkpoint
from nets.models import BASELINES
from nets.training.config import PROG, TrainConfig, UsageError
from nets.training.distill import NO_TEACHER, TARGETS_NAME, TeacherError, TeacherTargets
from nets.training.factory import define_D, define_G
from nets.training.losses import LossWeights
from nets.training.sampling import EpochOrder, family_item_weights
from nets.training.seeding import seed_torch
from nets.training.shards import (
    ScenarioDataset,
    ScenarioUnion,
    ShardError,
    has_split,
    map_ids,
    read_manifest,
    split_by_map,
)
from nets.training.step import resolve_precision

__all__ = ["RESUMABLE_KEYS", "RUN_FILES", "TrainingSetup", "check_out_dir", "prepare"]

#: What a run trains or validates on: one dataset's split, or a union of several.
TrainSet = ScenarioDataset | ScenarioUnion

#: Configuration keys that may change between a run and its resumption.
RESUMABLE_KEYS: frozenset[str] = frozenset(
    {"epochs", "workers", "device", "data", "threads", "result", "progress", "precision"}
)

#: Files a run owns inside RUNDIR.
RUN_FILES: tuple[str, ...] = ("last.pt", "best.pt", "log.csv", "curves.png", "config.json")


@dataclass
class TrainingSetup:
    """Everything a run needs, checked and built by :func:`prepare` (nothing written yet).

    Attributes:
        config: the run's record for ``config.json`` and the checkpoints' ``train_config``
            (options, network configurations, dataset identity, resolved device/precision).
        G: the generator (seeded initialisation, or the ``init_from`` weights).
        D: the discriminator (built even when the GAN weight is 0, so checkpoints agree).
        train_set: training scenarios (map, points, target): one dataset's, or the union of
            several ``--data`` datasets'.
        val_set: validation scenarios (with points, for the connectivity metric).
        device: where to train.
        out: the run directory.
        resume: the contents of ``out/last.pt`` to continue from, or None to start fresh.
        discard: whether ``out`` holds a run that ``force`` discards before training.
        order: the training loader's sampler (:class:`nets.training.sampling.EpochOrder`:
            a seeded permutation per epoch, or ``--family-weight``'s weighted epoch).
    """

    config: dict[str, Any]
    G: nn.Module
    D: nn.Module
    train_set: TrainSet
    val_set: TrainSet
    device: torch.device
    out: Path
    resume: dict[str, Any] | None
    discard: bool
    order: EpochOrder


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


def _data_dirs(data: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> list[Path]:
    """``--data``'s directories: each must exist, none may be named twice."""
    items = [data] if isinstance(data, (str, os.PathLike)) else list(data)
    if not items:
        raise UsageError("--data needs at least one dataset directory")
    dirs, seen = [], set()
    for item in items:
        d = Path(item)
        if not d.is_dir():
            raise UsageError(f"data directory {d} does not exist")
        if d.resolve() in seen:
            raise UsageError(f"--data names {d} twice")
        seen.add(d.resolve())
        dirs.append(d)
    return dirs


@dataclass
class _Part:
    """One ``--data`` dataset's share of a run: its training scenarios, and its own
    validation scenarios unless ``--val-data`` validates the run."""

    directory: Path
    manifest: dict[str, Any]
    train: ScenarioDataset
    val: ScenarioDataset | None
    validation: dict[str, Any] | None
    teacher: TeacherTargets | None = None


def _load_part(
    data: Path,
    cfg: TrainConfig,
    own_val: bool,
    limits: bool,
    teacher: Path | None = None,
    teacher_weight: float = 0.0,
) -> _Part:
    """``data``'s training scenarios and (``own_val``) its validation scenarios: its ``val``
    split when it has one, else ``cfg.val_fraction`` of its training maps, held out by map
    (:func:`nets.training.shards.held_out_maps`). ``limits``: apply ``--max-train`` and
    ``--max-val`` here (one dataset) rather than to the union. No test split is read.
    ``teacher``: its teacher folder (distillation), checked against the dataset, and the
    teacher map's share of its targets."""
    manifest = read_manifest(data)
    targets = None
    if teacher is not None:
        try:
            targets = TeacherTargets.open(teacher, data)
        except TeacherError as exc:
            raise UsageError(str(exc)) from None
    full = ScenarioDataset(data, "train")
    if len(full) == 0:
        raise UsageError(f"dataset {data} has no train scenarios")
    h, w = full.size
    if h % 16 or w % 16:
        raise UsageError(f"dataset {data}: map size {h}x{w} is not divisible by 16")
    keep: np.ndarray | None = None
    val_set: ScenarioDataset | None = None
    validation: dict[str, Any] | None = None
    max_val = cfg.max_val if limits else None
    if own_val and has_split(manifest, "val"):
        val_set = ScenarioDataset(data, "val", return_points=True, limit=max_val)
        validation = {"split": "val", "maps_held_out": None}
        if len(val_set) == 0:
            raise UsageError(f"dataset {data} has an empty 'val' split")
    elif own_val:
        if cfg.val_fraction <= 0:
            raise UsageError(
                f"dataset {data} has no 'val' split; use --val-fraction F (> 0) to hold "
                "out F of its training maps for validation, or --val-data DIR"
            )
        ids = map_ids(full)
        keep, held = split_by_map(ids, cfg.val_fraction)  # = held_out_maps(full, ...)
        if len(held) == 0 or len(keep) == 0:
            raise UsageError(
                f"dataset {data} has no 'val' split and only one training map: nothing "
                "to hold out for validation"
            )
        val_set = ScenarioDataset(data, "train", return_points=True, indices=held, limit=max_val)
        validation = {
            "split": "train maps held out",
            "maps_held_out": int(len(np.unique(ids[held]))),
        }
    train_set = ScenarioDataset(
        data,
        "train",
        indices=keep,
        limit=cfg.max_train if limits else None,
        return_points=cfg.multiscale > 0,  # a rescaled batch draws its discs again
        teacher=None if targets is None else targets.directory / TARGETS_NAME,
        teacher_weight=teacher_weight,
    )
    return _Part(data, manifest, train_set, val_set, validation, targets)


def _load_splits(
    dirs: list[Path], cfg: TrainConfig
) -> tuple[list[_Part], TrainSet, TrainSet, dict[str, Any]]:
    """The parts, the training and validation sets, and how validation was chosen (for
    ``config.json``).

    One ``--data`` directory gives its :class:`ScenarioDataset` splits as before. Several
    give :class:`nets.training.shards.ScenarioUnion` of their training scenarios (all of one
    map size) and, without ``--val-data``, of each one's own validation scenarios (its
    ``val`` split, else its held-out training maps); ``--max-train`` / ``--max-val`` then
    count over the union. ``cfg.val_data``'s ``val`` split (else its ``train`` split)
    validates when it is given, and every training scenario trains. A dataset trained on its
    teacher's maps alone (``--teacher-weight 1``) does not validate (all of it trains): its
    masks are not the ground truth the others are scored against.
    """
    single = len(dirs) == 1
    own_val = cfg.val_data is None
    teachers: list[Path | None] = [None] * len(dirs)
    if cfg.teacher:
        if len(cfg.teacher) != len(dirs):
            raise UsageError(
                f"--teacher names {len(cfg.teacher)} folder(s) for {len(dirs)} --data "
                "dataset(s): give one per dataset, in the same order"
            )
        teachers = [None if str(t) == NO_TEACHER else Path(t) for t in cfg.teacher]
        if len(cfg.teacher_weight) not in (1, len(dirs)):
            raise UsageError(
                f"--teacher-weight gives {len(cfg.teacher_weight)} values for "
                f"{len(dirs)} teachers: give one for all or one per teacher"
            )
    weights = list(cfg.teacher_weight) * (len(dirs) if len(cfg.teacher_weight) == 1 else 1)
    # a dataset trained on its teacher's maps alone has no ground truth to validate on
    taught = [t is not None and w >= 1 for t, w in zip(teachers, weights, strict=True)]
    if own_val and all(taught):
        raise UsageError(
            "every --data dataset trains on its teacher's maps alone (--teacher-weight 1), "
            "so none has ground truth to validate on: give --val-data DIR"
        )
    try:
        parts = [
            _load_part(d, cfg, own_val and not k, limits=single, teacher=t, teacher_weight=w)
            for d, t, w, k in zip(dirs, teachers, weights, taught, strict=True)
        ]
        for part in parts[1:]:
            if part.train.size != parts[0].train.size:
                (h, w), (h0, w0) = part.train.size, parts[0].train.size
                raise UsageError(
                    f"--data {part.directory}: maps of {h}x{w} cells, but {dirs[0]}'s are "
                    f"{h0}x{w0} (one run trains on one map size)"
                )
        if single:
            train_set: TrainSet = parts[0].train
        else:
            train_set = ScenarioUnion([p.train for p in parts], limit=cfg.max_train)
        if not own_val:
            val_set, validation = _other_val_set(Path(cfg.val_data), train_set.size, cfg)
        elif single:
            val_set, validation = parts[0].val, dict(parts[0].validation or {})
        else:
            vals = [p.val for p in parts if p.val is not None]
            val_set = ScenarioUnion(vals, limit=cfg.max_val)
            validation = {
                "split": "each --data dataset's own",
                "maps_held_out": sum((p.validation or {}).get("maps_held_out") or 0 for p in parts),
                "parts": [p.validation for p in parts],
            }
    except ShardError as exc:
        raise UsageError(str(exc)) from None
    return parts, train_set, val_set, validation


def _epoch_order(train_set: TrainSet, cfg: TrainConfig) -> tuple[EpochOrder, dict[str, Any]]:
    """The training sampler and ``--family-weight``'s ``config.json`` entries (none without
    the option, so a plain run's record, and its resumption, are as before)."""
    if not cfg.family_weights:
        return EpochOrder(len(train_set), cfg.seed), {}
    try:
        weights, counts = family_item_weights(train_set, cfg.family_weights)
        order = EpochOrder(len(train_set), cfg.seed, weights)
    except (ValueError, ShardError) as exc:
        raise UsageError(f"--family-weight: {exc}") from None
    return order, {
        "family_weights": dict(cfg.family_weights),
        "family_counts": counts,
        "epoch_scenarios": len(order),
    }


def _other_val_set(
    path: Path, size: tuple[int, int], cfg: TrainConfig
) -> tuple[ScenarioDataset, dict[str, Any]]:
    """``--val-data``: that dataset's ``val`` split, else its ``train`` split."""
    if not path.is_dir():
        raise UsageError(f"--val-data directory {path} does not exist")
    try:
        split = "val" if has_split(read_manifest(path), "val") else "train"
        val_set = ScenarioDataset(path, split, return_points=True, limit=cfg.max_val)
    except ShardError as exc:
        raise UsageError(f"--val-data: {exc}") from None
    if val_set.size != size:
        raise UsageError(
            f"--val-data {path}: maps of {val_set.size[0]}x{val_set.size[1]} cells, but the "
            f"training maps are {size[0]}x{size[1]}"
        )
    if len(val_set) == 0:
        raise UsageError(f"--val-data {path} has no {split} scenarios")
    return val_set, {"split": f"--val-data {split}", "maps_held_out": None}


def _networks(cfg: TrainConfig) -> tuple[nn.Module, nn.Module, str | None]:
    """The seeded generator and discriminator, and the resolved ``init_from`` path (if any)
    whose weights the generator now holds."""
    if cfg.unet_width is not None and (
        cfg.model not in BASELINES or not 1 <= cfg.unet_width <= 256
    ):
        raise UsageError(
            f"--width (--unet-width) needs a baseline --model ({', '.join(BASELINES)}) "
            "and a width in 1..256"
        )
    seed_torch(cfg.seed)
    G = define_G(cfg.model, **({} if cfg.unet_width is None else {"base_channels": cfg.unet_width}))
    D = define_D(**({"spectral_norm": True, "norm": "none"} if cfg.spectral_norm else {}))
    init_from = None
    if cfg.init_from is not None:
        init_from = str(Path(cfg.init_from).resolve())
        try:
            warm = load_checkpoint(cfg.init_from, map_location="cpu")
        except CheckpointError as exc:
            raise UsageError(f"--init-from: {exc}") from None
        if warm.get("model_name") != cfg.model or warm.get("model_config") != G.config.to_dict():
            raise UsageError(
                f"--init-from {cfg.init_from}: holds a {warm.get('model_name')!r} generator "
                f"with another configuration than --model {cfg.model}"
            )
        G.load_state_dict(warm["state_dict"])
    return G, D, init_from


def _run_record(
    cfg: TrainConfig,
    G: nn.Module,
    D: nn.Module,
    init_from: str | None,
    splits: tuple[list[_Part], TrainSet, TrainSet, dict[str, Any]],
    device: torch.device,
) -> dict[str, Any]:
    """The run's ``config.json`` record (before its ``result``). With one ``--data``
    dataset, ``data`` is its path and ``dataset`` its identity; with several, ``data``
    lists the paths and ``dataset["parts"]`` gives each one's identity."""
    parts, train_set, val_set, validation = splits

    def identity(part: _Part) -> dict[str, Any]:
        m = part.manifest
        return {k: m.get(k) for k in ("generator_version", "seed")} | {
            "size": list(part.train.size),
            "runs": m.get("runs"),
        }

    totals = {"n_train": len(train_set), "n_val": len(val_set)}
    if len(parts) == 1:
        dataset = identity(parts[0]) | totals
    else:
        parts_ids = [identity(p) | {"n_train": len(p.train)} for p in parts]
        dataset = {"size": list(train_set.size)} | totals | {"parts": parts_ids}
    return {
        "model": cfg.model,
        "model_config": G.config.to_dict(),
        "input_kind": G.input_kind,
        "disc_config": D.config.to_dict(),
        "epochs": cfg.epochs,
        "batch_size": cfg.batch_size,
        "lr_g": cfg.lr_g,
        "lr_d": cfg.lr_d,
        "lr_schedule": cfg.lr_schedule,
        "betas": [cfg.beta1, 0.999],
        "lambda_gan": cfg.lambda_gan,
        "lambda_l1": cfg.lambda_l1,
        "lambda_dice": cfg.lambda_dice,
        "lambda_cldice": cfg.lambda_cldice,
        "gan_mode": cfg.gan_mode,
        "d_every": cfg.d_every,
        "label_smoothing": cfg.label_smoothing,
        "instance_noise": cfg.instance_noise,
        "spectral_norm": cfg.spectral_norm,
        "init_from": init_from,
        "augment": cfg.augment,
        "multiscale": cfg.multiscale,
        "multiscale_sides": list(cfg.multiscale_sides),
        "dice_smooth": LossWeights.dice_smooth,
        "point_radius": train_set.point_radius,
        "target": "mask" if not cfg.teacher else "mask + teacher",
        "seed": cfg.seed,
        "max_train": cfg.max_train,
        "max_val": cfg.max_val,
        "val_fraction": cfg.val_fraction,
        "val_data": None if cfg.val_data is None else str(Path(cfg.val_data).resolve()),
        "validation": validation,
        "dataset": dataset,
        "data": (
            str(parts[0].directory.resolve())
            if len(parts) == 1
            else [str(p.directory.resolve()) for p in parts]
        ),
        "device": device.type,
        "precision": resolve_precision(cfg.precision, device, PROG),
        "workers": cfg.workers,
        "threads": cfg.threads,
    } | _teacher_record(parts, cfg)


def _teacher_record(parts: list[_Part], cfg: TrainConfig) -> dict[str, Any]:
    """``config.json``'s distillation entries (none without ``--teacher``, so a plain run's
    record, and its resumption, are as before)."""
    if not cfg.teacher:
        return {}
    return {
        "teacher_weight": list(cfg.teacher_weight),
        "teacher": [
            {
                "folder": str(p.teacher.directory.resolve()),
                "checkpoint_sha256": p.teacher.record.get("checkpoint_sha256"),
                "views": p.teacher.record.get("views"),
            }
            if p.teacher is not None
            else None
            for p in parts
        ],
    }


def _version_record(cfg: TrainConfig) -> dict[str, Any]:
    """``config.json``'s ``model_version`` (none without ``--model-version``, so an unversioned
    run's record, and its resumption, are as before). Not a resumable key: every checkpoint
    of a run carries the same label."""
    return {"model_version": cfg.model_version} if cfg.model_version else {}


def _resume_state(out: Path, config: dict[str, Any]) -> dict[str, Any] | None:
    """``out/last.pt`` when the run there may be continued with ``config``; None when there
    is nothing to continue (no ``last.pt``, or ``force``). Refuses another run's RUNDIR."""
    old_path = out / "config.json"
    if old_path.is_file():
        try:
            old = json.loads(old_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise UsageError(f"{old_path}: unreadable ({exc}); use --force to start over") from None
        diff = _diff(_identity(old), _identity(config))
        if diff:
            raise UsageError(
                f"{out} holds a run with a different configuration "
                f"({', '.join(diff)}); use --force to discard it"
            )
    last = out / "last.pt"
    if not last.is_file():
        return None
    try:
        state = load_checkpoint(last, map_location="cpu")
    except CheckpointError as exc:
        raise UsageError(f"{exc}; use --force to start over") from None
    stored = state.get("train_config") or {}
    diff = _diff(_identity(stored), _identity(config))
    if diff:
        raise UsageError(
            f"{last} was trained with a different configuration "
            f"({', '.join(diff)}); use --force to discard it"
        )
    extra = state.get("extra") or {}
    for key in ("disc_state_dict", "opt_g", "opt_d", "rng", "history"):
        if key not in extra:
            raise UsageError(
                f"{last}: not a resumable checkpoint (no {key}); use --force to start over"
            )
    return state


def prepare(cfg: TrainConfig | argparse.Namespace) -> TrainingSetup:
    """Validate inputs and assemble everything a run needs; writes nothing.

    Seeds the RNGs (``cfg.seed``) before building the networks, so their initialisation is
    the seed's.

    Args:
        cfg: the run's configuration (an ``lwplan-train`` argument namespace is accepted too).

    Raises:
        UsageError: one line naming the problem (bad option, data, RUNDIR or existing run).
    """
    if isinstance(cfg, argparse.Namespace):
        cfg = TrainConfig.from_namespace(cfg)
    cfg.check()
    out = Path(cfg.out)
    check_out_dir(out)
    dirs = _data_dirs(cfg.data)
    device = _resolve_device(cfg.device)
    splits = _load_splits(dirs, cfg)
    order, family_record = _epoch_order(splits[1], cfg)
    G, D, init_from = _networks(cfg)
    config = _run_record(cfg, G, D, init_from, splits, device) | family_record
    config |= _version_record(cfg)

    resume_state = None
    has_run = out.is_dir() and any((out / f).exists() for f in RUN_FILES)
    if has_run and not cfg.force:
        if not cfg.resume:
            raise UsageError(
                f"{out} already holds a run; use --resume to continue it or --force to discard it"
            )
        resume_state = _resume_state(out, config)
    return TrainingSetup(
        config=config,
        G=G,
        D=D,
        train_set=splits[1],
        val_set=splits[2],
        device=device,
        out=out,
        resume=resume_state,
        discard=has_run and cfg.force,
        order=order,
    )
