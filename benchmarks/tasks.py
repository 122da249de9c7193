"""Benchmark tasks and suites: which maps, starts, goals and oracle guidance a run covers.

A :class:`Task` is one planning query (map, start, goal) plus what the benchmark needs around
it: the map family, the near-optimal length (:mod:`benchmarks.optimal`) and the "oracle"
guidance (a perfect guidance map: the dataset's ground-truth mask, a shipped mask file, or a
band of a few cells around the near-optimal path).

Suites:

* ``quick`` (the default): the tasks of ``benchmarks/suites/quick/tasks.json``, small maps
  shipped with the project, with their oracle masks and near-optimal lengths precomputed.
* ``paper``: tasks of the test split of a dataset written by ``datagen`` (``--dataset DIR``;
  read with :mod:`nets.training.shards`, the format's one reader, numpy only), ``per_family`` tasks of
  each of the five families; the oracle is the dataset's ground-truth mask.
* a folder of maps (``--maps DIR``): every map file the core can load under it, subfolders
  included (PNG/JPG/PGM/BMP/TIF images, ROS ``.yaml``, Moving AI ``.map``, ``.npy``; listed by
  :func:`lwplan_ompl.maps.list_map_files`, as ``lwplan-datagen --maps`` lists them), with ``k``
  random solvable tasks per map (seeded) or the tasks of a tasks file. A map's tasks are named
  after its path without the suffix (``sub_a-0`` for ``sub/a.png``).

Tasks file (JSON; map paths relative to the file's folder, or to ``--maps DIR`` if given)::

    {"tasks": [{"map": "rooms.png", "start": [5.5, 5.5], "goal": [120.5, 120.5],
                "name": "rooms-0", "family": "rooms", "oracle": "rooms-0_oracle.png",
                "oracle_kind": "dataset-mask", "optimal_length": 165.59, "resolution": 1.0}]}

Only ``map``, ``start`` and ``goal`` are required; start and goal are world (x, y) in metres
(cells for images, x = column, y = row). Optional: ``upscale`` (an integer: the map is
enlarged that many times per axis, each cell becoming ``upscale x upscale`` cells of
``resolution / upscale`` metres, as a fine ROS map of the same place would be), ``space``,
``start_yaw``, ``goal_yaw``, ``turning_radius``, ``time_factor`` and ``reference`` (see
:class:`Task`; ``reference`` defaults to "grid" for ``realvector`` and "best" otherwise).
"""

from __future__ import annotations

import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from benchmarks.optimal import near_optimal_path, oracle_band
from lwplan_ompl import GuidanceMap, LwplanError, OccupancyGrid, load_map, validate_task
from lwplan_ompl.maps import MAP_SUFFIXES, list_map_files

SUITES = ("quick", "paper", "real")
QUICK_DIR = Path(__file__).resolve().parent / "suites" / "quick"
QUICK_TASKS = QUICK_DIR / "tasks.json"
REAL_DIR = Path(__file__).resolve().parent / "suites" / "real"
REAL_TASKS = REAL_DIR / "tasks.json"
#: Oracle band half-width in cells around the near-optimal path (maps without a mask).
ORACLE_RADIUS = 3.0


@dataclass
class Task:
    """One planning query of a suite.

    Attributes:
        name: unique, file-name safe label (used for the log file and the experiment name).
        grid: the map.
        start, goal: world (x, y) metres.
        family: scene family ("maze", "rooms", ...) or "other".
        map_name: the map's label (file stem, or ``family-map_id`` for dataset maps).
        optimal_length: near-optimal path length in metres (:mod:`benchmarks.optimal`).
        optimal_path: (N, 2) world waypoints of that path.
        oracle: (H, W) float32 perfect guidance, or None.
        oracle_source: where ``oracle`` came from ("dataset-mask", "file:<name>", "band-3").
        space: the state space (``lwplan_ompl.make_space``: "realvector", "se2", "dubins",
            "reedsshepp").
        start_yaw, goal_yaw: radians (SE(2)-like spaces).
        turning_radius: metres (Dubins, Reeds-Shepp).
        time_factor: the run's time limit is the suite's times this (larger maps get more).
        reference: what "near optimal" refers to: "grid" (the near-optimal length of
            :mod:`benchmarks.optimal`) or "best" (the best cost any planner found on the task,
            for spaces whose cost is not the planar length).
    """

    name: str
    grid: OccupancyGrid
    start: tuple[float, float]
    goal: tuple[float, float]
    family: str = "other"
    map_name: str = ""
    optimal_length: float = math.nan
    optimal_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    oracle: np.ndarray | None = None
    oracle_source: str = ""
    space: str = "realvector"
    start_yaw: float = 0.0
    goal_yaw: float = 0.0
    turning_radius: float = 2.0
    time_factor: float = 1.0
    reference: str = "grid"


def safe_name(text: str) -> str:
    """A label usable as a file name and as OMPL's one-word experiment name."""
    s = re.sub(r"[^A-Za-z0-9_.+-]+", "_", text).strip("_.")
    return s or "task"


def finish_task(task: Task, oracle: bool = True) -> Task:
    """Check that the task is solvable and fill in its near-optimal length and oracle band.

    Raises:
        LwplanError: start or goal off the map, in an obstacle, or no collision-free path.
    """
    validate_task(task.grid, task.start, task.goal)
    if not math.isfinite(task.optimal_length) or len(task.optimal_path) < 2:
        opt = near_optimal_path(task.grid, task.start, task.goal)
        if not math.isfinite(opt.length):
            raise LwplanError(
                f"task {task.name}: no collision-free path from start {tuple(task.start)} to goal "
                f"{tuple(task.goal)} (a passage is blocked where obstacles touch at a corner)"
            )
        if not math.isfinite(task.optimal_length):
            task.optimal_length = opt.length
        task.optimal_path = opt.path
    if oracle and task.oracle is None:
        task.oracle = oracle_band(task.grid, task.optimal_path, ORACLE_RADIUS)
        task.oracle_source = f"band-{ORACLE_RADIUS:g}"
    return task


# ------------------------------------------------------------------ tasks files
def _point(value, what: str, where: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError):
        raise LwplanError(f"{where}: {what} must be [x, y], got {value!r}") from None
    return x, y


def load_tasks_file(
    path: str | Path, base: str | Path | None = None, oracle: bool = True
) -> list[Task]:
    """Tasks of a tasks file (format in the module docstring).

    Args:
        path: the JSON file.
        base: folder that map and oracle paths are relative to (default: the file's folder).
        oracle: fill in oracle guidance.

    Raises:
        LwplanError: unreadable file, bad entries, unloadable maps or unsolvable tasks.
    """
    path = Path(path)
    base = Path(base) if base is not None else path.parent
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise LwplanError(f"cannot read tasks file {path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise LwplanError(
            f"tasks file {path} is not valid JSON: {exc.msg} (line {exc.lineno})"
        ) from None
    entries = doc.get("tasks") if isinstance(doc, dict) else doc
    if not isinstance(entries, list) or not entries:
        raise LwplanError(f'tasks file {path} has no tasks (expected {{"tasks": [...]}})')
    tasks: list[Task] = []
    grids: dict[tuple, OccupancyGrid] = {}
    sources: dict[tuple, OccupancyGrid] = {}
    seen: set[str] = set()
    for i, e in enumerate(entries):
        where = f"tasks file {path}, task {i}"
        if not isinstance(e, dict) or "map" not in e or "start" not in e or "goal" not in e:
            raise LwplanError(f"{where}: needs 'map', 'start' and 'goal'")
        res = e.get("resolution")
        up = e.get("upscale", 1)
        if not isinstance(up, int) or up < 1:
            raise LwplanError(f"{where}: upscale must be an integer >= 1, got {up!r}")
        key = (str(e["map"]), res, up)
        if key not in grids:
            g = load_map(base / str(e["map"]), resolution=res)
            grids[key] = upscale_grid(g, up) if up > 1 else g
            sources[key] = g
        grid = grids[key]
        space = str(e.get("space", "realvector"))
        name = safe_name(str(e.get("name") or f"{grid.name}-{i}"))
        if name in seen:
            raise LwplanError(f"{where}: duplicate task name {name!r}")
        seen.add(name)
        t = Task(
            name=name,
            grid=grid,
            start=_point(e["start"], "start", where),
            goal=_point(e["goal"], "goal", where),
            family=str(e.get("family", "other")),
            map_name=grid.name,
            optimal_length=float(e.get("optimal_length", math.nan)),
            space=space,
            start_yaw=float(e.get("start_yaw", 0.0)),
            goal_yaw=float(e.get("goal_yaw", 0.0)),
            turning_radius=float(e.get("turning_radius", 2.0)),
            time_factor=float(e.get("time_factor", 1.0)),
            reference=str(e.get("reference", "grid" if space == "realvector" else "best")),
        )
        if t.reference not in ("grid", "best") or not t.time_factor > 0:
            raise LwplanError(f"{where}: reference must be grid or best, time_factor > 0")
        if up > 1:
            # the enlarged map has the same free space in world coordinates: its near-optimal
            # path is the source map's (a 16-connected search on 4 M cells would take minutes)
            validate_task(grid, t.start, t.goal)
            opt = near_optimal_path(sources[key], t.start, t.goal)
            t.optimal_path = opt.path
            if not math.isfinite(t.optimal_length):
                t.optimal_length = opt.length
            if oracle and t.oracle is None:  # the band of the source map, in world units
                t.oracle = oracle_band(grid, opt.path, ORACLE_RADIUS * up)
                t.oracle_source = f"band-{ORACLE_RADIUS:g}-source-cells"
        if oracle and e.get("oracle"):
            gm = GuidanceMap.from_file(base / str(e["oracle"]), grid)
            t.oracle = gm.prob
            t.oracle_source = str(e.get("oracle_kind") or f"file:{e['oracle']}")
        tasks.append(finish_task(t, oracle))
    return tasks


def upscale_grid(grid: OccupancyGrid, factor: int) -> OccupancyGrid:
    """The same map at ``factor`` times the resolution (each cell -> factor x factor cells).

    World coordinates are kept: the new cells are ``resolution / factor`` metres.
    """
    free = np.repeat(np.repeat(grid.free, factor, axis=0), factor, axis=1)
    return OccupancyGrid(
        free,
        resolution=grid.resolution / factor,
        origin=grid.origin,
        name=f"{grid.name}-x{factor}",
    )


# ------------------------------------------------------------------ random tasks
def random_tasks(
    grid: OccupancyGrid, k: int, rng: np.random.Generator, attempts: int = 200
) -> list[tuple]:
    """``k`` random solvable (start, goal) pairs on a map.

    Starts and goals are centres of free cells that do not touch an obstacle (when the map has
    such cells), in one free component, at least a third of the map's diagonal apart (a quarter,
    then a sixth, if no pair is that far), with a collision-free path.

    Raises:
        LwplanError: the map has no solvable task.
    """
    free = grid.free
    h, w = grid.shape
    inner = free.copy()
    inner[1:, :] &= free[:-1, :]
    inner[:-1, :] &= free[1:, :]
    inner[:, 1:] &= free[:, :-1]
    inner[:, :-1] &= free[:, 1:]
    cand = np.argwhere(inner if inner.any() else free)
    labels = grid.component_labels
    out: list[tuple] = []
    if len(cand) >= 2:
        diag = math.hypot(h, w)
        for frac in (3.0, 4.0, 6.0):
            min_d = diag / frac
            tries = 0
            while len(out) < k and tries < attempts:
                tries += 1
                a, b = cand[rng.integers(len(cand), size=2)]
                if labels[a[0], a[1]] != labels[b[0], b[1]] or math.hypot(*(a - b)) < min_d:
                    continue
                s = grid.cell_to_world(int(a[0]), int(a[1]))
                g = grid.cell_to_world(int(b[0]), int(b[1]))
                opt = near_optimal_path(grid, s, g)
                if math.isfinite(opt.length):
                    out.append((s, g, opt))
            if len(out) >= k:
                break
    if not out:
        raise LwplanError(
            f"map {grid.name!r} has no solvable task: no two free cells in one free component "
            "far enough apart with a collision-free path between them"
        )
    return out[:k]


def folder_tasks(
    folder: str | Path,
    k: int | None = 3,
    tasks_file: str | Path | None = None,
    seed: int = 0,
    oracle: bool = True,
) -> list[Task]:
    """Tasks on every map under a folder (:func:`lwplan_ompl.maps.list_map_files`).

    Args:
        folder: the maps folder.
        k: random tasks per map (ignored with ``tasks_file``).
        tasks_file: a tasks file whose map paths are relative to ``folder``.
        seed: seed of the random tasks (map i of the sorted listing uses ``(seed, i)``).
        oracle: fill in oracle bands.

    Raises:
        LwplanError: missing or empty folder, unloadable map, map with no solvable task.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise LwplanError(f"maps folder {folder} does not exist")
    if tasks_file is not None:
        return load_tasks_file(tasks_file, base=folder, oracle=oracle)
    files = list_map_files(folder)
    if not files:
        raise LwplanError(
            f"maps folder {folder} holds no map files ({', '.join(sorted(MAP_SUFFIXES))})"
        )
    tasks = []
    for i, rel in enumerate(files):
        grid = load_map(folder / rel)
        # the path without its suffix: the file's stem for maps directly in the folder
        label = rel.rsplit(".", 1)[0]
        for j, (s, g, opt) in enumerate(
            random_tasks(grid, k or 1, np.random.default_rng([seed, i]))
        ):
            t = Task(
                name=safe_name(f"{label}-{j}"),
                grid=grid,
                start=s,
                goal=g,
                map_name=grid.name,
                optimal_length=opt.length,
                optimal_path=opt.path,
            )
            tasks.append(finish_task(t, oracle))
    return tasks


# ------------------------------------------------------------------ suites
def quick_tasks(oracle: bool = True) -> list[Task]:
    """The shipped quick suite."""
    return load_tasks_file(QUICK_TASKS, oracle=oracle)


def real_tasks(oracle: bool = True, part: str = "default") -> list[Task]:
    """The shipped real suite (``benchmarks/suites/real/tasks.json``).

    Args:
        oracle: fill in oracle guidance.
        part: "default" (the real maps and the large map), "hard" (narrow-passage mazes, the
            large map, SE(2) / Dubins / Reeds-Shepp tasks) or "all".
    """
    tasks = load_tasks_file(REAL_TASKS, oracle=oracle)
    doc = json.loads(REAL_TASKS.read_text())
    parts = {safe_name(str(e["name"])): set(e.get("parts", ["default"])) for e in doc["tasks"]}
    if part == "all":
        return tasks
    return [t for t in tasks if part in parts.get(t.name, {"default"})]


def paper_tasks(
    dataset: str | Path,
    per_family: int = 2,
    oracle: bool = True,
    split: str = "test",
    one_per_map: bool = False,
) -> list[Task]:
    """Tasks of a dataset's split: the first ``per_family`` scenarios of each family.

    The dataset is a ``datagen`` output folder (``manifest.json`` + ``shards/test-*.npy``, see
    ``nets/training/shards.py``); the oracle is each scenario's ground-truth ``mask``.

    Args:
        dataset: the folder.
        per_family: scenarios per family.
        oracle: attach the ground-truth masks.
        split: "test" (the default: the paper suite) or "train" (e.g. a validation dataset,
            which ``datagen`` writes as one training split).
        one_per_map: at most one scenario of each map (the first), so that the tasks are on
            ``per_family`` different maps of each family.

    Raises:
        LwplanError: no dataset there, no such split, or a family without scenarios in it.
    """
    from nets.training.shards import (
        MANIFEST_NAME,
        ShardError,
        read_manifest,
        read_shard,
        split_shards,
    )

    folder = Path(dataset)
    if not (folder / MANIFEST_NAME).is_file():
        raise LwplanError(
            f"no dataset at {folder}: {MANIFEST_NAME} is missing (make one with datagen)"
        )
    try:
        manifest = read_manifest(folder)
    except ShardError as exc:
        raise LwplanError(f"dataset {folder}: {exc}") from None
    families = list(manifest["families"])
    shards = split_shards(manifest, split)
    if not shards:
        raise LwplanError(f"dataset {folder} has no {split} split")
    picked: dict[int, list] = {i: [] for i in range(len(families))}
    seen_maps: set[tuple[int, int]] = set()
    for s in shards:
        try:
            recs = read_shard(folder / s["file"], manifest["size"])
        except ShardError as exc:
            raise LwplanError(f"cannot read dataset shard {s['file']}: {exc}") from None
        for rec in recs:
            fam = int(rec["family"])
            key = (fam, int(rec["map_id"]))
            if one_per_map and key in seen_maps:
                continue
            if fam in picked and len(picked[fam]) < per_family:
                picked[fam].append(rec)
                seen_maps.add(key)
        if all(len(v) >= per_family for v in picked.values()):
            break
    missing = [families[i] for i, v in picked.items() if not v]
    if len(missing) == len(families):
        raise LwplanError(f"dataset {folder}: its {split} split holds no scenarios")
    if missing:
        print(
            f"lwplan-bench: warning: dataset {folder} has no {split} scenarios of "
            f"{', '.join(missing)}",
            file=sys.stderr,
        )
    tasks = []
    for fam, recs in picked.items():
        for rec in recs:
            fname = families[fam]
            mname = f"{fname}-{int(rec['map_id'])}"
            grid = OccupancyGrid(np.asarray(rec["map"]) != 0, name=mname)
            t = Task(
                name=safe_name(f"{mname}-{int(rec['task_id'])}"),
                grid=grid,
                start=tuple(float(v) for v in rec["start"]),
                goal=tuple(float(v) for v in rec["goal"]),
                family=fname,
                map_name=mname,
            )
            if oracle:
                t.oracle = (np.asarray(rec["mask"]) != 0).astype(np.float32)
                t.oracle_source = "dataset-mask"
            tasks.append(finish_task(t, oracle))
    return tasks
