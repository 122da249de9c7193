"""A faster exact motion validator for the generator's RRT runs (same answers, fewer steps).

Profiling ``lwplan-datagen`` (128 x 128, 50 RRT runs per task) showed that almost all of the
time goes into one Python callback per RRT iteration: the motion validator
(:class:`lwplan_ompl.validity.SegmentMotionValidator`, which walks the cells of the segment
with :meth:`lwplan_ompl.segments.SegmentChecker.first_hit`) and the iteration-counting
termination condition. OMPL's C++ part (sampling, nearest neighbours) is the smaller share.

:class:`TableMotionValidator` answers most motions with two list look-ups instead of a cell
walk, and falls back to that exact walk only when it cannot decide:

* the end point's cell is occupied: the motion is invalid (the walk always ends there);
* the end point's cell is farther than ``reach`` plus a cell diagonal from every obstacle:
  the motion is valid (the same argument as ``first_hit``'s clearance shortcut, from the
  other end; RRT's motions are never longer than its range);
* every cell of the rectangle spanned by the start and end cells is free: the motion is
  valid (a straight segment never leaves the bounding box of its end points, and the
  corner rule of the walk only looks at cells inside that box). A precomputed table holds, for
  each cell and each cell offset ``(dr, dc)`` with ``|dr|, |dc| <= reach``, one bit saying
  whether that rectangle is free. RRT's motions are at most its range (2 cells) long, so
  ``reach = ceil(range)`` covers them all;
* otherwise (an obstacle in the box, a point on or beyond the map border, an end point on a
  cell edge): ``first_hit``, as before. A point exactly on a cell edge is left to the walk
  because the walk may then look one cell past the box: it counts a segment that ends on a
  corner as crossing it (measure zero for RRT's random states, but the answers must agree).

Both shortcuts give exactly the walk's answer, so the generated shards are unchanged (tested
against ``first_hit`` on random segments, and a dataset made with either validator is
byte-identical).

:func:`iteration_limit` replaces the Python closure that counted RRT iterations with a C-level
callable (``functools.partial(next, repeat(False, n), True)``): the same sequence of answers
(``False`` for the first ``n`` calls, then ``True``) without a Python frame per iteration.
"""

from __future__ import annotations

import functools
import itertools
import math
import operator
from collections.abc import Callable

import numpy as np

from lwplan_ompl import ob
from lwplan_ompl.grid import OccupancyGrid
from lwplan_ompl.segments import SegmentChecker


def box_free_table(free: np.ndarray, reach: int) -> list[int]:
    """Per cell, a bit mask of the cell offsets whose rectangle of cells is all free.

    Args:
        free: (H, W) bool, True = free.
        reach: largest ``|dr|``, ``|dc|`` in the table (cells).

    Returns:
        A list of H * W Python ints (row-major). For cell ``(r, c)`` bit
        ``(dr + reach) * (2 * reach + 1) + (dc + reach)`` is set when every cell in rows
        ``r .. r + dr`` and columns ``c .. c + dc`` (either order) lies inside the map and is
        free.
    """
    free = np.asarray(free, dtype=bool)
    h, w = free.shape
    occ = (~free).astype(np.int32)
    # summed-area table with a zero border: sat[i, j] = occupied cells in rows < i, cols < j
    sat = np.zeros((h + 1, w + 1), np.int32)
    sat[1:, 1:] = occ.cumsum(0).cumsum(1)
    rows = np.arange(h)[:, None]
    cols = np.arange(w)[None, :]
    side = 2 * reach + 1
    table = np.zeros((h, w), np.int64)
    for dr in range(-reach, reach + 1):
        for dc in range(-reach, reach + 1):
            r0 = np.minimum(rows, rows + dr)
            r1 = np.maximum(rows, rows + dr)
            c0 = np.minimum(cols, cols + dc)
            c1 = np.maximum(cols, cols + dc)
            inside = (r0 >= 0) & (r1 < h) & (c0 >= 0) & (c1 < w)
            r0c, r1c = np.clip(r0, 0, h - 1), np.clip(r1, 0, h - 1)
            c0c, c1c = np.clip(c0, 0, w - 1), np.clip(c1, 0, w - 1)
            n_occ = sat[r1c + 1, c1c + 1] - sat[r0c, c1c + 1] - sat[r1c + 1, c0c] + sat[r0c, c0c]
            ok = inside & (n_occ == 0)
            bit = (dr + reach) * side + (dc + reach)
            table |= ok.astype(np.int64) << bit
    return table.ravel().tolist()


class TableMotionValidator(ob.MotionValidator):
    """Exact straight-segment motion validator for a unit grid (origin 0, 1 m per cell).

    Gives the same answer as ``SegmentChecker(grid).first_hit(...) is None`` for every motion
    of at most ``reach`` cells (see the module docstring); a call with ``last_valid`` goes to
    the exact walk and fills it as :class:`lwplan_ompl.validity.SegmentMotionValidator` does.
    Motions longer than ``reach`` must not occur (RRT never asks about one longer than its
    range): a motion that ends deep inside free space is accepted without looking at its
    start.

    The check is a closure stored as the instance attribute ``checkMotion``: boost.python
    finds it by attribute look-up like a method, and its table look-ups are local variables
    instead of attribute reads (about a third less time per call, measured).

    Args:
        si: SpaceInformation of a ``RealVectorStateSpace(2)`` over the grid.
        grid: the map; must have resolution 1 and origin (0, 0) (the generator's grids).
        reach: the longest motion in cells that the planner asks about (RRT's range, rounded
            up by :func:`reach_for`).
    """

    def __init__(self, si: ob.SpaceInformation, grid: OccupancyGrid, reach: int = 2) -> None:
        super().__init__(si)
        if float(grid.resolution) != 1.0 or tuple(grid.origin) != (0.0, 0.0):
            raise ValueError("TableMotionValidator needs a unit grid (resolution 1, origin 0)")
        self.checkMotion = _make_check(si, grid, int(reach))


def end_cell_codes(grid: OccupancyGrid, reach: int) -> list[int]:
    """Per cell, what a motion of at most ``reach`` cells that ends in it is.

    Returns:
        A list of H * W ints (row-major): 0 = the cell is occupied (the motion is invalid),
        1 = every cell within ``reach`` of any point of this cell is free (the motion is
        valid, wherever it starts), 2 = undecided here.
    """
    # clearance in cells (centre to the nearest obstacle centre) minus the two half
    # diagonals: a point of the motion lies in a cell whose centre is at most
    # reach + sqrt(2) from this cell's centre (1e-4: round-off of RRT's step length and of
    # the float32 distance transform)
    margin = grid.clearance_map.astype(np.float64) / grid.resolution - math.sqrt(2.0)
    codes = np.where(margin > reach + 1e-4, 1, 2)
    codes[~grid.free] = 0
    return codes.ravel().tolist()


def _make_check(si: ob.SpaceInformation, grid: OccupancyGrid, reach: int) -> Callable[..., bool]:
    """The closure behind :class:`TableMotionValidator` (see the module docstring)."""
    first_hit = SegmentChecker(grid).first_hit
    codes = end_cell_codes(grid, reach)
    table = box_free_table(grid.free, reach)
    w = grid.width
    h = grid.height
    side = 2 * reach + 1
    space = si.getStateSpace()

    def exact(s1, s2, last_valid) -> bool:
        hit = first_hit(s1[0], s1[1], s2[0], s2[1])
        if hit is None:
            return True
        if last_valid is not None:
            t = max(0.0, hit - 1e-6)
            if last_valid.first is not None:
                space.interpolate(s1, s2, t, last_valid.first)
            last_valid.second = t
        return False

    def check(s1, s2, last_valid=None) -> bool:
        x1 = s2[0]
        y1 = s2[1]
        if last_valid is None and 0.0 <= x1 < w and 0.0 <= y1 < h:
            c1 = int(x1)
            r1 = int(y1)
            code = codes[r1 * w + c1]
            if code == 0:
                return False
            # an end point on a cell edge: the walk may step past it (see the module docstring)
            if x1 != c1 and y1 != r1:
                if code == 1:
                    return True
                x0 = s1[0]
                y0 = s1[1]
                if 0.0 <= x0 < w and 0.0 <= y0 < h:
                    c0 = int(x0)
                    r0 = int(y0)
                    dr = r1 - r0 + reach
                    dc = c1 - c0 + reach
                    if (
                        0 <= dr < side
                        and 0 <= dc < side
                        and x0 != c0
                        and y0 != r0
                        and (table[r0 * w + c0] >> (dr * side + dc)) & 1
                    ):
                        return True
                return first_hit(x0, y0, x1, y1) is None
        return exact(s1, s2, last_valid)

    return check


def reach_for(range_cells: float) -> int:
    """Table reach (cells) that covers motions up to ``range_cells`` long."""
    return max(1, math.ceil(float(range_cells)))


class IterationLimit:
    """A termination condition that is true from call ``n + 1`` on, without Python frames.

    ``condition`` is an ``ob.PlannerTerminationCondition`` around the C-level callable
    ``functools.partial(next, repeat(False, n), True)``; :attr:`calls` says how many times the
    planner asked (capped at ``n``, like the closure it replaces).
    """

    def __init__(self, n: int) -> None:
        self._n = int(n)
        self._left = itertools.repeat(False, self._n)
        fn: Callable[[], bool] = functools.partial(next, self._left, True)
        self.condition = ob.PlannerTerminationCondition(ob.PlannerTerminationConditionFn(fn))

    @property
    def calls(self) -> int:
        """Calls answered False so far (at most ``n``)."""
        return self._n - operator.length_hint(self._left)
