from __future__ import annotations

import numpy as np

from lwplan_ompl import OccupancyGrid, SegmentChecker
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
