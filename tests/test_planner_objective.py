"""The path-length objective made by OMPL's C++ code: the same costs and the same plans as the
Python-built one."""

from __future__ import annotations

import numpy as np
import pytest

from lwplan_ompl import load_map, make_planner, make_setup, ob, path_xy, seed_everything
from lwplan_ompl.planners import path_length_objective, set_objective
from tests.conftest import DEMO_MAPS


def test_costs_are_path_lengths():
    grid = load_map(DEMO_MAPS / "demo_rooms.png")
    ss = make_setup(grid, (10.0, 10.0), (118.0, 118.0))
    si = ss.getSpaceInformation()
    obj = path_length_objective(si)
    assert obj is not None
    a, b = ob.State(si.getStateSpace()), ob.State(si.getStateSpace())
    a[0], a[1], b[0], b[1] = 10.0, 10.0, 13.0, 14.0
    assert obj.motionCost(a(), b()).value() == pytest.approx(5.0)
    assert obj.isCostBetterThan(ob.Cost(1.0), ob.Cost(2.0))
    assert set_objective(ss, "RRTstar", guided=False) is not None


@pytest.mark.parametrize("planner", ["RRTstar", "InformedRRTstar"])
def test_same_plan_as_with_the_python_built_objective(planner):
    grid = load_map(DEMO_MAPS / "demo_rooms.png")

    def run(python_built: bool) -> np.ndarray:
        seed_everything(3)
        ss = make_setup(grid, (10.0, 10.0), (118.0, 118.0))
        si = ss.getSpaceInformation()
        if python_built:
            ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        p = make_planner(planner, si, range_cells=None)
        ss.setPlanner(p)
        ss.solve(ob.PlannerTerminationCondition(ob.PlannerTerminationConditionFn(_after(3000))))
        assert ss.haveExactSolutionPath()
        return path_xy(ss.getSolutionPath())

    np.testing.assert_array_equal(run(False), run(True))


def _after(n: int):
    import functools
    import itertools

    return functools.partial(next, itertools.repeat(False, n), True)
