"""Randomised scene families: maze, corridor, rooms, junction, objects, shelves.

Every generator is a pure function of its numpy ``Generator`` and the map size, so a map is
reproduced exactly from its seed. Maps are ``(H, W)`` bool arrays, True where the cell is free
(the ``map`` field of a shard stores them as uint8, 1 free / 0 obstacle).

Feature sizes (corridor widths, wall thickness, object sizes) are given for a 128-cell map and
scaled with ``min(H, W) / 128``, never below a few cells, so passages stay wider than the
planner's step of 2 cells at every size. Each family draws a hidden difficulty (narrow or wide
passages, few or many turns, sparse or dense objects), so difficulty varies within a family.

Families:

* ``maze``: a perfect maze (recursive backtracker for long winding corridors, or randomised
  Prim for many short dead ends) on a lattice of square cells, optionally braided (a few
  extra openings make loops).
* ``corridor``: one long winding passage through solid rock, either a serpentine of parallel
  lanes or a rectangular spiral, with steps in the lanes and dead-end side stubs.
* ``rooms``: a building: outer wall and chambers made by recursive division, joined by doors.
  New walls never block an existing door.
* ``junction``: a road network through solid rock: full-length and partial roads crossing in
  X, T and L junctions, sometimes a diagonal road or a roundabout.
* ``objects``: open space with scattered columns (discs), squares, rectangles, triangles,
  diamonds, regular polygons and crosses, rotated at random, 10-35 % of the map covered.
* ``shelves`` (not in the default ``--families``): a warehouse floor, rack blocks with
  aisles as narrow as one cell, cross aisles and open floor around them.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

# Family names in index order: their home is the shard format, whose ``family`` field indexes
# this tuple (one definition; re-exported here because the generators are keyed by it).
from nets.training.shards import DEFAULT_FAMILIES, FAMILIES  # noqa: F401 (re-exported)

#: Smallest map side (cells) each family can be drawn at.
MIN_SIZE: dict[str, int] = {
    "maze": 24,
    "corridor": 32,
    "rooms": 32,
    "junction": 32,
    "objects": 16,
    "shelves": 32,
}


def _scale(h: int, w: int) -> float:
    return min(h, w) / 128.0


def _span(rng: np.random.Generator, lo: float, hi: float, s: float, floor: int) -> int:
    """Random integer in [lo*s, hi*s], both ends at least ``floor``."""
    a = max(floor, int(round(lo * s)))
    b = max(a, int(round(hi * s)))
    return int(rng.integers(a, b + 1))


def _fill_rect(img: np.ndarray, r0: int, r1: int, c0: int, c1: int, value: bool) -> None:
    """Set img[r0:r1, c0:c1] (clipped to the image) to value."""
    h, w = img.shape
    r0, r1 = max(0, min(r0, r1)), min(h, max(r0, r1))
    c0, c1 = max(0, min(c0, c1)), min(w, max(c0, c1))
    if r0 < r1 and c0 < c1:
        img[r0:r1, c0:c1] = value


def _carve_segment(img: np.ndarray, p: tuple[int, int], q: tuple[int, int], width: int) -> None:
    """Carve an axis-aligned passage of ``width`` cells between centre points p, q = (row, col)
    with square ends."""
    lo = width // 2
    hi = width - lo
    (r0, c0), (r1, c1) = p, q
    _fill_rect(img, min(r0, r1) - lo, max(r0, r1) + hi, min(c0, c1) - lo, max(c0, c1) + hi, True)


# ----------------------------------------------------------------------------------- maze
def maze(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """A perfect (optionally braided) maze.

    Args:
        h: map height in cells (>= 24).
        w: map width in cells (>= 24).
        rng: the random generator.

    Returns:
        (h, w) bool, True = free.
    """
    s = _scale(h, w)
    cw = _span(rng, 7, 16, s, 3)  # corridor width
    ww = _span(rng, 1, 4, s, 1)  # wall thickness
    while True:
        pitch = cw + ww
        nr, nc = (h - ww) // pitch, (w - ww) // pitch
        if min(nr, nc) >= 3 or cw <= 3:
            break
        cw -= 1
    nr, nc = max(nr, 1), max(nc, 1)
    free = np.zeros((h, w), dtype=bool)
    r_off = (h - (nr * pitch + ww)) // 2 + ww
    c_off = (w - (nc * pitch + ww)) // 2 + ww

    def cell_rect(i: int, j: int) -> tuple[int, int]:
        return r_off + i * pitch, c_off + j * pitch

    visited = np.zeros((nr, nc), dtype=bool)
    edges: list[tuple[int, int, int, int]] = []
    i0, j0 = int(rng.integers(nr)), int(rng.integers(nc))
    visited[i0, j0] = True
    nbrs = ((0, 1), (1, 0), (0, -1), (-1, 0))
    if rng.random() < 0.6:  # recursive backtracker: long corridors, few branches
        stack = [(i0, j0)]
        while stack:
            i, j = stack[-1]
            options = [
                (i + di, j + dj)
                for di, dj in nbrs
                if 0 <= i + di < nr and 0 <= j + dj < nc and not visited[i + di, j + dj]
            ]
            if not options:
                stack.pop()
                continue
            ni, nj = options[int(rng.integers(len(options)))]
            visited[ni, nj] = True
            edges.append((i, j, ni, nj))
            stack.append((ni, nj))
    else:  # randomised Prim: many short dead ends
        frontier = [(i0, j0, i0 + di, j0 + dj) for di, dj in nbrs]
        while frontier:
            k = int(rng.integers(len(frontier)))
            frontier[k], frontier[-1] = frontier[-1], frontier[k]
            i, j, ni, nj = frontier.pop()
            if not (0 <= ni < nr and 0 <= nj < nc) or visited[ni, nj]:
                continue
            visited[ni, nj] = True
            edges.append((i, j, ni, nj))
            frontier.extend((ni, nj, ni + di, nj + dj) for di, dj in nbrs)
    # braid: open a few extra walls to make loops
    braid = rng.uniform(0.0, 0.15) if rng.random() < 0.5 else 0.0
    have = {(min(a, c), min(b, d), max(a, c), max(b, d)) for a, b, c, d in edges}
    for i in range(nr):
        for j in range(nc):
            for di, dj in ((0, 1), (1, 0)):
                ni, nj = i + di, j + dj
                if ni < nr and nj < nc and (i, j, ni, nj) not in have and rng.random() < braid:
                    edges.append((i, j, ni, nj))
    for i in range(nr):
        for j in range(nc):
            r, c = cell_rect(i, j)
            free[r : r + cw, c : c + cw] = True
    for i, j, ni, nj in edges:
        r, c = cell_rect(min(i, ni), min(j, nj))
        if ni != i:  # vertical neighbour: open the wall below
            free[r + cw : r + pitch, c : c + cw] = True
        else:
            free[r : r + cw, c + cw : c + pitch] = True
    return free


# ------------------------------------------------------------------------------- corridor
def corridor(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """One long winding corridor (serpentine or spiral) with dead-end stubs.

    Args:
        h: map height in cells (>= 32).
        w: map width in cells (>= 32).
        rng: the random generator.

    Returns:
        (h, w) bool, True = free.
    """
    transpose = bool(rng.random() < 0.5)
    if transpose:
        h, w = w, h
    s = _scale(h, w)
    cw = _span(rng, 4, 11, s, 3)
    free = np.zeros((h, w), dtype=bool)
    margin = cw // 2 + max(1, int(round(3 * s)))
    path: list[tuple[int, int]] = []  # (row, col) centre points
    if rng.random() < 0.7:
        # serpentine: lanes across the map joined at alternating ends
        max_lanes = max(2, (h - 2 * margin) // (2 * cw + 1))
        lanes = int(rng.integers(2, min(6, max_lanes) + 1))
        ys = np.linspace(margin, h - 1 - margin, lanes)
        jitter = (ys[1] - ys[0]) / 4 if lanes > 1 else 0
        ys = [int(round(y + rng.uniform(-jitter, jitter))) for y in ys]
        ys[0], ys[-1] = max(ys[0], margin), min(ys[-1], h - 1 - margin)
        left_to_right = bool(rng.random() < 0.5)
        for k, y in enumerate(ys):
            xa = int(rng.integers(margin, max(margin + 1, w // 4)))
            xb = int(rng.integers(min(w - 1 - margin, 3 * w // 4), w - margin))
            xs = (xa, xb) if left_to_right else (xb, xa)
            if k == 0:
                path.append((y, xs[0]))
            else:
                path.append((y, path[-1][1]))
            # sometimes a step in the lane
            if rng.random() < 0.4 and k + 1 < len(ys):
                xm = int(rng.integers(min(xs) + cw, max(min(xs) + cw + 1, max(xs) - cw)))
                dy = int(rng.integers(-cw, cw + 1))
                lo = ys[k - 1] + 2 * cw if k > 0 else margin
                hi = ys[k + 1] - 2 * cw
                y2 = int(np.clip(y + dy, lo, hi)) if lo <= hi else y
                path.append((y, xm))
                path.append((y2, xm))
                y = y2
            path.append((y, xs[1]))
            left_to_right = not left_to_right
    else:
        # rectangular spiral, inwards
        pitch = 2 * cw + int(rng.integers(0, cw + 1))
        top, left, bottom, right = margin, margin, h - 1 - margin, w - 1 - margin
        path.append((bottom, left))
        while True:
            path.append((top, left))
            if right - left < pitch:
                break
            path.append((top, right))
            if bottom - top < 2 * pitch:
                break
            path.append((bottom, right))
            left += pitch
            if right - left < pitch:
                break
            path.append((bottom, left))
            top += pitch
            right -= pitch
            bottom -= pitch
            if bottom - top < pitch:
                break
        if rng.random() < 0.5:
            path = [(p[0], w - 1 - p[1]) for p in path]
    for p, q in zip(path[:-1], path[1:], strict=True):
        _carve_segment(free, p, q, cw)
    # dead-end stubs branching off the corridor
    n_stubs = int(rng.integers(0, 5))
    for _ in range(n_stubs):
        k = int(rng.integers(len(path) - 1))
        (r0, c0), (r1, c1) = path[k], path[k + 1]
        t = rng.uniform(0.2, 0.8)
        r, c = int(round(r0 + t * (r1 - r0))), int(round(c0 + t * (c1 - c0)))
        length = _span(rng, 8, 24, s, 4)
        sign = 1 if rng.random() < 0.5 else -1
        if r0 == r1:  # horizontal segment -> vertical stub
            end = (int(np.clip(r + sign * length, margin, h - 1 - margin)), c)
        else:
            end = (r, int(np.clip(c + sign * length, margin, w - 1 - margin)))
        _carve_segment(free, (r, c), end, max(3, cw - int(rng.integers(0, 3))))
    return free.T.copy() if transpose else free


# ---------------------------------------------------------------------------------- rooms
def rooms(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Chambers made by recursive division, joined by doors.

    Args:
        h: map height in cells (>= 32).
        w: map width in cells (>= 32).
        rng: the random generator.

    Returns:
        (h, w) bool, True = free.
    """
    s = _scale(h, w)
    t = _span(rng, 2, 3, s, 1)  # wall thickness
    door = _span(rng, 5, 11, s, 3)
    min_room = max(door + 2, _span(rng, 14, 30, s, 6))
    free = np.zeros((h, w), dtype=bool)
    free[t : h - t, t : w - t] = True
    stack = [(t, h - t, t, w - t)]  # free interior [r0, r1) x [c0, c1)
    while stack:
        r0, r1, c0, c1 = stack.pop()
        rh, cw_ = r1 - r0, c1 - c0
        can_h = rh >= 2 * min_room + t
        can_v = cw_ >= 2 * min_room + t
        if not (can_h or can_v):
            continue
        # big rooms are always split; others sometimes stay whole
        if max(rh, cw_) < 3 * min_room and rng.random() < 0.25:
            continue
        vertical = can_v and (not can_h or (cw_ > rh if rng.random() < 0.8 else rng.random() < 0.5))
        lo_len = r0 if vertical else c0
        span_lo = (c0 if vertical else r0) + min_room
        span_hi = (c1 if vertical else r1) - min_room - t
        # the new wall must not cover a door of the walls it meets
        candidates = []
        for x in range(span_lo, span_hi + 1):
            if vertical:
                ends = (
                    [free[r0 - 1, x - 1 : x + t + 1], free[r1, x - 1 : x + t + 1]]
                    if r0 > 0 and r1 < h
                    else []
                )
            else:
                ends = (
                    [free[x - 1 : x + t + 1, c0 - 1], free[x - 1 : x + t + 1, c1]]
                    if c0 > 0 and c1 < w
                    else []
                )
            if not any(e.any() for e in ends):
                candidates.append(x)
        if not candidates:
            continue
        x = candidates[int(rng.integers(len(candidates)))]
        length = rh if vertical else cw_
        n_doors = 2 if length > 4 * door and rng.random() < 0.3 else 1
        if vertical:
            free[r0:r1, x : x + t] = False
        else:
            free[x : x + t, c0:c1] = False
        slots = max(1, length - door + 1)
        starts = sorted({int(rng.integers(slots)) for _ in range(n_doors)})
        for d0 in starts:
            if vertical:
                free[lo_len + d0 : lo_len + d0 + door, x : x + t] = True
            else:
                free[x : x + t, lo_len + d0 : lo_len + d0 + door] = True
        if vertical:
            stack += [(r0, r1, c0, x), (r0, r1, x + t, c1)]
        else:
            stack += [(r0, x, c0, c1), (x + t, r1, c0, c1)]
    # some chambers get a pillar or a piece of furniture
    n_blocks = int(rng.integers(0, 4))
    for _ in range(n_blocks):
        bh, bw = _span(rng, 3, 8, s, 2), _span(rng, 3, 8, s, 2)
        r, c = int(rng.integers(t, h - t - bh)), int(rng.integers(t, w - t - bw))
        patch = free[max(0, r - door) : r + bh + door, max(0, c - door) : c + bw + door]
        if patch.all():  # only in the open, never in a doorway
            free[r : r + bh, c : c + bw] = False
    return free


# ------------------------------------------------------------------------------- junction
def junction(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Roads through solid rock crossing in X, T and L junctions.

    Args:
        h: map height in cells (>= 32).
        w: map width in cells (>= 32).
        rng: the random generator.

    Returns:
        (h, w) bool, True = free.
    """
    s = _scale(h, w)
    free = np.zeros((h, w), dtype=bool)
    margin = max(3, int(round(8 * s)))

    def positions(n: int, extent: int, width: int) -> list[int]:
        out: list[int] = []
        for _ in range(50 * n):
            if len(out) == n:
                break
            p = int(rng.integers(margin + width, extent - margin - width))
            if all(abs(p - q) > 2 * width + 4 for q in out):
                out.append(p)
        return sorted(out)

    n_h = int(rng.integers(1, 4))
    n_v = int(rng.integers(1, 4))
    if n_h + n_v < 3:
        n_h += 1
    widths = lambda: _span(rng, 4, 12, s, 3)  # noqa: E731
    hw = [widths() for _ in range(n_h)]
    vw = [widths() for _ in range(n_v)]
    ys = positions(n_h, h, max(hw))
    xs = positions(n_v, w, max(vw))
    hw, vw = hw[: len(ys)], vw[: len(xs)]
    # one full road of each direction keeps everything connected; the others may be partial
    full_h = int(rng.integers(len(ys)))
    full_v = int(rng.integers(len(xs)))
    for k, (y, width) in enumerate(zip(ys, hw, strict=True)):
        a, b = 0, w - 1
        if k != full_h and rng.random() < 0.6:
            anchor = xs[full_v]
            if rng.random() < 0.5:
                a, b = (
                    (anchor, int(rng.integers(anchor, w)))
                    if rng.random() < 0.5
                    else (int(rng.integers(0, anchor + 1)), anchor)
                )
            else:
                a, b = sorted((xs[int(rng.integers(len(xs)))], anchor))
        _carve_segment(free, (y, a), (y, b), width)
    for k, (x, width) in enumerate(zip(xs, vw, strict=True)):
        a, b = 0, h - 1
        if k != full_v and rng.random() < 0.6:
            anchor = ys[full_h]
            if rng.random() < 0.5:
                a, b = (
                    (anchor, int(rng.integers(anchor, h)))
                    if rng.random() < 0.5
                    else (int(rng.integers(0, anchor + 1)), anchor)
                )
            else:
                a, b = sorted((ys[int(rng.integers(len(ys)))], anchor))
        _carve_segment(free, (a, x), (b, x), width)
    img = free.astype(np.uint8)
    cx, cy = xs[full_v], ys[full_h]
    if rng.random() < 0.35:  # a diagonal road through the main crossing (Y / star junction)
        ang = rng.uniform(0.2, 1.37) * (1 if rng.random() < 0.5 else -1)
        L = 2 * max(h, w)
        p0 = (int(cx - L * math.cos(ang)), int(cy - L * math.sin(ang)))
        p1 = (int(cx + L * math.cos(ang)), int(cy + L * math.sin(ang)))
        if rng.random() < 0.5:
            p0 = (cx, cy)
        cv2.line(img, p0, p1, 1, thickness=_span(rng, 4, 10, s, 3), lineType=cv2.LINE_8)
    if rng.random() < 0.35:  # a roundabout at the main crossing
        rad = _span(rng, 12, 22, s, 6)
        cv2.circle(img, (cx, cy), rad, 1, thickness=-1)
        cv2.circle(img, (cx, cy), max(2, rad // 2), 0, thickness=-1)
    elif rng.random() < 0.3:  # or a square plaza
        half = _span(rng, 8, 16, s, 4)
        img[max(0, cy - half) : cy + half, max(0, cx - half) : cx + half] = 1
    return img.astype(bool)


# -------------------------------------------------------------------------------- objects
def _regular_polygon(n: int, radius: float, angle: float) -> np.ndarray:
    a = angle + 2 * math.pi * np.arange(n) / n
    return np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)


def _rotate(pts: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return pts @ np.array([[c, s], [-s, c]])


def objects(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Open space with scattered shapes: columns, squares, rectangles, triangles, diamonds,
    regular polygons and crosses.

    Args:
        h: map height in cells (>= 16).
        w: map width in cells (>= 16).
        rng: the random generator.

    Returns:
        (h, w) bool, True = free.
    """
    s = _scale(h, w)
    occ = np.zeros((h, w), dtype=np.uint8)
    target = rng.uniform(0.10, 0.35)
    r_lo, r_hi = max(2.0, 3 * s), max(3.0, rng.uniform(8, 16) * s)
    kinds = ("circle", "square", "rect", "triangle", "diamond", "polygon", "cross")
    weights = rng.dirichlet(np.ones(len(kinds)) * 2.0)
    for _ in range(400):
        if occ.mean() >= target:
            break
        kind = kinds[int(rng.choice(len(kinds), p=weights))]
        r = rng.uniform(r_lo, r_hi)
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        ang = rng.uniform(0, 2 * math.pi)
        if kind == "circle":
            cv2.circle(occ, (int(round(cx)), int(round(cy))), int(round(r)), 1, thickness=-1)
            continue
        if kind == "square":
            pts = _regular_polygon(4, r, ang)
        elif kind == "rect":
            a, b = r, r * rng.uniform(0.25, 0.6)
            pts = _rotate(np.array([[-a, -b], [a, -b], [a, b], [-a, b]]), ang)
        elif kind == "triangle":
            pts = _regular_polygon(3, r, ang)
        elif kind == "diamond":
            pts = _rotate(np.array([[-r, 0], [0, -0.6 * r], [r, 0], [0, 0.6 * r]]), ang)
        elif kind == "polygon":
            pts = _regular_polygon(int(rng.integers(5, 9)), r, ang)
        else:  # cross / plus sign
            a, b = r, max(1.0, r * 0.3)
            arm = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
            for p in (arm, arm[:, ::-1]):
                q = _rotate(p, ang) + (cx, cy)
                cv2.fillPoly(occ, [np.round(q).astype(np.int32)], 1)
            continue
        q = pts + (cx, cy)
        cv2.fillPoly(occ, [np.round(q).astype(np.int32)], 1)
    return occ == 0


# ------------------------------------------------------------------------------- shelves
def shelves(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """A warehouse floor: blocks of storage racks in rows with narrow aisles.

    One to three rack blocks side by side, separated by main aisles (3-10 cells) and
    surrounded by open floor (docks); in a block, racks 1-3 cells thick and 4-16 long stand in
    rows 1-3 cells apart, broken by cross aisles 1-3 cells wide, sometimes back to back. The
    narrow aisles, unlike the other families' passages, may be as thin as one cell (Moving
    AI's warehouse maps are such lattices); the cell widths are not scaled with the map, the
    lengths are. Every free cell is reachable: the aisles open onto the cross aisles and the
    floor around the blocks.

    Args:
        h: map height in cells (>= 32).
        w: map width in cells (>= 32).
        rng: the random generator.

    Returns:
        (h, w) bool, True = free.
    """
    transpose = bool(rng.random() < 0.5)
    if transpose:
        h, w = w, h
    s = _scale(h, w)
    free = np.ones((h, w), dtype=bool)
    n_blocks = int(rng.integers(1, 4))
    margin_r = _span(rng, 3, 16, s, 3)
    margin_c = _span(rng, 3, 20, s, 3)
    main = _span(rng, 3, 10, s, 3)
    inner = w - 2 * margin_c - (n_blocks - 1) * main
    if inner < 8 * n_blocks:
        n_blocks, inner = 1, w - 2 * margin_c
    block_w = inner // n_blocks
    thick = int(rng.integers(1, 4))
    aisle = int(rng.integers(1, 4))
    cross = int(rng.integers(1, 4))
    length = _span(rng, 4, 16, s, 3)
    back_to_back = bool(rng.random() < 0.3)
    for b in range(n_blocks):
        c0 = margin_c + b * (block_w + main)
        c1 = c0 + block_w
        r = margin_r
        while r + thick <= h - margin_r:
            rows = 2 * thick if back_to_back else thick
            rows = min(rows, h - margin_r - r)
            c = c0
            while c < c1:
                seg = min(length, c1 - c)
                _fill_rect(free, r, r + rows, c, c + seg, False)
                c += seg + cross
            r += rows + aisle
    # a few pallets on the open floor, never in an aisle mouth
    for _ in range(int(rng.integers(0, 7))):
        ph, pw = _span(rng, 1, 4, s, 1), _span(rng, 1, 4, s, 1)
        pr, pc = int(rng.integers(0, h - ph)), int(rng.integers(0, w - pw))
        pad = free[max(0, pr - 2) : pr + ph + 2, max(0, pc - 2) : pc + pw + 2]
        if pad.all():
            free[pr : pr + ph, pc : pc + pw] = False
    return free.T.copy() if transpose else free


GENERATORS: dict[str, Callable[[int, int, np.random.Generator], np.ndarray]] = {
    "maze": maze,
    "corridor": corridor,
    "rooms": rooms,
    "junction": junction,
    "objects": objects,
    "shelves": shelves,
}


def check_size(family: str, h: int, w: int) -> None:
    """Raise ValueError with a one-line message if ``family`` cannot be drawn at h x w.

    Args:
        family: a name from :data:`FAMILIES`.
        h: map height in cells.
        w: map width in cells.
    """
    if family not in GENERATORS:
        raise ValueError(f"unknown family {family!r}; choose from {', '.join(FAMILIES)}")
    need = MIN_SIZE[family]
    if min(h, w) < need:
        raise ValueError(
            f"map size {h}x{w} is too small for family {family!r} (needs at least {need}x{need})"
        )


def generate_map(family: str, size: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Draw one map of a family.

    Args:
        family: a name from :data:`FAMILIES`.
        size: (H, W) in cells.
        rng: the random generator (the map is a pure function of its state).

    Returns:
        (H, W) bool, True = free.
    """
    h, w = int(size[0]), int(size[1])
    check_size(family, h, w)
    free = GENERATORS[family](h, w, rng)
    assert free.shape == (h, w) and free.dtype == bool
    return free
