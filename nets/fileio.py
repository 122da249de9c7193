"""Atomic file writes: the one helper every package uses (standard library only).

A writer that crashes or is interrupted must never leave half a file under the final name,
so every file is written to a temporary name beside it (``.{name}.XXXXXXXX.tmp``, in the same
folder so the rename stays on one file system), flushed and ``fsync``-ed, given the
permissions a plain ``open()`` would give (``0o666`` less the umask; ``mkstemp`` alone makes
owner-only files), and renamed over the target with ``os.replace``. On any error the temporary
file is removed and the target is left as it was; an ``OSError`` (a full disk, a short write,
a file-size limit) comes out as :class:`WriteError`, whose message names the target.

It lives in :mod:`nets` because every package may import :mod:`nets` (the runtime imports it
for inference, datagen and the training code build on it) while :mod:`nets` may import none of
them; it imports neither torch nor OMPL, so importing it costs nothing.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

__all__ = [
    "PlainWriter",
    "WriteError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "atomic_writer",
    "os_error_message",
]


def os_error_message(exc: OSError, path: str | os.PathLike[str] | None = None) -> str:
    """One line for a failed read or write: ``cannot write PATH: REASON`` style.

    Args:
        exc: the error (``No space left on device``, a short write, a permission error...).
        path: the file concerned, when ``exc`` does not name it (numpy's short-write errors
            carry no file name).

    Returns:
        ``"PATH: REASON"`` when a path is known, else the reason alone.
    """
    if isinstance(exc, WriteError) and path is None:
        return str(exc)
    name = path if path is not None else exc.filename
    reason = exc.strerror or str(exc) or type(exc).__name__
    if name is None:
        return reason
    return f"{os.fspath(name)}: {reason}"


class WriteError(OSError):
    """A write failed; ``str()`` is ``cannot write PATH: REASON`` (one line) and ``errno`` and
    ``filename`` are those of the underlying error, with ``filename`` the final target."""

    def __str__(self) -> str:
        return f"cannot write {self.filename}: {self.strerror}"


class PlainWriter:
    """An open file's ``write`` alone. ``np.save(PlainWriter(fh), ...)`` then writes through
    Python's file object instead of C stdio, so a full disk raises an ``OSError`` with its
    errno ("No space left on device") rather than numpy's "8 requested and 7 written"."""

    def __init__(self, fh: IO[bytes]) -> None:
        self.write = fh.write


def _default_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, make_parents: bool = False) -> Iterator[Path]:
    """A temporary file name beside ``path``; on a clean exit that file replaces ``path``.

    For writers that want a file name rather than an open file (an ONNX exporter, a checker
    that reads the file back before it may be published). Raise inside the block to discard it.

    Args:
        path: the file to write.
        make_parents: create ``path``'s missing folders first.

    Yields:
        The temporary file's path (the file exists, empty).
    """
    path = Path(path)
    if make_parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except WriteError:
        raise
    except OSError as exc:
        raise WriteError(exc.errno, exc.strerror or str(exc), os.fspath(path)) from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, _default_mode())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            reason = exc.strerror or str(exc) or type(exc).__name__
            if exc.errno is None:  # numpy's short writes: "8 requested and 7 written"
                reason += " (a short write: is the disk full?)"
            raise WriteError(exc.errno, reason, os.fspath(path)) from None
        raise


@contextlib.contextmanager
def atomic_writer(
    path: str | os.PathLike[str], *, make_parents: bool = False
) -> Iterator[IO[bytes]]:
    """Open a temporary binary file beside ``path``; on a clean exit it replaces ``path``.

    The content is flushed and ``fsync``-ed before the rename.

    Args:
        path: the file to write.
        make_parents: create ``path``'s missing folders first.

    Yields:
        The open temporary file (binary); write the whole content to it.
    """
    with atomic_path(path, make_parents=make_parents) as tmp, open(tmp, "wb") as fh:
        yield fh
        fh.flush()
        os.fsync(fh.fileno())


def atomic_write_bytes(
    path: str | os.PathLike[str], data: bytes, *, make_parents: bool = False
) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring).

    Returns:
        ``path`` as a Path.
    """
    with atomic_writer(path, make_parents=make_parents) as fh:
        fh.write(data)
    return Path(path)


def atomic_write_text(
    path: str | os.PathLike[str], text: str, *, make_parents: bool = False
) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Returns:
        ``path`` as a Path.
    """
    return atomic_write_bytes(path, text.encode("utf-8"), make_parents=make_parents)


def atomic_write_json(
    path: str | os.PathLike[str], obj: Any, *, make_parents: bool = False
) -> Path:
    """Write ``obj`` as JSON (2-space indent, sorted keys, final newline) atomically.

    Returns:
        ``path`` as a Path.
    """
    text = json.dumps(obj, indent=2, sort_keys=True) + "\n"
    return atomic_write_text(path, text, make_parents=make_parents)
