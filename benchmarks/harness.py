"""OMPL Benchmark runs: one ``ompl.tools.Benchmark`` experiment (one ``.log``) per task.

For each task the experiment holds, for every planner P of the configuration:

* ``P`` -- unguided. RRT, RRT* and PRM sample through the project's Python hybrid sampler at
  bias 0 (uniform over the map, counted, same per-sample overhead as the guided planners).
  Informed RRT* keeps OMPL's own direct informed sampler (C++): it is the strongest unguided
  baseline; its "samples drawn" is its iteration count (which includes the ~5 % goal-biased
  iterations that draw no sample).
* ``Guided-P`` -- guided by the default network when the installed lwplan_ompl has one, its
  map repaired to join start and goal (``repair=True``; ``BenchConfig.repair``) and made by
  overlapped inference in a :class:`~lwplan_ompl.worker.GuidanceWorker` process (one per
  experiment, its model loaded before the runs): each run starts planning at once with
  uniform sampling, the samplers take the route band over as soon as the worker has it and
  the network's repaired map when that is ready (nothing is added to the run's times;
  ``guidance ready time`` says when the network's map came). With ``overlap=False`` ("infer
  first") the map is made once per task before the runs and its inference time is added to
  every time figure.
* ``GuidedRaw-P`` -- the same, with the network's raw map (no repair, no route band first),
  so that the network's own quality stays visible (only when repair is on).
* ``Route-P`` -- guided by the learning-free route band (``GuidanceMap.route``: the band along
  the shortest route pulled taut, every guided draw on it; no network), made once per task
  before the runs; its set-up time (median of three warm calls, ``route_time``) is added to
  every time figure of these rows (``inference time`` and ``inference added`` hold it), so
  they pay for their guidance as the Guided-* rows do. ``BenchConfig.route`` (on by default;
  ``--no-route``).
* ``Oracle-P`` -- guided by the task's perfect guidance (dataset mask or a band around the
  near-optimal path): the upper bound of what a perfect network could give. Costs no inference.

With several bias factors the guided planners are added once per factor and named
``Guided-P-b0.5`` etc.

Range settings: every task runs once per setting of ``BenchConfig.ranges`` (default: OMPL's own
range, then the paper's 2-cell step), each as its own experiment ``<task>@<setting>`` (log
``logs/<task>@<setting>.log``; experiment parameters ``task`` and ``range_setting``). The
default setting leaves the step size to OMPL's self-configuration (a fifth of the space's
maximum extent); other settings run only the planners that have a step size (RRT, RRT*,
Informed RRT*: the others would repeat the default setting's runs).

Planners and samplers: RRT, RRT* and PRM (unguided) sample through the project's bias-0 sampler
(counted); unguided Informed RRT*, BIT*, ABIT*, AIT*, EIT* keep OMPL's direct informed samplers
(their "samples drawn" is OMPL's iteration count where the planner reports one, else empty).
The guided BIT* family gets :func:`lwplan_ompl.set_objective`'s objective in the pre-run event
(see :mod:`lwplan_ompl.planners`); every other run gets OMPL's path-length objective.

PRM runs until its first solution (the objective's cost threshold is set to infinity in the
pre-run event, for PRM only), like RRT; the RRT* family uses the whole time budget. The first
solution of the RRT* family is taken from OMPL's intermediate-solution callback, the others'
from the end of the run.

Run properties added to OMPL's own in the post-run event (names are part of the interface):
``samples drawn INTEGER``, ``guided samples INTEGER``, ``first solution samples INTEGER``,
``first solution time REAL``, ``first solution length REAL``, ``inference time REAL`` (what
the guidance map cost to make: forward pass incl. resizing plus repair; the route band's
set-up for Route-* rows), ``inference added REAL``
(what was added to this run's times: the inference time in infer-first mode and for Route-*
rows, else 0),
``guidance ready time REAL`` (overlapped: seconds from the run's start until the map was ready,
0 when it was ready before the run's clock started; empty if it came after the run ended), ``guidance repaired BOOLEAN``,
``time incl inference REAL``, plus ``success BOOLEAN`` (exact solution), ``bias factor REAL``,
``time to near optimal REAL`` and ``time to near optimal incl inference REAL`` (first time the
best cost is within ``tolerance`` (1.05) of the near-optimal length; empty if never),
``cost trace STRING`` (every improved solution as ``time:cost`` pairs joined by commas, from
OMPL's intermediate-solution callback; empty for planners that do not call it, AIT* in 1.7.0,
whose trace the summary takes from OMPL's progress samples instead), ``segment valid fraction
REAL`` (valid / checked motions of the project's segment motion validator in this run: OMPL's
own ``valid segment fraction`` column stays 0 with it, because its counters cannot be updated
from Python; ignore that column), ``rewire factor REAL`` (the planner's rewiring factor at the
end of the run, which the rewire tuner may have set; empty for planners without one).
Times are seconds, lengths metres. Experiment parameters: ``bias_factor``, ``model``,
``map_name``, ``family``, ``suite``, ``task``, ``range_setting``, ``space``, ``reference``
("grid": the near-optimal length; "best": the best cost any planner found, for SE(2), Dubins and
Reeds-Shepp tasks), ``oracle``, ``near_optimal_length``, ``near_optimal_tolerance``,
``step_size`` (metres; OMPL's self-configured range in the default setting), ``time_limit``,
``guidance_mode`` ("overlapped" or "infer-first"), ``repair`` ("on"/"off"), ``inference_time`` (a warm forward pass), ``inference_time_first`` (the
process's first, cold pass, not counted), ``route_time`` and ``route_time_first`` (the route
band's set-up: the median of three warm calls, and the process's first call; 0 without
Route-* rows), ``lost_runs`` (runs OMPL dropped from the log, by planner:
``PRM:1,...`` or ``none``; the summary counts them as failures).

Every task runs in a fresh process: OMPL's global seed (``ou.RNG.setSeed``) can only be set
before its first random number, so a fresh process per task makes each task's results depend
on its seed only, whether tasks run one after another or in parallel.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import os
import queue as queue_mod
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from benchmarks.config import (  # noqa: F401 (re-exported: the harness's interface)
    GUIDED_PREFIX,
    GUIDEDRAW_PREFIX,
    ORACLE_PREFIX,
    RANGE_SETTINGS,
    ROUTE_PREFIX,
    UNGUIDED_ONLY,
    BenchConfig,
    PlannerSpec,
    TaskResult,
    job_name,
    model_kwargs,
    planner_specs,
    range_cells_of,
    raw_rows,
    repair_setting,
)
from benchmarks.recorder import TaskGuidance, _Recorder, _seed_of, detach_solution_callback
from benchmarks.tasks import Task
from lwplan_ompl import (
    GuidanceMap,
    InferenceInfo,
    LwplanError,
    RepairConfig,
    make_planner,
    make_setup,
    ot,
    seed_everything,
    set_objective,
)
from lwplan_ompl.worker import GuidanceWorker
from nets.fileio import atomic_path


def model_guidance(
    task: Task,
    mode: str = "default",
    backend: str = "auto",
    repair: bool | RepairConfig = True,
    tta: bool = False,
) -> tuple[GuidanceMap | None, str]:
    """The network's guidance for a task.

    Uses ``lwplan_ompl.GuidanceMap.from_model(grid, start, goal[, checkpoint=...])``, which
    resizes maps larger than the network's input itself; a ``LwplanError`` from it (e.g. no
    model shipped) means no model.

    Args:
        task: the task.
        mode: "default" (the shipped model), a checkpoint path, or "off".
        backend: "auto", "onnx" or "torch".
        repair: make the map join start and goal (``from_model(..., repair=...)``: True, a
            :class:`~lwplan_ompl.RepairConfig`, or False).
        tta: average the network's maps of the task's symmetric views (``from_model(...,
            tta=True)``).

    Returns:
        (guidance or None, a note on why there is none).
    """
    if mode == "off":
        return None, "model disabled"
    try:
        if mode == "default":
            gm = GuidanceMap.from_model(
                task.grid, task.start, task.goal, backend=backend, repair=repair, tta=tta
            )
        else:
            gm = GuidanceMap.from_model(
                task.grid,
                task.start,
                task.goal,
                checkpoint=mode,
                backend=backend,
                repair=repair,
                tta=tta,
            )
    except LwplanError as exc:
        return None, f"no model: {exc}"
    return gm, ""


def resolve_model(requested: str, probe: Task, backend: str = "auto") -> tuple[str, str]:
    """Decide once, in the parent process, which model the workers use.

    Args:
        requested: "auto" (the shipped model if there is one), "off", or a checkpoint path.
        probe: a task to try the model on (one inference).
        backend: "auto", "onnx" or "torch"; an explicit one must work.

    Returns:
        (mode for :class:`BenchConfig`: "default", the checkpoint path or "off"; note).

    Raises:
        LwplanError: an explicitly requested checkpoint does not work.
    """
    if requested == "off":
        return "off", "model disabled (--no-model)"
    mode = "default" if requested == "auto" else requested
    gm, note = model_guidance(probe, mode, backend)
    if gm is None:
        if requested != "auto" or backend != "auto":
            raise LwplanError(f"--model {requested} --backend {backend}: {note}")
        return "off", note
    return mode, ""


def run_task(
    task: Task,
    cfg: BenchConfig,
    out_dir: str | Path,
    index: int = 0,
    tick: Callable[[], None] | None = None,
    setting: str = "default",
) -> TaskResult:
    """Run one task's experiment at one range setting; writes
    ``<out_dir>/logs/<task>@<setting>.log``.

    Must run in a fresh process (see the module docstring); :func:`run_all` does that.

    Args:
        task: the task (with its optimal length and oracle filled in).
        cfg: the configuration.
        out_dir: output folder (``logs/`` and ``recordings/`` are created in it).
        index: the task's position in the suite (tasks with ``index < cfg.pictures`` record
            run 0 of RRT and RRT* for pictures).
        tick: ``tick(n)``: ``n`` runs done (progress).
        setting: the range setting (see :func:`range_cells_of`).
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    (out_dir / "logs").mkdir(parents=True, exist_ok=True)
    exp_name = job_name(task, setting)
    rec_dir = None
    if index < cfg.pictures and setting == cfg.ranges[0]:
        rec_dir = out_dir / "recordings"
        rec_dir.mkdir(parents=True, exist_ok=True)
    seed_everything(_seed_of(cfg.seed, task.name, setting))
    guidance = task_guidance(task, cfg)
    have_oracle = guidance.oracle is not None
    specs = planner_specs(cfg, guidance.guided is not None, have_oracle, setting, task.space)
    if tick is not None and cfg.model != "off" and guidance.guided is None:
        # the parent counted Guided-* runs for this task that will not happen
        tick(
            cfg.runs * len(planner_specs(cfg, True, False, setting, task.space))
            - cfg.runs * len(planner_specs(cfg, False, False, setting, task.space))
        )
    ss = make_setup(
        task.grid,
        task.start,
        task.goal,
        space=task.space,
        turning_radius=task.turning_radius,
        start_yaw=task.start_yaw,
        goal_yaw=task.goal_yaw,
    )
    bench = ot.Benchmark(ss, exp_name)
    planners = _add_planners(bench, ss, specs, task, range_cells_of(setting))
    for name, typ, value in experiment_parameters(task, cfg, setting, guidance):
        bench.addExperimentParameter(name, typ, value)
    rec = _Recorder(task, cfg, ss, specs, guidance, rec_dir, tick or (lambda: None), setting)
    bench.setPreRunEvent(ot.PreSetupEvent(rec.pre))
    bench.setPostRunEvent(ot.PostSetupEvent(rec.post))
    try:
        bench.benchmark(_request(cfg, task))
        rec.settle()
    finally:
        guidance.close()
    # the step size the tree planners ran with (OMPL's self-configured one in the default
    # setting; planners are set up by now)
    ranged = [p for p in planners if hasattr(p, "getRange")]
    step = (
        float(ranged[0].getRange()) if ranged else ss.getSpaceInformation().getMaximumExtent() / 5.0
    )
    bench.addExperimentParameter("step_size", "REAL", repr(step))
    # runs OMPL dropped (see _Recorder.settle), so that readers can count them as failures
    bench.addExperimentParameter(
        "lost_runs", "TEXT", ",".join(f"{k}:{v}" for k, v in sorted(rec.lost.items())) or "none"
    )
    log = out_dir / "logs" / f"{exp_name}.log"
    with atomic_path(log) as tmp:
        bench.saveResultsToFile(str(tmp))
        _check_written(tmp, log)
    _release(bench, planners, ss)
    del planners
    return TaskResult(
        task=exp_name,
        log=str(log),
        model=guidance.model_name,
        model_note=guidance.note,
        inference_time=guidance.inference,
        optimal_length=float(task.optimal_length),
        recordings=rec.recordings,
        wall_time=time.perf_counter() - t_start,
    )


def task_guidance(task: Task, cfg: BenchConfig) -> TaskGuidance:
    """The guidance maps of one task's experiment (network maps made here, in the worker).

    PyTorch's first forward pass in a process pays one-off set-up (kernels, thread pools):
    seconds on a CPU. A deployed planner keeps its model warm, so the recorded inference time
    is that of a second pass; the first one is kept as ``first_inference``.
    """
    gm, note = model_guidance(task, cfg.model, cfg.backend)
    out = TaskGuidance(note=note if cfg.model != "off" else cfg.model_note)
    if gm is not None:
        out.first_inference = float(gm.info.inference_time_s)
        out.guided, out.note = model_guidance(
            task, cfg.model, cfg.backend, repair_setting(cfg), cfg.tta
        )
        if out.guided is not None and raw_rows(cfg):
            out.raw, _ = model_guidance(task, cfg.model, cfg.backend, repair=False)
        if out.guided is not None and cfg.overlap:
            out.worker = GuidanceWorker(
                checkpoint=model_kwargs(cfg).get("checkpoint"),
                backend=cfg.backend,
                threads=cfg.inference_threads,
            )
            # the worker's first pass is cold, like this process's (see above)
            out.worker.submit(task.grid, task.start, task.goal).result()
    if cfg.route:
        # the first call in a process pays imports (and the grid's free-component labels,
        # which make_setup would compute anyway); the recorded time is the median of three
        # more calls (one call of a few ms is easily doubled by another job on a shared core)
        first = GuidanceMap.route(task.grid, task.start, task.goal)
        out.first_route = float(first.info.inference_time_s)
        warm = [GuidanceMap.route(task.grid, task.start, task.goal) for _ in range(3)]
        out.route = sorted(warm, key=lambda gm: gm.info.inference_time_s)[1]
    if cfg.oracle and task.oracle is not None:
        out.oracle = GuidanceMap(
            task.oracle, task.grid, info=InferenceInfo(source=f"oracle:{task.oracle_source}")
        )
    return out


def experiment_parameters(
    task: Task, cfg: BenchConfig, setting: str, guidance: TaskGuidance
) -> list[tuple[str, str, str]]:
    """The experiment parameters known before the runs, as (name, OMPL type, value) (their
    meaning: the module docstring; ``step_size`` and ``lost_runs`` are added after the runs)."""
    if len(cfg.biases) == 1:
        bias = ("bias_factor", "REAL", repr(float(cfg.biases[0])))
    else:
        bias = ("bias_factor", "TEXT", ",".join(f"{b:g}" for b in cfg.biases))
    first = repr(guidance.first_inference) if guidance.guided is not None else "0.0"
    return [
        bias,
        ("suite", "TEXT", cfg.suite),
        ("map_name", "TEXT", task.map_name or task.grid.name),
        ("family", "TEXT", task.family),
        ("task", "TEXT", task.name),
        ("range_setting", "TEXT", setting),
        ("space", "TEXT", task.space),
        ("reference", "TEXT", task.reference),
        ("time_limit", "REAL", repr(float(cfg.time * task.time_factor))),
        ("guidance_mode", "TEXT", "overlapped" if cfg.overlap else "infer-first"),
        ("repair", "TEXT", ("on" if cfg.taut_band else "on, grid band") if cfg.repair else "off"),
        ("model", "TEXT", guidance.model_name or "none"),
        ("oracle", "TEXT", task.oracle_source if guidance.oracle is not None else "none"),
        ("near_optimal_length", "REAL", repr(float(task.optimal_length))),
        ("near_optimal_tolerance", "REAL", repr(float(cfg.tolerance))),
        ("inference_time", "REAL", repr(guidance.inference)),
        ("inference_time_first", "REAL", first),
        ("route_time", "REAL", repr(guidance.route_time)),
        (
            "route_time_first",
            "REAL",
            repr(guidance.first_route) if guidance.route is not None else "0.0",
        ),
        ("inference_threads", "INTEGER", str(int(cfg.inference_threads))),
    ]


def _add_planners(bench, ss, specs: list[PlannerSpec], task: Task, range_cells) -> list:
    """Make the planners of ``specs`` (named as the rows) and add them to ``bench``."""
    planners = []
    for s in specs:
        p = make_planner(
            s.canon,
            ss.getSpaceInformation(),
            guided=s.kind != "unguided",
            range_cells=range_cells,
            resolution=task.grid.resolution,
        )
        p.setName(s.name)
        planners.append(p)
        bench.addPlanner(p)
    return planners


def _request(cfg: BenchConfig, task: Task):
    """The ``ompl.tools.Benchmark.Request`` of one task's experiment."""
    req = ot.Benchmark.Request()
    req.maxTime = float(cfg.time * task.time_factor)
    req.maxMem = float(cfg.max_mem)
    req.runCount = int(cfg.runs)
    req.timeBetweenUpdates = float(cfg.update_interval)
    req.displayProgress = False
    req.saveConsoleOutput = False
    # No path simplification: it is not part of what is compared (raw planner output is), and it
    # would add its time to every run.
    req.simplify = False
    return req


def _check_written(tmp: Path, log: Path) -> None:
    """Refuse a log OMPL wrote only in part: its C++ writer does not report a full disk, so a
    log that does not parse to the end is a failed write of ``log`` (nothing is published)."""
    import errno

    from benchmarks.logdb import LogFormatError, parse_log
    from nets.fileio import WriteError

    try:
        parse_log(tmp)
    except LogFormatError:
        st = os.statvfs(tmp)
        full = st.f_bavail * st.f_frsize < 1 << 20
        code = errno.ENOSPC if full else errno.EIO
        reason = os.strerror(code) + ("" if full else " (OMPL wrote an incomplete log)")
        raise WriteError(code, reason, os.fspath(log)) from None


def _release(bench, planners: list, ss) -> None:
    """Drop the planners' Python-side objects (guided objective, samplers) while the
    interpreter is alive: AIT* otherwise keeps them until static destruction at exit, where
    freeing them without the GIL aborts the process."""
    for p in planners:
        p.clear()
    bench.clearPlanners()
    # the recorder's callback (a bound method holding the setup) would keep it alive
    detach_solution_callback(ss.getProblemDefinition())
    ss.clear()
    set_objective(ss, "RRT", False)


# ------------------------------------------------------------------ process pool
_QUEUE = None


def _init_worker(q, threads: int) -> None:
    global _QUEUE
    _QUEUE = q
    # A worker's results are sent (synchronously) before it exits. Skip the interpreter's
    # finalization: after AIT* runs with a Python objective or sampler (guided AIT*), OMPL 1.7.0
    # frees leftover Python-side objects there without the GIL and aborts the process ("Fatal
    # Python error: PyThreadState_Get"); the pool would survive it, the noise would not help.
    atexit.register(os._exit, 0)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)


def _progress_manager():
    """A started ``multiprocessing`` manager (spawned) for the progress queue, which dies
    with this process (:func:`nets.processes.die_with_parent`) even after SIGKILL."""
    from multiprocessing.managers import SyncManager

    from nets.processes import die_with_parent

    manager = SyncManager(ctx=mp.get_context("spawn"))
    manager.start(die_with_parent, (os.getpid(),))
    return manager


def _tick(n: int = 1) -> None:
    if _QUEUE is not None:
        _QUEUE.put(n)


class WorkerError(RuntimeError):
    """A task's worker process failed; the message holds its traceback."""


def _worker(args) -> TaskResult:
    task, cfg, out_dir, index, setting = args
    try:
        return run_task(task, cfg, out_dir, index, _tick, setting)
    except (LwplanError, MemoryError, OSError):  # the main process reports these in one line
        raise
    except Exception as exc:  # OMPL's Boost.Python errors cannot be pickled back
        import traceback

        raise WorkerError(
            f"task {task.name}: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"
        ) from None


def _remote_worker(args) -> tuple[TaskResult, dict[str, bytes]]:
    """:func:`_worker` on a Dask worker: the files go to a temporary folder there and come
    back as ``{path relative to the output folder: bytes}`` (the cluster's machines need not
    share a file system with this one)."""
    import tempfile

    task, cfg, _, index, setting = args
    with tempfile.TemporaryDirectory(prefix="lwplan-bench-") as tmp:
        result = _worker((task, cfg, tmp, index, setting))
        files = {
            p.relative_to(tmp).as_posix(): p.read_bytes()
            for p in sorted(Path(tmp).rglob("*"))
            if p.is_file()
        }
    return result, files


def _unpack_remote(result: TaskResult, files: dict[str, bytes], out_dir: Path) -> TaskResult:
    """Write a remote task's files into ``out_dir`` (each to a temporary name, then renamed)
    and point its result at them."""
    from nets.fileio import atomic_write_bytes

    for rel, data in files.items():
        dest = out_dir / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(dest, data)
    result.log = str(out_dir / "logs" / Path(result.log).name)
    result.recordings = [str(out_dir / "recordings" / Path(r).name) for r in result.recordings]
    return result


def runs_per_task(cfg: BenchConfig, task: Task, have_model: bool, setting: str = "default") -> int:
    """Runs one task makes at one range setting (for progress bars)."""
    return cfg.runs * len(
        planner_specs(cfg, have_model, cfg.oracle and task.oracle is not None, setting, task.space)
    )


def run_all(
    tasks: Sequence[Task],
    cfg: BenchConfig,
    out_dir: str | Path,
    workers: int = 1,
    progress: bool = True,
    skip: set[str] | None = None,
    client: Any = None,
) -> list[TaskResult]:
    """Run every task in its own fresh process, ``workers`` at a time or on a Dask cluster.

    Local tasks run in spawned processes (:func:`datagen.executor.imap_unordered` with
    ``fresh``); with ``client`` each runs in a new process on a Dask worker, with the same
    seeds, so the results are those of local workers (timings aside). The progress bar moves
    run by run locally and task by task on a cluster.

    Args:
        tasks: the suite.
        cfg: the configuration.
        out_dir: output folder.
        workers: parallel processes (>= 1; ignored with ``client``).
        progress: show a tqdm progress bar on stderr (one step per run).
        skip: job names (``<task>@<setting>``) whose logs are already there (resumed folders).
        client: a ``distributed.Client`` (:func:`datagen.executor.connect_dask`) or None.

    Returns:
        One :class:`TaskResult` per task that ran, in the suite's order.
    """
    from tqdm import tqdm

    from datagen.executor import imap_unordered

    skip = skip or set()
    out_dir = Path(out_dir)
    todo = [
        (t, cfg, str(out_dir), i, st)
        for st in cfg.ranges
        for i, t in enumerate(tasks)
        if job_name(t, st) not in skip and planner_specs(cfg, True, True, st)
    ]
    if not todo:
        return []
    counts = [runs_per_task(cfg, t[0], cfg.model != "off", t[4]) for t in todo]
    bar = tqdm(
        total=sum(counts),
        unit="run",
        desc="benchmark",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    results: list[TaskResult | None] = [None] * len(todo)
    manager = q = running = None
    try:
        if client is None:
            manager = _progress_manager()
            q = manager.Queue()

        def drain() -> None:
            while q is not None:
                try:
                    bar.update(q.get_nowait())
                except queue_mod.Empty:
                    break

        running = imap_unordered(
            _worker if client is None else _remote_worker,
            todo,
            workers=workers,
            client=client,
            fresh=True,
            initializer=_init_worker,
            initargs=(q, cfg.inference_threads),
            poll=drain,
            key="lwplan-bench-task",
        )
        for i, res in running:
            if client is not None:
                res = _unpack_remote(*res, out_dir)
                bar.update(counts[i])
            results[i] = res
        drain()
    finally:
        if running is not None:
            running.close()  # stops the workers now, before their progress queue goes away
        bar.close()
        if manager is not None:
            manager.shutdown()
    return [r for r in results if r is not None]
