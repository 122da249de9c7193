"""The compiled least-cost route search: least cost over its 16-neighbourhood against an
independent Dijkstra written here, the same cost as scikit-image's MCP_Geometric (the fallback)
over 4 neighbours, valid 8-connected routes without corner pinches, the same answer where no
route exists, and one-line errors for bad buffers."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from lwplan_ompl import native
from lwplan_ompl import repair as R

search = native.route_search()
pytestmark = pytest.mark.skipif(search is None, reason="compiled part not in use")


def route_cost(cost: np.ndarray, route: np.ndarray) -> float:
    """Cost of an 8-connected route: per step, the mean of its cells' costs times its length."""
    a, b = route[:-1], route[1:]
    length = np.where((a[:, 0] != b[:, 0]) & (a[:, 1] != b[:, 1]), math.sqrt(2.0), 1.0)
    return float((0.5 * (cost[a[:, 0], a[:, 1]] + cost[b[:, 0], b[:, 1]]) * length).sum())


def reference_cost(cost: np.ndarray, s, g) -> float:
    """Least cost from s to g by plain Dijkstra over the documented 16-neighbourhood: straight
    steps, diagonal steps unless both cells beside the crossed corner are impassable, knight's
    moves whose two crossed cells are passable."""
    h, w = cost.shape

    def ok(r, c):
        return 0 <= r < h and 0 <= c < w and math.isfinite(cost[r, c])

    moves = [(dr, dc) for dr in range(-2, 3) for dc in range(-2, 3) if (abs(dr), abs(dc)) in
             ((0, 1), (1, 0), (1, 1), (1, 2), (2, 1))]  # fmt: skip
    best = {s: 0.0}
    heap = [(0.0, s)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == g:
            return d
        if d > best[(r, c)]:
            continue
        for dr, dc in moves:
            v = (r + dr, c + dc)
            if not ok(*v):
                continue
            if abs(dr) == abs(dc) == 1 and not (ok(r + dr, c) or ok(r, c + dc)):
                continue
            if abs(dr) + abs(dc) == 3:
                cross = ((r, c + dc // 2), (r + dr, c + dc // 2)) if abs(dc) == 2 else (
                    (r + dr // 2, c), (r + dr // 2, c + dc))  # fmt: skip
                if not all(ok(*x) for x in cross):
                    continue
            nd = d + 0.5 * (cost[r, c] + cost[v]) * math.hypot(dr, dc)
            if nd < best.get(v, math.inf):
                best[v] = nd
                heapq.heappush(heap, (nd, v))
    return math.inf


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
    assert not R.pinch_steps(route, np.isfinite(cost)).any()


def _task(seed: int, h: int, w: int, density: float, weighted: bool):
    rng = np.random.default_rng(seed)
    free = rng.random((h, w)) > density
    cost = 1.0 + 20.0 * rng.random((h, w)) if weighted else np.full((h, w), 21.0)
    cost = np.where(free, cost, np.inf)
    cells = np.argwhere(free)
    s, g = (tuple(int(v) for v in cells[i]) for i in rng.choice(len(cells), 2, replace=False))
    return cost, s, g


@pytest.mark.parametrize("weighted", [True, False], ids=["weighted", "uniform"])
def test_least_cost_over_sixteen_neighbours(monkeypatch, weighted):
    found = 0
    for seed in range(10):
        cost, s, g = _task(seed, 27 + seed, 41 - seed, 0.3, weighted)
        out = search(cost, *cost.shape, *s, *g, True)
        ref = reference_cost(cost, s, g)
        assert (out is None) == math.isinf(ref), seed
        if out is None:
            continue
        found += 1
        route = np.frombuffer(out[0], np.int64).reshape(-1, 2)
        assert_valid(route, cost, s, g, True)
        assert out[1] == pytest.approx(ref, rel=1e-12), seed
        mcp = fallback(monkeypatch, cost, s, g)
        if not R.pinch_steps(mcp, np.isfinite(cost)).any():  # a route the compiled one may take
            assert out[1] <= route_cost(cost, mcp) * (1 + 1e-12), seed
    assert found >= 5  # most of the random tasks have a route


@pytest.mark.parametrize("weighted", [True, False], ids=["weighted", "uniform"])
def test_four_neighbours_cost_what_scikit_image_finds(monkeypatch, weighted):
    for seed in range(10):
        cost, s, g = _task(seed, 37 + seed, 53 - seed, 0.3, weighted)
        mine = R._least_cost_route(cost, s, g, False)
        ref = fallback(monkeypatch, cost, s, g, False)
        assert (mine is None) == (ref is None), seed
        if ref is not None:
            assert_valid(mine, cost, s, g, False)
            assert route_cost(cost, mine) == pytest.approx(route_cost(cost, ref), rel=1e-12)


def test_no_route_and_start_at_goal(monkeypatch):
    cost = np.full((20, 30), 1.0)
    cost[:, 15] = np.inf  # a wall with no gap
    assert fallback(monkeypatch, cost, (3, 2), (10, 25)) is None
    with monkeypatch.context() as m:  # no route at all: found without a second search
        import skimage.graph

        m.setattr(skimage.graph, "MCP_Geometric", None)
        assert R._least_cost_route(cost, (3, 2), (10, 25)) is None
    assert R._least_cost_route(cost, (4, 4), (4, 4)).tolist() == [[4, 4]]
    cost[5, 15] = 1.0  # a one-cell gap: the route goes through it
    route = R._least_cost_route(cost, (3, 2), (10, 25))
    assert [5, 15] in route.tolist()


def test_the_repair_routes_round_the_wall_with_either_search(monkeypatch, wall_grid):
    # the repair's route (coarse corridor, pinch check) on a map the network left empty
    prob = np.zeros(wall_grid.shape, dtype=np.float32)
    cfg = R.RepairConfig(coarse_cells=16)
    s, g = (30, 5), (30, 55)
    mine = R.find_route(prob, wall_grid.free, s, g, cfg)
    with monkeypatch.context() as m:
        m.setattr(native, "route_search", lambda: None)
        ref = R.find_route(prob, wall_grid.free, s, g, cfg)
    cost = np.where(wall_grid.free, 21.0, np.inf)
    for route in (mine, ref):
        assert_valid(route, cost, s, g, True)
        assert route[:, 0].max() >= 50  # round the wall's end at the bottom
    # knight's moves make the compiled route no longer on the grid's own measure
    assert route_cost(cost, mine) <= route_cost(cost, ref) * 1.03


def test_the_band_follows_the_shortest_way_round_on_the_street_map():
    # the benchmark's street map: among the many routes the 8-neighbourhood finds equally short
    # (its 4-connected replacement of a corner pinch, before), the one kept went round a block
    # the long way (taut 1.04x the optimum; a route search tie-broken otherwise gave 1.10x);
    # over 16 neighbours the band's line is within 1 % of the optimum
    import json

    from benchmarks.tasks import REAL_DIR
    from lwplan_ompl import load_map

    task = next(
        t for t in json.loads((REAL_DIR / "tasks.json").read_text())["tasks"]
        if t["name"] == "paris-256-0"
    )  # fmt: skip
    grid = load_map(REAL_DIR / task["map"])
    rep = R.route_band(grid, tuple(task["start"]), tuple(task["goal"]))
    d = np.diff(rep.corners.astype(float), axis=0)
    length = float(np.hypot(d[:, 0], d[:, 1]).sum()) * grid.resolution
    assert length <= 1.01 * task["optimal_length"]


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


def test_the_taut_route_is_the_same_with_the_compiled_walk(monkeypatch):
    from lwplan_ompl import OccupancyGrid

    python_only = native.NativeStatus(True, False, "Python checks (test)")
    for seed in range(6):
        rng = np.random.default_rng(seed)
        free = rng.random((60, 80)) > 0.25
        free[:, :3] = free[:, -3:] = True
        grid = OccupancyGrid(free, resolution=0.05, origin=(-1.0, 2.0))
        s, g = (int(rng.integers(60)), 1), (int(rng.integers(60)), 78)
        cost = np.where(grid.free, 1.0, np.inf)
        route = R._least_cost_route(cost, s, g)
        if route is None:
            continue
        compiled = R.taut_route(route, grid)
        with monkeypatch.context() as m:
            m.setattr(native, "status", lambda: python_only)
            python = R.taut_route(route, grid)
        assert np.array_equal(compiled, python), seed


def test_a_grid_with_its_compiled_copy_still_pickles():
    # the taut route makes the grid's compiled copy; the benchmark then sends the grid to a
    # worker process
    import pickle

    from lwplan_ompl import OccupancyGrid

    grid = OccupancyGrid(np.ones((20, 30), bool), resolution=0.5)
    native.native_grid(grid)
    back = pickle.loads(pickle.dumps(grid))
    assert np.array_equal(back.free, grid.free) and back.resolution == 0.5
    assert "_native_checks" in vars(grid) and "_native_checks" not in vars(back)
    assert native.native_grid(back).point_free(1.0, 1.0)
