"""Overlapped guidance from a process of its own: :class:`GuidanceWorker`.

:meth:`GuidanceMap.from_model_async` makes the map in a thread of the planning process. The
network's forward pass releases the interpreter lock, but the Python around it (resizing,
encoding, the route search of the repair, building the map's tables) needs the lock, and a
planner holds it for as long as it runs in C++: the wheel's bindings keep it through
``solve``, and cannot safely let it go (a planner made in Python looks up Python overrides on
its virtual calls), so the thread only moves while the planner calls back into Python. On a
64 x 64 map the route band, 1.2 ms on its own, came 7-9 ms into the run that way.

A worker has an interpreter of its own and does all of that work there: the route band first,
then the network's map with its repair. The planning process does nothing until a result is
on the pipe: the samplers look (a non-blocking poll) at their usual refresh, and take each map
over in the planning thread itself, so nothing waits for the lock. The band reaches the
samplers about 2 ms into the run on a 64 x 64 map, the network's map when it is ready.

Start one worker per process and keep it (it loads the model once; starting it costs about a
second, like the first forward pass)::

    with GuidanceWorker() as worker:
        for start, goal in queries:
            future = worker.submit(grid, start, goal)
            use_guidance(ss, future, planner=p)   # plans at once; the maps join when ready
            ss.solve(1.0)

The worker answers one request at a time: a new ``submit`` first waits for the previous
request's maps. A future's final map is what :meth:`GuidanceMap.from_model` returns (repaired
for its start and goal, so ``use_guidance`` does not repair it again); its early map is
:meth:`GuidanceMap.route`'s band.
"""

from __future__ import annotations

import contextlib
import json
import operator
import os
import socket
import subprocess
import sys
import threading
import time
import weakref
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from .errors import LwplanError
from .future import GuidanceFuture
from .grid import OccupancyGrid
from .guidance import GuidanceMap
from .repair import RepairConfig, task_cells

#: grids the worker keeps (a planner usually asks about one map many times)
_KEPT_GRIDS = 4
#: seconds between two looks at the pipe while a request is pending
POLL_EVERY = 2e-4
#: what a request may set besides the repair
_OPTIONS = ("input_size", "native", "tta")


#: byte alignment of the arrays in a map's memory file
_ALIGN = 64
#: anonymous memory files and descriptor passing (Linux); elsewhere maps go through the pipe
_MEMORY_FILES = hasattr(os, "memfd_create") and hasattr(socket, "send_fds")


def _send_map(conn: Connection, sock: socket.socket, kind: str, parts: dict) -> None:
    """Send a map's parts (:meth:`GuidanceMap._wire`): the values in the message, the arrays
    in one anonymous memory file whose descriptor follows the message over the socket. The
    planning process reads that file at memory speed instead of some 30 MB (a 2048 x 2048 map's
    arrays) through the pipe in its planning thread, and a file without a name is freed with
    its last descriptor: nothing is left behind, whoever exits first."""
    if not _MEMORY_FILES:  # no anonymous memory files here: through the pipe
        conn.send((kind, {"inline": parts}))
        return
    arrays = {k: v for k, v in parts.items() if isinstance(v, np.ndarray)}
    if parts.get("table") is not None:
        arrays["table.cells"], arrays["table.cum"] = parts["table"]
    layout, offset = {}, 0
    for k, a in arrays.items():
        layout[k] = (a.dtype.str, a.shape, offset)
        offset += -(-a.nbytes // _ALIGN) * _ALIGN
    meta = {k: v for k, v in parts.items() if k not in arrays and k != "table"}
    meta["arrays"] = layout
    meta["has_table"] = parts.get("table") is not None
    fd = os.memfd_create("lwplan-guidance", os.MFD_CLOEXEC)
    try:
        os.ftruncate(fd, max(offset, 1))
        for k, a in arrays.items():
            if a.nbytes:
                os.pwrite(fd, memoryview(np.ascontiguousarray(a)).cast("B"), layout[k][2])
        conn.send((kind, meta))
        socket.send_fds(sock, [b"m"], [fd])
    finally:
        os.close(fd)


def _recv_map(sock: socket.socket, meta: dict) -> dict:
    """The parts :func:`_send_map` sent, their arrays read from the file that follows the
    message into arrays of this process (a copy at memory speed: a mapping would hold a
    descriptor for as long as the map lives)."""
    if "inline" in meta:
        return meta["inline"]
    _, fds, _, _ = socket.recv_fds(sock, 1, 1)
    if len(fds) != 1:
        for fd in fds:
            os.close(fd)
        raise OSError("the guidance worker sent a map without its arrays")
    parts = {k: v for k, v in meta.items() if k not in ("arrays", "has_table")}
    try:
        for k, (dtype, shape, offset) in meta["arrays"].items():
            a = np.empty(shape, dtype)
            if a.nbytes and os.preadv(fds[0], [memoryview(a).cast("B")], offset) != a.nbytes:
                raise OSError("the guidance worker sent a map cut short")
            parts[k] = a
    finally:
        os.close(fds[0])
    parts["table"] = (
        (parts.pop("table.cells"), parts.pop("table.cum")) if meta["has_table"] else None
    )
    return parts


def _serve(conn, checkpoint, backend: str, device: str, threads: int) -> None:
    """The worker's loop: load the model, then answer requests until the pipe closes."""
    try:
        from .backends import load_runner

        load_runner(checkpoint, backend, device, threads=threads)
        if "torch" in sys.modules:  # the PyTorch backend (ONNX Runtime takes `threads` above)
            sys.modules["torch"].set_num_threads(threads)
    except Exception as exc:  # a bad model file: the parent raises it
        conn.send(("error", str(exc)))
        return
    sock = socket.socket(fileno=os.dup(conn.fileno()))  # the same socket, for descriptors
    conn.send(("ready", None))
    grids: dict[int, OccupancyGrid] = {}
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the parent went away
            return
        if msg is None:
            return
        token, grid_parts, start, goal, route_first, options = msg
        try:
            if grid_parts is not None:
                grids[token] = OccupancyGrid(*grid_parts)
                while len(grids) > _KEPT_GRIDS:
                    grids.pop(next(iter(grids)))
            grid = grids[token]
            if route_first:
                repair = options["repair"]
                cfg = repair if isinstance(repair, RepairConfig) else None
                band = GuidanceMap.route(grid, start, goal, cfg)
                try:
                    _send_map(conn, sock, "early", band._wire(with_prob=False))
                except OSError:  # the parent went away
                    return
            gm = GuidanceMap.from_model(
                grid, start, goal, checkpoint=checkpoint, device=device, backend=backend,
                **options,
            )  # fmt: skip
            reply = None
            parts = gm._wire()  # the sampling table made here, on the worker's core
        except LwplanError as exc:
            reply = ("error", str(exc))
        except Exception as exc:  # noqa: BLE001 - reported to the caller, one line
            reply = ("error", f"{type(exc).__name__}: {exc}")
        try:
            if reply is None:
                _send_map(conn, sock, "ok", parts)
            else:
                conn.send(reply)
        except OSError:
            return


class WorkerFuture(GuidanceFuture):
    """A :class:`GuidanceWorker` request's maps; polled, never waited for, by the samplers.

    ``done()`` and ``early`` read what the worker has sent so far (a non-blocking poll of the
    pipe) and build the maps in the calling thread. ``ready_at`` and ``early_at`` are when this
    process took the map over (the first poll that found it).
    """

    def __init__(self, worker: GuidanceWorker, grid: OccupancyGrid, task, repair, first: bool):
        self.grid = grid
        self.started_at = time.perf_counter()
        self.ready_at: float | None = None
        self.early_at: float | None = None
        self._early: GuidanceMap | None = None
        self._map: GuidanceMap | None = None
        self._error: BaseException | None = None
        self._worker = worker
        self._task = task
        self._cfg = repair if isinstance(repair, RepairConfig) else RepairConfig()
        self._repair = repair is not False
        self._expect_early = first
        self._lock = threading.Lock()
        self._next_poll = 0.0

    # ---------------------------------------------------------------- reading the pipe
    def _take(self, msg) -> None:
        now = time.perf_counter()
        start, goal = self._task[:2], self._task[2:]
        if msg[0] in ("early", "ok"):
            msg = (msg[0], _recv_map(self._worker._sock, msg[1]))
        if msg[0] == "early":
            gm = GuidanceMap._from_wire(msg[1], self.grid)
            gm._made_for(start, goal, self._cfg, RepairConfig())
            self._early, self.early_at = gm, now
            return
        if msg[0] == "ok":
            gm = GuidanceMap._from_wire(msg[1], self.grid)
            if self._repair:  # made for this task: use_guidance need not repair it
                gm._made_for(start, goal, self._cfg)
            self._map = gm
        else:
            self._error = LwplanError(msg[1])
        self.ready_at = now
        self._worker._finished(self)

    def _pump(self, timeout: float = 0.0) -> None:
        """Take over whatever the worker has sent (waiting up to ``timeout`` for the next).
        Without a timeout the pipe is looked at most every :data:`POLL_EVERY` seconds: the
        samplers ask every few draws, and a poll is a system call."""
        if self.ready_at is not None:
            return
        if timeout <= 0.0:
            now = time.perf_counter()
            if now < self._next_poll:
                return
            self._next_poll = now + POLL_EVERY
        if not self._lock.acquire(blocking=timeout > 0):
            return
        try:
            conn = self._worker._conn
            while self.ready_at is None and conn.poll(timeout):
                self._take(conn.recv())
                timeout = 0.0
        except (EOFError, OSError):
            self._error = LwplanError("the guidance worker stopped")
            self.ready_at = time.perf_counter()
            self._worker._finished(self)
        finally:
            self._lock.release()

    # ---------------------------------------------------------------- the future's interface
    def done(self) -> bool:
        self._pump()
        return self.ready_at is not None

    @property
    def early(self) -> GuidanceMap | None:
        if self._early is None and self._expect_early:
            self._pump()
        return self._early

    @property
    def error(self) -> BaseException | None:
        return self._error

    def result(self, timeout: float | None = None) -> GuidanceMap:
        end = None if timeout is None else time.perf_counter() + timeout
        while self.ready_at is None:
            left = 1.0 if end is None else end - time.perf_counter()
            if left <= 0:
                raise TimeoutError(f"guidance not ready within {timeout} s")
            self._pump(min(left, 1.0))
        if self._error is not None:
            raise self._error
        assert self._map is not None
        return self._map

    def __repr__(self) -> str:
        state = "ready" if self.ready_at is not None else "pending"
        return f"WorkerFuture({state}, grid={self.grid.height}x{self.grid.width})"


class GuidanceWorker:
    """A process that makes guidance maps (route band, then the network's) while this one plans.

    Args:
        checkpoint, backend, device: the network, as for :meth:`GuidanceMap.from_model`
            (checked when the worker starts: a bad model file raises here).
        threads: the network's CPU threads in the worker (1 leaves the other core of a
            2-core machine to the planner).

    Raises:
        LwplanError: the model cannot be loaded, or the worker did not start.
    """

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        backend: str = "auto",
        device: str = "cpu",
        threads: int = 1,
    ) -> None:
        try:
            n_threads = None if isinstance(threads, bool) else operator.index(threads)
        except TypeError:
            n_threads = None
        if n_threads is None or n_threads < 1:
            raise LwplanError(f"worker threads must be an integer >= 1, got {threads!r}")
        threads = n_threads
        # a fresh interpreter (not multiprocessing's spawn, which would run the caller's
        # unguarded main script again) talking over a socket pair
        ours, theirs = socket.socketpair()
        ckpt = None if checkpoint is None else str(Path(checkpoint).resolve())
        settings = json.dumps([ckpt, backend, device, int(threads)])
        env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "lwplan_ompl.worker", str(theirs.fileno()), settings],
            pass_fds=(theirs.fileno(),),
            stdin=subprocess.DEVNULL,
            env=env,
        )
        theirs.close()
        self._conn = Connection(ours.detach())
        self._sock = socket.socket(fileno=os.dup(self._conn.fileno()))  # maps' descriptors
        self._tokens: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._next_token = 0
        self._held: list[int] = []  # the tokens of the grids the worker keeps, oldest first
        self._current: WorkerFuture | None = None
        self._finalizer = weakref.finalize(self, _stop, self._conn, self._sock, self._proc)
        try:
            kind, detail = self._conn.recv()
        except (EOFError, OSError):
            self.close()
            raise LwplanError("the guidance worker exited before it was ready") from None
        if kind != "ready":
            self.close()
            raise LwplanError(detail)

    def submit(
        self,
        grid: OccupancyGrid,
        start: tuple[float, float],
        goal: tuple[float, float],
        repair: bool | RepairConfig = True,
        route_first: bool = True,
        **options,
    ) -> WorkerFuture:
        """Ask for the maps of one task; returns at once.

        Args:
            grid, start, goal: the task, as for :meth:`GuidanceMap.from_model`.
            repair: as for :meth:`GuidanceMap.from_model` (default on).
            route_first: hand over the route band (:meth:`GuidanceMap.route`) as the future's
                early map before the network's (only with the repair on).
            options: ``input_size``, ``native``, ``tta`` of :meth:`GuidanceMap.from_model`.

        Returns:
            A :class:`WorkerFuture` to hand to :func:`lwplan_ompl.use_guidance`; the maps'
            ``info.inference_time_s`` is the worker's own time to make each.

        Raises:
            LwplanError: start or goal off the map, in an obstacle or not connected to each
                other (checked here, before any work), an unknown option, a stopped worker.
        """
        if not self.alive:
            raise LwplanError("the guidance worker is not running")
        unknown = sorted(set(options) - set(_OPTIONS))
        if unknown:
            raise LwplanError(f"unknown guidance option(s): {', '.join(unknown)}")
        task_cells(grid, start, goal)
        if self._current is not None:  # one request at a time on the pipe
            with contextlib.suppress(LwplanError):
                self._current.result()
        task = (float(start[0]), float(start[1]), float(goal[0]), float(goal[1]))
        first = bool(route_first) and repair is not False
        token = self._tokens.get(grid)
        parts = None
        if token is None or token not in self._held:
            token = self._next_token = self._next_token + 1
            self._tokens[grid] = token
            self._held.append(token)  # the worker drops its oldest grid as this list does
            if len(self._held) > _KEPT_GRIDS:
                self._held.pop(0)
            parts = (grid.free, grid.resolution, grid.origin, grid.name, grid.y_up)
        fut = WorkerFuture(self, grid, task, repair, first)
        try:
            self._conn.send((token, parts, task[:2], task[2:], first, dict(options, repair=repair)))
        except OSError:
            raise LwplanError("the guidance worker stopped") from None
        self._current = fut
        return fut

    def _finished(self, fut: WorkerFuture) -> None:
        if self._current is fut:
            self._current = None

    @property
    def alive(self) -> bool:
        """The worker process is running."""
        return self._proc.poll() is None

    def close(self) -> None:
        """Stop the worker (also done at exit and when the object is collected)."""
        self._finalizer()

    def __enter__(self) -> GuidanceWorker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _stop(conn: Connection, sock: socket.socket, proc: subprocess.Popen) -> None:
    with contextlib.suppress(OSError):
        conn.send(None)
    try:
        proc.wait(2)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(2)
    conn.close()
    sock.close()


__all__ = ["GuidanceWorker", "WorkerFuture"]

if __name__ == "__main__":  # the worker process (started by GuidanceWorker)
    _ckpt, _backend, _device, _threads = json.loads(sys.argv[2])
    _serve(Connection(int(sys.argv[1])), _ckpt, _backend, _device, _threads)
