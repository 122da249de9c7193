"""Near-optimal path length of a task: a visibility graph over obstacle corners.

Method (all collision checks use the project's exact segment checker,
:class:`lwplan_ompl.SegmentChecker`, so the reference path is valid for the planners too):

1. **Grid path.** Dijkstra on the 16-connected graph of free cell centres (moves of (0, 1),
   (1, 1) and (1, 2) cells in every direction; a move is allowed only when its straight segment
   is free). This fixes the route (which way round each obstacle) and fails when the goal is
   unreachable.
2. **Visibility graph.** Obstacles are unions of grid cells, so a shortest path in the plane
   bends only at *reflex corners* of the free space: grid points where exactly one of the four
   cells around is occupied. Each such corner is moved ``EPS`` cells diagonally into free space
   (the checker counts a point on a cell boundary as inside the cell). Corners within ``band``
   cells of the grid path, plus start and goal, are the vertices; two vertices are joined when
   the segment between them is free and *tangent* at every corner end (a taut path never bends
   at a corner whose obstacle lies on both sides of it). Dijkstra on this graph gives the path.
3. **Band growth.** The band is doubled until the length no longer improves (or the band covers
   the whole map).

How close this is to the true optimum: the result is a collision-free path, so it is an upper
bound. Whenever the corners of a true shortest path lie inside the final band (always once the
band covers the map), it *is* a shortest path up to the corner offsets, i.e. at most
``2 * sqrt(2) * EPS`` cells (3e-3 cells) longer per bend. On the maps of the tests it matches
a brute-force visibility graph over all corners of the map to 1e-9.

Also here: :func:`oracle_band`, the "perfect guidance" of a task without a dataset mask: every
free cell within a few cells of the near-optimal path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from lwplan_ompl import OccupancyGrid, SegmentChecker

#: Offset of a corner vertex into free space, in cells.
EPS = 1e-3
#: First band half-width in cells (doubled until the length stops improving).
DEFAULT_BAND = 6.0
#: Candidate pairs above which the band stops growing (bounds the time on huge maps).
MAX_PAIRS = 4_000_000

_MOVES = [
    (dr, dc)
    for dr in range(-2, 3)
    for dc in range(-2, 3)
    if (dr, dc) != (0, 0) and math.gcd(abs(dr), abs(dc)) == 1
]


@dataclass(frozen=True)
class OptimalPath:
    """A near-optimal path of a task.

    Attributes:
        length: metres (world units); ``inf`` when the goal is unreachable.
        path: (N, 2) world (x, y) waypoints in metres, start first (empty when unreachable).
        grid_length: metres, length of the 16-connected grid path (centre to centre plus the
            two end pieces), for reference.
        vertices: number of corner vertices in the final visibility graph.
        band: final band half-width in cells.
    """

    length: float
    path: np.ndarray
    grid_length: float
    vertices: int
    band: float


def _move_cells(dr: int, dc: int) -> list[tuple[int, int]]:
    """Cells (relative to the source cell) that the checker visits on the centre-to-centre
    segment of a move, found by asking the checker itself on a small probe grid."""
    size = 7
    o = 3
    crossed = []
    for r in range(size):
        for c in range(size):
            free = np.ones((size, size), dtype=bool)
            free[r, c] = False
            chk = SegmentChecker(OccupancyGrid(free))
            if (r, c) in ((o, o), (o + dr, o + dc)):
                crossed.append((r - o, c - o))
                continue
            if chk.first_hit(o + 0.5, o + 0.5, o + dc + 0.5, o + dr + 0.5) is not None:
                crossed.append((r - o, c - o))
    return crossed


_MOVE_CELLS = {m: _move_cells(*m) for m in _MOVES}


def _shifted(free: np.ndarray, dr: int, dc: int) -> np.ndarray:
    """out[r, c] = free[r + dr, c + dc] (False outside the map)."""
    h, w = free.shape
    out = np.zeros_like(free)
    rs, re_ = max(0, -dr), min(h, h - dr)
    cs, ce = max(0, -dc), min(w, w - dc)
    if rs < re_ and cs < ce:
        out[rs:re_, cs:ce] = free[rs + dr : re_ + dr, cs + dc : ce + dc]
    return out


def grid_path(
    free: np.ndarray, start_cell: tuple[int, int], goal_cell: tuple[int, int]
) -> tuple[float, list[tuple[int, int]]]:
    """16-connected Dijkstra over free cells.

    Args:
        free: (H, W) bool, True = free.
        start_cell, goal_cell: (row, col).

    Returns:
        (length in cells centre to centre, list of (row, col)); ``(inf, [])`` if unreachable.
    """
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, wts = [], [], []
    for (dr, dc), cells in _MOVE_CELLS.items():
        ok = free.copy()
        for rr, cc in cells:
            ok &= _shifted(free, rr, cc)
        src = idx[ok]
        rows.append(src)
        cols.append(src + dr * w + dc)
        wts.append(np.full(src.size, math.hypot(dr, dc)))
    graph = coo_matrix(
        (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w)
    ).tocsr()
    s = start_cell[0] * w + start_cell[1]
    g = goal_cell[0] * w + goal_cell[1]
    dist, pred = dijkstra(graph, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return math.inf, []
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    path.reverse()
    return float(dist[g]), [divmod(int(i), w) for i in path]


def reflex_corners(free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reflex corners of the free space.

    Returns:
        (points (N, 2) continuous cell coordinates (x = col, y = row), already moved ``EPS``
        into free space; quadrant signs (N, 2) (sx, sy) pointing from the corner towards its
        one occupied cell).
    """
    occ = ~free
    # grid point (i, j) for 1 <= i < H, 1 <= j < W touches cells (i-1|i, j-1|j)
    nw, ne = occ[:-1, :-1], occ[:-1, 1:]
    sw, se = occ[1:, :-1], occ[1:, 1:]
    count = nw.astype(int) + ne + sw + se
    pts, quads = [], []
    for cell, (sx, sy) in ((nw, (-1, -1)), (ne, (1, -1)), (sw, (-1, 1)), (se, (1, 1))):
        ii, jj = np.nonzero((count == 1) & cell)
        if ii.size:
            x = jj + 1 - sx * EPS
            y = ii + 1 - sy * EPS
            pts.append(np.column_stack([x, y]))
            quads.append(np.tile([sx, sy], (ii.size, 1)))
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2), dtype=int)
    return np.concatenate(pts).astype(float), np.concatenate(quads)


def _visibility_path(
    checker: SegmentChecker, pts: np.ndarray, quads: np.ndarray, to_world
) -> tuple[float, list[int]]:
    """Shortest path from vertex 0 (start) to vertex 1 (goal) in the visibility graph.

    ``pts`` are cell coordinates; ``quads`` is (0, 0) for start and goal (no tangent rule)."""
    n = len(pts)
    i, j = np.triu_indices(n, k=1)
    d = pts[j] - pts[i]
    prod = d[:, 0] * d[:, 1]
    q_i = quads[i, 0] * quads[i, 1]
    q_j = quads[j, 0] * quads[j, 1]
    keep = (prod * q_i <= 0) & (prod * q_j <= 0)
    i, j = i[keep], j[keep]
    wx, wy = to_world(pts[:, 0], pts[:, 1])
    first_hit = checker.first_hit
    ok = np.fromiter(
        (
            first_hit(wx[a], wy[a], wx[b], wy[b]) is None
            for a, b in zip(i.tolist(), j.tolist(), strict=True)
        ),
        dtype=bool,
        count=i.size,
    )
    i, j = i[ok], j[ok]
    wts = np.hypot(*(pts[j] - pts[i]).T)
    graph = coo_matrix(
        (np.concatenate([wts, wts]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n)
    ).tocsr()
    dist, pred = dijkstra(graph, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        return math.inf, []
    path = [1]
    while path[-1] != 0:
        path.append(int(pred[path[-1]]))
    path.reverse()
    return float(dist[1]), path


def near_optimal_path(
    grid: OccupancyGrid,
    start: tuple[float, float],
    goal: tuple[float, float],
    band: float = DEFAULT_BAND,
    all_corners: bool = False,
) -> OptimalPath:
    """Near-optimal path of one task (method and accuracy: see the module docstring).

    Args:
        grid: the map.
        start, goal: world (x, y) metres.
        band: first band half-width in cells.
        all_corners: use every reflex corner of the map (brute force; for checks on small maps).

    Returns:
        An :class:`OptimalPath` (``length = inf`` when the goal is unreachable).
    """
    res = grid.resolution
    ox, oy = grid.origin
    sx, sy = grid.world_to_cells_float(*start)
    gx, gy = grid.world_to_cells_float(*goal)
    sc = grid.world_to_cell(*start)
    gc = grid.world_to_cell(*goal)
    checker = SegmentChecker(grid)

    def to_world(x, y):
        return ox + np.asarray(x) * res, oy + np.asarray(y) * res

    if not (grid.is_free(*start) and grid.is_free(*goal)):
        return OptimalPath(math.inf, np.zeros((0, 2)), math.inf, 0, 0.0)
    if checker.segment_free(start[0], start[1], goal[0], goal[1]):
        d = math.hypot(goal[0] - start[0], goal[1] - start[1])
        return OptimalPath(d, np.array([start, goal], float), d, 0, 0.0)
    glen, cells = grid_path(grid.free, sc, gc)
    if not cells:
        return OptimalPath(math.inf, np.zeros((0, 2)), math.inf, 0, 0.0)
    grid_len = (
        glen
        + math.hypot(sx - sc[1] - 0.5, sy - sc[0] - 0.5)
        + math.hypot(gx - gc[1] - 0.5, gy - gc[0] - 0.5)
    ) * res
    corners, quads = reflex_corners(grid.free)
    # distance (cells) from every grid point to the grid path's cells
    on_path = np.ones(grid.shape, np.uint8)
    for r, c in cells:
        on_path[r, c] = 0
    dist = cv2.distanceTransform(on_path, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    cr = np.clip(np.floor(corners[:, 1]).astype(int), 0, grid.height - 1)
    cc = np.clip(np.floor(corners[:, 0]).astype(int), 0, grid.width - 1)
    corner_dist = dist[cr, cc]
    best = (math.inf, [], None, 0)
    b = band
    max_dist = float(corner_dist.max()) if corner_dist.size else 0.0
    while True:
        sel = np.ones(len(corners), bool) if all_corners else corner_dist <= b
        pts = np.concatenate([[[sx, sy], [gx, gy]], corners[sel]])
        qs = np.concatenate([np.zeros((2, 2), int), quads[sel]])
        length, vpath = _visibility_path(checker, pts, qs, to_world)
        if length < best[0] - 1e-9:
            best = (length, vpath, pts, int(sel.sum()))
            improved = True
        else:
            improved = False
        n = int(sel.sum()) + 2
        if all_corners or b >= max_dist or not improved or (2 * n) ** 2 / 2 > MAX_PAIRS:
            break
        b *= 2
    length, vpath, pts, nv = best
    if not vpath:  # cannot happen when the grid path exists, but stay safe
        return OptimalPath(math.inf, np.zeros((0, 2)), grid_len, nv, b)
    wx, wy = to_world(pts[vpath, 0], pts[vpath, 1])
    path = np.column_stack([wx, wy])
    path[0], path[-1] = start, goal
    return OptimalPath(length * res, path, grid_len, nv, b)


def oracle_band(grid: OccupancyGrid, path: np.ndarray, radius_cells: float = 3.0) -> np.ndarray:
    """ "Perfect guidance": 1.0 on free cells whose centre lies within ``radius_cells`` of the
    polyline ``path`` (world metres), 0 elsewhere.

    Returns:
        (H, W) float32 array.
    """
    h, w = grid.shape
    yy, xx = np.mgrid[0:h, 0:w]
    px = xx.ravel() + 0.5
    py = yy.ravel() + 0.5
    best = np.full(px.size, np.inf)
    cells = np.array([grid.world_to_cells_float(x, y) for x, y in np.asarray(path, float)])
    for (x0, y0), (x1, y1) in zip(cells[:-1], cells[1:], strict=True):
        dx, dy = x1 - x0, y1 - y0
        ll = dx * dx + dy * dy
        t = np.zeros_like(px) if ll == 0 else np.clip(((px - x0) * dx + (py - y0) * dy) / ll, 0, 1)
        d = np.hypot(px - (x0 + t * dx), py - (y0 + t * dy))
        np.minimum(best, d, out=best)
    mask = (best.reshape(h, w) <= radius_cells) & grid.free
    return mask.astype(np.float32)
