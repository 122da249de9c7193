"""Occupancy grids: free/occupied cells with a resolution and an origin.

Axis convention (used everywhere in the project):

* cells are indexed ``(row, col)``; a grid has shape ``(height, width)``;
* world coordinates are ``(x, y)`` in metres (or "map units"); ``x`` grows with the column,
  ``y`` grows with the row;
* cell ``(row, col)`` covers ``x in [ox + col*res, ox + (col+1)*res)`` and
  ``y in [oy + row*res, oy + (row+1)*res)`` where ``(ox, oy)`` is :attr:`OccupancyGrid.origin`
  and ``res`` is :attr:`OccupancyGrid.resolution` (metres per cell).

For an image loaded as is (PNG, MP dataset, Moving AI) row 0 is the top line of the file, so
on screen ``y`` points *down*. ROS ``map_server`` maps are flipped on load so that row 0 is the
bottom line of the image: ``y`` then points up, and world coordinates agree with ROS's
``origin`` (the pose of the lower-left pixel).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from .errors import LwplanError


@dataclass(eq=False)
class OccupancyGrid:
    """A 2-D map of free (True) and occupied (False) cells.

    Attributes:
        free: (H, W) bool array, True where the cell is free.
        resolution: metres per cell (> 0).
        origin: world (x, y) of the corner of cell (0, 0), metres.
        name: a label for logs and pictures (usually the file stem).
        y_up: True when row 0 is the bottom of the source image (ROS maps); only pictures use it.
    """

    free: np.ndarray
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    name: str = ""
    y_up: bool = False

    def __post_init__(self) -> None:
        free = np.asarray(self.free)
        if free.ndim != 2:
            raise LwplanError(f"map must be a 2-D array of cells, got shape {free.shape}")
        if free.shape[0] < 2 or free.shape[1] < 2:
            raise LwplanError(
                f"map is too small: {free.shape[0]}x{free.shape[1]} cells (need >= 2x2)"
            )
        if free.dtype.kind not in "biuf":
            raise LwplanError(f"map cells must be numbers or booleans, got dtype {free.dtype}")
        self.free = np.ascontiguousarray(free.astype(bool))
        try:
            res = float(self.resolution)
        except (TypeError, ValueError):
            res = float("nan")
        if not np.isfinite(res) or res <= 0:
            raise LwplanError(f"map resolution must be a positive number, got {self.resolution}")
        self.resolution = res
        try:
            ox, oy = (float(v) for v in self.origin)
        except (TypeError, ValueError):
            raise LwplanError(
                f"map origin must be two numbers (x, y) in metres, got {self.origin!r}"
            ) from None
        if not (np.isfinite(ox) and np.isfinite(oy)):
            raise LwplanError(f"map origin must be finite (x, y) in metres, got ({ox}, {oy})")
        self.origin = (ox, oy)

    # ----------------------------------------------------------------- geometry
    @property
    def height(self) -> int:
        """Number of rows (cells)."""
        return int(self.free.shape[0])

    @property
    def width(self) -> int:
        """Number of columns (cells)."""
        return int(self.free.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in cells."""
        return (self.height, self.width)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """World extent ``(x_min, x_max, y_min, y_max)`` in metres."""
        ox, oy = self.origin
        return (ox, ox + self.width * self.resolution, oy, oy + self.height * self.resolution)

    def world_to_cell(self, x: float | np.ndarray, y: float | np.ndarray) -> tuple:
        """World (x, y) in metres -> integer cell (row, col); no bounds check."""
        col = np.floor((np.asarray(x, dtype=float) - self.origin[0]) / self.resolution).astype(int)
        row = np.floor((np.asarray(y, dtype=float) - self.origin[1]) / self.resolution).astype(int)
        if col.ndim == 0:
            return int(row), int(col)
        return row, col

    def cell_to_world(self, row: float | np.ndarray, col: float | np.ndarray) -> tuple:
        """Cell (row, col) -> world (x, y) of the cell's centre, metres."""
        x = self.origin[0] + (np.asarray(col, dtype=float) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(row, dtype=float) + 0.5) * self.resolution
        if np.ndim(x) == 0:
            return float(x), float(y)
        return x, y

    def world_to_cells_float(self, x: float, y: float) -> tuple[float, float]:
        """World (x, y) in metres -> continuous cell coordinates (x = col, y = row)."""
        return ((x - self.origin[0]) / self.resolution, (y - self.origin[1]) / self.resolution)

    def contains(self, x: float, y: float) -> bool:
        """True when world point (x, y) lies inside the map."""
        x0, x1, y0, y1 = self.bounds
        return bool(x0 <= x < x1 and y0 <= y < y1)

    def is_free(self, x: float, y: float) -> bool:
        """True when world point (x, y) lies inside the map in a free cell."""
        if not self.contains(x, y):
            return False
        row, col = self.world_to_cell(x, y)
        return bool(self.free[row, col])

    def __getstate__(self) -> dict:
        """Pickled (to a worker process) without the compiled part's copy of the grid, which
        :mod:`lwplan_ompl.native` makes once per process and which cannot be pickled."""
        state = dict(self.__dict__)
        state.pop("_native_checks", None)
        return state

    # ----------------------------------------------------------------- derived maps
    @cached_property
    def clearance_map(self) -> np.ndarray:
        """(H, W) float32: distance in metres from each free cell's centre to the nearest
        occupied cell's centre (Euclidean distance transform); 0 on occupied cells. With no
        obstacle at all, the distance to the map border is used instead."""
        src = self.free.astype(np.uint8)
        if src.all():
            padded = np.pad(src, 1, constant_values=0)
            dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
        else:
            dist = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return (dist * self.resolution).astype(np.float32)

    @cached_property
    def component_labels(self) -> np.ndarray:
        """(H, W) int32 labels of 8-connected free components; 0 on occupied cells."""
        _, labels = cv2.connectedComponents(self.free.view(np.uint8), connectivity=8)
        return labels.astype(np.int32, copy=False)

    def component_of(self, x: float, y: float) -> int:
        """Label of the free component holding world point (x, y); 0 if not in a free cell."""
        if not self.is_free(x, y):
            return 0
        row, col = self.world_to_cell(x, y)
        return int(self.component_labels[row, col])

    def same_component(self, p: tuple[float, float], q: tuple[float, float]) -> bool:
        """True when world points p and q lie in one 8-connected free component."""
        a = self.component_of(*p)
        return a != 0 and a == self.component_of(*q)

    def inflate(self, radius: float) -> OccupancyGrid:
        """A copy with obstacles grown by ``radius`` metres (a disc robot of that radius).

        A cell becomes occupied when its centre lies within ``radius`` of an occupied cell's
        centre. The map border is not treated as an obstacle.
        """
        if radius < 0 or not np.isfinite(radius):
            raise LwplanError(f"robot radius must be >= 0 metres, got {radius}")
        if radius == 0:
            return OccupancyGrid(
                self.free.copy(), self.resolution, self.origin, self.name, self.y_up
            )
        if self.free.all():
            free = self.free.copy()
        else:
            dist = cv2.distanceTransform(
                self.free.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
            )
            free = dist * self.resolution > radius
        return OccupancyGrid(free, self.resolution, self.origin, self.name, self.y_up)

    def with_name(self, name: str) -> OccupancyGrid:
        """The same grid under another name."""
        return OccupancyGrid(self.free, self.resolution, self.origin, name, self.y_up)
