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

:func:`use_guidance` installs both on an existing ``SimpleSetup`` in one call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._ompl import ob
from .errors import LwplanError
from .guidance import GuidanceMap

BATCH = 4096


@dataclass
class SamplerStats:
    """What the samplers installed by one :func:`use_guidance` call drew, over all planners
    and runs that used them (counters only grow; call :meth:`reset` between runs).

    Attributes:
        samples: states returned by ``sampleUniform`` (guided + uniform) and by the valid-state
            sampler's ``sample``.
        guided_samples: of those, the ones drawn from the guidance map.
        near_samples: ``sampleUniformNear`` and ``sampleGaussian`` calls (not in ``samples``).
        allocations: samplers allocated so far (OMPL allocates one per planner setup).
        record: keep every served (x, y) in :meth:`points` (for pictures).
    """

    samples: int = 0
    guided_samples: int = 0
    near_samples: int = 0
    allocations: int = 0
    record: bool = False
    _batches: list = field(default_factory=list, repr=False)

    def reset(self) -> None:
        """Zero the counters and drop recorded points (allocations are kept)."""
        self.samples = self.guided_samples = self.near_samples = 0
        self._batches.clear()

    @property
    def guided_share(self) -> float:
        """guided_samples / samples (NaN before the first sample)."""
        return self.guided_samples / self.samples if self.samples else math.nan

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """Recorded samples (needs ``record=True``).

        Returns:
            ((N, 2) world (x, y) metres, (N,) bool guided flag).
        """
        if not self._batches:
            return np.zeros((0, 2)), np.zeros(0, dtype=bool)
        xy = np.concatenate([b[0][: b[2][0]] for b in self._batches])
        guided = np.concatenate([b[1][: b[2][0]] for b in self._batches])
        return xy, guided


def check_bias_factor(bias_factor: float) -> float:
    """Validate a bias factor: a number in [0, 1] (not NaN)."""
    try:
        b = float(bias_factor)
    except (TypeError, ValueError):
        raise LwplanError(f"bias factor must be a number in [0, 1], got {bias_factor!r}") from None
    if not (0.0 <= b <= 1.0):  # also false for NaN
        raise LwplanError(f"bias factor must be in [0, 1], got {bias_factor}")
    return b


class _HybridStream:
    """Pre-drawn batches of hybrid samples: positions, guided flags, yaws, extra dims."""

    def __init__(
        self,
        guidance: GuidanceMap,
        bias_factor: float,
        bounds: tuple[np.ndarray, np.ndarray],
        rng: np.random.Generator,
        stats: SamplerStats,
    ) -> None:
        self.guidance = guidance
        self.bias = bias_factor
        self.low, self.high = bounds
        self.rng = rng
        self.stats = stats
        self.i = BATCH
        self.x: list[float] = []
        self.y: list[float] = []
        self.g: list[bool] = []
        self.yaw: list[float] = []
        self.extra: np.ndarray | None = None

    def refill(self, valid_only: np.ndarray | None = None) -> None:
        rng = self.rng
        n = BATCH
        guided = rng.random(n) < self.bias
        xy = np.empty((n, 2))
        ng = int(guided.sum())
        if ng:
            xy[guided] = self.guidance.sample(ng, rng)
        nu = n - ng
        if nu:
            xy[~guided] = rng.uniform(self.low[:2], self.high[:2], size=(nu, 2))
        yaw = rng.uniform(-math.pi, math.pi, n)
        extra = None
        if self.low.size > 2:
            extra = rng.uniform(self.low[2:], self.high[2:], size=(n, self.low.size - 2))
        if valid_only is not None:
            keep = valid_only(xy)
            xy, guided, yaw = xy[keep], guided[keep], yaw[keep]
            if extra is not None:
                extra = extra[keep]
        self.x = xy[:, 0].tolist()
        self.y = xy[:, 1].tolist()
        self.g = guided.tolist()
        self.yaw = yaw.tolist()
        self.extra = extra
        self.i = 0
        if self.stats.record:
            # [xy, guided, [served count]]: the count is updated as states are served
            self._served = [0]
            self.stats._batches.append((xy, guided, self._served))

    def next_index(self) -> int:
        while self.i >= len(self.x):
            self.refill(self._valid_only)
        i = self.i
        self.i = i + 1
        st = self.stats
        st.samples += 1
        if self.g[i]:
            st.guided_samples += 1
        if st.record:
            self._served[0] = i + 1
        return i

    _valid_only = None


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


def _state_writer(space: ob.StateSpace):
    """A function (state, stream, i) that writes sample i of the stream into the state."""
    if isinstance(space, ob.SE2StateSpace):

        def write_se2(state, st, i):
            state.setX(st.x[i])
            state.setY(st.y[i])
            state.setYaw(st.yaw[i])

        return write_se2
    dim = space.getDimension()
    if dim == 2:

        def write_rv2(state, st, i):
            state[0] = st.x[i]
            state[1] = st.y[i]

        return write_rv2

    def write_rvn(state, st, i):
        state[0] = st.x[i]
        state[1] = st.y[i]
        row = st.extra[i]
        for k in range(dim - 2):
            state[k + 2] = float(row[k])

    return write_rvn


class HybridStateSampler(ob.StateSampler):
    """Guided with probability ``bias_factor``, uniform over the space's bounds otherwise.

    Works on ``RealVectorStateSpace(n >= 2)`` (x, y first; further dimensions uniform),
    ``SE2StateSpace``, ``DubinsStateSpace`` and ``ReedsSheppStateSpace`` (yaw uniform in
    [-pi, pi)). ``sampleUniformNear`` and ``sampleGaussian`` are OMPL's own (the space's
    default sampler), so local sampling behaves exactly as without guidance.

    Args:
        space: the OMPL state space (passed in by the allocator).
        guidance: the guidance map (world coordinates must match the space's x, y).
        bias_factor: probability of drawing from the guidance map, in [0, 1].
        rng: numpy Generator; the only randomness of ``sampleUniform``.
        stats: shared counters.
    """

    def __init__(
        self,
        space: ob.StateSpace,
        guidance: GuidanceMap,
        bias_factor: float,
        rng: np.random.Generator,
        stats: SamplerStats,
    ) -> None:
        super().__init__(space)
        self._stream = _HybridStream(guidance, check_bias_factor(bias_factor), _space_bounds(space), rng, stats)
        self._write = _state_writer(space)
        self._default = space.allocDefaultStateSampler()
        self._stats = stats

    def sampleUniform(self, state) -> None:  # noqa: N802 (OMPL's name)
        st = self._stream
        self._write(state, st, st.next_index())

    def sampleUniformNear(self, state, near, distance) -> None:  # noqa: N802
        self._stats.near_samples += 1
        self._default.sampleUniformNear(state, near, distance)

    def sampleGaussian(self, state, mean, std_dev) -> None:  # noqa: N802
        self._stats.near_samples += 1
        self._default.sampleGaussian(state, mean, std_dev)


class GuidedValidStateSampler(ob.ValidStateSampler):
    """Valid-state sampler for PRM-family planners: hybrid draws whose cell is free.

    ``sample`` always succeeds while the map has a free cell (invalid draws are filtered in
    numpy before they are served). ``sampleNear`` draws uniformly near a state with OMPL's
    sampler and checks validity, up to the configured number of attempts.
    """

    def __init__(
        self,
        si: ob.SpaceInformation,
        guidance: GuidanceMap,
        bias_factor: float,
        rng: np.random.Generator,
        stats: SamplerStats,
    ) -> None:
        super().__init__(si)
        self.setName("guided_valid")
        space = si.getStateSpace()
        self._si = si
        stream = _HybridStream(guidance, check_bias_factor(bias_factor), _space_bounds(space), rng, stats)
        grid = guidance.grid
        free = grid.free

        def valid_only(xy: np.ndarray) -> np.ndarray:
            rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
            inside = (rows >= 0) & (rows < grid.height) & (cols >= 0) & (cols < grid.width)
            ok = np.zeros(len(xy), dtype=bool)
            ok[inside] = free[rows[inside], cols[inside]]
            return ok

        if not free.any():
            raise LwplanError("the map has no free cell to sample")
        stream._valid_only = valid_only
        self._stream = stream
        self._write = _state_writer(space)
        self._default = space.allocDefaultStateSampler()
        self._stats = stats

    def sample(self, state) -> bool:
        st = self._stream
        self._write(state, st, st.next_index())
        return bool(self._si.isValid(state))

    def sampleNear(self, state, near, distance) -> bool:  # noqa: N802
        self._stats.near_samples += 1
        for _ in range(max(1, self.getNrAttempts())):
            self._default.sampleUniformNear(state, near, distance)
            if self._si.isValid(state):
                return True
        return False


def use_guidance(
    simple_setup,
    guidance: GuidanceMap,
    bias_factor: float = 0.9,
    seed: int = 0,
    valid_sampler: bool = True,
    record: bool = False,
) -> SamplerStats:
    """Make every planner of an existing ``SimpleSetup`` sample from ``guidance``.

    Installs a :class:`HybridStateSampler` allocator on the state space (used by RRT, RRT*,
    RRTConnect, KPIECE, ... and, through OMPL's uniform valid-state sampler, by PRM) and, with
    ``valid_sampler``, a :class:`GuidedValidStateSampler` allocator on the SpaceInformation
    (used by PRM, PRM*, SPARS, EST, ...). Nothing else in the setup changes.

    Reproducibility: allocation k (OMPL allocates a new sampler each time a planner is set up
    or cleared) gets numpy seed ``(seed, k)``. Seed OMPL's own RNG (goal bias, nearest-neighbour
    ties) with :func:`lwplan_ompl.seed_everything` before creating the planner.

    Informed RRT* uses its own direct informed sampler and ignores this; build it with
    :func:`lwplan_ompl.make_planner` (``guided=True``) to route it through the guided sampler.

    Args:
        simple_setup: an ``og.SimpleSetup`` (or anything with ``getSpaceInformation()``).
        guidance: the guidance map, on the same world coordinates as the space's (x, y).
        bias_factor: probability of drawing from the guidance map, in [0, 1] (default 0.9).
        seed: seed of the samplers' numpy generators.
        valid_sampler: also install the valid-state sampler for PRM-family planners.
        record: keep every served sample for pictures (``stats.points()``).

    Returns:
        The live counters of all samplers this call installs.

    Raises:
        LwplanError: bias factor outside [0, 1] or NaN.
    """
    bias = check_bias_factor(bias_factor)
    si = simple_setup.getSpaceInformation() if hasattr(simple_setup, "getSpaceInformation") else simple_setup
    space = si.getStateSpace()
    _space_bounds(space)  # fail now on an unsupported space, not inside OMPL
    stats = SamplerStats(record=record)

    def next_rng() -> np.random.Generator:
        k = stats.allocations
        stats.allocations += 1
        return np.random.default_rng([int(seed), k])

    def alloc_state(sp):
        return HybridStateSampler(sp, guidance, bias, next_rng(), stats)

    space.setStateSamplerAllocator(ob.StateSamplerAllocator(alloc_state))
    if valid_sampler:

        def alloc_valid(si_):
            return GuidedValidStateSampler(si_, guidance, bias, next_rng(), stats)

        si.setValidStateSamplerAllocator(ob.ValidStateSamplerAllocator(alloc_valid))
    return stats
