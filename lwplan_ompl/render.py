"""Pictures of a planning query in the style of the paper's Fig. 9: the map, the guidance
overlay (green), every sampled point (orange: guided draws, grey-blue: uniform draws), the
planner's tree or roadmap (thin grey), the path (magenta), start (blue) and goal (red).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from nets.fileio import atomic_write_bytes

from .grid import OccupancyGrid
from .guidance import GuidanceMap

# BGR colours
_FREE = (255, 255, 255)
_OBST = (40, 40, 40)
_GREEN = np.array([60, 200, 60], dtype=np.float32)
_TREE = (175, 175, 175)
_GUIDED = (0, 140, 255)
_UNIFORM = (200, 150, 110)
_PATH = (200, 0, 200)
_START = (255, 60, 0)
_GOAL = (0, 0, 230)


def _scale_for(grid: OccupancyGrid, target: int = 640) -> int:
    return max(1, int(round(target / max(grid.height, grid.width))))


def render_plan(
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    path: np.ndarray | None = None,
    guidance: GuidanceMap | None = None,
    tree: np.ndarray | None = None,
    samples: np.ndarray | None = None,
    sample_guided: np.ndarray | None = None,
    title: str = "",
    scale: int | None = None,
) -> np.ndarray:
    """Draw one query.

    Args:
        grid: the map.
        start, goal: world (x, y) metres.
        path: (N, 2) world waypoints.
        guidance: overlay of the guidance values (green, opacity = value).
        tree: (E, 2, 2) world edges.
        samples: (S, 2) world sample points; ``sample_guided`` (S,) flags colour them.
        title: one line of text drawn at the top.
        scale: pixels per cell (default: about 640 px on the longer side).

    Returns:
        (H*scale [+ title bar], W*scale, 3) uint8 BGR image.
    """
    s = scale or _scale_for(grid)
    h, w = grid.shape
    base = np.where(grid.free[..., None], np.array(_FREE, np.uint8), np.array(_OBST, np.uint8))
    img = base.astype(np.float32)
    if guidance is not None:
        a = (0.65 * guidance.prob)[..., None]
        img = img * (1 - a) + _GREEN * a
    if grid.y_up:
        img = img[::-1]
    img = cv2.resize(img.astype(np.uint8), (w * s, h * s), interpolation=cv2.INTER_NEAREST)

    def px(pts: np.ndarray) -> np.ndarray:
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        cx = (pts[:, 0] - grid.origin[0]) / grid.resolution
        cy = (pts[:, 1] - grid.origin[1]) / grid.resolution
        if grid.y_up:
            cy = h - cy
        return np.round(np.column_stack([cx, cy]) * s).astype(np.int32)

    if tree is not None and len(tree):
        a = px(tree[:, 0])
        b = px(tree[:, 1])
        for p, q in zip(a, b, strict=True):
            cv2.line(img, tuple(int(v) for v in p), tuple(int(v) for v in q), _TREE, 1, cv2.LINE_AA)
    if samples is not None and len(samples):
        pts = px(samples)
        flags = (
            np.zeros(len(pts), bool) if sample_guided is None else np.asarray(sample_guided, bool)
        )
        r = max(1, s // 3)
        for p, g in zip(pts, flags, strict=True):
            cv2.circle(img, (int(p[0]), int(p[1])), r, _GUIDED if g else _UNIFORM, -1)
    if path is not None and len(path) > 1:
        cv2.polylines(
            img, [px(path).reshape(-1, 1, 2)], False, _PATH, max(2, s // 2 + 1), cv2.LINE_AA
        )
    rad = max(4, int(1.5 * s))
    for p, col in ((start, _START), (goal, _GOAL)):
        c = px(np.array([p]))[0]
        cv2.circle(img, (int(c[0]), int(c[1])), rad, col, -1, cv2.LINE_AA)
        cv2.circle(img, (int(c[0]), int(c[1])), rad, (0, 0, 0), 1, cv2.LINE_AA)
    if title:
        bar = np.full((28, img.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, title, (6, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        img = np.vstack([bar, img])
    return img


def write_image_atomic(path: str | Path, img: np.ndarray) -> Path:
    """Write an image (format from the suffix) atomically (:func:`nets.fileio.atomic_write_bytes`),
    so a crash never leaves half a file."""
    path = Path(path)
    ok, buf = cv2.imencode(path.suffix or ".png", img)
    if not ok:
        raise ValueError(f"cannot encode an image as {path.suffix!r}")
    return atomic_write_bytes(path, buf.tobytes())
