"""What the figure blocks of the documentation share: reading the result files and writing
numbers the same way everywhere (:mod:`benchmarks.docs_figures` makes the blocks)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from benchmarks.aggregate import median_inf as median  # noqa: F401 (the suites' own rules)
from benchmarks.aggregate import ratio_inf as ratio  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
RESULTS = "benchmarks/results"


class FiguresError(Exception):
    """A result file is missing or unreadable, or a document names an unknown block."""


def load(rel: str) -> dict:
    """A result file, by its path under ``benchmarks/results/`` (or from the root, or absolute)."""
    if Path(rel).is_absolute():
        path = Path(rel)
    else:
        path = ROOT / (rel if rel.startswith(RESULTS) else f"{RESULTS}/{rel}")
    try:
        return json.loads(path.read_text())
    except FileNotFoundError as e:
        raise FiguresError(f"result file {rel} is missing") from e
    except json.JSONDecodeError as e:
        raise FiguresError(f"result file {rel} is not JSON: {e}") from e


SHIPPED_RUN = "runs/stage10p/best.pt"
SHIPPED = "lwplan_ompl/data/models/default.pt"


def command_of(d: dict, default: str) -> str:
    """A result file's recorded command, with the shipped checkpoint named by its package path."""
    return str(d.get("command") or default).replace(SHIPPED_RUN, SHIPPED)


def num(x) -> float:
    """A summary value as a float: 'inf' strings and None (undefined) handled."""
    if x is None:
        return math.nan
    if isinstance(x, str):
        return float(x)  # "inf", "-inf", "nan"
    return float(x)


def fx(r: float) -> str:
    """A ratio: 'never' (only the guided side never got there), 'only guided' (only the
    unguided side never did), '-' (both never)."""
    if math.isnan(r):
        return "-"
    if math.isinf(r):
        return "never"
    if r == 0:
        return "only guided"
    return f"{r:.1f}x" if r >= 10 else f"{r:.2f}x"


def fms(s: float) -> str:
    if math.isnan(s):
        return "-"
    if math.isinf(s):
        return "never"
    ms = s * 1000
    if ms < 1:
        return f"{ms:.1f} ms"
    if ms < 1000:
        return f"{ms:.0f} ms"
    return f"{s:.2f} s"


def f3(x) -> str:
    return "-" if x is None else f"{float(x):.3f}"


def table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)
