"""A 10,000 x 10,000 ROS map (500 m at 5 cm): wall time and peak memory of ``lwplan plan``.

Target: unguided (``--no-guidance``) within 2x the time limit plus 3 s and 2.5 GB peak; guided
(the shipped model) within 2x the time limit plus 5 s and 3 GB. The map is within the default
cell limit (docs/limits.md).

The map is :func:`benchmarks.large_map.make_floor` at 10,000 cells (10 m rooms, 30 cm walls,
1.5 m doors, furniture), written as a ROS ``map_server`` PGM + YAML in a temporary folder.
Each run is one ``lwplan plan MAP --time T --json`` process, as a user runs it: ``wall_s`` is
its wall-clock time from start to exit (load, set-up, guidance, planning, report), ``peak_mb``
its peak resident set (``ru_maxrss`` from ``wait4``), ``planning_s`` the ``solve`` time it
reports. Start and goal are 250 m apart (x and y), so the plan rarely finishes early.

Run: ``nice -n 10 python -m benchmarks.huge_map [--time 2] [--size 10000]``; result in
``benchmarks/results/huge_map.json`` (atomic write).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.large_map import make_floor
from nets.fileio import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "benchmarks" / "results" / "huge_map.json"
RES = 0.05
#: (extra seconds over 2x the time limit, peak MB) allowed per mode.
TARGETS = {"unguided": (3.0, 2500.0), "guided": (5.0, 3000.0)}


def _free_near(free: np.ndarray, row: int, col: int) -> tuple[int, int]:
    """The free cell nearest (row, col) in a small window (furniture may cover the cell)."""
    window = free[row - 50 : row + 50, col - 50 : col + 50]
    cells = np.argwhere(window)
    r, c = cells[np.argmin(np.abs(cells - 50).sum(axis=1))]
    return int(row - 50 + r), int(col - 50 + c)


def write_map(folder: Path, size: int) -> tuple[Path, tuple[float, float], tuple[float, float]]:
    """Write the floor as PGM + YAML; returns the YAML and a start and goal in metres."""
    import cv2

    img = make_floor(size)
    cv2.imwrite(str(folder / "floor.pgm"), img)
    (folder / "floor.yaml").write_text(
        f"image: floor.pgm\nresolution: {RES}\norigin: [0.0, 0.0, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    free = img[::-1] > 200  # rows from the bottom, as the map is loaded
    points = []
    for cells in (size // 4, size * 3 // 4):
        r, c = _free_near(free, cells + 100, cells + 100)
        points.append(((c + 0.5) * RES, (r + 0.5) * RES))
    return folder / "floor.yaml", points[0], points[1]


def run_plan(yaml_path: Path, start, goal, time_limit: float, guided: bool) -> dict:
    """One ``lwplan plan`` process: its wall time, peak resident set and report."""
    cmd = [sys.executable, "-m", "lwplan_ompl.cli", "plan", str(yaml_path)]
    cmd += ["--start", f"{start[0]:.3f}", f"{start[1]:.3f}"]
    cmd += ["--goal", f"{goal[0]:.3f}", f"{goal[1]:.3f}"]
    cmd += ["--time", str(time_limit), "--range", "20", "--json"]
    if not guided:
        cmd.append("--no-guidance")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with tempfile.TemporaryFile() as fo, tempfile.TemporaryFile() as fe:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=fo, stderr=fe, env=env)
        _, status, usage = os.wait4(proc.pid, 0)  # this process's own peak, not a maximum
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        fo.seek(0)
        fe.seek(0)
        out, err = fo.read(), fe.read()
    peak_kb = usage.ru_maxrss
    report = json.loads(out) if out.strip() else {}
    return {
        "exit_code": proc.returncode,
        "wall_s": round(wall, 2),
        "peak_mb": round(peak_kb / 1024, 1),
        "planning_s": report.get("planning_time_s"),
        "solved": report.get("solved"),
        "samples": report.get("samples"),
        "stderr": err.decode(errors="replace").strip()[-300:],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.huge_map", description=__doc__)
    p.add_argument("--size", type=int, default=10_000, help="map side in cells (default 10000)")
    p.add_argument("--time", type=float, default=2.0, help="planning time limit, s (default 2)")
    p.add_argument("--modes", nargs="+", default=["unguided", "guided"], choices=list(TARGETS))
    p.add_argument("--out", default=str(RESULT), help="result JSON")
    args = p.parse_args(argv)
    rows = {}
    with tempfile.TemporaryDirectory(prefix="lwplan-huge-") as tmp:
        yaml_path, start, goal = write_map(Path(tmp), args.size)
        for mode in args.modes:
            row = run_plan(yaml_path, start, goal, args.time, mode == "guided")
            extra, mb = TARGETS[mode]
            row["target_s"] = 2 * args.time + extra
            row["target_mb"] = mb
            row["met"] = row["wall_s"] <= row["target_s"] and row["peak_mb"] <= mb
            rows[mode] = row
            print(
                f"{mode}: {row['wall_s']} s (target {row['target_s']}), "
                f"{row['peak_mb']} MB (target {mb}), exit {row['exit_code']}"
            )
    doc = {
        "map": f"{args.size} x {args.size} cells at {RES} m (benchmarks.large_map.make_floor)",
        "start": start,
        "goal": goal,
        "time_limit_s": args.time,
        "host": f"{platform.node()} ({os.cpu_count()} CPUs)",
        "python": platform.python_version(),
        "load_avg_1min_after": round(os.getloadavg()[0], 2),  # other jobs on the machine
        "runs": rows,
    }
    atomic_write_text(args.out, json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
