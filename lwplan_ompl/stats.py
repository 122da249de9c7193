"""What the guided samplers drew: :class:`SamplerStats` (counters and recorded points).

Kept apart from :mod:`lwplan_ompl.sampler` so that the samplers' module holds the samplers;
the counters read the samplers' live indices (``_i``, ``_guided_cum``) when asked, so a draw
only moves an index.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .guidance import GuidanceMap

__all__ = ["SamplerStats"]


@dataclass
class _BatchRecord:
    """One recorded batch of served samples (``SamplerStats(record=True)``).

    Attributes:
        xy: (N, 2) world (x, y) of the batch.
        guided: (N,) bool, drawn from the guidance map.
        served: how many were served: a callable while the sampler is live, then an int.
        skip: the first index served after the last :meth:`SamplerStats.reset`.
    """

    xy: np.ndarray
    guided: np.ndarray
    served: Callable[[], int] | int
    skip: int = 0

    def served_now(self) -> int:
        """How many of the batch were served so far."""
        return self.served() if callable(self.served) else self.served


class SamplerStats:
    """What the samplers installed by one :func:`use_guidance` call drew, over all planners
    and runs that used them.

    Counters are computed when read (the samplers only move an index per draw, which keeps
    the per-sample cost of the Python sampler close to OMPL's C++ one).

    Attributes:
        samples: states returned by ``sampleUniform`` (guided + uniform) and by the valid-state
            sampler's ``sample`` since the last :meth:`reset`.
        guided_samples: of those, the ones drawn from the guidance map.
        near_samples: ``sampleUniformNear`` and ``sampleGaussian`` calls (not in ``samples``).
        allocations: samplers allocated so far (OMPL allocates one per planner setup).
        record: keep every served (x, y) for :meth:`points` (pictures).
        guidance: the guidance map the samplers use (after the repair; for a
            :class:`~lwplan_ompl.future.GuidanceFuture`, None until it has arrived).
        guidance_ready_at: ``time.perf_counter()`` when a sampler first switched to a map that
            arrived from a future (None before, and for maps given ready).
        wired: what :func:`~lwplan_ompl.use_guidance` set up for the planner besides the
            samplers, in short names: "rejection sampling" (Informed RRT* switched to OMPL's
            rejection sampler), "guided objective" (the BIT* family's objective), "informed
            set" (uniform draws inside the planner's informed ellipse), "rewiring radius"
            (sized for the guided samples); empty for RRT, PRM and unwired planners.
    """

    def __init__(self, record: bool = False) -> None:
        self.record = record
        self._near = 0  # near draws of the Python samplers (the compiled ones count their own)
        self.allocations = 0
        self.guidance: GuidanceMap | None = None
        self.guidance_ready_at: float | None = None
        self.wired: tuple[str, ...] = ()
        self._done = 0  # served by samplers that are gone or batches that are used up
        self._done_guided = 0
        self._live: weakref.WeakSet = weakref.WeakSet()
        self._at_reset = (0, 0)
        self._batches: list[_BatchRecord] = []
        #: the counters of the compiled samplers (``lwplan_ompl.native``), shared by all of them
        self._native = None
        self._native_near_at_reset = 0

    def _totals(self) -> tuple[int, int]:
        n, g = self._done, self._done_guided
        for smp in list(self._live):
            i = smp._i
            n += i
            if i:
                g += smp._guided_cum[i - 1]
        if self._native is not None:
            n += self._native.drawn
            g += self._native.guided
        return n, g

    @property
    def near_samples(self) -> int:
        native = self._native.near if self._native is not None else 0
        return self._near + native - self._native_near_at_reset

    @near_samples.setter
    def near_samples(self, value: int) -> None:
        self._near += int(value) - self.near_samples

    @property
    def samples(self) -> int:
        return self._totals()[0] - self._at_reset[0]

    @property
    def guided_samples(self) -> int:
        return self._totals()[1] - self._at_reset[1]

    @property
    def guided_share(self) -> float:
        """guided_samples / samples (NaN before the first sample)."""
        n, g = self._totals()
        n -= self._at_reset[0]
        return (g - self._at_reset[1]) / n if n else math.nan

    def reset(self) -> None:
        """Start counting from zero again and drop recorded points (allocations are kept)."""
        self._at_reset = self._totals()
        self._near = 0
        self._native_near_at_reset = self._native.near if self._native is not None else 0
        for b in self._batches:
            b.skip = b.served_now()
        self._batches = [b for b in self._batches if callable(b.served)]

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """Recorded samples since the last reset (needs ``record=True``).

        Returns:
            ((N, 2) world (x, y) metres, (N,) bool guided flag).
        """
        xs, gs = [], []
        for b in self._batches:
            n = b.served_now()
            xs.append(b.xy[b.skip : n])
            gs.append(b.guided[b.skip : n])
        if not xs:
            return np.zeros((0, 2)), np.zeros(0, dtype=bool)
        return np.concatenate(xs), np.concatenate(gs)

    def __repr__(self) -> str:
        n, g = self._totals()
        return (
            f"SamplerStats(samples={n - self._at_reset[0]}, guided_samples={g - self._at_reset[1]}, "
            f"near_samples={self.near_samples}, allocations={self.allocations})"
        )
