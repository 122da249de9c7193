"""The generator's one error type (its own module so that every part can raise it)."""

from __future__ import annotations


class DatagenError(ValueError):
    """Bad input or an unusable output directory; the CLI prints it as one line, exit 2."""
