"""``python -m lwplan_ompl.ros2.roundtrip``: what the planner node costs around its planning.

Publishes a map (the demo map scaled to ``--cells`` square, 5 cm cells) with map_server's QoS,
starts ``lwplan-ros2`` in a subprocess, and measures over DDS on localhost only:

* start to ready: from starting the node's process until it has loaded the network and
  received the map (its log line about the map);
* GetPlan round trips: ``--calls`` sequential requests across the map with a ``--time``
  planning budget (RRT* uses all of it); the overhead is the round trip minus the budget:
  service transport, map conversion, inference (overlapped) and the answer's poses. Only
  requests answered with a path count (random pairs of free cells may lie in separate rooms).

Prints one JSON object (seconds). DDS stays on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE``
LOCALHOST) in a domain of its own unless ``ROS_DOMAIN_ID`` is set.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from . import DEMO_MAP
from .node import import_rclpy
from .occupancy import map_file_values, occupancy_msg

PROG = "python -m lwplan_ompl.ros2.roundtrip"


def _env() -> dict[str, str]:
    env = {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_LOCALHOST_ONLY": "1",
        "RCUTILS_LOGGING_BUFFERED_STREAM": "0",
    }
    env.setdefault("ROS_DOMAIN_ID", os.environ.get("ROS_DOMAIN_ID", str(1 + os.getpid() % 100)))
    return env


def _map(cells: int) -> np.ndarray:
    values, _, _ = map_file_values(DEMO_MAP)
    return cv2.resize(values.view(np.uint8), (cells, cells), interpolation=cv2.INTER_NEAREST).view(
        np.int8
    )


def _wait(pattern: str, log: Path, proc, bound_s: float = 60.0) -> None:
    deadline = time.monotonic() + bound_s
    while time.monotonic() < deadline:
        if re.search(pattern, log.read_text(errors="replace")):
            return
        if proc.poll() is not None:
            raise SystemExit(f"{PROG}: error: the node exited: {log.read_text()[-500:]}")
        time.sleep(0.005)
    raise SystemExit(f"{PROG}: error: no /{pattern}/ from the node within {bound_s:g} s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--cells", type=int, default=200, help="map side in cells (default 200)")
    p.add_argument("--time", type=float, default=0.5, help="planning budget, s (default 0.5)")
    p.add_argument("--calls", type=int, default=20, help="GetPlan calls (default 20)")
    p.add_argument("--planner", default="RRTstar", help="planner (default RRTstar)")
    args = p.parse_args(argv)
    rclpy = import_rclpy(PROG)
    if rclpy is None:
        return 2
    from nav_msgs.msg import OccupancyGrid as GridMsg
    from nav_msgs.srv import GetPlan
    from rclpy.executors import SingleThreadedExecutor

    from .publisher import map_qos

    env = _env()
    os.environ.update(env)
    res = 0.05
    values = _map(args.cells)
    side = args.cells * res
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("lwplan_roundtrip", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    pub = node.create_publisher(GridMsg, "/map", map_qos())
    pub.publish(occupancy_msg(values, res, (0.0, 0.0, 0.0), "map"))
    client = node.create_client(GetPlan, "make_plan")
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "node.log"
        cmd = [sys.executable, "-m", "lwplan_ompl.ros2", "--ros-args"]
        cmd += ["-p", f"time_limit:={args.time}", "-p", f"planner:={args.planner}"]
        with open(log, "w") as fh:
            t0 = time.perf_counter()
            proc = subprocess.Popen(
                cmd, env={**os.environ, "ROS_LOG_DIR": tmp}, stdout=fh, stderr=subprocess.STDOUT
            )
            try:
                _wait(r"map 1: ", log, proc)
                ready_s = time.perf_counter() - t0
                client.wait_for_service(timeout_sec=30.0)
                trips = []
                free = np.argwhere(values == 0)
                rng = np.random.default_rng(0)
                for _ in range(args.calls):
                    req = GetPlan.Request()
                    (r0, c0), (r1, c1) = free[rng.integers(len(free), size=2)]
                    for ps, (r, c) in ((req.start, (r0, c0)), (req.goal, (r1, c1))):
                        ps.header.frame_id = "map"
                        ps.pose.position.x, ps.pose.position.y = (c + 0.5) * res, (r + 0.5) * res
                        ps.pose.orientation.w = 1.0
                    t = time.perf_counter()
                    fut = client.call_async(req)
                    executor.spin_until_future_complete(fut, timeout_sec=30.0)
                    if fut.done() and fut.result().plan.poses:  # refused ones answer at once
                        trips.append(time.perf_counter() - t)
            finally:
                proc.terminate()
                proc.wait(30)
        plans = re.findall(r"plan \d+: .*answered in ([\d.]+) s", log.read_text())
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    if not trips:
        print(f"{PROG}: error: no request was answered with a path", file=sys.stderr)
        return 1
    med = statistics.median(trips)
    out = {
        "map_cells": [args.cells, args.cells],
        "map_metres": [side, side],
        "planner": args.planner,
        "time_limit_s": args.time,
        "calls": args.calls,
        "answered_with_a_path": len(trips),
        "start_to_ready_s": round(ready_s, 3),
        "roundtrip_median_s": round(med, 4),
        "overhead_median_s": round(med - args.time, 4),
        "roundtrip_max_s": round(max(trips), 4),
        "node_answer_median_s": round(statistics.median(map(float, plans)), 4) if plans else None,
        "node_exit_code": proc.returncode,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
