"""Nested UNet baseline ("Nest-UNet", UNet++) with a single input image.

The "Nest-Unet" baseline of J. Li et al., "Lightweight Neural Path Planning" (Sec. IV-B/D),
after Z. Zhou, M. M. Rahman Siddiquee, N. Tajbakhsh, J. Liang, "UNet++: A Nested U-Net
Architecture for Medical Image Segmentation" (2018). Its nodes ``X[i][j]`` form a triangle:

* ``X[i][0]`` is the backbone encoder, the original UNet's contracting path (five levels,
  widths ``base, 2 base, ..., 16 base``, 2x2 max pooling between levels);
* every other node ``X[i][j]`` (``j >= 1``, ``i + j <= depth - 1``) is a double 3x3 conv +
  BatchNorm + ReLU block on the concatenation of all earlier nodes of its level,
  ``X[i][0] ... X[i][j-1]`` (the nested dense skip paths), and the 2x bilinear up-sampling of
  ``X[i+1][j-1]``; it has the width of its level.

The output is taken from the last full-resolution node ``X[0][depth-1]`` (no deep
supervision) through the comparison's two-1x1-conv output layer. Map and points arrive merged
in ONE channel (:func:`nets.encoding.encode_single_image`).

Input ``(B, 1, H, W)``, ``H`` and ``W`` divisible by ``2 ** (depth - 1)`` (16 for the default
five levels). Output ``(B, 1, H, W)`` probabilities in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from nets.models.unet import DoubleConv

from .config import ModelConfig

__all__ = ["NestUNet", "NestUNetConfig", "nestunet"]


@dataclass(frozen=True)
class NestUNetConfig(ModelConfig):
    """Architecture of :class:`NestUNet`.

    Attributes:
        base_channels: width of the first level, channels (full width, the UNet's: 64).
        depth: number of levels (5, as the original UNet).
        head_channels: hidden width of the two-1x1-conv head; 0 = ``base_channels``.
    """

    label: ClassVar[str] = "NestUNet"

    base_channels: int = 64
    depth: int = 5
    head_channels: int = 0

    def __post_init__(self) -> None:
        if self.base_channels < 1 or self.depth < 2 or self.head_channels < 0:
            raise ValueError(f"invalid NestUNet config {self}")


def _up2(x: torch.Tensor) -> torch.Tensor:
    """2x bilinear up-sampling: ``(B, C, H, W) -> (B, C, 2H, 2W)``."""
    return F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)


class NestUNet(nn.Module):
    """Single-input UNet++ baseline (see module docstring).

    Args:
        config: architecture; defaults to ``NestUNetConfig()`` (full width).

    Shapes: ``(B, 1, H, W) -> (B, 1, H, W)`` probabilities.
    """

    #: Encoding the model expects: ``"single"`` = one merged map + points image.
    input_kind: str = "single"
    #: Number of input channels.
    in_channels: int = 1
    #: Name in the factory registry.
    model_name: str = "nestunet"

    def __init__(self, config: NestUNetConfig | None = None) -> None:
        super().__init__()
        cfg = config or NestUNetConfig()
        self.config = cfg
        n = cfg.depth
        widths = [cfg.base_channels * 2**i for i in range(n)]
        self.pool = nn.MaxPool2d(2)
        # encoder[i] = X[i][0]
        self.encoder = nn.ModuleList(
            DoubleConv(1 if i == 0 else widths[i - 1], widths[i]) for i in range(n)
        )
        # nested[j - 1][i] = X[i][j], for j = 1 .. n-1 and i = 0 .. n-1-j
        self.nested = nn.ModuleList(
            nn.ModuleList(
                DoubleConv(j * widths[i] + widths[i + 1], widths[i]) for i in range(n - j)
            )
            for j in range(1, n)
        )
        head = cfg.head_channels or cfg.base_channels
        self.head = nn.Sequential(
            nn.Conv2d(widths[0], head, 1),
            nn.ReLU(inplace=True),
            nn.Conv2d(head, 1, 1),
        )

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        """Pre-sigmoid output.

        Args:
            x: ``(B, 1, H, W)`` single-image encoding.

        Returns:
            ``(B, 1, H, W)`` logits.
        """
        n = self.config.depth
        div = 2 ** (n - 1)
        if x.ndim != 4 or x.shape[1] != 1:
            raise ValueError(f"NestUNet expects (B, 1, H, W) input, got {tuple(x.shape)}")
        if x.shape[2] % div or x.shape[3] % div:
            raise ValueError(f"NestUNet needs H and W divisible by {div}, got {tuple(x.shape[2:])}")
        # nodes[i] holds X[i][0], X[i][1], ... as they are computed
        nodes: list[list[torch.Tensor]] = []
        feat = x
        for i, enc in enumerate(self.encoder):
            feat = enc(feat if i == 0 else self.pool(feat))
            nodes.append([feat])
        for j, column in enumerate(self.nested, start=1):
            for i, block in enumerate(column):
                inputs = [*nodes[i][:j], _up2(nodes[i + 1][j - 1])]
                nodes[i].append(block(torch.cat(inputs, dim=1)))
        return self.head(nodes[0][n - 1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Guidance-map probabilities.

        Args:
            x: ``(B, 1, H, W)`` single-image encoding.

        Returns:
            ``(B, 1, H, W)`` probabilities in [0, 1].
        """
        return torch.sigmoid(self.forward_logits(x))


def nestunet(*, base_channels: int = 64, depth: int = 5, head_channels: int = 0) -> NestUNet:
    """Build a :class:`NestUNet` (see :class:`NestUNetConfig` for the arguments).

    ``base_channels`` is the width: 64 is the full-width network of the comparison, smaller
    values give width-reduced variants (every level scales with it).
    """
    return NestUNet(
        NestUNetConfig(base_channels=base_channels, depth=depth, head_channels=head_channels)
    )
