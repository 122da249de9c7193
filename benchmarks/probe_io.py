"""Shared plumbing of the benchmark scripts: the probes' ``--maps-root`` / ``--out`` options,
the atomic JSON result file, and what a result records about the machine and the code."""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
from pathlib import Path

from nets.fileio import atomic_write_text

#: The real maps from outside the project (MP dataset images, Moving AI maps).
DEFAULT_ROOT = Path(__file__).resolve().parents[2] / "shared" / "data"


def probe_parser(prog: str, doc: str | None, default_out: str | None) -> argparse.ArgumentParser:
    """An argument parser with ``--maps-root`` and ``--out`` (``default_out`` None: the script
    picks the file itself)."""
    ap = argparse.ArgumentParser(
        prog=prog, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--maps-root",
        type=Path,
        default=DEFAULT_ROOT,
        help="folder with mp_validation/ and movingai/ (default ../shared/data)",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=None if default_out is None else Path(default_out),
        help=f"result file (default {default_out or 'chosen by the script'})",
    )
    return ap


def write_result(path: Path, obj: dict) -> None:
    """Write ``obj`` as indented JSON to ``path`` through a temporary file and a rename."""
    atomic_write_text(path, json.dumps(obj, indent=1), make_parents=True)


def git_commit(repo: Path) -> str:
    """Short hash of ``repo``'s HEAD ("unknown" outside a git checkout)."""
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=repo,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (or the platform's processor string)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def add_scoring_options(ap: argparse.ArgumentParser, default_out: str) -> None:
    """The options of a script that scores models on a dataset: ``--data``, ``--split``,
    ``--batch-size`` and ``--out`` (default ``default_out``)."""
    ap.add_argument("--data", type=Path, required=True, help="lwplan-datagen dataset folder")
    ap.add_argument(
        "--split", default="train", choices=("train", "test"), help="split (default train)"
    )
    ap.add_argument("--batch-size", type=int, default=32, help="scenarios per pass (default 32)")
    ap.add_argument(
        "--out", type=Path, default=Path(default_out), help=f"result file (default {default_out})"
    )


class ProbeInputError(ValueError):
    """Bad input to a benchmark script (one line, printed as ``prog: error: ...``)."""


def open_models_and_split(
    checkpoints: list[Path], data: Path, split: str, batch_size: int, **dataset_kw
) -> tuple[list, object]:
    """Check a model-scoring script's input and open it: the generators (folded for
    inference, eval mode) and the dataset's split.

    Args:
        checkpoints: generator checkpoint files.
        data: a ``lwplan-datagen`` dataset folder.
        split: ``"train"`` or ``"test"``.
        batch_size: scenarios per pass (checked to be >= 1).
        **dataset_kw: passed to :class:`nets.training.shards.ScenarioDataset`.

    Returns:
        ``(models, dataset)``.

    Raises:
        ProbeInputError: a missing checkpoint or dataset, a bad batch size, a checkpoint or
            shard that does not load, or an empty split; checked before any work starts.
    """
    for ck in checkpoints:
        if not ck.is_file():
            raise ProbeInputError(f"no checkpoint {ck}")
    if not (data / "manifest.json").is_file():
        raise ProbeInputError(f"no dataset at {data} (manifest.json missing)")
    if batch_size < 1:
        raise ProbeInputError("--batch-size must be >= 1")
    from nets.checkpoint import CheckpointError, load_generator
    from nets.training.shards import ScenarioDataset, ShardError

    try:
        models = [load_generator(ck, fuse_bn=True)[0].eval() for ck in checkpoints]
        dataset = ScenarioDataset(data, split, **dataset_kw)
    except (CheckpointError, ShardError) as exc:
        raise ProbeInputError(str(exc)) from None
    if len(dataset) == 0:
        raise ProbeInputError(f"{data} has no {split} scenarios")
    return models, dataset
