"""Seeding for planning: numpy, Python's ``random`` and OMPL's RNG (training seeds torch with
:func:`nets.training.seeding.seed_torch`)."""

from __future__ import annotations

import random

import numpy as np

from ._ompl import ou


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, numpy and OMPL so the next planners and samplers are reproducible.

    OMPL's ``RNG.setSeed`` seeds the generator that hands seeds to every RNG created *after*
    the call, so call this before building the planner. Calling it again re-seeds: the
    next planner then repeats the same random sequence.

    Args:
        seed: any non-negative integer (OMPL rejects 0 internally, so 0 is mapped to a fixed
            non-zero value).

    Returns:
        A numpy Generator seeded with ``seed``.
    """
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    random.seed(seed)
    np.random.seed(seed % 2**32)
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # re-seeding logs a (harmless) error once RNGs exist
    try:
        ou.RNG.setSeed(int(seed % (2**31 - 1)) or 1_000_003)
    finally:
        ou.setLogLevel(level)
    return np.random.default_rng(seed)
