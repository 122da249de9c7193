"""Console-script entry points of the PyTorch tools: one line, exit 2, when torch is missing.

``lwplan-train``, ``lwplan-eval-net``, ``lwplan-distill`` and ``lwplan-export-onnx`` need PyTorch
(the ``train`` extra); the planner plugin does not (it runs the network through ONNX Runtime).
These wrappers check for torch before importing the tool, so a light runtime install answers
with one line instead of an import traceback.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence


def _run(prog: str, module: str, argv: Sequence[str] | None) -> int:
    try:
        import torch  # noqa: F401
    except ImportError:
        print(
            f"{prog}: error: PyTorch is not installed; {prog} needs it "
            "(pip install 'lwplan-ompl[train]')",
            file=sys.stderr,
        )
        return 2
    return importlib.import_module(module).main(argv)


def train(argv: Sequence[str] | None = None) -> int:
    """``lwplan-train`` (:func:`nets.training.train.main`)."""
    return _run("lwplan-train", "nets.training.train", argv)


def evaluate(argv: Sequence[str] | None = None) -> int:
    """``lwplan-eval-net`` (:func:`nets.training.evaluate.main`)."""
    return _run("lwplan-eval-net", "nets.training.evaluate", argv)


def distill(argv: Sequence[str] | None = None) -> int:
    """``lwplan-distill`` (:func:`nets.training.distill.main`)."""
    return _run("lwplan-distill", "nets.training.distill", argv)


def export(argv: Sequence[str] | None = None) -> int:
    """``lwplan-export-onnx`` (:func:`nets.export.main`)."""
    return _run("lwplan-export-onnx", "nets.export", argv)
