"""Original UNet baseline with a single input image.

The "Orig-Unet" baseline of J. Li et al., "Lightweight Neural Path Planning"
(Sec. IV-B/D), after O. Ronneberger et al., "U-Net" (2015): five levels of the
contracting and expanding paths (widths ``base, 2 base, ..., 16 base``), double 3x3
conv + BatchNorm + ReLU per level, 2x2 max pooling down and 2x2 transposed conv up,
and -- like every generator in the paper's comparison -- an output layer of two 1x1
convs. Map and points arrive merged in ONE channel
(:func:`nets.encoding.encode_single_image`).

Input ``(B, 1, H, W)``, ``H`` and ``W`` divisible by ``2 ** (depth - 1)`` (16 for the
default five levels). Output ``(B, 1, H, W)`` probabilities in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import nn

from .config import ModelConfig

__all__ = ["UNet", "UNetConfig", "unet"]


# ----------------------------------------------------------------------------- blocks


class DoubleConv(nn.Module):
    """(3x3 conv -> BatchNorm -> ReLU) x 2.

    Shapes: ``(B, in_ch, H, W) -> (B, out_ch, H, W)``.
    """

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(in_ch, out_ch, 3, padding=1, bias=False),
            nn.BatchNorm2d(out_ch),
            nn.ReLU(inplace=True),
            nn.Conv2d(out_ch, out_ch, 3, padding=1, bias=False),
            nn.BatchNorm2d(out_ch),
            nn.ReLU(inplace=True),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body(x)


class Up(nn.Module):
    """2x2 transposed conv (halving channels), concat skip, :class:`DoubleConv`.

    Shapes: ``(B, in_ch, H, W), (B, in_ch / 2, 2H, 2W) -> (B, out_ch, 2H, 2W)``.
    """

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__()
        self.up = nn.ConvTranspose2d(in_ch, in_ch // 2, 2, stride=2)
        self.conv = DoubleConv(in_ch, out_ch)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        return self.conv(torch.cat([skip, self.up(x)], dim=1))


# ----------------------------------------------------------------------------- model


@dataclass(frozen=True)
class UNetConfig(ModelConfig):
    """Architecture of :class:`UNet`.

    Attributes:
        base_channels: width of the first level (original UNet: 64).
        depth: number of levels (original UNet: 5).
        head_channels: hidden width of the two-1x1-conv head; 0 = ``base_channels``.
    """

    label: ClassVar[str] = "UNet"

    base_channels: int = 64
    depth: int = 5
    head_channels: int = 0

    def __post_init__(self) -> None:
        if self.base_channels < 1 or self.depth < 2 or self.head_channels < 0:
            raise ValueError(f"invalid UNet config {self}")


class UNet(nn.Module):
    """Single-input UNet baseline (see module docstring).

    Args:
        config: architecture; defaults to ``UNetConfig()`` (the original UNet).

    Shapes: ``(B, 1, H, W) -> (B, 1, H, W)`` probabilities.
    """

    #: Encoding the model expects: ``"single"`` = one merged map + points image.
    input_kind: str = "single"
    #: Number of input channels.
    in_channels: int = 1
    #: Name in the factory registry.
    model_name: str = "unet"

    def __init__(self, config: UNetConfig | None = None) -> None:
        super().__init__()
        cfg = config or UNetConfig()
        self.config = cfg
        widths = [cfg.base_channels * 2**i for i in range(cfg.depth)]
        self.inc = DoubleConv(1, widths[0])
        self.pool = nn.MaxPool2d(2)
        self.downs = nn.ModuleList(
            DoubleConv(widths[i], widths[i + 1]) for i in range(cfg.depth - 1)
        )
        self.ups = nn.ModuleList(
            Up(widths[i + 1], widths[i]) for i in reversed(range(cfg.depth - 1))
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
            raise ValueError(f"UNet expects (B, 1, H, W) input, got {tuple(x.shape)}")
        if x.shape[2] % div or x.shape[3] % div:
            raise ValueError(f"UNet needs H and W divisible by {div}, got {tuple(x.shape[2:])}")
        feat = self.inc(x)
        skips = [feat]
        for down in self.downs:
            feat = down(self.pool(feat))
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


def unet(**cfg: Any) -> UNet:
    """Build a :class:`UNet` from keyword config values (see :class:`UNetConfig`)."""
    return UNet(UNetConfig.from_dict(cfg))
