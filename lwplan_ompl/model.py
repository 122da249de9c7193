"""Guidance from the trained network (filled in by the network issue).

Until a default model ships, :func:`default_guidance` returns None and planning runs unguided.
"""

from __future__ import annotations

import sys

from .grid import OccupancyGrid
from .guidance import GuidanceMap


def default_guidance(grid: OccupancyGrid, start, goal) -> GuidanceMap | None:
    """Guidance from the shipped default model, or None (with a notice) when none ships."""
    print("lwplan: no default model shipped yet; planning unguided", file=sys.stderr)
    return None
