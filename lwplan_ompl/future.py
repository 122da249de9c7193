"""A guidance map being made in the background: :class:`GuidanceFuture` (overlapped inference;
:meth:`~lwplan_ompl.guidance.GuidanceMap.from_model_async` makes one)."""

from __future__ import annotations

import atexit
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from .grid import OccupancyGrid

if TYPE_CHECKING:
    from .guidance import GuidanceMap


class GuidanceFuture:
    """A guidance map being made in a background thread (overlapped inference).

    With OMPL's default range, unguided planners often reach a good path on a small map in less
    time than one forward pass of the network; a planner that waits for its guidance can then
    only lose. :func:`lwplan_ompl.use_guidance` accepts a future: its samplers draw uniformly
    (in short batches, counted as uniform) until the map is ready, then switch to it at their
    next batch, so guidance never costs waiting time; a run that ends before the map arrives
    simply never used it. The per-sample path of the samplers does not change.

    ONNX Runtime and PyTorch release the GIL while they compute, so the network runs on the
    second core while the planner works. The Python steps around the forward pass (resizing,
    encoding, the repair) need the GIL, which the planning thread (busy in Python callbacks)
    hands over only every ``sys.getswitchinterval()`` (5 ms by default): each hand-over then
    waits up to that long, and a 20 ms inference arrived after 50-90 ms in a probe. While a
    future is pending the switch interval is therefore lowered to ``switch_interval``
    (0.1 ms; the old value comes back when no future is pending), which brought the arrival
    back to the stand-alone inference time in the same probe.

    Results depend on when the map arrives, so runs are reproducible only in the "infer first"
    mode (pass the finished map instead).

    Args:
        make: the function that makes the map (runs in the thread).
        grid: the map the guidance will be on (the samplers need it before the guidance).
        switch_interval: the interpreter's thread switch interval while pending, seconds
            (None = leave it alone).

    Attributes:
        grid: the map.
        started_at: ``time.perf_counter()`` when the thread started.
        ready_at: ``time.perf_counter()`` when the map (or an error) was ready; None before.
    """

    _lock = threading.Lock()
    _pending = 0
    _saved_interval = 0.0
    #: futures whose thread still runs (see :func:`_finish_pending_at_exit`)
    _running: set = set()

    def __init__(
        self,
        make: Callable[[], GuidanceMap],
        grid: OccupancyGrid,
        switch_interval: float | None = 1e-4,
    ) -> None:
        self.grid = grid
        self.ready_at: float | None = None
        self._map: GuidanceMap | None = None
        self._error: BaseException | None = None
        self._event = threading.Event()
        self._fast = switch_interval is not None
        if self._fast:
            with GuidanceFuture._lock:
                if GuidanceFuture._pending == 0:
                    GuidanceFuture._saved_interval = sys.getswitchinterval()
                    sys.setswitchinterval(switch_interval)
                GuidanceFuture._pending += 1
        self.started_at = time.perf_counter()
        with GuidanceFuture._lock:
            GuidanceFuture._running.add(self)
        self._thread = threading.Thread(
            target=self._run, args=(make,), name="lwplan-guidance", daemon=True
        )
        self._thread.start()

    def _run(self, make: Callable[[], GuidanceMap]) -> None:
        try:
            self._map = make()
        except BaseException as exc:  # handed to result()
            self._error = exc
        finally:
            self.ready_at = time.perf_counter()
            if self._fast:
                with GuidanceFuture._lock:
                    GuidanceFuture._pending -= 1
                    if GuidanceFuture._pending == 0:
                        sys.setswitchinterval(GuidanceFuture._saved_interval)
            with GuidanceFuture._lock:
                GuidanceFuture._running.discard(self)
            self._event.set()

    def done(self) -> bool:
        """True once the map (or an error) is ready."""
        return self._event.is_set()

    @property
    def early(self) -> GuidanceMap | None:
        """A map to draw from while this one is pending, once it is ready (None: none).
        The samplers switch to it, then to the final map. A thread's future has none; a
        :class:`~lwplan_ompl.worker.GuidanceWorker`'s hands over the route band first."""
        return None

    def result(self, timeout: float | None = None) -> GuidanceMap:
        """Wait for the map (at most ``timeout`` seconds) and return it.

        Raises:
            TimeoutError: not ready within ``timeout``.
            LwplanError: (or any error) raised while making the map.
        """
        if not self._event.wait(timeout):
            raise TimeoutError(f"guidance not ready within {timeout} s")
        if self._error is not None:
            raise self._error
        assert self._map is not None
        return self._map

    @property
    def error(self) -> BaseException | None:
        """The error raised while making the map, if any (None before it is ready)."""
        return self._error

    def __repr__(self) -> str:
        state = "ready" if self.done() else "pending"
        return f"GuidanceFuture({state}, grid={self.grid.height}x{self.grid.width})"


@atexit.register
def _finish_pending_at_exit() -> None:
    """Let maps still in the making finish before the interpreter shuts down: nothing waits
    for them while planning (``plan`` returns at once), but a thread still inside the
    network's C++ code when the process tears itself down aborts it."""
    with GuidanceFuture._lock:
        running = list(GuidanceFuture._running)
    for fut in running:
        fut._thread.join(60.0)
