"""The hybrid guided sampler (the paper's Algorithm 1) as OMPL samplers.

:class:`HybridStateSampler` is an ``ob.StateSampler``: each ``sampleUniform`` call returns, with
probability ``bias_factor``, a state drawn from the guidance map, and otherwise a state drawn
uniformly over the space's bounds. Uniform draws keep every planner probabilistically complete
for any ``bias_factor < 1``.

.. note::
   ``bias_factor`` here is the probability of using the guidance map. The paper's Algorithm 1
   listing reads the other way round (``Rand() < BiasFactor`` takes the *uniform* branch) while
   its text and experiments (BiasFactor = 0.9) mean the guided share; we follow the text.

Random numbers are drawn in numpy batches of :data:`BATCH` and served one by one: a per-sample
numpy call would cost several times more than the planner's own work per iteration.

:class:`GuidedValidStateSampler` is the ``ob.ValidStateSampler`` variant for PRM-family planners:
it draws from the same hybrid distribution and returns only states whose cell is free (the
check is made in numpy on the whole batch).

:func:`use_guidance` installs both on an existing ``SimpleSetup`` in one call and wires the
setup's planner for them (:func:`wire_planner`).
"""

from __future__ import annotations

import math
import time
import warnings
import weakref

import numpy as np

from . import native as _native
from ._ompl import ob
from .errors import LwplanError
from .future import GuidanceFuture
from .guidance import GuidanceMap
from .informed import INFORMED_BATCH, InformedSet, RewireTuner, planner_best_cost
from .repair import RepairConfig
from .stats import SamplerStats, _BatchRecord
from .wiring import _check_same_grid, _check_task, setup_task, wire_planner

__all__ = [
    "GuidedValidStateSampler",
    "HybridStateSampler",
    "check_bias_factor",
    "future_arrived",
    "setup_task",
    "use_guidance",
    "wire_planner",
]

BATCH = 4096
#: Batch length while the guidance map is still being made: short, so that the samplers switch
#: to the map within a few dozen samples of its arrival.
PENDING_BATCH = 64


def check_bias_factor(bias_factor: float) -> float:
    """Validate a bias factor: a number in [0, 1] (not NaN)."""
    try:
        b = float(bias_factor)
    except (TypeError, ValueError):
        raise LwplanError(f"bias factor must be a number in [0, 1], got {bias_factor!r}") from None
    if not (0.0 <= b <= 1.0):  # also false for NaN
        raise LwplanError(f"bias factor must be in [0, 1], got {bias_factor}")
    return b


def _space_bounds(space: ob.StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the space's RealVector bounds: x, y first, then any extra dimensions."""
    if isinstance(space, (ob.SE2StateSpace, ob.RealVectorStateSpace)):
        b = space.getBounds()
    else:
        raise TypeError(
            f"unsupported state space {type(space).__name__}: use RealVectorStateSpace, "
            "SE2StateSpace, DubinsStateSpace or ReedsSheppStateSpace"
        )
    n = len(b.low)
    low = np.array([b.low[i] for i in range(n)], dtype=float)
    high = np.array([b.high[i] for i in range(n)], dtype=float)
    return low, high


def future_arrived(fut: GuidanceFuture, stats: SamplerStats, tuner: RewireTuner | None):
    """The map of a finished future, with the samplers' bookkeeping (the tuner sized for it,
    ``stats.guidance`` and ``stats.guidance_ready_at`` set by the first sampler to switch). A
    future that failed leaves the samplers uniform, with one warning, and gives None."""
    if fut.error is not None:
        warnings.warn(
            f"guidance could not be made ({fut.error}); sampling stays uniform",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    gm = fut.result()
    if tuner is not None:
        tuner.on_map(gm)
    if stats.guidance_ready_at is None:
        stats.guidance_ready_at = time.perf_counter()
        stats.guidance = gm
    return gm


class _BatchedHybrid:
    """Mixin: pre-drawn batches of hybrid samples served by index.

    After :meth:`_refill`, ``_x``, ``_y``, ``_yaw`` are Python lists (fast to index),
    ``_guided_cum[i]`` is the number of guided draws among the first i + 1, ``_extra`` holds the
    extra RealVector dimensions, ``_i`` is the next index and ``_n`` the batch length.
    """

    def _init_batches(
        self, space, guidance, bias_factor, rng, stats, valid_only=None, informed=None, tuner=None
    ) -> None:
        self._informed: InformedSet | None = informed
        self._tuner: RewireTuner | None = tuner
        if tuner is not None and not isinstance(guidance, GuidanceFuture):
            tuner.on_map(guidance)
        pending = isinstance(guidance, GuidanceFuture)
        self._pending: GuidanceFuture | None = guidance if pending else None
        self._guidance: GuidanceMap | None = None if pending else guidance
        self._bias = check_bias_factor(bias_factor)
        self._low, self._high = _space_bounds(space)
        self._rng = rng
        self._stats = stats
        self._valid_only = valid_only
        self._se2 = isinstance(space, ob.SE2StateSpace)
        self._dim = 2 if self._se2 else space.getDimension()
        self._i = 0
        self._n = 0
        self._x: list[float] = []
        self._y: list[float] = []
        self._yaw: list[float] = []
        self._guided_cum = np.zeros(0, dtype=np.int64)
        self._extra: np.ndarray | None = None
        self._batch_rec: _BatchRecord | None = None
        stats._live.add(self)

    def _refill(self) -> None:
        st = self._stats
        if self._n:  # retire the used-up batch
            st._done += self._n
            st._done_guided += int(self._guided_cum[-1])
            if self._batch_rec is not None:
                self._batch_rec.served = self._n
        gm = self._guidance if self._pending is None else self._arrived()
        cost = math.inf if self._informed is None else self._informed.best_cost()
        if self._tuner is not None:
            self._tuner.update(cost)
        while True:
            rng = self._rng
            n = BATCH if self._pending is None else PENDING_BATCH
            if self._informed is not None:  # also before the first solution: it is read
                n = min(n, INFORMED_BATCH)  # only here, so a long batch would delay it
            guided = rng.random(n) < self._bias
            if gm is None or gm.is_uniform:
                guided[:] = False  # no map yet, or one without mass: these draws are uniform
                if gm is not None:
                    gm.warn_if_uniform()
            xy = np.empty((n, 2))
            ng = int(guided.sum())
            if ng:
                xy[guided] = gm.sample(ng, rng)
            if n - ng:
                xy[~guided] = self._uniform_xy(n - ng, cost, rng)
            if math.isfinite(cost) and ng:
                keep = ~guided | self._informed.inside(xy, cost)
                xy, guided = xy[keep], guided[keep]
                n = len(xy)
            yaw = rng.uniform(-math.pi, math.pi, n)
            extra = None
            if self._dim > 2:
                extra = rng.uniform(self._low[2:], self._high[2:], size=(n, self._dim - 2))
            if self._valid_only is not None:
                keep = self._valid_only(xy)
                xy, guided, yaw = xy[keep], guided[keep], yaw[keep]
                if extra is not None:
                    extra = extra[keep]
            if len(xy):
                break
        self._x = xy[:, 0].tolist()
        self._y = xy[:, 1].tolist()
        self._yaw = yaw.tolist()
        self._guided_cum = np.cumsum(guided)
        self._extra = extra
        self._n = len(xy)
        self._i = 0
        if st.record:
            ref = weakref.ref(self)

            def served(ref=ref):
                smp = ref()
                return smp._i if smp is not None else rec.skip

            rec = _BatchRecord(xy, guided, served)
            self._batch_rec = rec
            st._batches.append(rec)

    def _uniform_xy(self, n: int, cost: float, rng: np.random.Generator) -> np.ndarray:
        """``n`` points uniform over the space's bounds, or over the part of the informed
        ellipse inside them once a solution of length ``cost`` exists."""
        low, high = self._low[:2], self._high[:2]
        if not math.isfinite(cost):
            return rng.uniform(low, high, size=(n, 2))
        out = np.empty((0, 2))
        for _ in range(8):  # the ellipse may stick out of the map: reject what lies outside
            xy = self._informed.sample(max(n, 64), cost, rng)
            ok = np.all((xy >= low) & (xy < high), axis=1)
            out = np.concatenate([out, xy[ok]])
            if len(out) >= n:
                return out[:n]
        rest = n - len(out)  # an ellipse mostly off the map: complete from the bounds
        return np.concatenate([out, rng.uniform(low, high, size=(rest, 2))])

    def _arrived(self) -> GuidanceMap | None:
        """The future's map once it is ready (then used from the next batch on), else its
        early map once that is ready, else None."""
        fut = self._pending
        if not fut.done():
            early = fut.early
            if early is not None and self._guidance is not early:
                self._guidance = early
                if self._tuner is not None:
                    self._tuner.on_map(early)
            return self._guidance
        self._pending = None
        gm = future_arrived(fut, self._stats, self._tuner)
        self._guidance = gm  # None (a failed future): uniform, also after an early map
        return gm

    def _write(self, state, i: int) -> None:
        if self._se2:
            state.setX(self._x[i])
            state.setY(self._y[i])
            state.setYaw(self._yaw[i])
            return
        state[0] = self._x[i]
        state[1] = self._y[i]
        if self._dim > 2:
            row = self._extra[i]
            for k in range(self._dim - 2):
                state[k + 2] = float(row[k])

    def _retire(self) -> None:
        st = getattr(self, "_stats", None)
        if st is None:
            return
        i = self._i
        st._done += i
        if i:
            st._done_guided += int(self._guided_cum[i - 1])
        st._live.discard(self)
        if self._batch_rec is not None:
            self._batch_rec.served = i
        self._stats = None

    def __del__(self) -> None:
        self._retire()


class HybridStateSampler(_BatchedHybrid, ob.StateSampler):
    """Guided with probability ``bias_factor``, uniform over the space's bounds otherwise.

    Works on ``RealVectorStateSpace(n >= 2)`` (x, y first; further dimensions uniform),
    ``SE2StateSpace``, ``DubinsStateSpace`` and ``ReedsSheppStateSpace`` (yaw uniform in
    [-pi, pi)). ``sampleUniformNear`` and ``sampleGaussian`` are OMPL's own (the space's
    default sampler), so local sampling behaves exactly as without guidance.

    Args:
        space: the OMPL state space (passed in by the allocator).
        guidance: the guidance map (world coordinates must match the space's x, y), or a
            :class:`~lwplan_ompl.future.GuidanceFuture` (uniform draws until it is ready).
        bias_factor: probability of drawing from the guidance map, in [0, 1].
        rng: numpy Generator; the only randomness of ``sampleUniform``.
        stats: shared counters.
        informed: for informed planners on ``RealVectorStateSpace(2)``, the informed set:
            uniform draws inside it, guided draws outside it dropped (see :class:`~lwplan_ompl.informed.InformedSet`).
    """

    def __init__(
        self,
        space: ob.StateSpace,
        guidance: GuidanceMap | GuidanceFuture,
        bias_factor: float,
        rng: np.random.Generator,
        stats: SamplerStats,
        informed: InformedSet | None = None,
        tuner: RewireTuner | None = None,
    ) -> None:
        ob.StateSampler.__init__(self, space)
        self._init_batches(space, guidance, bias_factor, rng, stats, informed=informed, tuner=tuner)
        self._default = space.allocDefaultStateSampler()

    @staticmethod
    def allocate(
        space: ob.StateSpace,
        guidance: GuidanceMap | GuidanceFuture,
        bias_factor: float,
        rng: np.random.Generator,
        stats: SamplerStats,
        informed: InformedSet | None = None,
        tuner: RewireTuner | None = None,
    ) -> HybridStateSampler:
        """A sampler for ``space``: on ``RealVectorStateSpace(2)`` the subclass whose
        ``sampleUniform`` writes x and y without a branch (the hot path); ``informed`` is used
        on that space only."""
        plain = isinstance(space, ob.RealVectorStateSpace) and space.getDimension() == 2
        if plain:
            return _HybridStateSampler2D(space, guidance, bias_factor, rng, stats, informed, tuner)
        return HybridStateSampler(space, guidance, bias_factor, rng, stats, tuner=tuner)

    def sampleUniform(self, state) -> None:  # noqa: N802 (OMPL's name)
        i = self._i
        if i >= self._n:
            self._refill()
            i = 0
        self._i = i + 1
        self._write(state, i)

    def sampleUniformNear(self, state, near, distance) -> None:  # noqa: N802
        self._stats.near_samples += 1
        self._default.sampleUniformNear(state, near, distance)

    def sampleGaussian(self, state, mean, std_dev) -> None:  # noqa: N802
        self._stats.near_samples += 1
        self._default.sampleGaussian(state, mean, std_dev)


class _HybridStateSampler2D(HybridStateSampler):
    """:class:`HybridStateSampler` on ``RealVectorStateSpace(2)``: x and y only.

    (A subclass rather than an instance attribute ``self.sampleUniform = ...``: a bound method
    stored on the instance is a reference cycle that, with OMPL holding the sampler from C++,
    kept every sampler and its batches alive after its planner was gone.)
    """

    def sampleUniform(self, state) -> None:  # noqa: N802 (OMPL's name)
        i = self._i
        if i >= self._n:
            self._refill()
            i = 0
        self._i = i + 1
        state[0] = self._x[i]
        state[1] = self._y[i]


class GuidedValidStateSampler(_BatchedHybrid, ob.ValidStateSampler):
    """Valid-state sampler for PRM-family planners: hybrid draws whose cell is free.

    ``sample`` always succeeds while the map has a free cell (invalid draws are filtered in
    numpy before they are served). ``sampleNear`` draws uniformly near a state with OMPL's
    sampler and checks validity, up to the configured number of attempts.
    """

    def __init__(
        self,
        si: ob.SpaceInformation,
        guidance: GuidanceMap | GuidanceFuture,
        bias_factor: float,
        rng: np.random.Generator,
        stats: SamplerStats,
    ) -> None:
        ob.ValidStateSampler.__init__(self, si)
        self.setName("guided_valid")
        space = si.getStateSpace()
        self._si = si
        grid = guidance.grid
        free = grid.free
        if not free.any():
            raise LwplanError("the map has no free cell to sample")

        def valid_only(xy: np.ndarray) -> np.ndarray:
            rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
            inside = (rows >= 0) & (rows < grid.height) & (cols >= 0) & (cols < grid.width)
            ok = np.zeros(len(xy), dtype=bool)
            ok[inside] = free[rows[inside], cols[inside]]
            return ok

        self._init_batches(space, guidance, bias_factor, rng, stats, valid_only)
        self._default = space.allocDefaultStateSampler()

    def sample(self, state) -> bool:
        i = self._i
        if i >= self._n:
            self._refill()
            i = 0
        self._i = i + 1
        self._write(state, i)
        return bool(self._si.isValid(state))

    def sampleNear(self, state, near, distance) -> bool:  # noqa: N802
        self._stats.near_samples += 1
        for _ in range(max(1, self.getNrAttempts())):
            self._default.sampleUniformNear(state, near, distance)
            if self._si.isValid(state):
                return True
        return False


#: How the planners :func:`wire_planner` knows are told apart: by exact OMPL class, so that a
#: subclass with other sampling (SORRT*, PRM*) is not wired as its base class.
def use_guidance(
    simple_setup,
    guidance: GuidanceMap | GuidanceFuture,
    bias_factor: float = 0.9,
    seed: int = 0,
    valid_sampler: bool = True,
    record: bool = False,
    repair: bool | RepairConfig = True,
    informed=None,
    planner=None,
    density_radius: bool = True,
    native: bool | None = None,
) -> SamplerStats:
    """Guide the planner of an existing ``SimpleSetup`` with ``guidance``: one call, after
    ``ss.setPlanner(...)`` and before ``ss.solve``.

    Installs a :class:`HybridStateSampler` allocator on the state space (used by RRT, RRT*,
    RRTConnect, KPIECE, ... and, through OMPL's uniform valid-state sampler, by PRM) and, with
    ``valid_sampler``, a :class:`GuidedValidStateSampler` allocator on the SpaceInformation
    (used by PRM, PRM*, SPARS, EST, ...).

    The planner: given neither ``planner`` nor ``informed``, the setup's planner
    (``ss.getPlanner()``) is wired by its class (:func:`wire_planner`): Informed RRT* switched
    to rejection sampling through the guided sampler, the BIT* family given
    :func:`~lwplan_ompl.planners.guided_objective` (both reach a custom sampler only that way),
    the informed set (Informed RRT*, the BIT* family) and the rewiring radius (RRT*, Informed
    RRT*, BIT*, ABIT*, AIT*) sized for the guided samples; RRT and PRM need nothing; any
    other planner gets one ``RuntimeWarning`` (guided through the samplers only), guided AIT*
    one warning about its time limit. With no planner set yet nothing planner-specific is
    wired: call this after ``ss.setPlanner``. Given ``planner`` or ``informed``, those are used
    as given and the setup's planner is not inspected; at bias 0 (no guided draws: uniform
    sampling, counted) it is left alone too, since OMPL's own informed samplers are the better
    unguided choice. What was wired is in ``stats.wired``.

    Connected guidance: with ``repair`` (default), a map whose sampled region does not join
    the setup's start and goal gets a route band first
    (:meth:`GuidanceMap.connected <lwplan_ompl.guidance.GuidanceMap.connected>`; its time is
    added to ``stats.guidance.info.inference_time_s``). A
    :class:`~lwplan_ompl.future.GuidanceFuture` is used as it arrives (repair it in the
    function that makes it: :meth:`GuidanceMap.from_model_async` does).

    Reproducibility: allocation k (OMPL allocates a new sampler each time a planner is set up
    or cleared) gets numpy seed ``(seed, k)``. Seed OMPL's own RNG (goal bias, nearest-neighbour
    ties) with :func:`lwplan_ompl.seed_everything` before creating the planner. With a future,
    when the map arrives depends on timing, so runs are not reproducible sample for sample.

    Args:
        simple_setup: an ``og.SimpleSetup`` with its start and goal set (or an
            ``ob.SpaceInformation``: samplers only, no repair, no planner wiring).
        guidance: the guidance map, on the same world coordinates as the space's (x, y), or a
            future of one (overlapped inference).
        bias_factor: probability of drawing from the guidance map, in [0, 1] (default 0.9).
        seed: seed of the samplers' numpy generators.
        valid_sampler: also install the valid-state sampler for PRM-family planners.
        record: keep every served sample for pictures (``stats.points()``).
        repair: make a ready map join start and goal (True, or a
            :class:`~lwplan_ompl.repair.RepairConfig`); False uses it as it is.
        informed: the planner (an ``og.Planner``) when it samples the informed set of a
            path-length objective (Informed RRT*, BIT*, ABIT*, AIT*, EIT* through OMPL's
            rejection sampler), or a function returning the best cost so far (metres): once a
            solution exists, the uniform share is drawn inside the ellipse it defines and
            guided draws outside it are dropped (:class:`~lwplan_ompl.informed.InformedSet`;
            ``RealVectorStateSpace(2)`` only, ignored elsewhere). None with ``planner`` given:
            a planner that samples the whole space (RRT*, RRT, PRM).
        planner: the setup's planner: if it has a rewire factor (RRT*, Informed RRT*, BIT*,
            ABIT*, AIT*), its rewiring radius is sized for the samples it really gets
            (:class:`~lwplan_ompl.informed.RewireTuner`): shrunk with the informed set as
            OMPL's own informed sampler would have it when ``informed`` is given, and for the
            guided samples' density with ``density_radius``. Other planners, k-nearest
            rewiring (OMPL's default for ``og.RRTstar``) and bias 0 are left alone.
        density_radius: with a planner, also shrink the r-disc radius for the density of
            the guided samples (faster iterations in a dense band; on by default: repeated
            suite runs measured it faster on most tasks of both suites with no lost run;
            ``False`` keeps OMPL's radius, see ``RewireTuner``).
        native: the state sampler in C++ (:func:`lwplan_ompl.native.guided_sampler`: the same
            distribution, no Python call per sample). None (default): when the compiled part
            is available and ``LWPLAN_NATIVE`` is not 0; False: the Python
            :class:`HybridStateSampler` (always so with ``record``, which keeps every sample
            in Python). The valid-state sampler of the PRM family stays in Python.

    Returns:
        The live counters of all samplers this call installs (``stats.guidance`` is the map
        they use, ``stats.wired`` what was wired besides the samplers).

    Raises:
        LwplanError: bias factor outside [0, 1] or NaN; a state space other than
            RealVector (x, y first), SE2, Dubins or Reeds-Shepp; a setup without a start
            state or a goal; with ``repair``, start and goal not connected in free space.
    """
    bias = check_bias_factor(bias_factor)
    si = (
        simple_setup.getSpaceInformation()
        if hasattr(simple_setup, "getSpaceInformation")
        else simple_setup
    )
    space = si.getStateSpace()
    try:
        _space_bounds(space)  # fail now on an unsupported space, not inside OMPL
    except TypeError as exc:
        raise LwplanError(f"use_guidance: {exc}") from None
    _check_task(simple_setup)
    _check_same_grid(si, guidance)
    if isinstance(guidance, GuidanceMap) and repair is not False:
        task = setup_task(simple_setup)
        if task is not None:
            cfg = repair if isinstance(repair, RepairConfig) else None
            guidance = guidance.connected(task[0], task[1], cfg)
    changed: tuple[str, ...] = ()
    if informed is None and planner is None and bias > 0.0 and hasattr(simple_setup, "getPlanner"):
        informed, planner, changed = wire_planner(simple_setup)  # after the last error
    stats = SamplerStats(record=record)
    if isinstance(guidance, GuidanceMap):
        stats.guidance = guidance
    tuner = None
    # the informed set's radius whatever the bias (OMPL shrinks it with its own informed sampler,
    # which a guided planner does not use); the density's only where guided draws exist
    wants_tuner = informed is not None or (density_radius and bias > 0.0)
    if planner is not None and wants_tuner and hasattr(planner, "setRewireFactor"):
        task = setup_task(simple_setup)
        if task is not None:
            low, high = _space_bounds(space)
            area = float((high[0] - low[0]) * (high[1] - low[1]))
            tuner = RewireTuner(planner, bias, informed is not None, task, area, density_radius)
    if tuner is None and planner is not None:
        # no tuner this time: a factor an earlier call's tuner set goes back to OMPL's
        base = getattr(planner, "_lwplan_rewire_base", None)
        if base is not None:
            planner.setRewireFactor(float(base))
    inf_set = None
    if informed is not None:
        task = setup_task(simple_setup)
        if task is not None:
            best = (
                informed
                if callable(informed) and not hasattr(informed, "getPlannerProgressProperties")
                else planner_best_cost(informed)
            )
            inf_set = InformedSet(task[0], task[1], best)
    plain = isinstance(space, ob.RealVectorStateSpace) and space.getDimension() == 2
    stats.wired = (
        changed
        + (("informed set",) if inf_set is not None and plain else ())
        + (("rewiring radius",) if tuner is not None else ())
    )

    def next_rng() -> np.random.Generator:
        k = stats.allocations
        stats.allocations += 1
        return np.random.default_rng([int(seed), k])

    compiled = not record and _native.use_native(native)

    def alloc_state(sp):
        if compiled:
            plain = isinstance(sp, ob.RealVectorStateSpace) and sp.getDimension() == 2
            seed64 = int(next_rng().integers(2**63))
            return _native.guided_sampler(
                sp,
                guidance,
                bias,
                seed64,
                stats,
                inf_set if plain else None,
                tuner,
                on_map=lambda fut: future_arrived(fut, stats, tuner),
            )
        return HybridStateSampler.allocate(sp, guidance, bias, next_rng(), stats, inf_set, tuner)

    space.setStateSamplerAllocator(ob.StateSamplerAllocator(alloc_state))
    if valid_sampler:

        def alloc_valid(si_):
            return GuidedValidStateSampler(si_, guidance, bias, next_rng(), stats)

        si.setValidStateSamplerAllocator(ob.ValidStateSamplerAllocator(alloc_valid))
    return stats
