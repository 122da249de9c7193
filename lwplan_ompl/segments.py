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

#: The walk jumps from cells whose clearance bound is at least this many cells (a shorter jump
#: saves less than re-starting the walk costs).
SKIP_CELLS = 3.0

#: By default the walk jumps on maps where at least this share of the free cells has a bound
#: of ``2 * SKIP_CELLS`` or more: elsewhere the look-ups cost more than the jumps save
#: (``benchmarks/results/segment_skip.json``: 1.1-1.3x the time per check on a 256-cell street
#: map at 1 m and a 512-cell maze with 4-cell corridors, whose shares are 0.19 and 0).
SKIP_SHARE = 0.5


class SegmentChecker:
    """Collision checks of points and straight segments on one grid (world units, metres).

    A segment whose start cell is farther from every obstacle cell than the segment is long is
    accepted without walking it. The distance used is a lower bound in cells: on maps of up to
    :data:`EXACT_BOUND_CELLS` cells the Euclidean distance transform minus the worst case of
    where inside the two cells the points lie (``sqrt(2)``); on larger maps the chessboard
    distance between ``k x k`` blocks (a block is an obstacle when any of its cells is),
    ``(D - 1) * k - sqrt(2)``, which is never more than the true distance and costs
    ``k * k`` times less to build and keep.

    The same bound lets the walk jump: from a cell whose bound is ``d >=`` :data:`SKIP_CELLS`
    cells, the next ``d`` cells of length along the segment touch no occupied cell, so the
    walk resumes from the cell there instead of stepping through every cell in between. The
    result is the walk's own (the first occupied cell, and where the segment enters it up to
    float round-off: a jump computes the next cell crossings anew instead of adding up); long
    motions through open space cost a few steps instead of one per cell (0.43x the time per
    check on a 2048 x 2048 street map at 12.5 cm, 0.65x on an MP forest map:
    ``benchmarks/results/segment_skip.json``). Where open space is scarce the look-ups cost
    more than the jumps save, so by default the walk jumps only on maps with enough of it
    (:data:`SKIP_SHARE`).

    Args:
        grid: the map; points outside it are invalid.
        skip: None (default): jump on maps with enough open space (:data:`SKIP_SHARE`); True:
            always; False: step through every cell (the reference the tests compare the jumps
            with).

    Attributes:
        skips: whether this checker's walks jump.
    """

    def __init__(self, grid: OccupancyGrid, skip: bool | None = None) -> None:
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
            open_share = np.count_nonzero(dist >= 2 * SKIP_CELLS) / max(
                1, np.count_nonzero(grid.free)
            )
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
            open_share = np.count_nonzero(dist >= 2 * SKIP_CELLS) / max(
                1, np.count_nonzero(~blocked)
            )
        self.skips = bool(open_share >= SKIP_SHARE) if skip is None else bool(skip)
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
        clear, wk = self._clear, self._wk
        length = math.sqrt(dx * dx + dy * dy)
        d = clear[(r // k) * wk + c // k]
        if d > length and not outside:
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
        # jumps (see the class docstring): only where the segment is long enough to gain, and
        # not for a segment that leaves the map or ends on its border (the bound does not count
        # the border; the walk's last step there depends on round-off, which a jump would change)
        t = 0.0  # where the walk entered the current cell
        # The walk steps while ``remaining`` is above ``stop``; there (0: the end) it looks the
        # bound up. The bound grows by at most about 1.5 k cells per step (k: its block side),
        # so from a cell whose bound d is below SKIP_CELLS no jump is possible for a few steps.
        # Without jumps ``stop`` is 0 and the walk is the plain cell-by-cell loop.
        stop = 0
        if self.skips and length > 2.0 * SKIP_CELLS and 0.0 < fx1 < w and 0.0 < fy1 < h:
            stop = (
                remaining if d >= SKIP_CELLS else remaining - 1 - int((SKIP_CELLS - d) / (1.5 * k))
            )
            if stop < 0:
                stop = 0
        while True:
            while remaining > stop:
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
            if remaining <= 0:
                break
            d = clear[(r // k) * wk + c // k]
            if d < SKIP_CELLS:
                stop = remaining - 1 - int((SKIP_CELLS - d) / (1.5 * k))
                if stop < 0:
                    stop = 0
                continue
            # every point within d cells of the current cell is in a free cell: jump
            t += (d - _TIE) / length
            if t >= 1.0:
                return None
            fx = fx0 + t * dx
            fy = fy0 + t * dy
            c = min(int(fx), w - 1)
            r = min(int(fy), h - 1)
            if step_c > 0:
                t_mx = (c + 1 - fx0) / dx
            elif step_c < 0:
                t_mx = (fx0 - c) / -dx
            if step_r > 0:
                t_my = (r + 1 - fy0) / dy
            elif step_r < 0:
                t_my = (fy0 - r) / -dy
            remaining = stop = abs(ce - c) + abs(re_ - r)
        if outside or occ[re_ * w + ce]:  # float round-off can end the walk one cell early
            return 1.0
        return None
