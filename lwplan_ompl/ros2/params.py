"""The planner node's ROS 2 parameters: names, defaults, checks (no rclpy needed here).

Every parameter is read into one frozen :class:`NodeConfig`; a plan takes the config that is
current when it starts and keeps it to the end, so a parameter change never reaches a plan
halfway. :func:`check_config` is the one place values are checked, at start-up and for every
run-time change (``ros2 param set``), so both give the same one-line reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path

from ..backends import BACKENDS
from ..errors import LwplanError
from ..planners import canonical_planner_name
from ..sampler import check_bias_factor

#: State spaces the node offers (Reeds-Shepp is left out: nav_msgs/Path has no gear sign).
NODE_SPACES = ("realvector", "se2", "dubins")

#: Largest map the node converts by default: 4096 x 4096 cells (64 MiB of int8 values and
#: about the same again for the derived boolean grids).
DEFAULT_MAX_CELLS = 4096 * 4096

#: Names of topics and the service: read once at start-up, when they are created.
NAMES = ("map_topic", "service_name", "path_topic", "guidance_topic")

#: Read once at start-up only.
STARTUP_ONLY = (*NAMES, "map_transient_local", "max_concurrent_plans")


@dataclass(frozen=True)
class NodeConfig:
    """The node's settings (the ROS parameter of each field has the same name).

    Attributes:
        map_topic: ``nav_msgs/OccupancyGrid`` input.
        map_transient_local: subscribe to the map with transient-local durability, as
            map_server and nav2 publish it (a map sent before the node started still
            arrives); False subscribes volatile, for a publisher that offers only that.
        service_name: ``nav_msgs/srv/GetPlan`` service.
        path_topic: every answered ``nav_msgs/Path`` is also published here.
        guidance_topic: the guidance map of each plan, as an ``OccupancyGrid`` of 0..100.
        publish_guidance: publish the guidance map (for RViz; costs a copy of the map per plan).
        frame_id: the frame maps, requests and paths are in; "" takes the map's own
            ``header.frame_id``. A request pose with an empty frame is taken to be in it.
        planner: an OMPL planner the project offers (RRT, RRTstar, InformedRRTstar, PRM,
            BITstar, ...).
        guided: plan with the network's guidance map (False: uniform sampling).
        bias_factor: probability of a guided draw, in [0, 1].
        time_limit: planning time per request, seconds (> 0); RRT stops at its first solution.
        range: tree step in metres; 0 keeps OMPL's own choice (a fifth of the space's
            extent), the setting OMPL users run.
        robot_radius: obstacles are grown by this many metres (a disc robot); 0 = a point.
        occupied_threshold: cell values >= this (0..100) are obstacles, as nav2's
            ``occupied_thresh`` x 100 (map_server's trinary maps hold only 0, 100 and -1).
        unknown_is_free: unknown cells (-1) are free; by default they are obstacles, so a
            path never crosses unmapped space.
        space: "realvector" (x, y; orientations follow the path), "se2" (x, y, yaw; start
            and goal orientations from the request) or "dubins" (forward-only car).
        turning_radius: Dubins turning radius, metres (> 0).
        model: guidance network file (.onnx or .pt); "" = the shipped default model.
        backend: what runs the network: "auto", "onnx" or "torch".
        device: "cpu" or "cuda[:N]" for the network.
        seed: seed of every plan's random numbers (>= 0).
        max_cells: maps with more cells are refused (memory bound), >= 4.
        max_concurrent_plans: plans that may run at once (>= 1); a request beyond them is
            answered at once with an empty path. The executor gets two threads more, so
            maps and parameter changes are never queued behind plans.
        interpolate: add poses along straight segments so that consecutive poses are at most
            one cell apart (controllers expect dense paths); Dubins paths are always sampled
            along their curves.
    """

    map_topic: str = "/map"
    map_transient_local: bool = True
    service_name: str = "make_plan"
    path_topic: str = "plan"
    guidance_topic: str = "guidance_map"
    publish_guidance: bool = False
    frame_id: str = ""
    planner: str = "RRTstar"
    guided: bool = True
    bias_factor: float = 0.9
    time_limit: float = 1.0
    range: float = 0.0
    robot_radius: float = 0.0
    occupied_threshold: int = 65
    unknown_is_free: bool = False
    space: str = "realvector"
    turning_radius: float = 1.0
    model: str = ""
    backend: str = "auto"
    device: str = "cpu"
    seed: int = 0
    max_cells: int = DEFAULT_MAX_CELLS
    max_concurrent_plans: int = 2
    interpolate: bool = True


PARAMETER_NAMES = tuple(f.name for f in fields(NodeConfig))

_KINDS = {f.name: type(getattr(NodeConfig(), f.name)) for f in fields(NodeConfig)}


def _coerce(name: str, value):
    """A parameter value as its field's type: ints pass for floats (``time_limit:=1``), a
    float with an integral value for an int; anything else is refused."""
    kind = _KINDS[name]
    if kind is bool:
        if isinstance(value, bool):
            return value
        raise LwplanError(f"parameter {name} must be true or false, got {value!r}")
    if kind is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise LwplanError(f"parameter {name} must be an integer, got {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise LwplanError(f"parameter {name} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise LwplanError(f"parameter {name} must be a finite number, got {value}")
        return value
    if not isinstance(value, str):
        raise LwplanError(f"parameter {name} must be a string, got {value!r}")
    return value


def check_config(cfg: NodeConfig) -> NodeConfig:
    """Check every field; returns the config with the planner name made canonical.

    Raises:
        LwplanError: the first bad value, named with its parameter.
    """
    try:
        planner = canonical_planner_name(cfg.planner)
    except LwplanError as exc:
        raise LwplanError(f"parameter planner: {exc}") from None
    try:
        check_bias_factor(cfg.bias_factor)
    except LwplanError as exc:
        raise LwplanError(f"parameter bias_factor: {exc}") from None
    if not cfg.time_limit > 0:
        raise LwplanError(f"parameter time_limit must be > 0 seconds, got {cfg.time_limit}")
    if cfg.range < 0:
        raise LwplanError(f"parameter range must be >= 0 metres (0 = OMPL's), got {cfg.range}")
    if cfg.robot_radius < 0:
        raise LwplanError(f"parameter robot_radius must be >= 0 metres, got {cfg.robot_radius}")
    if not 1 <= cfg.occupied_threshold <= 100:
        raise LwplanError(
            f"parameter occupied_threshold must be in 1..100, got {cfg.occupied_threshold}"
        )
    if cfg.space not in NODE_SPACES:
        raise LwplanError(f"parameter space {cfg.space!r}: choose one of {', '.join(NODE_SPACES)}")
    if not cfg.turning_radius > 0:
        raise LwplanError(f"parameter turning_radius must be > 0 metres, got {cfg.turning_radius}")
    if cfg.backend not in BACKENDS:
        raise LwplanError(f"parameter backend {cfg.backend!r}: choose one of {', '.join(BACKENDS)}")
    if cfg.model and not Path(cfg.model).expanduser().is_file():
        raise LwplanError(f"parameter model {cfg.model}: no such file")
    if cfg.seed < 0:
        raise LwplanError(f"parameter seed must be >= 0, got {cfg.seed}")
    if cfg.max_concurrent_plans < 1:
        raise LwplanError(
            f"parameter max_concurrent_plans must be >= 1, got {cfg.max_concurrent_plans}"
        )
    if cfg.max_cells < 4:
        raise LwplanError(f"parameter max_cells must be >= 4, got {cfg.max_cells}")
    for name in NAMES:
        if not getattr(cfg, name).strip():
            raise LwplanError(f"parameter {name} must not be empty")
    return replace(cfg, planner=planner)


def config_from_values(values: dict, base: NodeConfig | None = None) -> NodeConfig:
    """``base`` (default: the defaults) with ``values`` (parameter name -> value) applied,
    coerced and checked.

    Raises:
        LwplanError: an unknown name, a wrong type or a bad value.
    """
    changes = {}
    for name, value in values.items():
        if name not in _KINDS:
            raise LwplanError(f"unknown parameter {name}")
        changes[name] = _coerce(name, value)
    return check_config(replace(base or NodeConfig(), **changes))
