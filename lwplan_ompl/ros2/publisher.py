"""``lwplan-ros2-map``: publish a ROS map file as ``nav_msgs/OccupancyGrid``, as map_server does.

``lwplan-ros2-map MAP.yaml`` reads a map_server YAML and its image with nav2's pixel rules
(:func:`lwplan_ompl.maps.ros_cell_values`: ``mode``, ``negate``, both thresholds) and publishes
the cells once on ``/map`` with reliable, transient-local QoS (depth 1), so every subscriber,
also one that starts later, gets the map. The YAML's ``origin`` yaw goes into the origin's
orientation as map_server puts it. The process stays up to serve late subscribers until SIGINT
or SIGTERM (exit 0); ``--period`` republishes (with a new stamp) every so many seconds.

Exit codes: 0 after a signal, 2 on bad input (one line on stderr).
"""

from __future__ import annotations

import math
import sys

from nets.cliargs import OneLineParser, UsageError, number

from ..errors import LwplanError
from .node import import_rclpy, init_context, run_until_signal
from .occupancy import map_file_values, occupancy_msg

PROG = "lwplan-ros2-map"


def map_qos():
    """map_server's QoS: reliable, transient local, keep the last 1."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=1,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def build_parser() -> OneLineParser:
    p = OneLineParser(
        prog=PROG,
        description="Publish a ROS map_server map (YAML + image) as nav_msgs/OccupancyGrid "
        "with transient-local QoS.",
    )
    p.add_argument("map", help="map_server .yaml file (its image next to it or named in it)")
    p.add_argument("--topic", default="/map", help="topic to publish on (default /map)")
    p.add_argument("--frame-id", default="map", help="the map's frame (default map)")
    p.add_argument(
        "--period",
        type=number,
        default=0.0,
        help="republish every PERIOD seconds (default 0: once; late subscribers still get it)",
    )
    return p


def make_map_node(rclpy, context, path: str, topic: str, frame_id: str, period: float):
    """A node that has published the map at ``path`` on ``topic``.

    Raises:
        LwplanError: an unreadable or malformed map file.
    """
    from rclpy.node import Node

    values, resolution, origin = map_file_values(path)
    node = Node("lwplan_map_publisher", context=context)
    pub = node.create_publisher(_grid_type(), topic, map_qos())

    def publish() -> None:
        stamp = node.get_clock().now().to_msg()
        pub.publish(occupancy_msg(values, resolution, origin, frame_id, stamp))

    publish()
    if period > 0:
        node.create_timer(period, publish)
    h, w = values.shape
    node.get_logger().info(
        f"published {path} on {node.resolve_topic_name(topic)}: {w} x {h} cells of "
        f"{resolution:g} m, origin ({origin[0]:g}, {origin[1]:g}, yaw {origin[2]:g}), "
        f"frame '{frame_id}'"
    )
    return node


def _grid_type():
    from nav_msgs.msg import OccupancyGrid

    return OccupancyGrid


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``lwplan-ros2-map``; returns the exit code."""
    full = list(sys.argv if argv is None else [PROG, *argv])
    rclpy = import_rclpy(PROG)
    if rclpy is None:
        return 2
    from rclpy.utilities import remove_ros_args

    try:
        args = build_parser().parse_args(remove_ros_args(full)[1:])
    except UsageError as exc:
        print(f"{exc.prog}: error: {exc}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.period) and args.period >= 0):
        print(f"{PROG}: error: --period must be >= 0 seconds, got {args.period}", file=sys.stderr)
        return 2
    try:
        map_file_values(args.map)  # a bad file fails before ROS starts
    except LwplanError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    context = init_context(rclpy, full, PROG, allow_extra=True)
    if context is None:
        return 2
    return run_until_signal(
        rclpy,
        context,
        lambda: make_map_node(rclpy, context, args.map, args.topic, args.frame_id, args.period),
        PROG,
        threads=1,
    )


if __name__ == "__main__":
    sys.exit(main())
