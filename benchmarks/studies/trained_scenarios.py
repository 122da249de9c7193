"""How many distinct scenarios has a lineage of models (each warm-started from the last) trained on?

``python -m benchmarks.studies.trained_scenarios --stage NAME DATASET... [--stage ...] [--out FILE]``

Each ``--stage`` names one ``lwplan-train`` run and the datasets it was given, each as
``DIR`` (the train-split shards its ``manifest.json`` lists now) or ``DIR@A:B[,C:D...]`` (the
train-split shards at plan positions A to B-1, C to D-1, ..., 0-based over both splits as
``lwplan-datagen --shards`` counts them: the shards that existed when that run trained). A
window is read from the job's plan, not from the files, so a stage whose shards are gone from
disk (or were in another folder of the same job) still counts; the result says how many of its
train shards are on disk now.

A run trains on a dataset's train split minus the maps ``lwplan-train`` holds out for
validation (``--val-fraction``, default 0.1, by :func:`nets.training.shards.split_by_map` on
the map ids it was given), so the held-out maps move when a dataset grows. A scenario counts
once however many stages trained on it; the result gives, per stage and dataset, the scenarios
trained on (this equals the ``n_train`` that run's ``config.json`` records) and, per dataset and
in all, the distinct scenarios over all stages.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.probe_io import git_commit, write_result
from datagen.params import Params
from datagen.plan import plan_shards, tasks_on_map
from nets.training.shards import ShardError, read_manifest, split_by_map, split_shards


@dataclass(frozen=True)
class DatasetSpec:
    """One dataset of a stage: its folder and, optionally, plan windows ``[(lo, hi), ...]``."""

    directory: Path
    windows: tuple[tuple[int, int], ...] | None


def parse_dataset(text: str) -> DatasetSpec:
    """``DIR`` or ``DIR@A:B[,C:D...]`` -> :class:`DatasetSpec` (ValueError on a bad window)."""
    path, sep, rest = text.partition("@")
    if not sep:
        return DatasetSpec(Path(path), None)
    windows = []
    for part in rest.split(","):
        lo, colon, hi = part.partition(":")
        if not colon or not lo.isdigit() or not hi.isdigit() or int(lo) >= int(hi):
            raise ValueError(f"bad plan window {part!r} in {text!r} (want A:B with A < B)")
        windows.append((int(lo), int(hi)))
    return DatasetSpec(Path(path), tuple(windows))


def scenario_keys(spec: DatasetSpec) -> tuple[np.ndarray, np.ndarray, int, int]:
    """The train-split scenarios ``spec`` gives ``lwplan-train``.

    Returns:
        ``(keys, maps, train_shards, on_disk)``: (N,) int64 scenario keys ``map_id *
        tasks_per_map + task`` and (N,) int64 map ids, in split order; the number of train
        shards and how many of them exist in the folder now.
    """
    manifest = read_manifest(spec.directory)
    params = Params.from_json(manifest["params"])
    present = {e["file"] for e in split_shards(manifest, "train")}
    full = plan_shards(params)
    plan = [s for s in full if s.split == "train"]
    if spec.windows is None:
        chosen = [s for s in plan if s.file in present]
    else:
        for lo, hi in spec.windows:
            if hi > len(full):
                raise ValueError(
                    f"plan window {lo}:{hi} is outside {spec.directory}'s 0:{len(full)}"
                )
        chosen = [s for s in plan if any(lo <= s.index < hi for lo, hi in spec.windows)]
    pairs = [
        (j, t)
        for s in chosen
        for j in range(s.first_map, s.first_map + s.n_maps)
        for t in range(tasks_on_map(params, j))
    ]
    arr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    keys = arr[:, 0] * params.tasks_per_map + arr[:, 1]
    on_disk = sum(s.file in present for s in chosen)
    return keys, arr[:, 0], len(chosen), on_disk


def trained_keys(keys: np.ndarray, maps: np.ndarray, val_fraction: float) -> np.ndarray:
    """The keys left after ``lwplan-train``'s validation hold-out (by map)."""
    keep, _ = split_by_map(maps, val_fraction)
    return keys[keep]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.trained_scenarios",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--stage",
        nargs="+",
        action="append",
        required=True,
        metavar="NAME_OR_DATASET",
        help="a stage's name, then its datasets as DIR or DIR@A:B[,C:D...] (plan windows of "
        "the shards it trained on); repeat per stage, in training order",
    )
    ap.add_argument(
        "--val-fraction",
        type=float,
        default=0.1,
        help="the share of each dataset's maps lwplan-train held out (default 0.1, its default)",
    )
    ap.add_argument(
        "--out", type=Path, default=None, help="JSON result file (default: stdout only)"
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not 0 <= args.val_fraction < 1:
        print("error: --val-fraction must be in [0, 1)", file=sys.stderr)
        return 2
    try:
        stages = []
        for item in args.stage:
            if len(item) < 2:
                raise ValueError(f"--stage {item[0]} names no dataset")
            stages.append((item[0], [parse_dataset(t) for t in item[1:]]))
        loaded = {
            (name, str(d.directory.resolve()), d.windows): scenario_keys(d)
            for name, specs in stages
            for d in specs
        }
    except (ValueError, ShardError, OSError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    union: dict[str, set[int]] = {}  # per dataset (named as first given)
    labels: dict[str, str] = {}
    rows = []
    for name, specs in stages:
        for d in specs:
            keys, maps, n_shards, on_disk = loaded[(name, str(d.directory.resolve()), d.windows)]
            kept = trained_keys(keys, maps, args.val_fraction)
            label = labels.setdefault(str(d.directory.resolve()), str(d.directory))
            union.setdefault(label, set()).update(kept.tolist())
            rows.append(
                {
                    "stage": name,
                    "dataset": str(d.directory),
                    "plan_windows": None if d.windows is None else [list(w) for w in d.windows],
                    "train_shards": n_shards,
                    "train_shards_on_disk_now": on_disk,
                    "train_split_scenarios": int(len(keys)),
                    "trained_on": int(len(kept)),
                }
            )
    doc = {
        "benchmark": "trained_scenarios",
        "command": "python -m benchmarks.studies.trained_scenarios "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "commit": git_commit(Path(__file__).resolve().parents[1]),
        "val_fraction": args.val_fraction,
        "stages": rows,
        "distinct_per_dataset": {k: len(v) for k, v in union.items()},
        "distinct_total": sum(len(v) for v in union.values()),
    }
    print(json.dumps({k: doc[k] for k in ("distinct_per_dataset", "distinct_total")}, indent=1))
    for r in rows:
        print(
            f"{r['stage']:>10} {r['dataset']:<24} trained on {r['trained_on']:>6}"
            f" ({r['train_shards_on_disk_now']}/{r['train_shards']} train shards on disk)"
        )
    if args.out is not None:
        write_result(args.out, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
