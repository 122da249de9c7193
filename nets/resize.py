"""Bringing a map of any size to the network's input grid, and the prediction back.

numpy and OpenCV only (no torch, no OMPL): the run-time plugin calls this for every query
whichever backend (ONNX Runtime or PyTorch) runs the network, and the dataset generator
(``lwplan-datagen --maps``) uses the same :func:`to_network_grid`, so that training maps look
like run-time ones and the two backends cannot be fed differently.

Two ways to bring a map to the network (it is fully convolutional, so any height and width
that are multiples of :data:`GRID_MULTIPLE` work):

* **fixed** (``native=False``, the default): the longer side is scaled to ``size`` (up or
  down) on a ``size`` x ``size`` canvas, the scale the network was trained at (datagen's
  ``--maps`` resize does the same).
* **native** (``native=True``): a map whose longer side is at most ``size`` cells keeps its
  own resolution; a larger one is shrunk so that its longer side is ``size``. The canvas is
  the map padded right and below to the next multiples of 16. The shipped model, trained on
  128-cell maps only, is less accurate this way on both smaller and larger maps (measured in
  MODEL_CARD.md, "Native resolution"), so it is an option, not the default.

Either way the aspect ratio is kept and the padding is obstacle. Shrinking averages areas (a
network cell is free when at least half of what it covers is free), enlarging takes the
nearest cell. The prediction is cropped to the map's part of the canvas and resized back
bilinearly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from nets.encoding import encode_single_image, encode_task

__all__ = [
    "DEFAULT_INPUT_SIZE",
    "GRID_MULTIPLE",
    "NetworkInput",
    "network_shape",
    "prepare_input",
    "restore_output",
    "to_network_grid",
]

#: The network's height and width must be multiples of this (four stride-2 stages).
GRID_MULTIPLE: int = 16
#: The default network input side, cells: the map size the shipped model was trained at.
DEFAULT_INPUT_SIZE: int = 128


def _round_up(n: int, multiple: int = GRID_MULTIPLE) -> int:
    return -(-n // multiple) * multiple


def network_shape(
    shape: Sequence[int], size: int, native: bool = False
) -> tuple[int, int, int, int]:
    """Where a map of ``shape`` lands on the network canvas (see the module docstring).

    Args:
        shape: ``(H, W)`` of the map, cells.
        size: fixed: side of the square canvas; native: the largest longer side kept at its
            own resolution, cells.
        native: native-resolution mode instead of the fixed square canvas.

    Returns:
        ``(canvas_h, canvas_w, nh, nw)``: the canvas (multiples of 16 when native, ``size``
        when fixed) and the rows and columns the map occupies at its top left.
    """
    h, w = int(shape[0]), int(shape[1])
    s = size / max(h, w)
    if native:
        s = min(1.0, s)
    nh, nw = max(1, round(h * s)), max(1, round(w * s))
    if native:
        return _round_up(nh), _round_up(nw), nh, nw
    return size, size, nh, nw


def to_network_grid(
    free: np.ndarray, size: int, native: bool = False
) -> tuple[np.ndarray, float, float, int, int]:
    """Bring a map to the network's canvas (see the module docstring).

    Args:
        free: ``(H, W)`` map, nonzero = free cell (any size).
        size: fixed: side of the square network input; native: the size limit, cells.
        native: keep the map's own resolution up to ``size`` cells (canvas padded to
            multiples of 16) instead of scaling it onto a ``size`` x ``size`` canvas.

    Returns:
        ``(canvas, sx, sy, nh, nw)``: the canvas, bool, True = free; the x and y scale
        factors from map cells to canvas cells; the rows and columns the map occupies at the
        top left of the canvas.
    """
    src = np.asarray(free)
    if src.ndim != 2 or src.size == 0:
        raise ValueError(f"map must be a non-empty (H, W) array, got shape {src.shape}")
    h, w = src.shape
    ch, cw, nh, nw = network_shape((h, w), size, native)
    if (nh, nw) == (h, w):
        small = src != 0
    else:
        interp = cv2.INTER_AREA if nh < h or nw < w else cv2.INTER_NEAREST
        small = cv2.resize((src != 0).astype(np.float32), (nw, nh), interpolation=interp) >= 0.5
    canvas = np.zeros((ch, cw), dtype=bool)  # padding = obstacle
    canvas[:nh, :nw] = small
    return canvas, nw / w, nh / h, nh, nw


@dataclass(frozen=True)
class NetworkInput:
    """A task encoded for the network, and how to map its output back.

    Attributes:
        x: ``(1, C, Hc, Wc)`` float32 network input (C = 2 dual, 1 single; the canvas is
            ``size`` x ``size`` when fixed, the map padded to multiples of 16 when native).
        nh, nw: rows and columns of the canvas that hold the map.
        shape: ``(H, W)`` of the original map.
    """

    x: np.ndarray
    nh: int
    nw: int
    shape: tuple[int, int]


def prepare_input(
    free: np.ndarray,
    start_xy: Sequence[float],
    goal_xy: Sequence[float],
    size: int,
    input_kind: str = "dual",
    native: bool = False,
) -> NetworkInput:
    """Resize a task to the network grid and encode it (the one preprocessing path).

    Args:
        free: ``(H, W)`` map, nonzero = free.
        start_xy, goal_xy: ``(x, y)`` in map cells (x = column, y = row, continuous).
        size: fixed: network input side; native: the largest longer side kept at its own
            resolution; cells, a multiple of :data:`GRID_MULTIPLE`.
        input_kind: "dual" (:func:`nets.encoding.encode_task`) or "single"
            (:func:`nets.encoding.encode_single_image`).
        native: native-resolution mode (see the module docstring).

    Returns:
        The encoded input and the crop that :func:`restore_output` undoes.

    Raises:
        ValueError: ``size`` not a positive multiple of 16, or an unknown ``input_kind``.
    """
    if size <= 0 or size % GRID_MULTIPLE:
        raise ValueError(f"network input size must be a multiple of {GRID_MULTIPLE}, got {size}")
    if input_kind not in ("dual", "single"):
        raise ValueError(f"unknown input kind {input_kind!r} (dual or single)")
    canvas, sx, sy, nh, nw = to_network_grid(free, size, native)
    s_xy = (float(start_xy[0]) * sx, float(start_xy[1]) * sy)
    g_xy = (float(goal_xy[0]) * sx, float(goal_xy[1]) * sy)
    encode = encode_task if input_kind == "dual" else encode_single_image
    x = encode(canvas, s_xy, g_xy)[None]
    return NetworkInput(np.ascontiguousarray(x, dtype=np.float32), nh, nw, tuple(free.shape))


def restore_output(prob: np.ndarray, inp: NetworkInput) -> np.ndarray:
    """The network's output back on the original map.

    Args:
        prob: ``(1, 1, Hc, Wc)`` (or ``(Hc, Wc)``) network output on the canvas.
        inp: what :func:`prepare_input` returned for this task.

    Returns:
        ``(H, W)`` float32 in [0, 1].
    """
    p = np.asarray(prob, dtype=np.float32).reshape(prob.shape[-2:])[: inp.nh, : inp.nw]
    h, w = inp.shape
    if p.shape != (h, w):
        p = cv2.resize(np.ascontiguousarray(p), (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(p, 0.0, 1.0)
