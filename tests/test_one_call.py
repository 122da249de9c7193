"""``use_guidance(ss, guidance)`` on a setup whose planner came straight from OMPL wires it as
the explicit calls do (``make_planner(guided=True)``, ``set_objective(guided=True)``,
``use_guidance(informed=p, planner=p)``); planners it does not know get one warning; bad
setups are refused in one line."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import lwplan_ompl as L
from lwplan_ompl.planners import INFORMED_PLANNERS, OBJECTIVE_GUIDED, is_guided_objective

START, GOAL = (5, 30), (55, 30)
SUPPORTED = (
    "RRT",
    "RRTstar",
    "InformedRRTstar",
    "PRM",
    "BITstar",
    "ABITstar",
    "AITstar",
    "EITstar",
)
#: what use_guidance reports it wired, beside the samplers
WIRED = {
    "RRT": (),
    "PRM": (),
    "RRTstar": ("rewiring radius",),
    "InformedRRTstar": ("rejection sampling", "informed set", "rewiring radius"),
    "BITstar": ("guided objective", "informed set", "rewiring radius"),
    "ABITstar": ("guided objective", "informed set", "rewiring radius"),
    "AITstar": ("guided objective", "informed set", "rewiring radius"),
    "EITstar": ("guided objective", "informed set"),  # EIT* has no rewire factor
}


def _band(grid: L.OccupancyGrid) -> L.GuidanceMap:
    """Guidance on the rows through the wall's gap."""
    prob = np.zeros(grid.shape, np.float32)
    prob[50:58, :] = 1.0
    return L.GuidanceMap(prob, grid)


def _user_setup(grid, name):
    """A user's setup: the planner made by OMPL's own constructor, set before use_guidance."""
    L.seed_everything(0)
    ss = L.make_setup(grid, START, GOAL)
    p = getattr(L.og, name)(ss.getSpaceInformation())
    ss.setPlanner(p)
    return ss, p


def _explicit_setup(grid, name):
    """The explicit wiring: make_planner + set_objective + use_guidance(informed=, planner=)."""
    L.seed_everything(0)
    ss = L.make_setup(grid, START, GOAL)
    p = L.make_planner(name, ss.getSpaceInformation(), guided=True)
    ss.setPlanner(p)
    L.set_objective(ss, name, guided=True)
    informed = p if name in INFORMED_PLANNERS else None
    stats = L.use_guidance(ss, _band(grid), 0.9, seed=0, informed=informed, planner=p)
    return ss, p, stats


def _sampling_flags(p) -> tuple | None:
    if not hasattr(p, "getInformedSampling"):
        return None
    return bool(p.getInformedSampling()), bool(p.getSampleRejection())


@pytest.mark.parametrize("name", SUPPORTED)
def test_one_call_wires_each_planner_as_the_explicit_calls_do(wall_grid, name):
    ss, p = _user_setup(wall_grid, name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stats = L.use_guidance(ss, _band(wall_grid), 0.9, seed=0)
    ours = [w for w in caught if issubclass(w.category, RuntimeWarning)]
    if name == "AITstar":  # guided, with one warning about its time limit
        assert len(ours) == 1 and "time limit" in str(ours[0].message)
        assert "\n" not in str(ours[0].message)
    else:
        assert ours == []
    assert stats.wired == WIRED[name]
    ess, ep, estats = _explicit_setup(wall_grid, name)
    # the explicit path wires the same informed set and rewiring radius ...
    assert [w for w in stats.wired if w in ("informed set", "rewiring radius")] == list(
        estats.wired
    )
    # ... the same informed-sampling flags (Informed RRT*: rejection sampling through ours) ...
    assert _sampling_flags(p) == _sampling_flags(ep)
    if name == "InformedRRTstar":
        assert _sampling_flags(p) == (False, True)
    # ... and the same objective
    obj = ss.getProblemDefinition().getOptimizationObjective()
    eobj = ess.getProblemDefinition().getOptimizationObjective()
    assert type(obj) is type(eobj)
    assert is_guided_objective(obj) == (name in OBJECTIVE_GUIDED)
    # the planner itself is left as the user made it (name, neighbourhood)
    assert p.getName() == getattr(L.og, name)(ss.getSpaceInformation()).getName()
    ss.solve(0.3)
    if name != "AITstar":  # AIT*'s Python heuristics make it slow to a first path here
        assert ss.haveExactSolutionPath()
    assert stats.samples > 20
    assert stats.guided_samples > 0.6 * stats.samples  # the samplers draw guided samples


def test_planner_set_up_before_the_call_is_cleared_and_uses_the_guidance(wall_grid):
    """BIT* takes its informed sampler at set-up: a planner already set up is cleared."""
    ss, p = _user_setup(wall_grid, "BITstar")
    ss.setup()
    stats = L.use_guidance(ss, _band(wall_grid), 0.9, seed=0)
    ss.solve(0.3)
    assert ss.haveExactSolutionPath() and stats.guided_samples > 0


def test_explicit_arguments_win_over_the_setups_planner(wall_grid):
    ss, p = _user_setup(wall_grid, "InformedRRTstar")
    stats = L.use_guidance(ss, _band(wall_grid), 0.9, seed=0, planner=p)
    assert _sampling_flags(p) == (True, False)  # not switched: the caller chose the wiring
    assert stats.wired == ("rewiring radius",)
    ss2, p2 = _user_setup(wall_grid, "BITstar")
    stats2 = L.use_guidance(ss2, _band(wall_grid), 0.9, seed=0, informed=p2)
    pdef = ss2.getProblemDefinition()
    assert isinstance(pdef.getOptimizationObjective(), L.ob.PathLengthOptimizationObjective)
    assert stats2.wired == ("informed set",)


def test_no_planner_yet_wires_nothing(wall_grid):
    L.seed_everything(0)
    ss = L.make_setup(wall_grid, START, GOAL)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stats = L.use_guidance(ss, _band(wall_grid), 0.9, seed=0)
    assert stats.wired == ()
    ss.setPlanner(L.og.RRT(ss.getSpaceInformation()))  # samples through the space's sampler
    ss.solve(0.5)
    assert ss.haveExactSolutionPath() and stats.guided_samples > 0


@pytest.mark.parametrize("name", ["KPIECE1", "SST", "SORRTstar"])
def test_a_planner_it_cannot_wire_gets_one_warning(wall_grid, name):
    ss, p = _user_setup(wall_grid, name)
    flags = _sampling_flags(p)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stats = L.use_guidance(ss, _band(wall_grid), 0.9, seed=0)
    ours = [w for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(ours) == 1
    msg = str(ours[0].message)
    assert name in msg and "only through the state sampler" in msg and "\n" not in msg
    assert stats.wired == () and _sampling_flags(p) == flags  # nothing changed


def test_another_objective_is_kept_with_one_warning(wall_grid):
    ss, p = _user_setup(wall_grid, "BITstar")
    clearance = L.ob.MaximizeMinClearanceObjective(ss.getSpaceInformation())
    ss.setOptimizationObjective(clearance)
    with pytest.warns(RuntimeWarning, match="keeps the problem's objective") as rec:
        stats = L.use_guidance(ss, _band(wall_grid), 0.9, seed=0)
    assert len(rec) == 1
    assert ss.getProblemDefinition().getOptimizationObjective() is clearance
    assert "informed set" not in stats.wired  # the ellipse is a path-length set


def _bare_setup(with_start: bool, with_goal: bool):
    space = L.ob.RealVectorStateSpace(2)
    bounds = L.ob.RealVectorBounds(2)
    bounds.setLow(0.0)
    bounds.setHigh(60.0)
    space.setBounds(bounds)
    ss = L.og.SimpleSetup(space)
    ss.setStateValidityChecker(L.ob.StateValidityCheckerFn(lambda s: True))
    st = L.ob.State(space)
    st[0], st[1] = 5.0, 30.0
    if with_start:
        ss.addStartState(st)
    if with_goal:
        ss.setGoalState(st)
    ss.setPlanner(L.og.InformedRRTstar(ss.getSpaceInformation()))
    return ss


@pytest.mark.parametrize(
    ("start", "goal", "words"),
    [
        (False, False, "no start state and no goal"),
        (False, True, "no start"),
        (True, False, "no goal"),
    ],
)
def test_setup_without_start_or_goal_is_one_line(wall_grid, start, goal, words):
    ss = _bare_setup(start, goal)
    with pytest.raises(L.LwplanError, match=words) as exc:
        L.use_guidance(ss, _band(wall_grid), 0.9)
    assert "\n" not in str(exc.value)
    assert _sampling_flags(ss.getPlanner()) == (True, False)  # refused before any wiring


def test_unsupported_space_is_one_line(wall_grid):
    ss = L.og.SimpleSetup(L.ob.SO2StateSpace())
    with pytest.raises(L.LwplanError, match="unsupported state space SO2StateSpace") as exc:
        L.use_guidance(ss, _band(wall_grid), 0.9)
    assert "\n" not in str(exc.value)


def test_bias_zero_leaves_the_planner_alone(wall_grid):
    """Uniform sampling (bias 0) wires nothing: OMPL's own informed sampler is the better
    unguided choice, and a planner OMPL's benchmark set on the setup gets no warning."""
    ss, p = _user_setup(wall_grid, "InformedRRTstar")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stats = L.use_guidance(ss, L.GuidanceMap.uniform(wall_grid), 0.0, seed=0)
    assert stats.wired == () and _sampling_flags(p) == (True, False)
    ss2, _ = _user_setup(wall_grid, "KPIECE1")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        L.use_guidance(ss2, L.GuidanceMap.uniform(wall_grid), 0.0, seed=0)
