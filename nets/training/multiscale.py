"""Multi-scale training: a batch of generated scenarios brought to another map side.

The generator is fully convolutional, and the runtime can run a map at its own resolution
(``native=True`` in :func:`nets.resize.prepare_input`). A model trained on 128-cell maps
only is worse there (``benchmarks/studies/native_resolution.py``): at 201 cells its corridors and
walls are wider in cells than anything it saw, at 64 they are narrower. ``lwplan-train
--multiscale P`` rescales a share ``P`` of the training batches to another side, so the
network sees the same scenes at several cell sizes.

What a rescaled batch holds, side by side with what the runtime and the dataset generator
make at that resolution:

* **map**: shrunk by area (a cell is free when at least half of what it covers is free) or
  enlarged by nearest cell, the rules of :func:`nets.resize.to_network_grid`;
* **start and goal**: their coordinates scaled, the discs drawn again with the dataset's
  radius in cells (:func:`nets.encoding.draw_points`), as the runtime draws them at the
  network's resolution;
* **target**: the generator draws every path ``thickness`` cells wide at any map size, so a
  resampled band would be ``thickness * f`` wide. Enlarged targets are eroded by
  ``round((thickness * f - thickness) / 2)`` cells on each side (the nearest to the
  generator's width), shrunk ones keep any cell at least a
  quarter covered (a thinner band would break); then only free cells are kept. This is an
  approximation of the target a native-resolution run of RRT would give, not that target.

Pure torch and numpy; the random draws (whether a batch is rescaled, and to which side) are
made by the caller from torch's generator, so a resumed run repeats them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from nets.encoding import draw_points
from nets.resize import GRID_MULTIPLE

__all__ = ["DEFAULT_SIDES", "parse_sides", "rescale_batch", "scaled_shape"]

#: ``--multiscale-sides`` default: map sides (cells) around the 128 the data is made at,
#: from the 64-cell maps that get cheaper inference natively to the runtime's 256 limit.
DEFAULT_SIDES: tuple[int, ...] = (64, 96, 160, 192, 256)


def parse_sides(text: str) -> tuple[int, ...]:
    """``"64,96,160"`` -> ``(64, 96, 160)``: positive multiples of 16, at most 1024.

    Raises:
        ValueError: one line naming the bad entry.
    """
    sides = []
    for part in text.split(","):
        part = part.strip()
        if not part.isdigit():
            raise ValueError(f"{part!r} is not a whole number of cells")
        side = int(part)
        if side < GRID_MULTIPLE or side > 1024 or side % GRID_MULTIPLE:
            raise ValueError(f"side {side} is not a multiple of {GRID_MULTIPLE} in 16..1024")
        sides.append(side)
    if not sides:
        raise ValueError("no sides given")
    return tuple(sides)


def scaled_shape(shape: Sequence[int], side: int) -> tuple[int, int]:
    """``(H, W)`` scaled so that the longer side is ``side``, each rounded to a multiple of
    :data:`nets.resize.GRID_MULTIPLE` (at least one multiple)."""
    h, w = int(shape[0]), int(shape[1])
    f = side / max(h, w)

    def rnd(n: int) -> int:
        return max(GRID_MULTIPLE, int(round(n * f / GRID_MULTIPLE)) * GRID_MULTIPLE)

    return rnd(h), rnd(w)


def _erode(mask: torch.Tensor, cells: int) -> torch.Tensor:
    if cells <= 0:
        return mask
    k = 2 * cells + 1
    return 1.0 - F.max_pool2d(1.0 - mask, k, stride=1, padding=cells)


def rescale_batch(
    x: torch.Tensor,
    y: torch.Tensor,
    start: torch.Tensor,
    goal: torch.Tensor,
    side: int,
    point_radius: float,
    thickness: int = 3,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Bring a batch of dual-encoded scenarios to maps whose longer side is ``side`` cells.

    Args:
        x: ``(N, 2, H, W)`` float inputs (:func:`nets.encoding.encode_task`: map, points).
        y: ``(N, 1, H, W)`` float binary targets.
        start, goal: ``(N, 2)`` ``(x, y)`` coordinates in cells of the ``(H, W)`` grid.
        side: the new longer side in cells (see :func:`scaled_shape` for the rounding).
        point_radius: disc radius in cells at the new resolution (the dataset's).
        thickness: the generator's path band width in cells (datagen's default, 3).

    Returns:
        ``(x, y)`` of shapes ``(N, 2, h, w)`` and ``(N, 1, h, w)``; the batch itself when the
        shape does not change.
    """
    if x.ndim != 4 or x.shape[1] != 2:
        raise ValueError(f"rescale_batch needs dual inputs (N, 2, H, W), got {tuple(x.shape)}")
    h, w = x.shape[-2:]
    h2, w2 = scaled_shape((h, w), side)
    if (h2, w2) == (h, w):
        return x, y
    fy, fx = h2 / h, w2 / w
    free = x[:, 0:1].float()
    target = y.float()
    if h2 < h:
        free2 = (F.interpolate(free, size=(h2, w2), mode="area") >= 0.5).float()
        y2 = (F.interpolate(target, size=(h2, w2), mode="area") >= 0.25).float()
    else:
        free2 = F.interpolate(free, size=(h2, w2), mode="nearest")
        y2 = F.interpolate(target, size=(h2, w2), mode="nearest")
        f = min(fx, fy)
        y2 = _erode(y2, round((thickness * f - thickness) / 2))
    y2 = y2 * free2
    scale = np.array([fx, fy], dtype=np.float64)
    s_np = start.detach().cpu().numpy().astype(np.float64) * scale
    g_np = goal.detach().cpu().numpy().astype(np.float64) * scale
    points = np.stack(
        [draw_points((h2, w2), (s_np[i], g_np[i]), point_radius) for i in range(len(s_np))]
    )
    p2 = torch.from_numpy(points).to(dtype=x.dtype, device=x.device)[:, None]
    x2 = torch.cat([free2.to(x.dtype), p2], dim=1)
    return x2, y2.to(y.dtype)
