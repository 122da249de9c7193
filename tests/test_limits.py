"""Bounded resources: checkpoint configs, dataset sizes, and large maps (no timing here: the
figures are in benchmarks/large_map.py and benchmarks/results/large_map.json)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import lwplan_ompl as L
from datagen.job import MAX_SIZE, DatagenError, Params
from lwplan_ompl import segments
from nets.checkpoint import (
    MAX_PARAMETERS,
    CheckpointError,
    check_device,
    load_generator,
    save_checkpoint,
)
from nets.training.factory import define_G
from tests.conftest import dense_segment_hits


# ------------------------------------------------------------------------ checkpoints
@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    path = save_checkpoint(tmp_path_factory.mktemp("ck") / "g.pt", define_G("lwnet"))
    return path, torch.load(path, weights_only=True)


def _variant(tmp_path, stored, name, **change):
    data = {**stored[1], **change}
    torch.save(data, tmp_path / name)
    return tmp_path / name


@pytest.mark.parametrize(
    "config, message",
    [
        (
            {"encoder_channels": [9000, 9000, 9000, 9000]},
            r"outside the limits \(integers 0..2048\)",
        ),
        ({"encoder_blocks": [1, 2, 300, 1]}, r"encoder_blocks.*0..16"),
        ({"dilations": list(range(1, 21))}, r"20 entries"),
        ({"head_channels": 1.5}, r"head_channels=1.5 is outside"),
        ({"head_channels": True}, r"head_channels=True is outside"),
        ({"encoder_channels": [2048] * 4, "decoder_channels": [2048] * 4}, r"parameters"),
        ({"head_channels": 32}, r"head.*the architecture needs"),
    ],
)
def test_inflated_model_configs_are_refused_before_building(tmp_path, stored, config, message):
    cfg = {**stored[1]["model_config"], **config}
    path = _variant(tmp_path, stored, "bad.pt", model_config=cfg)
    with pytest.raises(CheckpointError, match=message) as info:
        load_generator(path)
    assert "\n" not in str(info.value)


def test_parameter_limit_is_above_the_unet_baseline():
    unet = define_G("unet")  # the 31 M-parameter baseline must stay loadable
    assert sum(p.numel() for p in unet.parameters()) < MAX_PARAMETERS


def test_state_dict_entries_must_be_tensors(tmp_path, stored):
    sd = dict(stored[1]["state_dict"])
    sd[next(iter(sd))] = [1, 2, 3]
    with pytest.raises(CheckpointError, match="is not a tensor"):
        load_generator(_variant(tmp_path, stored, "list.pt", state_dict=sd))


def test_good_checkpoint_still_loads(stored):
    model, info = load_generator(stored[0])
    assert info["model_name"] == "lwnet" and not model.training


def test_devices_are_checked():
    assert check_device("cpu").type == "cpu"
    with pytest.raises(CheckpointError, match="unknown device 'bogus'"):
        check_device("bogus")
    with pytest.raises(CheckpointError, match="not supported"):
        check_device("meta")
    if not torch.cuda.is_available():
        with pytest.raises(CheckpointError, match="CUDA"):
            check_device("cuda")
    with pytest.raises(CheckpointError, match="cuda:99"):
        check_device("cuda:99")


# ------------------------------------------------------------------------ dataset size
@pytest.mark.parametrize("size", [(MAX_SIZE + 1, 64), (100_000, 100_000), (64, 10**9)])
def test_datagen_size_cap(size):
    with pytest.raises(DatagenError, match=rf"--size {size[0]}x{size[1]} is too large"):
        Params(count=2, size=size).validate()
    Params(count=2, size=(64, 64)).validate()


# ------------------------------------------------------------------------ large maps
def test_coarse_clearance_bound_never_exceeds_the_exact_one(monkeypatch):
    rng = np.random.default_rng(3)
    free = rng.random((90, 70)) > 0.01
    grid = L.OccupancyGrid(free, resolution=0.5)
    exact = L.SegmentChecker(grid)
    assert exact._k == 1
    exact_bound = np.frombuffer(exact._clear, np.float32).reshape(grid.shape)
    for cells in (2000, 500, 100):
        monkeypatch.setattr(segments, "EXACT_BOUND_CELLS", cells)
        coarse = L.SegmentChecker(grid)
        k = coarse._k
        assert k == math.ceil(math.sqrt(90 * 70 / cells)) > 1
        bound = np.frombuffer(coarse._clear, np.float32).reshape(-1, coarse._wk)
        per_cell = bound.repeat(k, 0).repeat(k, 1)[:90, :70]
        assert (per_cell <= exact_bound + 1e-5).all()
        assert (per_cell > 0).any()  # the fast path is still taken somewhere


def test_coarse_checker_agrees_with_dense_reference(monkeypatch):
    monkeypatch.setattr(segments, "EXACT_BOUND_CELLS", 300)
    rng = np.random.default_rng(4)
    free = rng.random((60, 80)) > 0.02
    free[20:22, 10:70] = False
    grid = L.OccupancyGrid(free, resolution=0.25, origin=(-3.0, 2.0))
    chk = L.SegmentChecker(grid)
    assert chk._k > 1
    misses = 0
    for _ in range(3000):
        p = rng.uniform([0, 0], [grid.width, grid.height])
        q = np.clip(
            p + rng.normal(0, rng.choice([1.0, 5.0, 30.0]), 2),
            0,
            [grid.width - 1e-9, grid.height - 1e-9],
        )
        wp = np.array(grid.origin) + p * grid.resolution
        wq = np.array(grid.origin) + q * grid.resolution
        if dense_segment_hits(grid.free, p, q) and chk.segment_free(*wp, *wq):
            misses += 1
    assert misses == 0


def test_setup_on_a_map_above_the_exact_bound_size_plans(tmp_path):
    """A 1100 x 1000 ROS-style map (above EXACT_BOUND_CELLS): setup shares one checker, needs no
    distance transform of the whole map, and a guided plan solves."""
    free = np.ones((1100, 1000), bool)
    free[500:510, :900] = False
    grid = L.OccupancyGrid(free, resolution=0.05, origin=(-20.0, -30.0))
    start, goal = (-19.0, -29.0), (-19.0, 24.0)
    ss = L.make_setup(grid, start, goal)
    si = ss.getSpaceInformation()
    checker = si.getStateValidityChecker()
    assert checker.checker._k > 1
    assert "clearance_map" not in vars(grid)  # not computed by the setup
    prob = np.zeros(grid.shape, np.float32)
    prob[:, 900:] = 1.0  # the way round the wall's open end
    prob[:40, :] = prob[-40:, :] = 1.0
    stats = L.use_guidance(ss, L.GuidanceMap(prob, grid), bias_factor=0.9, seed=0, repair=False)
    ss.setPlanner(L.make_planner("RRT", si, guided=True, range_cells=40, resolution=0.05))
    L.seed_everything(0)
    assert ss.solve(10.0) and ss.haveExactSolutionPath()
    assert stats.guided_samples > 0
