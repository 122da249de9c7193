"""Process lifetime for the long-running tools: SIGTERM handled like Ctrl-C, and worker
processes that never outlive the process that started them.

* :func:`sigterm_as_interrupt`: inside it, SIGTERM raises ``KeyboardInterrupt`` in the main
  thread, so ``kill PID`` takes the path Ctrl-C takes (workers stopped, finished files kept,
  one line, exit code 130) instead of killing the process where it stands.
* :func:`interrupts_held`: around the start of worker processes, so that a stop cannot cut a
  start short (the half-started process would print a traceback).
* :func:`die_with_parent`: called first thing in a worker process, it asks Linux to send the
  worker SIGKILL when its parent goes away (``prctl(PR_SET_PDEATHSIG)`` through ``ctypes``),
  so a parent killed with SIGKILL leaves no worker computing and writing behind it. If the
  parent is already gone when it is called, the worker ends the same way at once (a spawned
  worker imports its modules before it can make the call, and does nothing else meanwhile).
  Elsewhere than on Linux it does nothing.
  Linux sends the signal when the parent *thread* ends, so workers are started by the
  thread that waits for them (:mod:`datagen.executor`).

It lives in :mod:`nets` for the reason :mod:`nets.fileio` does (every package may import it);
standard library only.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator

__all__ = ["die_with_parent", "interrupts_held", "loader_worker_init", "sigterm_as_interrupt"]

_PR_SET_PDEATHSIG = 1


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises ``KeyboardInterrupt`` (main thread only; elsewhere,
    and where signals cannot be set, the block runs unchanged). The old handler comes back
    on exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def interrupts_held() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM are held and delivered at its end (to the handlers
    in place before it). For starting worker processes: a ``spawn``-ed process whose start is
    cut short reads an empty pipe and prints a traceback of its own, which a stopped tool must
    not show. Main thread only (elsewhere, and where signals cannot be set, the block runs
    unchanged)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []

    def hold(signum: int, frame: object) -> None:
        came.append(signum)

    old = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        if came:
            signal.raise_signal(came[0])


def die_with_parent(parent_pid: int | None = None) -> None:
    """Have this process killed (SIGKILL) when its parent exits (Linux; elsewhere a no-op).

    Linux sends the signal when the parent *thread* that started this process ends; the
    tools start workers from their main thread or from a pool's long-lived helper threads,
    which end only when the pool does.

    Args:
        parent_pid: the pid the parent had when it started this process; if this process's
            parent is no longer that one (it died before this call, e.g. while a spawned
            worker was still importing its modules), this process kills itself with SIGKILL
            at once, as the signal would have. None: take the current parent.
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - no prctl in this libc
        return
    if parent_pid is not None and os.getppid() != parent_pid:
        os.kill(os.getpid(), signal.SIGKILL)  # the end the parent-death signal would give


#: What a worker's pipe to the main process raises when that process stops mid-talk.
_LOST_PARENT = (BrokenPipeError, ConnectionResetError, EOFError)


def _quiet_lost_parent(args) -> None:
    """Thread exception hook of a worker: a pipe to the main process that broke because that
    process stopped (Ctrl-C, SIGTERM) is not worth a traceback."""
    if not issubclass(args.exc_type, _LOST_PARENT):
        threading.__excepthook__(args)


def _quiet_lost_parent_sys(exc_type, exc, tb) -> None:
    """The same for ``sys.excepthook``: multiprocessing's handle-sharing thread catches its own
    errors and reports them through ``sys.excepthook``, not through the thread hook."""
    if not issubclass(exc_type, _LOST_PARENT):
        sys.__excepthook__(exc_type, exc, tb)


def loader_worker_init(worker_id: int) -> None:
    """``worker_init_fn`` of PyTorch ``DataLoader`` workers (training and evaluation).

    The worker dies with the main process, even when that one is killed with SIGKILL
    (:func:`die_with_parent`), and its helper threads (which hand batches' file descriptors
    to the main process over pipes) stay quiet when the main process stops while they talk.

    Args:
        worker_id: the loader's worker number (unused).
    """
    die_with_parent()
    threading.excepthook = _quiet_lost_parent
    sys.excepthook = _quiet_lost_parent_sys
