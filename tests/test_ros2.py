"""The ROS 2 planner node against real rclpy over Fast DDS, on localhost only.

One node (``python -m lwplan_ompl.ros2``) runs in a subprocess for the whole module; the test
process is its client: it publishes maps (transient local, as map_server), calls GetPlan,
changes parameters over the parameter services and reads the node's log. DDS stays on this
host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_LOCALHOST_ONLY=1``) in a domain of
its own (``ROS_DOMAIN_ID`` from the pid), set before rclpy initialises in either process.
No assertion depends on how long anything takes; every wait is bounded.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid as GridMsg  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from nav_msgs.srv import GetPlan  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from lwplan_ompl.ros2 import DEMO_MAP, EXAMPLE_PARAMS  # noqa: E402
from lwplan_ompl.ros2.occupancy import map_file_values, occupancy_msg  # noqa: E402
from lwplan_ompl.ros2.publisher import map_qos  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WAIT_S = 30.0  # upper bound of every wait (a busy 2-core machine), never a timing check


def ros_env(tmp: Path) -> dict[str, str]:
    """Localhost-only DDS in a domain of this test run's own."""
    return {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_LOCALHOST_ONLY": "1",
        "ROS_DOMAIN_ID": str(1 + os.getpid() % 100),
        "ROS_LOG_DIR": str(tmp / "roslog"),
        "RCUTILS_LOGGING_BUFFERED_STREAM": "0",
        "RCUTILS_COLORIZED_OUTPUT": "0",
        "OMP_NUM_THREADS": "1",
    }


class NodeProcess:
    """A ROS process started for the tests, its stderr in a file, ended by its pid."""

    def __init__(self, argv: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        self._fh = open(log, "w")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(
            [sys.executable, *argv],
            cwd=ROOT,
            env={**os.environ, **env},
            stdout=self._fh,
            stderr=subprocess.STDOUT,
        )

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def wait_log(self, pattern: str, start: int = 0) -> re.Match:
        """The first match of ``pattern`` in the log after character ``start``."""
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            m = re.compile(pattern).search(self.text(), start)
            if m:
                return m
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        raise AssertionError(f"no log line /{pattern}/; log:\n{self.text()[-3000:]}")

    def stop(self, sig: int = signal.SIGTERM) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(WAIT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._fh.close()
        return self.proc.returncode


class Client:
    """The test side: a node in its own rclpy context with a map publisher, a GetPlan client
    and a parameter client."""

    def __init__(self, env: dict[str, str]) -> None:
        self._saved = {k: os.environ.get(k) for k in env}
        os.environ.update(env)  # read by rcl when the context initialises
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("lwplan_test_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.map_pub = self.node.create_publisher(GridMsg, "/map", map_qos())
        self.plan_client = self.node.create_client(GetPlan, "make_plan")
        self.params = AsyncParameterClient(self.node, "lwplan_planner")
        self.paths: list[PathMsg] = []
        self.node.create_subscription(PathMsg, "plan", self.paths.append, map_qos())
        self.guidance: list[GridMsg] = []
        self.node.create_subscription(GridMsg, "guidance_map", self.guidance.append, map_qos())

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

    def wait(self, future):
        self.executor.spin_until_future_complete(future, timeout_sec=WAIT_S)
        assert future.done(), "no answer within the bound"
        return future.result()

    def spin_until(self, predicate) -> None:
        deadline = time.monotonic() + WAIT_S
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        assert predicate()

    def request(self, start, goal, frame="map", goal_frame=None, tolerance=0.0):
        req = GetPlan.Request()
        req.start = pose(start, frame)
        req.goal = pose(goal, frame if goal_frame is None else goal_frame)
        req.tolerance = float(tolerance)
        return req

    def plan(self, start, goal, **kw) -> PathMsg:
        return self.wait(self.plan_client.call_async(self.request(start, goal, **kw))).plan

    def set(self, **values) -> list:
        """Set node parameters; returns the SetParametersResult list."""
        params = [Parameter(k, value=v) for k, v in values.items()]
        return self.wait(self.params.set_parameters(params)).results

    def publish(self, values, resolution, origin, frame="map") -> None:
        self.map_pub.publish(occupancy_msg(values, resolution, origin, frame))


def pose(p: tuple, frame: str = "map") -> PoseStamped:
    """A PoseStamped at ``p`` = (x, y) or (x, y, yaw)."""
    x, y, yaw = (*p, 0.0)[:3]
    ps = PoseStamped()
    ps.header.frame_id = frame
    ps.pose.position.x, ps.pose.position.y = float(x), float(y)
    ps.pose.orientation.z, ps.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return ps


def path_array(path: PathMsg) -> np.ndarray:
    """(N, 3) x, y, yaw of a path's poses."""
    out = []
    for ps in path.poses:
        q = ps.pose.orientation
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        out.append((ps.pose.position.x, ps.pose.position.y, yaw))
    return np.array(out).reshape(-1, 3)


def blocked_cells(values, resolution, origin, xy, free_unknown=False) -> int:
    """How many points, sampled every 0.05 cells along the path, lie off the map or in a cell
    that is not free by nav2's rule (>= 65 occupied, -1 unknown unless free)."""
    h, w = values.shape
    hits = 0
    for p, q in zip(xy[:-1], xy[1:], strict=True):
        n = max(2, int(np.ceil(np.hypot(*(q - p)) / resolution / 0.05)) + 1)
        pts = p + np.linspace(0, 1, n)[:, None] * (q - p)
        col = np.floor((pts[:, 0] - origin[0]) / resolution).astype(int)
        row = np.floor((pts[:, 1] - origin[1]) / resolution).astype(int)
        off = (col < 0) | (row < 0) | (col >= w) | (row >= h)
        v = values[np.clip(row, 0, h - 1), np.clip(col, 0, w - 1)].astype(int)
        bad = (v >= 65) | ((v == -1) & (not free_unknown)) | off
        hits += int(bad.sum())
    return hits


def wall_map(gap_rows: slice, unknown_gap: bool = False) -> np.ndarray:
    """40 x 60 cells, a wall down column 30 with a gap in ``gap_rows`` (unknown cells in the
    gap when ``unknown_gap``)."""
    v = np.zeros((40, 60), np.int8)
    v[:, 29:31] = 100
    v[gap_rows, 29:31] = -1 if unknown_gap else 0
    return v


#: the synthetic maps: 0.1 m cells, origin away from (0, 0)
RES, ORIGIN = 0.1, (1.0, -2.0, 0.0)
LEFT, RIGHT = (1.5, 0.0), (6.5, 0.0)  # either side of the wall (col 5 and col 55, row 20)


@pytest.fixture(scope="module")
def tmp_module(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("ros2")


@pytest.fixture(scope="module")
def env(tmp_module) -> dict[str, str]:
    return ros_env(tmp_module)


@pytest.fixture(scope="module")
def node(env, tmp_module):
    """The planner node under test: the example parameter file, with short plans (RRT* for
    0.2 s), a point robot (the synthetic maps' gaps are narrow) and a misspelt name."""
    overrides = ["time_limit:=0.2", "robot_radius:=0.0", "turning_radius:=1.0", "time_limt:=9"]
    args = ["-m", "lwplan_ompl.ros2", "--ros-args", "--params-file", str(EXAMPLE_PARAMS)]
    args += [a for o in overrides for a in ("-p", o)]
    proc = NodeProcess(args, env, tmp_module / "node.log")
    proc.wait_log(r"ready: GetPlan on /make_plan")
    yield proc
    proc.stop()


@pytest.fixture(scope="module")
def client(env, node):
    c = Client(env)
    assert c.plan_client.wait_for_service(timeout_sec=WAIT_S)
    assert c.params.wait_for_services(timeout_sec=WAIT_S)
    yield c
    c.close()


def publish_and_wait(client, node, values, resolution=RES, origin=ORIGIN, frame="map") -> str:
    """Publish a map; returns the node's log line about it (accepted or refused)."""
    start = len(node.text())
    client.publish(values, resolution, origin, frame)
    return node.wait_log(r"map \d+(:| refused).*", start).group(0)


def test_no_map_yet_then_demo_map_plan(client, node):
    assert "unknown parameters ignored: time_limt" in node.text()
    start = len(node.text())
    assert client.plan((0.0, 0.0), (1.0, 1.0)).poses == []
    node.wait_log(r"plan \d+ refused: no map received on /map yet", start)

    values, res, origin = map_file_values(DEMO_MAP)
    assert "128 x 128 cells of 0.05 m, origin (-3.2, -1.6)" in publish_and_wait(
        client, node, values, res, origin
    )
    start_xy, goal_xy, goal_yaw = (-2.5, -1.0), (2.5, 3.5), 0.7
    path = client.plan(start_xy, (*goal_xy, goal_yaw))
    assert path.header.frame_id == "map"
    assert all(ps.header.frame_id == "map" for ps in path.poses)
    p = path_array(path)
    assert len(p) > 10
    assert np.hypot(*(p[0, :2] - start_xy)) <= res and np.hypot(*(p[-1, :2] - goal_xy)) <= res
    assert blocked_cells(values, res, origin, p[:, :2]) == 0
    step = np.hypot(*np.diff(p[:, :2], axis=0).T)
    assert step.max() <= res + 1e-9  # dense: at most one cell apart
    # orientations along the path, the goal's at the end
    heading = np.arctan2(*np.diff(p[:, :2], axis=0).T[::-1])
    assert np.allclose(np.angle(np.exp(1j * (p[:-1, 2] - heading))), 0, atol=1e-6)
    assert abs(p[-1, 2] - goal_yaw) < 1e-6
    line = node.wait_log(r"plan \d+: Guided-RRTstar length [\d.]+ m.*", start).group(0)
    assert re.search(r"samples \d+ \(\d+% guided\); inference [\d.]+ ms; map \d+", line)
    client.spin_until(lambda: client.paths and len(client.paths[-1].poses) == len(p))
    assert client.paths[-1].header.frame_id == "map"
    # the plan's guidance map (publish_guidance in the example file), on the map's cells
    client.spin_until(lambda: client.guidance and client.guidance[-1].info.width == 128)
    g = client.guidance[-1]
    assert g.header.frame_id == "map" and g.info.resolution == pytest.approx(res)
    assert (g.info.origin.position.x, g.info.origin.position.y) == pytest.approx(origin[:2])
    cells = np.frombuffer(g.data, np.int8).reshape(128, 128)
    assert np.array_equal(cells == -1, values != 0)  # obstacles and unknown cells
    assert cells.max() > 50 and cells.min() >= -1


def test_unknown_cells_are_obstacles_unless_a_parameter_says_free(client, node):
    values = wall_map(slice(30, 36), unknown_gap=True)
    publish_and_wait(client, node, values)
    start = len(node.text())
    assert client.plan(LEFT, RIGHT).poses == []
    node.wait_log(r"plan \d+ refused: start .* different free components", start)
    try:
        assert client.set(unknown_is_free=True)[0].successful
        p = path_array(client.plan(LEFT, RIGHT))
        assert len(p) and blocked_cells(values, RES, ORIGIN, p[:, :2], free_unknown=True) == 0
        assert blocked_cells(values, RES, ORIGIN, p[:, :2]) > 0  # it did cross unknown cells
    finally:
        assert client.set(unknown_is_free=False)[0].successful


def test_occupied_threshold_and_robot_radius(client, node):
    graded = wall_map(slice(0, 0))
    graded[:, 29:31] = 50  # a wall of cells 50 % likely occupied
    publish_and_wait(client, node, graded)
    assert len(client.plan(LEFT, RIGHT).poses) > 0  # below the default threshold of 65: free
    try:
        assert client.set(occupied_threshold=50)[0].successful
        start = len(node.text())
        assert client.plan(LEFT, RIGHT).poses == []
        node.wait_log(r"plan \d+ refused: start .* different free components", start)
    finally:
        assert client.set(occupied_threshold=65)[0].successful
    publish_and_wait(client, node, wall_map(slice(2, 8)))  # a 0.6 m gap
    try:
        assert client.set(robot_radius=0.35)[0].successful
        start = len(node.text())
        assert client.plan(LEFT, RIGHT).poses == []  # a 0.7 m robot does not fit through
        node.wait_log(r"plan \d+ refused: start .* different free components", start)
        assert client.set(robot_radius=0.1)[0].successful
        assert len(client.plan(LEFT, RIGHT).poses) > 0
    finally:
        assert client.set(robot_radius=0.0)[0].successful


def test_origin_and_resolution_are_honoured(client, node):
    values = wall_map(slice(2, 8))
    publish_and_wait(client, node, values)
    p = path_array(client.plan(LEFT, RIGHT))
    assert len(p) and blocked_cells(values, RES, ORIGIN, p[:, :2]) == 0
    # the gap is rows 2..7, y in [-1.8, -1.2): the path goes through it
    at_wall = p[np.abs(p[:, 0] - (ORIGIN[0] + 3.0)) < 0.2]
    assert len(at_wall) and (at_wall[:, 1] < -1.1).all()


def test_start_or_goal_in_another_frame_is_refused(client, node):
    publish_and_wait(client, node, wall_map(slice(2, 8)))
    start = len(node.text())
    assert client.plan(LEFT, RIGHT, goal_frame="odom").poses == []
    node.wait_log(r"plan \d+ refused: goal is in frame 'odom', but the map is in 'map'", start)
    assert len(client.plan(LEFT, RIGHT, frame="").poses) > 0  # an empty frame is the map's


def test_rotated_origin_is_refused(client, node):
    line = publish_and_wait(client, node, wall_map(slice(2, 8)), origin=(1.0, -2.0, 0.3))
    assert re.search(r"refused: map origin is rotated \(yaw 0\.3 rad", line)
    start = len(node.text())
    assert client.plan(LEFT, RIGHT).poses == []
    node.wait_log(
        r"refused: no usable map: the last one was refused \(map origin is rotated", start
    )
    publish_and_wait(client, node, wall_map(slice(2, 8)))
    assert len(client.plan(LEFT, RIGHT).poses) > 0


@pytest.mark.slow
def test_map_update_during_a_plan(client, node):
    """A plan keeps the map it started with; the next plan uses the new one."""
    first, second = wall_map(slice(32, 38)), wall_map(slice(2, 8))
    publish_and_wait(client, node, first)
    assert client.set(time_limit=1.5)[0].successful
    try:
        start = len(node.text())
        future = client.plan_client.call_async(client.request(LEFT, RIGHT))
        # let the request reach the node before the new map is sent (a bounded pause, not a
        # timing check: the plan itself runs for 1.5 s)
        pause = time.monotonic() + 0.3
        while time.monotonic() < pause:
            client.executor.spin_once(timeout_sec=0.05)
        line = publish_and_wait(client, node, second)
        seq_new = int(re.search(r"map (\d+):", line).group(1))
        during = not future.done()
        old = path_array(client.wait(future).plan)
    finally:
        assert client.set(time_limit=0.2)[0].successful
    log = node.text()[start:]
    plan_line = re.search(r"plan \d+: .* map (\d+)", log)
    assert plan_line and int(plan_line.group(1)) == seq_new - 1
    if during:  # the map arrived while the plan ran (the common case): logged before its end
        assert log.index(f"map {seq_new}:") < log.index(plan_line.group(0))
    assert len(old) and blocked_cells(first, RES, ORIGIN, old[:, :2]) == 0
    new = path_array(client.plan(LEFT, RIGHT))
    assert len(new) and blocked_cells(second, RES, ORIGIN, new[:, :2]) == 0
    assert blocked_cells(first, RES, ORIGIN, new[:, :2]) > 0  # through the new gap


def test_parameter_changes(client, node):
    publish_and_wait(client, node, wall_map(slice(2, 8)))
    bad = client.set(bias_factor=2.0)[0]
    assert not bad.successful and "bias_factor" in bad.reason
    ro = client.set(map_topic="/other")[0]
    assert not ro.successful
    assert not client.set(planner="NoSuchPlanner")[0].successful
    try:
        assert client.set(planner="RRT", guided=False, time_limit=1)[0].successful
        start = len(node.text())
        assert len(client.plan(LEFT, RIGHT).poses) > 0
        line = node.wait_log(r"plan \d+: RRT length .*", start).group(0)
        assert "(0% guided)" in line
        # SE(2): the request's orientations at both ends
        assert client.set(space="se2")[0].successful
        p = path_array(client.plan((*LEFT, 1.0), (*RIGHT, -2.0)))
        assert len(p) and abs(p[0, 2] - 1.0) < 1e-6 and abs(p[-1, 2] + 2.0) < 1e-6
        # Dubins: sampled along its curves, one turning radius at most this tight
        assert client.set(space="dubins", turning_radius=0.3)[0].successful
        p = path_array(client.plan((*LEFT, 0.0), (*RIGHT, 0.0)))
        assert len(p) > 2 and blocked_cells(wall_map(slice(2, 8)), RES, ORIGIN, p[:, :2]) == 0
        turn = np.abs(np.angle(np.exp(1j * np.diff(p[:, 2]))))
        chord = np.hypot(*np.diff(p[:, :2], axis=0).T)
        # an arc of radius r turning by t has the chord 2 r sin(t / 2)
        assert (turn <= 2 * np.arcsin(np.minimum(1.0, chord / 0.6)) + 1e-6).all()
        assert turn.max() > 0.1  # it did turn
    finally:
        reset = {"planner": "RRTstar", "guided": True, "time_limit": 0.2, "space": "realvector"}
        assert all(r.successful for r in client.set(**reset))


def test_bad_requests_and_maps_keep_the_node_serving(client, node):
    good = wall_map(slice(2, 8))
    publish_and_wait(client, node, good)
    cases = [
        ((LEFT[0], math.nan), RIGHT, r"start pose .* is not finite"),
        ((4.0, 0.0), RIGHT, r"start \(4, 0\) is inside an obstacle"),
        (LEFT, (20.0, 0.0), r"goal \(20, 0\) is outside the map"),
    ]
    for s, g, pattern in cases:
        start = len(node.text())
        assert client.plan(s, g).poses == []
        node.wait_log(rf"plan \d+ refused: {pattern}", start)
    # a goal in the wall with a tolerance reaches the nearest free cell
    p = path_array(client.plan(LEFT, (4.0, -1.5), tolerance=0.25))
    assert len(p) and np.hypot(p[-1, 0] - 4.0, p[-1, 1] + 1.5) <= 0.25 + 1e-9

    msg = occupancy_msg(good, RES, ORIGIN, "map")
    msg.data = msg.data[:-1]
    start = len(node.text())
    client.map_pub.publish(msg)
    node.wait_log(r"refused: map data has 2399 cells, but width x height = 60 x 40", start)
    msg = occupancy_msg(good, RES, ORIGIN, "map")
    msg.info.resolution = 0.0
    client.map_pub.publish(msg)
    node.wait_log(r"refused: map resolution must be a positive number of metres, got 0", start)
    msg = occupancy_msg(good, RES, ORIGIN, "map")
    msg.info.width = msg.info.height = 20000  # claimed, beyond the default cell limit
    client.map_pub.publish(msg)
    node.wait_log(r"refused: map is 20000 x 20000 = 400000000 cells, more than max_cells", start)
    assert client.set(max_cells=1000)[0].successful
    try:
        line = publish_and_wait(client, node, good)
        assert "60 x 40 = 2400 cells, more than max_cells = 1000" in line
    finally:
        assert client.set(max_cells=16777216)[0].successful
    publish_and_wait(client, node, good)
    assert len(client.plan(LEFT, RIGHT).poses) > 0


def test_concurrent_requests(client, node):
    """Two at once are both answered (max_concurrent_plans 2); a third beyond them is
    answered at once with an empty path and a log line, unless one had already finished."""
    publish_and_wait(client, node, wall_map(slice(32, 38)))
    start = len(node.text())
    pairs = [(LEFT, RIGHT), (RIGHT, LEFT), (LEFT, RIGHT)]
    futures = [client.plan_client.call_async(client.request(s, g)) for s, g in pairs]
    paths = [path_array(client.wait(f).plan) for f in futures]
    assert sum(len(p) > 0 for p in paths) >= 2
    for p, (_, g) in zip(paths, pairs, strict=True):
        assert len(p) == 0 or np.hypot(*(p[-1, :2] - g)) < 1e-6
    if not all(len(p) for p in paths):
        node.wait_log(r"plan \d+ refused: 2 plans are running \(max_concurrent_plans\)", start)


def test_map_publisher_script(env, tmp_module, client):
    """lwplan-ros2-map publishes a map file as map_server would (bottom image row first)."""
    got: list[GridMsg] = []
    client.node.create_subscription(GridMsg, "/demo_map", got.append, map_qos())
    args = ["-m", "lwplan_ompl.ros2.publisher", str(DEMO_MAP), "--topic", "/demo_map"]
    pub = NodeProcess(args, env, tmp_module / "pub.log")
    try:
        client.spin_until(lambda: got)
    finally:
        rc = pub.stop(signal.SIGINT)
    values, res, origin = map_file_values(DEMO_MAP)
    m = got[0]
    assert (m.info.width, m.info.height, m.header.frame_id) == (128, 128, "map")
    assert m.info.resolution == pytest.approx(res)
    assert (m.info.origin.position.x, m.info.origin.position.y) == pytest.approx(origin[:2])
    assert np.array_equal(np.frombuffer(m.data, np.int8).reshape(128, 128), values)
    assert rc == 0 and "Traceback" not in pub.text()


@pytest.mark.slow
def test_bad_start_up_input_is_one_line_exit_2(env):
    full = {**os.environ, **env}
    cases = [
        ["-m", "lwplan_ompl.ros2", "--ros-args", "-p", "planner:=NoSuchPlanner"],
        ["-m", "lwplan_ompl.ros2", "--frobnicate"],
        ["-m", "lwplan_ompl.ros2", "--ros-args", "--params-file", "/nonexistent/params.yaml"],
        ["-m", "lwplan_ompl.ros2.publisher", "/nonexistent/map.yaml"],
    ]
    procs = [
        subprocess.Popen(
            [sys.executable, *a], cwd=ROOT, env=full, stderr=subprocess.PIPE, text=True
        )
        for a in cases
    ]
    for p, expect in zip(
        procs,
        ("parameter planner", "unknown argument", "No such file", "cannot read map file"),
        strict=True,
    ):
        _, err = p.communicate(timeout=WAIT_S)
        assert p.returncode == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and expect in lines[0] and "Traceback" not in err


def test_without_rclpy_one_line_and_core_never_imports_it():
    code = (
        "import sys, lwplan_ompl, lwplan_ompl.ros2, lwplan_ompl.ros2.node\n"
        "assert 'rclpy' not in sys.modules\n"
        "sys.modules['rclpy'] = None\n"
        "from lwplan_ompl.ros2.node import main\n"
        "sys.exit(main([]))\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=WAIT_S
    )
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert (
        len(lines) == 1 and "ROS 2 is not installed" in lines[0] and "lwplan-ompl[ros]" in lines[0]
    )


def test_example_parameter_file_names_every_parameter():
    import yaml

    from lwplan_ompl.ros2.params import PARAMETER_NAMES, config_from_values

    values = yaml.safe_load(EXAMPLE_PARAMS.read_text())["lwplan_planner"]["ros__parameters"]
    assert sorted(values) == sorted(PARAMETER_NAMES)
    assert config_from_values(values).planner == "RRTstar"


def test_node_exits_cleanly_on_sigterm_during_a_plan(client, node):
    publish_and_wait(client, node, wall_map(slice(2, 8)))
    assert client.set(time_limit=1.0)[0].successful
    client.plan_client.call_async(client.request(LEFT, RIGHT))
    pause = time.monotonic() + 0.3  # let the request reach the node
    while time.monotonic() < pause:
        client.executor.spin_once(timeout_sec=0.05)
    assert node.stop(signal.SIGTERM) == 0
    assert "Traceback" not in node.text() and "exception" not in node.text().lower()
