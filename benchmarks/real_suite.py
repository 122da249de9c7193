"""Build the shipped ``real`` suite: real maps from outside the project, under
``benchmarks/suites/real/``.

Sources (see ``benchmarks/suites/real/LICENSES.md``): MP dataset validation images (201 x 201,
BSD-3-Clause) and Moving AI maps (a street map and two mazes), read from a copy of the data
folder (``--data``, default ``/work/shared/data``; only this builder reads it, the suite ships
its own files). Each map is written as a 1-bit PNG (white free, black obstacle). Tasks:

* ``default`` part: one task per real map of 200 to 512 cells, plus the large map;
* ``hard`` part: the two 512-cell Moving AI mazes (16- and 4-cell corridors), the large map,
  and SE(2), Dubins and Reeds-Shepp tasks on real maps;
* the large map: the 256-cell street map enlarged 8 times (2048 x 2048 cells of 1/8 of the
  source's cell, as a ROS map at 5 cm of a 100 m block would be), stored as the source PNG plus
  ``"upscale": 8`` in ``tasks.json``.

Start and goal: centres of free cells away from walls, in one free component, drawn (seeded)
until they are at least half the map's diagonal apart and a collision-free path exists;
``optimal_length`` is the near-optimal length of :mod:`benchmarks.optimal` (for the large
map computed on the source map: the same free space in world coordinates). Time limits scale
with the map (``time_factor``: 1 at 201 cells, 1.5 at 256, 4 for the large map, 5 for the 512-cell
mazes).
Re-run after changing anything::

    python -m benchmarks.real_suite
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import cv2
import numpy as np

from benchmarks.optimal import near_optimal_path
from benchmarks.tasks import REAL_DIR
from lwplan_ompl import LwplanError, OccupancyGrid, load_map
from nets.fileio import atomic_write_text

#: (source file under the data folder, suite name, family, time factor, parts, space).
MAPS = (
    ("mp_validation/single_bugtrap/800.png", "mp-bugtrap", "mp", 1.0, ("default",)),
    ("mp_validation/multiple_bugtraps/800.png", "mp-bugtraps", "mp", 1.0, ("default",)),
    ("mp_validation/gaps_and_forest/800.png", "mp-gaps-forest", "mp", 1.0, ("default",)),
    ("mp_validation/alternating_gaps/800.png", "mp-alt-gaps", "mp", 1.0, ("default",)),
    ("mp_validation/forest/800.png", "mp-forest", "mp", 1.0, ("default",)),
    ("mp_validation/mazes/800.png", "mp-maze", "mp", 1.0, ("default",)),
    ("movingai/Paris_1_256.map", "paris-256", "street", 1.5, ("default",)),
    ("movingai/maze512-16-1.map", "maze512-16", "hard-maze", 5.0, ("hard",)),
    ("movingai/maze512-4-1.map", "maze512-4", "hard-maze", 5.0, ("hard",)),
)
#: The large map: (suite map, upscale factor, time factor).
LARGE = ("paris-256", 8, 4.0)
#: Non-planar tasks of the hard part: (map, space, turning radius in cells).
SPACES = (
    ("mp-bugtrap", "se2", 2.0),
    ("paris-256", "dubins", 2.0),
    ("mp-forest", "reedsshepp", 2.0),
)
SEED = 10


def _inner_free(free: np.ndarray) -> np.ndarray:
    """Free cells whose 8 neighbours are free too (starts and goals keep off the walls)."""
    inner = free.copy()
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            inner &= np.roll(np.roll(free, dr, axis=0), dc, axis=1)
    inner[0, :] = inner[-1, :] = inner[:, 0] = inner[:, -1] = False
    return inner


def draw_task(grid: OccupancyGrid, rng: np.random.Generator, frac: float = 0.5):
    """A solvable (start, goal, near-optimal path) at least ``frac`` x the diagonal apart."""
    cand = np.argwhere(_inner_free(grid.free))
    labels = grid.component_labels
    diag = math.hypot(*grid.shape)
    for _ in range(400):
        a, b = cand[rng.integers(len(cand), size=2)]
        if labels[a[0], a[1]] != labels[b[0], b[1]] or math.hypot(*(a - b)) < frac * diag:
            continue
        s = grid.cell_to_world(int(a[0]), int(a[1]))
        g = grid.cell_to_world(int(b[0]), int(b[1]))
        opt = near_optimal_path(grid, s, g)
        if math.isfinite(opt.length):
            return s, g, opt
    raise LwplanError(f"map {grid.name}: no solvable far-apart task")


def _write_png(free: np.ndarray, path: Path) -> None:
    img = np.where(free, 255, 0).astype(np.uint8)
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_BILEVEL, 1])
    if not ok:
        raise LwplanError(f"cannot encode {path}")
    path.write_bytes(buf.tobytes())


def build(data: Path, out: Path = REAL_DIR, seed: int = SEED) -> dict:
    """Write the maps and ``tasks.json``; returns the tasks document."""
    out.mkdir(parents=True, exist_ok=True)
    tasks = []
    grids: dict[str, OccupancyGrid] = {}
    for i, (src, name, family, factor, parts) in enumerate(MAPS):
        _write_png(load_map(data / src).free, out / f"{name}.png")
        grid = load_map(out / f"{name}.png")  # tasks are drawn on what the suite loads
        grids[name] = grid
        s, goal, opt = draw_task(grid, np.random.default_rng([seed, i]))
        tasks.append(
            {
                "name": f"{name}-0",
                "map": f"{name}.png",
                "family": family,
                "start": [round(v, 4) for v in s],
                "goal": [round(v, 4) for v in goal],
                "optimal_length": round(opt.length, 6),
                "time_factor": factor,
                "parts": list(parts),
            }
        )
    # the large map: same world, 8x finer cells; the task of the source map
    name, up, factor = LARGE
    src_task = next(t for t in tasks if t["name"] == f"{name}-0")
    tasks.append(
        {
            **src_task,
            "name": f"{name}-x{up}-0",
            "family": "large",
            "upscale": up,
            "time_factor": factor,
            "parts": ["default", "hard"],
        }
    )
    for j, (name, space, radius) in enumerate(SPACES):
        grid = grids[name]
        s, goal, _ = draw_task(grid, np.random.default_rng([seed, 100 + j]))
        yaw = np.random.default_rng([seed, 200 + j]).uniform(-math.pi, math.pi, 2)
        tasks.append(
            {
                "name": f"{name}-{space}-0",
                "map": f"{name}.png",
                "family": f"hard-{space}",
                "start": [round(v, 4) for v in s],
                "goal": [round(v, 4) for v in goal],
                "space": space,
                "start_yaw": round(float(yaw[0]), 4),
                "goal_yaw": round(float(yaw[1]), 4),
                "turning_radius": radius * grid.resolution,
                "reference": "best",
                "time_factor": 1.5,
                "parts": ["hard"],
            }
        )
    doc = {"tasks": tasks}
    atomic_write_text(out / "tasks.json", json.dumps(doc, indent=1) + "\n")
    return doc


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.real_suite [--data DIR]``."""
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.real_suite",
        description="Rebuild benchmarks/suites/real (maps and tasks.json) from the data folder.",
    )
    ap.add_argument(
        "--data",
        default="/work/shared/data",
        help="folder holding mp_validation/ and movingai/ (default /work/shared/data)",
    )
    args = ap.parse_args(argv)
    data = Path(args.data)
    if not (data / "mp_validation").is_dir() or not (data / "movingai").is_dir():
        print(f"real_suite: error: {data} lacks mp_validation/ or movingai/", file=sys.stderr)
        return 2
    doc = build(data)
    for t in doc["tasks"]:
        print(t["name"], t.get("optimal_length", "best"), t.get("space", "realvector"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
