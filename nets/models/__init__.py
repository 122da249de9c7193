"""Generator networks and their registry (pure PyTorch; no training code).

* :mod:`nets.models.lwnet` -- the paper's lightweight dual-input generator ("lwnet").
* :mod:`nets.models.unet` -- the original-UNet single-input baseline ("unet", the
  comparison's Orig-UNet).
* :mod:`nets.models.resunet` -- the residual UNet baseline ("resunet", Res-UNet).
* :mod:`nets.models.nestunet` -- the nested UNet++ baseline ("nestunet", Nest-UNet).
* :mod:`nets.models.fastfcn` -- the FCN + Joint Pyramid Upsampling baseline ("fastfcn",
  Fast-FCN).

The four baselines are the paper's comparison networks (Sec. IV, Table I): the same feature
scale (five levels, ``base_channels`` 64 at full width), an output layer of two 1x1 convs, and
one encoding path fed the map and the task points merged on one image (``input_kind``
``"single"``). Their ``base_channels`` argument is the width; smaller values give
width-reduced variants that train on a CPU.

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
from nets.models.fastfcn import FastFCN, FastFCNConfig, fastfcn
from nets.models.lwnet import LWNet, LWNetConfig, lwnet
from nets.models.nestunet import NestUNet, NestUNetConfig, nestunet
from nets.models.resunet import ResUNet, ResUNetConfig, resunet
from nets.models.unet import UNet, UNetConfig, unet

__all__ = [
    "BASELINES",
    "GENERATORS",
    "FastFCN",
    "FastFCNConfig",
    "LWNet",
    "LWNetConfig",
    "NestUNet",
    "NestUNetConfig",
    "ResUNet",
    "ResUNetConfig",
    "UNet",
    "UNetConfig",
    "build_generator",
    "fastfcn",
    "generator_spec",
    "lwnet",
    "nestunet",
    "resunet",
    "to_model_input",
    "unet",
]

#: Generator constructors by name (a plain dict, no import-by-name magic).
GENERATORS: dict[str, Callable[..., nn.Module]] = {
    "lwnet": lwnet,
    "unet": unet,
    "resunet": resunet,
    "nestunet": nestunet,
    "fastfcn": fastfcn,
}

#: The comparison's baselines (registry names), in the paper's Table I order; each takes a
#: ``base_channels`` width argument.
BASELINES: tuple[str, ...] = ("unet", "resunet", "nestunet", "fastfcn")


def generator_spec(model: nn.Module) -> dict[str, Any]:
    """The plain-dict description from which :func:`build_generator` rebuilds ``model``.

    Returns:
        ``{"model_name": str, "model_config": dict}``.
    """
    return {"model_name": model.model_name, "model_config": model.config.to_dict()}


def build_generator(spec: dict[str, Any]) -> nn.Module:
    """Rebuild a generator from :func:`generator_spec` output (e.g. a checkpoint's).

    Args:
        spec: ``{"model_name": <a key of GENERATORS>, "model_config": {...}}``.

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
