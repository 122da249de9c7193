"""OMPL Benchmark runs: one ``ompl.tools.Benchmark`` experiment (one ``.log``) per task.

For each task the experiment holds, for every planner P of the configuration:

* ``P`` -- unguided. RRT, RRT* and PRM sample through the project's Python hybrid sampler at
  bias 0 (uniform over the map, counted, same per-sample overhead as the guided planners).
  Informed RRT* keeps OMPL's own direct informed sampler (C++): it is the strongest unguided
  baseline; its "samples drawn" is its iteration count (which includes the ~5 % goal-biased
  iterations that draw no sample).
* ``Guided-P`` -- guided by the default network (``lwplan_ompl.GuidanceMap.from_model``) when
  the installed lwplan_ompl has one; run once per task, its inference time is recorded.
* ``Oracle-P`` -- guided by the task's perfect guidance (dataset mask or a band around the
  near-optimal path): the upper bound of what a perfect network could give. Costs no inference.

With several bias factors the guided planners are added once per factor and named
``Guided-P-b0.5`` etc.

PRM runs until its first solution (the objective's cost threshold is set to infinity in the
pre-run event, for PRM only), like RRT; the RRT* family uses the whole time budget. The first
solution of the RRT* family is taken from OMPL's intermediate-solution callback, the others'
from the end of the run.

Run properties added to OMPL's own in the post-run event (names are part of the interface):
``samples drawn INTEGER``, ``guided samples INTEGER``, ``first solution samples INTEGER``,
``first solution time REAL``, ``first solution length REAL``, ``inference time REAL``,
``time incl inference REAL``, plus ``success BOOLEAN`` (exact solution), ``bias factor REAL``,
``time to near optimal REAL`` and ``time to near optimal incl inference REAL`` (first time the
best cost is within ``tolerance`` (1.05) of the near-optimal length; empty if never).
Times are seconds, lengths metres. Experiment parameters: ``bias_factor``, ``model``,
``map_name``, ``family``, ``suite``, ``oracle``, ``near_optimal_length``, ``near_optimal_tolerance``,
``step_size``, ``inference_time`` (a warm forward pass), ``inference_time_first`` (the
process's first, cold pass, not counted), ``lost_runs`` (runs OMPL dropped from the log, by planner:
``PRM:1,...`` or ``none``; the summary counts them as failures).

Every task runs in a fresh process: OMPL's global seed (``ou.RNG.setSeed``) can only be set
before its first random number, so a fresh process per task makes each task's results depend
on its seed only, whether tasks run one after another or in parallel.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import queue as queue_mod
import sys
import tempfile
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import lwplan_ompl as L
from benchmarks.tasks import Task

ORACLE_PREFIX = "Oracle-"
GUIDED_PREFIX = "Guided-"
EXACT_SOLUTION = 6  # ompl::base::PlannerStatus::EXACT_SOLUTION in the log's status enum
#: Planners whose run 0 is recorded for the sampling pictures (Fig. 9).
PICTURE_PLANNERS = ("RRT", "RRTstar")


@dataclass
class BenchConfig:
    """What one benchmark run does (also the identity of an output folder).

    Attributes:
        suite: "quick", "paper" or "maps:<folder>".
        planners: canonical planner names (``lwplan_ompl.PLANNERS``).
        runs: runs per planner and task (>= 1).
        time: time limit per run, seconds (> 0).
        seed: master seed.
        biases: bias factors of the guided planners, each in [0, 1].
        oracle: add the Oracle-* planners.
        model: "default" (the shipped network), a checkpoint path, or "off" (no Guided-*
            planners); :func:`resolve_model` turns the user's "auto" into one of these.
        model_note: why there is no model (when ``model`` is "off").
        backend: what runs the network: "auto" (ONNX Runtime when it and an ``.onnx`` model
            are there, else PyTorch), "onnx" or "torch" (``GuidanceMap.from_model``).
        tolerance: "near optimal" means within this factor of the near-optimal length.
        range_cells: tree planners' step size in cells.
        pictures: tasks (the first ones) whose run 0 is recorded for sampling pictures.
        update_interval: seconds between OMPL progress samples (best cost over time).
        max_mem: OMPL's memory limit per run, MB.
        inference_threads: CPU threads of the network's forward pass (set through
            ``OMP_NUM_THREADS`` in each worker before PyTorch loads). 1 by default: with more
            threads than free cores, one pass varied from 0.1 s to 1.8 s on this project's
            shared 2-core machine, against a steady 20 ms with one thread.
    """

    suite: str = "quick"
    planners: tuple[str, ...] = L.PLANNERS
    runs: int = 3
    time: float = 1.0
    seed: int = 0
    biases: tuple[float, ...] = (0.9,)
    oracle: bool = True
    model: str = "off"
    model_note: str = ""
    backend: str = "auto"
    tolerance: float = 1.05
    range_cells: float = 2.0
    pictures: int = 2
    update_interval: float = 0.05
    max_mem: float = 4096.0
    inference_threads: int = 1

    def to_json(self) -> dict:
        """A JSON-ready dict."""
        d = asdict(self)
        d["planners"] = list(self.planners)
        d["biases"] = list(self.biases)
        return d


@dataclass
class TaskResult:
    """What a task's worker produced.

    Attributes:
        task: the task name.
        log: path of the ``.log`` file.
        model: name of the guidance model used, or "" when none.
        model_note: why no model was used (empty when one was).
        inference_time: seconds of the model's forward pass (0 without a model).
        optimal_length: metres.
        recordings: paths of the ``.npz`` sample recordings of run 0 (pictures).
        wall_time: seconds the task took.
    """

    task: str
    log: str
    model: str = ""
    model_note: str = ""
    inference_time: float = 0.0
    optimal_length: float = math.nan
    recordings: list[str] = field(default_factory=list)
    wall_time: float = 0.0


@dataclass(frozen=True)
class PlannerSpec:
    """One planner row of an experiment."""

    name: str
    canon: str
    kind: str  # "unguided", "guided" or "oracle"
    bias: float


def planner_specs(cfg: BenchConfig, have_model: bool, have_oracle: bool) -> list[PlannerSpec]:
    """The planner rows of one experiment, in the order they run."""
    multi = len(cfg.biases) > 1
    specs = []
    for canon in cfg.planners:
        specs.append(PlannerSpec(canon, canon, "unguided", 0.0))
        for kind, prefix, ok in (
            ("guided", GUIDED_PREFIX, have_model),
            ("oracle", ORACLE_PREFIX, have_oracle),
        ):
            if not ok:
                continue
            for b in cfg.biases:
                name = f"{prefix}{canon}" + (f"-b{b:g}" if multi else "")
                specs.append(PlannerSpec(name, canon, kind, float(b)))
    return specs


def model_guidance(
    task: Task, mode: str = "default", backend: str = "auto"
) -> tuple[L.GuidanceMap | None, str]:
    """The network's guidance for a task.

    Uses ``lwplan_ompl.GuidanceMap.from_model(grid, start, goal[, checkpoint=...])``, which
    resizes maps larger than the network's input itself; a ``LwplanError`` from it (e.g. no
    model shipped) means no model.

    Args:
        task: the task.
        mode: "default" (the shipped model), a checkpoint path, or "off".
        backend: "auto", "onnx" or "torch".

    Returns:
        (guidance or None, a note on why there is none).
    """
    if mode == "off":
        return None, "model disabled"
    if not hasattr(L.GuidanceMap, "from_model"):
        return None, "lwplan_ompl has no GuidanceMap.from_model (no network support)"
    try:
        if mode == "default":
            gm = L.GuidanceMap.from_model(task.grid, task.start, task.goal, backend=backend)
        else:
            gm = L.GuidanceMap.from_model(
                task.grid, task.start, task.goal, checkpoint=mode, backend=backend
            )
    except L.LwplanError as exc:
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
            raise L.LwplanError(f"--model {requested} --backend {backend}: {note}")
        return "off", note
    return mode, ""


def _seed_of(*parts) -> int:
    return zlib.crc32("/".join(str(p) for p in parts).encode()) & 0x7FFFFFFF


def _fmt(v: float | int | None) -> str:
    """A run-property value: empty for missing/NaN, ``inf`` kept."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if math.isnan(v):
        return ""
    return repr(float(v)) if math.isfinite(v) else "inf"


def _atomic_path(path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(tmp)


class _Recorder:
    """State shared by the pre- and post-run events of one experiment."""

    def __init__(
        self,
        task: Task,
        cfg: BenchConfig,
        ss,
        specs: list[PlannerSpec],
        guidance: dict[str, L.GuidanceMap],
        inference: float,
        rec_dir: Path | None,
        tick: Callable[[], None],
    ) -> None:
        self.task, self.cfg, self.ss = task, cfg, ss
        self.by_name = {s.name: s for s in specs}
        self.guidance = guidance
        self.uniform = L.GuidanceMap.uniform(task.grid)
        self.inference = inference
        self.rec_dir = rec_dir
        self.tick = tick
        self.pdef = ss.getProblemDefinition()
        self.objective = self.pdef.getOptimizationObjective()
        self.si = ss.getSpaceInformation()
        self.run_index: dict[str, int] = {}
        self.near = cfg.tolerance * task.optimal_length
        self.recordings: list[str] = []
        self.lost: dict[str, int] = {}
        self.cur: dict = {}
        self._callback = L.ob.ReportIntermediateSolutionFn(self._on_solution)

    # -- events -------------------------------------------------------------------
    def settle(self) -> None:
        """Account for a run whose post-run event never came: OMPL 1.7.0's Benchmark drops a
        run when extracting its results throws (seen with PRM timing out on a large map:
        "There was an error in the extraction of planner results ... No solution path")."""
        c = self.cur
        if c and not c.get("posted"):
            name = c["spec"].name
            self.run_index[name] = self.run_index.get(name, 0) + 1
            self.lost[name] = self.lost.get(name, 0) + 1
            c["posted"] = True
            self.tick()

    def pre(self, planner) -> None:
        self.settle()
        name = planner.getName()
        spec = self.by_name[name]
        k = self.run_index.get(name, 0)
        record = self.rec_dir is not None and k == 0 and spec.canon in PICTURE_PLANNERS
        stats = None
        if spec.kind == "unguided":
            if spec.canon != "InformedRRTstar":
                stats = L.use_guidance(
                    self.ss,
                    self.uniform,
                    0.0,
                    seed=_seed_of(self.cfg.seed, self.task.name, name, k),
                    record=record,
                )
        else:
            stats = L.use_guidance(
                self.ss,
                self.guidance[spec.kind],
                spec.bias,
                seed=_seed_of(self.cfg.seed, self.task.name, name, k),
                record=record,
            )
        first_stop = spec.canon in ("RRT", "PRM")
        self.objective.setCostThreshold(L.ob.Cost(math.inf if spec.canon == "PRM" else 0.0))
        self.pdef.setIntermediateSolutionCallback(self._callback)
        self.cur = {
            "spec": spec,
            "stats": stats,
            "planner": planner,
            "first": None,
            "near": None,
            "first_stop": first_stop,
            "record": record,
            "t0": time.perf_counter(),
        }

    def _samples_now(self) -> int:
        c = self.cur
        if c["stats"] is not None:
            return int(c["stats"].samples)
        return int(c["planner"].numIterations())

    def _on_solution(self, planner, states, cost) -> None:
        c = self.cur
        t = time.perf_counter() - c["t0"]
        v = float(cost.value())
        if c["first"] is None:
            c["first"] = (t, self._samples_now(), v)
        if c["near"] is None and v <= self.near:
            c["near"] = t

    def post(self, planner, run) -> None:
        c = self.cur
        spec: PlannerSpec = c["spec"]
        props = {e.key(): e.data() for e in run}
        status = int(float(props.get("status ENUM", "-1") or -1))
        success = status == EXACT_SOLUTION
        run_time = float(props.get("time REAL", "nan") or "nan")
        length = float(props.get("solution length REAL", "nan") or "nan") if success else math.nan
        if c["stats"] is not None:
            samples, guided = int(c["stats"].samples), int(c["stats"].guided_samples)
        else:
            samples = int(float(props.get("iterations INTEGER", "0") or 0))
            guided = 0
        if c["first_stop"] or c["first"] is None:
            first = (run_time, samples, length) if success else (math.nan, None, math.nan)
        else:
            first = c["first"]
        near = c["near"]
        if near is None and success and c["first_stop"] and length <= self.near:
            near = run_time
        inf_t = self.inference if spec.kind == "guided" else 0.0
        vals = {
            "samples drawn INTEGER": samples,
            "guided samples INTEGER": guided,
            "first solution samples INTEGER": first[1],
            "first solution time REAL": first[0],
            "first solution length REAL": first[2],
            "inference time REAL": inf_t,
            "time incl inference REAL": run_time + inf_t,
            "success BOOLEAN": success,
            "bias factor REAL": spec.bias,
            "time to near optimal REAL": near,
            "time to near optimal incl inference REAL": None if near is None else near + inf_t,
        }
        for k, v in vals.items():
            run[k] = _fmt(v)
        if c["record"]:
            self._save_recording(planner, spec, success, first[1])
        self.run_index[spec.name] = self.run_index.get(spec.name, 0) + 1
        c["posted"] = True
        self.tick()

    def _save_recording(
        self, planner, spec: PlannerSpec, success: bool, first_samples: int | None
    ) -> None:
        xy, guided = self.cur["stats"].points()
        edges = L.planner_graph_edges(planner, self.si)
        path = L.path_xy(self.pdef.getSolutionPath()) if success else np.zeros((0, 2))
        out = self.rec_dir / f"{self.task.name}__{spec.name}.npz"
        tmp = _atomic_path(out.with_suffix(".npz.tmp"))
        extra = {}
        if spec.kind != "unguided":
            extra["guidance"] = self.guidance[spec.kind].prob.astype(np.float16)
        with open(tmp, "wb") as f:
            np.savez_compressed(
                f,
                samples=xy.astype(np.float32),
                guided=guided,
                tree=edges.astype(np.float32),
                path=path,
                planner=spec.name,
                task=self.task.name,
                first_samples=-1 if first_samples is None else int(first_samples),
                **extra,
            )
        os.replace(tmp, out)
        self.recordings.append(str(out))


def run_task(
    task: Task,
    cfg: BenchConfig,
    out_dir: str | Path,
    index: int = 0,
    tick: Callable[[], None] | None = None,
) -> TaskResult:
    """Run one task's experiment and write ``<out_dir>/logs/<task>.log``.

    Must run in a fresh process (see the module docstring); :func:`run_all` does that.

    Args:
        task: the task (with its optimal length and oracle filled in).
        cfg: the configuration.
        out_dir: output folder (``logs/`` and ``recordings/`` are created in it).
        index: the task's position in the suite (tasks with ``index < cfg.pictures`` record
            run 0 of RRT and RRT* for pictures).
        tick: ``tick(n)``: ``n`` runs done (progress).
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    (out_dir / "logs").mkdir(parents=True, exist_ok=True)
    rec_dir = None
    if index < cfg.pictures:
        rec_dir = out_dir / "recordings"
        rec_dir.mkdir(parents=True, exist_ok=True)
    L.seed_everything(_seed_of(cfg.seed, task.name))
    gm, note = model_guidance(task, cfg.model, cfg.backend)
    note = note if cfg.model != "off" else cfg.model_note
    first_inference = math.nan
    if gm is not None:
        # PyTorch's first forward pass in a process pays one-off set-up (kernels, thread pools):
        # seconds on a CPU. A deployed planner keeps its model warm, so the recorded inference
        # time is that of a second pass; the first one is kept as `inference_time_first`.
        first_inference = float(gm.info.inference_time_s)
        gm, note = model_guidance(task, cfg.model, cfg.backend)
    guidance: dict[str, L.GuidanceMap] = {}
    inference = 0.0
    model_name = ""
    if gm is not None:
        guidance["guided"] = gm
        inference = float(gm.info.inference_time_s)
        model_name = gm.info.source
    if cfg.oracle and task.oracle is not None:
        guidance["oracle"] = L.GuidanceMap(
            task.oracle, task.grid, info=L.InferenceInfo(source=f"oracle:{task.oracle_source}")
        )
    specs = planner_specs(cfg, "guided" in guidance, "oracle" in guidance)
    if tick is not None and cfg.model != "off" and "guided" not in guidance:
        # the parent counted Guided-* runs for this task that will not happen
        tick(
            cfg.runs * len(planner_specs(cfg, True, False))
            - cfg.runs * len(planner_specs(cfg, False, False))
        )
    ss = L.make_setup(task.grid, task.start, task.goal)
    si = ss.getSpaceInformation()
    bench = L.ot.Benchmark(ss, task.name)
    planners = []
    for s in specs:
        p = L.make_planner(
            s.canon,
            si,
            guided=s.kind != "unguided",
            range_cells=cfg.range_cells,
            resolution=task.grid.resolution,
        )
        p.setName(s.name)
        planners.append(p)
        bench.addPlanner(p)
    params = [
        ("suite", "TEXT", cfg.suite),
        ("map_name", "TEXT", task.map_name or task.grid.name),
        ("family", "TEXT", task.family),
        ("model", "TEXT", model_name or "none"),
        ("oracle", "TEXT", task.oracle_source if "oracle" in guidance else "none"),
        ("near_optimal_length", "REAL", repr(float(task.optimal_length))),
        ("near_optimal_tolerance", "REAL", repr(float(cfg.tolerance))),
        ("step_size", "REAL", repr(float(cfg.range_cells * task.grid.resolution))),
        ("inference_time", "REAL", repr(inference)),
        ("inference_time_first", "REAL", repr(first_inference) if gm is not None else "0.0"),
        ("inference_threads", "INTEGER", str(int(cfg.inference_threads))),
    ]
    if len(cfg.biases) == 1:
        params.insert(0, ("bias_factor", "REAL", repr(float(cfg.biases[0]))))
    else:
        params.insert(0, ("bias_factor", "TEXT", ",".join(f"{b:g}" for b in cfg.biases)))
    for name, typ, value in params:
        bench.addExperimentParameter(name, typ, value)
    rec = _Recorder(task, cfg, ss, specs, guidance, inference, rec_dir, tick or (lambda: None))
    bench.setPreRunEvent(L.ot.PreSetupEvent(rec.pre))
    bench.setPostRunEvent(L.ot.PostSetupEvent(rec.post))
    req = L.ot.Benchmark.Request()
    req.maxTime = float(cfg.time)
    req.maxMem = float(cfg.max_mem)
    req.runCount = int(cfg.runs)
    req.timeBetweenUpdates = float(cfg.update_interval)
    req.displayProgress = False
    req.saveConsoleOutput = False
    # No path simplification: it is not part of what is compared (raw planner output is), and it
    # would add its time to every run.
    req.simplify = False
    bench.benchmark(req)
    rec.settle()
    # runs OMPL dropped (see _Recorder.settle), so that readers can count them as failures
    bench.addExperimentParameter(
        "lost_runs", "TEXT", ",".join(f"{k}:{v}" for k, v in sorted(rec.lost.items())) or "none"
    )
    log = out_dir / "logs" / f"{task.name}.log"
    tmp = _atomic_path(log)
    bench.saveResultsToFile(str(tmp))
    os.replace(tmp, log)
    return TaskResult(
        task=task.name,
        log=str(log),
        model=model_name,
        model_note=note,
        inference_time=inference,
        optimal_length=float(task.optimal_length),
        recordings=rec.recordings,
        wall_time=time.perf_counter() - t_start,
    )


# ------------------------------------------------------------------ process pool
_QUEUE = None


def _init_worker(q, threads: int) -> None:
    global _QUEUE
    _QUEUE = q
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)


def _tick(n: int = 1) -> None:
    if _QUEUE is not None:
        _QUEUE.put(n)


class WorkerError(RuntimeError):
    """A task's worker process failed; the message holds its traceback."""


def _worker(args) -> TaskResult:
    task, cfg, out_dir, index = args
    try:
        return run_task(task, cfg, out_dir, index, _tick)
    except L.LwplanError:
        raise
    except Exception as exc:  # OMPL's Boost.Python errors cannot be pickled back
        import traceback

        raise WorkerError(
            f"task {task.name}: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"
        ) from None


def runs_per_task(cfg: BenchConfig, task: Task, have_model: bool) -> int:
    """Runs one task makes (for progress bars)."""
    return cfg.runs * len(planner_specs(cfg, have_model, cfg.oracle and task.oracle is not None))


def _advance(bar, n: int) -> None:
    bar.update(n)


def run_all(
    tasks: Sequence[Task],
    cfg: BenchConfig,
    out_dir: str | Path,
    workers: int = 1,
    progress: bool = True,
    skip: set[str] | None = None,
) -> list[TaskResult]:
    """Run every task in its own fresh (spawned) process, ``workers`` at a time.

    Args:
        tasks: the suite.
        cfg: the configuration.
        out_dir: output folder.
        workers: parallel processes (>= 1).
        progress: show a tqdm progress bar on stderr (one step per run).
        skip: names of tasks whose logs are already there (resumed folders).

    Returns:
        One :class:`TaskResult` per task that ran, in the suite's order.
    """
    from tqdm import tqdm

    skip = skip or set()
    todo = [(t, cfg, str(out_dir), i) for i, t in enumerate(tasks) if t.name not in skip]
    if not todo:
        return []
    total = sum(runs_per_task(cfg, t[0], cfg.model != "off") for t in todo)
    ctx = mp.get_context("spawn")
    manager = ctx.Manager()
    q = manager.Queue()
    bar = tqdm(
        total=total,
        unit="run",
        desc="benchmark",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    results: list[TaskResult] = []
    try:
        with ctx.Pool(
            processes=max(1, workers),
            initializer=_init_worker,
            initargs=(q, cfg.inference_threads),
            maxtasksperchild=1,
        ) as pool:
            pending = pool.map_async(_worker, todo, chunksize=1)
            while True:
                try:
                    _advance(bar, q.get(timeout=0.2))
                except queue_mod.Empty:
                    if pending.ready():
                        break
            while True:
                try:
                    _advance(bar, q.get_nowait())
                except queue_mod.Empty:
                    break
            results = pending.get()
    finally:
        bar.close()
        manager.shutdown()
    return results
