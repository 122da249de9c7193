"""Exact segment-versus-grid collision checks (pure Python, no OMPL).

:class:`SegmentChecker` walks every cell that a straight segment passes through (the grid
traversal of Amanatides and Woo, 1987) and stops at the first occupied one. It is exact at the
grid's resolution: a segment that enters the interior of an occupied cell is always reported.
Where the segment passes exactly through a cell corner, both cells beside the corner are
checked too, so a path never squeezes diagonally between two obstacles that touch at a corner.

A plain Python loop over a ``bytes`` buffer is used on purpose: OMPL calls the motion validator
once per edge with short segments (a few cells at the paper's step size of 2 cells), where
the per-call overhead of numpy would dominate.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .grid import OccupancyGrid

_TIE = 1e-9
#: half a cell diagonal at each end of a segment, plus float32 round-off
_MARGIN = math.sqrt(2.0) + 1e-3


#: Maps up to this many cells get the exact clearance bound (one entry per cell); larger maps
#: a coarse one over blocks of cells, so that building a checker stays cheap (a 4000 x 4000
#: map: 16 M cells, a 1 M-entry bound).
EXACT_BOUND_CELLS = 1 << 20


class SegmentChecker:
    """Collision checks of points and straight segments on one grid (world units, metres).

    A segment whose start cell is farther from every obstacle cell than the segment is long is
    accepted without walking it. The distance used is a lower bound in cells: on maps of up to
    :data:`EXACT_BOUND_CELLS` cells the Euclidean distance transform minus the worst case of
    where inside the two cells the points lie (``sqrt(2)``); on larger maps the chessboard
    distance between ``k x k`` blocks (a block is an obstacle when any of its cells is),
    ``(D - 1) * k - sqrt(2)``, which is never more than the true distance and costs
    ``k * k`` times less to build and keep.

    Args:
        grid: the map; points outside it are invalid.
    """

    def __init__(self, grid: OccupancyGrid) -> None:
        self.grid = grid
        occupied = ~grid.free
        self._occ = occupied.view(np.uint8).tobytes()
        self._w = grid.width
        self._h = grid.height
        self._ox, self._oy = grid.origin
        self._inv = 1.0 / grid.resolution
        h, w = grid.shape
        k = max(1, math.ceil(math.sqrt(h * w / EXACT_BOUND_CELLS)))
        if k == 1:
            dist = grid.clearance_map / np.float32(grid.resolution) - np.float32(_MARGIN)
            dist[occupied] = -1.0
        else:
            # block (i, j) covers rows i*k..i*k+k-1 and columns j*k..j*k+k-1; a k x k dilation
            # anchored at its corner puts each block's maximum at the block's first cell
            kernel = np.ones((k, k), np.uint8)
            blocked = cv2.dilate(occupied.view(np.uint8), kernel, anchor=(0, 0))[::k, ::k] > 0
            if blocked.any():
                blocks = cv2.distanceTransform((~blocked).view(np.uint8), cv2.DIST_C, 3)
                dist = (blocks - np.float32(1.0)) * np.float32(k) - np.float32(_MARGIN)
            else:
                dist = np.full(blocked.shape, np.inf, np.float32)
        #: block side in cells, blocks per row, and the bound (memoryview: no per-cell objects)
        self._k, self._wk = k, int(dist.shape[1])
        self._clear = memoryview(np.ascontiguousarray(dist, dtype=np.float32).ravel())

    def _cell(self, fx: float, fy: float) -> tuple[int, int] | None:
        """Continuous cell coordinates -> (row, col) or None when outside the map."""
        w, h = self._w, self._h
        if not (0.0 <= fx <= w and 0.0 <= fy <= h):
            return None
        col = min(int(fx), w - 1)
        row = min(int(fy), h - 1)
        return row, col

    def point_free(self, x: float, y: float) -> bool:
        """True when world point (x, y) is inside the map and in a free cell."""
        cell = self._cell((x - self._ox) * self._inv, (y - self._oy) * self._inv)
        if cell is None:
            return False
        return not self._occ[cell[0] * self._w + cell[1]]

    def segment_free(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """True when the straight segment (x0, y0) -> (x1, y1) (metres) touches no occupied
        cell and stays inside the map."""
        return self.first_hit(x0, y0, x1, y1) is None

    def first_hit(self, x0: float, y0: float, x1: float, y1: float) -> float | None:
        """Fraction ``t`` in [0, 1] along the segment where it enters its first occupied cell
        (or leaves the map), or None when the whole segment is free."""
        inv = self._inv
        fx0 = (x0 - self._ox) * inv
        fy0 = (y0 - self._oy) * inv
        fx1 = (x1 - self._ox) * inv
        fy1 = (y1 - self._oy) * inv
        start = self._cell(fx0, fy0)
        if start is None:
            return 0.0
        end = self._cell(fx1, fy1)
        occ = self._occ
        w = self._w
        r, c = start
        if occ[r * w + c]:
            return 0.0
        if end is None:
            # leaves the map: check up to the border, then report the exit
            end = (min(max(int(fy1), 0), self._h - 1), min(max(int(fx1), 0), w - 1))
            outside = True
        else:
            outside = False
        re_, ce = end
        if r == re_ and c == ce:
            return 1.0 if outside else None
        dx = fx1 - fx0
        dy = fy1 - fy0
        k = self._k
        if not outside and self._clear[(r // k) * self._wk + c // k] > math.sqrt(dx * dx + dy * dy):
            return None  # no obstacle cell within reach of the start cell
        if dx > 0:
            step_c, t_dx = 1, 1.0 / dx
            t_mx = (c + 1 - fx0) / dx
        elif dx < 0:
            step_c, t_dx = -1, -1.0 / dx
            t_mx = (fx0 - c) / -dx
        else:
            step_c, t_dx, t_mx = 0, math.inf, math.inf
        if dy > 0:
            step_r, t_dy = 1, 1.0 / dy
            t_my = (r + 1 - fy0) / dy
        elif dy < 0:
            step_r, t_dy = -1, -1.0 / dy
            t_my = (fy0 - r) / -dy
        else:
            step_r, t_dy, t_my = 0, math.inf, math.inf
        remaining = abs(ce - c) + abs(re_ - r)
        h = self._h
        while remaining > 0:
            if t_mx < t_my - _TIE:
                t = t_mx
                c += step_c
                t_mx += t_dx
                remaining -= 1
            elif t_my < t_mx - _TIE:
                t = t_my
                r += step_r
                t_my += t_dy
                remaining -= 1
            else:  # through a corner: both side cells count
                t = t_mx
                if 0 <= c + step_c < w and occ[r * w + c + step_c]:
                    return max(0.0, min(1.0, t))
                if 0 <= r + step_r < h and occ[(r + step_r) * w + c]:
                    return max(0.0, min(1.0, t))
                c += step_c
                r += step_r
                t_mx += t_dx
                t_my += t_dy
                remaining -= 2
            if not (0 <= c < w and 0 <= r < h):
                return max(0.0, min(1.0, t))
            if occ[r * w + c]:
                return max(0.0, min(1.0, t))
        if outside or occ[re_ * w + ce]:  # float round-off can end the walk one cell early
            return 1.0
        return None
