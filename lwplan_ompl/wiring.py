"""Wiring a setup's planner for the guided samplers (what :func:`~lwplan_ompl.use_guidance` does
besides installing them): which OMPL planner it is, what it needs to draw from a custom sampler
(Informed RRT*'s rejection sampling, the BIT* family's objective, RRT*'s rewiring radius), and
the checks made before any of it (a start and a goal, guidance on the setup's grid).
"""

from __future__ import annotations

import math
import warnings

from ._ompl import ob, og
from .errors import LwplanError
from .planners import PLANNERS, _GuidedObjective, guided_objective, is_guided_objective
from .validity import position_getter

_PLANNER_CLASSES = tuple((name, getattr(og, name)) for name in PLANNERS)
_LABELS = {
    "RRT": "RRT",
    "RRTstar": "RRT*",
    "InformedRRTstar": "Informed RRT*",
    "PRM": "PRM",
    "BITstar": "BIT*",
    "ABITstar": "ABIT*",
    "AITstar": "AIT*",
    "EITstar": "EIT*",
}


def planner_kind(planner) -> str | None:
    """The name in :data:`~lwplan_ompl.planners.PLANNERS` of a planner's OMPL class, or None
    for any other class (subclasses included)."""
    cls = type(planner)
    return next((name for name, c in _PLANNER_CLASSES if cls is c), None)


def _path_length_problem(pdef) -> bool:
    """Whether the problem's objective is path length (OMPL's, the guided one, or none yet:
    OMPL's planners then make a path-length one), so that the informed set is the ellipse
    of :class:`~lwplan_ompl.informed.InformedSet`."""
    if not pdef.hasOptimizationObjective():
        return True
    obj = pdef.getOptimizationObjective()
    return isinstance(obj, (ob.PathLengthOptimizationObjective, _GuidedObjective)) or (
        is_guided_objective(obj)
    )


def wire_planner(simple_setup) -> tuple[object, object, tuple[str, ...]]:
    """Make the setup's planner reach the guided samplers (what :func:`use_guidance` does when
    it is given neither ``planner`` nor ``informed``).

    By the planner's class (``ss.getPlanner()``):

    * RRT, PRM: nothing; they draw from the state space's sampler (PRM through the valid-state
      sampler) already.
    * RRT*: passed on as ``planner`` (its rewiring radius sized for the guided samples).
    * Informed RRT* (or an RRT* set to informed or rejection sampling): switched to rejection
      sampling (``setInformedSampling(False)``, ``setSampleRejection(True)``), because OMPL's
      direct informed sampler draws from the space's default sampler and never from a custom
      one; with a path-length objective passed on as ``informed`` and ``planner``.
    * BIT*, ABIT*, EIT*, AIT*: :func:`~lwplan_ompl.planners.guided_objective` installed on the
      problem definition in place of a path-length objective (or none), because OMPL's
      path-length objective gives them its direct informed sampler; passed on as ``informed``
      and ``planner``. A problem with another objective keeps it (one warning): the planner
      then reaches the guided sampler only if that objective's informed sampler draws from the
      state space. AIT* is guided with one warning: OMPL's rejection sampler can keep it
      drawing far past its time limit once its informed set is a tiny share of where the
      guided sampler draws (measured: 18-50 s for a 0.5 s limit), which is why the benchmark
      runs AIT* unguided only; prefer EIT* or BIT*.
    * No planner set yet: nothing (call :func:`use_guidance` after ``ss.setPlanner``: an
      Informed RRT* or BIT*-family planner set later samples without the guidance).
    * Any other class (KPIECE1, SST, RRTConnect, PRM*, SORRT*, ...): one ``RuntimeWarning``;
      it is guided only as far as it draws from the state space's sampler or the valid-state
      sampler.

    A planner already set up (``ss.setup()`` or an earlier ``solve``) is cleared
    (``planner.clear()``: its tree or roadmap goes), because OMPL's planners take their samplers
    at set-up or after a clear only. The planner's neighbourhood (k-nearest or r-disc), name
    and range stay as they are (:func:`~lwplan_ompl.make_planner` builds the r-disc versions,
    measured faster).

    Args:
        simple_setup: an ``og.SimpleSetup``.

    Returns:
        ``(informed, planner, changed)``: the arguments :func:`use_guidance` goes on with, and
        short names of what was changed on the setup ("rejection sampling", "guided
        objective"; :attr:`SamplerStats.wired <lwplan_ompl.stats.SamplerStats.wired>`).
    """
    planner = simple_setup.getPlanner()
    if planner is None:
        return None, None, ()
    wiring = _wire(simple_setup, planner)
    if planner.isSetup():
        # a planner allocates its samplers (and the BIT* family its informed sampler, from
        # the objective) at set-up or after clear(): clear it so that this wiring is used
        planner.clear()
    return wiring


def _wire(simple_setup, planner) -> tuple[object, object, tuple[str, ...]]:
    """:func:`wire_planner` for a planner that is there."""
    kind = planner_kind(planner)
    if kind is None:
        warnings.warn(
            f"use_guidance: planner {planner.getName()} ({type(planner).__name__}) is guided "
            "only through the state sampler and the valid-state sampler; nothing else is "
            f"wired for it (wired planners: {', '.join(_LABELS.values())})",
            RuntimeWarning,
            stacklevel=4,  # the caller of use_guidance
        )
        return None, None, ()
    if kind in ("RRT", "PRM"):
        return None, None, ()
    pdef = simple_setup.getProblemDefinition()
    path_length = _path_length_problem(pdef)
    if kind in ("RRTstar", "InformedRRTstar"):
        informed = (
            kind == "InformedRRTstar"
            or bool(planner.getInformedSampling())
            or bool(planner.getSampleRejection())
        )
        if not informed:
            return None, planner, ()
        planner.setInformedSampling(False)  # first: OMPL refuses both on at once
        planner.setSampleRejection(True)
        return (planner if path_length else None), planner, ("rejection sampling",)
    # the BIT* family (OBJECTIVE_GUIDED)
    if kind == "AITstar":
        warnings.warn(
            "use_guidance: guided AIT* can run far past its time limit (OMPL's rejection "
            "sampler keeps drawing once the informed set is a tiny share of the guided "
            "samples); prefer EIT* or BIT*",
            RuntimeWarning,
            stacklevel=4,  # the caller of use_guidance
        )
    if not path_length:
        desc = pdef.getOptimizationObjective().getDescription() or "a custom objective"
        warnings.warn(
            f"use_guidance: {_LABELS[kind]} keeps the problem's objective ({desc}); it draws "
            "from the guided sampler only if that objective's informed sampler draws from "
            "the state space",
            RuntimeWarning,
            stacklevel=4,  # the caller of use_guidance
        )
        return None, planner, ()
    if pdef.hasOptimizationObjective() and is_guided_objective(pdef.getOptimizationObjective()):
        return planner, planner, ()
    task = setup_task(simple_setup)
    goal = task[1] if task is not None else None
    pdef.setOptimizationObjective(guided_objective(pdef.getSpaceInformation(), goal))
    return planner, planner, ("guided objective",)


def _check_same_grid(si, guidance) -> None:
    """One-line error when ``guidance`` was made on another grid than the one the setup's
    validity checker holds (other cells, resolution or origin): its draws would land in the
    wrong places. Setups whose checker is not the package's are not checked."""
    checker = si.getStateValidityChecker()
    mine = getattr(checker, "grid", None) if checker is not None else None
    theirs = getattr(guidance, "grid", None)
    if mine is None or theirs is None or mine is theirs:
        return
    same = (
        mine.shape == theirs.shape
        and math.isclose(mine.resolution, theirs.resolution, rel_tol=1e-9)
        and all(
            math.isclose(a, b, abs_tol=1e-9)
            for a, b in zip(mine.origin, theirs.origin, strict=True)
        )
    )
    if not same:
        raise LwplanError(
            f"use_guidance: the guidance was made on a {theirs.height}x{theirs.width} grid at "
            f"{theirs.resolution:g} m per cell, origin {tuple(theirs.origin)}, but the setup "
            f"checks a {mine.height}x{mine.width} grid at {mine.resolution:g} m per cell, "
            f"origin {tuple(mine.origin)}; make the guidance on the setup's map"
        )


def _check_task(simple_setup) -> None:
    """One-line error for a ``SimpleSetup`` without a start state or a goal."""
    if not hasattr(simple_setup, "getProblemDefinition"):
        return
    pdef = simple_setup.getProblemDefinition()
    missing = [
        what
        for what, absent in (
            ("start state", pdef.getStartStateCount() < 1),
            ("goal", pdef.getGoal() is None),
        )
        if absent
    ]
    if missing:
        raise LwplanError(
            f"use_guidance: the setup has no {' and no '.join(missing)}; set them "
            "(ss.setStartAndGoalStates) before use_guidance"
        )


def setup_task(simple_setup) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """World (x, y) of the first start state and of the goal state of a ``SimpleSetup``, or
    None when it has no start or its goal is not a single state (a goal region)."""
    if not hasattr(simple_setup, "getProblemDefinition"):
        return None
    pdef = simple_setup.getProblemDefinition()
    goal = pdef.getGoal()
    if pdef.getStartStateCount() < 1 or goal is None or not hasattr(goal, "getState"):
        return None
    pos = position_getter(simple_setup.getSpaceInformation().getStateSpace())
    return pos(pdef.getStartState(0)), pos(goal.getState())
