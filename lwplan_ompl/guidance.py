"""Guidance maps: where on the grid paths are likely, and batched sampling from it.

A :class:`GuidanceMap` holds a float32 (H, W) probability map in [0, 1] over the cells of an
:class:`~lwplan_ompl.grid.OccupancyGrid`. Sampling draws a cell with probability proportional to
its *weight* and then a uniform point inside that cell (continuous world coordinates). The
weight of a cell is its value, set to 0 where the value is below :attr:`GuidanceMap.threshold`
(default 0.1, so a network's faint background does not spread samples over the whole map) and
on occupied cells (a sample there would only be rejected). A map with no weight left (all zero,
all NaN, or all below the threshold) falls back to uniform sampling over the grid, with one
warning.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .errors import LwplanError
from .grid import OccupancyGrid

DEFAULT_THRESHOLD = 0.1


@dataclass(frozen=True)
class InferenceInfo:
    """Where a guidance map came from and what it cost.

    Attributes:
        source: "array", a file path, "model:<path>", "oracle", ...
        inference_time_s: seconds spent making the map (network forward pass incl. resizing);
            0 for maps read from files.
        backend: what ran the network, "onnx" or "torch"; "" for maps not from a network.
    """

    source: str = "array"
    inference_time_s: float = 0.0
    backend: str = ""


class GuidanceMap:
    """A probability map over a grid's cells, with fast batched sampling.

    Args:
        prob: (H, W) array of the grid's shape; values are clipped to [0, 1] and NaN becomes 0.
        grid: the map the values belong to.
        threshold: values below it get zero weight (see the module docstring).
        info: provenance and inference time.

    Raises:
        LwplanError: shape differs from the grid, or threshold outside [0, 1].
    """

    def __init__(
        self,
        prob: np.ndarray,
        grid: OccupancyGrid,
        threshold: float = DEFAULT_THRESHOLD,
        info: InferenceInfo | None = None,
    ) -> None:
        arr = np.asarray(prob, dtype=np.float32)
        if arr.ndim == 3 and arr.shape[0] == 1:
            arr = arr[0]
        if arr.shape != grid.shape:
            raise LwplanError(
                f"guidance map shape {arr.shape[0] if arr.ndim else ''}"
                f"{'x' + str(arr.shape[1]) if arr.ndim >= 2 else ''} does not match the map's "
                f"{grid.height}x{grid.width} cells"
            )
        if not (0.0 <= threshold <= 1.0):
            raise LwplanError(f"guidance threshold must be in [0, 1], got {threshold}")
        self.grid = grid
        self.prob = np.clip(np.nan_to_num(arr, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
        self.threshold = float(threshold)
        self.info = info or InferenceInfo()
        weights = np.where(self.prob >= self.threshold, self.prob, 0.0).astype(np.float64)
        weights[~grid.free] = 0.0
        if threshold == 0.0:
            weights[self.prob <= 0.0] = 0.0
        total = float(weights.sum())
        self.is_uniform = not (total > 0.0 and np.isfinite(total))
        if self.is_uniform:
            warnings.warn(
                f"guidance map ({self.info.source}) has no mass on free cells; "
                "falling back to uniform sampling",
                RuntimeWarning,
                stacklevel=2,
            )
            self._cdf = None
        else:
            self._cdf = np.cumsum(weights.ravel())
        self.support = weights > 0.0

    # ------------------------------------------------------------------ sources
    @classmethod
    def from_array(cls, prob: np.ndarray, grid: OccupancyGrid, **kw) -> GuidanceMap:
        """From an (H, W) array of the grid's shape."""
        return cls(prob, grid, **kw)

    @classmethod
    def from_image(cls, path: str | Path, grid: OccupancyGrid, **kw) -> GuidanceMap:
        """From an image. Colour images follow the paper's convention (guidance painted green
        over a white/black map): the value is ``(G - max(R, B)) / 255`` clipped to [0, 1], so
        white, black, blue and red pixels give 0 and pure green gives 1. Grayscale images give
        ``value / 255``."""
        path = Path(path)
        data = np.fromfile(str(path), dtype=np.uint8) if path.is_file() else np.zeros(0, np.uint8)
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
        if img is None:
            raise LwplanError(f"cannot read guidance file {path}: not a readable image")
        img = img.astype(np.float32)
        if img.ndim == 3 and img.shape[2] >= 3:
            b, g, r = img[:, :, 0], img[:, :, 1], img[:, :, 2]
            prob = np.clip((g - np.maximum(r, b)) / 255.0, 0.0, 1.0)
        elif img.ndim == 2:
            prob = img / 255.0
        else:
            raise LwplanError(f"guidance image {path} has unsupported shape {img.shape}")
        if grid.y_up:
            prob = prob[::-1]
        kw.setdefault("info", InferenceInfo(source=str(path)))
        return cls(prob, grid, **kw)

    @classmethod
    def from_npy(cls, path: str | Path, grid: OccupancyGrid, **kw) -> GuidanceMap:
        """From a ``.npy`` float array of the grid's shape (values in [0, 1])."""
        path = Path(path)
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise LwplanError(f"cannot read guidance file {path}: {exc}") from None
        kw.setdefault("info", InferenceInfo(source=str(path)))
        return cls(arr, grid, **kw)

    @classmethod
    def from_file(cls, path: str | Path, grid: OccupancyGrid, **kw) -> GuidanceMap:
        """From ``.npy`` or any image file (picked by suffix)."""
        path = Path(path)
        if not path.is_file():
            raise LwplanError(f"cannot read guidance file {path}: no such file")
        if path.suffix.lower() == ".npy":
            return cls.from_npy(path, grid, **kw)
        return cls.from_image(path, grid, **kw)

    @classmethod
    def from_model(
        cls,
        grid: OccupancyGrid,
        start: tuple[float, float],
        goal: tuple[float, float],
        checkpoint: str | Path | None = None,
        device: str = "cpu",
        backend: str = "auto",
    ) -> GuidanceMap:
        """From the generator network (the shipped default model unless ``checkpoint``).

        Args:
            grid: the map (any size: it is resized to the network's input, see
                :mod:`lwplan_ompl.model`).
            start, goal: world (x, y) in metres.
            checkpoint: a ``.pt`` file made by ``lwplan-train`` or an ``.onnx`` file made by
                ``lwplan-export-onnx``; None = the shipped default.
            device: "cpu" or "cuda".
            backend: "auto" (ONNX Runtime when it and an ``.onnx`` model are there, else
                PyTorch), "onnx" or "torch"; see :mod:`lwplan_ompl.backends`.

        Returns:
            The predicted map; ``info.inference_time_s`` is what the prediction cost.
        """
        from .model import predict_guidance

        return predict_guidance(
            grid, start, goal, checkpoint=checkpoint, device=device, backend=backend
        )

    @classmethod
    def uniform(cls, grid: OccupancyGrid) -> GuidanceMap:
        """All free cells equally likely (useful as a control)."""
        return cls(grid.free.astype(np.float32), grid, threshold=0.0, info=InferenceInfo("uniform"))

    # ------------------------------------------------------------------ sampling
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` world points.

        Args:
            n: number of points.
            rng: numpy Generator (the only source of randomness).

        Returns:
            (n, 2) float64 array of world (x, y) in metres.
        """
        g = self.grid
        if self._cdf is None:
            x0, x1, y0, y1 = g.bounds
            return np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
        u = rng.random(n) * self._cdf[-1]
        idx = np.searchsorted(self._cdf, u, side="right")
        np.minimum(idx, self._cdf.size - 1, out=idx)
        rows, cols = np.divmod(idx, g.width)
        jitter = rng.random((n, 2))
        x = g.origin[0] + (cols + jitter[:, 0]) * g.resolution
        y = g.origin[1] + (rows + jitter[:, 1]) * g.resolution
        return np.column_stack([x, y])

    def mass_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bool array: which world points fall in a cell with non-zero sampling weight."""
        g = self.grid
        rows, cols = g.world_to_cell(np.asarray(x), np.asarray(y))
        inside = (rows >= 0) & (rows < g.height) & (cols >= 0) & (cols < g.width)
        out = np.zeros(np.shape(rows), dtype=bool)
        out[inside] = self.support[rows[inside], cols[inside]]
        return out
