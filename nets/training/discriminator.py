"""PatchGAN discriminator with CBAM attention.

The discriminator of J. Li et al., "Lightweight Neural Path Planning" (Sec. III-B):
modified from the pix2pix PatchGAN (P. Isola et al., 2017), four layers of
Conv + Norm + ReLU + max pooling, with a CBAM attention module (S. Woo et al., 2018:
channel attention then spatial attention) after the second layer. A final 3x3 conv
maps the features to one logit per patch.

Input ``(B, 3, H, W)``: environment map, points map and a guidance map (generated or
ground truth), ``H`` and ``W`` divisible by 16. Output ``(B, 1, H / 16, W / 16)``
patch logits (no sigmoid; pair with :class:`nets.training.losses.GANLoss`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
from torch import nn

__all__ = ["CBAM", "PatchDiscriminator", "PatchDiscriminatorConfig", "patch_discriminator"]


# ----------------------------------------------------------------------------- blocks


def _norm(kind: str, ch: int) -> nn.Module:
    if kind == "batch":
        return nn.BatchNorm2d(ch)
    if kind == "instance":
        return nn.InstanceNorm2d(ch, affine=True)
    if kind == "none":
        return nn.Identity()
    raise ValueError(f"unknown norm {kind!r}; expected batch, instance or none")


class ChannelAttention(nn.Module):
    """CBAM channel attention: shared MLP over average- and max-pooled features.

    Shapes: ``(B, C, H, W) -> (B, C, H, W)`` (input rescaled per channel).
    """

    def __init__(self, channels: int, reduction: int = 8) -> None:
        super().__init__()
        hidden = max(channels // reduction, 1)
        self.mlp = nn.Sequential(
            nn.Conv2d(channels, hidden, 1, bias=False),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, channels, 1, bias=False),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        avg = self.mlp(x.mean(dim=(2, 3), keepdim=True))
        mx = self.mlp(x.amax(dim=(2, 3), keepdim=True))
        return x * torch.sigmoid(avg + mx)


class SpatialAttention(nn.Module):
    """CBAM spatial attention: 7x7 conv over channel-wise mean and max.

    Shapes: ``(B, C, H, W) -> (B, C, H, W)`` (input rescaled per pixel).
    """

    def __init__(self, kernel: int = 7) -> None:
        super().__init__()
        self.conv = nn.Conv2d(2, 1, kernel, padding=kernel // 2, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        stats = torch.cat([x.mean(dim=1, keepdim=True), x.amax(dim=1, keepdim=True)], dim=1)
        return x * torch.sigmoid(self.conv(stats))


class CBAM(nn.Module):
    """Convolutional Block Attention Module: channel then spatial attention.

    Shapes: ``(B, C, H, W) -> (B, C, H, W)``.
    """

    def __init__(self, channels: int, reduction: int = 8, kernel: int = 7) -> None:
        super().__init__()
        self.channel = ChannelAttention(channels, reduction)
        self.spatial = SpatialAttention(kernel)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.spatial(self.channel(x))


# ----------------------------------------------------------------------------- model


@dataclass(frozen=True)
class PatchDiscriminatorConfig:
    """Architecture of :class:`PatchDiscriminator`.

    Attributes:
        in_channels: input channels (map, points, guidance = 3).
        channels: widths of the four Conv+Norm+ReLU+MaxPool layers (the paper gives
            none; (16, 32, 64, 128) keeps a CPU training step cheap: the
            discriminator runs three times per step).
        norm: ``"batch"`` (pix2pix default), ``"instance"`` or ``"none"``.
        cbam_reduction: channel-attention MLP reduction ratio.
        spectral_norm: spectral normalisation (T. Miyato et al., 2018) of the four layer
            convolutions and the classifier: bounds D's Lipschitz constant, the usual
            remedy for a discriminator that wins too fast (pair it with ``norm="none"``).
    """

    in_channels: int = 3
    channels: tuple[int, int, int, int] = (16, 32, 64, 128)
    norm: str = "batch"
    cbam_reduction: int = 8
    spectral_norm: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        if len(self.channels) != 4 or min(self.channels) < 1:
            raise ValueError(f"channels must be 4 positive integers, got {self.channels!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PatchDiscriminatorConfig:
        """Rebuild from :meth:`to_dict` output; unknown keys raise ``ValueError``."""
        unknown = sorted(set(d) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"unknown discriminator config keys: {', '.join(unknown)}")
        return cls(**d)


class PatchDiscriminator(nn.Module):
    """PatchGAN with CBAM after the second layer (see module docstring).

    Args:
        config: architecture; defaults to ``PatchDiscriminatorConfig()``.

    Shapes: ``(B, 3, H, W) -> (B, 1, H / 16, W / 16)`` logits.
    """

    model_name: str = "patchgan"

    def __init__(self, config: PatchDiscriminatorConfig | None = None) -> None:
        super().__init__()
        cfg = config or PatchDiscriminatorConfig()
        self.config = cfg
        sn = nn.utils.parametrizations.spectral_norm if cfg.spectral_norm else (lambda m: m)
        layers: list[nn.Module] = []
        prev = cfg.in_channels
        for i, ch in enumerate(cfg.channels):
            layers += [
                sn(nn.Conv2d(prev, ch, 3, padding=1, bias=cfg.norm == "none")),
                _norm(cfg.norm, ch),
                nn.ReLU(inplace=True),
            ]
            if i == 1:
                layers.append(CBAM(ch, cfg.cbam_reduction))
            layers.append(nn.MaxPool2d(2))
            prev = ch
        self.features = nn.Sequential(*layers)
        self.classifier = sn(nn.Conv2d(prev, 1, 3, padding=1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Patch logits.

        Args:
            x: ``(B, in_channels, H, W)`` map, points and guidance map.

        Returns:
            ``(B, 1, H / 16, W / 16)`` logits (positive = "real").
        """
        if x.ndim != 4 or x.shape[1] != self.config.in_channels:
            raise ValueError(
                f"discriminator expects (B, {self.config.in_channels}, H, W), got {tuple(x.shape)}"
            )
        return self.classifier(self.features(x))


# ----------------------------------------------------------------------------- factory


def patch_discriminator(**cfg: Any) -> PatchDiscriminator:
    """Build a :class:`PatchDiscriminator` from keyword config values."""
    return PatchDiscriminator(PatchDiscriminatorConfig.from_dict(cfg))
