"""The compiled least-cost route search against scikit-image's MCP_Geometric (the fallback):
routes of the same cost under the same cost model, valid steps, the same answer where no route
exists, and one-line errors for bad buffers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lwplan_ompl import native
from lwplan_ompl import repair as R

search = native.route_search()
pytestmark = pytest.mark.skipif(search is None, reason="compiled part not in use")


def route_cost(cost: np.ndarray, route: np.ndarray) -> float:
    """MCP_Geometric's cost of a route: per step, the mean of its cells' costs times its length."""
    a, b = route[:-1], route[1:]
    length = np.where((a[:, 0] != b[:, 0]) & (a[:, 1] != b[:, 1]), math.sqrt(2.0), 1.0)
    return float((0.5 * (cost[a[:, 0], a[:, 1]] + cost[b[:, 0], b[:, 1]]) * length).sum())


def fallback(monkeypatch, cost, s, g, diagonal=True):
    with monkeypatch.context() as m:
        m.setattr(native, "route_search", lambda: None)
        return R._least_cost_route(cost, s, g, diagonal)


def assert_valid(route: np.ndarray, cost: np.ndarray, s, g, diagonal: bool) -> None:
    assert route.dtype == np.int64 and route.shape[1] == 2
    assert tuple(route[0]) == s and tuple(route[-1]) == g
    steps = np.abs(np.diff(route, axis=0))
    assert (steps.max(axis=1) == 1).all()
    if not diagonal:
        assert (steps.sum(axis=1) == 1).all()
    assert np.isfinite(cost[route[:, 0], route[:, 1]]).all()


def _task(seed: int, h: int, w: int, density: float, weighted: bool):
    rng = np.random.default_rng(seed)
    free = rng.random((h, w)) > density
    cost = 1.0 + 20.0 * rng.random((h, w)) if weighted else np.full((h, w), 21.0)
    cost = np.where(free, cost, np.inf)
    cells = np.argwhere(free)
    s, g = (tuple(int(v) for v in cells[i]) for i in rng.choice(len(cells), 2, replace=False))
    return cost, s, g


@pytest.mark.parametrize("diagonal", [True, False], ids=["8-connected", "4-connected"])
@pytest.mark.parametrize("weighted", [True, False], ids=["weighted", "uniform"])
def test_same_least_cost_as_scikit_image(monkeypatch, diagonal, weighted):
    found = 0
    for seed in range(12):
        cost, s, g = _task(seed, 37 + seed, 53 - seed, 0.3, weighted)
        mine = R._least_cost_route(cost, s, g, diagonal)
        ref = fallback(monkeypatch, cost, s, g, diagonal)
        assert (mine is None) == (ref is None), seed
        if ref is None:
            continue
        found += 1
        assert_valid(mine, cost, s, g, diagonal)
        assert route_cost(cost, mine) == pytest.approx(route_cost(cost, ref), rel=1e-12), seed
    assert found >= 6  # most of the random tasks have a route


def test_no_route_and_start_at_goal(monkeypatch):
    cost = np.full((20, 30), 1.0)
    cost[:, 15] = np.inf  # a wall with no gap
    assert R._least_cost_route(cost, (3, 2), (10, 25)) is None
    assert fallback(monkeypatch, cost, (3, 2), (10, 25)) is None
    assert R._least_cost_route(cost, (4, 4), (4, 4)).tolist() == [[4, 4]]
    cost[5, 15] = 1.0  # a one-cell gap: the route goes through it
    route = R._least_cost_route(cost, (3, 2), (10, 25))
    assert [5, 15] in route.tolist()


def test_the_repair_finds_the_same_route_cost_with_either_search(monkeypatch, wall_grid):
    # the repair's route (coarse corridor, pinch check) on a map the network left empty
    prob = np.zeros(wall_grid.shape, dtype=np.float32)
    cfg = R.RepairConfig(coarse_cells=16)
    s, g = (30, 5), (30, 55)
    mine = R.find_route(prob, wall_grid.free, s, g, cfg)
    with monkeypatch.context() as m:
        m.setattr(native, "route_search", lambda: None)
        ref = R.find_route(prob, wall_grid.free, s, g, cfg)
    cost = np.where(wall_grid.free, 21.0, np.inf)
    assert route_cost(cost, mine) == pytest.approx(route_cost(cost, ref), rel=1e-12)
    assert mine[:, 0].max() >= 50  # round the wall's end at the bottom


@pytest.mark.parametrize(
    "args, needle",
    [
        ((np.ones((4, 5), np.float32), 4, 5, 0, 0, 3, 4, True), "float64"),
        ((np.ones((4, 5)), 5, 5, 0, 0, 3, 4, True), "float64"),
        ((np.ones((4, 5)), 4, 5, 0, 0, 4, 4, True), "outside the grid"),
        ((np.ones((4, 5)), 4, 5, -1, 0, 3, 4, True), "outside the grid"),
        ((-np.ones((4, 5)), 4, 5, 0, 0, 3, 4, True), ">= 0"),
        ((np.ones((4, 5)), 0, 5, 0, 0, 0, 0, True), "1 x 1"),
        ((np.ones((4, 5))[:, ::2].copy(order="F"), 4, 3, 0, 0, 3, 2, True), "contiguous"),
    ],
)
def test_bad_buffers_are_one_line_value_errors(args, needle):
    with pytest.raises(ValueError) as err:
        search(*args)
    assert needle in str(err.value) and "\n" not in str(err.value)
