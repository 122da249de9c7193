"""FCN with Joint Pyramid Upsampling ("Fast-FCN") baseline with a single input image.

The "Fast-FCN" baseline of J. Li et al., "Lightweight Neural Path Planning" (Sec. IV-B/D),
after H. Wu, J. Zhang, K. Huang, K. Liang, Y. Yu, "FastFCN: Rethinking Dilated Convolution in
the Backbone for Semantic Segmentation" (2019): a plain (undilated) residual backbone whose
last three stages feed a *Joint Pyramid Upsampling* (JPU) module, which computes the
high-resolution features a dilated backbone would give at a fraction of its cost; an FCN head
follows, and the result is bilinearly up-sampled to the input size.

At the comparison's feature scale (the UNets' five levels and widths ``base ... 16 base``):

* backbone: level 0 at full resolution, levels 1-4 each halving it with a stride-2 residual
  unit (:class:`nets.models.resunet.ResBlock`), ``blocks`` residual units per level;
* JPU: each of the levels 2, 3, 4 (1/4, 1/8, 1/16 of the input) goes through a 3x3 conv +
  BatchNorm + ReLU to ``jpu_channels``, is up-sampled to 1/4 and concatenated; four parallel
  separable convolutions (3x3 depthwise with dilation 1, 2, 4, 8, then 1x1 pointwise, each with
  BatchNorm, ReLU after the pointwise one) read that and are concatenated again
  (``4 jpu_channels``);
* FCN head: one 3x3 conv + BatchNorm + ReLU to ``jpu_channels / 2`` at 1/4 resolution, 4x
  bilinear up-sampling to the input size, then the comparison's two-1x1-conv output layer.

Map and points arrive merged in ONE channel (:func:`nets.encoding.encode_single_image`).

Input ``(B, 1, H, W)``, ``H`` and ``W`` divisible by 16. Output ``(B, 1, H, W)``
probabilities in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from nets.models.resunet import ResBlock

from .config import ModelConfig

__all__ = ["JPU", "FastFCN", "FastFCNConfig", "fastfcn"]

#: Number of backbone levels (full resolution down to 1/16, as the UNets).
LEVELS = 5
#: Dilation rates of the JPU's four separable convolutions (FastFCN's).
JPU_DILATIONS: tuple[int, ...] = (1, 2, 4, 8)


def _conv_bn_relu(in_ch: int, out_ch: int, kernel: int = 3) -> nn.Sequential:
    """Conv (no bias, 'same' padding) + BatchNorm + ReLU.

    Shapes: ``(B, in_ch, H, W) -> (B, out_ch, H, W)``.
    """
    return nn.Sequential(
        nn.Conv2d(in_ch, out_ch, kernel, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(out_ch),
        nn.ReLU(inplace=True),
    )


def _resize(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """Bilinear resize of ``x`` to the spatial size of ``like``."""
    return F.interpolate(x, size=like.shape[-2:], mode="bilinear", align_corners=False)


class SeparableConv(nn.Module):
    """Dilated 3x3 depthwise conv + BN, 1x1 pointwise conv + BN + ReLU.

    Shapes: ``(B, in_ch, H, W) -> (B, out_ch, H, W)``.
    """

    def __init__(self, in_ch: int, out_ch: int, dilation: int) -> None:
        super().__init__()
        self.depthwise = nn.Sequential(
            nn.Conv2d(
                in_ch, in_ch, 3, padding=dilation, dilation=dilation, groups=in_ch, bias=False
            ),
            nn.BatchNorm2d(in_ch),
        )
        self.pointwise = _conv_bn_relu(in_ch, out_ch, kernel=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pointwise(self.depthwise(x))


class JPU(nn.Module):
    """Joint Pyramid Upsampling over three backbone levels.

    Args:
        in_channels: channels of the three inputs, finest first.
        channels: width of each projected input and of each dilated branch.
        dilations: dilation rates of the parallel separable convolutions.

    Shapes: ``(B, c0, H, W), (B, c1, H/2, W/2), (B, c2, H/4, W/4)
    -> (B, len(dilations) * channels, H, W)``.
    """

    def __init__(
        self,
        in_channels: tuple[int, int, int],
        channels: int,
        dilations: tuple[int, ...] = JPU_DILATIONS,
    ) -> None:
        super().__init__()
        self.project = nn.ModuleList(_conv_bn_relu(c, channels) for c in in_channels)
        joint = len(in_channels) * channels
        self.dilated = nn.ModuleList(SeparableConv(joint, channels, d) for d in dilations)

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        projected = [proj(f) for proj, f in zip(self.project, feats, strict=True)]
        finest = projected[0]
        joint = torch.cat([finest, *(_resize(p, finest) for p in projected[1:])], dim=1)
        return torch.cat([branch(joint) for branch in self.dilated], dim=1)


@dataclass(frozen=True)
class FastFCNConfig(ModelConfig):
    """Architecture of :class:`FastFCN`.

    Attributes:
        base_channels: width of backbone level 0, channels (full width, the UNets': 64).
        blocks: residual units per backbone level.
        jpu_channels: width of the JPU's projections and branches; 0 = ``8 * base_channels``
            (512 at full width, FastFCN's).
        head_channels: hidden width of the two-1x1-conv output layer; 0 = ``base_channels``.
    """

    label: ClassVar[str] = "FastFCN"

    base_channels: int = 64
    blocks: int = 2
    jpu_channels: int = 0
    head_channels: int = 0

    def __post_init__(self) -> None:
        if (
            self.base_channels < 1
            or self.blocks < 1
            or self.jpu_channels < 0
            or self.head_channels < 0
            or (self.jpu_channels or 8 * self.base_channels) < 2
        ):
            raise ValueError(f"invalid FastFCN config {self}")


class FastFCN(nn.Module):
    """Single-input FCN + JPU baseline (see module docstring).

    Args:
        config: architecture; defaults to ``FastFCNConfig()`` (full width).

    Shapes: ``(B, 1, H, W) -> (B, 1, H, W)`` probabilities.
    """

    #: Encoding the model expects: ``"single"`` = one merged map + points image.
    input_kind: str = "single"
    #: Number of input channels.
    in_channels: int = 1
    #: Name in the factory registry.
    model_name: str = "fastfcn"

    def __init__(self, config: FastFCNConfig | None = None) -> None:
        super().__init__()
        cfg = config or FastFCNConfig()
        self.config = cfg
        widths = [cfg.base_channels * 2**i for i in range(LEVELS)]
        levels: list[nn.Module] = []
        for i, w in enumerate(widths):
            first = ResBlock(1 if i == 0 else widths[i - 1], w, stride=1 if i == 0 else 2)
            levels.append(nn.Sequential(first, *(ResBlock(w, w) for _ in range(cfg.blocks - 1))))
        self.backbone = nn.ModuleList(levels)
        jpu = cfg.jpu_channels or 8 * cfg.base_channels
        self.jpu = JPU((widths[2], widths[3], widths[4]), jpu)
        fcn = jpu // 2
        self.fcn_head = _conv_bn_relu(len(JPU_DILATIONS) * jpu, fcn)
        head = cfg.head_channels or cfg.base_channels
        self.head = nn.Sequential(
            nn.Conv2d(fcn, head, 1),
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
        div = 2 ** (LEVELS - 1)
        if x.ndim != 4 or x.shape[1] != 1:
            raise ValueError(f"FastFCN expects (B, 1, H, W) input, got {tuple(x.shape)}")
        if x.shape[2] % div or x.shape[3] % div:
            raise ValueError(f"FastFCN needs H and W divisible by {div}, got {tuple(x.shape[2:])}")
        feats: list[torch.Tensor] = []
        feat = x
        for level in self.backbone:
            feat = level(feat)
            feats.append(feat)
        quarter = self.fcn_head(self.jpu(feats[2:]))
        return self.head(_resize(quarter, x))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Guidance-map probabilities.

        Args:
            x: ``(B, 1, H, W)`` single-image encoding.

        Returns:
            ``(B, 1, H, W)`` probabilities in [0, 1].
        """
        return torch.sigmoid(self.forward_logits(x))


def fastfcn(
    *, base_channels: int = 64, blocks: int = 2, jpu_channels: int = 0, head_channels: int = 0
) -> FastFCN:
    """Build a :class:`FastFCN` (see :class:`FastFCNConfig` for the arguments).

    ``base_channels`` is the width: 64 is the full-width network of the comparison, smaller
    values give width-reduced variants (backbone, JPU and head scale with it).
    """
    return FastFCN(
        FastFCNConfig(
            base_channels=base_channels,
            blocks=blocks,
            jpu_channels=jpu_channels,
            head_channels=head_channels,
        )
    )
