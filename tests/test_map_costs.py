"""What a guidance map costs to set up: nothing that is never used is built, and the time a map
reports is the time its making took.

On a 10,000 x 10,000 map every full-size array is 100 M cells (a pass of the CPU and 1-8 bytes
a cell), so these check the structure on small maps: the sampling table is made at the first
guided draw only, a boolean map takes the short path with the same result, and
``info.inference_time_s`` covers the whole ``from_model`` call.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from lwplan_ompl import GuidanceMap, OccupancyGrid, make_planner, make_setup, use_guidance
from lwplan_ompl import native as nat
from tests.conftest import cell_weights

START, GOAL = (1.25, 1.25), (18.75, 8.75)


def _grid() -> OccupancyGrid:
    free = np.ones((40, 80), bool)
    free[5:35, 40] = False
    return OccupancyGrid(free, resolution=0.25)


def _solve(gm: GuidanceMap, bias: float, native: bool) -> None:
    grid = gm.grid
    ss = make_setup(grid, START, GOAL, native=native)
    p = make_planner("RRTstar", ss.getSpaceInformation())
    use_guidance(ss, gm, bias, seed=0, repair=False, planner=p, native=native)
    ss.setPlanner(p)
    ss.solve(0.05)


@pytest.mark.parametrize(
    "native",
    [
        False,
        pytest.param(
            True,
            marks=pytest.mark.skipif(not nat.status().available, reason="no compiled part"),
        ),
    ],
)
def test_the_sampling_table_is_made_only_for_guided_draws(native: bool) -> None:
    never = GuidanceMap.uniform(_grid())
    _solve(never, 0.0, native)  # bias 0: an unguided run's counting sampler
    assert never._table_memo is None
    drawn = GuidanceMap.uniform(_grid())
    _solve(drawn, 0.9, native)
    assert drawn._table_memo is not None


def test_a_future_taken_at_bias_0_builds_no_table() -> None:
    # a sampler takes a future's map over when it arrives (the run's bookkeeping), but at
    # bias 0 it never draws from it: no table, as for a map that was ready from the start
    import threading

    from lwplan_ompl import GuidanceFuture

    for native in (False, True) if nat.status().available else (False,):
        made, gate = GuidanceMap.uniform(_grid()), threading.Event()
        fut = GuidanceFuture(lambda m=made, e=gate: (e.wait(30), m)[1], made.grid)
        ss = make_setup(made.grid, START, GOAL, native=native)
        p = make_planner("RRTstar", ss.getSpaceInformation())
        use_guidance(ss, fut, 0.0, seed=0, repair=False, planner=p, native=native)
        ss.setPlanner(p)
        gate.set()
        fut.result(timeout=30)  # arrives before the first draw: taken at the first refresh
        ss.solve(0.05)
        assert made._table_memo is None, native


def _weights_by_definition(prob, free, threshold, band, share):
    """The draw weights as the map's docstring defines them, written out plainly."""
    keep = (prob >= threshold if threshold > 0 else prob > 0) & free
    w = np.where(keep, prob, 0.0).astype(np.float64)
    if band is not None and (band & free).any():
        b = (band & free).astype(np.float64)
        s = share if w.sum() > 0 else 1.0
        w = s * b / b.sum() + ((1 - s) * w / w.sum() if w.sum() > 0 else 0.0)
    return w


@pytest.mark.parametrize("threshold", [0.0, 0.3])
@pytest.mark.parametrize("with_band", [False, True])
@pytest.mark.parametrize("share", [0.5, 1.0])
def test_support_and_table_follow_the_weights(threshold, with_band, share) -> None:
    grid = _grid()
    rng = np.random.default_rng(3)
    prob = rng.random(grid.shape).astype(np.float32)
    prob[rng.random(grid.shape) < 0.3] = 0.0
    prob[0, 0], prob[0, 1], prob[0, 2] = np.nan, np.inf, -np.inf
    band = np.zeros(grid.shape, bool)
    band[18:22, :] = True
    gm = GuidanceMap(
        prob, grid, threshold=threshold, band=band if with_band else None, route_share=share
    )
    clean = np.nan_to_num(prob, nan=0.0, posinf=1.0, neginf=0.0).clip(0, 1)
    assert np.array_equal(gm.prob, clean)
    want = _weights_by_definition(clean, grid.free, threshold, band if with_band else None, share)
    assert np.array_equal(gm.support, want > 0)
    got = cell_weights(gm)
    np.testing.assert_allclose(got / got.sum(), want / want.sum(), rtol=1e-5, atol=1e-9)


def test_a_boolean_map_is_the_same_as_its_zeros_and_ones() -> None:
    grid = _grid()
    mask = np.zeros(grid.shape, bool)
    mask[10:20, 10:70] = True
    band = np.zeros(grid.shape, bool)
    band[5, :] = True
    for kw in ({}, {"threshold": 0.0}, {"band": band}):
        a, b = GuidanceMap(mask, grid, **kw), GuidanceMap(mask.astype(np.float32), grid, **kw)
        assert a.prob.dtype == b.prob.dtype == np.float32
        assert np.array_equal(a.prob, b.prob) and np.array_equal(a.support, b.support)
        assert np.array_equal(cell_weights(a), cell_weights(b)) and a.is_uniform == b.is_uniform
    empty = GuidanceMap(np.zeros(grid.shape, bool), grid)
    assert empty.is_uniform and empty._table() is None


def test_inference_time_is_the_whole_call() -> None:
    """``info.inference_time_s`` is the wall time of ``from_model`` after the model is loaded
    (the network, the repair and the maps' own set-up), not only the forward pass: measured
    around the same call, the two agree."""
    free = np.ones((1500, 1500), bool)  # 2.25 M cells: the map's set-up is worth counting
    free[200:1300, 750] = False
    grid = OccupancyGrid(free, resolution=0.1)
    start, goal = (10.0, 75.0), (140.0, 75.0)
    GuidanceMap.from_model(grid, start, goal)  # loads the model (not part of a map's cost)
    t0 = time.perf_counter()
    gm = GuidanceMap.from_model(grid, start, goal)
    outside = time.perf_counter() - t0
    inside = gm.info.inference_time_s
    assert inside <= outside
    assert inside >= 0.8 * outside
    assert gm.info.repair_time_s < inside
