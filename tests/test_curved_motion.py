"""Dubins and Reeds-Shepp motions never pass through an occupied cell.

OMPL checks curved motions at discrete states; the grid checker's margin on these spaces makes
those checks cover the whole curve (see :mod:`lwplan_ompl.validity`). Solved paths are checked
here by an independent dense look-up: the OMPL path interpolated every hundredth of a cell.
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import pytest

import lwplan_ompl as L
from lwplan_ompl import GridValidityChecker, OccupancyGrid, make_planner, make_setup, ob, og
from lwplan_ompl import native as nat
from lwplan_ompl.validity import curve_margin, install_validity

CURVED = ("dubins", "reedsshepp")
#: turning radius in cells: small enough to turn inside a one-cell corridor
RADIUS_CELLS = 0.2
SEEDS = range(12)
ITERATIONS = 20_000


def _iterations(n: int):
    """A termination condition that is true after ``n`` checks (no clock: reproducible)."""
    fn = functools.partial(next, itertools.repeat(False, n), True)
    return ob.PlannerTerminationCondition(ob.PlannerTerminationConditionFn(fn))


def straight_corridor():
    """A one-cell corridor of 22 cells along x, walls all round."""
    free = np.zeros((5, 24), bool)
    free[2, 1:23] = True
    return OccupancyGrid(free, name="straight"), (1.5, 2.5, 0.0), (22.5, 2.5, 0.0)


def bent_corridor():
    """A one-cell corridor with two right-angle bends (a U), walls all round."""
    free = np.zeros((14, 14), bool)
    free[2, 1:12] = True
    free[2:12, 11] = True
    free[11, 2:12] = True
    return OccupancyGrid(free, name="bend"), (1.5, 2.5, 0.0), (2.5, 11.5, math.pi)


def single_cells():
    """Single-cell obstacles (30 % of the cells) on a 16 x 16 map of half-metre cells with an
    offset origin, a wall round it."""
    rng = np.random.default_rng(1)
    free = rng.random((16, 16)) >= 0.3
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    free[1, 1] = free[14, 14] = True
    grid = OccupancyGrid(free, resolution=0.5, origin=(-3.0, 2.0), name="cells")
    return grid, (*grid.cell_to_world(1, 1), 0.0), (*grid.cell_to_world(14, 14), 0.0)


MAPS = {"straight": straight_corridor, "bend": bent_corridor, "cells": single_cells}


def cells_entered(grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
    """The points of ``xy`` (world metres) that lie in an occupied cell or off the map, and
    how deep (cells from the nearest edge of their cell), as an (N, 3) array."""
    fx = (xy[:, 0] - grid.origin[0]) / grid.resolution
    fy = (xy[:, 1] - grid.origin[1]) / grid.resolution
    col, row = np.floor(fx).astype(int), np.floor(fy).astype(int)
    inside = (col >= 0) & (row >= 0) & (col < grid.width) & (row < grid.height)
    bad = ~inside
    bad[inside] = ~grid.free[row[inside], col[inside]]
    depth = np.minimum.reduce([fx - col, col + 1 - fx, fy - row, row + 1 - fy])
    return np.column_stack([xy[bad], depth[bad]])


def dense_xy(path, grid: OccupancyGrid, step_cells: float = 0.01) -> np.ndarray:
    """World (x, y) of ``path`` (an ``og.PathGeometric``) interpolated along its curves about
    every ``step_cells`` cells."""
    dense = og.PathGeometric(path)
    dense.interpolate(max(2, math.ceil(dense.length() / (step_cells * grid.resolution)) + 1))
    return np.array([(s.getX(), s.getY()) for s in dense.getStates()])


def solve(mk, space: str, seed: int, native: bool | None = None):
    grid, (sx, sy, syaw), (gx, gy, gyaw) = mk()
    L.seed_everything(seed)
    ss = make_setup(
        grid,
        (sx, sy),
        (gx, gy),
        space=space,
        turning_radius=RADIUS_CELLS * grid.resolution,
        start_yaw=syaw,
        goal_yaw=gyaw,
        native=native,
    )
    ss.setPlanner(make_planner("RRT", ss.getSpaceInformation()))
    ss.solve(_iterations(ITERATIONS))
    return grid, ss


@pytest.mark.parametrize("name", sorted(MAPS))
@pytest.mark.parametrize("space", CURVED)
def test_solved_paths_stay_in_free_cells_by_a_dense_check(name, space):
    solved = 0
    for seed in SEEDS:
        grid, ss = solve(MAPS[name], space, seed)
        if not ss.haveExactSolutionPath():
            continue
        solved += 1
        entered = cells_entered(grid, dense_xy(ss.getSolutionPath(), grid))
        assert len(entered) == 0, (
            f"{space} seed {seed}: {len(entered)} points in occupied cells, "
            f"up to {entered[:, 2].max():.4f} cell deep"
        )
    assert solved >= len(SEEDS) // 2


@pytest.mark.skipif(not nat.status().available, reason="compiled checks unavailable")
@pytest.mark.parametrize("space", CURVED)
def test_python_and_compiled_checkers_plan_the_same_path(space):
    _, a = solve(straight_corridor, space, 3, native=False)
    _, b = solve(straight_corridor, space, 3, native=True)
    assert a.haveExactSolutionPath() and b.haveExactSolutionPath()
    xy = [L.path_xy(s.getSolutionPath()) for s in (a, b)]
    assert len(xy[0]) > 2
    np.testing.assert_array_equal(xy[0], xy[1])


def _ros_like_grid() -> OccupancyGrid:
    """Random blocks on 5 cm cells with a negative origin, and a one-cell wall."""
    rng = np.random.default_rng(3)
    free = np.ones((90, 140), bool)
    for _ in range(25):
        r, c = rng.integers(0, 85), rng.integers(0, 135)
        free[r : r + rng.integers(1, 6), c : c + rng.integers(1, 6)] = False
    free[40, :100] = False
    return OccupancyGrid(free, resolution=0.05, origin=(-3.2, -1.45), name="ros-like")


def _random_positions(grid: OccupancyGrid, margin: float, rng, n: int) -> np.ndarray:
    """World points over the map and round it: a quarter anywhere, a quarter on cell edges and
    corners, half at exactly ``margin`` from an edge (where a corner of the checked square
    lies on it)."""
    x0, x1, y0, y1 = grid.bounds
    pts = np.column_stack([rng.uniform(x0 - 0.3, x1 + 0.3, n), rng.uniform(y0 - 0.3, y1 + 0.3, n)])
    kind = rng.integers(0, 4, n)
    edges = np.round((pts - grid.origin) / grid.resolution) * grid.resolution + grid.origin
    pts[kind == 1] = edges[kind == 1]
    shift = rng.choice([-margin, margin], size=(n, 2))
    pts[kind >= 2] = edges[kind >= 2] + shift[kind >= 2]
    return pts


@pytest.mark.skipif(not nat.status().available, reason="compiled checks unavailable")
@pytest.mark.parametrize("space", CURVED)
@pytest.mark.parametrize("make_grid", [lambda: single_cells()[0], _ros_like_grid])
def test_compiled_checker_gives_the_python_answers_on_random_states(space, make_grid):
    grid = make_grid()
    sis = {}
    for native in (False, True):
        sp = L.make_space(grid, space, turning_radius=0.3)
        sis[native] = ob.SpaceInformation(sp)
        install_validity(sis[native], grid, native=native)
    py, cc = (sis[k].getStateValidityChecker() for k in (False, True))
    assert isinstance(py, GridValidityChecker) and not isinstance(cc, GridValidityChecker)
    assert py.margin == cc.margin and 0 < py.margin <= 0.125 * (1 + 1e-6) * grid.resolution
    rng = np.random.default_rng(17)
    sp = sis[True].getStateSpace()
    state = ob.State(sp)
    pts = _random_positions(grid, py.margin, rng, 20_000)
    got, want, point = [], [], []
    for (x, y), yaw in zip(pts.tolist(), rng.uniform(-math.pi, math.pi, len(pts)), strict=True):
        state().setX(x)
        state().setY(y)
        state().setYaw(float(yaw))
        got.append(sis[True].isValid(state()))
        want.append(sis[False].isValid(state()))
        point.append(py.checker.point_free(x, y))
    assert got == want
    assert 0 < sum(got) < len(got)
    # the margin matters: free points whose square reaches an occupied cell or the border
    refused = sum(p and not g for p, g in zip(point, got, strict=True))
    assert refused > 100
    assert not any(g and not p for p, g in zip(point, got, strict=True))


def _corner_clip(space: str, native: bool | None):
    """A straight curved-space motion (both yaws -45 degrees) that clips the corner of the one
    occupied cell of a 12 x 12 map by 0.02 cell, half-way between two of OMPL's checked
    states. Returns (si, s1, s2, grid)."""
    free = np.ones((12, 12), bool)
    free[5, 5] = False  # x, y in [5, 6]: its lower left corner is (5, 5)
    grid = OccupancyGrid(free)
    sp = L.make_space(grid, space, turning_radius=0.5)
    si = ob.SpaceInformation(sp)
    install_validity(si, grid, native=native)
    si.setup()
    length, delta = 3.0, 0.02
    n = math.ceil(length / sp.getLongestValidSegmentLength())
    s_clip = (n // 2 + 0.5) * length / n  # arc length of the clip's middle
    u = np.array([1.0, -1.0]) / math.sqrt(2.0)
    middle = np.array([5.0 + delta, 5.0 + delta])
    a, b = middle - s_clip * u, middle + (length - s_clip) * u
    s1, s2 = ob.State(sp), ob.State(sp)
    for s, p in ((s1, a), (s2, b)):
        s().setX(float(p[0]))
        s().setY(float(p[1]))
        s().setYaw(-math.pi / 4)
    assert sp.distance(s1(), s2()) == pytest.approx(length)
    return si, s1, s2, grid


@pytest.mark.parametrize("native", [False, None])
@pytest.mark.parametrize("space", CURVED)
def test_motion_clipping_a_corner_between_checked_states_is_refused(space, native):
    si, s1, s2, grid = _corner_clip(space, native)
    path = og.PathGeometric(si, s1(), s2())
    entered = cells_entered(grid, dense_xy(path, grid, 0.001))
    assert len(entered) and entered[:, 2].max() > 0.015  # the motion does enter the cell
    assert si.isValid(s1()) and si.isValid(s2())
    assert not si.checkMotion(s1(), s2())
    # a point checker (no margin) on the same checked states lets it through
    si.setStateValidityChecker(GridValidityChecker(si, grid))
    assert si.checkMotion(s1(), s2())


@pytest.mark.parametrize("native", [False, None])
@pytest.mark.parametrize("space", CURVED)
def test_motion_into_an_obstacle_is_refused(space, native):
    free = np.ones((12, 12), bool)
    free[4:8, 6:9] = False
    grid = OccupancyGrid(free, resolution=0.25)
    sp = L.make_space(grid, space, turning_radius=0.1)
    si = ob.SpaceInformation(sp)
    install_validity(si, grid, native=native)
    si.setup()
    a, b, c = ob.State(sp), ob.State(sp), ob.State(sp)
    for s, (x, y) in ((a, (0.625, 1.5)), (b, (1.875, 1.5)), (c, (1.375, 1.5))):
        s().setX(x)
        s().setY(y)
        s().setYaw(0.0)
    assert si.isValid(a()) and not si.isValid(b())
    assert not si.checkMotion(a(), b())  # into the obstacle's middle
    assert si.checkMotion(a(), c())  # up to a free state short of it


def test_margin_is_half_the_longest_checked_segment_and_refuses_bad_values():
    grid = bent_corridor()[0]
    for space in CURVED:
        sp = L.make_space(grid, space, turning_radius=0.2)
        si = ob.SpaceInformation(sp)
        checker = install_validity(si, grid)
        si.setup()
        longest = sp.getLongestValidSegmentLength()
        assert longest <= 0.25 * grid.resolution * (1 + 1e-12)
        assert checker.margin == curve_margin(longest) and checker.margin >= longest / 2
    for space in ("realvector", "se2"):
        si = ob.SpaceInformation(L.make_space(grid, space))
        assert install_validity(si, grid).margin == 0.0  # exact segment checks, no margin
    si = ob.SpaceInformation(L.make_space(grid, "dubins"))
    for bad in (-0.1, 0.5, math.nan, "x"):
        with pytest.raises(ValueError, match="margin") as err:
            GridValidityChecker(si, grid, margin=bad)
        assert "\n" not in str(err.value)
        if nat.status().available:
            with pytest.raises(ValueError, match="margin"):
                nat.grid_checker(si, grid, bad)


def test_start_within_the_margin_of_a_wall_is_refused_in_one_line():
    grid = straight_corridor()[0]
    with pytest.raises(L.LwplanError, match="within") as err:
        make_setup(grid, (1.5, 2.05), (22.5, 2.5), space="dubins")
    assert "\n" not in str(err.value)
    make_setup(grid, (1.5, 2.05), (22.5, 2.5), space="se2")  # a point check on straight spaces


def test_plan_refuses_a_start_within_the_margin_in_one_line():
    """``plan()`` (and so ``lwplan plan`` and the ROS node) refuses such a start before
    planning, instead of coming back unsolved."""
    grid, _, goal = straight_corridor()
    with pytest.raises(L.LwplanError, match="within") as err:
        L.plan(grid, (1.5, 2.05), goal[:2], planner="RRT", space="dubins", time_limit=0.05)
    assert "\n" not in str(err.value)


def test_prm_is_refused_on_a_dubins_space():
    """PRM drives its undirected roadmap's edges both ways; a Dubins curve reversed is an
    unchecked curve (paths went 0.2 cell into obstacles), so PRM is refused there. Reeds-Shepp
    curves reverse into themselves and stay allowed."""
    grid, start, goal = single_cells()
    si = L.make_setup(grid, start[:2], goal[:2], space="dubins").getSpaceInformation()
    with pytest.raises(L.LwplanError, match="PRM cannot plan on a Dubins space") as err:
        make_planner("PRM", si)
    assert "\n" not in str(err.value)
    si = L.make_setup(grid, start[:2], goal[:2], space="reedsshepp").getSpaceInformation()
    make_planner("PRM", si)
    with pytest.raises(L.LwplanError, match="Dubins"):
        L.plan(grid, start[:2], goal[:2], planner="PRM", space="dubins", time_limit=0.05)
