from __future__ import annotations

import math

import numpy as np
import pytest

from lwplan_ompl import OccupancyGrid, SegmentChecker, segments
from tests.conftest import dense_segment_hits


def _random_grid(rng, h=40, w=50, density=0.15):
    free = rng.random((h, w)) > density
    return OccupancyGrid(free, resolution=0.5, origin=(1.0, -2.0))


def test_segments_agree_with_dense_reference():
    rng = np.random.default_rng(1)
    grid = _random_grid(rng)
    chk = SegmentChecker(grid)
    misses = 0
    extra = 0
    n = 3000
    for _ in range(n):
        # endpoints in cell coordinates, then to world; mix of short and long segments
        p = rng.uniform([0, 0], [grid.width, grid.height])
        q = p + rng.normal(0, rng.choice([1.0, 4.0, 20.0]), 2)
        q = np.clip(q, 0, [grid.width - 1e-9, grid.height - 1e-9])
        ref = dense_segment_hits(grid.free, p, q)
        wp = np.array(grid.origin) + p * grid.resolution
        wq = np.array(grid.origin) + q * grid.resolution
        ours = not chk.segment_free(wp[0], wp[1], wq[0], wq[1])
        if ref and not ours:
            misses += 1
        if ours and not ref:
            extra += 1
    assert misses == 0  # never lets a segment through an occupied cell
    assert extra <= n * 0.01  # only grazing cases that dense sampling steps over


def test_diagonal_squeeze_between_corner_touching_obstacles_is_blocked():
    free = np.ones((4, 4), bool)
    free[1, 2] = False
    free[2, 1] = False
    chk = SegmentChecker(OccupancyGrid(free))
    # passes exactly through the shared corner (2, 2) of the two obstacles
    assert not chk.segment_free(1.5, 2.5, 2.5, 1.5)
    # the main diagonal crosses the same corner point: blocked too
    assert not chk.segment_free(0.5, 0.5, 3.5, 3.5)
    # a diagonal through corners of free cells only is open
    assert chk.segment_free(2.5, 2.5, 3.5, 3.5)
    assert chk.segment_free(0.5, 3.5, 3.5, 3.5)


def test_first_hit_fraction_and_outside():
    free = np.ones((10, 10), bool)
    free[:, 5] = False
    chk = SegmentChecker(OccupancyGrid(free))
    t = chk.first_hit(0.5, 0.5, 9.5, 0.5)
    assert abs(t - 0.5) < 1e-9  # enters column 5 at x = 5
    assert chk.first_hit(0.5, 0.5, 20.0, 0.5) is not None
    assert chk.first_hit(1.5, 1.5, 3.5, 8.5) is None
    assert not chk.point_free(-0.1, 3) and not chk.point_free(5.5, 3) and chk.point_free(4.9, 3)


def test_segment_validator_counts_its_motions():
    import lwplan_ompl as L

    free = np.ones((60, 60), bool)
    free[:, 30] = False
    free[50:55, 30] = True
    grid = L.OccupancyGrid(free)
    ss = L.make_setup(grid, (5.5, 5.5), (55.5, 5.5))
    mv = L.segment_validator(ss.getSpaceInformation())
    assert mv is not None and mv.checked == 0 and np.isnan(mv.valid_fraction())
    ss.setPlanner(L.make_planner("RRT", ss.getSpaceInformation()))
    ss.solve(2.0)
    assert ss.haveExactSolutionPath()
    assert mv.checked > mv.invalid > 0  # the wall rejects some motions
    assert 0.0 < mv.valid_fraction() < 1.0
    mv.reset_counts()
    assert mv.checked == 0
    dubins = L.make_setup(grid, (5.5, 5.5), (55.5, 5.5), space="dubins")
    assert L.segment_validator(dubins.getSpaceInformation()) is None  # OMPL's discrete one


def _open_map(rng, h, w):
    """Open space with rectangular blocks and a sprinkle of single cells: long free stretches
    (where the walk jumps) next to walls (where it steps)."""
    free = np.ones((h, w), bool)
    for _ in range(int(rng.integers(3, 30))):
        r, c = rng.integers(0, h), rng.integers(0, w)
        free[r : r + rng.integers(1, 12), c : c + rng.integers(1, 12)] = False
    return free & (rng.random((h, w)) > rng.choice([0.0, 0.001, 0.01]))


@pytest.mark.slow
@pytest.mark.parametrize("bound_cells", [1 << 20, 600])  # the exact bound, then blocks
def test_jumps_give_the_step_walks_answer(monkeypatch, bound_cells):
    monkeypatch.setattr(segments, "EXACT_BOUND_CELLS", bound_cells)
    rng = np.random.default_rng(bound_cells)
    n = jumped = 0
    for _ in range(12):
        h, w = (int(v) for v in rng.integers(30, 260, 2))
        res = float(rng.choice([0.05, 0.5, 1.0]))
        grid = OccupancyGrid(_open_map(rng, h, w), resolution=res, origin=(1.5, -4.0))
        jumps, steps = SegmentChecker(grid, skip=True), SegmentChecker(grid, skip=False)
        assert (jumps._k > 1) == (h * w > bound_cells)
        for _ in range(1500):
            p = rng.uniform([0, 0], [w, h])
            q = p + rng.normal(0, rng.choice([3.0, 30.0, 200.0]), 2)
            if rng.random() < 0.6:  # else it may leave the map
                q = np.clip(q, 0, [w, h])  # some end exactly on the border
            if rng.random() < 0.3:  # through cell corners
                p, q = np.round(p * 2) / 2, np.round(q * 2) / 2
            a = np.array(grid.origin) + p * res
            b = np.array(grid.origin) + q * res
            got, want = jumps.first_hit(*a, *b), steps.first_hit(*a, *b)
            # the same cell; the fraction up to round-off (a jump computes the crossings anew)
            same = got is want or (None not in (got, want) and abs(got - want) < 1e-12)
            assert same, f"{(h, w)}: {p} -> {q}: jumps {got}, steps {want}"
            n += 1
            jumped += bool(np.hypot(*(q - p)) > 2 * segments.SKIP_CELLS)
    assert jumped > n // 3  # most segments were long enough to jump


def test_jumps_rest_on_the_clearance_bound():
    """With a bound that claims every cell is far from obstacles, the jumping walk passes a
    wall the step walk finds: the jumps are taken, and they are exactly as safe as the bound."""
    free = np.ones((40, 200), bool)
    free[:, 100] = False
    grid = OccupancyGrid(free)
    steps = SegmentChecker(grid, skip=False)
    jumps = SegmentChecker(grid, skip=True)
    for chk in (steps, jumps):  # enters the wall's column at x = 100
        assert math.isclose(chk.first_hit(10.5, 20.5, 190.5, 20.5), 89.5 / 180.0)
    lying = np.full(len(jumps._clear), 50.0, np.float32)
    jumps._clear = memoryview(lying)  # the start cell's "clearance" is shorter than the segment
    assert jumps.first_hit(10.5, 20.5, 190.5, 20.5) is None
    assert steps.first_hit(10.5, 20.5, 190.5, 20.5) is not None


def test_jumps_by_default_only_where_open_space_pays():
    corridors = np.ones((120, 120), bool)
    corridors[::5, :] = False  # 4-cell corridors: no cell is 6 cells from a wall
    corridors[:, 60] = True
    hall = np.ones((120, 120), bool)
    hall[40:45, 20:100] = False
    assert not SegmentChecker(OccupancyGrid(corridors)).skips
    assert SegmentChecker(OccupancyGrid(hall)).skips
    assert SegmentChecker(OccupancyGrid(corridors), skip=True).skips
    assert not SegmentChecker(OccupancyGrid(hall), skip=False).skips
