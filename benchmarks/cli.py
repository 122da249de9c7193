"""``lwplan-bench``: guided vs unguided OMPL planners on a suite of tasks.

``lwplan-bench`` with no arguments runs the shipped ``quick`` suite into ``bench_out/quick``:
one OMPL ``.log`` per task (``logs/``), ``benchmark.db`` for Planner Arena, pictures
(``plots/``), ``summary.md`` and ``summary.json``. Exit codes: 0 done, 1 a task failed while
running, 2 bad input (one line on stderr, nothing written), 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path

from benchmarks.harness import (
    BenchConfig,
    WorkerError,
    job_name,
    range_cells_of,
    resolve_model,
    run_all,
)
from benchmarks.tasks import SUITES, Task, folder_tasks, paper_tasks, quick_tasks, real_tasks
from datagen.executor import SchedulerError, connect_dask
from lwplan_ompl import PLANNERS, LwplanError, canonical_planner_name
from lwplan_ompl.backends import BACKENDS
from nets.cliargs import (
    OUT_OF_MEMORY,
    OneLineParser,
    UsageError,
    integer,
    is_out_of_memory,
    number,
)
from nets.fileio import atomic_write_text, os_error_message
from nets.processes import sigterm_as_interrupt

PROG = "lwplan-bench"
#: (runs, time limit s) defaults per suite.
SUITE_DEFAULTS = {"quick": (3, 0.5), "paper": (50, 4.0), "maps": (10, 2.0), "real": (3, 1.0)}
#: Experiments at a time: one per two cores, up to 2 (an experiment's guided runs make their
#: maps in a worker process beside the planner, so each experiment keeps two cores busy).
DEFAULT_WORKERS = max(1, min(2, (os.cpu_count() or 1) // 2))
#: Parts of the real suite (``--part``).
REAL_PARTS = ("default", "hard", "all")
CONFIG_NAME = "config.json"
#: What this program writes into an output folder (and may delete with --force).
OUTPUTS = ("logs", "recordings", "plots", "benchmark.db", "summary.md", "summary.json", CONFIG_NAME)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (every option is explained in ``--help``)."""
    p = OneLineParser(
        prog=PROG,
        description="Benchmark guided against unguided OMPL planners (RRT, RRT*, Informed RRT*, PRM, "
        "BIT*, ABIT*, AIT*, EIT*) "
        "with ompl.tools.Benchmark. Guided-* planners use the default network "
        "(lwplan_ompl.GuidanceMap.from_model) when one is installed; Oracle-* planners use the "
        "task's perfect guidance (the dataset's ground-truth mask, or a 3-cell band around the "
        "near-optimal path). Writes OMPL .log files, benchmark.db (Planner Arena), plots/ and "
        "summary.md/.json into --out.",
        epilog="Without arguments: the quick suite (5 tasks on 64x64 maps shipped with the project, "
        "8 planners unguided, guided, raw-guided and with the oracle, 3 runs of 0.5 s, at OMPL's "
        "default range and at the paper's 2-cell step), about 3 minutes on 2 cores. Re-running "
        "the same command into the same folder resumes it (experiments whose log exists are "
        "kept).",
    )
    p.add_argument(
        "--suite",
        default="quick",
        help=f"task suite: {' or '.join(SUITES)} (default quick; ignored with --maps). "
        "quick: maps shipped in benchmarks/suites/quick; paper: the test split of a "
        "datagen dataset (--dataset), all five families; real: real maps shipped in "
        "benchmarks/suites/real (MP dataset and Moving AI maps, see --part)",
    )
    p.add_argument(
        "--part",
        default="default",
        choices=REAL_PARTS,
        help="with --suite real: default (real maps of 200-512 cells and the large "
        "high-resolution map), hard (narrow-passage mazes of 512 cells and more, the large map, "
        "SE(2) / Dubins / Reeds-Shepp tasks) or all (default: default)",
    )
    p.add_argument(
        "--maps",
        metavar="DIR",
        help="benchmark every map under DIR, subfolders included, instead of a suite "
        "(PNG/JPG/PGM/BMP/TIF images, MP dataset images, ROS .yaml, Moving AI .map, .npy; "
        "hidden files and images a .yaml names are skipped)",
    )
    p.add_argument(
        "--tasks",
        metavar="K|FILE",
        help="with --maps: K random solvable tasks per map (seeded by --seed; default 3) "
        "or a JSON tasks file (map paths relative to DIR); with --suite paper: K tasks "
        "per family (default 2)",
    )
    p.add_argument(
        "--dataset",
        metavar="DIR",
        default=os.environ.get("LWPLAN_DATASET", "data/dataset"),
        help="dataset folder of the paper suite, made by lwplan-datagen (default "
        "$LWPLAN_DATASET or data/dataset)",
    )
    p.add_argument(
        "--planners",
        nargs="+",
        default=list(PLANNERS),
        metavar="NAME",
        help=f"planners to run (default all: {' '.join(PLANNERS)}); each also runs "
        "guided (Guided-NAME, with a model), with the route band (Route-NAME) and with the "
        "oracle (Oracle-NAME)",
    )
    p.add_argument(
        "--runs",
        type=integer,
        default=None,
        help="runs per planner and task, >= 1 (default: quick 3, paper 50, real 3, --maps 10)",
    )
    p.add_argument(
        "--time",
        type=number,
        default=None,
        help="time limit per run in seconds, > 0 (default: quick 0.5, paper 4, real 1, --maps 2); "
        "the real suite scales it per task with the map's size (its tasks.json's time_factor). "
        "RRT and PRM stop at their first solution; the RRT* and BIT* families use all of it",
    )
    p.add_argument("--seed", type=integer, default=0, help="master random seed, >= 0 (default 0)")
    p.add_argument(
        "--bias",
        type=number,
        nargs="+",
        default=[0.9],
        metavar="B",
        help="bias factor(s) of the guided planners: probability of drawing a sample from "
        "the guidance map, in [0, 1] (default 0.9); several values sweep it "
        "(planners are then named e.g. Guided-RRT-b0.5)",
    )
    p.add_argument("--no-oracle", action="store_true", help="leave out the Oracle-* planners")
    m = p.add_mutually_exclusive_group()
    m.add_argument(
        "--no-model",
        action="store_true",
        help="never use the network even if one is installed (no Guided-* planners)",
    )
    m.add_argument(
        "--model",
        metavar="CKPT",
        default=None,
        help="guide the Guided-* planners with this checkpoint (made by lwplan-train) "
        "instead of the shipped default model",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="auto",
        help="what runs the network of the Guided-* planners: onnx (ONNX Runtime), torch, or "
        "auto (default: ONNX Runtime when it and an .onnx model are there, else PyTorch)",
    )
    p.add_argument(
        "--infer-first",
        action="store_true",
        help="Guided-* runs wait for the network's map before planning and its inference time "
        "is added to their times, so that every run is reproducible sample for sample; "
        "default: overlapped inference, planning starts at once with uniform sampling and "
        "switches to the map when it is ready",
    )
    p.add_argument(
        "--no-repair",
        action="store_true",
        help="Guided-* rows use the network's raw map (no connectivity repair) and there are "
        "no GuidedRaw-* rows; default: Guided-* use the repaired map, GuidedRaw-* the raw one",
    )
    p.add_argument(
        "--no-raw",
        action="store_true",
        help="leave out the GuidedRaw-* rows (raw network map, no repair)",
    )
    p.add_argument(
        "--route",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="add the Route-* rows (the default): planners guided by the learning-free route "
        "band (GuidanceMap.route: the band along the shortest route pulled taut, no network), "
        "made once per task with its set-up time added to their times; --no-route leaves "
        "them out",
    )
    p.add_argument(
        "--density-radius",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="guided rows whose planner has a rewiring radius (RRT*, Informed RRT*, BIT*, "
        "ABIT*) size it for the density of the guided samples (use_guidance(..., "
        "density_radius=True), the default); --no-density-radius: OMPL's radius (shrunk with "
        "the informed set for the informed planners), which converged more slowly on most "
        "tasks of both suites (benchmarks/results/density_radius/)",
    )
    p.add_argument(
        "--tta",
        action="store_true",
        help="the Guided-* maps average the network's maps of each task's eight symmetric "
        "views (test-time augmentation, GuidanceMap.from_model(..., tta=True)); default: one "
        "pass",
    )
    p.add_argument(
        "--taut-band",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the repaired maps' route band follows the route pulled taut "
        "(RepairConfig(taut=True), the default); --no-taut-band: along the 8-connected grid "
        "route, for comparison (the taut band converged faster: docs/history/experiments.md)",
    )
    p.add_argument(
        "--inference-threads",
        type=integer,
        default=1,
        help="CPU threads of the network's forward pass, >= 1 (default 1: steadiest "
        "timings when cores are shared)",
    )
    p.add_argument(
        "--workers",
        type=integer,
        default=DEFAULT_WORKERS,
        help="experiments (task x range setting) run in parallel processes, >= 1 (default: "
        f"{DEFAULT_WORKERS}, one per two cores up to 2: each experiment's guided runs make "
        "their maps in a second process beside the planner; timings are fairest with two free "
        "cores per experiment)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the experiments on a Dask distributed cluster at this scheduler address "
        "(tcp://host:8786) instead of --workers local processes: each runs in a fresh process "
        "on a Dask worker with the same seeds, so the results are those of local workers "
        "(timings aside); the log files come back to --out. Start the workers with "
        "--nthreads 1 and the same lwplan-ompl installed (a --model file must be at the same "
        "path on them; maps and tasks travel with the jobs)",
    )
    p.add_argument(
        "--out", metavar="DIR", default=None, help="output folder (default bench_out/<suite>)"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="start over in --out: delete the results there (of a different configuration, "
        "or of this one, to run it again) instead of refusing or resuming",
    )
    p.add_argument(
        "--pictures",
        type=integer,
        default=2,
        help="number of tasks (the first ones) drawn as guided-vs-unguided sampling "
        "pictures (default 2)",
    )
    p.add_argument(
        "--range",
        nargs="+",
        default=["default", "paper"],
        dest="ranges",
        metavar="R",
        help="range settings of the tree planners (RRT, RRT*, Informed RRT*), each run as its "
        "own experiment: 'default' (left to OMPL's self-configuration, a fifth of the map's "
        "extent: what OMPL users run), 'paper' (the paper's 2-cell step) or a number of cells "
        "> 0 (default: default paper). The first is the headline setting; settings other than "
        "'default' run only the planners that have a step size",
    )
    p.add_argument(
        "--tolerance",
        type=number,
        default=1.05,
        help="'near optimal' means a path at most this factor longer than the task's "
        "near-optimal length, >= 1 (default 1.05)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _check_args(args: argparse.Namespace) -> tuple[str, int, float]:
    """Validate numbers and names; returns (suite key, runs, time)."""
    key = "maps" if args.maps else args.suite
    if not args.maps and args.suite not in SUITES:
        raise LwplanError(
            f"unknown suite {args.suite!r}; choose {' or '.join(SUITES)}, or use --maps DIR"
        )
    runs, t = SUITE_DEFAULTS[key]
    runs = runs if args.runs is None else args.runs
    t = t if args.time is None else args.time
    if runs < 1:
        raise LwplanError(f"--runs must be >= 1, got {runs}")
    if not (math.isfinite(t) and t > 0):
        raise LwplanError(f"--time must be a positive number of seconds, got {t:g}")
    if args.inference_threads < 1:
        raise LwplanError(f"--inference-threads must be >= 1, got {args.inference_threads}")
    if args.workers < 1:
        raise LwplanError(f"--workers must be >= 1, got {args.workers}")
    if args.seed < 0:
        raise LwplanError(f"--seed must be >= 0, got {args.seed}")
    if args.pictures < 0:
        raise LwplanError(f"--pictures must be >= 0, got {args.pictures}")
    for r in args.ranges:
        try:
            range_cells_of(r)
        except LwplanError:
            raise LwplanError(
                f"--range {r}: use 'default', 'paper' or a number of cells > 0"
            ) from None
    if args.no_repair and args.no_model:
        raise LwplanError("--no-repair applies to the network's guidance, but --no-model has none")
    if args.tta and args.no_model:
        raise LwplanError("--tta applies to the network's guidance, but --no-model has none")
    if not args.taut_band and (args.no_repair or args.no_model):
        raise LwplanError("--no-taut-band sets the repair's route band, but there is no repair")
    if len(set(args.ranges)) != len(args.ranges):
        raise LwplanError("--range lists a setting twice")
    if args.part != "default" and (args.maps or args.suite != "real"):
        raise LwplanError("--part applies to --suite real only")
    if not (math.isfinite(args.tolerance) and args.tolerance >= 1):
        raise LwplanError(f"--tolerance must be >= 1, got {args.tolerance:g}")
    for b in args.bias:
        if not (0.0 <= b <= 1.0):
            raise LwplanError(f"--bias must be in [0, 1], got {b:g}")
    if len(set(args.bias)) != len(args.bias):
        raise LwplanError("--bias lists a value twice")
    names = [canonical_planner_name(n) for n in args.planners]
    if len(set(names)) != len(names):
        raise LwplanError("--planners lists a planner twice")
    args.planners = names
    return key, runs, t


def _load_tasks(args: argparse.Namespace, key: str) -> list[Task]:
    oracle = not args.no_oracle
    if key == "maps":
        k, file = 3, None
        if args.tasks is not None:
            if args.tasks.strip().lstrip("-").isdigit():
                k = int(args.tasks)
                if k < 1:
                    raise LwplanError(f"--tasks must be >= 1 tasks per map, got {k}")
            else:
                file = Path(args.tasks)
                if not file.is_file():
                    raise LwplanError(f"--tasks {args.tasks}: neither a number nor a tasks file")
        return folder_tasks(args.maps, k, file, seed=args.seed, oracle=oracle)
    if args.tasks is not None and key in ("quick", "real"):
        raise LwplanError(f"--tasks applies to --maps and --suite paper, not to the {key} suite")
    if key == "real":
        return real_tasks(oracle=oracle, part=args.part)
    if key == "paper":
        k = 2
        if args.tasks is not None:
            if not args.tasks.strip().isdigit() or int(args.tasks) < 1:
                raise LwplanError(
                    f"--tasks with --suite paper must be a number of tasks per family >= 1, got {args.tasks!r}"
                )
            k = int(args.tasks)
        return paper_tasks(args.dataset, k, oracle=oracle)
    return quick_tasks(oracle=oracle)


def _model_digest(model: str) -> str | None:
    """SHA-256 of the model file(s) a configuration runs, so that results made with another
    model (e.g. after retraining the shipped one) are never resumed as this one's."""
    if model == "off":
        return None
    from lwplan_ompl.backends import DEFAULT_MODEL, DEFAULT_ONNX

    files = [DEFAULT_MODEL, DEFAULT_ONNX] if model == "default" else [Path(model)]
    h = hashlib.sha256()
    for f in files:
        if f.is_file():
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def _identity(cfg: BenchConfig, tasks: list[Task]) -> dict:
    return {
        "format": 1,
        "config": cfg.to_json(),
        "model_sha256": _model_digest(cfg.model),
        "tasks": [
            {
                "name": t.name,
                "map": t.map_name,
                "family": t.family,
                "start": list(t.start),
                "goal": list(t.goal),
                "shape": list(t.grid.shape),
                "near_optimal_length": round(float(t.optimal_length), 6),
                "oracle": t.oracle_source if t.oracle is not None else "none",
                "space": t.space,
                "time_factor": t.time_factor,
            }
            for t in tasks
        ],
    }


def prepare_out(out: Path, identity: dict, force: bool) -> set[str]:
    """Check the output folder against this configuration.

    The configuration's identity includes the model files' SHA-256, so results made with
    another model are never resumed; ``force`` deletes whatever results the folder holds.

    Returns:
        Names of tasks whose logs can be kept (a resumed run of the same configuration).

    Raises:
        LwplanError: the folder holds results of another configuration (and not ``force``),
            or it is not a folder.
    """
    from lwplan_ompl.outputs import check_output_dir

    check_output_dir(out, "--out")  # a file in the way, or a folder that takes no files
    cfg_path = out / CONFIG_NAME
    have_results = out.is_dir() and any((out / n).exists() for n in OUTPUTS)
    same = False
    if cfg_path.is_file():
        try:
            same = json.loads(cfg_path.read_text()) == identity
        except (OSError, ValueError):
            same = False
    if have_results and (force or not same):
        if not same and not force:
            raise LwplanError(
                f"--out {out} holds results of a different configuration; use another folder or "
                "--force to replace them"
            )
        for n in OUTPUTS:
            p = out / n
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    if force or not same:
        atomic_write_text(cfg_path, json.dumps(identity, indent=1) + "\n")
        return set()
    logs = out / "logs"
    return {p.stem for p in logs.glob("*.log")} if logs.is_dir() else set()


def job_logs(out: Path, tasks: list[Task], cfg: BenchConfig) -> list[Path]:
    """The log files a finished run has, one per task and range setting that has planners."""
    from benchmarks.harness import planner_specs

    return [
        out / "logs" / f"{job_name(t, st)}.log"
        for st in cfg.ranges
        if planner_specs(cfg, True, True, st)
        for t in tasks
    ]


def finish(out: Path, tasks: list[Task], cfg: BenchConfig, results: list, wall_time: float) -> None:
    """After the runs: logs -> ``benchmark.db``, pictures, ``summary.md``/``.json``."""
    import platform

    from benchmarks.logdb import logs_to_db, parse_log
    from benchmarks.plots import make_plots
    from benchmarks.summary import write_summary

    logs = job_logs(out, tasks, cfg)
    missing = [p.name for p in logs if not p.is_file()]
    if missing:
        raise LwplanError(f"logs missing after the run: {', '.join(missing)}")
    db = logs_to_db(logs, out / "benchmark.db")
    t_max = cfg.time * max(t.time_factor for t in tasks)
    make_plots(
        db, out / "plots", tasks, t_max, cfg.tolerance, out / "recordings", setting=cfg.ranges[0]
    )
    models = set()
    oracles = set()
    bench_time = 0.0
    for p in logs:
        e = parse_log(p)
        bench_time += e.totaltime
        props = {n: v for n, _, v in e.properties}
        models.add(props.get("model", "none"))
        oracles.add(props.get("oracle", "none"))
    meta = {
        "suite": cfg.suite,
        "tasks": len(tasks),
        "runs": cfg.runs,
        "time": cfg.time,
        "ranges": list(cfg.ranges),
        "bias": ",".join(f"{b:g}" for b in cfg.biases),
        "seed": cfg.seed,
        "model": ", ".join(sorted(m for m in models if m != "none")) or "none",
        "model_note": cfg.model_note if "none" in models else "",
        "oracle": ", ".join(sorted(oracles)),
        "wall_time_s": wall_time,
        "benchmark_time_s": bench_time,
        "host": f"{platform.node()} ({os.cpu_count()} CPUs)",
        "config": cfg.to_json(),
        "task_names": [t.name for t in tasks],
    }
    write_summary(db, out, meta)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``lwplan-bench``; returns the exit code: 0 done, 1 a task failed, 2 bad
    input, out of memory or a failed write (one line; files are written atomically, so the
    same command resumes), 130 interrupted (Ctrl-C or SIGTERM; the workers stop with it)."""
    try:
        with sigterm_as_interrupt():
            return _main(argv)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"{PROG}: error: {OUT_OF_MEMORY}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. a full disk
        print(f"{PROG}: error: {os_error_message(exc)}; run again to resume", file=sys.stderr)
        return 2
    except Exception as exc:  # OpenCV's out of memory (a cv2.error, not a MemoryError)
        if not is_out_of_memory(exc):
            raise
        print(f"{PROG}: error: {OUT_OF_MEMORY}", file=sys.stderr)
        return 2


def _main(argv: list[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:
        print(f"{exc.prog}: error: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        key, runs, tlim = _check_args(args)
        tasks = _load_tasks(args, key)
        suite = f"maps:{Path(args.maps).name}" if key == "maps" else key
        if key == "real" and args.part != "default":
            suite = f"real:{args.part}"
        if args.model is not None and not Path(args.model).is_file():
            raise LwplanError(f"--model {args.model}: no such file")
        requested = (
            "off" if args.no_model else (str(Path(args.model).resolve()) if args.model else "auto")
        )
        model, note = resolve_model(requested, tasks[0], args.backend)
        cfg = BenchConfig(
            suite=suite,
            planners=tuple(args.planners),
            runs=runs,
            time=tlim,
            seed=args.seed,
            biases=tuple(args.bias),
            oracle=not args.no_oracle,
            model=model,
            model_note=note,
            backend=args.backend,
            repair=not args.no_repair,
            overlap=not args.infer_first,
            raw=not args.no_raw,
            tolerance=args.tolerance,
            ranges=tuple(args.ranges),
            pictures=args.pictures,
            inference_threads=args.inference_threads,
            density_radius=args.density_radius,
            taut_band=args.taut_band,
            tta=args.tta,
            route=args.route,
        )
        out = (
            Path(args.out)
            if args.out
            else Path("bench_out")
            / (suite.replace(":", "-") if key != "maps" else Path(args.maps).name)
        )
        client, owned = connect_dask(args.scheduler) if args.scheduler else (None, False)
    except (LwplanError, SchedulerError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    try:
        done = prepare_out(out, _identity(cfg, tasks), args.force)
    except LwplanError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        if owned:
            client.close()
        return 2
    try:
        results = run_all(
            tasks,
            cfg,
            out,
            workers=args.workers,
            progress=not args.no_progress,
            skip=done,
            client=client,
        )
        finish(out, tasks, cfg, results, wall_time=time.perf_counter() - t0)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    except LwplanError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except WorkerError as exc:
        msg = str(exc)
        with contextlib.suppress(OSError):
            atomic_write_text(out / "error.txt", msg + "\n")
        print(
            f"{PROG}: error: {msg.splitlines()[0]} (traceback in {out / 'error.txt'})",
            file=sys.stderr,
        )
        return 1
    finally:
        if owned:
            client.close()
    print(
        f"{PROG}: {len(tasks)} tasks in {time.perf_counter() - t0:.1f} s; results in {out} "
        f"(summary.md, benchmark.db, plots/)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
