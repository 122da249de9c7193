"""The network input encoding shared by training, evaluation and the run-time plugin.

Pure numpy on purpose: the planner plugin calls :func:`encode_task` for every query,
so this module must stay tiny and free of torch / ompl imports.

Conventions (used everywhere in the project):

* A map is an array ``free`` of shape ``(H, W)``; ``free[r, c]`` is nonzero (1) where
  cell ``(r, c)`` is free and 0 where it is an obstacle.
* Points are continuous ``(x, y)`` coordinates in cells: ``x`` is the column axis and
  ``y`` the row axis. Cell ``(r, c)`` covers ``x`` in ``[c, c + 1)`` and ``y`` in
  ``[r, r + 1)``, so its centre is ``(c + 0.5, r + 0.5)``.
* A point is drawn as a filled disc of radius ``point_radius`` cells: a cell is inside
  when its centre lies within ``point_radius`` of the point. The cell containing the
  point is always inside, even for tiny radii.

Two encodings exist (paper "Lightweight Neural Path Planning", Sec. III-A and IV-D):

* :func:`encode_task` -- the dual input of the lightweight generator: channel 0 is the
  environment map (1 free, 0 obstacle), channel 1 the points map (1 inside the start
  and goal discs, 0 elsewhere).
* :func:`encode_single_image` -- the single image given to the single-input baselines
  (UNet): free = 1.0, obstacle = 0.0, and start/goal discs = :data:`POINT_VALUE` (0.5),
  painted over the map.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Value of start/goal discs in the single-image encoding (between obstacle 0 and free 1).
POINT_VALUE: float = 0.5

#: Default disc radius in cells.
DEFAULT_POINT_RADIUS: float = 2.0


def draw_points(
    shape: tuple[int, int],
    points: Sequence[Sequence[float]],
    point_radius: float = DEFAULT_POINT_RADIUS,
) -> np.ndarray:
    """Rasterise points as filled discs.

    Args:
        shape: ``(H, W)`` of the output in cells.
        points: iterable of ``(x, y)`` coordinates in cells (x = column, y = row).
            Points outside the grid only contribute the part of their disc that is
            inside it.
        point_radius: disc radius in cells (>= 0).

    Returns:
        ``(H, W)`` float32 array, 1.0 inside any disc and 0.0 elsewhere.
    """
    h, w = int(shape[0]), int(shape[1])
    out = np.zeros((h, w), dtype=np.float32)
    radius = max(float(point_radius), 0.0)
    for point in points:
        x, y = float(point[0]), float(point[1])
        if not (np.isfinite(x) and np.isfinite(y)):
            raise ValueError(f"point ({x}, {y}) is not finite")
        r0 = max(int(np.floor(y - radius)) - 1, 0)
        r1 = min(int(np.ceil(y + radius)) + 1, h)
        c0 = max(int(np.floor(x - radius)) - 1, 0)
        c1 = min(int(np.ceil(x + radius)) + 1, w)
        if r0 < r1 and c0 < c1:
            rows = np.arange(r0, r1, dtype=np.float64)[:, None] + 0.5
            cols = np.arange(c0, c1, dtype=np.float64)[None, :] + 0.5
            inside = (rows - y) ** 2 + (cols - x) ** 2 <= radius * radius
            out[r0:r1, c0:c1][inside] = 1.0
        # The cell that contains the point is always marked.
        r, c = int(np.floor(y)), int(np.floor(x))
        if 0 <= r < h and 0 <= c < w:
            out[r, c] = 1.0
    return out


def _free_map(free: np.ndarray) -> np.ndarray:
    arr = np.asarray(free)
    if arr.ndim != 2:
        raise ValueError(f"free map must have shape (H, W), got {arr.shape}")
    return (arr != 0).astype(np.float32)


def encode_task(
    free: np.ndarray,
    start_xy: Sequence[float],
    goal_xy: Sequence[float],
    point_radius: float = DEFAULT_POINT_RADIUS,
) -> np.ndarray:
    """Encode a planning task as the generator's dual input.

    Args:
        free: ``(H, W)`` bool/uint8 map, nonzero = free cell.
        start_xy: start ``(x, y)`` in cells (x = column, y = row).
        goal_xy: goal ``(x, y)`` in cells.
        point_radius: radius in cells of the start and goal discs.

    Returns:
        ``(2, H, W)`` float32 array: channel 0 the map (1 free, 0 obstacle), channel 1
        the points map (1 inside the start/goal discs, 0 elsewhere).
    """
    m = _free_map(free)
    p = draw_points(m.shape, (start_xy, goal_xy), point_radius)
    return np.stack([m, p], axis=0)


def encode_single_image(
    free: np.ndarray,
    start_xy: Sequence[float],
    goal_xy: Sequence[float],
    point_radius: float = DEFAULT_POINT_RADIUS,
) -> np.ndarray:
    """Encode a planning task as ONE image for single-input baselines.

    Args:
        free: ``(H, W)`` bool/uint8 map, nonzero = free cell.
        start_xy: start ``(x, y)`` in cells.
        goal_xy: goal ``(x, y)`` in cells.
        point_radius: radius in cells of the start and goal discs.

    Returns:
        ``(1, H, W)`` float32 image: free = 1.0, obstacle = 0.0, and cells inside the
        start/goal discs = :data:`POINT_VALUE` (0.5), whatever lies beneath them.
    """
    return single_from_dual(encode_task(free, start_xy, goal_xy, point_radius))


def single_from_dual(dual: np.ndarray) -> np.ndarray:
    """Convert a dual encoding into the single-image encoding.

    Args:
        dual: ``(..., 2, H, W)`` array as returned by :func:`encode_task`.

    Returns:
        ``(..., 1, H, W)`` float32 array as returned by :func:`encode_single_image`.
    """
    dual = np.asarray(dual, dtype=np.float32)
    m, p = dual[..., 0:1, :, :], dual[..., 1:2, :, :]
    return np.where(p > 0, np.float32(POINT_VALUE), m).astype(np.float32)
