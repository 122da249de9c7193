"""Build the shipped ``quick`` suite: small maps, one or two tasks each, oracle masks and
near-optimal lengths, under ``benchmarks/suites/quick/``.

The maps, tasks and oracle masks come from the project's own dataset generator
(``lwplan-datagen``): a five-scenario dataset, one 64 x 64 map of each scene family (maze,
corridor, rooms, junction, objects) with one task each, from a fixed seed. The oracle of a task is
the generator's ground-truth mask (union of its 50 RRT paths), as in the ``paper`` suite.
Re-run after changing anything (takes about half a minute)::

    python -m benchmarks.quick_suite

Files written (all tiny): ``<family>.png`` (white free, black obstacle),
``<task>_oracle.png`` (grayscale, 255 on the mask) and ``tasks.json`` (with the near-optimal
length of every task, :mod:`benchmarks.optimal`).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from benchmarks.optimal import near_optimal_path
from benchmarks.tasks import QUICK_DIR
from lwplan_ompl import load_map, validate_task
from nets.fileio import atomic_write_bytes, atomic_write_text

#: Map side in cells, and the generator's seed.
SIZE = 64
SEED = 3


def generate_dataset(folder: Path, seed: int = SEED, size: int = SIZE) -> None:
    """Make a five-scenario dataset (one map per family, one task per map) with ``lwplan-datagen``."""
    from datagen.cli import main as datagen_main

    rc = datagen_main(
        [
            "--out",
            str(folder),
            "--count",
            "5",
            "--size",
            str(size),
            "--tasks-per-map",
            "1",
            "--maps-per-shard",
            "1",
            "--test-fraction",
            "0",
            "--workers",
            "1",
            "--seed",
            str(seed),
            "--quiet",
        ]
    )
    if rc != 0:
        raise RuntimeError(f"lwplan-datagen failed with exit code {rc}")


def dataset_records(folder: Path) -> tuple[list[str], list]:
    """(family names, one record per family) of a dataset, read with numpy only."""
    manifest = json.loads((folder / "manifest.json").read_text())
    families = list(manifest["families"])
    picked: dict[int, object] = {}
    for s in manifest["shards"]:
        for rec in np.load(folder / s["file"], allow_pickle=False):
            picked.setdefault(int(rec["family"]), rec)
    return families, [picked[k] for k in sorted(picked)]


def _write_png(path: Path, img: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError(f"cannot encode {path}")
    atomic_write_bytes(path, buf.tobytes())


def build(folder: Path = QUICK_DIR, seed: int = SEED) -> dict:
    """Write the suite into ``folder``; returns the tasks document."""
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        generate_dataset(Path(tmp) / "ds", seed)
        families, records = dataset_records(Path(tmp) / "ds")
    for old in folder.glob("*.png"):
        old.unlink()
    entries = []
    for rec in records:
        family = families[int(rec["family"])]
        name = f"{family}-0"
        free = np.asarray(rec["map"]) != 0
        _write_png(folder / f"{family}.png", np.where(free, 255, 0).astype(np.uint8))
        _write_png(
            folder / f"{name}_oracle.png",
            np.where(np.asarray(rec["mask"]) != 0, 255, 0).astype(np.uint8),
        )
        grid = load_map(folder / f"{family}.png")
        start = tuple(float(v) for v in rec["start"])
        goal = tuple(float(v) for v in rec["goal"])
        validate_task(grid, start, goal)
        opt = near_optimal_path(grid, start, goal)
        entries.append(
            {
                "name": name,
                "map": f"{family}.png",
                "family": family,
                "start": list(start),
                "goal": list(goal),
                "oracle": f"{name}_oracle.png",
                "oracle_kind": "dataset-mask",
                "optimal_length": round(opt.length, 6),
            }
        )
        print(
            f"{name}: {grid.height}x{grid.width}, near-optimal length {opt.length:.3f}",
            file=sys.stderr,
        )
    doc = {
        "suite": "quick",
        "note": (
            f"built by python -m benchmarks.quick_suite from lwplan-datagen (seed {seed}, "
            f"{SIZE}x{SIZE}, one map per family); start/goal in cells (x = column, y = row); "
            "oracle = the generator's ground-truth mask (union of 50 RRT paths)"
        ),
        "tasks": entries,
    }
    atomic_write_text(folder / "tasks.json", json.dumps(doc, indent=1) + "\n")
    return doc


if __name__ == "__main__":
    build()
