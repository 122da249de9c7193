"""Which training scenarios an epoch visits, and in which order.

:class:`EpochOrder` is the training loader's sampler. By default an epoch is a permutation of
all training scenarios, drawn from ``(seed, epoch)``. With per-scenario weights
(``lwplan-train --family-weight NAME=W``, resolved by :func:`family_item_weights`) it is an
oversampled (or thinned) epoch: a scenario of weight ``w`` appears ``floor(w)`` times, and a
fixed share ``w - floor(w)`` of the scenarios of that weight, drawn anew each epoch, once
more; weight 0 leaves a scenario out. The epoch's length is the same in every epoch, so the
learning-rate schedule and the progress bar know it before the epoch starts.

Why: a model's weak families (on the generator's maps, maze and corridor connectivity) can be
shown more often without making or storing more of them.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np

from nets.training.shards import DEFAULT_FAMILIES, ScenarioDataset, ScenarioUnion

__all__ = ["EpochOrder", "family_item_weights", "item_families"]


def item_families(dataset: ScenarioDataset | ScenarioUnion) -> np.ndarray:
    """``(len(dataset),)`` str family name of every item, in item order.

    Each dataset's ``family`` field indexes its own manifest's ``families`` list (the
    generator's :data:`nets.training.shards.DEFAULT_FAMILIES` when the manifest has none), so
    a union of datasets with different family lists gets the right names.
    """
    if isinstance(dataset, ScenarioUnion):
        names = [item_families(p) for p in dataset.parts]
        return np.concatenate(names)[: len(dataset)] if names else np.zeros(0, str)
    families = np.asarray(dataset.manifest.get("families") or DEFAULT_FAMILIES, dtype=str)
    idx = dataset.field("family").astype(np.int64)
    if idx.size and idx.max() >= len(families):
        raise ValueError(f"dataset {dataset.directory}: family index out of range")
    return families[idx]


def family_item_weights(
    dataset: ScenarioDataset | ScenarioUnion, weights: Sequence[tuple[str, float]]
) -> tuple[np.ndarray, dict[str, int]]:
    """Per-item sampling weights from per-family weights (families not named keep 1).

    Args:
        dataset: the training scenarios.
        weights: ``(family name, weight >= 0)`` pairs.

    Returns:
        ``(item_weights, counts)``: ``(len(dataset),)`` float64 weights, and the number of
        training scenarios of each family present, by name.

    Raises:
        ValueError: a named family has no training scenario, or the weights leave none.
    """
    names = item_families(dataset)
    present, n_of = np.unique(names, return_counts=True)
    counts = {str(f): int(c) for f, c in zip(present, n_of, strict=True)}
    item_weights = np.ones(len(names), dtype=np.float64)
    for family, w in weights:
        if family not in counts:
            have = ", ".join(counts) or "none"
            raise ValueError(
                f"{family}: no training scenario of that family (the training data has: {have})"
            )
        item_weights[names == family] = float(w)
    if not np.any(item_weights > 0):
        raise ValueError("every weight is 0: that leaves no training scenario")
    return item_weights, counts


class EpochOrder:
    """Sampler of training positions for one epoch at a time (set :attr:`epoch` first).

    Args:
        n: number of training scenarios.
        seed: the run's seed; each epoch's order is drawn from ``(seed, epoch)``.
        weights: ``(n,)`` weights >= 0 (None: every scenario once, a plain permutation).
    """

    def __init__(self, n: int, seed: int, weights: np.ndarray | None = None) -> None:
        self.n, self.seed, self.epoch = int(n), int(seed), 0
        self._groups: list[tuple[np.ndarray, int, int]] = []
        if weights is not None:
            w = np.asarray(weights, dtype=np.float64).reshape(-1)
            if len(w) != self.n or not np.all(np.isfinite(w)) or np.any(w < 0):
                raise ValueError(f"weights must be {self.n} finite numbers >= 0")
            if not np.any(w > 0):
                raise ValueError("weights leave no training scenario (all are 0)")
            for value in np.unique(w[w > 0]):
                positions = np.flatnonzero(w == value)
                whole = math.floor(value)
                extra = int(round((value - whole) * len(positions)))
                self._groups.append((positions, whole, extra))
        self._len = (
            sum(len(p) * whole + extra for p, whole, extra in self._groups)
            if self._groups
            else self.n
        )
        if self._groups and self._len == 0:  # e.g. every weight far below 1 / family size
            raise ValueError("the weights leave no training scenario in an epoch")

    def positions(self) -> np.ndarray:
        """The current epoch's training positions, in visiting order."""
        rng = np.random.default_rng([self.seed, self.epoch])
        if not self._groups:
            return rng.permutation(self.n)
        drawn = []
        for positions, whole, extra in self._groups:
            drawn.extend([positions] * whole)
            if extra:
                drawn.append(rng.choice(positions, size=extra, replace=False))
        return rng.permutation(np.concatenate(drawn))

    def __iter__(self) -> Iterator[int]:
        return iter(self.positions().tolist())

    def __len__(self) -> int:
        return self._len
