"""nets.resize: native-resolution and fixed-square network inputs, and the way back."""

from __future__ import annotations

import numpy as np
import pytest

from nets.resize import network_shape, prepare_input, restore_output, to_network_grid


@pytest.mark.parametrize(
    ("shape", "size", "native", "expected"),
    [
        ((64, 100), 128, True, (64, 112, 64, 100)),  # kept, padded to multiples of 16
        ((128, 128), 128, True, (128, 128, 128, 128)),
        ((201, 201), 256, True, (208, 208, 201, 201)),
        ((201, 201), 128, True, (128, 128, 128, 128)),  # larger than the limit: shrunk
        ((300, 120), 128, True, (128, 64, 128, 51)),  # aspect kept, width padded
        ((64, 100), 128, False, (128, 128, 82, 128)),  # fixed: enlarged onto the square
        ((300, 120), 128, False, (128, 128, 128, 51)),
    ],
)
def test_network_shape(shape, size, native, expected) -> None:
    assert network_shape(shape, size, native) == expected


def test_native_keeps_small_maps_cell_for_cell() -> None:
    rng = np.random.default_rng(0)
    free = rng.random((50, 70)) > 0.3
    canvas, sx, sy, nh, nw = to_network_grid(free, 128, native=True)
    assert canvas.shape == (64, 80) and (sx, sy, nh, nw) == (1.0, 1.0, 50, 70)
    assert np.array_equal(canvas[:50, :70], free)
    assert not canvas[50:].any() and not canvas[:, 70:].any()  # padding is obstacle
    fixed = to_network_grid(free, 128)[0]
    assert fixed.shape == (128, 128) and not np.array_equal(fixed[:50, :70], free)


def test_prepare_and_restore_native_round_trip() -> None:
    free = np.ones((40, 90), dtype=bool)
    free[10:30, 40:45] = False
    inp = prepare_input(free, (5.5, 20.0), (80.0, 20.0), 128, native=True)
    assert inp.x.shape == (1, 2, 48, 96) and (inp.nh, inp.nw) == (40, 90)
    assert np.array_equal(inp.x[0, 0, :40, :90] > 0.5, free)
    # a fake network output: a ramp over the canvas comes back cropped, not resampled
    ramp = np.arange(48 * 96, dtype=np.float32).reshape(1, 1, 48, 96) / (48 * 96)
    out = restore_output(ramp, inp)
    assert out.shape == (40, 90)
    assert np.allclose(out, ramp[0, 0, :40, :90])


def test_points_scale_with_the_map() -> None:
    free = np.ones((256, 256), dtype=bool)
    start, goal = (20.0, 30.0), (200.0, 220.0)
    shrunk = prepare_input(free, start, goal, 128, native=True)
    kept = prepare_input(free, start, goal, 256, native=True)
    pts_shrunk = np.argwhere(shrunk.x[0, 1] > 0.5).mean(axis=0)
    pts_kept = np.argwhere(kept.x[0, 1] > 0.5).mean(axis=0)
    assert np.allclose(pts_kept, 2 * pts_shrunk, atol=2.0)


def test_bad_sizes_are_refused() -> None:
    with pytest.raises(ValueError, match="multiple of 16"):
        prepare_input(np.ones((10, 10)), (1, 1), (8, 8), 100, native=True)
