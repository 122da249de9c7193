"""Where the work of ``lwplan-datagen`` and ``lwplan-bench`` runs: local worker processes or a
Dask cluster, behind one call.

:func:`imap_unordered` runs a picklable, module-level function on a list of jobs and yields
``(job index, result)`` pairs as they finish:

* locally (``client=None``): in this process (``workers <= 1`` and not ``fresh``), or on a pool
  of ``spawn``-ed worker processes (``fresh``: a new process for every job, never this one);
* on a Dask cluster (``client``, see :func:`connect_dask`): each job is one Dask task; with
  ``fresh`` the Dask worker runs it in a new Python process of its own (:func:`run_fresh`), so
  that process-global state (OMPL's seed can be set only before its first random number) is
  as new as in a local fresh worker, and the results are the same.

Local workers and fresh processes never outlive the process that started them: each one
asks Linux for SIGKILL when its parent dies (:func:`nets.processes.die_with_parent`), so a
coordinator killed even with SIGKILL leaves nothing computing or writing behind. Linux sends
that signal when the parent *thread* ends, so every local worker is started by the thread
that iterates the jobs: fresh jobs each get a process of their own started from that thread,
with a pipe for the answer (no ``multiprocessing.Pool``, whose replacement workers are started
by a helper thread that ends when the pool closes: its parent-death signal then killed workers
that held the pool's queue locks, and the pool's clean-up waited for those locks for ever).

The module needs only the standard library (and :mod:`nets.processes`, which is standard
library too); ``distributed`` is imported when a cluster is used. It lives in ``datagen``
(the first tool that ran on a cluster) and imports nothing of it, so ``benchmarks`` may use it
without pulling the generator in.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from nets.processes import die_with_parent, interrupts_held

__all__ = ["SchedulerError", "connect_dask", "imap_unordered", "run_fresh"]

#: Seconds :func:`connect_dask` waits for a scheduler.
CONNECT_TIMEOUT_S = 10


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be used (missing package, bad or unreachable address)."""


def connect_dask(scheduler: Any) -> tuple[Any, bool]:
    """A ``distributed.Client`` for an address (or the given client).

    Args:
        scheduler: scheduler address such as ``tcp://host:8786``, or a ``Client``.

    Returns:
        ``(client, owned)``; close an owned client when done.

    Raises:
        SchedulerError: ``dask.distributed`` is missing, the address is malformed, or the
            scheduler cannot be reached within :data:`CONNECT_TIMEOUT_S` seconds.
    """
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - dask[distributed] is in the datagen/bench extras
        raise SchedulerError(
            "--scheduler needs dask.distributed (pip install 'dask[distributed]')"
        ) from None
    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        return Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s"), True
    except (OSError, TimeoutError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SchedulerError(f"cannot reach the Dask scheduler {scheduler}: {msg}") from None


def imap_unordered(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    *,
    workers: int = 1,
    client: Any = None,
    fresh: bool = False,
    initializer: Callable[..., None] | None = None,
    initargs: tuple = (),
    poll: Callable[[], None] | None = None,
    key: str = "job",
) -> Iterator[tuple[int, Any]]:
    """Run ``fn(job)`` for every job; yield ``(index in jobs, result)`` as each finishes.

    Args:
        fn: a picklable (module-level) function of one argument.
        jobs: its arguments (picklable).
        workers: local worker processes (ignored with ``client``); at most ``len(jobs)`` are
            started.
        client: a ``distributed.Client`` to run the jobs on, or None for local processes.
        fresh: every job in a new process (local: a spawned process per job; Dask: a subprocess
            of the Dask worker), never in this one.
        initializer: called as ``initializer(*initargs)`` in each worker process before its
            jobs (with ``fresh``, before each job); not called for jobs run in this process.
        initargs: its arguments (picklable; with ``client`` they must make sense on another
            machine).
        poll: called about every 0.2 s while waiting for a local pool, and after each result
            (progress reporting).
        key: prefix of the Dask task keys (they also carry this process's id and the time,
            so two runs never share a key).

    Raises:
        Whatever ``fn`` raised (the first failure; the other jobs are cancelled).
    """
    if not jobs:
        return
    if client is not None:
        yield from _iter_dask(fn, jobs, client, fresh, initializer, initargs, poll, key)
    elif workers <= 1 and not fresh:
        for i, job in enumerate(jobs):
            yield i, fn(job)
            if poll is not None:
                poll()
    elif fresh:
        yield from _iter_fresh(fn, jobs, workers, initializer, initargs, poll)
    else:
        yield from _iter_pool(fn, jobs, workers, initializer, initargs, poll)


def _indexed(args: tuple[Callable[[Any], Any], int, Any, int]) -> tuple[int, Any]:
    fn, i, job, parent_pid = args
    die_with_parent(parent_pid)  # from the job's start (see the module docstring)
    return i, fn(job)


def _iter_pool(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int,
    initializer: Callable[..., None] | None,
    initargs: tuple,
    poll: Callable[[], None] | None,
) -> Iterator[tuple[int, Any]]:
    ctx = mp.get_context("spawn")
    pool = None
    try:
        with interrupts_held():  # every worker started whole; a stop comes after, to the except
            pool = ctx.Pool(
                min(max(1, workers), len(jobs)),
                initializer=initializer,
                initargs=initargs,
            )
        pid = os.getpid()
        results = pool.imap_unordered(_indexed, [(fn, i, j, pid) for i, j in enumerate(jobs)], 1)
        for _ in range(len(jobs)):
            while True:
                try:
                    item = results.next(timeout=0.2)
                    break
                except mp.TimeoutError:
                    if poll is not None:
                        poll()
            yield item
            if poll is not None:
                poll()
        pool.close()
    except BaseException:
        if pool is not None:
            pool.terminate()
        raise
    finally:
        if pool is not None:
            pool.join()


def _iter_dask(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    client: Any,
    fresh: bool,
    initializer: Callable[..., None] | None,
    initargs: tuple,
    poll: Callable[[], None] | None,
    key: str,
) -> Iterator[tuple[int, Any]]:
    from distributed import as_completed

    stamp = f"{os.getpid()}-{time.time_ns()}"
    futures = []
    for i, job in enumerate(jobs):
        args = (fn, job, initializer, initargs) if fresh else (fn, job)
        futures.append(
            client.submit(
                run_fresh if fresh else _call, *args, pure=False, key=f"{key}-{i}-{stamp}"
            )
        )
    index = {fut.key: i for i, fut in enumerate(futures)}
    try:
        for fut in as_completed(futures):
            yield index[fut.key], fut.result()
            if poll is not None:
                poll()
    except BaseException:
        client.cancel(futures)
        raise


def _fresh_child(conn, fn, i, job, initializer, initargs, parent_pid) -> None:
    """One job in a fresh spawned process: its outcome (or exception) on ``conn``."""
    die_with_parent(parent_pid)
    try:
        if initializer is not None:
            initializer(*initargs)
        answer = (i, True, fn(job))
    except BaseException as exc:  # sent back to the parent, which raises it
        answer = (i, False, exc)
    try:
        conn.send(answer)
    except Exception as exc:  # an unpicklable result or exception
        conn.send((i, False, RuntimeError(f"job {i}: {type(exc).__name__}: {exc}")))
    finally:
        conn.close()


def _iter_fresh(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int,
    initializer: Callable[..., None] | None,
    initargs: tuple,
    poll: Callable[[], None] | None,
) -> Iterator[tuple[int, Any]]:
    """Each job in a new spawned process, at most ``workers`` at a time, all started from this
    thread (see the module docstring); the first failure stops the others."""
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    pid = os.getpid()
    todo = list(enumerate(jobs))[::-1]
    running: dict[Any, tuple[Any, int]] = {}  # answer pipe -> (process, job index)
    try:
        while todo or running:
            while todo and len(running) < max(1, workers):
                i, job = todo.pop()
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(
                    target=_fresh_child,
                    args=(send, fn, i, job, initializer, initargs, pid),
                    daemon=True,
                )
                with interrupts_held():  # started whole and known to the clean-up below
                    proc.start()
                    send.close()
                    running[recv] = (proc, i)
            ready = wait(list(running), timeout=0.2)
            if not ready:
                if poll is not None:
                    poll()
                continue
            for conn in ready:
                proc, i = running.pop(conn)
                try:
                    _, ok, value = conn.recv()
                except EOFError:
                    proc.join()
                    raise RuntimeError(
                        f"worker process of job {i} exited with code {proc.exitcode} "
                        "without a result"
                    ) from None
                finally:
                    conn.close()
                proc.join()
                if not ok:
                    raise value
                yield i, value
                if poll is not None:
                    poll()
    finally:
        for conn, (proc, _) in running.items():
            if proc.is_alive():
                proc.kill()
            proc.join()
            conn.close()


def _call(fn: Callable[[Any], Any], job: Any) -> Any:
    return fn(job)


# ------------------------------------------------------------------ a job in a fresh process
def run_fresh(
    fn: Callable[[Any], Any],
    job: Any,
    initializer: Callable[..., None] | None = None,
    initargs: tuple = (),
) -> Any:
    """``fn(job)`` in a new Python process (``python -m datagen.executor``); its result.

    Works inside daemonic processes (Dask workers), which ``multiprocessing`` may not fork
    from. The child gets ``(fn, job, initializer, initargs)`` pickled on stdin and sends its
    result (or exception) back on a private copy of stdout; what ``fn`` prints goes to stderr.

    Raises:
        What ``fn`` raised (as a ``RuntimeError`` with its traceback when that exception
        cannot be pickled), or ``RuntimeError`` when the child dies without an answer.
    """
    payload = pickle.dumps(
        (fn, job, initializer, initargs, os.getpid()), protocol=pickle.HIGHEST_PROTOCOL
    )
    proc = subprocess.run(
        [sys.executable, "-m", "datagen.executor"],
        input=payload,
        capture_output=True,
        check=False,
    )
    try:
        ok, value = pickle.loads(proc.stdout)
    except Exception:
        tail = proc.stderr.decode(errors="replace").strip().splitlines()[-5:]
        raise RuntimeError(
            f"worker process exited with code {proc.returncode} without a result: "
            + " | ".join(tail)
        ) from None
    if ok:
        return value
    raise value


def _child_main() -> None:
    """The fresh process of :func:`run_fresh`: one job, its pickled outcome on the saved
    stdout, then exit without interpreter finalisation (see the caller's initializer)."""
    out_fd = os.dup(1)
    os.dup2(2, 1)  # anything fn prints must not mix with the answer
    fn, job, initializer, initargs, parent_pid = pickle.loads(sys.stdin.buffer.read())
    die_with_parent(parent_pid)
    try:
        if initializer is not None:
            initializer(*initargs)
        answer = (True, fn(job))
    except BaseException as exc:  # sent back to the parent, which raises it
        answer = (False, exc)
    try:
        data = pickle.dumps(answer, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:
        text = "".join(traceback.format_exception(answer[1])) if not answer[0] else ""
        data = pickle.dumps((False, RuntimeError(f"unpicklable result or error: {text}")))
    with os.fdopen(out_fd, "wb") as f:
        f.write(data)
        f.flush()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    _child_main()
