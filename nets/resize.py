"""Bringing a map of any size to the network's input grid, and the prediction back.

numpy and OpenCV only (no torch, no OMPL): the run-time plugin calls this for every query
whichever backend (ONNX Runtime or PyTorch) runs the network, and the dataset generator
(``lwplan-datagen --maps``) uses the same :func:`to_network_grid`, so that training maps look
like run-time ones and the two backends cannot be fed differently.

The longer side of the map is scaled to the network's ``size`` cells with the aspect ratio
kept; the canvas right of and below the map is obstacle. Shrinking averages areas (a network
cell is free when at least half of what it covers is free), enlarging takes the nearest cell.
The prediction is cropped to the map's part of the canvas and resized back bilinearly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from nets.encoding import encode_single_image, encode_task

__all__ = ["NetworkInput", "prepare_input", "restore_output", "to_network_grid"]

#: The network's height and width must be multiples of this (four stride-2 stages).
GRID_MULTIPLE: int = 16


def to_network_grid(free: np.ndarray, size: int) -> tuple[np.ndarray, float, float, int, int]:
    """Bring a map to the network's ``size`` x ``size`` canvas (see the module docstring).

    Args:
        free: ``(H, W)`` map, nonzero = free cell (any size).
        size: side of the square network input, cells.

    Returns:
        ``(canvas, sx, sy, nh, nw)``: ``(size, size)`` bool, True = free; the x and y scale
        factors from map cells to canvas cells; the rows and columns the map occupies at the
        top left of the canvas.
    """
    src = np.asarray(free)
    if src.ndim != 2 or src.size == 0:
        raise ValueError(f"map must be a non-empty (H, W) array, got shape {src.shape}")
    h, w = src.shape
    s = size / max(h, w)
    nh, nw = max(1, round(h * s)), max(1, round(w * s))
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_NEAREST
    small = cv2.resize((src != 0).astype(np.float32), (nw, nh), interpolation=interp) >= 0.5
    canvas = np.zeros((size, size), dtype=bool)  # padding = obstacle
    canvas[:nh, :nw] = small
    return canvas, nw / w, nh / h, nh, nw


@dataclass(frozen=True)
class NetworkInput:
    """A task encoded for the network, and how to map its output back.

    Attributes:
        x: ``(1, C, size, size)`` float32 network input (C = 2 dual, 1 single).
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
) -> NetworkInput:
    """Resize a task to the network grid and encode it (the one preprocessing path).

    Args:
        free: ``(H, W)`` map, nonzero = free.
        start_xy, goal_xy: ``(x, y)`` in map cells (x = column, y = row, continuous).
        size: network input side, cells (a multiple of :data:`GRID_MULTIPLE`).
        input_kind: "dual" (:func:`nets.encoding.encode_task`) or "single"
            (:func:`nets.encoding.encode_single_image`).

    Returns:
        The encoded input and the crop that :func:`restore_output` undoes.

    Raises:
        ValueError: ``size`` not a positive multiple of 16, or an unknown ``input_kind``.
    """
    if size <= 0 or size % GRID_MULTIPLE:
        raise ValueError(f"network input size must be a multiple of {GRID_MULTIPLE}, got {size}")
    if input_kind not in ("dual", "single"):
        raise ValueError(f"unknown input kind {input_kind!r} (dual or single)")
    canvas, sx, sy, nh, nw = to_network_grid(free, size)
    s_xy = (float(start_xy[0]) * sx, float(start_xy[1]) * sy)
    g_xy = (float(goal_xy[0]) * sx, float(goal_xy[1]) * sy)
    encode = encode_task if input_kind == "dual" else encode_single_image
    x = encode(canvas, s_xy, g_xy)[None]
    return NetworkInput(np.ascontiguousarray(x, dtype=np.float32), nh, nw, tuple(free.shape))


def restore_output(prob: np.ndarray, inp: NetworkInput) -> np.ndarray:
    """The network's output back on the original map.

    Args:
        prob: ``(1, 1, size, size)`` (or ``(size, size)``) network output.
        inp: what :func:`prepare_input` returned for this task.

    Returns:
        ``(H, W)`` float32 in [0, 1].
    """
    p = np.asarray(prob, dtype=np.float32).reshape(prob.shape[-2:])[: inp.nh, : inp.nw]
    h, w = inp.shape
    out = cv2.resize(np.ascontiguousarray(p), (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(out, 0.0, 1.0)
