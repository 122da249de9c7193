"""The largest network input allowed, shared by the run-time plugin and the training tools
(standard library only).

A network input of ``side x side`` cells takes roughly 0.5 KB of memory per cell in the
network's activations (4096 x 4096: over 8 GB), so sides are limited to
:data:`DEFAULT_MAX_INPUT_CELLS` cells in all unless ``LWPLAN_MAX_INPUT_CELLS`` says otherwise.
:mod:`lwplan_ompl.limits` reports these as one-line ``LwplanError``; ``lwplan-eval-net`` as its
usage errors.
"""

from __future__ import annotations

import os

#: Largest network input by default: 1024 x 1024 cells.
DEFAULT_MAX_INPUT_CELLS = 1024 * 1024
#: The environment variable that raises (or lowers) it.
MAX_INPUT_CELLS_ENV = "LWPLAN_MAX_INPUT_CELLS"


def env_cells(name: str, default: int) -> int:
    """A cell-count limit from the environment variable ``name`` (``_`` allowed as digit
    separator), or ``default`` when it is unset or blank.

    Raises:
        ValueError: the variable is set but not a positive integer (one-line message).
    """
    text = os.environ.get(name, "").strip()
    if not text:
        return default
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        value = 0
    if value <= 0:
        raise ValueError(f"{name} must be a positive integer (cells), got {text!r}")
    return value


def max_input_cells() -> int:
    """The largest network input allowed, in cells (``LWPLAN_MAX_INPUT_CELLS`` or
    :data:`DEFAULT_MAX_INPUT_CELLS`). ValueError for a bad variable."""
    return env_cells(MAX_INPUT_CELLS_ENV, DEFAULT_MAX_INPUT_CELLS)


def input_size_problem(size: int, what: str = "--input-size") -> str | None:
    """Why a ``size x size`` network input is refused (one line naming the size, the limit and
    how to raise it), or None when it is within the limit. ValueError for a bad variable."""
    cells = int(size) * int(size)
    limit = max_input_cells()
    if cells <= limit:
        return None
    return (
        f"{what} {size} makes a {size} x {size} = {cells:,}-cell network input, over the "
        f"limit of {limit:,} cells; set {MAX_INPUT_CELLS_ENV}={cells} to allow it "
        "(about 0.5 KB of memory per input cell)"
    )
