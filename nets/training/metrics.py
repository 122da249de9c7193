"""Accuracy metrics of guidance maps: mIoU, mDice and start-goal connectivity.

All metrics binarise at ``threshold`` (default 0.5): predicted region
``pred >= threshold``, target region ``target >= threshold``. They are computed per
sample and then averaged (``mIoU`` = mean of per-sample IoU, likewise ``mDice``), as in
J. Li et al., "Lightweight Neural Path Planning", Sec. IV-B.

Edge cases, per sample:

* prediction and target both empty: IoU = Dice = 1 (perfect agreement);
* exactly one of them empty: IoU = Dice = 0 (follows from the formulas).

**Connectivity** of a prediction is 1 when the start cell and the goal cell both lie in
the predicted region AND in the same 8-connected component of it, else 0; the reported
value is the share of such predictions. Start/goal are ``(x, y)`` in cells
(x = column, y = row); the cell of a point is ``(floor(y), floor(x))``, clipped into
the grid. Components come from ``cv2.connectedComponents(connectivity=8)``.

Inputs may be numpy arrays or torch tensors of shape ``(B, 1, H, W)``, ``(B, H, W)``
(or ``(H, W)`` for a single sample).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

__all__ = [
    "MetricAccumulator",
    "connected",
    "connectivity_per_sample",
    "dice_per_sample",
    "iou_per_sample",
]


def _as_batch(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    arr = np.asarray(x)
    if arr.ndim == 4:
        if arr.shape[1] != 1:
            raise ValueError(f"expected (B, 1, H, W), got {arr.shape}")
        arr = arr[:, 0]
    elif arr.ndim == 2:
        arr = arr[None]
    elif arr.ndim != 3:
        raise ValueError(f"expected (B, 1, H, W), (B, H, W) or (H, W), got {arr.shape}")
    return arr


def _binary(x: Any, threshold: float) -> np.ndarray:
    return _as_batch(x) >= threshold


def iou_per_sample(pred: Any, target: Any, threshold: float = 0.5) -> np.ndarray:
    """Intersection over union per sample.

    Args:
        pred: ``(B, 1, H, W)`` probabilities.
        target: ``(B, 1, H, W)`` ground truth.
        threshold: binarisation threshold for both.

    Returns:
        ``(B,)`` float64 IoU in [0, 1] (1 when both regions are empty).
    """
    p, y = _binary(pred, threshold), _binary(target, threshold)
    inter = (p & y).sum(axis=(1, 2)).astype(np.float64)
    union = (p | y).sum(axis=(1, 2)).astype(np.float64)
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


def dice_per_sample(pred: Any, target: Any, threshold: float = 0.5) -> np.ndarray:
    """Dice coefficient ``2 |P & Y| / (|P| + |Y|)`` per sample.

    Args:
        pred: ``(B, 1, H, W)`` probabilities.
        target: ``(B, 1, H, W)`` ground truth.
        threshold: binarisation threshold for both.

    Returns:
        ``(B,)`` float64 Dice in [0, 1] (1 when both regions are empty).
    """
    p, y = _binary(pred, threshold), _binary(target, threshold)
    inter = (p & y).sum(axis=(1, 2)).astype(np.float64)
    total = (p.sum(axis=(1, 2)) + y.sum(axis=(1, 2))).astype(np.float64)
    return np.where(total > 0, 2.0 * inter / np.maximum(total, 1), 1.0)


def _cell(xy: Any, h: int, w: int) -> tuple[int, int]:
    x, y = float(xy[0]), float(xy[1])
    r = min(max(int(np.floor(y)), 0), h - 1)
    c = min(max(int(np.floor(x)), 0), w - 1)
    return r, c


def connected(region: np.ndarray, start_xy: Any, goal_xy: Any) -> bool:
    """Whether start and goal cells lie in one 8-connected component of ``region``.

    Args:
        region: ``(H, W)`` bool predicted region.
        start_xy: start ``(x, y)`` in cells.
        goal_xy: goal ``(x, y)`` in cells.

    Returns:
        ``True`` if both cells are in the region and in the same component.
    """
    region = np.asarray(region, dtype=bool)
    h, w = region.shape
    rs, cs = _cell(start_xy, h, w)
    rg, cg = _cell(goal_xy, h, w)
    if not (region[rs, cs] and region[rg, cg]):
        return False
    _, labels = cv2.connectedComponents(region.astype(np.uint8), connectivity=8)
    return bool(labels[rs, cs] == labels[rg, cg])


def connectivity_per_sample(
    pred: Any, starts: Any, goals: Any, threshold: float = 0.5
) -> np.ndarray:
    """Start-goal connectivity of each prediction.

    Args:
        pred: ``(B, 1, H, W)`` probabilities.
        starts: ``(B, 2)`` start ``(x, y)`` in cells.
        goals: ``(B, 2)`` goal ``(x, y)`` in cells.
        threshold: binarisation threshold.

    Returns:
        ``(B,)`` float64 of 0.0 / 1.0.
    """
    regions = _binary(pred, threshold)
    s = _as_points(starts)
    g = _as_points(goals)
    if len(s) != len(regions) or len(g) != len(regions):
        raise ValueError("pred, starts and goals must have the same batch size")
    return np.array([float(connected(r, a, b)) for r, a, b in zip(regions, s, g, strict=True)])


def _as_points(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64).reshape(-1, 2)


class MetricAccumulator:
    """Accumulates per-sample IoU, Dice and connectivity over batches.

    Args:
        threshold: binarisation threshold.
    """

    def __init__(self, threshold: float = 0.5) -> None:
        self.threshold = threshold
        self._iou: list[np.ndarray] = []
        self._dice: list[np.ndarray] = []
        self._conn: list[np.ndarray] = []

    def update(self, pred: Any, target: Any, starts: Any = None, goals: Any = None) -> None:
        """Add a batch; connectivity is only tracked when ``starts``/``goals`` are given."""
        p = _as_batch(pred)
        self._iou.append(iou_per_sample(p, target, self.threshold))
        self._dice.append(dice_per_sample(p, target, self.threshold))
        if starts is not None and goals is not None:
            self._conn.append(connectivity_per_sample(p, starts, goals, self.threshold))

    @property
    def count(self) -> int:
        """Number of samples seen."""
        return int(sum(len(a) for a in self._iou))

    def by_group(self, labels: Sequence[str]) -> dict[str, dict[str, float]]:
        """:meth:`compute` per label, for samples labelled in the order they were added
        (e.g. each scenario's family); labels sorted.

        Raises:
            ValueError: ``labels`` is not one label per sample seen.
        """
        lab = np.asarray(labels, dtype=object)
        if len(lab) != self.count:
            raise ValueError(f"{len(lab)} labels for {self.count} samples")
        cat = {k: np.concatenate(v) if v else None for k, v in self._per_sample().items()}
        out: dict[str, dict[str, float]] = {}
        for name in sorted(set(lab.tolist())):
            pick = lab == name
            out[name] = {
                k: (float(a[pick].mean()) if a is not None else float("nan"))
                for k, a in cat.items()
            }
            out[name]["n"] = float(pick.sum())
        return out

    def _per_sample(self) -> dict[str, list[np.ndarray]]:
        return {"miou": self._iou, "mdice": self._dice, "connectivity": self._conn}

    def compute(self) -> dict[str, float]:
        """``{"miou", "mdice", "connectivity", "n"}``; NaN where nothing was seen."""

        def mean(parts: list[np.ndarray]) -> float:
            return float(np.concatenate(parts).mean()) if parts else float("nan")

        return {
            "miou": mean(self._iou),
            "mdice": mean(self._dice),
            "connectivity": mean(self._conn),
            "n": float(self.count),
        }
