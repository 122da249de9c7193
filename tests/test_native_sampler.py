"""The compiled hybrid sampler: the Python sampler's distribution, drawn in C++."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from lwplan_ompl import (
    GuidanceMap,
    OccupancyGrid,
    load_map,
    make_planner,
    make_setup,
    ob,
    seed_everything,
    use_guidance,
)
from lwplan_ompl import native as nat
from lwplan_ompl.guidance import GuidanceFuture
from lwplan_ompl.sampler import HybridStateSampler
from tests.conftest import DEMO_MAPS, cell_weights

pytestmark = pytest.mark.skipif(
    not nat.status().available, reason=f"compiled part unavailable: {nat.status().reason}"
)

N = 20_000


def _grid() -> OccupancyGrid:
    free = np.ones((40, 60), bool)
    free[10:30, 30] = False
    return OccupancyGrid(free, resolution=0.5, origin=(-5.0, 2.0))


def _map(grid: OccupancyGrid) -> GuidanceMap:
    prob = np.zeros(grid.shape, np.float32)
    prob[5, 10] = 1.0
    prob[20, 50] = 3.0
    return GuidanceMap(prob, grid)


def _draw(ss, n: int) -> np.ndarray:
    space = ss.getStateSpace()
    smp = space.allocStateSampler()
    state = ob.State(space)
    out = np.empty((n, 2))
    for i in range(n):
        smp.sampleUniform(state())
        out[i] = state[0], state[1]
    return out


def _cell_share(grid, xy, row, col) -> float:
    rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
    return float(np.mean((rows == row) & (cols == col)))


def test_distribution_matches_the_python_sampler():
    grid = _grid()
    gm = _map(grid)
    shares = {}
    for native in (True, False):
        ss = make_setup(grid, (-4.0, 3.0), (24.0, 20.0))
        stats = use_guidance(ss, gm, bias_factor=0.6, seed=1, repair=False, native=native)
        xy = _draw(ss, N)
        assert stats.samples == N
        assert abs(stats.guided_share - 0.6) < 4 * math.sqrt(0.24 / N)
        x0, x1, y0, y1 = grid.bounds
        assert (xy[:, 0] >= x0).all() and (xy[:, 0] < x1).all()
        assert (xy[:, 1] >= y0).all() and (xy[:, 1] < y1).all()
        shares[native] = (_cell_share(grid, xy, 5, 10), _cell_share(grid, xy, 20, 50))
    # guided draws: a cell in proportion to its sampling weight, plus the uniform share
    weights = cell_weights(gm)
    uniform_cell = 0.4 / (grid.height * grid.width)
    for native, (a, b) in shares.items():
        want_a = 0.6 * weights[5, 10] / weights.sum() + uniform_cell
        want_b = 0.6 * weights[20, 50] / weights.sum() + uniform_cell
        assert a == pytest.approx(want_a, abs=0.015), native
        assert b == pytest.approx(want_b, abs=0.015), native


def test_same_seed_same_draws_and_another_seed_others():
    grid = _grid()
    gm = _map(grid)

    def draws(seed: int) -> np.ndarray:
        ss = make_setup(grid, (-4.0, 3.0), (24.0, 20.0))
        use_guidance(ss, gm, bias_factor=0.5, seed=seed, repair=False, native=True)
        return _draw(ss, 500)

    np.testing.assert_array_equal(draws(3), draws(3))
    assert not np.array_equal(draws(3), draws(4))


def test_se2_headings_and_extra_dimensions_are_uniform():
    grid = _grid()
    gm = _map(grid)
    ss = make_setup(grid, (-4.0, 3.0), (24.0, 20.0), space="se2")
    use_guidance(ss, gm, bias_factor=0.5, seed=0, repair=False, native=True)
    space = ss.getStateSpace()
    smp = space.allocStateSampler()
    assert isinstance(smp, nat._module.GuidedSampler)
    state = ob.State(space)
    yaws = []
    for _ in range(4000):
        smp.sampleUniform(state())
        yaws.append(state().getYaw())
    yaws = np.array(yaws)
    assert yaws.min() >= -math.pi and yaws.max() < math.pi
    assert abs(np.mean(yaws)) < 0.15 and np.std(yaws) == pytest.approx(math.pi / math.sqrt(3), 0.05)


def test_informed_draws_stay_in_the_ellipse_once_a_solution_exists():
    grid = _grid()
    gm = _map(grid)  # cell (5, 10) is outside the ellipse below, (20, 50) inside
    start, goal = (8.0, 12.0), (24.0, 12.0)
    cost = [math.inf]
    ss = make_setup(grid, start, goal)
    stats = use_guidance(
        ss, gm, bias_factor=0.5, seed=0, repair=False, informed=lambda: cost[0], native=True
    )
    before = _draw(ss, 2000)
    assert _cell_share(grid, before, 5, 10) > 0.05
    cost[0] = 18.0
    after = _draw(ss, 2 * nat.READY_EVERY)[nat.READY_EVERY :]  # read at the next refresh
    inside = np.hypot(*(after - start).T) + np.hypot(*(after - goal).T) <= 18.0 + 1e-9
    assert inside.all()
    assert _cell_share(grid, after, 5, 10) == 0.0
    assert stats.guided_samples > 0


def test_a_future_is_used_once_it_arrives():
    grid = _grid()
    gm = _map(grid)
    gate = threading.Event()

    def make() -> GuidanceMap:
        gate.wait(10.0)
        return gm

    fut = GuidanceFuture(make, grid)
    ss = make_setup(grid, (-4.0, 3.0), (24.0, 20.0))
    stats = use_guidance(ss, fut, bias_factor=0.8, seed=0, native=True)
    space = ss.getStateSpace()
    smp = space.allocStateSampler()
    state = ob.State(space)
    for _ in range(200):
        smp.sampleUniform(state())
    assert stats.guided_samples == 0 and not smp.has_guidance
    gate.set()
    fut.result(10.0)
    for _ in range(200):
        smp.sampleUniform(state())
    assert smp.has_guidance and stats.guided_samples > 100
    assert stats.guidance is gm and stats.guidance_ready_at is not None


def test_counts_reset_and_near_draws():
    grid = _grid()
    ss = make_setup(grid, (-4.0, 3.0), (24.0, 20.0))
    stats = use_guidance(ss, _map(grid), bias_factor=0.5, seed=0, repair=False, native=True)
    _draw(ss, 300)
    space = ss.getStateSpace()
    smp = space.allocStateSampler()
    a, b = ob.State(space), ob.State(space)
    a[0], a[1] = 0.0, 5.0
    smp.sampleUniformNear(b(), a(), 1.0)
    smp.sampleGaussian(b(), a(), 1.0)
    assert stats.samples == 300 and stats.near_samples == 2
    stats.reset()
    assert stats.samples == 0 and stats.guided_samples == 0 and stats.near_samples == 0
    _draw(ss, 10)
    assert stats.samples == 10


def test_record_keeps_the_python_sampler():
    grid = _grid()
    ss = make_setup(grid, (-4.0, 3.0), (24.0, 20.0))
    stats = use_guidance(ss, _map(grid), bias_factor=0.5, seed=0, repair=False, record=True)
    assert isinstance(ss.getStateSpace().allocStateSampler(), HybridStateSampler)
    _draw(ss, 50)
    assert len(stats.points()[0]) == 50


@pytest.mark.parametrize("planner", ["RRT", "RRTstar", "InformedRRTstar"])
def test_guided_planners_solve_with_the_compiled_sampler(planner):
    grid = load_map(DEMO_MAPS / "demo_rooms.png")
    gm = GuidanceMap.route(grid, (10.0, 10.0), (118.0, 118.0))
    seed_everything(0)
    ss = make_setup(grid, (10.0, 10.0), (118.0, 118.0))
    p = make_planner(planner, ss.getSpaceInformation(), guided=True, range_cells=None)
    informed = p if planner == "InformedRRTstar" else None
    stats = use_guidance(ss, gm, bias_factor=0.5, seed=0, informed=informed, planner=p)
    ss.setPlanner(p)
    ss.solve(ob.PlannerTerminationCondition(ob.PlannerTerminationConditionFn(_after(4000))))
    assert ss.haveExactSolutionPath()
    assert stats.guided_samples > 0


def test_bad_tables_and_samplers_are_refused():
    m = nat._module
    with pytest.raises(ValueError, match="outside the grid"):
        m.GuidanceTable(np.array([99], np.int64), np.array([1.0]), 1, 4, 4, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="positive and finite"):
        m.GuidanceTable(np.array([1, 2], np.int64), np.array([1.0, 1.0]), 2, 4, 4, 0.0, 0.0, 1.0)
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0.0)
    bounds.setHigh(1.0)
    space.setBounds(bounds)
    fallback = space.allocDefaultStateSampler()
    counters = m.SampleCounters()
    with pytest.raises(ValueError, match="bias"):
        m.GuidedSampler(0, 2, [0.0, 0.0], [1.0, 1.0], 1.5, 0, fallback, counters)
    with pytest.raises(ValueError, match="bounds"):
        m.GuidedSampler(0, 2, [0.0], [1.0, 1.0], 0.5, 0, fallback, counters)


def _after(n: int):
    import functools
    import itertools

    return functools.partial(next, itertools.repeat(False, n), True)


def test_compiled_guided_objective_costs_and_planning():
    from lwplan_ompl.planners import _GuidedObjective, guided_objective, is_guided_objective

    grid = load_map(DEMO_MAPS / "demo_rooms.png")
    ss = make_setup(grid, (10.0, 10.0), (118.0, 118.0))
    si = ss.getSpaceInformation()
    compiled = guided_objective(si, (118.0, 118.0))
    python = guided_objective(si, (118.0, 118.0), native=False)
    assert isinstance(compiled, nat._module.GuidedPathLength)
    assert isinstance(python, _GuidedObjective)
    assert is_guided_objective(compiled) and is_guided_objective(python)
    a, b = ob.State(si.getStateSpace()), ob.State(si.getStateSpace())
    a[0], a[1], b[0], b[1] = 10.0, 10.0, 13.0, 14.0
    for obj in (compiled, python):
        assert obj.motionCost(a(), b()).value() == pytest.approx(5.0)
        assert obj.motionCostHeuristic(a(), b()).value() == pytest.approx(5.0)
        assert obj.stateCost(a()).value() == 0.0
        assert obj.hasCostToGoHeuristic()
    # guided BIT* through the compiled objective: the rejection sampler draws from the guided
    # sampler, and the run solves
    gm = GuidanceMap.route(grid, (10.0, 10.0), (118.0, 118.0))
    seed_everything(0)
    p = make_planner("BITstar", si, guided=True)
    ss.setPlanner(p)
    stats = use_guidance(ss, gm, bias_factor=0.9, seed=0)
    assert is_guided_objective(ss.getProblemDefinition().getOptimizationObjective())
    assert "guided objective" in stats.wired
    ss.solve(ob.PlannerTerminationCondition(ob.PlannerTerminationConditionFn(_after(3000))))
    assert ss.haveExactSolutionPath() and stats.guided_samples > 0
    with pytest.raises(ValueError, match="finite"):
        nat._module.GuidedPathLength(si, 2, math.nan, 0.0)


def test_guidance_made_on_another_grid_is_refused_in_one_line():
    from lwplan_ompl import LwplanError

    grid = _grid()
    other = OccupancyGrid(np.ones((40, 60), bool), resolution=0.25, origin=(-5.0, 2.0))
    ss = make_setup(grid, (-4.0, 3.0), (24.0, 20.0))
    with pytest.raises(LwplanError, match="made on a 40x60 grid at 0.25 m per cell") as err:
        use_guidance(ss, GuidanceMap.uniform(other), bias_factor=0.5)
    assert "\n" not in str(err.value)
    same = OccupancyGrid(grid.free.copy(), grid.resolution, grid.origin)  # equal, not identical
    use_guidance(ss, GuidanceMap.uniform(same), bias_factor=0.5, repair=False)
