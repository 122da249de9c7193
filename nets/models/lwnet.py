"""Lightweight dual-input guidance-map generator.

Implements the generator of J. Li, S. Wang, Z. Chen, Z. Kan, J. Yu, "Lightweight
Neural Path Planning" (Sec. III-A, Fig. 3-4): a UNet-like network whose

* environment-map branch starts with a multi-scale *fusion module* of four parallel
  3x3 atrous convolutions (dilation 1, 2, 3, 5) whose outputs are concatenated;
* encoder is built from ShuffleNetV2 shuffle units (a basic block and a stride-2
  downsampling block, Fig. 4);
* *task branch* encodes the points map in four stages of ordinary 3x3 conv + max
  pooling; the conv output of stage ``i`` is concatenated with the backbone feature
  of the same resolution (``1 / 2**i``), so it feeds both the skip connection and the
  next encoder stage;
* decoder up-sampling layers interleave two 3x3 depthwise convs with a
  ``ConvTranspose2d`` (DWConv -> ConvTranspose2d -> concat skip -> DWConv, followed by
  a 1x1 conv that mixes the concatenated channels);
* output head is two 1x1 convs followed by a sigmoid.

The paper does not give channel widths; the defaults of :class:`LWNetConfig` are ours,
chosen for 2-core CPU latency and training time (see ``nets.training.evaluate``): about 0.39 M
parameters and 0.27 GFLOPs at 128x128, far inside the paper's budget of 4.42 M
parameters and 3.22 GFLOPs. Full-resolution layers dominate CPU time, so they are kept
narrow (12 skip channels, 16 decoder channels) while the coarse levels are wider.

CPU speed tip: convert model and input to ``torch.channels_last``
(``model.to(memory_format=torch.channels_last)``); :func:`channel_shuffle` preserves
that layout, and depthwise convs run markedly faster in it.

Input ``(B, 2, H, W)`` float (channel 0 map, channel 1 points; see
:func:`nets.encoding.encode_task`), ``H`` and ``W`` divisible by 16. Output
``(B, 1, H, W)`` probabilities in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import nn

from .config import ModelConfig

__all__ = ["STEM_MAX_PIXELS", "LWNet", "LWNetConfig", "lwnet"]

#: Largest batch x height x width for which a merged stem (:meth:`LWNet.merge_stem`) is used.
#: PyTorch (2.x) runs a one-channel convolution with a 3x3 kernel on its slow native path up
#: to this many input elements and on oneDNN above it; above it the separate convolutions are
#: the faster ones (the merged kernel is mostly zeros: at 256 cells it took about a tenth longer
#: in a probe, while at 128 it saves a fifth of the time, ``benchmarks/studies/bn_fold_speed.py``).
STEM_MAX_PIXELS = 20480


# ----------------------------------------------------------------------------- blocks


def channel_shuffle(x: torch.Tensor, groups: int = 2) -> torch.Tensor:
    """ShuffleNet channel shuffle.

    Args:
        x: ``(B, C, H, W)`` with ``C`` divisible by ``groups``.
        groups: number of groups.

    Returns:
        ``(B, C, H, W)`` with channels interleaved across groups.
    """
    b, c, h, w = x.shape
    if x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous():
        # Shuffle in the NHWC view so that channels_last tensors stay channels_last.
        y = x.permute(0, 2, 3, 1).reshape(b, h, w, groups, c // groups).transpose(3, 4)
        return y.reshape(b, h, w, c).permute(0, 3, 1, 2)
    return x.view(b, groups, c // groups, h, w).transpose(1, 2).reshape(b, c, h, w)


def conv_bn(
    in_ch: int,
    out_ch: int,
    kernel: int = 1,
    stride: int = 1,
    dilation: int = 1,
    groups: int = 1,
    relu: bool = True,
) -> nn.Sequential:
    """Conv2d (no bias, 'same' padding for odd kernels) + BatchNorm (+ ReLU)."""
    pad = dilation * (kernel - 1) // 2
    layers: list[nn.Module] = [
        nn.Conv2d(in_ch, out_ch, kernel, stride, pad, dilation=dilation, groups=groups, bias=False),
        nn.BatchNorm2d(out_ch),
    ]
    if relu:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class FusionModule(nn.Module):
    """Four parallel 3x3 atrous convolutions, concatenated (multi-scale fusion).

    Args:
        in_ch: input channels (1 for the environment map).
        out_ch: total output channels, split evenly over the branches.
        dilations: dilation rate of each branch.

    Shapes: ``(B, in_ch, H, W) -> (B, out_ch, H, W)``.
    """

    def __init__(self, in_ch: int, out_ch: int, dilations: tuple[int, ...] = (1, 2, 3, 5)) -> None:
        super().__init__()
        if out_ch % len(dilations):
            raise ValueError(f"fusion channels {out_ch} not divisible by {len(dilations)} branches")
        per = out_ch // len(dilations)
        self.branches = nn.ModuleList(conv_bn(in_ch, per, 3, dilation=d) for d in dilations)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([b(x) for b in self.branches], dim=1)


class ShuffleBlock(nn.Module):
    """ShuffleNetV2 basic unit (Fig. 4a): split, transform one half, concat, shuffle.

    Args:
        channels: input = output channels (even).

    Shapes: ``(B, C, H, W) -> (B, C, H, W)``.
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        if channels % 2:
            raise ValueError(f"shuffle block needs an even channel count, got {channels}")
        half = channels // 2
        self.branch = nn.Sequential(
            conv_bn(half, half, 1),
            conv_bn(half, half, 3, groups=half, relu=False),
            conv_bn(half, half, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        keep, work = x.chunk(2, dim=1)
        return channel_shuffle(torch.cat([keep, self.branch(work)], dim=1))


class ShuffleDownBlock(nn.Module):
    """ShuffleNetV2 stride-2 unit (Fig. 4b): two strided branches, concat, shuffle.

    Branch A: 3x3 DWConv stride 2 -> 1x1 conv. Branch B: 1x1 conv -> 3x3 DWConv
    stride 2 -> 1x1 conv. Each branch outputs ``out_ch / 2`` channels.

    Args:
        in_ch: input channels (any).
        out_ch: output channels (even).

    Shapes: ``(B, in_ch, H, W) -> (B, out_ch, H / 2, W / 2)``.
    """

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__()
        if out_ch % 2:
            raise ValueError(f"downsampling block needs an even output count, got {out_ch}")
        half = out_ch // 2
        self.branch_a = nn.Sequential(
            conv_bn(in_ch, in_ch, 3, stride=2, groups=in_ch, relu=False),
            conv_bn(in_ch, half, 1),
        )
        self.branch_b = nn.Sequential(
            conv_bn(in_ch, half, 1),
            conv_bn(half, half, 3, stride=2, groups=half, relu=False),
            conv_bn(half, half, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return channel_shuffle(torch.cat([self.branch_a(x), self.branch_b(x)], dim=1))


class UpBlock(nn.Module):
    """Decoder layer: DWConv -> ConvTranspose2d (x2) -> concat skip -> DWConv -> 1x1.

    Args:
        in_ch: channels of the coarser input.
        skip_ch: channels of the skip connection.
        out_ch: output channels.

    Shapes: ``(B, in_ch, H, W), (B, skip_ch, 2H, 2W) -> (B, out_ch, 2H, 2W)``.
    """

    def __init__(self, in_ch: int, skip_ch: int, out_ch: int) -> None:
        super().__init__()
        self.dw1 = conv_bn(in_ch, in_ch, 3, groups=in_ch)
        self.up = nn.Sequential(
            nn.ConvTranspose2d(in_ch, out_ch, 2, stride=2, bias=False),
            nn.BatchNorm2d(out_ch),
            nn.ReLU(inplace=True),
        )
        cat = out_ch + skip_ch
        self.dw2 = conv_bn(cat, cat, 3, groups=cat)
        self.mix = conv_bn(cat, out_ch, 1)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        x = self.up(self.dw1(x))
        return self.mix(self.dw2(torch.cat([x, skip], dim=1)))


# ----------------------------------------------------------------------------- model


def _tuple4(name: str, value: Any) -> tuple[int, int, int, int]:
    t = tuple(int(v) for v in value)
    if len(t) != 4 or min(t) < 0:
        raise ValueError(f"{name} must be 4 non-negative integers, got {value!r}")
    return t  # type: ignore[return-value]


@dataclass(frozen=True)
class LWNetConfig(ModelConfig):
    """Architecture of :class:`LWNet` (plain data, JSON-friendly via :meth:`to_dict`).

    Attributes:
        fusion_channels: output channels of the atrous fusion module (sum over the
            branches; divisible by ``len(dilations)``).
        dilations: dilation rates of the fusion branches (paper: 1, 2, 3, 5).
        task_channels: conv widths of the four task-branch stages (resolutions
            1, 1/2, 1/4, 1/8).
        encoder_channels: output widths of the four encoder stages (resolutions
            1/2, 1/4, 1/8, 1/16; even).
        encoder_blocks: basic shuffle blocks after each downsampling block.
        decoder_channels: output widths of the four up-sampling layers (resolutions
            1/8, 1/4, 1/2, 1).
        head_channels: hidden width of the two-1x1-conv head.
    """

    label: ClassVar[str] = "LWNet"

    fusion_channels: int = 8
    dilations: tuple[int, ...] = (1, 2, 3, 5)
    task_channels: tuple[int, int, int, int] = (4, 8, 16, 32)
    encoder_channels: tuple[int, int, int, int] = (32, 64, 128, 256)
    encoder_blocks: tuple[int, int, int, int] = (1, 2, 3, 1)
    decoder_channels: tuple[int, int, int, int] = (128, 64, 32, 16)
    head_channels: int = 16

    def __post_init__(self) -> None:
        object.__setattr__(self, "dilations", tuple(int(d) for d in self.dilations))
        for name in ("task_channels", "encoder_channels", "encoder_blocks", "decoder_channels"):
            object.__setattr__(self, name, _tuple4(name, getattr(self, name)))


class LWNet(nn.Module):
    """The lightweight dual-input generator (see module docstring).

    Args:
        config: architecture; defaults to ``LWNetConfig()``.

    Shapes: ``(B, 2, H, W) -> (B, 1, H, W)`` probabilities, ``H, W`` divisible by 16.
    """

    #: Encoding the model expects: ``"dual"`` = 2-channel map + points input.
    input_kind: str = "dual"
    #: Number of input channels.
    in_channels: int = 2
    #: Name in the factory registry.
    model_name: str = "lwnet"

    def __init__(self, config: LWNetConfig | None = None) -> None:
        super().__init__()
        cfg = config or LWNetConfig()
        self.config = cfg
        t, e, n, d = (
            cfg.task_channels,
            cfg.encoder_channels,
            cfg.encoder_blocks,
            cfg.decoder_channels,
        )

        self.fusion = FusionModule(1, cfg.fusion_channels, cfg.dilations)
        task: list[nn.Module] = []
        prev = 1
        for ch in t:
            task.append(conv_bn(prev, ch, 3))
            prev = ch
        self.task = nn.ModuleList(task)
        self.pool = nn.MaxPool2d(2)

        skips = [cfg.fusion_channels + t[0], e[0] + t[1], e[1] + t[2], e[2] + t[3]]
        stages: list[nn.Module] = []
        for i in range(4):
            blocks: list[nn.Module] = [ShuffleDownBlock(skips[i], e[i])]
            blocks += [ShuffleBlock(e[i]) for _ in range(n[i])]
            stages.append(nn.Sequential(*blocks))
        self.encoder = nn.ModuleList(stages)

        ups: list[nn.Module] = []
        prev = e[3]
        for i in range(4):
            ups.append(UpBlock(prev, skips[3 - i], d[i]))
            prev = d[i]
        self.decoder = nn.ModuleList(ups)
        self.head = nn.Sequential(
            nn.Conv2d(prev, cfg.head_channels, 1),
            nn.ReLU(inplace=True),
            nn.Conv2d(cfg.head_channels, 1, 1),
        )
        #: inference only: one convolution standing for the fusion module and the first task
        #: stage together (:meth:`merge_stem`); None while the model can be trained
        self.stem: nn.Sequential | None = None

    def merge_stem(self) -> bool:
        """Replace the fusion module and the first task stage by one convolution (inference).

        Both read the full-resolution input and end in ReLU, and their outputs are
        concatenated, so a single ``(2 -> fusion + task[0])`` convolution whose kernel embeds
        each branch's dilated 3x3 kernel (zeros elsewhere) computes the same concatenation,
        up to float summation order. PyTorch eager runs the separate one-channel convolutions
        on its slow non-oneDNN paths (a one-channel 128 x 128 input is below its size
        threshold): about 3.8 ms at 128 against 1.4 ms for the merged one in a probe on a
        2-core EPYC.

        Needs BatchNorm folded first (:func:`nets.models.fuse.fuse_batchnorm`): every branch
        must be ``conv (bias) -> Identity -> ReLU``. The forward pass uses the merged
        convolution only in eval mode and for inputs up to :data:`STEM_MAX_PIXELS` (batch x
        height x width), the original layers otherwise (faster for larger inputs).

        Returns:
            True when merged; False when the layers are not in that form (nothing changed).
        """
        branches = [*self.fusion.branches, self.task[0]]
        convs = []
        for seq in branches:
            parts = list(seq)
            if (
                len(parts) != 3
                or not isinstance(parts[0], nn.Conv2d)
                or not isinstance(parts[1], nn.Identity)
                or not isinstance(parts[2], nn.ReLU)
            ):
                return False
            conv = parts[0]
            k, d, pad = conv.kernel_size[0], conv.dilation[0], conv.padding[0]
            if (
                conv.bias is None
                or conv.groups != 1
                or conv.stride != (1, 1)
                or conv.in_channels != 1
                or conv.kernel_size != (k, k)
                or conv.dilation != (d, d)
                or conv.padding != (pad, pad)
                or pad != d * (k - 1) // 2
            ):
                return False
            convs.append(conv)
        reach = max(c.padding[0] for c in convs)
        size = 2 * reach + 1
        out_ch = sum(c.out_channels for c in convs)
        ref = convs[0].weight
        weight = torch.zeros(out_ch, 2, size, size, dtype=ref.dtype, device=ref.device)
        bias = torch.cat([c.bias.detach() for c in convs])
        row = 0
        for i, conv in enumerate(convs):
            src = 0 if i < len(convs) - 1 else 1  # fusion reads the map, the task the points
            k, d = conv.kernel_size[0], conv.dilation[0]
            taps = reach - conv.padding[0] + d * torch.arange(k)
            block = weight[row : row + conv.out_channels, src]
            block[:, taps[:, None], taps[None, :]] = conv.weight.detach()[:, 0]
            row += conv.out_channels
        merged = nn.Conv2d(2, out_ch, size, padding=reach, bias=True)
        merged.to(dtype=ref.dtype, device=ref.device)
        with torch.no_grad():
            merged.weight.copy_(weight)
            merged.bias.copy_(bias)
        self.stem = nn.Sequential(merged, nn.ReLU(inplace=True)).eval()
        return True

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        """Pre-sigmoid output.

        Args:
            x: ``(B, 2, H, W)`` dual encoding.

        Returns:
            ``(B, 1, H, W)`` logits.
        """
        if x.ndim != 4 or x.shape[1] != 2:
            raise ValueError(f"LWNet expects (B, 2, H, W) input, got {tuple(x.shape)}")
        if x.shape[2] % 16 or x.shape[3] % 16:
            raise ValueError(f"LWNet needs H and W divisible by 16, got {tuple(x.shape[2:])}")
        env, pts = x[:, 0:1], x[:, 1:2]
        use_stem = (
            self.stem is not None
            and not self.training
            and x.shape[0] * x.shape[2] * x.shape[3] <= STEM_MAX_PIXELS
        )
        skips: list[torch.Tensor] = []
        for i in range(4):
            if i == 0 and use_stem:
                feat = self.stem(x)  # = cat([fusion(env), task[0](pts)]), see merge_stem
                tf = feat[:, self.config.fusion_channels :]
            else:
                if i == 0:
                    feat = self.fusion(env)
                tf = self.task[i](pts)
                feat = torch.cat([feat, tf], dim=1)
            skips.append(feat)
            feat = self.encoder[i](feat)
            if i < 3:
                pts = self.pool(tf)
        for i in range(4):
            feat = self.decoder[i](feat, skips[3 - i])
        return self.head(feat)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Guidance-map probabilities.

        Args:
            x: ``(B, 2, H, W)`` dual encoding.

        Returns:
            ``(B, 1, H, W)`` probabilities in [0, 1].
        """
        return torch.sigmoid(self.forward_logits(x))


# ----------------------------------------------------------------------------- factory


def lwnet(**cfg: Any) -> LWNet:
    """Build an :class:`LWNet` from keyword config values (see :class:`LWNetConfig`)."""
    return LWNet(LWNetConfig.from_dict(cfg))
