"""The planner factory: OMPL's BIT*, ABIT*, AIT*, EIT* run from Python on our setups;
guided ones sample through our sampler (the guided objective), unguided ones keep OMPL's; the
range setting; unknown names."""

from __future__ import annotations

import pytest

import lwplan_ompl as L
from benchmarks.tasks import quick_tasks

BIT_FAMILY = ("BITstar", "ABITstar", "AITstar", "EITstar")


@pytest.fixture(scope="module")
def task():
    return next(t for t in quick_tasks() if t.name == "rooms-0")


def _solve(task, name: str, guided: bool, time: float = 0.3):
    L.seed_everything(3)
    ss = L.make_setup(task.grid, task.start, task.goal)
    si = ss.getSpaceInformation()
    obj = L.set_objective(ss, name, guided)
    gm = L.GuidanceMap.from_array(task.oracle, task.grid, repair=False)
    stats = L.use_guidance(ss, gm if guided else L.GuidanceMap.uniform(task.grid), 0.9, seed=1)
    p = L.make_planner(name, si, guided=guided, range_cells=None)
    ss.setPlanner(p)
    ss.solve(time)
    return ss, p, stats, obj


@pytest.mark.parametrize("name", BIT_FAMILY)
def test_bit_family_guided_draws_guided_samples(task, name):
    ss, p, stats, obj = _solve(task, name, guided=True, time=0.5)
    assert p.getName() == f"Guided-{name}"
    from lwplan_ompl.planners import is_guided_objective

    assert is_guided_objective(obj) and obj.hasCostToGoHeuristic()
    assert stats.guided_samples > 0 and stats.samples > stats.guided_samples
    # the guided objective's costs are path lengths
    if ss.haveExactSolutionPath():
        path = ss.getSolutionPath()
        assert path.cost(obj).value() == pytest.approx(path.length(), rel=1e-9)


@pytest.mark.parametrize("name", BIT_FAMILY)
def test_bit_family_unguided_keeps_ompls_sampler(task, name):
    ss, p, stats, obj = _solve(task, name, guided=False)
    assert p.getName() == name  # r-disc BIT*/ABIT* keep their names (no 'k' prefix)
    assert type(obj).__name__ == "PathLengthOptimizationObjective"
    assert stats.samples == 0  # OMPL's direct informed sampler, not ours
    assert ss.haveSolutionPath()


def test_range_default_is_ompls(task):
    ss = L.make_setup(task.grid, task.start, task.goal)
    si = ss.getSpaceInformation()
    p = L.make_planner("RRTstar", si, range_cells=None)
    p.setProblemDefinition(ss.getProblemDefinition())
    p.setup()
    assert p.getRange() == pytest.approx(0.2 * si.getMaximumExtent())
    q = L.make_planner("RRTstar", si, range_cells=2.0, resolution=0.5)
    assert q.getRange() == 1.0


def test_unknown_planner_names():
    for bad in ("FOO", "BITstar2", "Guided-SST"):
        with pytest.raises(L.LwplanError, match="unknown planner") as exc:
            L.canonical_planner_name(bad)
        assert "\n" not in str(exc.value) and "EITstar" in str(exc.value)
    assert L.canonical_planner_name("bit*") == "BITstar"
    assert L.canonical_planner_name("Guided-EITstar") == "EITstar"
    with pytest.raises(L.LwplanError, match="range"):
        L.make_planner("RRT", None, range_cells=0)
