"""Tiny synthetic datasets in the :mod:`nets.training.shards` format, for tests and smoke runs.

Maps hold random axis-aligned rectangles; start and goal are random free cells; the
"ground truth" is a thick straight segment from start to goal (clipped to free space),
standing in for the RRT paths of the real generator. Not for training real models.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from nets.training.shards import (
    DEFAULT_FAMILIES,
    empty_records,
    family_counts,
    shard_filename,
    write_manifest,
    write_shard,
)

__all__ = ["make_synthetic_dataset"]


def _segment_mask(h: int, w: int, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    rows = np.arange(h)[:, None] + 0.5
    cols = np.arange(w)[None, :] + 0.5
    d = b - a
    length2 = float(d @ d) or 1e-9
    t = np.clip(((cols - a[0]) * d[0] + (rows - a[1]) * d[1]) / length2, 0.0, 1.0)
    dist2 = (cols - (a[0] + t * d[0])) ** 2 + (rows - (a[1] + t * d[1])) ** 2
    return dist2 <= radius * radius


def make_synthetic_dataset(
    directory: str | os.PathLike[str],
    n_train: int = 12,
    n_test: int = 4,
    size: int = 32,
    seed: int = 0,
    runs: int = 4,
    shard_size: int = 8,
    line_radius: float = 1.5,
) -> Path:
    """Write a small random dataset (manifest + shards) into ``directory``.

    Args:
        directory: output dataset directory (created).
        n_train: number of training scenarios.
        n_test: number of test scenarios.
        size: map height = width in cells.
        seed: random seed.
        runs: value stored as ``manifest["runs"]``; ``counts`` = ``runs`` on the mask.
        shard_size: scenarios per shard file.
        line_radius: half-width in cells of the straight start-goal "path".

    Returns:
        The dataset directory.
    """
    rng = np.random.default_rng(seed)
    directory = Path(directory)
    shards: list[dict[str, object]] = []
    counts: dict[str, dict[str, int]] = {}
    task_id = 0
    for split, n in (("train", n_train), ("test", n_test)):
        split_counts = dict.fromkeys(DEFAULT_FAMILIES, 0)
        for index, lo in enumerate(range(0, n, shard_size)):
            k = min(shard_size, n - lo)
            rec = empty_records(k, size, size)
            for i in range(k):
                free = np.ones((size, size), dtype=np.uint8)
                for _ in range(rng.integers(1, 4)):
                    r0, c0 = rng.integers(0, size - 4, size=2)
                    rh, cw = rng.integers(2, max(3, size // 4), size=2)
                    free[r0 : r0 + rh, c0 : c0 + cw] = 0
                cells = np.argwhere(free > 0)
                s, g = cells[rng.choice(len(cells), size=2, replace=False)]
                start = np.array([s[1] + 0.5, s[0] + 0.5], dtype=np.float32)
                goal = np.array([g[1] + 0.5, g[0] + 0.5], dtype=np.float32)
                mask = (_segment_mask(size, size, start, goal, line_radius) & (free > 0)).astype(
                    np.uint8
                )
                mask[s[0], s[1]] = mask[g[0], g[1]] = 1
                rec[i]["map"] = free
                rec[i]["start"] = start
                rec[i]["goal"] = goal
                rec[i]["mask"] = mask
                rec[i]["counts"] = mask * runs
                rec[i]["family"] = int(rng.integers(0, len(DEFAULT_FAMILIES)))
                rec[i]["map_id"] = task_id
                rec[i]["task_id"] = task_id
                rec[i]["successes"] = runs
                task_id += 1
            rel = shard_filename(split, index)
            digest = write_shard(directory / rel, rec)
            shards.append({"file": rel, "split": split, "count": k, "sha256": digest})
            for name, c in family_counts(rec).items():
                split_counts[name] += c
        counts[split] = split_counts
    write_manifest(
        directory,
        {
            "format_version": 1,
            "generator_version": "nets.synthetic",
            "seed": seed,
            "params": {"line_radius": line_radius, "kind": "synthetic"},
            "size": [size, size],
            "runs": runs,
            "families": list(DEFAULT_FAMILIES),
            "shards": shards,
            "counts": counts,
        },
    )
    return directory
