"""The one exception type for bad user input.

CLIs catch :class:`LwplanError` and print its message as one line with exit code 2; library
users get an ordinary ``ValueError`` subclass.
"""

from __future__ import annotations


class LwplanError(ValueError):
    """Bad input: an unreadable map, a start in an obstacle, a bias outside [0, 1], ..."""
