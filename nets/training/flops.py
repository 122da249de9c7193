"""Parameter and FLOP counting with ``torch.utils.flop_counter.FlopCounterMode``.

Convention: ``FlopCounterMode`` counts **2 FLOPs per multiply-add** of convolutions,
transposed convolutions and matrix products (grouped/depthwise convs are counted with
their real, reduced cost); element-wise ops (BatchNorm, ReLU, sigmoid, pooling,
concatenation) are not counted. :func:`count_flops` reports

* ``flops`` -- that count for ONE forward pass of the given input;
* ``gflops`` -- ``flops / 1e9``;
* ``gmacs`` -- ``flops / 2 / 1e9`` (multiply-accumulates, what thop/ptflops call
  "FLOPs").

The paper's budget "3.22 GFLOPs at 128x128" (Table III) most likely comes from such a
MAC-counting tool; we compare OUR ``gflops`` (2 per MAC, i.e. the larger number)
against 3.22, which is the stricter reading of the budget.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

__all__ = ["count_flops", "count_params", "model_cost"]


def count_params(model: nn.Module, trainable_only: bool = False) -> int:
    """Number of parameters (BatchNorm running statistics are buffers, not counted).

    Args:
        model: the module.
        trainable_only: count only parameters with ``requires_grad``.

    Returns:
        Parameter count.
    """
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)


def count_flops(model: nn.Module, input_shape: Sequence[int]) -> dict[str, float]:
    """FLOPs of one forward pass (eval mode, no grad) on a zero input.

    Args:
        model: the module (its train/eval mode is restored afterwards).
        input_shape: ``(B, C, H, W)`` of the input.

    Returns:
        ``{"flops": int, "gflops": float, "gmacs": float}`` (see module docstring).
    """
    was_training = model.training
    param = next(model.parameters(), None)
    device = param.device if param is not None else torch.device("cpu")
    x = torch.zeros(tuple(int(s) for s in input_shape), device=device)
    model.eval()
    try:
        with torch.no_grad(), FlopCounterMode(display=False) as counter:
            model(x)
    finally:
        model.train(was_training)
    flops = int(counter.get_total_flops())
    return {"flops": flops, "gflops": flops / 1e9, "gmacs": flops / 2e9}


def model_cost(model: nn.Module, size: int = 128) -> dict[str, float]:
    """Parameters and FLOPs of a generator at ``size x size``, batch 1.

    Args:
        model: a generator with an ``in_channels`` attribute.
        size: input height = width in cells.

    Returns:
        ``{"params": int, "flops": int, "gflops": float, "gmacs": float}``.
    """
    in_ch = int(getattr(model, "in_channels", 2))
    return {"params": count_params(model), **count_flops(model, (1, in_ch, size, size))}
