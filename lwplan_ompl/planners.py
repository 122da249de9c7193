"""A small factory for the planners the project benchmarks.

Planners: RRT, RRT*, Informed RRT*, PRM, and OMPL's strongest asymptotically optimal planners of
the 1.7.0 wheel: BIT*, ABIT*, AIT*, EIT*.

Range (step size): ``range_cells=None`` (the default) leaves it to OMPL's self-configuration (a
fifth of the space's maximum extent for RRT, RRT* and Informed RRT*), the setting OMPL users
run; a number sets that many cells (the paper's step: :data:`PAPER_RANGE_CELLS`, 2 cells). PRM
and the BIT* family have no step size; the argument does not apply to them. Guided planners are named ``Guided-<name>`` (``Guided-RRTstar``, ...) so
OMPL's logs and the Planner Arena database keep them apart from their unguided twins.

How guided sampling reaches each planner:

* RRT, RRT*, PRM draw from ``space.allocStateSampler()``, i.e. the hybrid sampler that
  :func:`lwplan_ompl.use_guidance` installs.
* Informed RRT* with a path-length objective normally uses OMPL's
  ``PathLengthDirectInfSampler``, which takes the space's *default* sampler and so never sees
  a custom one. The guided variant switches to rejection sampling
  (``setInformedSampling(False)``, ``setSampleRejection(True)``): OMPL's ``RejectionInfSampler``
  draws from ``space.allocStateSampler()`` and rejects draws outside the informed ellipse.
* BIT*, ABIT*, AIT*, EIT* take their informed sampler from the objective
  (``allocInformedStateSampler``). The path-length objective gives the direct sampler; an
  objective that does not override it gives ``RejectionInfSampler`` over
  ``space.allocStateSampler()``. :func:`guided_objective` is such an objective: a
  ``MultiOptimizationObjective`` holding the path-length objective alone (weight 1, so costs
  are path lengths), with the path-length heuristics put back (cost-to-go: distance to the
  goal region; motion-cost heuristic: the space's distance, one Python call each). Without
  them the BIT* family loses its informed ordering and the rejection sampler cannot reject
  (measured on the quick rooms task, 0.5 s: guided BIT* drew 632 samples without, 1,601 with).
  :func:`set_objective` installs the right objective on a setup before a run;
  :func:`lwplan_ompl.use_guidance` does it for the planner it finds on the setup.

The unguided Informed RRT* and BIT* family keep OMPL's direct informed samplers: they are the
strongest unguided baselines.

Known limit: guided AIT* (through OMPL's ``RejectionInfSampler``) can run far past its time
limit once its informed set is a tiny share of where the guided sampler draws (a path close to
the straight segment): AIT* adds samples without checking the termination condition, and the
rejection sampler draws until one falls inside (measured: 0.5-4 million draws, 18-50 s, for a
0.5 s limit). The benchmark runs AIT* unguided only.

RRT* and Informed RRT* use the r-disc rewiring neighbourhood (``setKNearest(False)``) instead of
OMPL's default k-nearest one: asymptotic optimality holds for both, and on these maps the
k-nearest search made the C++ planner itself about 10x slower per iteration (measured: 1.8k vs
18k iterations/s on the 128 x 128 demo map with an all-valid C++ checker). BIT* and ABIT* are
built as their r-disc versions (``setUseKNearest(False)``; OMPL's constructors default to
k-nearest): OMPL reserves the names "BITstar" and "ABITstar" for the r-disc versions and
renames a k-nearest one to "kBITstar" / "kABITstar" at set-up, which would break the names the
benchmark keys its rows by. Every other BIT*-family setting is OMPL's default.
"""

from __future__ import annotations

import math
import numbers

from . import native as _native
from ._ompl import ob, og, ou
from .errors import LwplanError

PLANNERS = (
    "RRT",
    "RRTstar",
    "InformedRRTstar",
    "PRM",
    "BITstar",
    "ABITstar",
    "AITstar",
    "EITstar",
)
#: Planners whose guided variant needs :func:`guided_objective` on the problem definition.
OBJECTIVE_GUIDED = ("BITstar", "ABITstar", "AITstar", "EITstar")
#: Planners that sample an informed set; guided, they reach our sampler through OMPL's
#: rejection sampler (``use_guidance(..., informed=planner)`` draws inside the informed set).
INFORMED_PLANNERS = ("InformedRRTstar", *OBJECTIVE_GUIDED)
#: Planners with a step size (``setRange``).
RANGED = ("RRT", "RRTstar", "InformedRRTstar")
#: The paper's tree step, cells (``make_planner(..., range_cells=PAPER_RANGE_CELLS)``,
#: ``lwplan plan --range paper``); the default is OMPL's own range.
PAPER_RANGE_CELLS = 2.0
#: Planners that, unguided, draw through the project's sampler at bias 0 (uniform, counted, the
#: same per-sample overhead as guided); the informed ones keep OMPL's direct informed samplers
#: (the strongest unguided baselines), whose "samples" are their iteration counts.
COUNTED_UNGUIDED = tuple(p for p in PLANNERS if p not in INFORMED_PLANNERS)
_ALIASES = {
    "rrt": "RRT",
    "rrtstar": "RRTstar",
    "rrt*": "RRTstar",
    "informedrrtstar": "InformedRRTstar",
    "informedrrt*": "InformedRRTstar",
    "informed-rrt*": "InformedRRTstar",
    "prm": "PRM",
    "bitstar": "BITstar",
    "bit*": "BITstar",
    "abitstar": "ABITstar",
    "abit*": "ABITstar",
    "aitstar": "AITstar",
    "ait*": "AITstar",
    "eitstar": "EITstar",
    "eit*": "EITstar",
}
GUIDED_PREFIX = "Guided-"


def canonical_planner_name(name: str) -> str:
    """'rrt*', 'RRTstar', 'Guided-RRTstar', 'bit*' -> canonical name (LwplanError if unknown)."""
    key = name.strip()
    if key.startswith(GUIDED_PREFIX):
        key = key[len(GUIDED_PREFIX) :]
    canon = _ALIASES.get(key.lower().replace("_", ""))
    if canon is None:
        raise LwplanError(f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}")
    return canon


def planner_label(name: str, guided: bool) -> str:
    """The name a planner carries in logs: 'RRTstar' or 'Guided-RRTstar'."""
    canon = canonical_planner_name(name)
    return GUIDED_PREFIX + canon if guided else canon


def path_length_objective(si) -> ob.OptimizationObjective:
    """OMPL's path-length objective, made by OMPL's C++ code rather than from Python.

    An ``ob.PathLengthOptimizationObjective(si)`` built in Python is a boost.python wrapper
    that looks for a Python override on every virtual call (``motionCost``, ``combineCosts``,
    ``isCostBetterThan``: several per planner iteration, each a Python attribute lookup).
    RRT* spends most of its time there: 3-4x fewer iterations per second than with the same
    objective made in C++ (measured: Informed RRT* at OMPL's default range on a 256-cell map with
    the compiled checks, 7,900 vs 29,400 iterations per second). OMPL's RRT* makes the
    path-length objective itself when its problem has none; this takes that one.

    Args:
        si: the ``ob.SpaceInformation``.

    Returns:
        A path-length objective for ``si`` (the Python-built one if OMPL gave none back).
    """
    pdef = ob.ProblemDefinition(si)
    maker = og.RRTstar(si)
    maker.setProblemDefinition(pdef)
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_WARN)  # "no optimization objective specified" is the point here
    try:
        maker.setup()
    finally:
        ou.setLogLevel(level)
    obj = pdef.getOptimizationObjective() if pdef.hasOptimizationObjective() else None
    return obj if obj is not None else ob.PathLengthOptimizationObjective(si)


class _GuidedObjective(ob.MultiOptimizationObjective):
    """Path length as a ``MultiOptimizationObjective`` (see the module docstring)."""

    def __init__(self, si) -> None:
        super().__init__(si)
        self._si = si
        self.addObjective(path_length_objective(si), 1.0)
        self.setCostToGoHeuristic(ob.CostToGoHeuristic(ob.goalRegionCostToGo))

    def motionCostHeuristic(self, s1, s2):  # noqa: N802 (OMPL's name)
        return ob.Cost(self._si.distance(s1, s2))


def guided_objective(
    si, goal: tuple[float, float] | None = None, native: bool | None = None
) -> ob.OptimizationObjective:
    """A path-length objective that makes the BIT* family sample through the space's sampler.

    With the goal's world (x, y) on a RealVector space and the compiled part available
    (``native``: None = when available, see :mod:`lwplan_ompl.native`), the objective is the
    compiled one (``lwplan_ompl._native.GuidedPathLength``: the same costs and heuristics, no
    Python call per cost; the Python-built one made guided BIT* 10-25x slower than unguided on
    the quick suite). Otherwise it is a Python ``ob.MultiOptimizationObjective``.

    Args:
        si: the ``ob.SpaceInformation``.
        goal: world (x, y) of the goal state, metres (the cost-to-go heuristic's target).
        native: as above; False: the Python-built objective.

    Returns:
        An objective whose costs equal path lengths in metres.
    """
    space = si.getStateSpace()
    if (
        goal is not None
        and isinstance(space, ob.RealVectorStateSpace)
        and not isinstance(space, ob.SE2StateSpace)
        and _native.use_native(native)
    ):
        return _native.guided_objective(si, goal)
    return _GuidedObjective(si)


def is_guided_objective(obj) -> bool:
    """Whether ``obj`` is a :func:`guided_objective` (compiled or Python-built)."""
    return isinstance(obj, _GuidedObjective) or _native.is_guided_objective(obj)


def _goal_xy(pdef) -> tuple[float, float] | None:
    """World (x, y) of a problem's goal state (None for a goal region or no goal)."""
    goal = pdef.getGoal()
    if goal is None or not hasattr(goal, "getState"):
        return None
    s = goal.getState()
    if isinstance(pdef.getSpaceInformation().getStateSpace(), ob.SE2StateSpace):
        return float(s.getX()), float(s.getY())
    return float(s[0]), float(s[1])


def set_objective(simple_setup, name: str, guided: bool) -> ob.OptimizationObjective:
    """Install the objective a planner needs on a setup: :func:`guided_objective` for the
    guided BIT* family, OMPL's path-length objective otherwise.

    Args:
        simple_setup: an ``og.SimpleSetup`` (or an ``ob.ProblemDefinition``).
        name: the planner (any accepted spelling).
        guided: whether the planner samples through the guided sampler.

    Returns:
        The objective now installed.
    """
    canon = canonical_planner_name(name)
    pdef = (
        simple_setup.getProblemDefinition()
        if hasattr(simple_setup, "getProblemDefinition")
        else simple_setup
    )
    si = pdef.getSpaceInformation()
    obj = (
        guided_objective(si, _goal_xy(pdef))
        if guided and canon in OBJECTIVE_GUIDED
        else path_length_objective(si)
    )
    pdef.setOptimizationObjective(obj)
    return obj


def check_range_cells(range_cells) -> float | None:
    """Validate a tree step: None (OMPL's range) or a finite number of cells > 0.

    Raises:
        LwplanError: anything else (zero, negative, NaN, infinite, not a number).
    """
    if range_cells is None:
        return None
    ok = isinstance(range_cells, numbers.Real) and not isinstance(range_cells, bool)
    if not (ok and math.isfinite(range_cells) and range_cells > 0):
        raise LwplanError(
            f"planner range must be None (OMPL's) or a positive number of cells, got "
            f"{range_cells!r}"
        )
    return float(range_cells)


def make_planner(
    name: str,
    si,
    guided: bool = False,
    range_cells: float | None = None,
    resolution: float = 1.0,
):
    """Build an OMPL planner.

    Args:
        name: one of :data:`PLANNERS` (case-insensitive; 'rrt*', 'bit*' etc. accepted).
        si: the ``ob.SpaceInformation`` to plan in.
        guided: name it ``Guided-...``; for Informed RRT* also route its informed sampling
            through the space's (guided) state sampler. The guided BIT* family also needs
            :func:`set_objective` (or :func:`guided_objective`) on the problem definition.
            :func:`~lwplan_ompl.use_guidance` on a setup holding the planner does that wiring
            itself, for a planner made here or by OMPL's own constructor.
        range_cells: step size in cells of RRT, RRT* and Informed RRT*; ``None`` (default)
            leaves it to OMPL's self-configuration (a fifth of the space's maximum extent),
            :data:`PAPER_RANGE_CELLS` is the paper's 2 cells. Not used by the other planners.
        resolution: metres per cell, to turn ``range_cells`` into metres.

    Returns:
        An ``og.Planner`` (not yet set up).

    Raises:
        LwplanError: unknown planner, a range that is not a positive number, or PRM on a
            Dubins space.
    """
    canon = canonical_planner_name(name)
    check_range_cells(range_cells)
    if canon == "PRM" and isinstance(si.getStateSpace(), ob.DubinsStateSpace):
        # PRM's roadmap is undirected: an edge checked from a to b may be driven from b to a,
        # and a Dubins curve run the other way is another, unchecked curve (measured: paths
        # 0.2 cell deep into obstacles). Reeds-Shepp curves reverse into themselves.
        raise LwplanError(
            "PRM cannot plan on a Dubins space (its undirected roadmap drives edges both ways, "
            "Dubins motions are one-way); use RRT, RRTstar, InformedRRTstar or BIT*, or the "
            "reedsshepp space"
        )
    step = None if range_cells is None else float(range_cells) * float(resolution)
    if canon == "RRT":
        planner = og.RRT(si)
    elif canon == "RRTstar":
        planner = og.RRTstar(si)
        planner.setKNearest(False)
    elif canon == "InformedRRTstar":
        planner = og.InformedRRTstar(si)
        planner.setKNearest(False)
        if guided:
            planner.setInformedSampling(False)
            planner.setSampleRejection(True)
    elif canon == "PRM":
        planner = og.PRM(si)
    elif canon in ("BITstar", "ABITstar"):
        planner = getattr(og, canon)(si)
        planner.setName(planner_label(canon, guided))  # before: no renaming warning
        planner.setUseKNearest(False)
    else:
        planner = getattr(og, canon)(si)
    if step is not None and canon in RANGED:
        planner.setRange(step)
    planner.setName(planner_label(canon, guided))
    return planner
