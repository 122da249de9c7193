"""Dataset generator speed: scenarios per second at 128 x 128 with 50 RRT runs each.

Runs the real generator (:func:`datagen.job.run_job`, the same code as ``lwplan-datagen``) into a
temporary directory and writes ``benchmarks/results/datagen_speed.json``:

* ``overall``: one job over all five families with ``--workers`` processes (default 2), the
  headline figure (scenarios / s, wall clock, this machine), and the CPU seconds its
  workers used;
* ``per_family`` (with ``--per-family K``): K scenarios of each family in this process alone,
  CPU seconds per scenario, RRT iterations per run and tasks dropped;
* projections: hours for a several-thousand-scenario set, the paper's 68,000 training
  scenarios and its 80,000 in all, at the measured overall rate.

Both are measured for each RRT motion validator in ``--validators`` (default
``segment,table``: the previous code path, ``lwplan_ompl``'s segment validator with a Python
iteration counter, and the generator's :mod:`datagen.fastcheck`; they make identical shards),
interleaved over ``--repeats`` rounds (the order alternates), and reported as medians with
the speed-up ``segment / table``. CPU seconds (``time.process_time`` here,
``RUSAGE_CHILDREN`` for worker processes) are what the code costs; wall seconds also hold
what other work on the machine took: the load average before and after each measurement is
recorded.

Usage::

    python benchmarks/datagen_speed.py [--count 64] [--workers 2] [--per-family 4]
        [--repeats 3] [--validators segment,table] [--maps-per-shard 8]
        [--size 128] [--runs 50] [--seed 0] [--out benchmarks/results/datagen_speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.probe_io import cpu_model, git_commit  # noqa: E402
from datagen.job import Params, run_job  # noqa: E402
from datagen.scenes import FAMILIES  # noqa: E402
from nets.fileio import atomic_write_text  # noqa: E402

#: scenarios/s of the landed generator on the idle machine (the shipped model's training
#: set, benchmarks/results/datagen_train128.json).
LANDED_IDLE_RATE = 1.61


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _job(params: Params, workers: int, validator: str) -> dict:
    """One run of the generator with ``validator`` (set in the environment, so that spawned
    workers use it too)."""
    os.environ["LWPLAN_DATAGEN_VALIDATOR"] = validator
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="datagen-speed-") as tmp:
        c0 = time.process_time() + _children_cpu()
        t0 = time.perf_counter()
        r = run_job(Path(tmp) / "ds", params, workers=workers, progress=False)
        wall = time.perf_counter() - t0
        cpu = time.process_time() + _children_cpu() - c0
    s = r.stats
    return {
        "validator": validator,
        "scenarios": params.count,
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "scenarios_per_s": round(params.count / wall, 3),
        "cpu_s_per_scenario": round(cpu / params.count, 3),
        "rrt_runs": s.rrt_runs,
        "iterations": s.iterations,
        "iterations_per_run": round(s.iterations / max(1, s.rrt_runs)),
        "cpu_us_per_iteration": round(cpu / max(1, s.iterations) * 1e6, 2),
        "tasks_dropped": s.tasks_dropped,
        "map_attempts": s.map_attempts,
        "load_avg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)],
    }


def _median(rows: list[dict], key: str) -> float:
    return round(statistics.median(r[key] for r in rows), 3)


def _summary(rows: list[dict], validators: list[str], keys: tuple[str, ...]) -> dict:
    """Medians per validator and the speed-up of the last validator over the first."""
    out: dict = {}
    for v in validators:
        mine = [r for r in rows if r["validator"] == v]
        out[v] = {f"median_{k}": _median(mine, k) for k in keys}
        out[v]["repeats"] = len(mine)
    if len(validators) >= 2:
        a, b = out[validators[0]], out[validators[-1]]
        out[f"speedup_{validators[0]}_over_{validators[-1]}"] = {
            k: round(a[f"median_{k}"] / b[f"median_{k}"], 2)
            for k in keys
            if k != "scenarios_per_s" and k != "iterations_per_run"
        }
    return out


def derive(result: dict) -> None:
    """Fill the summaries and projections of ``result`` from its raw ``runs`` (in place).

    Projections: ``projection_hours`` at the measured wall rate of the last validator;
    ``idle_projection``: what the machine would do alone, as ``cores / CPU seconds per
    scenario`` (the landed idle job matched this: 2 cores / 1.24 CPU-s = 1.61 scenarios/s)
    and as the landed idle rate times the measured CPU speed-up. CPU seconds measured under
    load are inflated (shared caches, frequency), so the first is conservative.
    """
    validators = result["settings"]["validators"]
    keys = ("cpu_s_per_scenario", "cpu_us_per_iteration", "iterations_per_run")
    fams = result.get("per_family") or {}
    for entry in fams.values():
        entry["summary"] = _summary(entry["runs"], validators, keys)
    if fams:
        result["per_family_mean_cpu_s_per_scenario"] = {
            v: round(
                sum(e["summary"][v]["median_cpu_s_per_scenario"] for e in fams.values())
                / len(fams),
                3,
            )
            for v in validators
        }
    okeys = ("wall_s", "scenarios_per_s", "cpu_s_per_scenario", "cpu_us_per_iteration")
    rows = result["overall"]["runs"]
    summ = result["overall"]["summary"] = _summary(rows, validators, okeys)
    last = validators[-1]
    if len(validators) >= 2:
        a, b = summ[validators[0]], summ[last]
        summ["speedup_scenarios_per_s"] = round(
            b["median_scenarios_per_s"] / a["median_scenarios_per_s"], 2
        )
    rate = summ[last]["median_scenarios_per_s"]
    result["projection_hours"] = {
        str(n): round(n / rate / 3600, 1) for n in (5000, 16000, 68000, 80000)
    }
    cores = result["machine"]["cores"]
    idle = {
        "method": "cores / median CPU-s per scenario of the overall job; and the landed idle "
        f"rate ({LANDED_IDLE_RATE} scenarios/s, benchmarks/results/datagen_train128.json) "
        "times the CPU speed-up",
        "cores_over_cpu": {
            v: round(cores / summ[v]["median_cpu_s_per_scenario"], 2) for v in validators
        },
    }
    if len(validators) >= 2:
        speed = summ[f"speedup_{validators[0]}_over_{last}"]["cpu_s_per_scenario"]
        idle["landed_times_cpu_speedup"] = round(LANDED_IDLE_RATE * speed, 2)
    result["idle_projection"] = idle


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--count", type=int, default=64, help="scenarios in the overall job (default 64)"
    )
    p.add_argument(
        "--workers", type=int, default=2, help="worker processes for the overall job (default 2)"
    )
    p.add_argument(
        "--maps-per-shard",
        type=int,
        default=8,
        help="maps per shard in the overall job (default 8 = 32 scenarios; fewer balances a "
        "short job better over the workers)",
    )
    p.add_argument(
        "--per-family",
        type=int,
        default=0,
        metavar="K",
        help="also time K scenarios of each family in this process (one core)",
    )
    p.add_argument(
        "--repeats", type=int, default=3, help="interleaved rounds per validator (default 3)"
    )
    p.add_argument(
        "--validators",
        default="segment,table",
        help="comma-separated motion validators to compare (default segment,table)",
    )
    p.add_argument("--size", type=int, default=128, help="map side in cells (default 128)")
    p.add_argument("--runs", type=int, default=50, help="RRT runs per task (default 50)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument(
        "--out",
        default=str(REPO / "benchmarks" / "results" / "datagen_speed.json"),
        help="result JSON",
    )
    p.add_argument(
        "--rederive",
        metavar="JSON",
        default=None,
        help="measure nothing: recompute the summaries and projections of an earlier result "
        "from its raw runs and write them back to that file",
    )
    args = p.parse_args(argv)
    if args.rederive:
        path = Path(args.rederive)
        result = json.loads(path.read_text(encoding="utf-8"))
        derive(result)
        path.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
        print(json.dumps(result["idle_projection"], indent=1))
        return 0
    validators = [v for v in args.validators.split(",") if v]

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
        "commit": git_commit(REPO),
        "machine": {
            "cpu": cpu_model(),
            "cores": os.cpu_count(),
            "load_avg_at_start": [round(v, 2) for v in os.getloadavg()],
        },
        "settings": {
            "size": list(size),
            "runs": args.runs,
            "validators": validators,
            "repeats": args.repeats,
            "defaults": "tasks_per_map 4, thickness 3, range 2, max_iterations 20000, min_success 0.5",
        },
    }
    fam_rows: dict[str, list[dict]] = {f: [] for f in FAMILIES}
    overall_rows: list[dict] = []
    for rep in range(args.repeats):
        order = validators if rep % 2 == 0 else validators[::-1]
        for v in order:
            for i, fam in enumerate(FAMILIES if args.per_family > 0 else ()):
                params = Params(
                    count=args.per_family,
                    size=size,
                    families=(fam,),
                    runs=args.runs,
                    seed=args.seed + i,
                    tasks_per_map=1,
                )
                row = _job(params, 1, v)
                fam_rows[fam].append(row)
                print(
                    f"round {rep} {v:8s} {fam:9s} {row['cpu_s_per_scenario']:6.2f} cpu-s/scenario, "
                    f"{row['iterations_per_run']:6d} iterations/run, "
                    f"{row['cpu_us_per_iteration']:.2f} cpu-us/iteration",
                    flush=True,
                )
            params = Params(
                count=args.count,
                size=size,
                runs=args.runs,
                seed=args.seed,
                maps_per_shard=args.maps_per_shard,
            )
            row = _job(params, args.workers, v)
            row["workers"] = args.workers
            overall_rows.append(row)
            print(
                f"round {rep} {v:8s} overall: {row['scenarios']} scenarios in {row['wall_s']} s "
                f"with --workers {args.workers}: {row['scenarios_per_s']:.2f} scenarios/s, "
                f"{row['cpu_s_per_scenario']:.2f} cpu-s/scenario (load {row['load_avg_1min']})",
                flush=True,
            )
    result["per_family"] = {f: {"runs": rows} for f, rows in fam_rows.items() if rows}
    result["overall"] = {"runs": overall_rows}
    derive(result)
    summ = result["overall"]["summary"]
    print(json.dumps(summ, indent=1))
    for n, hours in result["projection_hours"].items():
        print(f"projected {n:>6s} scenarios ({validators[-1]}): {hours} h")
    out = Path(args.out)
    atomic_write_text(out, json.dumps(result, indent=2) + "\n", make_parents=True)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
