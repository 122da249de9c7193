"""Generator networks and their registry (pure PyTorch; no training code).

* :mod:`nets.models.lwnet` -- the paper's lightweight dual-input generator ("lwnet").
* :mod:`nets.models.unet` -- the original-UNet single-input baseline ("unet").

The PatchGAN + CBAM discriminator is training-only and lives in
:mod:`nets.training.discriminator`.

Every generator has the class attributes ``model_name``, ``input_kind`` (``"dual"``:
``(B, 2, H, W)`` map + points, or ``"single"``: ``(B, 1, H, W)`` merged image) and
``in_channels``, a ``config`` dataclass with ``to_dict()``, ``forward(x)`` returning
probabilities and ``forward_logits(x)``. Use :func:`to_model_input` to turn the dual
encoding into what a given generator expects.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from torch import nn

from nets.encoding import POINT_VALUE
from nets.models.lwnet import LWNet, LWNetConfig, lwnet
from nets.models.unet import UNet, UNetConfig, unet

__all__ = [
    "GENERATORS",
    "LWNet",
    "LWNetConfig",
    "UNet",
    "UNetConfig",
    "build_generator",
    "generator_spec",
    "lwnet",
    "to_model_input",
    "unet",
]

#: Generator constructors by name (a plain dict, no import-by-name magic).
GENERATORS: dict[str, Callable[..., nn.Module]] = {"lwnet": lwnet, "unet": unet}


def generator_spec(model: nn.Module) -> dict[str, Any]:
    """The plain-dict description from which :func:`build_generator` rebuilds ``model``.

    Returns:
        ``{"model_name": str, "model_config": dict}``.
    """
    return {"model_name": model.model_name, "model_config": model.config.to_dict()}


def build_generator(spec: dict[str, Any]) -> nn.Module:
    """Rebuild a generator from :func:`generator_spec` output (e.g. a checkpoint's).

    Args:
        spec: ``{"model_name": "lwnet" | "unet", "model_config": {...}}``.

    Returns:
        A freshly initialised generator (weights not loaded).

    Raises:
        ValueError: unknown name or invalid config.
    """
    name = spec.get("model_name")
    if name not in GENERATORS:
        raise ValueError(f"unknown generator {name!r}; expected one of {sorted(GENERATORS)}")
    cfg = spec.get("model_config") or {}
    if not isinstance(cfg, dict):
        raise ValueError(f"model_config must be a dict, got {type(cfg).__name__}")
    try:
        return GENERATORS[name](**cfg)
    except TypeError as exc:
        raise ValueError(f"invalid {name} config: {exc}") from None


def to_model_input(dual: torch.Tensor, input_kind: str) -> torch.Tensor:
    """Turn a batch of dual encodings into a generator's expected input.

    Args:
        dual: ``(B, 2, H, W)`` from :func:`nets.encoding.encode_task`.
        input_kind: the generator's ``input_kind`` (``"dual"`` or ``"single"``).

    Returns:
        ``dual`` itself, or ``(B, 1, H, W)`` single images (points painted as
        :data:`nets.encoding.POINT_VALUE` over the map).
    """
    if input_kind == "dual":
        return dual
    if input_kind == "single":
        pts = dual[:, 1:2] > 0
        return torch.where(pts, torch.full_like(dual[:, 0:1], POINT_VALUE), dual[:, 0:1])
    raise ValueError(f"unknown input_kind {input_kind!r}")
