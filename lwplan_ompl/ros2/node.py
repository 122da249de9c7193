"""``lwplan-ros2``: a ROS 2 node that answers ``nav_msgs/srv/GetPlan`` with guided OMPL plans.

Speaks (names are parameters, see :mod:`lwplan_ompl.ros2.params`):

* subscribes ``/map`` (``nav_msgs/OccupancyGrid``, reliable, transient local, depth 1: the QoS
  map_server publishes with, so a map published before the node started still arrives);
* serves ``make_plan`` (``nav_msgs/srv/GetPlan``): start and goal ``PoseStamped`` in the map's
  frame, ``tolerance`` in metres; answers a ``nav_msgs/Path`` in the map's frame, empty when
  no plan is possible (the reason is logged on one line);
* publishes every found path on ``plan`` and, with ``publish_guidance``, the plan's guidance
  map on ``guidance_map`` (``OccupancyGrid``, 0..100; both transient local).

Requests run on a multi-threaded executor: a new map can arrive while a plan runs, and the plan
keeps the map and the parameters it started with. Parameters may be changed at run time
(``ros2 param set``) except the topic and service names; a bad value is refused with its reason.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from ..errors import LwplanError
from .occupancy import (
    MapSnapshot,
    guidance_values,
    occupancy_msg,
    quaternion_from_yaw,
    snapshot_from_msg,
    yaw_of,
)
from .params import (
    PARAMETER_NAMES,
    STARTUP_ONLY,
    NodeConfig,
    config_from_values,
)

PROG = "lwplan-ros2"
NODE_NAME = "lwplan_planner"

#: Executor threads beyond ``max_concurrent_plans``: the map subscription and the parameter
#: services always find one free.
SPARE_THREADS = 2

USAGE = f"""usage: {PROG} [--ros-args -p NAME:=VALUE ... --params-file FILE]

ROS 2 planner node: serves nav_msgs/srv/GetPlan on a nav_msgs/OccupancyGrid map with OMPL
planners guided by the shipped network. Parameters: {", ".join(PARAMETER_NAMES)}.
See docs/ros2.md."""


def _parameter_descriptions() -> dict[str, str]:
    """The one-line description of each parameter (from :class:`NodeConfig`'s docstring)."""
    doc = NodeConfig.__doc__ or ""
    out: dict[str, str] = {}
    current = None
    for line in doc.splitlines():
        text = line.strip()
        head = text.split(":", 1)[0]
        if head in PARAMETER_NAMES and ":" in text:
            current = head
            out[current] = text.split(":", 1)[1].strip()
        elif current and text:
            out[current] += " " + text
        else:
            current = None
    return out


def _one_line(exc: BaseException) -> str:
    """An exception's message as one log line (its first line)."""
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def inference_words(seconds: float) -> str:
    """The plan log's words for the guidance's cost: its making time, or that it was not ready
    when planning ended (NaN: the answer did not wait for it)."""
    if math.isnan(seconds):
        return "guidance not ready when planning ended (not used)"
    return f"inference {1000.0 * seconds:.1f} ms"


def _check_model(cfg: NodeConfig) -> None:
    """Load the guidance network now (cached), so a bad model fails at once, not per plan,
    and run it once on a small map: the first forward pass after loading allocates its
    buffers, which would otherwise land on the first plan's inference time."""
    if not cfg.guided:
        return
    import numpy as np

    from ..grid import OccupancyGrid
    from ..guidance import GuidanceMap

    if cfg.device != "cpu":
        from nets.checkpoint import CheckpointError, check_device

        try:
            check_device(cfg.device)
        except CheckpointError as exc:
            raise LwplanError(f"parameter device: {exc}") from None
    grid = OccupancyGrid(np.ones((16, 16), dtype=bool))
    GuidanceMap.from_model(
        grid,
        (1.5, 1.5),
        (14.5, 14.5),
        checkpoint=cfg.model or None,
        device=cfg.device,
        backend=cfg.backend,
        repair=False,
    )


def build_node_class():
    """The node class (built on first use: importing this module needs no rclpy)."""
    from nav_msgs.msg import OccupancyGrid as GridMsg
    from nav_msgs.msg import Path
    from nav_msgs.srv import GetPlan
    from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    latched = QoSProfile(
        depth=1,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    volatile = QoSProfile(
        depth=1,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )

    class PlannerNode(Node):
        """The planner node; see the module docstring.

        Raises:
            LwplanError: a bad parameter value or model at start-up.
        """

        def __init__(self, context=None, node_name: str = NODE_NAME) -> None:
            super().__init__(node_name, context=context)
            descriptions = _parameter_descriptions()
            defaults = NodeConfig()
            for name in PARAMETER_NAMES:
                self.declare_parameter(
                    name,
                    getattr(defaults, name),
                    ParameterDescriptor(
                        description=descriptions.get(name, ""),
                        dynamic_typing=True,
                        read_only=name in STARTUP_ONLY,
                    ),
                )
            values = {n: self.get_parameter(n).value for n in PARAMETER_NAMES}
            self._cfg = config_from_values(values)
            # rclpy drops overrides of names nobody declares: say so (a misspelt name would
            # otherwise leave its default in force without a word)
            given = getattr(self, "_parameter_overrides", {})
            unknown = sorted(n for n in given if n not in PARAMETER_NAMES and n != "use_sim_time")
            if unknown:
                self.get_logger().warning(
                    f"unknown parameters ignored: {', '.join(unknown)} (see --help for the names)"
                )
            _check_model(self._cfg)
            self._lock = threading.Lock()
            self._map: MapSnapshot | None = None
            self._map_error: str | None = None
            self._maps_seen = 0
            self._plans = 0
            self._slots = threading.BoundedSemaphore(self._cfg.max_concurrent_plans)
            cfg = self._cfg
            self._path_pub = self.create_publisher(Path, cfg.path_topic, latched)
            self._guidance_pub = self.create_publisher(GridMsg, cfg.guidance_topic, latched)
            self.create_subscription(
                GridMsg,
                cfg.map_topic,
                self._on_map,
                latched if cfg.map_transient_local else volatile,
                callback_group=MutuallyExclusiveCallbackGroup(),
            )
            self.create_service(
                GetPlan, cfg.service_name, self._on_plan, callback_group=ReentrantCallbackGroup()
            )
            self.add_on_set_parameters_callback(self._on_set_parameters)
            self.get_logger().info(
                f"ready: GetPlan on {self.resolve_service_name(cfg.service_name)}, map from "
                f"{self.resolve_topic_name(cfg.map_topic)}, planner {cfg.planner}, "
                f"{'guided' if cfg.guided else 'unguided'}, space {cfg.space}"
            )

        # ------------------------------------------------------------------ state
        @property
        def config(self) -> NodeConfig:
            """The settings a plan starting now would use."""
            return self._cfg

        def current_map(self) -> tuple[MapSnapshot | None, str | None]:
            """The map a plan starting now would use, and why there is none (if so)."""
            with self._lock:
                return self._map, self._map_error

        # ------------------------------------------------------------------ parameters
        def _on_set_parameters(self, params) -> SetParametersResult:
            changes = {p.name: p.value for p in params}
            fixed = [n for n in changes if n in STARTUP_ONLY]
            try:
                if fixed:
                    raise LwplanError(f"parameter {fixed[0]} is read at start-up only")
                cfg = config_from_values(changes, self._cfg)
                if any(n in changes for n in ("model", "backend", "device", "guided")):
                    _check_model(cfg)
            except LwplanError as exc:
                self.get_logger().warning(f"parameter change refused: {_one_line(exc)}")
                return SetParametersResult(successful=False, reason=_one_line(exc))
            self._cfg = cfg
            shown = ", ".join(f"{n}={getattr(cfg, n)!r}" for n in changes)
            self.get_logger().info(f"parameters set: {shown}")
            return SetParametersResult(successful=True)

        # ------------------------------------------------------------------ map
        def _on_map(self, msg) -> None:
            cfg = self._cfg
            with self._lock:
                self._maps_seen += 1
                seq = self._maps_seen
            try:
                snap = snapshot_from_msg(msg, cfg.max_cells, seq)
                frame = snap.frame_id.lstrip("/") or cfg.frame_id or "map"
                if cfg.frame_id and frame != cfg.frame_id:
                    raise LwplanError(f"map is in frame '{frame}', not frame_id '{cfg.frame_id}'")
                snap = MapSnapshot(snap.values, snap.resolution, snap.origin, frame, seq)
                grid = snap.grid(cfg.occupied_threshold, cfg.unknown_is_free, cfg.robot_radius)
                grid.component_labels  # noqa: B018 (computed now, not in the first plan)
            except (LwplanError, MemoryError) as exc:
                reason = _one_line(exc) if isinstance(exc, LwplanError) else "out of memory"
                with self._lock:
                    if seq == self._maps_seen:
                        self._map, self._map_error = None, reason
                self.get_logger().error(f"map {seq} refused: {reason}")
                return
            with self._lock:
                if seq == self._maps_seen:
                    self._map, self._map_error = snap, None
            h, w = snap.shape
            self.get_logger().info(
                f"map {seq}: {w} x {h} cells of {snap.resolution:g} m, origin "
                f"({snap.origin[0]:g}, {snap.origin[1]:g}), frame '{frame}', "
                f"{100.0 * grid.free.mean():.1f}% free"
            )

        # ------------------------------------------------------------------ plans
        def _poses(self, request, frame: str) -> tuple[tuple, tuple]:
            out = []
            for label, ps in (("start", request.start), ("goal", request.goal)):
                f = ps.header.frame_id.lstrip("/")
                if f and f != frame:
                    raise LwplanError(
                        f"{label} is in frame '{f}', but the map is in '{frame}' "
                        "(the node does not transform poses)"
                    )
                p = ps.pose.position
                out.append((float(p.x), float(p.y), yaw_of(ps.pose.orientation)))
            return out[0], out[1]

        def _on_plan(self, request, response):
            t0 = time.perf_counter()
            cfg = self._cfg
            snap, why = self.current_map()
            with self._lock:
                self._plans += 1
                n = self._plans
            frame = snap.frame_id if snap is not None else (cfg.frame_id or "map")
            response.plan.header.frame_id = frame
            response.plan.header.stamp = self.get_clock().now().to_msg()
            log = self.get_logger()
            if not self._slots.acquire(blocking=False):
                log.error(
                    f"plan {n} refused: {cfg.max_concurrent_plans} plans are running "
                    "(max_concurrent_plans)"
                )
                return response
            try:
                return self._answer(n, t0, cfg, snap, why, request, response)
            finally:
                self._slots.release()

        def _answer(self, n: int, t0: float, cfg: NodeConfig, snap, why, request, response):
            from .query import run_query

            log = self.get_logger()
            frame = response.plan.header.frame_id
            try:
                if snap is None:
                    raise LwplanError(
                        f"no usable map: the last one was refused ({why})"
                        if why
                        else f"no map received on {self.resolve_topic_name(cfg.map_topic)} yet"
                    )
                start, goal = self._poses(request, frame)
                q = run_query(snap, start, goal, cfg, tolerance=float(request.tolerance))
            except LwplanError as exc:
                log.error(f"plan {n} refused: {_one_line(exc)}")
                return response
            except MemoryError:
                log.error(f"plan {n} failed: out of memory")
                return response
            except Exception as exc:  # a fault in one plan must not stop the node serving
                log.error(f"plan {n} failed: {type(exc).__name__}: {_one_line(exc)}")
                return response
            res = q.result
            for x, y, yaw in q.poses:
                ps = _pose_stamped(response.plan.header, x, y, yaw)
                response.plan.poses.append(ps)
            if not self.context.ok():
                return response  # shutting down (a signal came during the plan): say nothing
            if res.solved:
                self._path_pub.publish(response.plan)
            if cfg.publish_guidance and q.guidance is not None:
                g = q.guidance
                values = guidance_values(g.prob, q.grid.free)
                msg = occupancy_msg(
                    values, snap.resolution, (*snap.origin, 0.0), frame, response.plan.header.stamp
                )
                self._guidance_pub.publish(msg)
            total = time.perf_counter() - t0
            share = f"{100.0 * res.guided_samples / res.samples:.0f}%" if res.samples else "0%"
            what = (
                f"length {res.path_length:.3f} m, {len(response.plan.poses)} poses"
                if res.solved
                else "no path" + (" (approximate only)" if res.approximate else "")
            )
            line = (
                f"plan {n}: {res.planner} {what}; planning {res.planning_time_s:.3f} s of "
                f"{cfg.time_limit:g}, answered in {total:.3f} s; samples {res.samples} "
                f"({share} guided); {inference_words(res.inference_time_s)}; "
                f"map {snap.seq}"
            )
            (log.info if res.solved else log.warning)(line)
            return response

    def _pose_stamped(header, x: float, y: float, yaw: float):
        from geometry_msgs.msg import PoseStamped

        ps = PoseStamped()
        ps.header = header
        ps.pose.position.x = float(x)
        ps.pose.position.y = float(y)
        ps.pose.orientation = quaternion_from_yaw(float(yaw))
        return ps

    return PlannerNode


def import_rclpy(prog: str):
    """rclpy, or a one-line reason (and None) when ROS 2 is not installed."""
    try:
        import rclpy
        import rclpy.executors  # noqa: F401 (the executors the mains use)
    except (ImportError, OSError) as exc:
        print(
            f"{prog}: error: ROS 2 is not installed here ({exc}); install the ROS extra: "
            "pip install 'lwplan-ompl[ros]'",
            file=sys.stderr,
        )
        return None
    return rclpy


def _params_file_problem(argv: list[str]) -> str | None:
    """Why a ``--params-file`` in ``argv`` cannot be used (missing, unreadable, not a YAML
    mapping), or None: checked here so the reason is one line (rcl adds a log line of its
    own to every error it finds)."""
    import yaml

    for i, arg in enumerate(argv[:-1]):
        if arg != "--params-file":
            continue
        path = argv[i + 1]
        try:
            with open(path, encoding="utf-8") as fh:
                data = yaml.safe_load(fh)
        except OSError as exc:
            return f"--params-file {path}: {exc.strerror or exc}"
        except (yaml.YAMLError, UnicodeDecodeError):
            return f"--params-file {path}: not valid YAML"
        if not isinstance(data, dict):
            return f"--params-file {path}: not a YAML mapping of node names to ros__parameters"
    return None


def init_context(rclpy, argv: list[str], prog: str, allow_extra: bool = False):
    """A fresh rclpy context initialised with ``argv``'s ROS arguments, or None after a
    one-line error (malformed ``--ros-args``; non-ROS arguments unless ``allow_extra``)."""
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    bad = _params_file_problem(argv)
    if bad:
        print(f"{prog}: error: {bad}", file=sys.stderr)
        return None
    context = rclpy.Context()
    try:
        # rclpy installs its SIGINT / SIGTERM handlers only for the default context unless
        # asked: they shut the context down, which wakes the executor and ends the spin
        rclpy.init(args=argv, context=context, signal_handler_options=SignalHandlerOptions.ALL)
    except Exception as exc:  # rclpy raises its own RCLError types for malformed arguments
        text = _one_line(exc).split(", at /")[0]  # rcl appends its source locations
        print(f"{prog}: error: bad ROS arguments: {text}", file=sys.stderr)
        return None
    extra = remove_ros_args(argv)[1:]
    if extra and not allow_extra:
        rclpy.shutdown(context=context)
        print(
            f"{prog}: error: unknown argument {extra[0]!r} (parameters go after --ros-args: "
            "-p NAME:=VALUE or --params-file FILE)",
            file=sys.stderr,
        )
        return None
    return context


def _quiet_shutdown(rclpy, context) -> None:
    try:
        if context.ok():
            rclpy.shutdown(context=context)
    except KeyboardInterrupt:  # a second signal while shutting down
        pass


def run_until_signal(rclpy, context, make_node, prog: str, threads: int | None) -> int:
    """Build a node with ``make_node()`` and spin it until SIGINT / SIGTERM on ``threads``
    executor threads (None: the node's ``max_concurrent_plans`` plus spare ones).

    rclpy's handlers shut the context down (which wakes the executor); a signal that lands
    while the node is still being built (the network loads for a second or two) arrives as a
    ``KeyboardInterrupt`` or as a failure of a call on the shut context. Either way the exit
    is quiet and 0; a bad setting or argument is one line and 2.

    Returns:
        The exit code.
    """
    from rclpy.executors import (
        ExternalShutdownException,
        MultiThreadedExecutor,
        SingleThreadedExecutor,
    )

    try:
        node = make_node()
    except KeyboardInterrupt:
        _quiet_shutdown(rclpy, context)
        return 0
    except Exception as exc:  # LwplanError, or rclpy's parameter errors (a bad --params-file)
        if not context.ok():
            return 0  # stopped by a signal during start-up
        text = _one_line(exc)
        if not isinstance(exc, LwplanError):
            text = f"{type(exc).__name__}: {text}"
        print(f"{prog}: error: {text}", file=sys.stderr)
        _quiet_shutdown(rclpy, context)
        return 2
    cfg = getattr(node, "config", None)
    grace_s = cfg.time_limit + 1.0 if cfg is not None else 1.0
    if threads is None:
        threads = cfg.max_concurrent_plans + SPARE_THREADS if cfg is not None else 1
    try:
        if threads > 1:
            executor = MultiThreadedExecutor(num_threads=threads, context=context)
        else:
            executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            executor.spin()
        finally:
            executor.shutdown(timeout_sec=grace_s)
            node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    _quiet_shutdown(rclpy, context)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``lwplan-ros2``; returns the exit code (0 after SIGINT / SIGTERM, 2 on
    bad input)."""
    argv = list(sys.argv if argv is None else [PROG, *argv])
    if any(a in ("-h", "--help") for a in argv[1:]) and "--ros-args" not in argv:
        print(USAGE)
        return 0
    rclpy = import_rclpy(PROG)
    if rclpy is None:
        return 2
    context = init_context(rclpy, argv, PROG)
    if context is None:
        return 2
    return run_until_signal(
        rclpy, context, lambda: build_node_class()(context=context), PROG, threads=None
    )


if __name__ == "__main__":
    sys.exit(main())
