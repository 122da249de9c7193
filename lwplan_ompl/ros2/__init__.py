"""ROS 2 integration: a planner node serving ``nav_msgs/srv/GetPlan`` on ``nav_msgs/OccupancyGrid``
maps, and a map publisher for ROS map files.

Needs the ``ros`` extra (``pip install 'lwplan-ompl[ros]'``: rclpy, nav_msgs, geometry_msgs,
std_msgs and Fast DDS as wheels). Nothing in this package imports rclpy at import time, and
``import lwplan_ompl`` never imports this package: the node's module imports ROS when it runs.

* :mod:`lwplan_ompl.ros2.node`: ``lwplan-ros2`` (also ``python -m lwplan_ompl.ros2``);
* :mod:`lwplan_ompl.ros2.publisher`: ``lwplan-ros2-map``, publishes a map file as map_server;
* :mod:`lwplan_ompl.ros2.occupancy`: message <-> grid conversion, nav2's cell rules;
* :mod:`lwplan_ompl.ros2.params`: the node's parameters;
* :mod:`lwplan_ompl.ros2.query`: one plan on a map snapshot.

``params.yaml`` next to this file is an example parameter file; ``data/demo_rooms.yaml`` a
small ROS map (128 x 128 cells of 5 cm).
"""

from __future__ import annotations

from pathlib import Path

#: The example parameter file (``--ros-args --params-file``).
EXAMPLE_PARAMS = Path(__file__).with_name("params.yaml")

#: A ROS map (YAML + PGM) for demos and tests.
DEMO_MAP = Path(__file__).parent / "data" / "demo_rooms.yaml"
