"""One GetPlan query on a map snapshot: checks, guidance, planning, poses (no rclpy here).

Positions go through :func:`lwplan_ompl.plan` (the same path as ``lwplan plan``), guided by
:meth:`GuidanceMap.from_model_async`: planning starts at once with uniform sampling and
switches to the network's map when it arrives, so guidance never costs waiting time.

SE(2) and Dubins plans need what :func:`lwplan_ompl.plan` fixes (start and goal yaw 0, a 2 m
turning radius, waypoints only while a Dubins motion is a curve between them), so for those
spaces the problem is built from the same public parts (:func:`lwplan_ompl.make_setup` with
the request's orientations and the configured radius, :func:`lwplan_ompl.make_planner`,
:func:`lwplan_ompl.use_guidance`) and the solution is sampled along its motions.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .. import (
    GuidanceFuture,
    GuidanceMap,
    LwplanError,
    OccupancyGrid,
    PlanResult,
    make_planner,
    make_setup,
    make_space,
    plan,
    seed_everything,
    set_objective,
    use_guidance,
    validate_task,
)
from ..planners import COUNTED_UNGUIDED, INFORMED_PLANNERS
from ..problem import check_point
from .occupancy import MapSnapshot
from .params import NodeConfig

#: OMPL's own step: this share of the space's maximum extent (its self-configuration).
OMPL_RANGE_FRACTION = 0.2


@dataclass
class QueryResult:
    """What one query produced.

    Attributes:
        poses: (N, 3) world (x, y, yaw) along the path, metres and radians; empty if none.
        result: the planner's report (length in metres, times in seconds, sample counts).
        guidance: the guidance map the plan used or was given (None when unguided, or when
            the map was not ready when planning ended: it is not waited for).
        grid: the planning grid (obstacles grown by the robot radius).
        goal: the goal actually planned to (moved within the request's tolerance, or as asked).
    """

    poses: np.ndarray
    result: PlanResult
    guidance: GuidanceMap | None
    grid: OccupancyGrid
    goal: tuple[float, float, float]


def range_cells(grid: OccupancyGrid, cfg: NodeConfig) -> float:
    """The tree step in cells: ``cfg.range`` metres, or OMPL's own (a fifth of the
    ``realvector`` space's maximum extent, the diagonal of the map) when it is 0."""
    if cfg.range > 0:
        return cfg.range / grid.resolution
    extent = make_space(grid, "realvector").getMaximumExtent()
    return OMPL_RANGE_FRACTION * extent / grid.resolution


def _check_points(grid: OccupancyGrid, start, goal, cfg: NodeConfig) -> None:
    """One-line reasons for a start or goal that cannot be planned from or to."""
    for label, p in (("start", start), ("goal", goal)):
        x, y = check_point(grid, label, p[:2])
        if not math.isfinite(p[2]):
            raise LwplanError(f"{label} orientation is not finite")
        if not grid.is_free(x, y) and cfg.robot_radius > 0:
            raise LwplanError(
                f"{label} ({x:g}, {y:g}) is inside an obstacle or within robot_radius "
                f"{cfg.robot_radius:g} m of one"
            )
    validate_task(grid, tuple(start[:2]), tuple(goal[:2]))


def goal_within_tolerance(
    grid: OccupancyGrid, start: tuple[float, float], goal: tuple[float, float], tolerance: float
) -> tuple[float, float]:
    """The free cell centre nearest to ``goal`` within ``tolerance`` metres that the start
    can reach (GetPlan's ``tolerance``); ``goal`` itself when it is already reachable.

    Raises:
        LwplanError: no such cell.
    """
    if grid.same_component(start, goal):
        return goal
    label = grid.component_of(*start)
    if label == 0 or not tolerance > 0:
        return goal  # validate_task names the problem
    r = int(math.ceil(tolerance / grid.resolution))
    row, col = grid.world_to_cell(*goal)
    r0, r1 = max(row - r, 0), min(row + r + 1, grid.height)
    c0, c1 = max(col - r, 0), min(col + r + 1, grid.width)
    if r0 >= r1 or c0 >= c1:
        return goal
    rows, cols = np.mgrid[r0:r1, c0:c1]
    x, y = grid.cell_to_world(rows, cols)
    d = np.hypot(x - goal[0], y - goal[1])
    ok = (grid.component_labels[r0:r1, c0:c1] == label) & (d <= tolerance)
    if not ok.any():
        raise LwplanError(
            f"goal ({goal[0]:g}, {goal[1]:g}) has no free cell the start can reach within "
            f"tolerance {tolerance:g} m"
        )
    i = int(np.argmin(np.where(ok, d, np.inf)))
    return float(x.flat[i]), float(y.flat[i])


def _guidance(grid, start, goal, cfg: NodeConfig):
    """A future of the network's map (None when unguided)."""
    if not cfg.guided:
        return None
    return GuidanceMap.from_model_async(
        grid,
        start,
        goal,
        checkpoint=cfg.model or None,
        device=cfg.device,
        backend=cfg.backend,
    )


def densify(xy: np.ndarray, step: float) -> np.ndarray:
    """Points along the polyline ``xy`` (N, 2) at most ``step`` apart, every vertex kept."""
    if len(xy) < 2:
        return xy
    out = [xy[:1]]
    for p, q in zip(xy[:-1], xy[1:], strict=True):
        n = max(1, int(math.ceil(float(np.hypot(*(q - p))) / step)))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(p + t * (q - p))
    return np.concatenate(out)


def headings(xy: np.ndarray, goal_yaw: float) -> np.ndarray:
    """Yaw of each point towards the next one; the last point takes ``goal_yaw``."""
    yaw = np.empty(len(xy))
    if len(xy) > 1:
        d = np.diff(xy, axis=0)
        yaw[:-1] = np.arctan2(d[:, 1], d[:, 0])
    if len(xy):
        yaw[-1] = goal_yaw
    return yaw


def _plan_oriented(grid, start, goal, cfg: NodeConfig, guidance) -> tuple[PlanResult, np.ndarray]:
    """SE(2) / Dubins: the request's orientations and the configured turning radius."""
    seed_everything(cfg.seed)
    ss = make_setup(
        grid,
        start[:2],
        goal[:2],
        space=cfg.space,
        turning_radius=cfg.turning_radius,
        start_yaw=start[2],
        goal_yaw=goal[2],
        check=True,  # a pose within the curved spaces' margin is refused in one line
    )
    si = ss.getSpaceInformation()
    guided = guidance is not None
    set_objective(ss, cfg.planner, guided)
    rc = cfg.range / grid.resolution if cfg.range > 0 else None
    p = make_planner(cfg.planner, si, guided=guided, range_cells=rc, resolution=grid.resolution)
    stats = None
    if guided:
        informed = p if cfg.planner in INFORMED_PLANNERS else None
        stats = use_guidance(
            ss, guidance, cfg.bias_factor, seed=cfg.seed, informed=informed, planner=p
        )
    elif cfg.planner in COUNTED_UNGUIDED:
        stats = use_guidance(ss, GuidanceMap.uniform(grid), 0.0, seed=cfg.seed)
    ss.setPlanner(p)
    t0 = time.perf_counter()
    status = ss.solve(float(cfg.time_limit))
    elapsed = time.perf_counter() - t0
    exact = bool(ss.haveExactSolutionPath()) and bool(status)
    poses = np.zeros((0, 3))
    length = math.nan
    if exact:
        path = ss.getSolutionPath()
        length = float(path.length())
        if cfg.interpolate or cfg.space == "dubins":
            path.interpolate(max(2, int(math.ceil(length / grid.resolution)) + 1))
        poses = np.array([(s.getX(), s.getY(), s.getYaw()) for s in path.getStates()])
    used, ready = None, None
    if guided:
        used = stats.guidance
        if stats.guidance_ready_at is not None:
            ready = stats.guidance_ready_at - t0
        if used is None and guidance.done() and guidance.error is None:
            used = guidance.result()  # ready, but after the last sample: what it cost
    res = PlanResult(
        planner=p.getName(),
        solved=exact,
        approximate=bool(ss.haveSolutionPath()) and not exact,
        path=poses[:, :2].copy(),
        path_length=length,
        samples=int(stats.samples if stats is not None else p.numIterations()),
        guided_samples=int(stats.guided_samples if stats is not None else 0),
        planning_time_s=elapsed,
        inference_time_s=(
            used.info.inference_time_s if used is not None else math.nan if guided else 0.0
        ),
        bias_factor=cfg.bias_factor if guided else 0.0,
        seed=cfg.seed,
        repaired=bool(used is not None and used.info.band_added),
        guidance_ready_s=ready,
    )
    return res, poses


def run_query(
    snapshot: MapSnapshot,
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    cfg: NodeConfig,
    tolerance: float = 0.0,
) -> QueryResult:
    """Plan from ``start`` to ``goal`` (world x, y in metres, yaw in radians) on ``snapshot``.

    Args:
        snapshot: the map the plan uses from beginning to end.
        start, goal: poses in the map's frame.
        cfg: the settings current when the request arrived.
        tolerance: metres the goal may move to reach a free cell the start can reach.

    Raises:
        LwplanError: a pose off the map, in an obstacle, not finite, or not reachable.
    """
    grid = snapshot.grid(cfg.occupied_threshold, cfg.unknown_is_free, cfg.robot_radius)
    start = tuple(float(v) for v in start)
    goal = tuple(float(v) for v in goal)
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise LwplanError(f"tolerance must be >= 0 metres, got {tolerance}")
    for label, p in (("start", start), ("goal", goal)):
        if not all(math.isfinite(v) for v in p):
            raise LwplanError(f"{label} pose {p} is not finite")
    check_point(grid, "start", start[:2])
    if tolerance > 0 and grid.contains(*goal[:2]):
        goal = (*goal_within_tolerance(grid, start[:2], goal[:2], tolerance), goal[2])
    _check_points(grid, start, goal, cfg)
    guidance = _guidance(grid, start[:2], goal[:2], cfg)
    if cfg.space == "realvector":
        res = plan(
            grid,
            start[:2],
            goal[:2],
            planner=cfg.planner,
            guidance=guidance,
            bias_factor=cfg.bias_factor,
            time_limit=cfg.time_limit,
            seed=cfg.seed,
            space="realvector",
            range_cells=range_cells(grid, cfg),
        )
        if res.solved:
            xy = densify(res.path, grid.resolution) if cfg.interpolate else res.path
            poses = np.column_stack([xy, headings(xy, goal[2])])
        else:
            poses = np.zeros((0, 3))
    else:
        res, poses = _plan_oriented(grid, start, goal, cfg, guidance)
    used = None
    # a map still being made when planning ended is not waited for: the answer goes out now,
    # without that map (no guidance message; inference time NaN)
    if isinstance(guidance, GuidanceFuture) and guidance.done() and guidance.error is None:
        used = guidance.result()
    return QueryResult(poses, res, used, grid, goal)
