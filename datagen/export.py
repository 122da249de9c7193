"""Pictures of scenarios in the paper's image convention, and the dataset preview table.

Convention (paper, Sec. "Datasets Construction"): RGB images, free space white, obstacles black,
start point blue, goal point red, the guidance area (union of the RRT paths) green.

* ``map.png``: the map alone.
* ``points.png``: the start and goal discs on white (the "points map").
* ``task.png``: the map with the start and goal.
* ``guidance.png``: the map with the guidance mask in green, start and goal on top.
* ``overview.png``: the map with the per-cell path counts as a heat overlay (light green = few
  paths, dark green = all runs), start and goal on top.
* ``counts.png``: 8-bit grayscale, the raw path count of each cell (0..runs), for tools.
* ``scenario.json``: start, goal (x, y in cells, x = column), family, ids, runs, successes,
  and ``map_file`` (the source file) for a ``--maps`` dataset.

Discs are drawn with :func:`nets.encoding.draw_points` (radius ``point_radius`` cells), the
same rasterisation the network input uses.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from nets.encoding import DEFAULT_POINT_RADIUS, draw_points
from nets.fileio import atomic_write_bytes, atomic_writer
from nets.training.shards import SPLITS, ShardError, read_manifest, read_shard, split_shards

from .errors import DatagenError

WHITE = np.array([255, 255, 255], np.uint8)
BLACK = np.array([0, 0, 0], np.uint8)
BLUE = np.array([0, 0, 255], np.uint8)
RED = np.array([255, 0, 0], np.uint8)
GREEN = np.array([0, 200, 0], np.uint8)

COLUMNS: tuple[str, ...] = ("map", "points", "task", "guidance", "overview")


def _rgb_map(free: np.ndarray) -> np.ndarray:
    img = np.empty((*free.shape, 3), np.uint8)
    img[free != 0] = WHITE
    img[free == 0] = BLACK
    return img


def _paint_points(img: np.ndarray, start: Any, goal: Any, radius: float) -> np.ndarray:
    shape = img.shape[:2]
    img[draw_points(shape, [tuple(start)], radius) > 0] = BLUE
    img[draw_points(shape, [tuple(goal)], radius) > 0] = RED
    return img


def render_scenario(
    record: np.void, runs: int, point_radius: float = DEFAULT_POINT_RADIUS
) -> dict[str, np.ndarray]:
    """The five pictures of one scenario.

    Args:
        record: one record of :func:`nets.training.shards.scenario_dtype`.
        runs: RRT runs per scenario (to scale the overview heat).
        point_radius: start/goal disc radius in cells.

    Returns:
        ``{"map", "points", "task", "guidance", "overview"}`` -> (H, W, 3) uint8 RGB.
    """
    free = np.asarray(record["map"])
    start, goal = np.asarray(record["start"]), np.asarray(record["goal"])
    mask = np.asarray(record["mask"]) != 0
    counts = np.asarray(record["counts"]).astype(np.float32)
    base = _rgb_map(free)
    points = np.full_like(base, 255)
    _paint_points(points, start, goal, point_radius)
    task = _paint_points(base.copy(), start, goal, point_radius)
    guidance = base.copy()
    guidance[mask] = GREEN
    _paint_points(guidance, start, goal, point_radius)
    # heat: light green (one path) to dark green (every run), blended over white
    frac = np.clip(counts / max(1, runs), 0.0, 1.0)[..., None]
    light = np.array([190, 240, 190], np.float32)
    dark = np.array([0, 110, 0], np.float32)
    heat = light + (dark - light) * np.sqrt(frac)
    overview = base.astype(np.float32)
    overview = np.where((counts > 0)[..., None], heat, overview).astype(np.uint8)
    _paint_points(overview, start, goal, point_radius)
    return {"map": base, "points": points, "task": task, "guidance": guidance, "overview": overview}


def _write_png(path: Path, rgb: np.ndarray) -> None:
    img = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR) if rgb.ndim == 3 else rgb
    ok, buf = cv2.imencode(".png", img)
    try:
        if not ok:
            raise OSError("cannot encode PNG")
        atomic_write_bytes(path, buf.tobytes())
    except OSError:
        raise DatagenError(f"cannot write {path}") from None


# ------------------------------------------------------------------------------ reading
def open_dataset(directory: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a dataset's manifest, turning format errors into :class:`DatagenError`.

    Args:
        directory: dataset directory.

    Returns:
        The manifest.
    """
    try:
        return read_manifest(directory)
    except ShardError as exc:
        raise DatagenError(str(exc)) from None


def iter_records(
    directory: str | os.PathLike[str], split: str | None = None
) -> Iterator[tuple[str, np.void]]:
    """Yield ``(split, record)`` over the finished shards in manifest order.

    Args:
        directory: dataset directory.
        split: only this split (None = all).

    Raises:
        DatagenError: on a bad manifest or a corrupt/truncated shard (naming the file).
    """
    m = open_dataset(directory)
    size = m["size"]
    for entry in m["shards"]:
        if split is not None and entry["split"] != split:
            continue
        path = Path(directory) / entry["file"]
        try:
            arr = read_shard(path, size)
        except ShardError as exc:
            raise DatagenError(str(exc)) from None
        if len(arr) != int(entry["count"]):
            raise DatagenError(
                f"shard {path}: holds {len(arr)} records but the manifest says {entry['count']}"
            )
        for rec in arr:
            yield entry["split"], rec


def get_record(directory: str | os.PathLike[str], index: int, split: str = "train") -> np.void:
    """Scenario ``index`` of a split (manifest order).

    Raises:
        DatagenError: if the index is out of range or a shard is bad.
    """
    if index < 0:
        raise DatagenError(f"--index must be >= 0, got {index}")
    m = open_dataset(directory)
    offset = 0
    for entry in split_shards(m, split):
        n = int(entry["count"])
        if index < offset + n:
            path = Path(directory) / entry["file"]
            try:
                arr = read_shard(path, m["size"])
            except ShardError as exc:
                raise DatagenError(str(exc)) from None
            if len(arr) != n:
                raise DatagenError(
                    f"shard {path}: holds {len(arr)} records but the manifest says {n}"
                )
            return arr[index - offset]
        offset += n
    raise DatagenError(
        f"--index {index} is out of range: the {split} split holds {offset} scenarios"
    )


def export_scenario(
    directory: str | os.PathLike[str],
    index: int,
    out: str | os.PathLike[str],
    split: str = "train",
    point_radius: float = DEFAULT_POINT_RADIUS,
) -> list[Path]:
    """Write one scenario's PNGs and ``scenario.json`` (see the module docstring).

    Args:
        directory: dataset directory.
        index: scenario number within ``split``.
        out: folder to write into (created).
        split: "train" or "test".
        point_radius: start/goal disc radius in cells.

    Returns:
        The written files.
    """
    if split not in SPLITS:
        raise DatagenError(f"--split must be one of {', '.join(SPLITS)}, got {split!r}")
    m = open_dataset(directory)
    rec = get_record(directory, index, split)
    outp = Path(out)
    try:
        outp.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DatagenError(f"cannot create {outp}: {exc.strerror or exc}") from None
    pics = render_scenario(rec, int(m["runs"]), point_radius)
    written = []
    for name in COLUMNS:
        p = outp / f"{name}.png"
        _write_png(p, pics[name])
        written.append(p)
    p = outp / "counts.png"
    _write_png(p, np.asarray(rec["counts"], np.uint8))
    written.append(p)
    families = m["families"]
    meta = {
        "dataset": str(Path(directory).resolve()),
        "split": split,
        "index": index,
        "family": families[int(rec["family"])],
        "map_id": int(rec["map_id"]),
        "task_id": int(rec["task_id"]),
        "start": [float(v) for v in rec["start"]],
        "goal": [float(v) for v in rec["goal"]],
        "coordinates": "cells; x = column, y = row; cell (r, c) covers x in [c, c+1), y in [r, r+1)",
        "runs": int(m["runs"]),
        "successes": int(rec["successes"]),
        "size": list(m["size"]),
        "colours": {
            "free": "white",
            "obstacle": "black",
            "start": "blue",
            "goal": "red",
            "guidance": "green",
        },
    }
    map_files = m.get("map_files")
    if isinstance(map_files, list) and 0 <= int(rec["map_id"]) < len(map_files):
        meta["map_file"] = map_files[int(rec["map_id"])]  # a --maps dataset: the source file
    p = outp / "scenario.json"
    p.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    written.append(p)
    return written


def preview(
    directory: str | os.PathLike[str],
    out: str | os.PathLike[str],
    pick: int = 0,
    point_radius: float = DEFAULT_POINT_RADIUS,
) -> Path:
    """One picture laid out like the paper's dataset table: a row per family, columns map,
    points, task, guidance, overview.

    Args:
        directory: dataset directory.
        out: PNG file to write.
        pick: show the ``pick``-th scenario of each family (manifest order, train first).
        point_radius: start/goal disc radius in cells.

    Returns:
        The written file.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    m = open_dataset(directory)
    families = m["families"]
    found: dict[int, np.void] = {}
    seen: dict[int, int] = {}
    for _, rec in iter_records(directory):
        f = int(rec["family"])
        if f in found:
            continue
        if seen.get(f, 0) == pick:
            found[f] = np.array(rec).copy()[()]
        seen[f] = seen.get(f, 0) + 1
        if len(found) == len(families):
            break
    if not found:
        raise DatagenError(f"{directory}: the dataset has no finished scenarios to preview")
    rows = sorted(found)
    fig = Figure(figsize=(2.0 * len(COLUMNS) + 1.0, 2.0 * len(rows) + 0.4), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(rows), len(COLUMNS), squeeze=False)
    titles = ("Map", "Points", "Task", "Guidance", "Overview")
    for i, f in enumerate(rows):
        pics = render_scenario(found[f], int(m["runs"]), point_radius)
        for j, col in enumerate(COLUMNS):
            ax = axes[i][j]
            ax.imshow(pics[col], interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(titles[j], fontsize=11)
        axes[i][0].set_ylabel(families[f].capitalize(), fontsize=11)
    h, w = m["size"]
    fig.suptitle(f"{Path(directory).name}: {h}x{w}, {m['runs']} RRT runs per task", fontsize=10)
    fig.tight_layout()
    outp = Path(out)
    try:
        outp.parent.mkdir(parents=True, exist_ok=True)
        with atomic_writer(outp) as fh:
            fig.savefig(fh, format="png")
    except OSError as exc:
        raise DatagenError(f"cannot write {outp}: {exc.strerror or exc}") from None
    return outp
