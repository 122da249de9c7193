"""Overlapped guidance from a worker process, and the samplers' switch to an early map."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import lwplan_ompl as L
from lwplan_ompl import native as nat
from lwplan_ompl.future import GuidanceFuture
from lwplan_ompl.worker import GuidanceWorker, WorkerFuture

START, GOAL = (3.5, 3.5), (36.5, 36.5)


def _grid() -> L.OccupancyGrid:
    free = np.ones((40, 40), bool)
    free[8:32, 20] = False  # a wall to go round
    return L.OccupancyGrid(free)


@pytest.fixture(scope="module")
def worker():
    w = GuidanceWorker()
    yield w
    w.close()


def test_worker_maps_match_the_ones_made_here(worker):
    grid = _grid()
    fut = worker.submit(grid, START, GOAL)
    assert isinstance(fut, WorkerFuture)
    gm = fut.result(60)
    here = L.GuidanceMap.from_model(grid, START, GOAL)
    np.testing.assert_allclose(gm.prob, here.prob, atol=1e-5)
    assert np.array_equal(gm.band, here.band)
    assert gm.info.source == here.info.source and gm.info.band_added
    # made for this task: use_guidance does not repair it again
    assert gm.connected(START, GOAL) is gm
    early = fut.early
    assert early is not None and fut.early_at is not None and fut.early_at <= fut.ready_at
    assert early.info.source == "route"
    assert np.array_equal(early.band, L.GuidanceMap.route(grid, START, GOAL).band)


def _same_map(a: L.GuidanceMap, b: L.GuidanceMap) -> None:
    """Every attribute alike (arrays equal, the sampling tables too)."""
    a._table(), b._table()
    assert a.__dict__.keys() == b.__dict__.keys()
    for k, v in a.__dict__.items():
        w = b.__dict__[k]
        if k in ("grid", "_connected"):
            continue
        if k == "_table_memo":
            assert (v is None) == (w is None)
            if v is not None:
                assert all(np.array_equal(x, y) for x, y in zip(v, w, strict=True))
        elif isinstance(v, np.ndarray) or v is None:
            assert (v is None and w is None) or np.array_equal(v, w), k
        else:
            assert v == w, k


@pytest.mark.parametrize("kind", ["network", "route", "raw", "massless"])
def test_a_map_crosses_to_the_planning_process_whole(kind):
    # the worker sends a map with everything __init__ derives already made; rebuilt here it is
    # the same map, attribute for attribute (a new attribute not sent fails this test)
    grid = _grid()
    if kind == "network":
        gm = L.GuidanceMap.from_model(grid, START, GOAL)
    elif kind == "route":
        gm = L.GuidanceMap.route(grid, START, GOAL)
    elif kind == "raw":
        gm = L.GuidanceMap.from_model(grid, START, GOAL, repair=False)
    else:
        gm = L.GuidanceMap(np.zeros(grid.shape, np.float32), grid)
    back = L.GuidanceMap._from_wire(gm._wire(with_prob=kind != "route"), grid)
    _same_map(gm, back)
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    if kind == "massless":  # uniform draws, with the map's one warning
        with pytest.warns(RuntimeWarning, match="no mass"):
            assert np.array_equal(gm.sample(200, rng_a), back.sample(200, rng_b))
    else:
        assert np.array_equal(gm.sample(200, rng_a), back.sample(200, rng_b))


def test_maps_cross_in_memory_files_without_leaking_descriptors(worker):
    # each map's arrays come in an anonymous memory file whose descriptor is closed once it
    # is mapped: many requests leave the process with the descriptors it had
    import os

    grid = _grid()
    worker.submit(grid, START, GOAL).result(60)
    before = len(os.listdir("/proc/self/fd"))
    for _ in range(20):
        gm = worker.submit(grid, START, GOAL).result(60)
    assert len(os.listdir("/proc/self/fd")) == before
    gm.prob[0, 0] = 0.5  # the user's own copy: writable
    assert gm.prob[0, 0] == 0.5


def test_raw_maps_have_no_early_band(worker):
    grid = _grid()
    fut = worker.submit(grid, START, GOAL, repair=False)
    gm = fut.result(60)
    assert fut.early is None and not gm.info.band_added
    raw = L.GuidanceMap.from_model(grid, START, GOAL, repair=False)
    np.testing.assert_allclose(gm.prob, raw.prob, atol=1e-5)


def test_a_bad_task_is_refused_before_any_work(worker):
    grid = _grid()
    with pytest.raises(L.LwplanError, match="start .* inside an obstacle"):
        worker.submit(grid, (20.5, 20.5), GOAL)  # start inside the wall
    closed = _grid()
    closed.free[:, 20] = False  # the wall now cuts the map in two
    with pytest.raises(L.LwplanError, match="different free components"):
        worker.submit(closed, START, GOAL)
    assert worker.submit(grid, START, GOAL).result(60).info.band_added


def test_grids_beyond_the_ones_the_worker_keeps_are_sent_again(worker):
    grids = [_grid() for _ in range(6)]  # more than the worker keeps
    for grid in [*grids, grids[0], grids[3]]:
        assert worker.submit(grid, START, GOAL).result(60).grid is grid


def test_unknown_option_is_refused(worker):
    with pytest.raises(L.LwplanError, match="unknown guidance option"):
        worker.submit(_grid(), START, GOAL, checkpoint="x")


def test_a_worker_plans_beside_the_planner(worker):
    """One call guides a user's own setup with the worker's future; the run is solved and the
    samplers took at least the early map over."""
    grid = _grid()
    ss = L.make_setup(grid, START, GOAL)
    planner = L.og.RRTstar(ss.getSpaceInformation())
    fut = worker.submit(grid, START, GOAL)
    stats = L.use_guidance(ss, fut, planner=planner)
    ss.setPlanner(planner)
    ss.solve(0.5)
    assert ss.haveExactSolutionPath()
    assert stats.guided_samples > 0


def test_bad_model_fails_at_start(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(L.LwplanError) as info:
        GuidanceWorker(checkpoint=bad)
    assert "\n" not in str(info.value) and "bad.onnx" in str(info.value)


@pytest.mark.parametrize("threads", [0, "2", 1.5])
def test_bad_thread_count_is_one_line(threads):
    with pytest.raises(L.LwplanError, match="worker threads must be an integer >= 1"):
        GuidanceWorker(threads=threads)


def test_closed_worker_refuses_requests():
    w = GuidanceWorker()
    assert w.alive
    w.close()
    assert not w.alive
    with pytest.raises(L.LwplanError, match="not running"):
        w.submit(_grid(), START, GOAL)


# ------------------------------------------------------------------ early maps in the samplers
class _Staged(GuidanceFuture):
    """A future whose early and final maps the test hands over with two events."""

    def __init__(self, grid, early, final):
        self.show_early = threading.Event()
        self.release = threading.Event()
        self._early_map = early
        super().__init__(lambda: (self.release.wait(10), final)[1], grid)

    @property
    def early(self):
        return self._early_map if self.show_early.is_set() else None


def _cells(grid, rows, cols) -> L.GuidanceMap:
    prob = np.zeros(grid.shape, np.float32)
    prob[rows, cols] = 1.0
    return L.GuidanceMap(prob, grid)


def _draw(ss, sampler, n: int) -> np.ndarray:
    state = L.ob.State(ss.getStateSpace())
    out = np.empty((n, 2))
    for i in range(n):
        sampler.sampleUniform(state())
        out[i] = state[0], state[1]
    return out


@pytest.mark.parametrize(
    "native",
    [
        False,
        pytest.param(
            True, marks=pytest.mark.skipif(not nat.status().available, reason="no compiled part")
        ),
    ],
)
def test_samplers_take_the_early_map_then_the_final_one(native):
    grid = L.OccupancyGrid(np.ones((30, 30), bool))
    early = _cells(grid, slice(2, 4), slice(2, 4))
    final = _cells(grid, slice(25, 27), slice(25, 27))
    fut = _Staged(grid, early, final)
    ss = L.make_setup(grid, (1.5, 1.5), (28.5, 28.5))
    stats = L.use_guidance(ss, fut, 1.0, seed=0, repair=False, native=native)
    smp = ss.getStateSpace().allocStateSampler()
    _draw(ss, smp, 300)
    assert stats.guided_samples == 0  # nothing yet: uniform
    fut.show_early.set()
    _draw(ss, smp, 300)  # the switch comes at the next batch or refresh
    xy = _draw(ss, smp, 300)
    assert np.all((xy >= 2.0) & (xy < 4.0))  # bias 1: every draw on the early map
    assert stats.guidance_ready_at is None  # the final map is still to come
    fut.release.set()
    fut.result(10)
    _draw(ss, smp, 300)
    xy = _draw(ss, smp, 300)
    assert np.all((xy >= 25.0) & (xy < 27.0))
    assert stats.guidance is final and stats.guidance_ready_at is not None
