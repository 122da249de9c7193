"""OMPL validity checking on an occupancy grid: a state validity checker with clearance and a
motion validator that checks a whole straight segment in one Python call.

Without :class:`SegmentMotionValidator`, OMPL's ``DiscreteMotionValidator`` calls the Python
checker once per interpolated state (every ``longest_valid_segment_fraction`` of the space's
extent), which costs about a microsecond per call and still can step over a thin wall. The
segment validator walks the exact cells the segment crosses (:mod:`lwplan_ompl.segments`).

Straight segments are the motions of ``RealVectorStateSpace`` and ``SE2StateSpace`` (whose
interpolation is linear in x, y). Dubins and Reeds-Shepp motions are curves: for them
:func:`install_validity` keeps OMPL's discrete validator, driven by the same grid checker, and
makes the checker conservative so that an accepted curve never enters an occupied cell:

* OMPL 1.7.0's discrete validator checks the states at ``t = j / n`` (``j = 1 .. n``) of a
  motion, ``n = ceil(d / L)``, where ``d`` is the Dubins / Reeds-Shepp distance (the curve's
  arc length in metres: both spaces interpolate at a constant speed along it) and ``L`` the
  longest valid segment, ``extent * fraction`` (metres). The motion's first state is not
  checked again: it is a start state or the end of an earlier motion, checked by the same
  checker. Neighbouring checked states are at most ``L`` apart along the curve, so every point
  of the curve lies within ``L / 2`` of a checked state (along the curve, hence in Euclidean
  and in chessboard distance).
* :func:`install_validity` sets ``L`` to at most a quarter cell and gives the checker a
  margin ``m`` of ``L / 2`` (at most an eighth of a cell; :func:`curve_margin`): a state is
  valid only when the axis-aligned square of half-side ``m`` around its (x, y) lies in free
  cells inside the map, i.e. the cells of the square's four corners are free (the square is
  narrower than a cell, so those are all the cells it overlaps). Every point of an accepted
  curve then lies in such a square: in a free cell.

The margin costs curved spaces the states within ``m`` of an obstacle or of the map's border
(start and goal included), about an eighth of a cell. Straight-line spaces keep the plain
point check, and their exact segment validator.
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


#: Relative slack of :func:`curve_margin` over half the longest valid segment: covers the
#: round-off of OMPL's segment count and of its interpolation (about 1e-15 of the
#: coordinates), a million times over.
MARGIN_SLACK = 1e-6


def curve_margin(longest_segment: float) -> float:
    """Half-side in metres of the square a state of a curved space must have free, for
    discrete motion checks whose states are at most ``longest_segment`` metres apart along
    the curve (every curve point is then within half of that of a checked state)."""
    return 0.5 * float(longest_segment) * (1.0 + MARGIN_SLACK)


def check_margin(margin: float, resolution: float) -> float:
    """``margin`` (metres) as a float; ValueError unless it is finite, >= 0 and under half a
    cell (the four corners of the checked square must cover every cell it overlaps)."""
    try:
        m = float(margin)
    except (TypeError, ValueError):
        raise ValueError(f"margin must be a number of metres, got {margin!r}") from None
    if not (math.isfinite(m) and 0.0 <= m < 0.5 * resolution):
        raise ValueError(
            f"margin must be >= 0 and under half a cell ({0.5 * resolution:g} m), got {margin!r}"
        )
    return m


class GridValidityChecker(ob.StateValidityChecker):
    """A state is valid when its (x, y) lies in a free cell of the grid; with a ``margin``,
    when the whole axis-aligned square of half-side ``margin`` around it does.

    ``clearance(state)`` returns the distance in metres from the state's cell centre to the
    nearest obstacle cell centre (from the grid's distance transform).

    Args:
        si: the SpaceInformation.
        grid: the map.
        checker: a :class:`SegmentChecker` on ``grid`` to share, or None.
        margin: metres, in [0, half a cell). 0 (default): the point check. Above 0: the cells
            of the four corners ``(x +- margin, y +- margin)`` must be free and inside the map;
            :func:`install_validity` sets :func:`curve_margin` on Dubins and Reeds-Shepp
            spaces, whose motions OMPL checks at discrete states (see the module's notes).
    """

    def __init__(
        self,
        si: ob.SpaceInformation,
        grid: OccupancyGrid,
        checker: SegmentChecker | None = None,
        margin: float = 0.0,
    ) -> None:
        super().__init__(si)
        self.grid = grid
        self.margin = check_margin(margin, grid.resolution)
        self.checker = checker if checker is not None else SegmentChecker(grid)
        self._pos = position_getter(si.getStateSpace())
        self._point_free = self.checker.point_free
        #: the SegmentMotionValidator installed beside this checker, if any (see
        #: :func:`segment_validator`)
        self.motion_validator: SegmentMotionValidator | None = None

    def isValid(self, state) -> bool:  # noqa: N802 (OMPL's name)
        x, y = self._pos(state)
        m = self.margin
        if m == 0.0:
            return self._point_free(x, y)
        free = self._point_free
        return (
            free(x - m, y - m) and free(x + m, y - m) and free(x - m, y + m) and free(x + m, y + m)
        )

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
            Dubins/Reeds-Shepp motions) or "discrete" (OMPL's per-state checks, at most a
            quarter cell apart).
        native: None (default): the compiled checks when they are available and not switched
            off by ``LWPLAN_NATIVE=0`` (:mod:`lwplan_ompl.native`); True: the compiled checks
            (ValueError when unavailable); False: the Python checks. Both give the same answers.

    On Dubins and Reeds-Shepp spaces the checker gets the margin :func:`curve_margin` of the
    longest valid segment set here, so that the discrete checks never accept a curve through an
    occupied cell (see the module's notes). That holds for the space's bounds at this call:
    changing the bounds, ``setStateValidityCheckingResolution`` or the checker afterwards
    undoes it (a finer resolution or a larger ``setValidSegmentCountFactor`` keeps it).

    Returns:
        The installed validity checker: a :class:`GridValidityChecker`, or the compiled
        ``lwplan_ompl._native.GridChecker`` (with the same ``grid``, ``margin`` and
        ``motion_validator`` attributes).
    """
    if motion not in ("segment", "discrete"):
        raise ValueError(f"motion must be 'segment' or 'discrete', got {motion!r}")
    space = si.getStateSpace()
    position_getter(space)  # fail early on an unsupported space
    compiled = _native.use_native(native)
    extent = space.getMaximumExtent()
    fraction = min(0.01, 0.25 * grid.resolution / extent) if extent > 0 else None
    margin = 0.0
    if fraction is not None and not is_straight_line_space(space):
        # OMPL's longest valid segment, computed at setup as extent * fraction (metres)
        margin = curve_margin(extent * fraction)
    if compiled:
        checker = _native.grid_checker(si, grid, margin)
    else:
        checker = GridValidityChecker(si, grid, margin=margin)
    si.setStateValidityChecker(checker)
    if fraction is not None:
        si.setStateValidityCheckingResolution(fraction)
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
