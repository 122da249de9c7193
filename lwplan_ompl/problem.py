"""Building an OMPL problem on a grid: state space, validity checking, start and goal.

Everything here is what a user with an existing ``SimpleSetup`` already has; the project's own
CLIs, benchmarks and dataset generator build theirs with :func:`make_setup`.
"""

from __future__ import annotations

import math

import numpy as np

from ._ompl import ob, og
from .errors import LwplanError
from .grid import OccupancyGrid
from .planners import path_length_objective
from .validity import install_validity

SPACES = ("realvector", "se2", "dubins", "reedsshepp")


def check_point(grid: OccupancyGrid, label: str, p) -> tuple[float, float]:
    """Check that ``p`` is a finite world (x, y) pair inside the map.

    Args:
        grid: the map.
        label: "start" or "goal", for the message.
        p: the point, any pair of numbers.

    Returns:
        ``(x, y)`` as floats.

    Raises:
        LwplanError: not a pair of numbers, not finite, or outside the map's bounds.
    """
    try:
        x, y = (float(v) for v in p)
    except (TypeError, ValueError):
        raise LwplanError(
            f"{label} must be a pair of numbers (x, y) in metres, got {p!r}"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise LwplanError(f"{label} ({x}, {y}) is not a finite point")
    if not grid.contains(x, y):
        x0, x1, y0, y1 = grid.bounds
        raise LwplanError(
            f"{label} ({x:g}, {y:g}) is outside the map (x in [{x0:g}, {x1:g}), y in [{y0:g}, {y1:g}))"
        )
    return x, y


def check_square(grid: OccupancyGrid, label: str, x: float, y: float, margin: float) -> None:
    """Check that the square of half-side ``margin`` (metres) around world (x, y) lies in free
    cells inside the map (its four corners' cells: ``margin`` is under half a cell).

    Raises:
        LwplanError: naming the point and the margin.
    """
    m = margin
    if m > 0 and not all(grid.is_free(x + dx, y + dy) for dx in (-m, m) for dy in (-m, m)):
        raise LwplanError(
            f"{label} ({x:g}, {y:g}) is within {m:.3g} m of an obstacle or the map's border "
            "(Dubins and Reeds-Shepp states keep that margin)"
        )


def validate_task(
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    margin: float = 0.0,
) -> None:
    """Check that start and goal (world metres) are inside the map, in free cells, and in one
    8-connected free component.

    Args:
        grid: the map.
        start, goal: world (x, y) in metres.
        margin: metres; above 0, the square of this half-side around each point must be free
            and inside the map too (the validity checker's margin on Dubins and Reeds-Shepp
            spaces, :func:`~lwplan_ompl.validity.install_validity`, which refuses such a start
            or goal).

    Raises:
        LwplanError: naming which point is wrong and why.
    """
    points = {}
    for label, p in (("start", start), ("goal", goal)):
        x, y = points[label] = check_point(grid, label, p)
        if not grid.is_free(x, y):
            raise LwplanError(f"{label} ({x:g}, {y:g}) is inside an obstacle")
        check_square(grid, label, x, y, margin)
    if not grid.same_component(points["start"], points["goal"]):
        (sx, sy), (gx, gy) = points["start"], points["goal"]
        raise LwplanError(
            f"start ({sx:g}, {sy:g}) and goal ({gx:g}, {gy:g}) are in "
            "different free components: no path exists"
        )


def _cpp_realvector2():
    """A RealVectorStateSpace(2) created on the C++ side.

    An ``ob.RealVectorStateSpace(2)`` constructed from Python is a boost.python wrapper whose
    every virtual call (``distance``, ``interpolate``, ...) first looks for a Python override;
    the (x, y) subspace that ``SE2StateSpace`` builds in C++ is a plain RealVectorStateSpace
    and made RRT about 2.85x faster per iteration (measured by the dataset generator's
    author), with identical results.
    """
    return ob.SE2StateSpace().getSubspace(0)


def make_space(grid: OccupancyGrid, space: str = "realvector", turning_radius: float = 2.0):
    """A state space whose (x, y) bounds are the grid's extent.

    Args:
        grid: the map.
        space: "realvector" (R^2), "se2", "dubins" or "reedsshepp".
        turning_radius: metres, for Dubins and Reeds-Shepp.
    """
    if space == "realvector":
        sp = _cpp_realvector2()
    elif space == "se2":
        sp = ob.SE2StateSpace()
    elif space == "dubins":
        sp = ob.DubinsStateSpace(turning_radius)
    elif space == "reedsshepp":
        sp = ob.ReedsSheppStateSpace(turning_radius)
    else:
        raise LwplanError(f"unknown state space {space!r}; choose one of {', '.join(SPACES)}")
    x0, x1, y0, y1 = grid.bounds
    b = ob.RealVectorBounds(2)
    b.setLow(0, x0)
    b.setHigh(0, x1)
    b.setLow(1, y0)
    b.setHigh(1, y1)
    sp.setBounds(b)
    return sp


def make_state(space, x: float, y: float, yaw: float = 0.0):
    """An ``ob.State`` of ``space`` at world (x, y) (and yaw, radians, for SE2-like spaces)."""
    s = ob.State(space)
    if isinstance(space, ob.SE2StateSpace):
        s().setX(float(x))
        s().setY(float(y))
        s().setYaw(float(yaw))
    else:
        s()[0] = float(x)
        s()[1] = float(y)
    return s


def make_setup(
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    space: str = "realvector",
    motion: str = "segment",
    turning_radius: float = 2.0,
    start_yaw: float = 0.0,
    goal_yaw: float = 0.0,
    check: bool = True,
    native: bool | None = None,
):
    """A ready ``og.SimpleSetup``: space over the grid, validity checker, motion validator,
    path-length objective, start and goal.

    Args:
        grid: the map.
        start, goal: world (x, y) in metres.
        space: see :func:`make_space`.
        motion: "segment" (exact, one call per motion) or "discrete" (OMPL's default
            per-state checks through the same checker).
        turning_radius: metres, for Dubins and Reeds-Shepp.
        start_yaw, goal_yaw: radians, for SE2-like spaces.
        check: validate start and goal first (:func:`validate_task`; on Dubins and
            Reeds-Shepp spaces with the checker's margin too).
        native: the compiled checks (None: when available, see :mod:`lwplan_ompl.native`;
            False: the Python checks).
    """
    if check:
        validate_task(grid, start, goal)
    sp = make_space(grid, space, turning_radius)
    ss = og.SimpleSetup(sp)
    si = ss.getSpaceInformation()
    checker = install_validity(si, grid, motion, native=native)
    if check:
        for label, (x, y) in (("start", start), ("goal", goal)):
            check_square(grid, label, float(x), float(y), checker.margin)
    ss.setOptimizationObjective(path_length_objective(si))
    ss.setStartAndGoalStates(make_state(sp, *start, start_yaw), make_state(sp, *goal, goal_yaw))
    return ss


def path_xy(path) -> np.ndarray:
    """An ``og.PathGeometric`` -> (N, 2) float array of world (x, y)."""
    pts = []
    for s in path.getStates():
        try:
            pts.append((s.getX(), s.getY()))
        except AttributeError:
            pts.append((s[0], s[1]))
    return np.array(pts, dtype=float).reshape(-1, 2)
