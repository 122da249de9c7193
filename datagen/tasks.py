"""Planning tasks on a map: a start and a goal in one free component, far enough apart.

Points are continuous ``(x, y)`` in cells (x = column, y = row); a sampled point is the centre
``(c + 0.5, r + 0.5)`` of a free cell. Free components are 8-connected (``cv2``), the same as
``lwplan_ompl.OccupancyGrid.components``.

Cells that touch an obstacle (one of their 8 neighbours is occupied) are avoided as start or goal
when the map has other choices, so a task never starts wedged into a corner.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np


class StartGoal(NamedTuple):
    """A start and a goal, ``(x, y)`` in cells."""

    start: tuple[float, float]
    goal: tuple[float, float]


def default_min_distance(h: int, w: int) -> float:
    """Default smallest start-goal distance: a third of the map's diagonal, in cells.

    Args:
        h: map height in cells.
        w: map width in cells.
    """
    return math.hypot(h, w) / 3.0


class TaskSampler:
    """Draws tasks on one map.

    Args:
        free: (H, W) bool, True = free.
        min_distance: smallest Euclidean start-goal distance in cells.
    """

    def __init__(self, free: np.ndarray, min_distance: float) -> None:
        self.free = np.asarray(free, dtype=bool)
        self.min_distance = float(min_distance)
        u8 = self.free.astype(np.uint8)
        _, self.labels = cv2.connectedComponents(u8, connectivity=8)
        # cells whose 8 neighbours are all free (the map border is not an obstacle)
        padded = np.pad(u8, 1, constant_values=1)
        interior = cv2.erode(padded, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
        interior = interior[1:-1, 1:-1].astype(bool) & self.free
        self.candidates = interior if interior.any() else self.free
        rows, cols = np.nonzero(self.candidates)
        self._rows = rows
        self._cols = cols
        self._lab = self.labels[rows, cols]

    def has_task(self) -> bool:
        """Whether any task exists: two start/goal candidates in one free component at least
        ``min_distance`` apart (exact, from each component's convex hull; no randomness).

        Returns:
            True when :meth:`sample` can succeed.
        """
        if len(self._rows) < 2:
            return False
        d2 = self.min_distance**2
        order = np.argsort(self._lab, kind="stable")
        lab = self._lab[order]
        pts = np.stack([self._cols[order], self._rows[order]], axis=1).astype(np.int32)
        bounds = np.flatnonzero(np.diff(lab)) + 1
        for group in np.split(pts, bounds):
            if len(group) < 2:
                continue
            hull = cv2.convexHull(group).reshape(-1, 2).astype(np.int64)
            diff = hull[:, None, :] - hull[None, :, :]
            if int((diff**2).sum(axis=2).max()) >= d2:
                return True
        return False

    def sample(self, rng: np.random.Generator, tries: int = 32) -> StartGoal | None:
        """One task, or None when no pair at least ``min_distance`` apart was found.

        Args:
            rng: the random generator.
            tries: number of start cells to try.

        Returns:
            A :class:`StartGoal` with both points at cell centres in one component.
        """
        n = len(self._rows)
        if n < 2:
            return None
        d2 = self.min_distance**2
        for _ in range(tries):
            i = int(rng.integers(n))
            r, c = self._rows[i], self._cols[i]
            ok = (self._lab == self._lab[i]) & ((self._rows - r) ** 2 + (self._cols - c) ** 2 >= d2)
            idx = np.flatnonzero(ok)
            if idx.size == 0:
                continue
            j = int(idx[int(rng.integers(idx.size))])
            return StartGoal(
                start=(float(c) + 0.5, float(r) + 0.5),
                goal=(float(self._cols[j]) + 0.5, float(self._rows[j]) + 0.5),
            )
        return None
