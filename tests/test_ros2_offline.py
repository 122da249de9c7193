"""The ROS 2 node's ROS-free parts: nav2's cell rules, snapshots, parameters, queries.

These run without ROS installed (no rclpy import): a map's fields go to the same checks the
node applies to each message (:func:`make_snapshot`), and planning goes through the real OMPL
and the shipped model.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lwplan_ompl import LwplanError
from lwplan_ompl.ros2 import DEMO_MAP
from lwplan_ompl.ros2.occupancy import (
    MapSnapshot,
    free_cells,
    is_identity_rotation,
    make_snapshot,
    map_file_values,
)
from lwplan_ompl.ros2.params import NodeConfig, config_from_values
from lwplan_ompl.ros2.query import densify, goal_within_tolerance, headings, range_cells, run_query

ROOT = Path(__file__).resolve().parents[1]


def snap(values: np.ndarray, res=0.1, origin=(1.0, -2.0), q=(0.0, 0.0, 0.0, 1.0), data=None):
    """A snapshot of int8 ``values`` in message order, with the node's checks."""
    h, w = values.shape
    cells = values.astype(np.int8).tobytes() if data is None else data
    return make_snapshot(w, h, res, origin, q, cells, "map", max_cells=100)


def test_cell_rules_as_nav2():
    v = np.array([[0, 1, 64, 65, 100, -1, 101, -2]], np.int8).view(np.uint8)
    assert free_cells(v, 65, False).tolist() == [[1, 1, 1, 0, 0, 0, 0, 0]]
    assert free_cells(v, 65, True).tolist() == [[1, 1, 1, 0, 0, 1, 0, 0]]
    assert free_cells(v, 1, False).tolist() == [[1, 0, 0, 0, 0, 0, 0, 0]]


def test_snapshot_keeps_message_row_order_and_origin():
    v = np.zeros((3, 4), np.int8)
    v[0, 1] = 100  # row 0 is the row at the origin: world y in [-2.0, -1.9)
    s = snap(v)
    g = s.grid(65, False, 0.0)
    assert g.shape == (3, 4) and g.origin == (1.0, -2.0) and g.resolution == 0.1
    assert not g.is_free(1.15, -1.95) and g.is_free(1.15, -1.85) and g.is_free(1.05, -1.95)
    assert s.grid(65, False, 0.0) is g  # converted once per setting


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"res": 0.0}, "resolution must be a positive number"),
        ({"res": math.nan}, "resolution must be a positive number"),
        ({"origin": (math.inf, 0.0)}, "origin (inf, 0.0) is not finite"),
        ({"q": (0.0, 0.0, math.sin(0.15), math.cos(0.15))}, "map origin is rotated (yaw 0.3 rad"),
        ({"q": (0.1, 0.0, 0.0, 0.995)}, "map origin is rotated"),
    ],
)
def test_snapshot_refuses(change, message):
    with pytest.raises(LwplanError) as exc:
        snap(np.zeros((3, 4), np.int8), **change)
    assert message in str(exc.value)


def test_snapshot_refuses_size_problems():
    with pytest.raises(LwplanError, match="map data has 11 cells, but width x height"):
        snap(np.zeros((3, 4), np.int8), data=bytes(11))
    with pytest.raises(LwplanError, match="more than max_cells = 100"):
        snap(np.zeros((20, 20), np.int8))
    with pytest.raises(LwplanError, match="need at least 2 x 2"):
        snap(np.zeros((1, 4), np.int8))


def test_rotations():
    assert is_identity_rotation(0, 0, 0, 1) and is_identity_rotation(0, 0, 0, -1)
    assert not is_identity_rotation(0, 0, 0, 0) and not is_identity_rotation(0, 0, 0.01, 1)
    with pytest.raises(LwplanError, match=r"yaw 1\.2 rad"):
        snap(np.zeros((3, 4), np.int8), q=(0.0, 0.0, math.sin(0.6), math.cos(0.6)))


def test_map_file_values_are_in_message_order():
    values, res, origin = map_file_values(DEMO_MAP)
    assert values.shape == (128, 128) and res == 0.05 and origin == (-3.2, -1.6, 0.0)
    # the unknown strip is at the top of the image: the last rows in message order (the
    # other unknown cells are the free ones of the four left columns)
    assert (values[-6:] == -1).all() and not (values[:-6, 4:] == -1).any()


def test_parameters():
    cfg = config_from_values({"time_limit": 1, "planner": "rrt*", "occupied_threshold": 50.0})
    assert cfg.time_limit == 1.0 and cfg.planner == "RRTstar" and cfg.occupied_threshold == 50
    for bad, text in [
        ({"time_limit": 0}, "time_limit must be > 0"),
        ({"time_limit": "1"}, "time_limit must be a number"),
        ({"guided": 1}, "guided must be true or false"),
        ({"space": "reedsshepp"}, "space 'reedsshepp'"),
        ({"occupied_threshold": 101}, "occupied_threshold must be in 1..100"),
        ({"model": "/nonexistent.onnx"}, "model /nonexistent.onnx: no such file"),
        ({"map_topic": " "}, "map_topic must not be empty"),
        ({"nosuch": 1}, "unknown parameter nosuch"),
    ]:
        with pytest.raises(LwplanError, match=text.replace("(", r"\(").replace("*", r"\*")):
            config_from_values(bad)


def test_range_zero_is_ompls_own_choice():
    """range 0 gives the step OMPL's self-configuration picks for an unset range."""
    from lwplan_ompl import make_planner, make_setup

    grid = MapSnapshot(np.zeros((40, 60), np.uint8), 0.1, (1.0, -2.0), "map").grid(65, False, 0)
    ss = make_setup(grid, (1.5, 0.0), (6.5, 0.0))
    p = make_planner("RRTstar", ss.getSpaceInformation(), range_cells=None)
    ss.setPlanner(p)
    ss.setup()
    assert range_cells(grid, NodeConfig()) * grid.resolution == pytest.approx(p.getRange())
    assert range_cells(grid, NodeConfig(range=0.5)) == pytest.approx(5.0)


def test_densify_and_headings():
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.35]])
    d = densify(xy, 0.1)
    assert len(d) == 1 + 10 + 4 and np.hypot(*np.diff(d, axis=0).T).max() <= 0.1 + 1e-12
    assert (d[[0, 10, -1]] == xy).all()
    yaw = headings(d, 0.5)
    assert yaw[0] == 0.0 and yaw[11] == pytest.approx(math.pi / 2) and yaw[-1] == 0.5


def test_goal_tolerance():
    v = np.zeros((40, 60), np.uint8)
    v[:, 29:31] = 100
    grid = MapSnapshot(v, 0.1, (1.0, -2.0), "map").grid(65, False, 0.0)
    assert goal_within_tolerance(grid, (1.5, 0.0), (3.0, 0.0), 0.2) == (3.0, 0.0)
    moved = goal_within_tolerance(grid, (1.5, 0.0), (4.0, 0.02), 0.2)
    assert moved == pytest.approx((3.85, 0.05))
    with pytest.raises(LwplanError, match="no free cell the start can reach within"):
        goal_within_tolerance(grid, (1.5, 0.0), (4.0, 0.02), 0.01)


def test_query_refusals_name_the_problem():
    v = np.zeros((40, 60), np.uint8)
    v[:, 29:31] = 100
    s = MapSnapshot(v, 0.1, (1.0, -2.0), "map")
    cfg = NodeConfig(guided=False, time_limit=0.05, robot_radius=0.2)
    for start, goal, text in [
        ((1.5, 0.0, math.nan), (2.5, 0.0, 0.0), "start pose .* is not finite"),
        ((3.8, 0.0, 0.0), (2.5, 0.0, 0.0), "within robot_radius 0.2 m"),
        ((1.5, 0.0, 0.0), (6.5, 0.0, 0.0), "different free components"),
        ((0.0, 0.0, 0.0), (2.5, 0.0, 0.0), "start .* is outside the map"),
    ]:
        with pytest.raises(LwplanError, match=text):
            run_query(s, start, goal, cfg)


@pytest.mark.parametrize("space", ["realvector", "se2"])
def test_a_query_does_not_wait_for_a_map_still_in_the_making(space, monkeypatch):
    """The answer goes out when planning ends: a map not ready by then is not waited for (no
    guidance to publish, inference time NaN, said so in the log line); a map that is ready
    is reported."""
    import threading

    from lwplan_ompl import GuidanceFuture, GuidanceMap
    from lwplan_ompl.ros2 import query
    from lwplan_ompl.ros2.node import inference_words

    v = np.zeros((40, 60), np.uint8)
    v[5:35, 29:31] = 100
    s = MapSnapshot(v, 0.1, (1.0, -2.0), "map")
    cfg = NodeConfig(guided=True, time_limit=0.05, space=space, planner="RRTstar")
    gate = threading.Event()
    made = []

    def slow_map(grid, start, goal, cfg):
        fut = GuidanceFuture(lambda: (gate.wait(30), GuidanceMap.uniform(grid))[1], grid)
        made.append(fut)
        return fut

    monkeypatch.setattr(query, "_guidance", slow_map)
    start, goal = (1.5, -1.5, 0.0), (6.5, -1.5, 0.0)
    try:
        q = run_query(s, start, goal, cfg)
        assert not made[0].done()  # answered without waiting
        assert q.guidance is None and math.isnan(q.result.inference_time_s)
        assert q.result.guided_samples == 0
        assert inference_words(q.result.inference_time_s).startswith("guidance not ready")
    finally:
        gate.set()
    made[0].result(30)

    def ready_map(grid, start, goal, cfg):
        fut = GuidanceFuture(lambda: GuidanceMap.uniform(grid), grid)
        fut.result(30)
        return fut

    monkeypatch.setattr(query, "_guidance", ready_map)
    q = run_query(s, start, goal, cfg)
    assert q.guidance is not None and q.result.inference_time_s >= 0.0
    assert inference_words(0.0125) == "inference 12.5 ms"


def test_importing_the_package_needs_no_ros():
    code = (
        "import sys\n"
        "sys.modules['rclpy'] = None\n"
        "import lwplan_ompl, lwplan_ompl.ros2.node, lwplan_ompl.ros2.publisher\n"
        "import lwplan_ompl.ros2.query, lwplan_ompl.ros2.roundtrip\n"
        "from lwplan_ompl.ros2.publisher import main\n"
        "sys.exit(main(['x.yaml']))\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lwplan-ros2-map: error: ROS 2 is not installed")
