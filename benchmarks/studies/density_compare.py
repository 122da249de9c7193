"""Per task: two ``lwplan-bench`` runs of the same suite, one with the density radius and one
without, side by side (``benchmarks/results/density_radius/compare.txt``).

For each planner row and task: the median time to 1.05 x the optimum of the run with the
scaling divided by that of the run without it (``0``: only the scaled run got there, ``inf``:
only the unscaled one, ``nan``: neither), with both success rates (off / on); per planner the
median of those ratios over tasks (each task counts once) and how many tasks got faster or
slower. The unguided rows are untouched by the option: their ratios show the machine's drift
between the two runs.

Run: ``python -m benchmarks.studies.density_compare OFF_DIR ON_DIR [OFF_DIR ON_DIR ...]`` (folders
written by ``lwplan-bench``, each with ``summary.json``); prints the table.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

ROWS = (
    "Guided-RRTstar",
    "Guided-InformedRRTstar",
    "Guided-BITstar",
    "Guided-ABITstar",
    "Guided-EITstar",
    "InformedRRTstar",
    "BITstar",
    "EITstar",
)


def _seconds(value) -> float:
    return math.inf if value in (None, "inf") else float(value)


def task_ratio(off: dict, on: dict) -> float:
    """Time to near-optimal, on / off, for one planner on one task (see module docstring)."""
    a, b = _seconds(off["near_time"]), _seconds(on["near_time"])
    if math.isinf(a) and math.isinf(b):
        return math.nan
    if math.isinf(a):
        return 0.0
    if math.isinf(b):
        return math.inf
    return b / a


def compare(off_dir: Path, on_dir: Path, setting: str = "default") -> list[str]:
    """The lines for one pair of runs."""
    off = json.loads((off_dir / "summary.json").read_text())["settings"][setting]["per_task"]
    on = json.loads((on_dir / "summary.json").read_text())["settings"][setting]["per_task"]
    lines = [f"== {off_dir.name} vs {on_dir.name} (near_time on/off per task; success off/on)"]
    for row in ROWS:
        if not all(row in off[t] and row in on.get(t, {}) for t in off):
            continue
        ratios, cells = [], []
        for t in off:
            r = task_ratio(off[t][row], on[t][row])
            ratios.append(r)
            s_off, s_on = off[t][row]["success_rate"], on[t][row]["success_rate"]
            cells.append(f"{t[:12]}:{r:.2f}({s_off:.2f}/{s_on:.2f})")
        known = [r for r in ratios if not math.isnan(r)]
        med = statistics.median(known) if known else math.nan
        faster, slower = sum(r < 1 for r in known), sum(r > 1 for r in known)
        lines.append(f"{row}: median {med:.2f}, on faster {faster}, slower {slower}")
        lines.append("    " + " ".join(cells))
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.density_compare",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("dirs", nargs="+", type=Path, help="OFF_DIR ON_DIR pairs")
    args = ap.parse_args(argv)
    if len(args.dirs) % 2:
        print("density_compare: give the folders in pairs (OFF_DIR ON_DIR)", file=sys.stderr)
        return 2
    for d in args.dirs:
        if not (d / "summary.json").is_file():
            print(f"density_compare: {d} has no summary.json", file=sys.stderr)
            return 2
    pairs = list(zip(args.dirs[::2], args.dirs[1::2], strict=True))
    for off_dir, on_dir in pairs:
        try:
            print("\n".join(compare(off_dir, on_dir)))
        except (KeyError, ValueError, TypeError) as exc:
            msg = f"density_compare: {off_dir} / {on_dir}: not lwplan-bench summaries ({exc})"
            print(msg, file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
