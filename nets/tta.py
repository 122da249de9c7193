"""Test-time augmentation: the generator run on the symmetries of the square, averaged.

A planning task looks the same to the network after a rotation by a multiple of 90 degrees or
a mirror image (map, start and goal all move together), but a trained network is only
approximately equivariant, so its maps of the eight views of a task differ a little. Mapping
each prediction back and averaging the eight (the dihedral group D8) gives a steadier map:
on the validation maps ``val16k`` model 0.8's mIoU went from 0.734 to 0.742 and
its connectivity from 0.863 to 0.883 (``lwplan-eval-net --tta``; ``MODEL_CARD.md``), for eight
forward passes in one batch. Non-square inputs (native resolution) keep their shape only
under the four views that do not turn them by 90 degrees (identity, both mirrors, the
half-turn), so they get those four.

numpy only (the ONNX run-time path imports it without torch).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: (quarter turns, mirrored first) of the eight symmetries of the square
D8: tuple[tuple[int, bool], ...] = tuple((k, m) for m in (False, True) for k in range(4))
#: those that keep a non-square input's shape
SHAPE_KEEPING: tuple[tuple[int, bool], ...] = ((0, False), (2, False), (0, True), (2, True))


def views_for(shape: tuple[int, int]) -> tuple[tuple[int, bool], ...]:
    """The views used for an input of ``(rows, cols)``: all eight when square, else four."""
    return D8 if shape[0] == shape[1] else SHAPE_KEEPING


def forward_view(a: np.ndarray, view: tuple[int, bool]) -> np.ndarray:
    """``a`` (..., H, W) seen in ``view``: mirrored left-right (if so), then turned."""
    k, mirror = view
    b = a[..., ::-1] if mirror else a
    return np.rot90(b, k, axes=(-2, -1))


def inverse_view(a: np.ndarray, view: tuple[int, bool]) -> np.ndarray:
    """Undo :func:`forward_view`."""
    k, mirror = view
    b = np.rot90(a, -k, axes=(-2, -1))
    return b[..., ::-1] if mirror else b


def predict_tta(run: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray:
    """The mean prediction over the views of ``x``, in one call of ``run``.

    Args:
        run: the network, ``(N, C, H, W)`` float32 -> ``(N, 1, H, W)`` (or ``(N, H, W)``).
        x: ``(B, C, H, W)`` float32 inputs.

    Returns:
        ``(B, ...)`` float32, ``run``'s output shape for ``x``.
    """
    views = views_for((int(x.shape[-2]), int(x.shape[-1])))
    batch = np.concatenate([np.ascontiguousarray(forward_view(x, v)) for v in views])
    out = np.asarray(run(batch))
    b = x.shape[0]
    acc = np.zeros(inverse_view(out[:b], views[0]).shape, dtype=np.float64)
    for i, v in enumerate(views):
        acc += inverse_view(out[i * b : (i + 1) * b], v)
    return (acc / len(views)).astype(np.float32)
