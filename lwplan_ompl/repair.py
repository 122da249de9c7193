"""Connected guidance: make the sampled region join start and goal.

A guidance map helps a planner only if the region it samples (the *support*: cells whose value
is at least the map's threshold, on free cells of the map the planner sees) leads from start to
goal. A network that is unsure draws one blob at the start and one at the goal, or a region
inside a trap, and a planner biased towards it is then worse than one that samples uniformly.
:func:`connect` checks whether start and goal lie in one 8-connected component of the support
and, if not, adds a *route band* joining them.

The route is the least-cost path over free cells from the start's cell to the goal's (a step
costs the mean of its two cells' costs times its length; the compiled A* of
``native_src/route_search.hpp`` steps to 16 neighbours, knight's moves included, so that the
route's cost follows its Euclidean length and of many equally short grid routes it keeps the
one that goes the shortest path's way round the obstacles; without the compiled part
scikit-image's ``MCP_Geometric`` steps to 8), with
the per-cell cost ``1 + cost_weight * (1 - p)`` for guidance value ``p``. The constant 1 keeps
the route short where the network says nothing, and the weight (default 20) makes a cell the
network is sure of 21 times cheaper than an empty one, so the route follows the network's
region wherever it has one and crosses unguided space only to join its pieces. (``-log p``
would make a confident region free to wander in, and give no length term there.)

The band (``band_cells`` wide, value 1) is a share of the map's guided draws: with
``route_share`` q, a guided draw lands on the band with probability q and follows the network's
own weights otherwise. A thin band joined to the raw map by ``max`` gets few draws next to the
network's blobs (measured: still 2.3x uniform's samples on a gaps map), so the share is fixed
instead. By default the band is added to every map, also to those whose support already
joins start and goal: the route is the network's most likely corridor, and drawing half the
guided samples there helped more often than it hurt. The defaults (``always``, q = 0.5, 3
cells) were chosen on real maps from outside the training data by
``python -m benchmarks.studies.repair_options`` (RRT's samples to a first solution, 44 tasks,
``benchmarks/results/repair_options.json``: at the paper's 2-cell step the median over tasks
of the ratio to uniform sampling was 0.62 with the band always added against 0.71 with it
added only when disconnected and 0.73 for the raw map, worst task 1.13 against 1.55 and 2.07)
and ``--planner RRTstar`` (time to 1.05 x the optimum, ``repair_options_rrtstar.json``: at
the 2-cell step the always-added band reached it on 9 of 13 tasks against 5 for the raw map;
at OMPL's default range, where small maps converge in a few milliseconds anyway, no option
was better on every task: see the README).

The band is painted along the route *pulled taut* (``taut``, on by default): :func:`taut_route`
keeps the route's way round every obstacle and replaces its 8-connected cell steps by straight
collision-free segments, so the band lies along the shortest path of that way round rather than
along a grid path, which on open ground can run several cells off it (a staircase, or an L along a
wall where the straight line is free). RRT* converges to near-optimal paths only with samples near
them, and the band holds half of the guided draws. Chosen on validation maps by ``python -m
benchmarks.studies.repair_options --dataset data/val16k --per-family 4 --planner RRTstar --time 1`` (20
maps of our generator's validation set, RRT* seconds to 1.05 x the optimum, 5 seeds, models 0.8
and 0.7 side by side; ``benchmarks/results/repair_options_val16k_rrtstar_model0.{8,7}.json``):
at the paper's 2-cell step the median ratio to uniform sampling was 0.02x / 0.03x (model 0.8 / 0.7) with
the taut band against 0.06x / 0.05x for the grid band, worst task 0.10x / 0.13x against 0.75x /
0.19x; at OMPL's default range, where all but the mazes converge in 1-30 ms, 0.37x / 0.43x against
0.56x / 0.52x (worst 1.99x / 2.82x against 1.32x / 2.45x, all on tasks of at most 25 ms). The
straightening (exact segment checks from each kept cell, found by doubling and halving the jump)
adds 0.4 ms at 128 cells and 3 ms at 512 to the repair (``python -m benchmarks.studies.repair_speed``,
``benchmarks/results/repair_speed.json``); where the painted band does not join start and goal (its
line cut by a corner), the grid band is used. Large maps routed on blocks keep the block band.
The share (0.5) and width (3 cells) were swept again with the taut band on the same validation
tasks and kept (``repair_options_val16k_taut_sweep_model0.{8,7}.json``, README).

The compiled search never steps diagonally between two obstacles touching at a corner
(8-connected on the grid, but no straight motion passes there). A route that does (the
scikit-image search's) is replaced by the least-cost 4-connected route, which never does; the
taut band straightens its steps anyway.

Maps above 96 cells: the search runs on a coarse grid first (longer side at most
``coarse_cells``, a coarse cell free when any of its cells is) and then on the full grid inside a
corridor around the coarse route; only if the corridor does not hold a path (a wall thinner
than a coarse cell) the full grid is searched. The band is always painted on free cells of the
full grid, never on obstacles.

Large maps (more than ``large_cells``, e.g. a 200 m ROS map at 5 cm: 4000 x 4000): a full-grid
search would take seconds and gigabytes, and the network saw such a map shrunk to 128 cells
anyway. The route is then found on blocks (longer side ``large_side``), a block usable only
when all its cells are free, so that neighbouring usable blocks always join at full
resolution; the band is the route's blocks (on their free cells). A diagonal step past two unusable
blocks is replaced as at full resolution (the 4-connected block route), since it may cross
a corner pinch. Passages narrower than about
two blocks are closed on that grid; if the blocks hold no route, or the band does not join
start and goal at full resolution (a start or goal in a block with an obstacle), the map gets
no band, with one warning.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import cv2
import numpy as np

from . import native
from .errors import LwplanError
from .grid import OccupancyGrid


@dataclass(frozen=True)
class RepairConfig:
    """How guidance is made connected.

    Attributes:
        cost_weight: ``a`` in the per-cell route cost ``1 + a * (1 - p)`` (>= 0).
        band_cells: width of the route band, cells (>= 1).
        route_share: share of guided draws that land on the route band, in (0, 1].
        always: add the route band also when the support already joins start and goal
            (default: measured to help more often than not, see the module docstring).
        coarse_cells: longer side of the coarse search grid, cells; maps no larger than this
            are searched at full resolution in one pass.
        large_cells: maps with more cells than this (default 2^20, a 1024 x 1024 map) are
            routed on blocks only (see the module docstring), never at full resolution.
        large_side: longer side of the block grid for such maps, cells.
        taut: paint the band along the route pulled taut (:func:`taut_route`: straight
            collision-free segments between some of its cells, so the band follows the
            shortest path of the route's way round the obstacles) instead of along the
            8-connected grid route itself (default; see the module docstring).
    """

    cost_weight: float = 20.0
    band_cells: float = 3.0
    route_share: float = 0.5
    always: bool = True
    coarse_cells: int = 96
    large_cells: int = 1 << 20
    large_side: int = 512
    taut: bool = True

    def __post_init__(self) -> None:
        if not (self.cost_weight >= 0 and math.isfinite(self.cost_weight)):
            raise LwplanError(f"repair cost weight must be >= 0, got {self.cost_weight}")
        if not (self.band_cells >= 1 and math.isfinite(self.band_cells)):
            raise LwplanError(f"repair band width must be >= 1 cell, got {self.band_cells}")
        if not (0.0 < self.route_share <= 1.0):
            raise LwplanError(f"repair route share must be in (0, 1], got {self.route_share}")
        if self.coarse_cells < 16 or self.large_side < 16:
            raise LwplanError(
                f"repair coarse grids must be >= 16 cells, got {self.coarse_cells}, "
                f"{self.large_side}"
            )


@dataclass(frozen=True)
class Repair:
    """The outcome of :func:`connect`.

    Attributes:
        connected_before: the support already joined start and goal.
        repaired: a route band was added.
        band: (H, W) bool, the band's cells (all False when not repaired).
        route: (N, 2) int (row, col) cells of the route, start to goal (empty when not repaired).
        corners: (K, 2) int (row, col) cells of the taut route the band was painted along
            (start, bends, goal; empty when the band follows ``route`` itself).
        time_s: seconds the check and the repair took.
    """

    connected_before: bool
    repaired: bool
    band: np.ndarray
    route: np.ndarray
    time_s: float
    corners: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))


def task_cells(
    grid: OccupancyGrid, start: tuple[float, float], goal: tuple[float, float]
) -> tuple[tuple[int, int], tuple[int, int]]:
    """The (row, col) cells of start and goal, checked to be free and mutually reachable.

    Raises:
        LwplanError: a point off the map or in an obstacle, or the two in different free
            components (no path exists).
    """
    cells = []
    for label, p in (("start", start), ("goal", goal)):
        try:
            x, y = float(p[0]), float(p[1])
        except (TypeError, ValueError, IndexError):
            raise LwplanError(f"{label} must be a world point (x, y), got {p!r}") from None
        if not grid.is_free(x, y):
            where = "outside the map" if not grid.contains(x, y) else "inside an obstacle"
            raise LwplanError(f"{label} ({x:g}, {y:g}) is {where}")
        cells.append(grid.world_to_cell(x, y))
    (rs, cs), (rg, cg) = cells
    labels = grid.component_labels
    if labels[rs, cs] != labels[rg, cg]:
        raise LwplanError(
            f"start ({start[0]:g}, {start[1]:g}) and goal ({goal[0]:g}, {goal[1]:g}) are in "
            "different free components: no path exists"
        )
    return (rs, cs), (rg, cg)


def support_connects(support: np.ndarray, s: tuple[int, int], g: tuple[int, int]) -> bool:
    """True when cells ``s`` and ``g`` lie in one 8-connected component of ``support``
    (both cells count as part of it: the planner's tree starts there anyway)."""
    sup = support.astype(np.uint8)
    sup[s] = 1
    sup[g] = 1
    _, labels = cv2.connectedComponents(sup, connectivity=8)
    return bool(labels[s] == labels[g])


def _least_cost_route(
    cost: np.ndarray, s: tuple[int, int], g: tuple[int, int], diagonal: bool = True
) -> np.ndarray | None:
    """Least-cost route over finite-cost cells, or None if there is none: (N, 2) int64
    (row, col) cells, ``s`` to ``g``, 8-connected (4-connected without ``diagonal``).

    Where the compiled part is in use, its A* (:func:`~lwplan_ompl.native.route_search`): with
    ``diagonal`` over a 16-neighbourhood (knight's moves written as two steps; no diagonal step
    through a corner pinch), so the route follows the shortest path's way round the obstacles.
    Else, and where only corner pinches join ``s`` and ``g``, scikit-image's ``MCP_Geometric``
    over the 8-neighbourhood (corner pinches allowed; the callers replace such a route where
    they can). Without ``diagonal`` both search the same 4-neighbourhood.
    """
    search = native.route_search()
    if search is not None:
        c = np.ascontiguousarray(cost, dtype=np.float64)
        h, w = c.shape
        out = search(c, h, w, int(s[0]), int(s[1]), int(g[0]), int(g[1]), bool(diagonal))
        if out is not None:
            return np.frombuffer(out[0], dtype=np.int64).reshape(-1, 2).copy()
        if not diagonal or not support_connects(np.isfinite(c), s, g):
            return None  # no route at all (the 8-connected check costs far less than a search)
        # no route without corner pinches: the 8-neighbourhood's, through them
    from skimage.graph import MCP_Geometric

    mcp = MCP_Geometric(cost, fully_connected=diagonal)
    cum, _ = mcp.find_costs([s], [g])
    if not np.isfinite(cum[g]):
        return None
    return np.asarray(mcp.traceback(g), dtype=np.int64)


def _coarse_route(
    cost: np.ndarray, free: np.ndarray, s: tuple[int, int], g: tuple[int, int], f: int
) -> np.ndarray | None:
    """Route on a grid ``f`` times coarser (a coarse cell is free if any of its cells is; its
    cost is the mean of its free cells' costs), in coarse cells."""
    h, w = free.shape
    hh, ww = -(-h // f), -(-w // f)
    pad_free = np.zeros((hh * f, ww * f), dtype=bool)
    pad_free[:h, :w] = free
    pad_cost = np.zeros((hh * f, ww * f), dtype=np.float64)
    pad_cost[:h, :w] = np.where(free, cost, 0.0)
    blocks_free = pad_free.reshape(hh, f, ww, f).sum(axis=(1, 3))
    blocks_cost = pad_cost.reshape(hh, f, ww, f).sum(axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        coarse = np.where(blocks_free > 0, blocks_cost / np.maximum(blocks_free, 1), np.inf)
    return _least_cost_route(coarse, (s[0] // f, s[1] // f), (g[0] // f, g[1] // f))


def find_route(
    prob: np.ndarray,
    free: np.ndarray,
    s: tuple[int, int],
    g: tuple[int, int],
    cfg: RepairConfig,
) -> np.ndarray:
    """The least-cost route from cell ``s`` to cell ``g`` (see the module docstring).

    Args:
        prob: (H, W) guidance values in [0, 1].
        free: (H, W) bool, True = free.
        s, g: (row, col) cells, free and in one free component.
        cfg: the repair settings.

    Returns:
        (N, 2) int64 (row, col) cells, from ``s`` to ``g``, all free, 8-connected.

    Raises:
        LwplanError: no route exists (start and goal not connected in free space).
    """
    cost = np.where(free, 1.0 + cfg.cost_weight * (1.0 - prob.astype(np.float64)), np.inf)
    h, w = free.shape
    f = math.ceil(max(h, w) / cfg.coarse_cells)
    route = None
    if f > 1:
        coarse = _coarse_route(cost, free, s, g, f)
        if coarse is not None:
            corridor = np.zeros(((h + f - 1) // f, (w + f - 1) // f), dtype=np.uint8)
            corridor[coarse[:, 0], coarse[:, 1]] = 1
            corridor = cv2.dilate(corridor, np.ones((3, 3), np.uint8))
            mask = np.kron(corridor, np.ones((f, f), np.uint8))[:h, :w].astype(bool)
            # a coarse cell is free when any of its cells is, so the corridor can cross a wall
            # that has no gap at full resolution: then skip its (futile) search
            if support_connects(mask & free, s, g):
                route = _least_cost_route(np.where(mask, cost, np.inf), s, g)
    if route is None:
        route = _least_cost_route(cost, s, g)
    if route is None:
        raise LwplanError("start and goal are not connected in free space: no route for guidance")
    if pinch_steps(route, free).any():
        # a diagonal step between two obstacles that touch at a corner: 8-connected on the
        # grid, but no straight motion passes there, so a band through it leads the planner
        # into a dead end. The 4-connected route never takes such a step (kept only if one
        # exists: without it the two cells are joined through pinches alone)
        straight = _least_cost_route(cost, s, g, diagonal=False)
        if straight is not None:
            route = straight
    return route


def pinch_steps(route: np.ndarray, free: np.ndarray) -> np.ndarray:
    """(N - 1,) bool: which steps of an 8-connected route are diagonal steps between two
    occupied cells (obstacles touching at the corner the step crosses)."""
    a, b = route[:-1], route[1:]
    diagonal = (a[:, 0] != b[:, 0]) & (a[:, 1] != b[:, 1])
    return diagonal & ~free[a[:, 0], b[:, 1]] & ~free[b[:, 0], a[:, 1]]


def block_band(
    prob: np.ndarray, free: np.ndarray, s: tuple[int, int], g: tuple[int, int], cfg: RepairConfig
) -> tuple[np.ndarray, np.ndarray] | None:
    """The route band of a large map, found on all-free blocks (see the module docstring).

    Returns:
        ((H, W) bool band on free cells, (N, 2) int64 (row, col) full-grid cells at the centres
        of the route's blocks), or None if the blocks hold no route that joins start and goal.
    """
    h, w = free.shape
    f = math.ceil(max(h, w) / cfg.large_side)
    hh, ww = -(-h // f), -(-w // f)
    pad = np.zeros((hh * f, ww * f), dtype=bool)
    pad[:h, :w] = free
    usable = pad.reshape(hh, f, ww, f).all(axis=(1, 3))
    bs, bg = (s[0] // f, s[1] // f), (g[0] // f, g[1] // f)
    usable[bs] = usable[bg] = True  # the route starts and ends in the task's blocks
    p = cv2.resize(prob.astype(np.float32), (ww, hh), interpolation=cv2.INTER_AREA)
    cost = np.where(usable, 1.0 + cfg.cost_weight * (1.0 - p.astype(np.float64)), np.inf)
    route = _least_cost_route(cost, bs, bg)
    if route is None:
        return None
    if pinch_steps(route, usable).any():
        # a diagonal step past two unusable blocks may cross a corner pinch at full
        # resolution (see find_route): the 4-connected block route never does
        straight = _least_cost_route(cost, bs, bg, diagonal=False)
        route = route if straight is None else straight
    blocks = np.zeros((hh, ww), dtype=np.uint8)
    blocks[route[:, 0], route[:, 1]] = 1
    band = cv2.resize(blocks, (ww * f, hh * f), interpolation=cv2.INTER_NEAREST)[:h, :w] > 0
    band &= free
    if not support_connects(band, s, g):
        return None
    centres = np.minimum(route * f + f // 2, np.array([h - 1, w - 1]))
    return band, centres


def paint_band(route: np.ndarray, free: np.ndarray, width: float) -> np.ndarray:
    """(H, W) bool: the cells within ``width / 2`` cells of the route, free cells only."""
    band = np.zeros(free.shape, dtype=np.uint8)
    band[route[:, 0], route[:, 1]] = 1
    r = int(round((width - 1) / 2))
    if r > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        band = cv2.dilate(band, k)
    return band.astype(bool) & free


def taut_route(route: np.ndarray, grid: OccupancyGrid) -> np.ndarray:
    """The route pulled taut: a few of its cells joined by straight collision-free segments.

    From each kept cell the walk jumps to the farthest later cell of the route that a straight
    segment between the two cells' centres reaches without touching an obstacle (exact checks,
    :class:`~lwplan_ompl.segments.SegmentChecker`'s walk, compiled where the compiled part is in
    use; the farthest one found by doubling the jump
    and then halving it, which may stop short of the farthest one where sight lines along the
    route come and go). A diagonal step of the route between two obstacles that touch at a
    corner is kept as a step. The result goes the route's way round every obstacle and is
    close to the shortest path that does.

    Args:
        route: (N, 2) int (row, col) cells, 8-connected, start to goal.
        grid: the map the route lies on.

    Returns:
        (K, 2) int64 (row, col) cells of the route: the first, the bends, the last.
    """
    from .segments import SegmentChecker

    n = len(route)
    if n <= 2:
        return np.asarray(route, dtype=np.int64)
    xs, ys = grid.cell_to_world(route[:, 0], route[:, 1])
    xs, ys = xs.tolist(), ys.tolist()
    if native.status().enabled:
        # the compiled walk, step for step the Python one's (the grid's copy, made once per
        # grid: make_setup has made it already where the compiled checks are in use)
        hit = native.native_grid(grid).first_hit

        def sees(i: int, j: int) -> bool:
            return hit(xs[i], ys[i], xs[j], ys[j]) is None

    else:
        checker = SegmentChecker(grid)

        def sees(i: int, j: int) -> bool:
            return checker.segment_free(xs[i], ys[i], xs[j], ys[j])

    keep = [0]
    i = 0
    while i < n - 1:
        lo, step = i + 1, 1  # lo: a cell seen from i (the next one counts as seen)
        while lo + step <= n - 1 and sees(i, lo + step):
            lo += step
            step *= 2
        hi = min(lo + step, n)  # first cell known not to be seen (n: none past the end)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if sees(i, mid):
                lo = mid
            else:
                hi = mid
        keep.append(lo)
        i = lo
    return np.asarray(route, dtype=np.int64)[keep]


def paint_polyline(corners: np.ndarray, free: np.ndarray, width: float) -> np.ndarray:
    """(H, W) bool: the cells within about ``width / 2`` cells of the polyline through the
    cells ``corners`` ((K, 2) int (row, col)), free cells only."""
    line = np.zeros(free.shape, dtype=np.uint8)
    pts = np.ascontiguousarray(corners[:, ::-1], dtype=np.int32).reshape(-1, 1, 2)
    cv2.polylines(line, [pts], isClosed=False, color=1, thickness=1, lineType=cv2.LINE_8)
    return paint_band(np.argwhere(line > 0), free, width)


def connect(
    prob: np.ndarray,
    support: np.ndarray,
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    cfg: RepairConfig | None = None,
) -> Repair:
    """Check that the support joins start and goal, and find a route band if it does not.

    Args:
        prob: (H, W) float guidance values in [0, 1] on ``grid``.
        support: (H, W) bool, the cells that get guided samples.
        grid: the map the planner sees (robot radius already applied).
        start, goal: world (x, y), metres.
        cfg: settings (default :class:`RepairConfig`).

    Returns:
        A :class:`Repair`; the caller mixes the band into the map's sampling weights.

    Raises:
        LwplanError: start or goal not free, or not connected in free space.
    """
    cfg = cfg or RepairConfig()
    t0 = time.perf_counter()
    s, g = task_cells(grid, start, goal)
    before = support_connects(support, s, g)
    if before and not cfg.always:
        empty = np.zeros(grid.shape, dtype=bool)
        return Repair(True, False, empty, np.zeros((0, 2), np.int64), time.perf_counter() - t0)
    if grid.height * grid.width > cfg.large_cells:
        found = block_band(prob, grid.free, s, g, cfg)
        if found is None and not before:  # a map that joins them needs no band: no warning
            warnings.warn(
                f"guidance repair: no route on the {grid.height}x{grid.width} map's blocks "
                "joins start and goal (a passage narrower than a block); the map gets no band",
                RuntimeWarning,
                stacklevel=3,
            )
        if found is None:
            empty = np.zeros(grid.shape, dtype=bool)
            return Repair(
                before, False, empty, np.zeros((0, 2), np.int64), time.perf_counter() - t0
            )
        band, route = found
        return Repair(before, True, band, route, time.perf_counter() - t0)
    route = find_route(prob, grid.free, s, g, cfg)
    band, corners = route_band_cells(route, grid, s, g, cfg)
    return Repair(before, True, band, route, time.perf_counter() - t0, corners)


def route_band_cells(
    route: np.ndarray,
    grid: OccupancyGrid,
    s: tuple[int, int],
    g: tuple[int, int],
    cfg: RepairConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """The band of a full-resolution route: along the route pulled taut when ``cfg.taut`` and
    that band joins cells ``s`` and ``g``, else along the grid route itself.

    Returns:
        ((H, W) bool band on free cells, (K, 2) int64 corners of the taut route; empty when
        the band follows the grid route).
    """
    if cfg.taut:
        corners = taut_route(route, grid)
        straight = paint_polyline(corners, grid.free, cfg.band_cells)
        if support_connects(straight, s, g):
            return straight, corners
    return paint_band(route, grid.free, cfg.band_cells), np.zeros((0, 2), np.int64)


def route_band(
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    cfg: RepairConfig | None = None,
) -> Repair:
    """The band along the shortest route from ``start`` to ``goal``, with no guidance values:
    the band :func:`connect` adds to a map that holds nothing (every free cell costs the same,
    so the route is the shortest 8-connected one, then pulled taut). Large maps (more than
    ``cfg.large_cells``) are routed on blocks, as :func:`connect` does; where the blocks hold no
    route (a passage narrower than about two blocks) the full grid is searched instead, which
    takes seconds on a 4000 x 4000 map but always finds the route.

    Args:
        grid: the map the planner sees.
        start, goal: world (x, y), metres.
        cfg: band width, taut band, coarse grids (default :class:`RepairConfig`; the cost
            weight, share and ``always`` do not apply).

    Returns:
        A :class:`Repair` with ``repaired`` True and the band in ``band``.

    Raises:
        LwplanError: start or goal off the map or in an obstacle, or the two in different free
            components.
    """
    cfg = cfg or RepairConfig()
    t0 = time.perf_counter()
    s, g = task_cells(grid, start, goal)
    zeros = np.zeros(grid.shape, dtype=np.float32)
    if grid.height * grid.width > cfg.large_cells:
        found = block_band(zeros, grid.free, s, g, cfg)
        if found is not None:
            band, route = found
            return Repair(False, True, band, route, time.perf_counter() - t0)
    route = find_route(zeros, grid.free, s, g, cfg)
    band, corners = route_band_cells(route, grid, s, g, cfg)
    return Repair(False, True, band, route, time.perf_counter() - t0, corners)
