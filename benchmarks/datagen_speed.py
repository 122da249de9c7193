"""Dataset generator speed: scenarios per second at 128 x 128 with 50 RRT runs each.

Runs the real generator (:func:`datagen.job.run_job`, the same code as ``lwplan-datagen``) into a
temporary directory and writes ``benchmarks/results/datagen_speed.json``:

* ``overall``: one job over all five families with ``--workers`` processes (default 2), the
  figure the issue asks for (scenarios / s, wall clock, this machine);
* ``per_family`` (with ``--per-family K``): K scenarios of each family in this process alone,
  seconds of one core per scenario, RRT iterations per run and tasks dropped;
* projections: hours for a several-thousand-scenario set, the paper's 68,000 training
  scenarios and its 80,000 in all, at the measured overall rate.

Usage::

    python benchmarks/datagen_speed.py [--count 64] [--workers 2] [--per-family 4]
        [--size 128] [--runs 50] [--seed 0] [--out benchmarks/results/datagen_speed.json]

Other work on the machine slows it down: the load average at the start is recorded.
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

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from datagen.job import Params, run_job  # noqa: E402
from datagen.scenes import FAMILIES  # noqa: E402


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _job(params: Params, workers: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="datagen-speed-") as tmp:
        t0 = time.perf_counter()
        r = run_job(Path(tmp) / "ds", params, workers=workers, progress=False)
        wall = time.perf_counter() - t0
    s = r.stats
    return {
        "scenarios": params.count,
        "wall_s": round(wall, 2),
        "scenarios_per_s": round(params.count / wall, 3),
        "core_s_per_scenario": round(s.seconds / params.count, 3),
        "rrt_runs": s.rrt_runs,
        "iterations_per_run": round(s.iterations / max(1, s.rrt_runs)),
        "us_per_iteration": round(s.seconds / max(1, s.iterations) * 1e6, 2),
        "tasks_dropped": s.tasks_dropped,
        "map_attempts": s.map_attempts,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--count", type=int, default=64, help="scenarios in the overall job (default 64 = 2 shards)"
    )
    p.add_argument(
        "--workers", type=int, default=2, help="worker processes for the overall job (default 2)"
    )
    p.add_argument(
        "--per-family",
        type=int,
        default=0,
        metavar="K",
        help="also time K scenarios of each family on one core",
    )
    p.add_argument("--size", type=int, default=128, help="map side in cells (default 128)")
    p.add_argument("--runs", type=int, default=50, help="RRT runs per task (default 50)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument(
        "--out",
        default=str(REPO / "benchmarks" / "results" / "datagen_speed.json"),
        help="result JSON",
    )
    args = p.parse_args(argv)

    size = (args.size, args.size)
    result: dict = {
        "benchmark": "datagen_speed",
        "command": " ".join(
            [
                Path(sys.executable).name,
                "benchmarks/datagen_speed.py",
                *(argv if argv is not None else sys.argv[1:]),
            ]
        ),
        "commit": _git_commit(),
        "machine": {
            "cpu": _cpu_model(),
            "cores": os.cpu_count(),
            "load_avg_at_start": [round(v, 2) for v in os.getloadavg()],
        },
        "settings": {
            "size": list(size),
            "runs": args.runs,
            "defaults": "tasks_per_map 4, maps_per_shard 8, thickness 3, range 2, max_iterations 20000, min_success 0.5",
        },
    }
    if args.per_family > 0:
        per = {}
        for i, fam in enumerate(FAMILIES):
            params = Params(
                count=args.per_family,
                size=size,
                families=(fam,),
                runs=args.runs,
                seed=args.seed + i,
                tasks_per_map=1,
            )
            per[fam] = _job(params, workers=1)
            print(
                f"{fam:9s} {per[fam]['core_s_per_scenario']:6.2f} core-s/scenario, "
                f"{per[fam]['iterations_per_run']:6d} iterations/run, "
                f"{per[fam]['us_per_iteration']:.1f} us/iteration, {per[fam]['tasks_dropped']} tasks dropped",
                flush=True,
            )
        result["per_family"] = per
        result["per_family_mean_core_s_per_scenario"] = round(
            sum(v["core_s_per_scenario"] for v in per.values()) / len(per), 3
        )
    params = Params(count=args.count, size=size, runs=args.runs, seed=args.seed)
    overall = _job(params, workers=args.workers)
    overall["workers"] = args.workers
    result["overall"] = overall
    rate = overall["scenarios_per_s"]
    result["projection_hours"] = {str(n): round(n / rate / 3600, 1) for n in (5000, 68000, 80000)}
    print(
        f"overall: {overall['scenarios']} scenarios in {overall['wall_s']} s with --workers {args.workers}: "
        f"{rate:.2f} scenarios/s; {overall['iterations_per_run']} iterations/run, "
        f"{overall['us_per_iteration']} us/iteration, {overall['tasks_dropped']} tasks dropped"
    )
    for n, hours in result["projection_hours"].items():
        print(f"projected {n:>6s} scenarios: {hours} h")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
