"""``python -m lwplan_ompl.ros2``: the planner node, as ``lwplan-ros2``."""

import sys

from .node import main

sys.exit(main())
