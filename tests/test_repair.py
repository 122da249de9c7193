"""Connected guidance (lwplan_ompl.repair, GuidanceMap.connected, use_guidance's repair)."""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
import pytest

import lwplan_ompl as L
from lwplan_ompl.repair import support_connects, taut_route


def _room_grid() -> L.OccupancyGrid:
    """60 x 60, a wall at column 30 with a gap at rows 45-50."""
    free = np.ones((60, 60), bool)
    free[:, 30] = False
    free[45:51, 30] = True
    return L.OccupancyGrid(free)


START, GOAL = (5.5, 10.5), (55.5, 10.5)


def _blobs(grid: L.OccupancyGrid) -> np.ndarray:
    """Two blobs, one around the start and one around the goal, not joined."""
    prob = np.zeros(grid.shape, np.float32)
    prob[2:20, 2:15] = 1.0
    prob[2:20, 45:58] = 1.0
    return prob


def _connected(gm: L.GuidanceMap) -> bool:
    s = gm.grid.world_to_cell(*START)
    g = gm.grid.world_to_cell(*GOAL)
    return support_connects(gm.support, s, g)


def test_two_blobs_get_repaired_and_connected():
    grid = _room_grid()
    raw = L.GuidanceMap(_blobs(grid), grid)
    assert not _connected(raw)
    rep = raw.connected(START, GOAL)
    assert rep is not raw and rep.info.repaired and rep.info.was_connected is False
    assert _connected(rep)
    assert rep.info.repair_time_s > 0
    assert rep.info.inference_time_s == pytest.approx(
        raw.info.inference_time_s + rep.info.repair_time_s
    )
    # the band goes through the wall's gap, the only way across
    assert rep.band[45:51, 30].any()
    # half of the draws go to the band (route_share 0.5; the blobs' draws add to its cells
    # inside them), a good share of them between the blobs, where the raw map had nothing
    xy = rep.sample(20000, np.random.default_rng(0))
    r, c = grid.world_to_cell(xy[:, 0], xy[:, 1])
    assert 0.5 < rep.band[r, c].mean() < 0.8
    between = rep.band & (_blobs(grid) == 0)
    assert between[r, c].mean() > 0.3
    # no guided draw falls outside the support
    assert rep.support[r, c].all()


def test_connected_map_is_left_alone_and_cached():
    grid = _room_grid()
    prob = _blobs(grid)
    prob[40:55, 2:58] = 1.0  # a region joining both blobs through the gap
    prob[:40, 13:20] = 1.0
    prob[:40, 43:50] = 1.0
    raw = L.GuidanceMap(prob, grid)
    assert _connected(raw)
    only_if_needed = L.RepairConfig(always=False)
    assert raw.connected(START, GOAL, only_if_needed) is raw
    assert not raw.info.band_added and raw.info.was_connected
    # by default the route band is added to connected maps too, and says they were connected
    banded = raw.connected(START, GOAL)
    assert banded is not raw and banded.info.band_added and banded.info.was_connected
    assert banded.info.repaired is True  # the read-only alias of band_added
    with pytest.raises(AttributeError):
        banded.info.repaired = False
    twice = L.GuidanceMap(_blobs(grid), grid)
    assert twice.connected(START, GOAL) is twice.connected(START, GOAL)


def test_repair_is_deterministic():
    grid = _room_grid()
    a = L.GuidanceMap(_blobs(grid), grid).connected(START, GOAL)
    b = L.GuidanceMap(_blobs(grid), grid).connected(START, GOAL)
    assert np.array_equal(a.band, b.band) and np.array_equal(a.prob, b.prob)


@pytest.mark.parametrize("where", ["obstacles", "pocket", "nothing"])
def test_mass_in_the_wrong_place_still_gives_a_connected_support(where):
    free = np.ones((60, 60), bool)
    free[:, 30] = False
    free[45:51, 30] = True
    free[5:15, 35:45] = False  # a closed box: its inside is an unreachable pocket
    free[7:13, 37:43] = True
    grid = L.OccupancyGrid(free)
    prob = np.zeros(grid.shape, np.float32)
    if where == "obstacles":
        prob[~free] = 1.0
    elif where == "pocket":
        prob[7:13, 37:43] = 1.0
    rep = L.GuidanceMap(prob, grid).connected(START, GOAL)
    assert rep.info.repaired and not rep.is_uniform
    assert _connected(rep)
    xy = rep.sample(5000, np.random.default_rng(1))
    r, c = grid.world_to_cell(xy[:, 0], xy[:, 1])
    reachable = grid.component_labels == grid.component_labels[grid.world_to_cell(*START)]
    assert reachable[r, c].all()  # nothing drawn in the pocket or on obstacles


def test_repair_never_paints_obstacles():
    rng = np.random.default_rng(3)
    free = rng.random((80, 80)) > 0.25
    free = cv2.morphologyEx(free.astype(np.uint8), cv2.MORPH_OPEN, np.ones((2, 2), np.uint8)) > 0
    grid = L.OccupancyGrid(free)
    lab = grid.component_labels
    big = np.bincount(lab.ravel())[1:].argmax() + 1
    cells = np.argwhere(lab == big)
    s, g = cells[0], cells[-1]
    start, goal = grid.cell_to_world(*s), grid.cell_to_world(*g)
    rep = L.GuidanceMap(np.zeros(grid.shape, np.float32), grid).connected(
        start, goal, L.RepairConfig(band_cells=5)
    )
    assert rep.info.repaired
    assert not (rep.band & ~free).any()
    assert not (rep.support & ~free).any()


def test_start_and_goal_in_different_components_is_one_line_error():
    free = np.ones((20, 20), bool)
    free[:, 10] = False
    grid = L.OccupancyGrid(free)
    gm = L.GuidanceMap(np.ones(grid.shape, np.float32), grid)
    with pytest.raises(L.LwplanError, match="different free components"):
        gm.connected((2.5, 2.5), (17.5, 2.5))


def test_large_map_route_uses_the_coarse_grid_and_stays_exact():
    # 400 x 400 with thin (1-cell) walls: the coarse grid sees through them, the full-res
    # corridor search must still find a valid route through the real gaps.
    free = np.ones((400, 400), bool)
    for col in (100, 200, 300):
        free[:, col] = False
        free[(col * 7) % 380 + 5, col] = True
    grid = L.OccupancyGrid(free)
    rep = L.GuidanceMap(np.zeros(grid.shape, np.float32), grid).connected(
        (5.5, 5.5), (395.5, 395.5)
    )
    assert rep.info.repaired
    s, g = grid.world_to_cell(5.5, 5.5), grid.world_to_cell(395.5, 395.5)
    assert support_connects(rep.support, s, g)
    assert not (rep.band & ~free).any()


def test_use_guidance_repairs_with_the_setups_start_and_goal():
    grid = _room_grid()
    raw = L.GuidanceMap(_blobs(grid), grid)
    ss = L.make_setup(grid, START, GOAL)
    stats = L.use_guidance(ss, raw, 0.9, seed=0)
    assert stats.guidance is not raw and stats.guidance.info.repaired
    stats_raw = L.use_guidance(ss, raw, 0.9, seed=0, repair=False)
    assert stats_raw.guidance is raw


def test_repair_lets_rrt_through_where_the_raw_map_traps_it():
    grid = _room_grid()
    raw = L.GuidanceMap(_blobs(grid), grid)
    counts = {}
    for repair in (False, True):
        n = []
        for seed in range(3):
            res = L.plan(
                grid,
                START,
                GOAL,
                planner="RRT",
                guidance=raw,
                bias_factor=0.9,
                time_limit=5.0,
                seed=seed,
                repair=repair,
            )
            assert res.solved
            n.append(res.samples)
        counts[repair] = float(np.median(n))
    assert counts[True] < counts[False]


def test_future_switches_the_sampler_when_ready():
    grid = _room_grid()
    release = __import__("threading").Event()

    def make():
        release.wait(10)
        return L.GuidanceMap(_blobs(grid), grid).connected(START, GOAL)

    fut = L.GuidanceFuture(make, grid)
    ss = L.make_setup(grid, START, GOAL)
    stats = L.use_guidance(ss, fut, 1.0, seed=0)
    sampler = ss.getSpaceInformation().allocStateSampler()
    state = L.ob.State(ss.getSpaceInformation().getStateSpace())
    for _ in range(500):
        sampler.sampleUniform(state())
    assert stats.samples == 500 and stats.guided_samples == 0  # not ready: all uniform
    release.set()
    fut.result(10)
    t0 = time.perf_counter()
    for _ in range(1000):
        sampler.sampleUniform(state())
    assert stats.guidance_ready_at is not None and stats.guidance_ready_at >= t0 - 1
    # after at most one short pending batch, every draw (bias 1) is guided
    assert stats.guided_samples >= 1000 - 64
    assert stats.guidance is fut.result()


def test_plan_does_not_wait_for_a_map_still_in_the_making():
    grid = _room_grid()
    gate = __import__("threading").Event()
    fut = L.GuidanceFuture(lambda: (gate.wait(30), L.GuidanceMap.uniform(grid))[1], grid)
    try:
        res = L.plan(grid, START, GOAL, planner="RRTstar", guidance=fut, time_limit=0.05)
        assert not fut.done()  # plan returned without waiting for the map
        assert math.isnan(res.inference_time_s) and res.guidance_ready_s is None
        assert res.guided_samples == 0 and res.to_json()["inference_time_s"] is None
    finally:
        gate.set()
    fut.result(30)
    # a map that is ready when planning ends reports what it cost, used or not
    res = L.plan(grid, START, GOAL, planner="RRTstar", guidance=fut, time_limit=0.05)
    assert res.inference_time_s >= 0.0


def test_failed_future_leaves_sampling_uniform_with_a_warning():
    grid = _room_grid()

    def make():
        raise L.LwplanError("model broke")

    fut = L.GuidanceFuture(make, grid)
    with pytest.raises(L.LwplanError):
        fut.result(5)
    ss = L.make_setup(grid, START, GOAL)
    stats = L.use_guidance(ss, fut, 0.9, seed=0)
    sampler = ss.getSpaceInformation().allocStateSampler()
    state = L.ob.State(ss.getSpaceInformation().getStateSpace())
    with pytest.warns(RuntimeWarning, match="model broke"):
        for _ in range(100):
            sampler.sampleUniform(state())
    assert stats.samples == 100 and stats.guided_samples == 0


def test_uniform_fallback_draws_count_as_uniform():
    grid = L.OccupancyGrid(np.ones((20, 20), bool))
    empty = L.GuidanceMap(np.zeros(grid.shape, np.float32), grid)
    ss = L.make_setup(grid, (2.5, 2.5), (17.5, 17.5))
    stats = L.use_guidance(ss, empty, 0.9, seed=0, repair=False)
    sampler = ss.getSpaceInformation().allocStateSampler()
    state = L.ob.State(ss.getSpaceInformation().getStateSpace())
    with pytest.warns(RuntimeWarning, match="no mass"):
        for _ in range(300):
            sampler.sampleUniform(state())
    assert stats.samples == 300 and stats.guided_samples == 0


def test_future_lowers_the_switch_interval_only_while_pending():
    import sys
    import threading

    grid = _room_grid()
    before = sys.getswitchinterval()
    go = threading.Event()
    fut = L.GuidanceFuture(lambda: (go.wait(10), L.GuidanceMap.uniform(grid))[1], grid)
    assert sys.getswitchinterval() < before
    go.set()
    fut.result(10)
    assert sys.getswitchinterval() == pytest.approx(before)


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["RRT", "RRTstar", "PRM"])
def test_guidance_in_an_unreachable_pocket_still_solves_every_run(planner):
    """Target: guidance placed in an unreachable pocket, bias 0.9, solves 100 %."""
    free = np.ones((64, 64), bool)
    free[:, 32] = False
    free[50:56, 32] = True
    free[5:17, 40:52] = False  # a closed box
    free[7:15, 42:50] = True  # its unreachable inside
    grid = L.OccupancyGrid(free)
    prob = np.zeros(grid.shape, np.float32)
    prob[7:15, 42:50] = 1.0  # all the guidance in the pocket
    gm = L.GuidanceMap(prob, grid)
    for seed in range(5):
        res = L.plan(
            grid,
            (5.5, 10.5),
            (60.5, 10.5),
            planner=planner,
            guidance=gm,
            bias_factor=0.9,
            time_limit=0.3,
            seed=seed,
        )
        assert res.solved and res.repaired


def test_large_maps_are_routed_on_blocks_without_a_full_grid_search():
    free = np.ones((1200, 1000), bool)
    for col in (300, 600):
        free[:, col : col + 2] = False
        free[900:960, col : col + 2] = True  # a 60-cell gap low in each wall
    grid = L.OccupancyGrid(free)
    cfg = L.RepairConfig(large_cells=500_000, large_side=200)  # 1.2 M cells: "large"
    rep = L.GuidanceMap(np.zeros(grid.shape, np.float32), grid).connected(
        (5.5, 5.5), (995.5, 5.5), cfg
    )
    assert rep.info.repaired
    s, g = grid.world_to_cell(5.5, 5.5), grid.world_to_cell(995.5, 5.5)
    assert support_connects(rep.support, s, g)
    assert not (rep.band & ~free).any()
    assert rep.band[900:960, 300:302].any() and rep.band[900:960, 600:602].any()


def test_large_map_whose_passage_is_narrower_than_a_block_gets_no_band_and_a_warning():
    free = np.ones((1200, 1000), bool)
    free[:, 500:502] = False
    free[600:602, 500:502] = True  # a 2-cell gap: closed on 5-cell blocks
    grid = L.OccupancyGrid(free)
    cfg = L.RepairConfig(large_cells=500_000, large_side=200)
    with pytest.warns(RuntimeWarning, match="no route"):
        rep = L.GuidanceMap(np.zeros(grid.shape, np.float32), grid).connected(
            (5.5, 5.5), (995.5, 5.5), cfg
        )
    assert not rep.info.repaired
    # a map whose own region joins start and goal needs no band: no warning then
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        ok = L.GuidanceMap(np.ones(grid.shape, np.float32), grid).connected(
            (5.5, 5.5), (995.5, 5.5), cfg
        )
    assert ok.info.was_connected and not ok.info.repaired


def test_repaired_maps_are_freed_without_the_cycle_collector():
    """The repair memo never holds a map itself: a repaired map (and one that needed nothing)
    is freed as soon as the last reference goes, not when Python's cyclic GC gets round to it
    (large arrays do not prompt it, so memory piled up run by run)."""
    import gc
    import weakref

    import lwplan_ompl as L

    grid = L.OccupancyGrid(np.ones((40, 40), bool))
    prob = np.zeros(grid.shape, np.float32)
    prob[:10] = 1.0
    s, g = (2.5, 2.5), (37.5, 37.5)
    was = gc.isenabled()
    gc.disable()
    try:
        repaired = L.GuidanceMap.from_array(prob, grid, s, g)
        assert repaired.info.repaired
        assert repaired.connected(s, g) is repaired  # the memo still answers
        ref = weakref.ref(repaired)
        del repaired
        assert ref() is None
        whole = L.GuidanceMap(np.ones(grid.shape, np.float32), grid)
        quiet = whole.connected(s, g, L.RepairConfig(always=False))
        assert quiet is whole and whole.connected(s, g, L.RepairConfig(always=False)) is whole
        ref = weakref.ref(whole)
        del whole, quiet
        assert ref() is None
    finally:
        if was:
            gc.enable()


def _polyline_free(grid: L.OccupancyGrid, corners: np.ndarray) -> bool:
    """Every segment longer than one grid step is collision-free (a diagonal step of the
    route past a corner is kept as it is)."""
    checker = L.SegmentChecker(grid)
    pts = [grid.cell_to_world(int(r), int(c)) for r, c in corners]
    long_ = np.abs(np.diff(corners, axis=0)).max(axis=1) > 1
    segs = [(a, b) for (a, b), k in zip(zip(pts, pts[1:], strict=False), long_, strict=True) if k]
    return all(checker.segment_free(*a, *b) for a, b in segs)


def _route(grid: L.OccupancyGrid, prob: np.ndarray, start, goal) -> np.ndarray:
    from lwplan_ompl.repair import find_route

    s, g = grid.world_to_cell(*start), grid.world_to_cell(*goal)
    return find_route(prob, grid.free, s, g, L.RepairConfig())


def test_taut_route_is_one_segment_in_open_space():
    grid = L.OccupancyGrid(np.ones((60, 60), bool))
    start, goal = (3.5, 4.5), (55.5, 31.5)  # a slope no 8-connected route follows
    route = _route(grid, np.zeros(grid.shape, np.float32), start, goal)
    assert len(route) > 40
    corners = taut_route(route, grid)
    assert corners.tolist() == [route[0].tolist(), route[-1].tolist()]


def test_taut_route_bends_only_where_it_must_and_stays_free():
    grid = _room_grid()
    route = _route(grid, np.zeros(grid.shape, np.float32), START, GOAL)
    corners = taut_route(route, grid)
    assert corners[0].tolist() == route[0].tolist() and corners[-1].tolist() == route[-1].tolist()
    assert 3 <= len(corners) <= 5  # start, round the gap's corner (cell centres), goal
    assert _polyline_free(grid, corners)
    length = np.linalg.norm(np.diff(corners, axis=0), axis=1).sum()
    steps = np.linalg.norm(np.diff(route, axis=0), axis=1).sum()
    assert length < steps - 1.0  # shorter than the grid route
    # it passes through the gap (rows 45-50 of the wall at column 30)
    inter = [
        a + (b - a) * (30 - a[1]) / (b[1] - a[1])
        for a, b in zip(corners[:-1], corners[1:], strict=True)
        if (a[1] - 30) * (b[1] - 30) <= 0 and a[1] != b[1]
    ]
    assert inter and all(44.0 <= p[0] <= 51.0 for p in inter)


def test_taut_band_keeps_the_routes_way_round():
    """Guidance over the top of a block: the taut band goes over the top too, though the way
    under it is as short."""
    free = np.ones((60, 60), bool)
    free[20:40, 20:40] = False
    grid = L.OccupancyGrid(free)
    start, goal = (5.5, 30.5), (54.5, 30.5)
    prob = np.zeros(grid.shape, np.float32)
    prob[2:22, :] = 1.0  # rows above the block
    s, g = grid.world_to_cell(*start), grid.world_to_cell(*goal)
    rep = L.GuidanceMap(prob, grid).connected(start, goal, L.RepairConfig(taut=True))
    assert rep.info.repaired and support_connects(rep.band, s, g)
    assert not (rep.band & ~free).any()
    band_rows = np.argwhere(rep.band)[:, 0]
    cols = np.argwhere(rep.band)[:, 1]
    assert band_rows[(cols >= 20) & (cols < 40)].max() < 20  # never below the block's top
    plain = L.GuidanceMap(prob, grid).connected(start, goal, L.RepairConfig(taut=False))
    assert rep.band.sum() < plain.band.sum()  # the straight sides are shorter than the grid's
