"""Process memory over repeated runs with an intermediate-solution callback, with and without
:func:`benchmarks.recorder.detach_solution_callback`.

A callback that closes over the planner makes a reference cycle through OMPL's C++ (planner ->
problem definition -> callback -> planner) that Python's garbage collector cannot see, so each
run's setup stays in memory. This repeats one run on the real suite's 2048 x 2048 street task
(``benchmarks/results/real-x8/tasks.json``): a fresh ``make_setup``, RRT* drawing uniformly
through ``use_guidance`` (bias 0), ``--time`` seconds of ``solve``, then ``gc.collect()``, and
records the resident set after each run. Modes, each in its own interpreter:

* ``none``: no callback;
* ``closure``: a callback that reads the planner's iteration count through a closure;
* ``closure+detach``: the same, replaced by ``detach_solution_callback`` after the run.

Run: ``python -m benchmarks.studies.callback_memory [--runs 4] [--time 0.3]``; result in
``benchmarks/results/callback_memory.json`` (atomic write).
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import subprocess
import sys
from pathlib import Path

from benchmarks.probe_io import cpu_model, git_commit, write_result

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "benchmarks" / "results" / "callback_memory.json"
MODES = ("none", "closure", "closure+detach")


def rss_mb() -> float:
    """This process's resident set in MB (Linux ``/proc``)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def one_run(task, mode: str, seed: int, limit: float) -> None:
    """One run of ``mode`` (see the module docstring); returns when its objects are dropped."""
    from benchmarks.recorder import detach_solution_callback
    from lwplan_ompl import GuidanceMap, make_planner, make_setup, ob, use_guidance

    ss = make_setup(task.grid, task.start, task.goal, check=False)
    p = make_planner("RRTstar", ss.getSpaceInformation(), guided=True, range_cells=None)
    use_guidance(ss, GuidanceMap.uniform(task.grid), 0.0, seed=seed)
    ss.setPlanner(p)
    pdef = ss.getProblemDefinition()
    seen: list[int] = []
    if mode != "none":

        def on_solution(planner, states, cost) -> None:
            seen.append(int(p.numIterations()))

        pdef.setIntermediateSolutionCallback(ob.ReportIntermediateSolutionFn(on_solution))
    ss.solve(limit)
    if mode == "closure+detach":
        detach_solution_callback(pdef)


def child(mode: str, runs: int, limit: float) -> dict:
    """The measurement of one mode, in this interpreter."""
    from benchmarks.studies.presolution_cost import MAPS, TASKS, _task

    task = _task(TASKS, MAPS)
    gc.collect()
    out = {"start_mb": round(rss_mb(), 1), "after_run_mb": []}
    for k in range(runs):
        one_run(task, mode, k, limit)
        gc.collect()
        out["after_run_mb"].append(round(rss_mb(), 1))
    return out


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.callback_memory",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--runs", type=int, default=4, help="runs per mode (default 4)")
    ap.add_argument("--time", type=float, default=0.3, help="seconds per solve (default 0.3)")
    ap.add_argument("--out", type=Path, default=OUT, help=f"result file (default {OUT})")
    ap.add_argument("--child", choices=MODES, help=argparse.SUPPRESS)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.runs < 1 or not args.time > 0:
        print("callback_memory: --runs must be >= 1 and --time > 0", file=sys.stderr)
        return 2
    if args.child:
        print(json.dumps(child(args.child, args.runs, args.time)))
        return 0
    if not args.out.parent.is_dir():
        print(f"callback_memory: --out folder {args.out.parent} does not exist", file=sys.stderr)
        return 2
    result: dict = {
        "benchmark": "callback_memory",
        "command": "python -m benchmarks.studies.callback_memory " + " ".join(argv or sys.argv[1:]),
        "commit": git_commit(ROOT),
        "date": datetime.date.today().isoformat(),
        "machine": {"cpu": cpu_model()},
        "settings": {"runs": args.runs, "time_s": args.time, "task": "real-x8 (2048 x 2048)"},
        "modes": {},
    }
    for mode in MODES:
        cmd = [sys.executable, "-m", "benchmarks.studies.callback_memory", "--child", mode]
        cmd += ["--runs", str(args.runs), "--time", str(args.time)]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["?"])[-1]
            print(f"callback_memory: mode {mode} failed ({last})", file=sys.stderr)
            return 1
        res = json.loads(proc.stdout.strip().splitlines()[-1])
        after = res["after_run_mb"]
        res["growth_per_run_mb"] = round((after[-1] - after[0]) / max(1, len(after) - 1), 1)
        result["modes"][mode] = res
        print(f"{mode}: {res['start_mb']} MB at start, after each run {after}")
    write_result(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
