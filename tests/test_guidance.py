from __future__ import annotations

import warnings

import numpy as np
import pytest

from lwplan_ompl import GuidanceMap, LwplanError, OccupancyGrid


def test_sampling_is_proportional_to_values_and_uniform_inside_cells():
    free = np.ones((4, 5), bool)
    grid = OccupancyGrid(free, resolution=2.0, origin=(10.0, 20.0))
    prob = np.zeros((4, 5), np.float32)
    prob[1, 2] = 1.0
    prob[3, 0] = 0.25
    gm = GuidanceMap(prob, grid)
    xy = gm.sample(40000, np.random.default_rng(0))
    rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
    share = np.mean((rows == 1) & (cols == 2))
    assert share == pytest.approx(0.8, abs=0.01)
    assert np.all(((rows == 1) & (cols == 2)) | ((rows == 3) & (cols == 0)))
    # continuous: uniform inside the cell, not at its centre
    inside = xy[(rows == 1) & (cols == 2)]
    fx = (inside[:, 0] - 10.0) / 2.0 - 2
    assert 0.0 <= fx.min() < 0.02 and 0.98 < fx.max() < 1.0
    assert abs(fx.mean() - 0.5) < 0.01


def test_threshold_and_obstacles_get_no_weight():
    free = np.ones((3, 3), bool)
    free[0, 0] = False
    grid = OccupancyGrid(free)
    prob = np.full((3, 3), 0.05, np.float32)  # below the default threshold of 0.1
    prob[0, 0] = 1.0  # on an obstacle
    prob[2, 2] = 0.5
    gm = GuidanceMap(prob, grid)
    xy = gm.sample(1000, np.random.default_rng(1))
    rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
    assert np.all((rows == 2) & (cols == 2))


@pytest.mark.parametrize("fill", [0.0, np.nan])
def test_no_mass_falls_back_to_uniform_with_one_warning(fill):
    grid = OccupancyGrid(np.ones((10, 10), bool))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gm = GuidanceMap(np.full((10, 10), fill, np.float32), grid)
        xy = gm.sample(5000, np.random.default_rng(2))
    assert gm.is_uniform
    assert len([w for w in caught if "no mass" in str(w.message)]) == 1
    assert xy[:, 0].min() < 0.5 and xy[:, 0].max() > 9.5
    assert abs(xy[:, 1].mean() - 5.0) < 0.3


def test_shape_mismatch_is_refused():
    grid = OccupancyGrid(np.ones((10, 10), bool))
    with pytest.raises(LwplanError, match="does not match"):
        GuidanceMap(np.ones((10, 11)), grid)


def test_sources_green_channel_and_npy(tmp_path):
    import cv2

    grid = OccupancyGrid(np.ones((6, 6), bool))
    img = np.full((6, 6, 3), 255, np.uint8)  # white: no guidance
    img[2, 3] = (0, 255, 0)  # pure green (BGR)
    img[4, 1] = (0, 0, 255)  # red goal mark: no guidance
    cv2.imwrite(str(tmp_path / "g.png"), img)
    gm = GuidanceMap.from_file(tmp_path / "g.png", grid)
    assert gm.prob[2, 3] == 1.0 and gm.prob.sum() == 1.0
    arr = np.zeros((6, 6), np.float32)
    arr[1, 1] = 0.7
    np.save(tmp_path / "g.npy", arr)
    gn = GuidanceMap.from_file(tmp_path / "g.npy", grid)
    assert gn.prob[1, 1] == pytest.approx(0.7)
    with pytest.raises(LwplanError, match="no such file"):
        GuidanceMap.from_file(tmp_path / "missing.png", grid)
    (tmp_path / "bad.png").write_bytes(b"xx")
    with pytest.raises(LwplanError, match="not a readable image"):
        GuidanceMap.from_file(tmp_path / "bad.png", grid)
