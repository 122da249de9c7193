"""Generator checkpoints: atomic save, safe (``weights_only``) load.

A checkpoint is one ``torch.save`` file holding a plain dict:

==================  =============================================================
key                 value
==================  =============================================================
``kind``            ``"lwplan-nets-checkpoint"``
``format_version``  :data:`FORMAT_VERSION`
``model_name``      ``"lwnet"`` or ``"unet"`` (key of :data:`nets.models.GENERATORS`)
``model_config``    the model's config as a plain dict (``config.to_dict()``)
``input_kind``      ``"dual"`` or ``"single"`` (how to encode the input)
``state_dict``      generator weights
``train_config``    dict of the training configuration (or ``{}``)
``metrics``         dict of validation metrics (or ``{}``)
``epoch``           number of completed epochs (or ``None``)
``model_version``   optional: the model's version label, e.g. ``"1.0"``
                    (:func:`nets.onnx_format.model_version_problem` gives the rule);
                    absent in unversioned checkpoints and in those written before it
                    existed
``extra``           anything else needed to resume training (discriminator and
                    optimiser states, RNG states, history); only tensors, numbers,
                    strings, lists, tuples, dicts and ``None``
==================  =============================================================

Loading uses ``torch.load(..., weights_only=True)`` ONLY, so a crafted file cannot run
code. Any problem -- missing, truncated or corrupt file, a pickle that is not
weights-only, a wrong format, or weights that do not fit the stored architecture --
raises :class:`CheckpointError` with a one-line message naming the file.

Resources are bounded before anything is built: the stored ``model_config`` is checked against
:data:`CONFIG_LIMITS`, the network is first laid out on PyTorch's ``meta`` device (shapes only,
no memory) and must have at most :data:`MAX_PARAMETERS` parameters and exactly the shapes of the
stored weights. Only then is it built for real, so a small file cannot make the loader allocate
more than its own weights.

:func:`load_generator` is what the run-time planner plugin calls; this module imports
only torch, :mod:`nets.models` and :mod:`nets.fileio` (no training code).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import nn

from nets.fileio import atomic_writer
from nets.models import build_generator, generator_spec
from nets.models.fuse import fold_for_inference
from nets.onnx_format import model_version_problem

__all__ = [
    "FORMAT_VERSION",
    "KIND",
    "CONFIG_LIMITS",
    "MAX_PARAMETERS",
    "CheckpointError",
    "check_device",
    "check_model_config",
    "check_model_version",
    "load_checkpoint",
    "load_generator",
    "save_checkpoint",
]

#: Version of the checkpoint dict layout.
FORMAT_VERSION: int = 1
#: Marker identifying our checkpoints.
KIND: str = "lwplan-nets-checkpoint"

_REQUIRED = ("kind", "format_version", "model_name", "model_config", "state_dict")

#: Largest value of a ``model_config`` field, by the end of its name (widths, block counts,
#: levels, dilation rates); the shipped lwnet uses at most 256 channels and 3 blocks, the UNet
#: baseline 64 base channels and 5 levels.
CONFIG_LIMITS: dict[str, int] = {"channels": 2048, "blocks": 16, "depth": 8, "dilations": 64}
#: Longest list in a ``model_config`` (the lwnet has four stages).
MAX_CONFIG_LIST = 8
#: Largest network a checkpoint may describe (the UNet baseline has 31 M parameters).
MAX_PARAMETERS: int = 64_000_000


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, unsafe, of the wrong format or architecture."""


def _one_line(exc: BaseException, limit: int = 200) -> str:
    """A short single-line summary of an exception (torch's messages span lines)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    if not lines:
        return type(exc).__name__
    if lines[0].startswith("Weights only load failed"):
        # The useful part is the line naming the refused global / instruction.
        detail = [
            ln for ln in lines[1:] if not ln.startswith(("Check the documentation", "Re-running"))
        ]
        msg = "refused by the weights-only unpickler" + (f": {detail[0]}" if detail else "")
    else:
        msg = " ".join(lines[:2])
    return msg if len(msg) <= limit else msg[: limit - 3] + "..."


def check_model_config(name: str, config: dict[str, Any]) -> None:
    """Refuse a ``model_config`` with values beyond :data:`CONFIG_LIMITS` before building.

    Args:
        name: the checkpoint's file name, for the message.
        config: the stored ``model_config``.

    Raises:
        CheckpointError: a value that is not a non-negative integer (or a list of them), a list
            longer than :data:`MAX_CONFIG_LIST`, or a value above its limit.
    """
    for key, value in config.items():
        limit = next((v for k, v in CONFIG_LIMITS.items() if str(key).endswith(k)), 4096)
        values = value if isinstance(value, (list, tuple)) else [value]
        if len(values) > MAX_CONFIG_LIST:
            raise CheckpointError(
                f"checkpoint {name}: model_config {key} has {len(values)} entries "
                f"(at most {MAX_CONFIG_LIST})"
            )
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= limit:
                raise CheckpointError(
                    f"checkpoint {name}: model_config {key}={value!r} is outside the limits "
                    f"(integers 0..{limit})"
                )


def check_model_version(value: object, what: str = "model_version") -> str:
    """``value`` as a model version label; ``None`` and ``""`` mean unversioned (``""``).

    Args:
        value: the label, e.g. ``"1.0"``.
        what: how the message names it (e.g. ``"checkpoint X: model_version"``).

    Raises:
        CheckpointError: one line naming the problem (not a string, too long, characters
            other than letters, digits and ``. _ + -``).
    """
    if value is None or value == "":
        return ""
    problem = model_version_problem(value)
    if problem:
        raise CheckpointError(f"{what} {problem}")
    return str(value)


def check_device(device: str | torch.device) -> torch.device:
    """The torch device for ``device`` if this machine can use it.

    Args:
        device: "cpu", "cuda" or "cuda:N".

    Raises:
        CheckpointError: an unknown device name, CUDA asked for on a PyTorch build without
            CUDA or a machine without a visible GPU, or a GPU index that does not exist.
    """
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise CheckpointError(f"unknown device {device!r}; use cpu or cuda (cuda:N)") from None
    if dev.type == "cuda":
        if torch.version.cuda is None:
            raise CheckpointError(
                f"device {device!r}: this PyTorch build has no CUDA support (use cpu)"
            )
        if not torch.cuda.is_available():
            raise CheckpointError(f"device {device!r}: no CUDA GPU is visible (use cpu)")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise CheckpointError(
                f"device {device!r}: only {torch.cuda.device_count()} CUDA GPU(s) are visible"
            )
    elif dev.type != "cpu":
        raise CheckpointError(f"device {device!r} is not supported; use cpu or cuda")
    return dev


def _check_shapes(name: str, data: dict[str, Any]) -> None:
    """Lay the network out on the meta device and compare it with the stored weights."""
    try:
        with torch.device("meta"):
            skeleton = build_generator(data)
    except (ValueError, TypeError) as exc:
        raise CheckpointError(
            f"checkpoint {name}: bad model description ({_one_line(exc)})"
        ) from None
    n_params = sum(p.numel() for p in skeleton.parameters())
    if n_params > MAX_PARAMETERS:
        raise CheckpointError(
            f"checkpoint {name}: its model_config describes {n_params:,} parameters "
            f"(at most {MAX_PARAMETERS:,})"
        )
    expected = {k: tuple(v.shape) for k, v in skeleton.state_dict().items()}
    stored = data["state_dict"]
    bad = [k for k, v in stored.items() if not isinstance(v, torch.Tensor)]
    if bad:
        raise CheckpointError(f"checkpoint {name}: state_dict entry {bad[0]!r} is not a tensor")
    got = {k: tuple(v.shape) for k, v in stored.items()}
    if got != expected:
        missing = sorted(set(expected) - set(got))
        wrong = sorted(k for k in set(expected) & set(got) if expected[k] != got[k])
        unexpected = sorted(set(got) - set(expected))
        if wrong:
            detail = f"{wrong[0]} is {got[wrong[0]]}, the architecture needs {expected[wrong[0]]}"
        elif missing:
            detail = f"{len(missing)} tensors missing, e.g. {missing[0]}"
        else:
            detail = f"{len(unexpected)} unexpected tensors, e.g. {unexpected[0]}"
        raise CheckpointError(
            f"checkpoint {name}: weights do not match the {data['model_name']} architecture "
            f"({detail})"
        )


def save_checkpoint(
    path: str | os.PathLike[str],
    model: nn.Module,
    *,
    train_config: dict[str, Any] | None = None,
    metrics: dict[str, Any] | None = None,
    epoch: int | None = None,
    extra: dict[str, Any] | None = None,
    model_version: str | None = None,
) -> Path:
    """Save a generator checkpoint atomically (:func:`nets.fileio.atomic_writer`).

    Args:
        path: destination file; its directory is created if needed.
        model: a generator from :mod:`nets.models` (has ``model_name``, ``config``).
        train_config: training configuration to store.
        metrics: validation metrics to store.
        epoch: number of completed epochs.
        extra: resume state (must be weights-only loadable: tensors, numbers, str,
            lists, tuples, dicts, ``None``).
        model_version: the model's version label, e.g. ``"1.0"`` (None or ``""``: unversioned,
            no ``model_version`` key is written).

    Returns:
        The path written.

    Raises:
        CheckpointError: ``model_version`` is not a valid label (nothing is written).
    """
    path = Path(path)
    version = check_model_version(model_version)
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    payload: dict[str, Any] = {
        "kind": KIND,
        "format_version": FORMAT_VERSION,
        **generator_spec(model),
        "input_kind": model.input_kind,
        "state_dict": state,
        "train_config": dict(train_config or {}),
        "metrics": dict(metrics or {}),
        "epoch": epoch,
        "extra": dict(extra or {}),
    }
    if version:
        payload["model_version"] = version
    with atomic_writer(path, make_parents=True) as fh:
        torch.save(payload, fh)
    return path


def load_checkpoint(
    path: str | os.PathLike[str], map_location: str | torch.device = "cpu"
) -> dict[str, Any]:
    """Load and validate a checkpoint dict with ``weights_only=True``.

    Args:
        path: checkpoint file.
        map_location: device for the loaded tensors.

    Returns:
        The checkpoint dict (see module docstring).

    Raises:
        CheckpointError: one-line message naming the file.
    """
    name = os.fspath(path)
    if not os.path.isfile(name):
        raise CheckpointError(f"checkpoint {name}: file not found")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data = torch.load(name, map_location=map_location, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure means "not a safe checkpoint"
        raise CheckpointError(
            f"checkpoint {name}: corrupt, truncated or not a weights-only file ({_one_line(exc)})"
        ) from None
    if not isinstance(data, dict) or data.get("kind") != KIND:
        raise CheckpointError(f"checkpoint {name}: not an lwplan nets checkpoint")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise CheckpointError(f"checkpoint {name}: missing keys {', '.join(missing)}")
    if data["format_version"] != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {name}: format_version {data['format_version']!r} is not supported "
            f"(expected {FORMAT_VERSION})"
        )
    if not isinstance(data["state_dict"], dict) or not isinstance(data["model_config"], dict):
        raise CheckpointError(f"checkpoint {name}: state_dict/model_config are not dicts")
    if "model_version" in data:
        check_model_version(data["model_version"], f"checkpoint {name}: model_version")
    return data


def load_generator(
    path: str | os.PathLike[str],
    device: str | torch.device = "cpu",
    channels_last: bool = True,
    fuse_bn: bool = True,
) -> tuple[nn.Module, dict[str, Any]]:
    """Rebuild a generator from a checkpoint, ready for inference.

    Args:
        path: checkpoint file.
        device: device to put the model on.
        channels_last: store the weights channels-last (faster depthwise convs on
            CPU; inputs may stay in the default layout, outputs are numerically the
            same up to float rounding).
        fuse_bn: fold each BatchNorm into the convolution before it and merge the
            generator's first layers where it can (:func:`nets.models.fuse.fold_for_inference`:
            the same outputs up to float rounding, less CPU time in PyTorch eager). The
            folded model has no BatchNorm parameters (``info["bn_folded"]`` says how many
            were folded, ``info["stem_merged"]`` whether the stem was merged), so ``False``
            for a model whose parameters are counted, saved or trained.

    Returns:
        ``(model, info)``: the model in eval mode on ``device`` and the checkpoint's
        other entries (``model_name``, ``model_config``, ``input_kind``,
        ``train_config``, ``metrics``, ``epoch``, ``model_version`` (``""`` when the checkpoint
        has none), ``path``, ``bn_folded``, ``stem_merged``; no weights, no resume state).

    Raises:
        CheckpointError: one-line message naming the file, also when the stored
            weights do not match the stored architecture, the architecture is beyond the
            limits (checked before it is built), or ``device`` cannot be used.
    """
    name = os.fspath(path)
    dev = check_device(device)
    data = load_checkpoint(name, map_location="cpu")
    check_model_config(name, data["model_config"])
    _check_shapes(name, data)
    try:
        model = build_generator(data)
    except (ValueError, TypeError) as exc:
        raise CheckpointError(
            f"checkpoint {name}: bad model description ({_one_line(exc)})"
        ) from None
    try:
        model.load_state_dict(data["state_dict"], strict=True)
    except (RuntimeError, KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"checkpoint {name}: weights do not match the {data['model_name']} architecture "
            f"({_one_line(exc)})"
        ) from None
    model.eval()
    fold = fold_for_inference(model) if fuse_bn else None
    layout = torch.channels_last if channels_last else torch.contiguous_format
    model.to(device=dev, memory_format=layout).eval()
    info = {
        k: data.get(k)
        for k in ("model_name", "model_config", "input_kind", "train_config", "metrics", "epoch")
    }
    info["input_kind"] = model.input_kind
    info["model_version"] = data.get("model_version") or ""
    info["path"] = name
    info["bn_folded"] = fold.bn_folded if fold else 0
    info["stem_merged"] = fold.stem_merged if fold else False
    return model, info
