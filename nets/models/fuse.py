"""Fold BatchNorm into the convolution before it, for inference.

In eval mode a ``BatchNorm2d`` is a fixed per-channel affine map, ``y = a * x + b``; after a
convolution it can be folded into that convolution's weights and bias, which removes one pass
over every feature map (PyTorch eager runs each BatchNorm as its own kernel; ONNX Runtime
already folds them when it optimises the graph). Every BatchNorm of our generators directly
follows a ``Conv2d`` or ``ConvTranspose2d`` inside an ``nn.Sequential`` (``conv_bn``, the
UNet's double conv, the decoder's up-convolutions), which is the pattern folded here.

The folding is exact up to float rounding (the shipped model's probabilities agree within 3e-5). The
folded model cannot be trained further (its BatchNorms are gone) and its ``state_dict`` no
longer matches the checkpoint's architecture: fold a model loaded for inference only
(:func:`nets.checkpoint.load_generator` does, unless ``fuse_bn=False``).

:func:`fold_for_inference` does both steps a loaded generator gets: the BatchNorm fold, then
the generator's own ``merge_stem`` where it has one (:meth:`nets.models.lwnet.LWNet.merge_stem`:
its full-resolution one-channel convolutions become one).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

__all__ = ["InferenceFold", "count_batchnorm", "fold_for_inference", "fuse_batchnorm"]

_CONVS = (nn.Conv2d, nn.ConvTranspose2d)


def _foldable(conv: nn.Module, bn: nn.Module) -> bool:
    return (
        isinstance(conv, _CONVS)
        and isinstance(bn, nn.BatchNorm2d)
        and bn.track_running_stats
        and bn.running_mean is not None
        and bn.num_features == conv.out_channels
    )


def fuse_batchnorm(model: nn.Module) -> int:
    """Fold every ``conv -> BatchNorm2d`` pair of ``model``'s ``nn.Sequential`` s, in place.

    The convolution gets the folded weights and a bias; the BatchNorm becomes
    ``nn.Identity`` (the module names, hence the forward code, stay as they were).

    Args:
        model: a module in eval mode (the fold uses the running statistics).

    Returns:
        The number of BatchNorms folded.

    Raises:
        ValueError: ``model`` is in training mode (its BatchNorms use batch statistics, so
            a fold would change what it computes).
    """
    if model.training:
        raise ValueError("fuse_batchnorm needs a model in eval mode (call .eval() first)")
    folded = 0
    for seq in [m for m in model.modules() if isinstance(m, nn.Sequential)]:
        names = list(seq._modules)
        for a, b in itertools.pairwise(names):
            conv, bn = seq._modules[a], seq._modules[b]
            if conv is None or bn is None or not _foldable(conv, bn):
                continue
            fused = fuse_conv_bn_eval(conv, bn, transpose=isinstance(conv, nn.ConvTranspose2d))
            fused.eval()
            seq._modules[a] = fused
            seq._modules[b] = nn.Identity()
            folded += 1
    return folded


def count_batchnorm(model: nn.Module) -> int:
    """Number of ``BatchNorm2d`` modules left in ``model``."""
    return sum(isinstance(m, nn.BatchNorm2d) for m in model.modules())


@dataclass(frozen=True)
class InferenceFold:
    """What :func:`fold_for_inference` changed.

    Attributes:
        bn_folded: BatchNorms folded into convolutions.
        stem_merged: the generator's first layers were merged into one convolution.
    """

    bn_folded: int
    stem_merged: bool


def fold_for_inference(model: nn.Module) -> InferenceFold:
    """Fold BatchNorm (:func:`fuse_batchnorm`), then merge the generator's stem if it can.

    Args:
        model: a generator in eval mode; changed in place.

    Returns:
        What was done.
    """
    n = fuse_batchnorm(model)
    merge = getattr(model, "merge_stem", None)
    merged = bool(merge()) if callable(merge) else False
    return InferenceFold(bn_folded=n, stem_merged=merged)
