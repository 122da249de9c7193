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
