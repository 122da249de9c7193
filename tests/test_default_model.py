"""The shipped default model: it is in the package, small, loads safely and guides sensibly."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import lwplan_ompl as L
from lwplan_ompl import model as M
from nets.training.metrics import connected


def _simple_grid(h: int = 64, w: int = 96) -> L.OccupancyGrid:
    """An open room with a wall across the middle and one gap at the bottom."""
    free = np.ones((h, w), dtype=bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    free[: h - 16, w // 2 - 2 : w // 2 + 2] = False  # wall from the top, gap near the bottom
    return L.OccupancyGrid(free)


def test_default_model_is_shipped_small_and_lightweight() -> None:
    assert M.DEFAULT_MODEL.is_file(), "the default model must be committed"
    assert M.DEFAULT_MODEL.stat().st_size < 20 * 2**20
    net, info = M.load_model()
    assert info["input_kind"] == "dual"
    assert sum(p.numel() for p in net.parameters()) <= 4_420_000  # the paper's budget


@pytest.mark.parametrize(
    ("start", "goal"),
    [((8.5, 8.5), (88.5, 8.5)), ((8.5, 50.5), (88.5, 10.5))],
)
def test_default_guidance_connects_start_and_goal(start, goal) -> None:
    grid = _simple_grid()
    g = L.GuidanceMap.from_model(grid, start, goal, repair=False)  # the network's own map
    prob = g.prob
    assert prob.shape == grid.shape and prob.dtype == np.float32
    assert np.isfinite(prob).all() and prob.min() >= 0 and prob.max() <= 1
    region = prob >= 0.5
    assert connected(region, grid.world_to_cells_float(*start), grid.world_to_cells_float(*goal))
    # the guidance goes through the gap, not through the wall
    wall = ~grid.free
    assert prob[wall].mean() < 0.1
    gap = prob[64 - 15 : 63, 96 // 2 - 2 : 96 // 2 + 2]
    assert gap.max() >= 0.5
    assert g.info.source.startswith("model:") and g.info.inference_time_s > 0


@pytest.mark.slow
def test_plan_cli_uses_the_default_model(tmp_path) -> None:
    demo = L.__path__[0] + "/data/maps/demo_rooms.png"
    argv = ["plan", demo, "--start", "10", "10", "--goal", "118", "118", "--time", "2", "--json"]
    proc = subprocess.run(
        [sys.executable, "-m", "lwplan_ompl.cli", *argv], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["solved"]
    assert out["guided_samples"] > 0
    assert str(out["guidance"]).startswith("model:")


@pytest.mark.parametrize(("native", "expected"), [(True, (64, 96)), (False, (128, 128))])
def test_input_shape_is_recorded(native, expected) -> None:
    grid = _simple_grid()
    g = L.GuidanceMap.from_model(grid, (8.5, 8.5), (88.5, 8.5), native=native, repair=False)
    assert g.info.input_shape == expected and g.prob.shape == grid.shape
    big = L.OccupancyGrid(np.ones((300, 200), dtype=bool))
    g = L.GuidanceMap.from_model(big, (5, 5), (190, 290), native=native, input_size=128)
    assert g.info.input_shape == ((128, 96) if native else (128, 128))
