"""The compiled part: one door to the ``lwplan_ompl._native`` extension.

The extension holds, in C++ and called by OMPL's planners with no Python in the loop:

* a grid checker (an ``ob.StateValidityChecker``) and a straight-motion validator (an
  ``ob.MotionValidator``): the same answers as :class:`~lwplan_ompl.validity.GridValidityChecker`
  and :class:`~lwplan_ompl.segments.SegmentChecker` (step for step the same walk), 100-400 times
  faster per call;
* the hybrid guided sampler (an ``ob.StateSampler``, :func:`guided_sampler`): the distribution of
  :class:`~lwplan_ompl.sampler.HybridStateSampler`;
* the guided path-length objective of the BIT* family (an ``ob.OptimizationObjective``,
  :func:`guided_objective`).
* the least-cost route search of the guidance repair and the route band (:func:`route_search`:
  A* over a 16-neighbourhood; scikit-image's ``MCP_Geometric`` over 8 neighbours without it).

It is built by the ordinary install against the boost.python library and libompl of the
``ompl==1.7.0`` wheel (see ``setup.py``) and checked against them at import (:func:`status`).

Whether it is used:

* ``LWPLAN_NATIVE=0`` in the environment, or ``native=False`` where an API takes it, selects
  the Python classes;
* otherwise the compiled ones are used when the extension imports and passes a self-check
  against the loaded OMPL (a virtual call through each class, data members read back by the
  wheel's own bindings): if not, the Python classes are used and one warning says why.

:func:`status` says which path is in use and why, in one line (``lwplan`` prints it).
"""

from __future__ import annotations

import math
import os
import warnings
import weakref
from dataclasses import dataclass

import numpy as np

from ._ompl import ob, og, ou
from .grid import OccupancyGrid
from .segments import SegmentChecker

#: space kinds of the extension: how (x, y) is read from a state
REAL_VECTOR, SE2 = 0, 1


@dataclass(frozen=True)
class NativeStatus:
    """Whether the compiled checks can be used.

    Attributes:
        available: the extension imported and passed its self-check.
        enabled: ``available`` and not switched off by ``LWPLAN_NATIVE=0``.
        reason: one line saying why, for logs and ``lwplan``'s output.
    """

    available: bool
    enabled: bool
    reason: str


_module = None
_status: NativeStatus | None = None


def _self_check(mod) -> None:
    """Raise RuntimeError unless the extension's classes behave as OMPL 1.7.0's own.

    A 2 x 2 grid with one occupied cell: the wheel's ``SpaceInformation.isValid`` and
    ``checkMotion`` (inline C++ compiled into the wheel, calling the first virtual slots of our
    classes), the checker's margin (an extension built before it had one fails here), the
    clearance slot through the wheel's binding, ``getSpecs()`` (a data member
    read at the wheel's offset), the objective's description and cost-to-go heuristic (data
    members read by the wheel's code) and the sampler's draw slots (through the wheel's
    ``StateSampler`` binding) must give the known answers.
    """
    free = np.array([[True, True], [True, False]])
    walk = _walk_for(mod, OccupancyGrid(free))
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0.0)
    bounds.setHigh(2.0)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    checker = mod.GridChecker(walk, REAL_VECTOR)
    validator = mod.SegmentValidator(walk, REAL_VECTOR, 2)
    si.setStateValidityChecker(checker)
    si.setMotionValidator(validator)
    a, b, c = ob.State(space), ob.State(space), ob.State(space)
    a[0], a[1] = 0.5, 0.5
    b[0], b[1] = 1.5, 1.5  # the occupied cell (row 1, col 1)
    c[0], c[1] = 1.5, 0.5
    # with a margin: c's square (+- 0.2) stays in free cells, a corner of d's reaches (1, 1)
    square = mod.GridChecker(walk, REAL_VECTOR, 0.2)
    d = ob.State(space)
    d[0], d[1] = 0.9, 0.9
    got = (
        si.isValid(a()),
        si.isValid(b()),
        checker.isValid(d()),
        square.isValid(c()),
        square.isValid(d()),
        si.checkMotion(a(), c()),
        si.checkMotion(a(), b()),
        si.getStateValidityChecker().clearance(c()),
        si.getStateValidityChecker().getSpecs().clearanceComputationType,
        validator.valid_count,
        validator.invalid_count,
    )
    objective = mod.GuidedPathLength(si, 2, 1.5, 0.5)
    got += (objective.getDescription(), objective.hasCostToGoHeuristic())
    # the sampler's slots, called through the wheel's StateSampler binding
    counters = mod.SampleCounters()
    sampler = mod.GuidedSampler(
        REAL_VECTOR, 2, [0.0, 0.0], [2.0, 2.0], 0.0, 1, space.allocDefaultStateSampler(), counters
    )
    sampler.sampleUniform(b())
    sampler.sampleUniformNear(c(), a(), 0.1)
    inside = 0.0 <= b[0] < 2.0 and 0.0 <= b[1] < 2.0
    got += (inside, counters.drawn, counters.near)
    want = (True, False, True, True, False, True, False, 1.0)
    want += (ob.StateValidityCheckerSpecs.EXACT, 1, 1)
    want += ("Guided path length", True, True, 1, 1)
    if got != want:
        raise RuntimeError(f"the loaded OMPL does not match the extension's layout ({got})")


def status() -> NativeStatus:
    """Load and check the extension once; say whether the compiled checks are in use."""
    global _module, _status
    if _status is None:
        switched_off = os.environ.get("LWPLAN_NATIVE", "1").strip() == "0"
        try:
            from . import _native as mod

            _self_check(mod)
        except ImportError as exc:
            _status = NativeStatus(False, False, f"Python checks (extension not built: {exc})")
        except (RuntimeError, TypeError, ValueError, AttributeError) as exc:
            _status = NativeStatus(False, False, f"Python checks ({exc})")
        else:
            _module = mod
            if switched_off:
                _status = NativeStatus(True, False, "Python checks (LWPLAN_NATIVE=0)")
            else:
                _status = NativeStatus(True, True, "compiled checks and sampler")
        if not _status.available and not switched_off:
            warnings.warn(
                f"lwplan_ompl: compiled validity checks unavailable, using {_status.reason}",
                RuntimeWarning,
                stacklevel=3,
            )
    return _status


def use_native(native: bool | None = None) -> bool:
    """Resolve an API's ``native`` flag: None = the default (:func:`status`), True = the
    compiled checks (ValueError when they are unavailable), False = the Python checks."""
    st = status()
    if native is None:
        return st.enabled
    if native and not st.available:
        raise ValueError(f"compiled checks requested but unavailable: {st.reason}")
    return bool(native)


def route_search():
    """The compiled least-cost route search (``least_cost_route(cost, h, w, s_row, s_col,
    g_row, g_col, diagonal)``: (bytes of int64 (row, col) pairs, the route's cost), or None for
    no route; ``native_src/route_search.hpp`` says which steps it takes) when the compiled part
    is in use, else None: the repair then searches with scikit-image. Unlike the checks it
    needs nothing from OMPL, so it is not part of the self-check."""
    if not status().enabled:
        return None
    return getattr(_module, "least_cost_route", None)  # None: an extension built before it


def _walk_for(mod, grid: OccupancyGrid, checker: SegmentChecker | None = None):
    sc = checker if checker is not None else SegmentChecker(grid)
    occupied = np.ascontiguousarray(~grid.free).view(np.uint8)
    bound = np.frombuffer(sc._clear, dtype=np.float32)
    ox, oy = grid.origin
    if "clearance_map" in vars(grid) or sc._k == 1:
        clearance = np.ascontiguousarray(grid.clearance_map, dtype=np.float32)
    else:
        # a large map whose distance transform nothing has needed yet: clearance() asks the
        # Python reference, which computes it at the first call
        clearance = _lazy_clearance(grid)
    return mod.Grid(
        occupied,
        bound,
        clearance,
        grid.width,
        grid.height,
        float(ox),
        float(oy),
        float(grid.resolution),
        int(sc._k),
        int(sc._wk),
        bool(sc.skips),
    )


def _lazy_clearance(grid: OccupancyGrid):
    """(x, y) -> clearance in metres from ``grid.clearance_map`` (computed at the first call).
    Holds the grid weakly: the cache of native grids is keyed by the grid itself."""
    ref = weakref.ref(grid)

    def clearance(x: float, y: float) -> float:
        g = ref()
        if g is None:
            return 0.0
        row, col = g.world_to_cell(x, y)
        row, col = min(max(row, 0), g.height - 1), min(max(col, 0), g.width - 1)
        return float(g.clearance_map[row, col])

    return clearance


def native_grid(grid: OccupancyGrid):
    """The extension's copy of ``grid`` (occupancy, clearance bound, clearance), made once per
    grid object and shared by every checker built on it. Raises ValueError when the compiled
    checks are unavailable."""
    return _cached(grid)[0]


def _cached(grid: OccupancyGrid):
    """(native grid, the Python SegmentChecker it was made from), once per grid object: kept
    in the grid's own attributes, so they go when the grid goes (the checker refers back to
    the grid, which a cache keyed by the grid would keep alive for ever)."""
    use_native(True)
    entry = grid.__dict__.get("_native_checks")
    if entry is None:
        sc = SegmentChecker(grid)
        entry = (_walk_for(_module, grid, sc), sc)
        grid.__dict__["_native_checks"] = entry
    return entry


def space_kind(space: ob.StateSpace) -> tuple[int, int]:
    """(kind, dimensions) of a supported space: RealVector(>= 2) or SE2 (Dubins and
    Reeds-Shepp included). TypeError / ValueError for anything else."""
    if isinstance(space, ob.SE2StateSpace):
        return SE2, 3
    if isinstance(space, ob.RealVectorStateSpace):
        dims = space.getDimension()
        if dims < 2:
            raise ValueError("a RealVectorStateSpace needs at least 2 dimensions (x, y)")
        return REAL_VECTOR, dims
    raise TypeError(
        f"unsupported state space {type(space).__name__}: use RealVectorStateSpace(2), "
        "SE2StateSpace, DubinsStateSpace or ReedsSheppStateSpace"
    )


def grid_checker(si: ob.SpaceInformation, grid: OccupancyGrid, margin: float = 0.0):
    """A compiled state validity checker for ``si``'s space on ``grid``: the answers of
    :class:`~lwplan_ompl.validity.GridValidityChecker` with the same ``margin`` (metres, in
    [0, half a cell): the square around the state that must be free)."""
    from .validity import check_margin  # validity imports this module

    kind, _ = space_kind(si.getStateSpace())
    margin = check_margin(margin, grid.resolution)
    walk, sc = _cached(grid)
    checker = _module_or_raise().GridChecker(walk, kind, margin)
    checker.grid = grid
    checker.checker = sc  # the Python reference of the same checks (same attribute as
    checker.motion_validator = None  # GridValidityChecker's)
    return checker


def segment_validator(si: ob.SpaceInformation, grid: OccupancyGrid):
    """A compiled straight-motion validator for ``si``'s space on ``grid`` (exact grid walk;
    OMPL's valid / invalid motion counters kept)."""
    kind, dims = space_kind(si.getStateSpace())
    return _module_or_raise().SegmentValidator(native_grid(grid), kind, dims)


def _module_or_raise():
    use_native(True)
    return _module


def guided_objective(si, goal: tuple[float, float]):
    """The compiled path-length objective for guided BIT*-family planners on a RealVector
    space (see :func:`lwplan_ompl.planners.guided_objective`)."""
    dims = si.getStateSpace().getDimension()
    return _module_or_raise().GuidedPathLength(si, int(dims), float(goal[0]), float(goal[1]))


def is_guided_objective(obj) -> bool:
    """Whether ``obj`` is the compiled guided objective."""
    return _module is not None and isinstance(obj, _module.GuidedPathLength)


#: Goal bias and range an RRT carries for an instant while :func:`plane_nearest` finds its
#: nearest-neighbour member (values no caller sets: the search needs them to be unique).
_SLOT_BIAS = 0.0123456789012345
_SLOT_RANGE = 1234.5678901234567


def plane_nearest(planner, space) -> bool:
    """Give OMPL's RRT (an ``og.RRT`` not set up yet, on a ``RealVectorStateSpace(2)``) the
    compiled plane nearest-neighbour structure in place of OMPL's default (GNAT): the same
    nearest motion (exact Euclidean distance, ties aside), found in a 2-d tree on (x, y)
    instead of a metric tree that calls a distance function for every comparison. OMPL's
    planner keeps everything else. The planner's member is found from a goal bias and range
    set for the purpose through the wheel's bindings (and put back); True when installed,
    False (OMPL's default kept) for any other planner or space, a planner set up already, or
    a member not found exactly once. Installed just before the planner is set up (as the
    dataset generator does), a seeded run finds the same paths as with OMPL's default, since
    the seed the default would take at set-up is taken here."""
    if _module is None or not status().enabled or type(planner) is not og.RRT:
        return False
    kind, dims = space_kind(space)
    if kind != REAL_VECTOR or dims != 2:
        return False
    b = space.getBounds()
    box = (float(b.low[0]), float(b.low[1]), float(b.high[0]), float(b.high[1]))
    bias, step = planner.getGoalBias(), planner.getRange()
    try:
        planner.setGoalBias(_SLOT_BIAS)
        planner.setRange(_SLOT_RANGE)
        ok = _module.install_plane_nearest(planner, _SLOT_BIAS, _SLOT_RANGE, *box)
    finally:
        planner.setGoalBias(bias)
        planner.setRange(step)
    if ok:
        # OMPL's default structure would take one seed from OMPL's seed sequence when the
        # planner is set up (its random engine); taking it here keeps every later object's
        # seed, so a seeded run draws what it drew with OMPL's structure
        ou.RNG()
    return bool(ok)


#: Draws between two looks at a pending guidance future (a short interval: each look also lets
#: the thread making the map take the interpreter lock, which the planning thread holds).
PENDING_EVERY = 8
#: Draws between two reads of an informed planner's best cost (as the Python sampler's
#: informed batch) and two updates of the rewiring tuner.
READY_EVERY = 1024


def guidance_table(guidance):
    """The extension's table of a :class:`~lwplan_ompl.guidance.GuidanceMap` (cells of
    non-zero weight and their running sum), made once per map; None for a map without mass."""
    if guidance.is_uniform:
        return None
    table = getattr(guidance, "_native_table", None)
    if table is None:
        cells, cum = guidance._table()
        g = guidance.grid
        ox, oy = g.origin
        table = _module_or_raise().GuidanceTable(
            cells, cum, len(cells), g.width, g.height, float(ox), float(oy), float(g.resolution)
        )
        guidance._native_table = table
    return table


def guided_sampler(
    space,
    guidance,
    bias: float,
    seed: int,
    stats,
    informed=None,
    tuner=None,
    on_map=None,
):
    """A compiled hybrid sampler (``ob.StateSampler``) for ``space``: the same distribution as
    :class:`~lwplan_ompl.sampler.HybridStateSampler` (guided with probability ``bias``, uniform
    over the bounds otherwise; informed ellipse for informed planners), drawn in C++.

    Args:
        space: RealVectorStateSpace(>= 2) or an SE2-like space.
        guidance: a GuidanceMap, or a GuidanceFuture (uniform until it is ready).
        bias: the guided share in [0, 1].
        seed: seed of the sampler's own generator (a 64-bit integer).
        stats: the :class:`~lwplan_ompl.stats.SamplerStats` that counts its draws.
        informed: an :class:`~lwplan_ompl.informed.InformedSet` (RealVector(2) only) or None.
        tuner: a :class:`~lwplan_ompl.informed.RewireTuner` to update, or None.
        on_map: called with a future's map when it arrives (the caller's bookkeeping); returns
            the map to use.

    Returns:
        The sampler; Python is called only every :data:`PENDING_EVERY` draws while a future is
        pending and every :data:`READY_EVERY` draws for ``informed`` / ``tuner``.
    """
    mod = _module_or_raise()
    kind, dims = space_kind(space)
    b = space.getBounds()
    n = 2 if kind == SE2 else dims
    low = [float(b.low[i]) for i in range(n)]
    high = [float(b.high[i]) for i in range(n)]
    if stats._native is None:
        stats._native = mod.SampleCounters()
    smp = mod.GuidedSampler(
        kind,
        dims,
        low,
        high,
        float(bias),
        int(seed),
        space.allocDefaultStateSampler(),
        stats._native,
    )
    pending = guidance if not hasattr(guidance, "is_uniform") else None
    massless = None  # a ready map without mass: warned about at the first draw, as the Python
    if pending is None:  # sampler does
        if tuner is not None:
            tuner.on_map(guidance)
        if bias > 0.0:  # bias 0 never draws from the map: no table (seconds on a large map)
            table = guidance_table(guidance)
            if table is None:
                massless = guidance
            else:
                smp.set_guidance(table)
    if informed is not None:
        smp.set_informed(*informed.start, *informed.goal)
    periodic = informed is not None or tuner is not None
    if pending is not None or periodic or massless is not None:
        # the "pending" interval applies while the sampler has no map: a future's, or for a
        # massless map the periodic one (or, with nothing periodic, only the first draw)
        first = PENDING_EVERY if pending is not None else READY_EVERY if periodic else 1 << 62
        smp.set_refresh(
            _refresh(smp, pending, informed, tuner, on_map, massless, guided=bias > 0.0),
            first,
            READY_EVERY,
            periodic,
        )
    return smp


def _refresh(smp, pending, informed, tuner, on_map, massless=None, guided=True):
    """The sampler's periodic Python step. Holds the sampler weakly (the sampler holds it).
    ``guided`` False (bias 0): a future's maps are taken over for the caller's bookkeeping but
    no sampling table is built for them (the sampler never draws from a map)."""
    ref = weakref.ref(smp)
    state = {"pending": pending, "massless": massless, "early": False}

    def refresh() -> float:
        if state["massless"] is not None:
            state["massless"].warn_if_uniform()
            state["massless"] = None
        fut = state["pending"]
        if fut is not None and fut.done():
            state["pending"] = None
            gm = on_map(fut) if on_map is not None else None
            s = ref()
            if s is not None and guided:
                table = None if gm is None else guidance_table(gm)
                if table is not None or state["early"]:
                    s.set_guidance(table)  # None: back to uniform after an early map
                if gm is not None and table is None:
                    gm.warn_if_uniform()
        elif guided and fut is not None and not state["early"] and fut.early is not None:
            state["early"] = True  # the route band until the final map comes
            table = guidance_table(fut.early)
            s = ref()
            if table is not None and s is not None:
                if tuner is not None:
                    tuner.on_map(fut.early)
                s.set_guidance(table, False)
        cost = informed.best_cost() if informed is not None else math.inf
        if tuner is not None:
            tuner.update(cost)
        return float(cost)

    return refresh


# Load and check the extension now, at import: the self-check allocates an OMPL state sampler,
# which takes a seed from OMPL's global seed sequence; done lazily it could fall between a
# user's seed_everything() and their planner and shift every random draw of that run.
status()
