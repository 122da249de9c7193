"""Residual UNet baseline ("Res-UNet") with a single input image.

The "Res-Unet" baseline of J. Li et al., "Lightweight Neural Path Planning" (Sec. IV-B/D),
after Z. Zhang, Q. Liu, Y. Wang, "Road Extraction by Deep Residual U-Net" (2018): the
original UNet's five levels and widths (``base, 2 base, ..., 16 base``), with every double
convolution replaced by a *residual unit*, two 3x3 conv + BatchNorm layers whose sum with a
shortcut (identity, or a 1x1 conv + BatchNorm where the width or the resolution changes) goes
through a ReLU. As in Zhang et al. the encoder halves the resolution with a stride-2 first
convolution of each unit instead of max pooling; the decoder doubles it with a 2x2 transposed
conv (halving the channels, as the UNet does), concatenates the skip and applies a residual
unit. The output layer is the comparison's two 1x1 convs, and map and points arrive merged in
ONE channel (:func:`nets.encoding.encode_single_image`).

Every BatchNorm directly follows its convolution inside an ``nn.Sequential``, so
:func:`nets.models.fuse.fuse_batchnorm` folds all of them for inference.

Input ``(B, 1, H, W)``, ``H`` and ``W`` divisible by ``2 ** (depth - 1)`` (16 for the default
five levels). Output ``(B, 1, H, W)`` probabilities in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import nn

from .config import ModelConfig

__all__ = ["ResBlock", "ResUNet", "ResUNetConfig", "resunet"]


# ----------------------------------------------------------------------------- blocks


class ResBlock(nn.Module):
    """Residual unit: ``relu(conv-BN-ReLU-conv-BN(x) + shortcut(x))``.

    Args:
        in_ch: input channels.
        out_ch: output channels.
        stride: stride of the first 3x3 conv (2 halves the resolution).

    Shapes: ``(B, in_ch, H, W) -> (B, out_ch, H / stride, W / stride)``.
    """

    def __init__(self, in_ch: int, out_ch: int, stride: int = 1) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(out_ch),
            nn.ReLU(inplace=True),
            nn.Conv2d(out_ch, out_ch, 3, padding=1, bias=False),
            nn.BatchNorm2d(out_ch),
        )
        self.shortcut: nn.Module
        if stride == 1 and in_ch == out_ch:
            self.shortcut = nn.Identity()
        else:
            self.shortcut = nn.Sequential(
                nn.Conv2d(in_ch, out_ch, 1, stride=stride, bias=False),
                nn.BatchNorm2d(out_ch),
            )
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.body(x) + self.shortcut(x))


class ResUp(nn.Module):
    """2x2 transposed conv (``in_ch -> in_ch / 2``), concat skip, :class:`ResBlock`.

    Shapes: ``(B, in_ch, H, W), (B, in_ch / 2, 2H, 2W) -> (B, out_ch, 2H, 2W)``.
    """

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__()
        self.up = nn.ConvTranspose2d(in_ch, in_ch // 2, 2, stride=2)
        self.block = ResBlock(in_ch, out_ch)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        return self.block(torch.cat([skip, self.up(x)], dim=1))


# ----------------------------------------------------------------------------- model


@dataclass(frozen=True)
class ResUNetConfig(ModelConfig):
    """Architecture of :class:`ResUNet`.

    Attributes:
        base_channels: width of the first level, channels (full width, the UNet's: 64).
        depth: number of levels (5, as the original UNet).
        head_channels: hidden width of the two-1x1-conv head; 0 = ``base_channels``.
    """

    label: ClassVar[str] = "ResUNet"

    base_channels: int = 64
    depth: int = 5
    head_channels: int = 0

    def __post_init__(self) -> None:
        if self.base_channels < 1 or self.depth < 2 or self.head_channels < 0:
            raise ValueError(f"invalid ResUNet config {self}")


class ResUNet(nn.Module):
    """Single-input residual UNet baseline (see module docstring).

    Args:
        config: architecture; defaults to ``ResUNetConfig()`` (full width).

    Shapes: ``(B, 1, H, W) -> (B, 1, H, W)`` probabilities.
    """

    #: Encoding the model expects: ``"single"`` = one merged map + points image.
    input_kind: str = "single"
    #: Number of input channels.
    in_channels: int = 1
    #: Name in the factory registry.
    model_name: str = "resunet"

    def __init__(self, config: ResUNetConfig | None = None) -> None:
        super().__init__()
        cfg = config or ResUNetConfig()
        self.config = cfg
        widths = [cfg.base_channels * 2**i for i in range(cfg.depth)]
        self.inc = ResBlock(1, widths[0])
        self.downs = nn.ModuleList(
            ResBlock(widths[i], widths[i + 1], stride=2) for i in range(cfg.depth - 1)
        )
        self.ups = nn.ModuleList(
            ResUp(widths[i + 1], widths[i]) for i in reversed(range(cfg.depth - 1))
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
        div = 2 ** (self.config.depth - 1)
        if x.ndim != 4 or x.shape[1] != 1:
            raise ValueError(f"ResUNet expects (B, 1, H, W) input, got {tuple(x.shape)}")
        if x.shape[2] % div or x.shape[3] % div:
            raise ValueError(f"ResUNet needs H and W divisible by {div}, got {tuple(x.shape[2:])}")
        feat = self.inc(x)
        skips = [feat]
        for down in self.downs:
            feat = down(feat)
            skips.append(feat)
        skips.pop()
        for up in self.ups:
            feat = up(feat, skips.pop())
        return self.head(feat)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Guidance-map probabilities.

        Args:
            x: ``(B, 1, H, W)`` single-image encoding.

        Returns:
            ``(B, 1, H, W)`` probabilities in [0, 1].
        """
        return torch.sigmoid(self.forward_logits(x))


# ----------------------------------------------------------------------------- factory


def resunet(*, base_channels: int = 64, depth: int = 5, head_channels: int = 0) -> ResUNet:
    """Build a :class:`ResUNet` (see :class:`ResUNetConfig` for the arguments).

    ``base_channels`` is the width: 64 is the full-width network of the comparison, smaller
    values give width-reduced variants (every level scales with it).
    """
    return ResUNet(
        ResUNetConfig(base_channels=base_channels, depth=depth, head_channels=head_channels)
    )
