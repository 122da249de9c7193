"""Guidance from the trained generator network.

The runtime loads a checkpoint through one small function, :func:`nets.checkpoint.load_generator`
(``torch.load(..., weights_only=True)``: a checkpoint can never run code), and never imports
training code. torch is imported only when a model is first used.

The first load of a model in a process also runs one warm-up forward pass, so that
``info.inference_time_s`` is the steady per-query cost and not the one-off kernel set-up.

Any map size is handled by resizing it to the network's input (:data:`INPUT_SIZE` cells on the
longer side, the size the shipped model was trained at) with its aspect ratio kept and the rest
padded with obstacle; the prediction is cropped and resized back to the grid. Shrinking uses
area averaging (a network cell is free when at least half of what it covers is free), enlarging
uses nearest-neighbour.
"""

from __future__ import annotations

import time
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from .errors import LwplanError
from .grid import OccupancyGrid
from .guidance import GuidanceMap, InferenceInfo

DEFAULT_MODEL = Path(__file__).resolve().parent / "data" / "models" / "default.pt"
INPUT_SIZE = 128


@lru_cache(maxsize=4)
def _load(path: str, device: str):
    import torch

    from nets.checkpoint import CheckpointError, load_generator

    try:
        model, info = load_generator(path, device=device)
    except CheckpointError as exc:
        raise LwplanError(str(exc)) from None
    # warm-up: the first forward pass of a process pays one-off kernel set-up (seconds on a
    # busy CPU); do it here so that reported inference times are the steady per-query cost
    channels = 1 if getattr(model, "input_kind", "dual") == "single" else 2
    with torch.inference_mode():
        model(torch.zeros(1, channels, INPUT_SIZE, INPUT_SIZE, device=device))
    return model, info


def load_model(checkpoint: str | Path | None = None, device: str = "cpu"):
    """Load (once, then cached) a generator checkpoint.

    Args:
        checkpoint: path of a ``.pt`` checkpoint; None = the shipped default model.
        device: "cpu" or "cuda".

    Returns:
        (model in eval mode, info dict from the checkpoint).

    Raises:
        LwplanError: missing, corrupt or mismatched checkpoint (one line naming the file).
    """
    path = Path(checkpoint) if checkpoint is not None else DEFAULT_MODEL
    if not path.is_file():
        what = "the default model" if checkpoint is None else "checkpoint"
        raise LwplanError(f"{what} {path} does not exist")
    return _load(str(path.resolve()), device)


def to_network_grid(grid: OccupancyGrid, size: int) -> tuple[np.ndarray, float, float, int, int]:
    """Bring a map to the network's ``size`` x ``size`` input (see the module docstring).

    The longer side is scaled to ``size`` with the aspect ratio kept; shrinking averages areas
    (a network cell is free when at least half of what it covers is free), enlarging takes the
    nearest cell; the canvas right of and below the map is obstacle. The dataset generator
    (``lwplan-datagen --maps``) uses this same function, so training maps look like runtime ones.

    Args:
        grid: the map (any size).
        size: side of the square network input, cells.

    Returns:
        ``(canvas, sx, sy, nh, nw)``: (size, size) bool, True = free; the x and y scale factors
        from grid cells to canvas cells; the rows and columns the map occupies at the top left.
    """
    h, w = grid.shape
    s = size / max(h, w)
    nh, nw = max(1, round(h * s)), max(1, round(w * s))
    src = grid.free.astype(np.float32)
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_NEAREST
    small = cv2.resize(src, (nw, nh), interpolation=interp) >= 0.5
    canvas = np.zeros((size, size), dtype=bool)  # padding = obstacle
    canvas[:nh, :nw] = small
    return canvas, nw / w, nh / h, nh, nw


_to_network = to_network_grid  # the former private name


def predict_guidance(
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    checkpoint: str | Path | None = None,
    device: str = "cpu",
    input_size: int = INPUT_SIZE,
) -> GuidanceMap:
    """Run the generator on a task and return its guidance map on the grid.

    Args:
        grid: the map (any size).
        start, goal: world (x, y) in metres.
        checkpoint: model file; None = the shipped default.
        device: "cpu" or "cuda".
        input_size: network input side in cells (multiple of 16).

    Returns:
        A GuidanceMap whose ``info.inference_time_s`` covers resizing, encoding and the forward
        pass, and whose ``info.source`` is ``model:<file name>``.
    """
    if input_size % 16:
        raise LwplanError(f"network input size must be a multiple of 16, got {input_size}")
    from .problem import check_point

    start, goal = check_point(grid, "start", start), check_point(grid, "goal", goal)
    model, info = load_model(checkpoint, device)  # checks the file before importing torch
    import torch

    from nets.encoding import encode_single_image, encode_task

    t0 = time.perf_counter()
    canvas, sx, sy, nh, nw = to_network_grid(grid, input_size)
    fs = grid.world_to_cells_float(*start)
    fg = grid.world_to_cells_float(*goal)
    s_xy = (fs[0] * sx, fs[1] * sy)
    g_xy = (fg[0] * sx, fg[1] * sy)
    if info.get("input_kind") == "single":
        x = encode_single_image(canvas, s_xy, g_xy)
    else:
        x = encode_task(canvas, s_xy, g_xy)
    with torch.inference_mode():
        out = model(torch.from_numpy(x[None]).to(device))
    prob = out[0, 0].float().cpu().numpy()[:nh, :nw]
    prob = cv2.resize(prob, (grid.width, grid.height), interpolation=cv2.INTER_LINEAR)
    elapsed = time.perf_counter() - t0
    name = Path(info.get("path", "model")).name
    return GuidanceMap(np.clip(prob, 0, 1), grid, info=InferenceInfo(f"model:{name}", elapsed))


def default_guidance(grid: OccupancyGrid, start, goal) -> GuidanceMap:
    """Guidance from the shipped default model (raises LwplanError if it is missing)."""
    return predict_guidance(grid, start, goal)
