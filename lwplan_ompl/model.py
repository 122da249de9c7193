"""Guidance from the trained generator network.

The network runs through ONNX Runtime or PyTorch (:mod:`lwplan_ompl.backends`: ``auto`` takes
ONNX Runtime when it and an ``.onnx`` model are there); both are fed by the same numpy
preprocessing, :func:`nets.resize.prepare_input`, and their output is mapped back by
:func:`nets.resize.restore_output`. The ONNX path never imports torch; the PyTorch path loads
checkpoints with ``weights_only`` and never imports training code.

Any map size is handled (see :mod:`nets.resize`): by default every map is scaled onto the
:data:`INPUT_SIZE` square (the size the shipped model was trained at), aspect ratio kept, the
rest padded with obstacle. ``native=True`` keeps maps up to ``input_size`` cells at their own
resolution (padded to multiples of 16) and shrinks larger ones; the shipped model, trained at
one scale, is less accurate that way (MODEL_CARD.md, "Native resolution"), so it is an option.
The prediction is cropped and resized back to the grid.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

from nets.resize import prepare_input, restore_output
from nets.tta import predict_tta, views_for

from .backends import DEFAULT_MODEL, DEFAULT_ONNX, INPUT_SIZE, load_runner, load_torch_model
from .errors import LwplanError
from .grid import OccupancyGrid
from .guidance import GuidanceMap, InferenceInfo
from .limits import check_input_size

__all__ = [
    "DEFAULT_MODEL",
    "DEFAULT_ONNX",
    "INPUT_SIZE",
    "load_model",
    "predict_guidance",
]


def load_model(checkpoint: str | Path | None = None, device: str = "cpu"):
    """Load (once, then cached) a generator checkpoint into PyTorch.

    Args:
        checkpoint: path of a ``.pt`` checkpoint; None = the shipped default model.
        device: "cpu" or "cuda".

    Returns:
        (model in eval mode, the checkpoint's metadata dict: model name and config, input kind, training config, metrics, epoch).

    Raises:
        LwplanError: missing, corrupt or mismatched checkpoint, or no PyTorch (one line).
    """
    path = Path(checkpoint) if checkpoint is not None else DEFAULT_MODEL
    if not path.is_file():
        what = "the default model" if checkpoint is None else "checkpoint"
        raise LwplanError(f"{what} {path} does not exist")
    return load_torch_model(str(path.resolve()), device)


def predict_guidance(
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    checkpoint: str | Path | None = None,
    device: str = "cpu",
    input_size: int = INPUT_SIZE,
    backend: str = "auto",
    native: bool = False,
    tta: bool = False,
) -> GuidanceMap:
    """Run the generator on a task and return its guidance map on the grid.

    Args:
        grid: the map (any size).
        start, goal: world (x, y) in metres.
        checkpoint: model file (``.pt`` or ``.onnx``); None = the shipped default.
        device: "cpu" or "cuda".
        input_size: fixed: the square input's side; native: the largest longer side kept at
            its own resolution; cells, a multiple of 16.
        backend: "auto", "onnx" or "torch" (see :mod:`lwplan_ompl.backends`).
        native: native-resolution input instead of the fixed square (see the module
            docstring).
        tta: test-time augmentation: average the network's maps of the task's eight
            symmetric views (four for a non-square native input), run as one batch
            (:mod:`nets.tta`): more accurate, several times the inference time.

    Returns:
        A GuidanceMap whose ``info.inference_time_s`` covers resizing, encoding, the forward
        pass(es) and the map's own set-up (wall seconds after the model is loaded), ``info.source`` is ``model:<file name>``, ``info.backend`` "onnx" or "torch",
        ``info.input_shape`` the network input's ``(rows, cols)``, ``info.views`` the
        number of views averaged (1 without ``tta``) and ``info.model_version`` the model
        file's version label (``""`` when it has none).
    """
    if input_size <= 0 or input_size % 16:
        raise LwplanError(f"network input size must be a multiple of 16, got {input_size}")
    check_input_size(input_size, "network input size")
    from .problem import check_point

    start, goal = check_point(grid, "start", start), check_point(grid, "goal", goal)
    runner = load_runner(checkpoint, backend, device)  # checks the file first
    t0 = time.perf_counter()
    inp = prepare_input(
        grid.free,
        grid.world_to_cells_float(*start),
        grid.world_to_cells_float(*goal),
        input_size,
        runner.input_kind,
        native,
    )
    shape = (int(inp.x.shape[-2]), int(inp.x.shape[-1]))
    if tta:
        out, views = predict_tta(runner.run, inp.x), len(views_for(shape))
    else:
        out, views = runner.run(inp.x), 1
    prob = restore_output(out, inp)
    made = InferenceInfo(
        f"model:{runner.path.name}",
        0.0,
        backend=runner.backend,
        input_shape=shape,
        views=views,
        model_version=runner.model_version,
    )
    gm = GuidanceMap(prob, grid, info=made)
    # the map's own set-up (its support) counts too: seconds on a 10,000-cell map
    gm.info = replace(made, inference_time_s=time.perf_counter() - t0)
    return gm
