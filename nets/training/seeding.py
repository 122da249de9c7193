"""Seeding for training: Python's ``random``, numpy's global RNG and PyTorch.

The project has two seeding helpers, named for what they seed: this one (training, no OMPL)
and :func:`lwplan_ompl.seed_everything` (planning: Python, numpy and OMPL's RNG). Training
never plans and planning never draws from torch's RNG, so neither needs the other's.
"""

from __future__ import annotations

import random

import numpy as np
import torch

__all__ = ["seed_torch"]


def seed_torch(seed: int, deterministic: bool = True) -> None:
    """Seed Python's ``random``, numpy's global RNG and torch (CPU and all CUDA devices).

    Args:
        seed: the seed (any int; reduced modulo 2**32 for numpy).
        deterministic: also ask cuDNN for deterministic kernels (no autotuning).
            CPU kernels used by the nets are deterministic already.
    """
    seed = int(seed)
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if torch.cuda.is_available():
        torch.cuda.manual_seed_all(seed)
    if deterministic:
        torch.backends.cudnn.deterministic = True
        torch.backends.cudnn.benchmark = False
