"""One planning query end to end: ``plan(grid, start, goal, ...) -> PlanResult``.

This is what ``lwplan plan`` runs; library users with their own ``SimpleSetup`` only need
:func:`lwplan_ompl.use_guidance`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ._ompl import ob, ou
from .errors import LwplanError
from .future import GuidanceFuture
from .grid import OccupancyGrid
from .guidance import GuidanceMap
from .planners import (
    COUNTED_UNGUIDED,
    INFORMED_PLANNERS,
    canonical_planner_name,
    check_range_cells,
    make_planner,
    set_objective,
)
from .problem import SPACES, make_setup, path_xy, validate_task
from .sampler import check_bias_factor, use_guidance
from .seeding import seed_everything


@dataclass
class PlanResult:
    """The outcome of one query.

    Attributes:
        planner: the planner's name, e.g. "Guided-RRTstar".
        solved: an exact solution was found.
        approximate: only an approximate solution (closest state to the goal) was found.
        path: (N, 2) world (x, y) waypoints in metres (empty if nothing was found).
        path_length: metres (NaN if no path).
        samples: states the sampler drew (from the planner's iteration count for unguided
            Informed RRT*, which keeps OMPL's own informed sampler).
        guided_samples: of those, drawn from the guidance map.
        planning_time_s: wall-clock seconds in ``solve``.
        inference_time_s: seconds spent making the guidance map, repair included (0 if none;
            for overlapped inference, the time the map took if it was ready when planning
            ended, NaN if it was not: nothing waits for a map that can no longer be used).
        repaired: a route band was added to the guidance to join start and goal (the
            default repair adds one to every map; ``info.band_added`` of the map used).
        guidance_ready_s: overlapped inference: seconds after the start of ``solve`` when the
            samplers switched to the map (None if it never arrived during the run, and for a
            map that was ready before planning).
        rewire_factor: the planner's rewiring-radius factor at the end of the run (RRT*,
            Informed RRT*, BIT*, ABIT*, AIT*; None for the others): below OMPL's when the
            radius was sized for the guided samples or the informed set.
        bias_factor: probability of a guided draw (0 when unguided).
        seed: the run's seed.
        tree: (E, 2, 2) edges of the planner's graph in world coordinates (for pictures).
        sample_points: (S, 2) served samples and ``sample_guided`` (S,) flags (when recorded).
    """

    planner: str
    solved: bool
    approximate: bool
    path: np.ndarray
    path_length: float
    samples: int
    guided_samples: int
    planning_time_s: float
    inference_time_s: float
    bias_factor: float
    seed: int
    repaired: bool = False
    guidance_ready_s: float | None = None
    rewire_factor: float | None = None
    tree: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)), repr=False)
    sample_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    sample_guided: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool), repr=False)

    def to_json(self) -> dict:
        """A JSON-ready dict (path as a list of [x, y]; tree and samples left out)."""
        d = asdict(self)
        for k in ("tree", "sample_points", "sample_guided"):
            d.pop(k)
        d["path"] = [[float(x), float(y)] for x, y in self.path]
        d["path_length"] = None if math.isnan(self.path_length) else float(self.path_length)
        if math.isnan(self.inference_time_s):
            d["inference_time_s"] = None  # a map still in the making when planning ended
        return d


def planner_graph_edges(planner, si) -> np.ndarray:
    """(E, 2, 2) world-coordinate edges of a planner's graph (tree or roadmap)."""
    pd = ob.PlannerData(si)
    planner.getPlannerData(pd)
    n = pd.numVertices()
    xy = np.empty((n, 2))
    for i in range(n):
        s = pd.getVertex(i).getState()
        try:
            xy[i] = (s.getX(), s.getY())
        except AttributeError:
            xy[i] = (s[0], s[1])
    edges = []
    out = ou.vectorUint()
    for i in range(n):
        pd.getEdges(i, out)
        edges.extend((i, j) for j in out)
    if not edges:
        return np.zeros((0, 2, 2))
    e = np.array(edges)
    return np.stack([xy[e[:, 0]], xy[e[:, 1]]], axis=1)


def plan(
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    planner: str = "RRTstar",
    guidance: GuidanceMap | GuidanceFuture | None = None,
    bias_factor: float = 0.9,
    time_limit: float = 1.0,
    seed: int = 0,
    space: str = "realvector",
    range_cells: float | None = None,
    record: bool = False,
    repair: bool = True,
    density_radius: bool = True,
) -> PlanResult:
    """Plan from ``start`` to ``goal`` (world metres) on ``grid``.

    Args:
        grid: the map.
        start, goal: world (x, y) in metres.
        planner: one of :data:`~lwplan_ompl.planners.PLANNERS` ("RRT", "RRTstar",
            "InformedRRTstar", "PRM", "BITstar", "ABITstar", "AITstar", "EITstar"; any
            spelling :func:`~lwplan_ompl.planners.canonical_planner_name` accepts).
        guidance: a guidance map, a :class:`~lwplan_ompl.future.GuidanceFuture` (planning
            starts at once, uniformly, and switches to the map when it arrives; see
            :meth:`GuidanceMap.from_model_async`), or None to plan unguided (the hybrid sampler then runs with
            bias 0 so samples are still counted; unguided Informed RRT* keeps OMPL's direct
            informed sampler).
        bias_factor: probability of a guided draw, in [0, 1] (ignored without guidance).
        time_limit: seconds (> 0). RRT stops at its first solution; the others use all of it.
        seed: seeds OMPL's RNG and the samplers.
        space: "realvector", "se2", "dubins" or "reedsshepp".
        range_cells: step size of RRT, RRT* and Informed RRT*, cells; None (default): OMPL's
            self-configured range (a fifth of the map's diagonal), the setting OMPL users
            run; :data:`~lwplan_ompl.planners.PAPER_RANGE_CELLS` (2) is the paper's step.
        record: keep the tree and every sample for pictures.
        repair: make the guidance join start and goal first (see
            :meth:`GuidanceMap.connected <lwplan_ompl.guidance.GuidanceMap.connected>`).
        density_radius: guided RRT*-family planners size their rewiring radius for the
            guided samples' density (:func:`~lwplan_ompl.use_guidance`'s default); False keeps
            OMPL's radius.

    Raises:
        LwplanError: bad start/goal, bias, seed, time limit, range or planner name.
    """
    canon = canonical_planner_name(planner)
    bias = check_bias_factor(bias_factor)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise LwplanError(f"seed must be an integer >= 0, got {seed!r}")
    if space not in SPACES:
        raise LwplanError(f"unknown state space {space!r}; choose one of {', '.join(SPACES)}")
    check_range_cells(range_cells)
    if not (isinstance(time_limit, (int, float)) and math.isfinite(time_limit) and time_limit > 0):
        raise LwplanError(f"time limit must be a positive number of seconds, got {time_limit}")
    validate_task(grid, start, goal)
    if guidance is not None and guidance.grid.shape != grid.shape:
        raise LwplanError(
            f"guidance map shape {guidance.grid.height}x{guidance.grid.width} does not match "
            f"the map's {grid.height}x{grid.width} cells"
        )
    seed_everything(seed)
    # check=True: on Dubins and Reeds-Shepp spaces a start or goal within the checker's margin
    # is refused in one line (validate_task above has checked the rest)
    ss = make_setup(grid, start, goal, space=space, check=True)
    si = ss.getSpaceInformation()
    guided = guidance is not None
    set_objective(ss, canon, guided)  # the guided BIT* family samples through our sampler
    p = make_planner(canon, si, guided=guided, range_cells=range_cells, resolution=grid.resolution)
    stats = None
    if guided:
        informed = p if canon in INFORMED_PLANNERS else None
        stats = use_guidance(
            ss,
            guidance,
            bias,
            seed=seed,
            record=record,
            repair=repair,
            informed=informed,
            planner=p,
            density_radius=density_radius,
        )
    elif canon in COUNTED_UNGUIDED:
        # bias 0 never draws from the map: no connectivity repair (seconds on a large map)
        stats = use_guidance(
            ss, GuidanceMap.uniform(grid), 0.0, seed=seed, record=record, repair=False
        )
    ss.setPlanner(p)
    t0 = time.perf_counter()
    status = ss.solve(float(time_limit))
    elapsed = time.perf_counter() - t0
    exact = bool(ss.haveExactSolutionPath())
    have = bool(ss.haveSolutionPath()) and bool(status)
    if have:
        sol = ss.getSolutionPath()
        path, length = path_xy(sol), float(sol.length())
    else:
        path, length = np.zeros((0, 2)), math.nan
    ready = None
    used = None
    if guided:
        used = stats.guidance
        if isinstance(guidance, GuidanceFuture):
            if stats.guidance_ready_at is not None:
                ready = stats.guidance_ready_at - t0
            if used is None and guidance.done() and guidance.error is None:
                used = guidance.result()  # ready, but after the last sample: what it cost
    if stats is not None:
        samples, guided_n = stats.samples, stats.guided_samples
    else:
        samples, guided_n = int(p.numIterations()), 0
    res = PlanResult(
        planner=p.getName(),
        solved=exact,
        approximate=have and not exact,
        path=path,
        path_length=length,
        samples=int(samples),
        guided_samples=int(guided_n),
        planning_time_s=elapsed,
        inference_time_s=(
            used.info.inference_time_s
            if used is not None
            else math.nan
            if isinstance(guidance, GuidanceFuture) and guided
            else 0.0
        ),
        bias_factor=bias if guided else 0.0,
        seed=seed,
        repaired=bool(used is not None and used.info.band_added),
        guidance_ready_s=ready,
        rewire_factor=float(p.getRewireFactor()) if hasattr(p, "getRewireFactor") else None,
    )
    if record:
        res.tree = planner_graph_edges(p, si)
        if stats is not None:
            res.sample_points, res.sample_guided = stats.points()
    return res
