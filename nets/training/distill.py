"""Teacher targets for distillation: a model's eight-view mean map of every training scenario.

``lwplan-distill CKPT --data DIR --out TDIR`` runs the generator in ``CKPT`` on the eight
symmetric views of each scenario of ``DIR``'s training split (test-time augmentation,
:mod:`nets.tta`), averages the maps and stores them, one per scenario in split order, as
``TDIR/targets.npy``: ``(N, H, W)`` uint8, probability x 255 rounded. ``lwplan-train --teacher
TDIR --teacher-weight A`` then trains on ``(1 - A) * mask + A * teacher`` instead of the mask
alone (validation and every reported figure stay on the RRT ground truth).

Why: on the validation maps the shipped network's eight-view mean scores higher than its
single pass (``val16k`` mIoU 0.742 against 0.734, connectivity 0.883 against 0.863;
``MODEL_CARD.md``), for eight times the inference. Training the single pass towards that mean
(self-distillation from the ensemble of views) tries to move some of the gain into the one
pass the plugin runs by default. The eight-view mean is exactly equivariant under the
symmetries the training augmentation draws, so a stored target turned with its input stays the
teacher's map of the turned task.

``TDIR/teacher.json`` records the checkpoint (path, SHA-256), the dataset's training shards
(file, count) and map size, and how many scenarios are done; an interrupted run resumes from
there (``targets.partial.npy``), and ``targets.npy`` appears only when every scenario is done.
Bad input (a missing or bad checkpoint, a dataset without training scenarios, an output folder
made for another checkpoint or dataset without ``--force``): one line on stderr, exit 2, before
any work.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nets.cliargs import OneLineParser, UsageError, integer
from nets.fileio import atomic_write_json
from nets.onnx_format import file_sha256
from nets.training.shards import ScenarioDataset, ShardError, read_manifest, split_shards

__all__ = [
    "NO_TEACHER",
    "TARGETS_NAME",
    "TEACHER_NAME",
    "TeacherError",
    "TeacherTargets",
    "build_parser",
    "main",
    "make_targets",
]

PROG = "lwplan-distill"
#: The record of a teacher folder.
TEACHER_NAME = "teacher.json"
#: The finished targets of a teacher folder.
TARGETS_NAME = "targets.npy"
#: What ``lwplan-train --teacher`` takes in place of a folder for a dataset without a teacher.
NO_TEACHER = "none"
_PARTIAL_NAME = "targets.partial.npy"


class TeacherError(ValueError):
    """A bad checkpoint, dataset or teacher folder (one line; the tools exit 2)."""


def dataset_fingerprint(data: str | os.PathLike[str]) -> dict[str, Any]:
    """What a teacher folder must match: the dataset's map size and training shards.

    Raises:
        ShardError: a bad manifest.
    """
    manifest = read_manifest(data)
    shards = [[str(e["file"]), int(e["count"])] for e in split_shards(manifest, "train")]
    return {"size": [int(v) for v in manifest["size"]], "train_shards": shards}


@dataclass(frozen=True)
class TeacherTargets:
    """A finished teacher folder, opened for training.

    Attributes:
        directory: the folder.
        targets: ``(N, H, W)`` uint8 memory map, probability x 255, in split order.
        record: ``teacher.json``'s content.
    """

    directory: Path
    targets: np.ndarray
    record: dict[str, Any]

    @classmethod
    def open(
        cls, directory: str | os.PathLike[str], data: str | os.PathLike[str]
    ) -> TeacherTargets:
        """Open ``directory``'s targets for dataset ``data``.

        Raises:
            TeacherError: not a finished teacher folder, or one made for another dataset.
        """
        directory = Path(directory)
        path = directory / TARGETS_NAME
        try:
            record = json.loads((directory / TEACHER_NAME).read_text())
        except (OSError, ValueError):
            raise TeacherError(
                f"--teacher {directory}: no readable {TEACHER_NAME} (make it with {PROG})"
            ) from None
        if not path.is_file():
            raise TeacherError(
                f"--teacher {directory}: unfinished (no {TARGETS_NAME}; "
                f"run {PROG} again to finish it)"
            )
        try:
            want = dataset_fingerprint(data)
        except ShardError as exc:
            raise TeacherError(str(exc)) from None
        if not isinstance(record, dict) or record.get("dataset") != want:
            raise TeacherError(
                f"--teacher {directory}: made for another dataset than {data} "
                "(its training shards differ)"
            )
        try:
            targets = np.load(path, mmap_mode="r")
        except (OSError, ValueError) as exc:
            raise TeacherError(
                f"--teacher {directory}: unreadable {TARGETS_NAME} ({exc})"
            ) from None
        n = sum(c for _, c in want["train_shards"])
        if targets.shape != (n, *want["size"]) or targets.dtype != np.uint8:
            raise TeacherError(
                f"--teacher {directory}: {TARGETS_NAME} has shape {targets.shape}, "
                f"expected {(n, *want['size'])}"
            )
        return cls(directory, targets, record)


def make_targets(
    checkpoint: str | os.PathLike[str],
    data: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    batch_size: int = 4,
    force: bool = False,
    log: Any = None,
) -> dict[str, Any]:
    """Write (or finish) the teacher folder ``out`` for ``data``'s training split.

    Args:
        checkpoint: the teacher generator.
        data: dataset directory.
        out: teacher folder (created).
        batch_size: scenarios per forward call (each becomes 8 views).
        force: start over in a folder made for another checkpoint or dataset.
        log: a text stream for progress lines (None: quiet).

    Returns:
        ``teacher.json``'s content.

    Raises:
        TeacherError: bad checkpoint, dataset or folder (nothing written).
    """
    import torch

    from nets.checkpoint import CheckpointError, load_generator
    from nets.models import to_model_input
    from nets.tta import predict_tta, views_for

    out = Path(out)
    try:
        model, _ = load_generator(checkpoint)
    except CheckpointError as exc:
        raise TeacherError(str(exc)) from None
    try:
        fingerprint = dataset_fingerprint(data)
        dataset = ScenarioDataset(data, "train")
    except ShardError as exc:
        raise TeacherError(str(exc)) from None
    n = len(dataset)
    if n == 0:
        raise TeacherError(f"dataset {data} has no train scenarios")
    want = {
        "checkpoint": os.fspath(checkpoint),
        "checkpoint_sha256": file_sha256(checkpoint),
        "dataset": fingerprint,
        "views": len(views_for((int(fingerprint["size"][0]), int(fingerprint["size"][1])))),
        "quantisation": "uint8, probability x 255 rounded",
    }
    record_path = out / TEACHER_NAME
    record: dict[str, Any] | None = None
    if record_path.is_file():
        try:
            record = json.loads(record_path.read_text())
        except ValueError:
            record = None
        if not isinstance(record, dict):
            record = None
        same = record is not None and all(
            record.get(k) == want[k] for k in ("checkpoint_sha256", "dataset", "views")
        )
        if not same and not force:
            raise TeacherError(
                f"--out {out}: a teacher folder made for another checkpoint or dataset "
                "(--force starts over)"
            )
        if not same:
            shutil.rmtree(out)
            record = None
    elif out.exists() and (not out.is_dir() or any(out.iterdir())):
        # never deleted, even with --force: it may be anything of the user's
        raise TeacherError(
            f"--out {out}: exists and is not a teacher folder; name a new or empty folder"
        )
    if record is not None and record.get("done") == n and (out / TARGETS_NAME).is_file():
        return record
    out.mkdir(parents=True, exist_ok=True)
    h, w = fingerprint["size"]
    partial = out / _PARTIAL_NAME
    done = int(record.get("done", 0)) if record is not None and partial.is_file() else 0
    if done == 0:
        arr = np.lib.format.open_memmap(partial, mode="w+", dtype=np.uint8, shape=(n, h, w))
    else:
        arr = np.load(partial, mmap_mode="r+")
    record = {**want, "done": done, "n": n, "seconds": float((record or {}).get("seconds", 0.0))}
    atomic_write_json(record_path, record)

    def run(a: np.ndarray) -> np.ndarray:
        return model(to_model_input(torch.from_numpy(a), model.input_kind)).numpy()

    last = time.perf_counter()
    with torch.inference_mode():
        while done < n:
            stop = min(n, done + batch_size)
            x = np.stack([dataset[i][0] for i in range(done, stop)])
            mean = predict_tta(run, x)[:, 0]
            arr[done:stop] = np.clip(np.rint(mean * 255.0), 0, 255).astype(np.uint8)
            done = stop
            now = time.perf_counter()
            if now - last > 30 or done == n:
                arr.flush()
                record["done"], record["seconds"] = done, record["seconds"] + now - last
                last = now
                atomic_write_json(record_path, record)
                if log is not None:
                    print(f"{PROG}: {done} / {n} scenarios", file=log, flush=True)
    del arr
    os.replace(partial, out / TARGETS_NAME)
    atomic_write_json(record_path, record)
    return record


def build_parser() -> argparse.ArgumentParser:
    """``lwplan-distill``'s options."""
    p = OneLineParser(
        prog=PROG,
        description="Store a generator's eight-view mean map (test-time augmentation) of every "
        "training scenario of a dataset, as targets for lwplan-train --teacher.",
    )
    p.add_argument(
        "checkpoint", help="the teacher generator's checkpoint (e.g. the shipped default.pt)"
    )
    p.add_argument(
        "--data",
        required=True,
        help="dataset directory (manifest.json, shards/); its training split is done",
    )
    p.add_argument(
        "--out",
        required=True,
        help="teacher folder to write: teacher.json and targets.npy (resumes an unfinished one)",
    )
    p.add_argument(
        "--batch-size",
        type=integer,
        default=4,
        help="scenarios per forward call, each run as 8 views (default: 4)",
    )
    p.add_argument(
        "--threads",
        type=integer,
        default=0,
        help="torch CPU threads (default: 0 = torch's default)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="start over in a folder made for another checkpoint or dataset",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.batch_size < 1:
            raise UsageError("--batch-size must be at least 1")
        if args.threads < 0:
            raise UsageError("--threads must be 0 or more")
        if not Path(args.checkpoint).is_file():
            raise UsageError(f"checkpoint {args.checkpoint}: no such file")
        if args.threads:
            import torch

            torch.set_num_threads(args.threads)
        record = make_targets(
            args.checkpoint,
            args.data,
            args.out,
            batch_size=args.batch_size,
            force=args.force,
            log=sys.stderr,
        )
    except (UsageError, TeacherError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    print(f"{PROG}: {record['n']} teacher maps in {args.out} ({record['seconds']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
