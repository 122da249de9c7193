"""OMPL validity checking on an occupancy grid: a state validity checker with clearance and a
motion validator that checks a whole straight segment in one Python call.

Without :class:`SegmentMotionValidator`, OMPL's ``DiscreteMotionValidator`` calls the Python
checker once per interpolated state (every ``longest_valid_segment_fraction`` of the space's
extent), which costs about a microsecond per call and still can step over a thin wall. The
segment validator walks the exact cells the segment crosses (:mod:`lwplan_ompl.segments`).

Straight segments are the motions of ``RealVectorStateSpace`` and ``SE2StateSpace`` (whose
interpolation is linear in x, y). Dubins and Reeds-Shepp motions are curves: for them
:func:`install_validity` keeps OMPL's discrete validator, driven by the same grid checker, at a
resolution of a quarter cell.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from . import native as _native
from ._ompl import ob
from .grid import OccupancyGrid
from .segments import SegmentChecker


def position_getter(space: ob.StateSpace) -> Callable[[object], tuple[float, float]]:
    """A function state -> world (x, y) for RealVector(>=2), SE2, Dubins and Reeds-Shepp
    spaces."""
    if isinstance(space, ob.SE2StateSpace):
        return lambda s: (s.getX(), s.getY())
    if isinstance(space, ob.RealVectorStateSpace):
        if space.getDimension() < 2:
            raise ValueError("a RealVectorStateSpace needs at least 2 dimensions (x, y)")
        return lambda s: (s[0], s[1])
    raise TypeError(
        f"unsupported state space {type(space).__name__}: use RealVectorStateSpace(2), "
        "SE2StateSpace, DubinsStateSpace or ReedsSheppStateSpace"
    )


def is_straight_line_space(space: ob.StateSpace) -> bool:
    """True where OMPL interpolates positions along straight segments."""
    if isinstance(space, (ob.DubinsStateSpace, ob.ReedsSheppStateSpace)):
        return False
    return isinstance(space, (ob.SE2StateSpace, ob.RealVectorStateSpace))


class GridValidityChecker(ob.StateValidityChecker):
    """A state is valid when its (x, y) lies in a free cell of the grid.

    ``clearance(state)`` returns the distance in metres from the state's cell centre to the
    nearest obstacle cell centre (from the grid's distance transform).
    """

    def __init__(
        self, si: ob.SpaceInformation, grid: OccupancyGrid, checker: SegmentChecker | None = None
    ) -> None:
        super().__init__(si)
        self.grid = grid
        self.checker = checker if checker is not None else SegmentChecker(grid)
        self._pos = position_getter(si.getStateSpace())
        self._point_free = self.checker.point_free
        #: the SegmentMotionValidator installed beside this checker, if any (see
        #: :func:`segment_validator`)
        self.motion_validator: SegmentMotionValidator | None = None

    def isValid(self, state) -> bool:  # noqa: N802 (OMPL's name)
        x, y = self._pos(state)
        return self._point_free(x, y)

    def clearance(self, state) -> float:
        x, y = self._pos(state)
        if not self._point_free(x, y):
            return 0.0
        row, col = self.grid.world_to_cell(x, y)
        return float(self.grid.clearance_map[row, col])  # computed at the first call


class SegmentMotionValidator(ob.MotionValidator):
    """Checks the straight motion s1 -> s2 against every grid cell it crosses, in one call.

    Counts ``checked`` and ``invalid`` motions (:meth:`valid_fraction`). OMPL's own
    valid/invalid motion counters, which ``ompl.tools.Benchmark`` logs as "valid segment
    fraction", cannot be updated from Python (1.7.0 binds no setter, and
    ``getValidMotionFraction`` is not virtual): they stay 0 with this validator, so the benchmark
    records this fraction as its own run property. ``checker`` may be shared with the
    :class:`GridValidityChecker` (one :class:`SegmentChecker` per grid is enough).
    """

    def __init__(
        self, si: ob.SpaceInformation, grid: OccupancyGrid, checker: SegmentChecker | None = None
    ) -> None:
        super().__init__(si)
        # keep the space, not ``si``: ``si`` owns this validator, and a reference back to it
        # from Python would be a cycle through C++ that the garbage collector cannot see (every
        # setup would leak, 3-4 MB each on a 200 x 200 map)
        self._space = si.getStateSpace()
        self._checker = checker if checker is not None else SegmentChecker(grid)
        self._first_hit = self._checker.first_hit
        self._se2 = isinstance(si.getStateSpace(), ob.SE2StateSpace)
        position_getter(si.getStateSpace())  # fail early on an unsupported space
        self.invalid = 0
        self.checked = 0

    def valid_fraction(self) -> float:
        """Valid motions / checked motions since :meth:`reset_counts` (NaN before any)."""
        return (self.checked - self.invalid) / self.checked if self.checked else math.nan

    def reset_counts(self) -> None:
        """Start counting checked and invalid motions from zero."""
        self.checked = self.invalid = 0

    def checkMotion(self, s1, s2, last_valid=None) -> bool:  # noqa: N802 (OMPL's name)
        self.checked += 1
        if self._se2:
            hit = self._first_hit(s1.getX(), s1.getY(), s2.getX(), s2.getY())
        else:
            hit = self._first_hit(s1[0], s1[1], s2[0], s2[1])
        if hit is None:
            return True
        self.invalid += 1
        if last_valid is not None:
            t = max(0.0, hit - 1e-6)
            if last_valid.first is not None:
                self._space.interpolate(s1, s2, t, last_valid.first)
            last_valid.second = t
        return False


def install_validity(
    si: ob.SpaceInformation,
    grid: OccupancyGrid,
    motion: str = "segment",
    native: bool | None = None,
):
    """Install the grid checker and a motion validator on ``si``.

    Args:
        si: the SpaceInformation of a 2-D position space (see :func:`position_getter`).
        grid: the map.
        motion: "segment" (exact, one call per motion; falls back to "discrete" on curved
            Dubins/Reeds-Shepp motions) or "discrete" (OMPL's per-state checks, a quarter cell
            apart).
        native: None (default): the compiled checks when they are available and not switched
            off by ``LWPLAN_NATIVE=0`` (:mod:`lwplan_ompl.native`); True: the compiled checks
            (ValueError when unavailable); False: the Python checks. Both give the same answers.

    Returns:
        The installed validity checker: a :class:`GridValidityChecker`, or the compiled
        ``lwplan_ompl._native.GridChecker`` (with the same ``grid`` and ``motion_validator``
        attributes).
    """
    if motion not in ("segment", "discrete"):
        raise ValueError(f"motion must be 'segment' or 'discrete', got {motion!r}")
    space = si.getStateSpace()
    position_getter(space)  # fail early on an unsupported space
    compiled = _native.use_native(native)
    checker = _native.grid_checker(si, grid) if compiled else GridValidityChecker(si, grid)
    si.setStateValidityChecker(checker)
    extent = space.getMaximumExtent()
    if extent > 0:
        si.setStateValidityCheckingResolution(min(0.01, 0.25 * grid.resolution / extent))
    if motion == "segment" and is_straight_line_space(space):
        if compiled:
            checker.motion_validator = _native.segment_validator(si, grid)
        else:
            checker.motion_validator = SegmentMotionValidator(si, grid, checker.checker)
        si.setMotionValidator(checker.motion_validator)
    else:
        si.setMotionValidator(ob.DiscreteMotionValidator(si))
    return checker


def segment_validator(si: ob.SpaceInformation):
    """The segment motion validator that :func:`install_validity` put on ``si`` (for its
    counters, ``valid_fraction()`` and ``reset_counts()``: OMPL 1.7.0's bindings cannot hand a
    motion validator back), a :class:`SegmentMotionValidator` or the compiled one, or None."""
    checker = si.getStateValidityChecker()
    return getattr(checker, "motion_validator", None)
