"""The argument-parser base of every console script: a usage error is one line, exit code 2.

``argparse`` prints its usage block and exits 2 on bad input; the project's tools say what is
wrong on one line instead (``PROG: error: MESSAGE (see --help)``) and return 2 from
``main(argv)``, so they can be called from Python and tested without catching ``SystemExit``.
:class:`OneLineParser` raises :class:`UsageError` and each ``main`` prints it.

It lives in :mod:`nets` for the reason :mod:`nets.fileio` does: every package may import
:mod:`nets` (``lwplan_ompl``, ``nets.training``, ``datagen``, ``benchmarks``) while it imports
none of them; standard library only.
"""

from __future__ import annotations

import argparse
from typing import NoReturn

__all__ = ["OUT_OF_MEMORY", "OneLineParser", "UsageError", "integer", "is_out_of_memory", "number"]

#: The one line every tool prints (exit code 2) when a ``MemoryError`` reaches its ``main``.
OUT_OF_MEMORY = (
    "out of memory: the input is too large for this machine's memory (use a smaller map, "
    "--input-size or batch, or see docs/limits.md)"
)


def is_out_of_memory(exc: BaseException) -> bool:
    """Whether ``exc`` says the process ran out of memory: a ``MemoryError``, or OpenCV's
    ``cv2.error`` with its no-memory code (OpenCV's allocations fail that way, not with a
    ``MemoryError``; recognised without importing OpenCV here)."""
    if isinstance(exc, MemoryError):
        return True
    # cv2.Error.StsNoMem is -4
    return type(exc).__module__.startswith("cv2") and getattr(exc, "code", None) == -4


class UsageError(Exception):
    """Bad command-line input; printed as ``PROG: error: MESSAGE`` on one line, exit code 2.

    Attributes:
        prog: the parser's program name (``"lwplan plan"`` for a sub-command), or "" when
            raised outside a parser.
    """

    prog: str = ""


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors raise instead of printing usage and exiting.

    ``error(message)`` raises ``usage_error(message + " (see --help)")`` with its ``prog``
    set to this parser's; sub-command parsers made with ``add_subparsers`` are of the same
    class. ``--help`` still prints and exits 0 (``SystemExit``).
    """

    #: The exception raised: :class:`UsageError`, or a tool's own type that its ``main``
    #: catches.
    usage_error: type[Exception] = UsageError

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        exc = self.usage_error(f"{message} (see --help)")
        exc.prog = self.prog  # type: ignore[attr-defined]
        raise exc


def number(text: str) -> float:
    """``type=`` for a float option: "not a number: 'x'" instead of argparse's wording. Range
    checks belong to the tool (they name the option)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def integer(text: str) -> int:
    """``type=`` for an integer option: "not an integer: 'x'"."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
