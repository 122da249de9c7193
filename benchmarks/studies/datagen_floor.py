"""How fast the generator's RRT could get with any Python motion check: the floor per iteration.

``lwplan-datagen``'s time is almost all OMPL's ``RRT::solve``, which calls the Python motion
validator once per iteration (``datagen/README.md``, "Speed"). This benchmark runs the same RRT
runs (same maps, tasks, seeds: the same trees, checked) with five checks and reports CPU
microseconds per RRT iteration for each:

* ``segment``: the previous code path (``lwplan_ompl``'s segment validator and a Python
  iteration counter), the baseline of the 2.5x speed-up target;
* ``table``: the generator's :class:`datagen.fastcheck.TableMotionValidator` (the shipped path);
* ``replay_read``: a callback that reads the end point's two coordinates (``s2[0]``, ``s2[1]``,
  the least any check must read) and returns the answer recorded from ``table``: a check whose
  own work costs nothing;
* ``replay``: returns the recorded answer without reading anything: the cost of the call into
  Python alone, and OMPL's C++;
* ``replay_read_no_limit``: as ``replay_read``, but the runs end without a Python termination
  callback: OMPL's C++ ``exactSolnPlannerTerminationCondition``, and ``terminate()`` from the
  check after the iteration limit (RRT checks one motion per iteration, so the runs end where
  the iteration limit ends them): a free check with nothing else in Python.

The first four stop at the iteration limit the generator uses
(:class:`datagen.fastcheck.IterationLimit`, a C-level callable that OMPL still calls through
boost.python once per iteration).

``segment / replay_read`` is then the largest speed-up any Python motion check can give over
the baseline on this wheel (one Python call per iteration stays, since OMPL 1.7.0's wheel
ships no headers for a C++ validator), and ``segment / table`` what the shipped one gives.
Families are measured separately (their iteration mixes differ) and together (all CPU seconds
over all iterations). Each round runs the five checks on every task in a rotated order; figures
are medians over rounds.

Usage::

    python -m benchmarks.studies.datagen_floor [--maps 3] [--runs 10] [--repeats 5] [--seed 0]
        [--families maze,corridor,rooms,junction,objects] [--out benchmarks/results/datagen_floor.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import lwplan_ompl  # noqa: E402
from benchmarks.probe_io import cpu_model, git_commit, write_result  # noqa: E402
from datagen.fastcheck import IterationLimit, TableMotionValidator, reach_for  # noqa: E402
from datagen.groundtruth import _solve_counting, make_rrt_setup  # noqa: E402
from datagen.scenes import DEFAULT_FAMILIES, FAMILIES, generate_map  # noqa: E402
from datagen.tasks import TaskSampler, default_min_distance  # noqa: E402
from lwplan_ompl import ob  # noqa: E402
from lwplan_ompl.validity import SegmentMotionValidator  # noqa: E402

PROG = "python -m benchmarks.studies.datagen_floor"
#: The checks, in the order of the first round (see the module docstring).
MODES = ("segment", "table", "replay_read", "replay", "replay_read_no_limit")
SIZE = 128
RANGE_CELLS = 2.0
MAX_ITERATIONS = 20000


@dataclass(frozen=True)
class Task:
    """One planning task of the benchmark: a generated map, start and goal (cells), OMPL seed."""

    family: str
    grid: lwplan_ompl.OccupancyGrid
    start: tuple[float, float]
    goal: tuple[float, float]
    seed: int


@dataclass
class RunResult:
    """What ``runs`` RRT runs of one task did with one check."""

    cpu_s: float
    iterations: int
    solved: int
    answers: list[bool] | None = None


def make_tasks(families: Sequence[str], n_maps: int, seed: int) -> list[Task]:
    """``n_maps`` generated maps per family, one task on each (the generator's own drawing)."""
    tasks = []
    for fi, fam in enumerate(families):
        for i in range(n_maps):
            rng = np.random.default_rng((seed, fi, i))
            sg = None
            while sg is None:
                free = generate_map(fam, (SIZE, SIZE), rng)
                sg = TaskSampler(free, default_min_distance(SIZE, SIZE)).sample(rng)
            ompl_seed = int(rng.integers(1, 2**31 - 1))
            tasks.append(Task(fam, lwplan_ompl.OccupancyGrid(free), sg.start, sg.goal, ompl_seed))
    return tasks


def _replay(answers: list[bool], read: bool) -> Callable[..., bool]:
    nxt = iter(answers).__next__
    if not read:
        return lambda s1, s2, last_valid=None: nxt()

    def check(s1, s2, last_valid=None) -> bool:
        s2[0]
        s2[1]
        return nxt()

    return check


class _StopAfter:
    """``replay_read_no_limit``'s check (:attr:`check`): reads ``s2``, replays the answers, and
    ends the run through ``ptc.terminate()`` after ``limit`` checks (:meth:`start` before each
    run). The check is a plain function: boost.python does not call an instance with
    ``__call__`` stored as ``checkMotion``."""

    def __init__(self, answers: list[bool], limit: int) -> None:
        self.limit = limit
        self._state: list = [None, limit]  # ptc, checks left
        nxt = iter(answers).__next__
        state = self._state

        def check(s1, s2, last_valid=None) -> bool:
            s2[0]
            s2[1]
            state[1] -= 1
            if state[1] == 0:
                state[0].terminate()
            return nxt()

        self.check = check

    def start(self, ptc) -> None:
        self._state[0] = ptc
        self._state[1] = self.limit

    @property
    def left(self) -> int:
        """Checks left before the limit in the current run."""
        return self._state[1]


def run_task(task: Task, mode: str, runs: int, answers: list[bool] | None = None) -> RunResult:
    """``runs`` RRT runs of ``task`` with the check ``mode`` (one of :data:`MODES`, or
    ``"record"``: the table check, keeping its answers for the replays)."""
    lwplan_ompl.seed_everything(task.seed)
    ss = make_rrt_setup(task.grid, task.start, task.goal, RANGE_CELLS, "segment")
    recorded: list[bool] | None = None
    # every check is installed the same way, after the set-up (the planner is then set up
    # again at solve(), which draws from OMPL's seeded generator): the same tree in all modes
    si = ss.getSpaceInformation()
    if mode == "segment":
        si.setMotionValidator(SegmentMotionValidator(si, task.grid))
    else:
        mv = TableMotionValidator(si, task.grid, reach_for(RANGE_CELLS))
        if mode == "record":
            table_check = mv.checkMotion
            recorded = []
            keep = recorded.append

            def check(s1, s2, last_valid=None) -> bool:
                ok = table_check(s1, s2, last_valid)
                keep(ok)
                return ok

            mv.checkMotion = check
        elif mode in ("replay_read", "replay"):
            mv.checkMotion = _replay(answers or [], read=mode == "replay_read")
        elif mode == "replay_read_no_limit":
            stopper = _StopAfter(answers or [], MAX_ITERATIONS)
            mv.checkMotion = stopper.check
        elif mode != "table":
            raise ValueError(f"unknown mode {mode!r}; choose from {MODES} or 'record'")
        si.setMotionValidator(mv)
    iterations = solved = 0
    t0 = time.process_time()
    for _ in range(runs):
        ss.clear()
        if mode == "segment":
            iterations += _solve_counting(ss, MAX_ITERATIONS)
        elif mode == "replay_read_no_limit":
            ptc = ob.exactSolnPlannerTerminationCondition(ss.getProblemDefinition())
            stopper.start(ptc)
            ss.solve(ptc)
            iterations += MAX_ITERATIONS - stopper.left
        else:
            stop = IterationLimit(MAX_ITERATIONS)
            ss.solve(stop.condition)
            iterations += stop.calls
        solved += int(ss.haveExactSolutionPath())
    return RunResult(time.process_time() - t0, iterations, solved, recorded)


def measure(tasks: list[Task], runs: int, repeats: int) -> dict:
    """Time every check on every task over ``repeats`` rotated rounds (see the module docstring).

    Returns:
        ``{"per_family": {family: {mode: [us/iteration per round]}}, "all": {mode: [...]},
        "iterations": {family: RRT iterations per round}}``.

    Raises:
        RuntimeError: when a check's runs differ from the recorded ones (another tree).
    """
    recorded = [run_task(t, "record", runs) for t in tasks]
    fams = sorted({t.family for t in tasks}, key=[t.family for t in tasks].index)
    per_family = {f: {m: [] for m in MODES} for f in fams}
    # every check grows the recorded trees (checked below), so the iterations are the recorded ones
    iters = {
        f: sum(r.iterations for t, r in zip(tasks, recorded, strict=True) if t.family == f)
        for f in fams
    }
    overall: dict[str, list[float]] = {m: [] for m in MODES}
    for rnd in range(repeats):
        order = MODES[rnd % len(MODES) :] + MODES[: rnd % len(MODES)]
        cpu = {(f, m): 0.0 for f in fams for m in MODES}
        for task, ref in zip(tasks, recorded, strict=True):
            for mode in order:
                r = run_task(task, mode, runs, ref.answers)
                if (r.iterations, r.solved) != (ref.iterations, ref.solved):
                    raise RuntimeError(
                        f"{mode} on a {task.family} task: {r.iterations} iterations, {r.solved} "
                        f"solved, recorded {ref.iterations}, {ref.solved}"
                    )
                cpu[task.family, mode] += r.cpu_s
        for m in MODES:
            for f in fams:
                per_family[f][m].append(cpu[f, m] / iters[f] * 1e6)
            overall[m].append(sum(cpu[f, m] for f in fams) / sum(iters.values()) * 1e6)
    return {"per_family": per_family, "all": overall, "iterations": iters}


def summarise(times: dict[str, list[float]]) -> dict:
    """Medians per check (us / iteration) and the speed-ups of each over ``segment``."""
    med = {m: round(statistics.median(v), 3) for m, v in times.items()}
    return {
        "median_cpu_us_per_iteration": med,
        "speedup_over_segment": {m: round(med["segment"] / med[m], 2) for m in MODES},
        "rounds_cpu_us_per_iteration": {m: [round(x, 3) for x in v] for m, v in times.items()},
    }


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(
        prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--maps", type=int, default=3, help="generated maps per family, one task each (default 3)"
    )
    ap.add_argument("--runs", type=int, default=10, help="RRT runs per task and check (default 10)")
    ap.add_argument(
        "--repeats", type=int, default=5, help="rounds; figures are their medians (default 5)"
    )
    ap.add_argument(
        "--seed", type=int, default=0, help="seed of the maps, tasks and OMPL (default 0)"
    )
    ap.add_argument(
        "--families",
        default=",".join(DEFAULT_FAMILIES),
        help=f"comma-separated scene families (default {','.join(DEFAULT_FAMILIES)}; also shelves)",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=REPO / "benchmarks" / "results" / "datagen_floor.json",
        help="result file (default benchmarks/results/datagen_floor.json)",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; exit 2 on bad input (before any work)."""
    args = build_parser().parse_args(argv)
    fams = [f.strip() for f in args.families.split(",") if f.strip()]
    bad = [f for f in fams if f not in FAMILIES]
    problem = None
    if bad or not fams:
        problem = (
            f"--families: unknown family {bad[0]!r} (known: {', '.join(FAMILIES)})"
            if bad
            else "--families: none given"
        )
    for name in ("maps", "runs", "repeats"):
        if getattr(args, name) < 1:
            problem = problem or f"--{name} must be >= 1, got {getattr(args, name)}"
    if args.seed < 0:
        problem = problem or f"--seed must be >= 0, got {args.seed}"
    if args.out.is_dir():
        problem = problem or f"--out: {args.out} is a directory"
    if problem:
        print(f"{PROG}: {problem}", file=sys.stderr)
        return 2
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    tasks = make_tasks(fams, args.maps, args.seed)
    m = measure(tasks, args.runs, args.repeats)
    result = {
        "benchmark": "datagen_floor",
        "command": " ".join([PROG, *(argv if argv is not None else sys.argv[1:])]),
        "commit": git_commit(REPO),
        "machine": {"cpu": cpu_model(), "cores": os.cpu_count()},
        "settings": {
            "size": SIZE,
            "range_cells": RANGE_CELLS,
            "max_iterations": MAX_ITERATIONS,
            "maps_per_family": args.maps,
            "runs_per_task": args.runs,
            "repeats": args.repeats,
            "seed": args.seed,
        },
        "modes": {
            "segment": "previous path: lwplan_ompl segment validator, Python iteration counter",
            "table": "shipped: datagen.fastcheck.TableMotionValidator, C-level iteration limit",
            "replay_read": "reads s2[0], s2[1], returns the recorded answer (a free check)",
            "replay": "returns the recorded answer (the Python call alone)",
            "replay_read_no_limit": "replay_read, runs ended from C++ (no termination callback)",
        },
        "iterations_per_round": m["iterations"],
        "all_families": summarise(m["all"]),
        "per_family": {f: summarise(v) for f, v in m["per_family"].items()},
        "load_avg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)],
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    write_result(args.out, result)
    a = result["all_families"]
    print(
        "CPU us / iteration, all families: "
        + ", ".join(f"{k} {v}" for k, v in a["median_cpu_us_per_iteration"].items())
        + "; speed-up over segment: "
        + ", ".join(f"{k} {v}x" for k, v in a["speedup_over_segment"].items())
        + f" -> {args.out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
