"""Ground truth for one task: OMPL RRT run many times, each found path rasterised and stacked.

For a task (map, start, goal) :func:`ground_truth` runs OMPL's RRT ``runs`` times (step size
``range_cells``, 2 cells as in the paper) with the project's validity checking
(:func:`lwplan_ompl.install_validity`: a grid state checker and an exact segment motion
validator), draws every path that reached the goal with a line of ``thickness`` cells, keeps only
free cells, and returns the per-cell count of paths (``counts``) and their union (``mask``).

Determinism. Every run is bounded by a number of RRT iterations, never by wall-clock time:
a time limit would make a run succeed on an idle machine and fail on a loaded one, and the
shards would differ from one run of the generator to the next. OMPL's random generator is
seeded once per task (:func:`lwplan_ompl.seed_everything`) before the planner is built, so the
``runs`` runs of a task form one fixed random sequence, whatever the process, worker count or
order of tasks.

Runs stop early once the task can no longer reach ``min_successes``, or when its first few runs
all fail: the task is dropped (``kept`` is False) and the caller draws another one.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import cv2
import numpy as np

import lwplan_ompl
from lwplan_ompl import ob, og

from .fastcheck import IterationLimit, TableMotionValidator, reach_for

#: ``validator`` values of :func:`ground_truth`: "native" (the compiled checks of
#: :mod:`lwplan_ompl.native`, the default where they are available), "table"
#: (:mod:`datagen.fastcheck`, the fastest Python path, the default elsewhere) or "segment"
#: (``lwplan_ompl``'s Python segment validator and a Python iteration counter); all give the
#: same paths. The environment variable ``LWPLAN_DATAGEN_VALIDATOR`` picks the default, so that
#: ``benchmarks/datagen_speed.py`` can time each path in worker processes too.
VALIDATORS = ("native", "table", "segment")
#: Sub-cell precision (bits) used when rasterising paths with cv2.
_SHIFT = 4


@dataclass(frozen=True)
class GroundTruth:
    """The stacked RRT paths of one task.

    Attributes:
        mask: (H, W) uint8, 1 where at least one successful path passed (free cells only).
        counts: (H, W) uint8, number of successful paths through each cell, in [0, runs].
        successes: runs that reached the goal.
        runs: runs made (``runs`` requested unless the task was given up early).
        iterations: RRT iterations over all runs (for profiling).
        kept: True when at least ``min_successes`` runs succeeded; a dropped task's mask and
            counts hold only the runs made before it was given up.
    """

    mask: np.ndarray
    counts: np.ndarray
    successes: int
    runs: int
    iterations: int
    kept: bool


def path_kernel(thickness: int) -> np.ndarray | None:
    """Structuring element that widens a thin path to ``thickness`` cells (None for 1).

    Args:
        thickness: band width in cells (>= 1).

    Returns:
        (T, T) uint8 disc (``cv2.MORPH_ELLIPSE``; for T = 3 the plus-shaped cross), or None.
    """
    t = int(thickness)
    if t <= 1:
        return None
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (t, t))


def rasterise_path(
    points: np.ndarray,
    free: np.ndarray,
    thickness: int,
    out: np.ndarray | None = None,
    kernel: np.ndarray | None = None,
) -> np.ndarray:
    """Draw a path as a band ``thickness`` cells wide and keep its free cells.

    The path is first drawn as a thin 8-connected line through the cells it crosses (sub-cell
    precise end points), then dilated by a disc of diameter ``thickness`` cells
    (:func:`path_kernel`): a straight axis-aligned path covers exactly ``thickness`` rows or
    columns. Cells outside ``free`` are removed (``mask &= free``).

    Args:
        points: (N, 2) float, path vertices ``(x, y)`` in cells (cell (r, c) covers
            x in [c, c+1), y in [r, r+1)).
        free: (H, W) bool, True = free.
        thickness: band width in cells (1 = the thin line).
        out: optional (H, W) uint8 buffer to draw into (it is cleared first).
        kernel: optional precomputed :func:`path_kernel` ``(thickness)``.

    Returns:
        (H, W) uint8, 1 on the free cells the path covers. The cells holding the first and the
        last vertex are always included.
    """
    h, w = free.shape
    img = np.zeros((h, w), np.uint8) if out is None else out
    img.fill(0)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return img
    # cv2 draws with pixel centres at integer coordinates: cell (r, c) centre is (c, r)
    fixed = np.round((pts - 0.5) * (1 << _SHIFT)).astype(np.int32)
    cv2.polylines(img, [fixed], False, 1, thickness=1, lineType=cv2.LINE_8, shift=_SHIFT)
    for x, y in (pts[0], pts[-1]):
        c, r = int(math.floor(x)), int(math.floor(y))
        if 0 <= r < h and 0 <= c < w:
            img[r, c] = 1
    if kernel is None:
        kernel = path_kernel(thickness)
    if kernel is not None:
        cv2.dilate(img, kernel, dst=img, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    img &= free.view(np.uint8) if free.dtype == bool else (free != 0).astype(np.uint8)
    return img


def make_rrt_setup(
    grid: lwplan_ompl.OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    range_cells: float = 2.0,
    validator: str = "segment",
) -> og.SimpleSetup:
    """A SimpleSetup with the project's validity checking and an RRT planner.

    The space, checker and motion validator are :func:`lwplan_ompl.make_setup`'s (its R^2 space
    is OMPL-allocated, so nearest-neighbour distances never call back into Python).

    Args:
        grid: the map.
        start: (x, y) in world units (cells for the generator's unit grids).
        goal: (x, y) in world units.
        range_cells: RRT step size in cells.
        validator: "native" (the compiled checker and motion validator, and the compiled
            nearest-neighbour structure :func:`lwplan_ompl.native.plane_nearest`), "segment"
            (``lwplan_ompl``'s Python ones) or "table" (the Python checker and
            :class:`datagen.fastcheck.TableMotionValidator`, same answers, faster than
            "segment"; unit grids only).

    Returns:
        The set-up ``og.SimpleSetup`` with its RRT planner installed.
    """
    if validator not in VALIDATORS:
        raise ValueError(f"validator must be one of {VALIDATORS}, got {validator!r}")
    ss = lwplan_ompl.make_setup(grid, start, goal, check=False, native=validator == "native")
    if validator == "table":
        si = ss.getSpaceInformation()
        si.setMotionValidator(TableMotionValidator(si, grid, reach_for(range_cells)))
    planner = lwplan_ompl.make_planner(
        "RRT", ss.getSpaceInformation(), range_cells=range_cells, resolution=grid.resolution
    )
    ss.setPlanner(planner)
    if validator == "native":  # and its nearest neighbours: the same paths, sooner
        lwplan_ompl.native.plane_nearest(planner, ss.getStateSpace())
    ss.setup()
    return ss


def _solve_counting(ss: og.SimpleSetup, limit: int) -> int:
    """The previous termination condition (a Python closure per iteration); returns the
    iterations used (at most ``limit``)."""
    it = [0]

    def stop(it: list[int] = it) -> bool:
        it[0] += 1
        return it[0] > limit

    ss.solve(ob.PlannerTerminationCondition(ob.PlannerTerminationConditionFn(stop)))
    return min(it[0], limit)


def ground_truth(
    free: np.ndarray,
    start: tuple[float, float],
    goal: tuple[float, float],
    *,
    runs: int = 50,
    seed: int = 1,
    thickness: int = 3,
    range_cells: float = 2.0,
    max_iterations: int = 20000,
    min_successes: int = 25,
    give_up_after: int | None = None,
    validator: str | None = None,
) -> GroundTruth:
    """Run RRT ``runs`` times on one task and stack the found paths.

    Args:
        free: (H, W) bool map, True = free; one cell = one world unit.
        start: (x, y) in cells.
        goal: (x, y) in cells.
        runs: number of RRT runs (1..255).
        seed: OMPL seed of this task (>= 1).
        thickness: path band width in cells (see :func:`rasterise_path`).
        range_cells: RRT step size in cells.
        max_iterations: RRT iterations allowed per run; a run that has not reached the goal
            exactly by then fails.
        min_successes: successes needed to keep the task; the runs stop as soon as this is
            out of reach.
        give_up_after: also give the task up when its first ``give_up_after`` runs all
            fail (default ``max(3, runs // 10)``; 0 disables). A task that fails 5 times in a
            row is very unlikely to succeed in half of its runs (a task with a success rate of
            one half passes this test 97 % of the time), and hopeless tasks would otherwise
            cost ``runs - min_successes + 1`` runs of ``max_iterations`` each.
        validator: one of :data:`VALIDATORS` (None: ``$LWPLAN_DATAGEN_VALIDATOR`` or
            "table"); the result does not depend on it, only the time does.

    Returns:
        A :class:`GroundTruth`; check ``kept``.
    """
    free = np.asarray(free, dtype=bool)
    grid = lwplan_ompl.OccupancyGrid(free)
    lwplan_ompl.seed_everything(seed)
    if validator is None:
        default = "native" if lwplan_ompl.native.status().enabled else "table"
        validator = os.environ.get("LWPLAN_DATAGEN_VALIDATOR", default)
    ss = make_rrt_setup(grid, start, goal, range_cells, validator)
    h, w = free.shape
    counts = np.zeros((h, w), np.uint16)
    buf = np.zeros((h, w), np.uint8)
    kernel = path_kernel(thickness)
    successes = 0
    done = 0
    total_iters = 0
    limit = int(max_iterations)
    streak = max(3, runs // 10) if give_up_after is None else int(give_up_after)
    for run in range(runs):
        if successes + (runs - run) < min_successes:
            break  # cannot reach min_successes any more
        if streak and run >= streak and successes == 0:
            break  # the first runs all failed: give the task up
        ss.clear()
        if validator != "segment":
            stop = IterationLimit(limit)
            ss.solve(stop.condition)
            total_iters += stop.calls
        else:
            total_iters += _solve_counting(ss, limit)
        done += 1
        if not ss.haveExactSolutionPath():
            continue
        states = ss.getSolutionPath().getStates()
        pts = np.array([(s[0], s[1]) for s in states], dtype=np.float64)
        counts += rasterise_path(pts, free, thickness, out=buf, kernel=kernel)
        successes += 1
    c8 = counts.astype(np.uint8)
    return GroundTruth(
        mask=(c8 > 0).astype(np.uint8),
        counts=c8,
        successes=successes,
        runs=done,
        iterations=total_iters,
        kept=successes >= min_successes,
    )
