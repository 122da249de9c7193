"""Checks of output paths, made before any work starts.

A tool that plans for a minute and then fails to write its picture has wasted the minute, so
every CLI checks its output paths first: the folder must exist (or be creatable), be a folder,
and accept a new file. The probe creates and removes one empty temporary file in the nearest
existing folder; nothing else is written.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import LwplanError

#: Suffixes OpenCV can write pictures in (``lwplan plan --out``).
IMAGE_OUTPUT_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def _probe(folder: Path, option: str, target: Path) -> None:
    """Create and remove a temporary file in ``folder``; LwplanError if that fails."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".lwplan-probe.", suffix=".tmp", dir=folder)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise LwplanError(
            f"{option} {target}: cannot create files in {folder} ({reason})"
        ) from None
    os.close(fd)
    Path(tmp).unlink(missing_ok=True)


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output_file(
    path: str | os.PathLike[str], option: str = "--out", suffixes: tuple[str, ...] | None = None
) -> Path:
    """Check that ``path`` can be written as a file (its folder must already exist).

    Args:
        path: the file to be written.
        option: the option's name, for the message (e.g. "--out").
        suffixes: allowed suffixes (lower case, with the dot); None = any.

    Returns:
        ``path`` as a Path.

    Raises:
        LwplanError: ``path`` is a folder, has a suffix outside ``suffixes``, its folder is
            missing or not a folder, or no file can be created there.
    """
    path = Path(path)
    if path.is_dir():
        raise LwplanError(f"{option} {path} is a folder; give a file name")
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise LwplanError(
            f"{option} {path}: cannot write a {path.suffix or 'suffix-less'} file; "
            f"use one of {', '.join(suffixes)}"
        )
    if path.exists() and not path.is_file():
        raise LwplanError(f"{option} {path} exists and is not a regular file")
    parent = path.parent
    if not parent.exists():
        raise LwplanError(f"{option} {path}: folder {parent} does not exist")
    if not parent.is_dir():
        raise LwplanError(f"{option} {path}: {parent} is not a folder")
    _probe(parent, option, path)
    return path


def check_output_dir(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """Check that ``path`` is, or can be created as, a folder that accepts files.

    Nothing is created: the probe runs in the nearest folder that already exists.

    Raises:
        LwplanError: ``path`` or one of its parents is a file, or files cannot be created there.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise LwplanError(f"{option} {path} exists and is not a folder")
    base = _nearest_existing(path)
    if not base.is_dir():
        raise LwplanError(f"{option} {path}: {base} is a file, not a folder")
    _probe(base, option, path)
    return path
