"""Informed sampling and rewiring for guided planners (used by :mod:`lwplan_ompl.sampler`).

* :class:`InformedSet`: the informed ellipse of a path-length problem, for planners that reach
  a custom sampler only through OMPL's rejection sampler (Informed RRT*, the BIT* family).
* :func:`planner_best_cost`: a planner's best cost so far, from its progress properties.
* :class:`RewireTuner`: an RRT*-family planner's rewiring radius sized for the informed set
  and for the density of guided samples (on by default in ``use_guidance``).
* :func:`uses_k_nearest`: whether a planner rewires over its k nearest neighbours (the tuner then
  leaves it alone).

Measurements behind them: ``benchmarks/results/guidance_limits.md``.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .errors import LwplanError
from .guidance import GuidanceMap

#: Batch length for informed sampling, from the first draw on: the sampler reads the best cost
#: once per batch, so a shorter batch lets a new (or better) solution's ellipse reach the draws
#: soon. (With the general 4096-draw batch before the first solution, the first ellipse came
#: 1-2 s after the first solution on the 2048-cell street map, where a batch lasts about 1.3 s.)
INFORMED_BATCH = 1024


@dataclass(frozen=True)
class InformedSet:
    """The informed set of a path-length problem in the plane: the ellipse of points ``x``
    with ``|x - start| + |x - goal| <= c``, ``c`` the best solution's length so far.

    The samplers of informed planners (Informed RRT* and the BIT* family, which reach a custom
    sampler only through OMPL's rejection sampler) draw their *uniform* share directly inside
    it and drop guided draws outside it, so that neither the guidance nor OMPL's rejection loop
    wastes draws (and Python calls) on points that cannot improve the solution.

    Attributes:
        start, goal: world (x, y) of the foci, metres.
        best_cost: returns the current best exact solution's length (inf before the first).
    """

    start: tuple[float, float]
    goal: tuple[float, float]
    best_cost: Callable[[], float]

    def sample(self, n: int, c: float, rng: np.random.Generator) -> np.ndarray:
        """(n, 2) points uniform in the ellipse for length ``c``."""
        s, g = np.asarray(self.start, float), np.asarray(self.goal, float)
        d = float(np.hypot(*(g - s)))
        c = max(c, d * (1.0 + 1e-9))
        a, b = c / 2.0, math.sqrt(max(c * c - d * d, 0.0)) / 2.0
        th = math.atan2(g[1] - s[1], g[0] - s[0])
        r = np.sqrt(rng.random(n))
        phi = rng.random(n) * (2.0 * math.pi)
        u, v = a * r * np.cos(phi), b * r * np.sin(phi)
        ct, st = math.cos(th), math.sin(th)
        mid = (s + g) / 2.0
        return np.column_stack([mid[0] + u * ct - v * st, mid[1] + u * st + v * ct])

    def inside(self, xy: np.ndarray, c: float) -> np.ndarray:
        """Bool mask of the points within the ellipse for length ``c``."""
        s, g = self.start, self.goal
        ds = np.hypot(xy[:, 0] - s[0], xy[:, 1] - s[1])
        dg = np.hypot(xy[:, 0] - g[0], xy[:, 1] - g[1])
        return ds + dg <= c


def uses_k_nearest(planner) -> bool:
    """Whether ``planner`` rewires over its k nearest neighbours rather than an r-disc.

    OMPL's k-nearest RRT* family takes ``k = rewire factor * k_rrt * log(n)`` neighbours,
    whatever the sample density, so scaling the factor for guided samples would only cut the
    neighbour count. Read from ``getKNearest`` (RRT*, Informed RRT*, RRTX, SORRT*) or
    ``getUseKNearest`` (BIT*, ABIT*, AIT*); False for planners that have neither.
    """
    for name in ("getKNearest", "getUseKNearest"):
        fn = getattr(planner, name, None)
        if fn is not None:
            return bool(fn())
    return False


def planner_best_cost(planner) -> Callable[[], float]:
    """A function returning ``planner``'s best solution cost so far (inf before the first),
    read from its "best cost" progress property (RRT*, Informed RRT*, BIT*, ABIT*, AIT*, EIT*
    publish one; RRT* family planners add their solution to the problem definition only at the
    end of ``solve``, so the problem definition cannot tell).

    Raises:
        LwplanError: the planner publishes no best cost.
    """
    props = planner.getPlannerProgressProperties()
    key = next((k for k in props.keys() if k.startswith("best cost ")), None)  # noqa: SIM118 (a Boost.Python map)
    if key is None:
        raise LwplanError(f"planner {planner.getName()} does not report its best cost")
    fn = props[key]

    def best() -> float:
        try:
            v = float(fn())
        except ValueError:
            return math.inf
        return v if v > 0.0 and math.isfinite(v) else math.inf

    return best


class RewireTuner:
    """Keeps an RRT*-family planner's rewiring radius sized for the samples it really gets.

    Informed set (on whenever the planner samples one through our sampler): for informed
    planners that reach our sampler through rejection sampling, OMPL stops shrinking the radius
    with the informed set ("pruned measure", which it allows only with its own informed
    sampler); the tuner puts that back, a factor ``sqrt(min(1, A_ellipse / A_space))`` from the
    best cost: the radius OMPL itself would use with its direct informed sampler.

    Density (``density=True``; :func:`~lwplan_ompl.use_guidance` turns it on by default):
    OMPL sizes RRT*'s r-disc rewiring radius for samples
    spread uniformly over the space. A guided sampler packs a share ``b`` of them into the
    guidance support (area ``A_s`` of the free area ``A_f``), which makes it denser there: each
    new state then has more neighbours to check, and a probe on real maps measured 1.5-9x fewer
    iterations per second (``benchmarks/results/guidance_limits.md``). With ``density`` the
    factor is scaled by ``sqrt(b A_s / A_f + (1 - b))`` once the map is in use (OMPL's 1.1
    becomes about 0.4-0.6 for a band). It was off by default for a while because it had broken
    convergence: with the network's maps of the earlier models it made guided RRT* and Informed
    RRT* reach 1.05 x the optimum faster on most of 12 real-map tasks (median 0.68x and 0.95x of
    the time with OMPL's radius) but never on one street-map task where OMPL's radius got there
    in 0.36 and 0.67 s (``benchmarks/results/rewire_tuner.json``; a radius that small
    straightens long paths through the sparsely sampled part of the free space only slowly).
    With model 0.7 and later sampler changes that task no longer lost
    (``rewire_tuner_model0.7.json``), and in repeated suite runs (8-10 runs per task,
    ``benchmarks/results/density_radius/``) the guided rows with the scaling were faster on most
    tasks of both suites and lost no run, so it is on by default again.

    Only the r-disc neighbourhood is scaled: a planner set to k-nearest rewiring
    (:func:`uses_k_nearest`, OMPL's default for ``og.RRTstar``; :func:`~lwplan_ompl.make_planner`
    builds the r-disc version) takes k neighbours whatever the density or measure, so its
    factor stays OMPL's (checked at every update, so switching it after :func:`use_guidance` is
    honoured).

    The scaled radius shrinks at OMPL's rate and the ``1 - b`` uniform share keeps sampling
    everywhere, so the planner stays probabilistically complete; OMPL's asymptotic-optimality
    bound is stated for uniform samples and is not claimed for a density-scaled radius.

    Args:
        planner: the planner (needs ``getRewireFactor``/``setRewireFactor``: RRT*, Informed
            RRT*, and also BIT*, ABIT*, AIT*; measured only for the RRT* family, see the
            README).
        bias: the sampler's bias factor.
        informed: emulate the pruned measure (the planner samples an informed set).
        foci: world (x, y) of start and goal (for the ellipse).
        space_area: the space's (x, y) area, m^2 (OMPL's measure).
        density: also scale the radius for the guided samples' density (see above).
    """

    def __init__(
        self,
        planner,
        bias: float,
        informed: bool,
        foci,
        space_area: float,
        density: bool = False,
    ) -> None:
        # a weak reference: the planner owns the sampler that owns this tuner, and a strong
        # one would be a cycle through C++ (the setup would never be freed)
        self._planner = weakref.ref(planner)
        # OMPL's (or the user's) factor, kept on the planner so that a tuner made for its
        # next run (the benchmark sets up every run anew) starts from it, not from ours
        base = getattr(planner, "_lwplan_rewire_base", None)
        if base is None:
            base = float(planner.getRewireFactor())
            planner._lwplan_rewire_base = base
        self._base = float(base)
        planner.setRewireFactor(self._base)
        self._bias = bias
        self._informed = informed
        self._foci = foci
        self._space_area = space_area
        self._scale_density = density
        self._density = 1.0
        self._last = self._base

    def on_map(self, gm: GuidanceMap | None) -> None:
        """The map now in use (None or massless, or ``density`` off: no density change)."""
        if gm is None or gm.is_uniform or not self._scale_density:
            self._density = 1.0
            return
        share = float(np.count_nonzero(gm.support)) / max(1, int(np.count_nonzero(gm.grid.free)))
        self._density = math.sqrt(self._bias * share + (1.0 - self._bias))

    def update(self, cost: float) -> None:
        """Set the planner's rewire factor for the current map and best cost (OMPL's own
        factor for a k-nearest planner)."""
        planner = self._planner()
        if planner is None:
            return
        factor = self._base * self._density
        if uses_k_nearest(planner):
            factor = self._base
        elif self._informed and math.isfinite(cost):
            (sx, sy), (gx, gy) = self._foci
            d = math.hypot(gx - sx, gy - sy)
            if cost > d:
                ellipse = math.pi / 4.0 * cost * math.sqrt(cost * cost - d * d)
                factor *= math.sqrt(min(1.0, ellipse / self._space_area))
        if abs(factor - self._last) > 0.01 * self._last:
            planner.setRewireFactor(factor)
            self._last = factor
