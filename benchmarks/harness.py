"""OMPL Benchmark runs: one ``ompl.tools.Benchmark`` experiment (one ``.log``) per task.

For each task the experiment holds, for every planner P of the configuration:

* ``P`` -- unguided. RRT, RRT* and PRM sample through the project's Python hybrid sampler at
  bias 0 (uniform over the map, counted, same per-sample overhead as the guided planners).
  Informed RRT* keeps OMPL's own direct informed sampler (C++): it is the strongest unguided
  baseline; its "samples drawn" is its iteration count (which includes the ~5 % goal-biased
  iterations that draw no sample).
* ``Guided-P`` -- guided by the default network when the installed lwplan_ompl has one, its
  map repaired to join start and goal (``repair=True``; ``BenchConfig.repair``) and made by
  overlapped inference: each run starts planning at once with uniform sampling while
  ``GuidanceMap.from_model_async`` runs, and the samplers switch to the map when it is ready
  (nothing is added to the run's times; ``guidance ready time`` says when it came). With
  ``overlap=False`` ("infer first") the map is made once per task before the runs and its
  inference time is added to every time figure.
* ``GuidedRaw-P`` -- the same, with the network's raw map (no repair), so that the network's
  own quality stays visible (only when repair is on).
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
the guidance map cost to make: forward pass incl. resizing plus repair), ``inference added REAL``
(what was added to this run's times: the inference time in infer-first mode, else 0),
``guidance ready time REAL`` (overlapped: seconds from the run's start until the map was ready;
empty if it came after the run ended), ``guidance repaired BOOLEAN``,
``time incl inference REAL``, plus ``success BOOLEAN`` (exact solution), ``bias factor REAL``,
``time to near optimal REAL`` and ``time to near optimal incl inference REAL`` (first time the
best cost is within ``tolerance`` (1.05) of the near-optimal length; empty if never),
``cost trace STRING`` (every improved solution as ``time:cost`` pairs joined by commas, from
OMPL's intermediate-solution callback; empty for planners that do not call it, AIT* in 1.7.0,
whose trace the summary takes from OMPL's progress samples instead).
Times are seconds, lengths metres. Experiment parameters: ``bias_factor``, ``model``,
``map_name``, ``family``, ``suite``, ``task``, ``range_setting``, ``space``, ``reference``
("grid": the near-optimal length; "best": the best cost any planner found, for SE(2), Dubins and
Reeds-Shepp tasks), ``oracle``, ``near_optimal_length``, ``near_optimal_tolerance``,
``step_size`` (metres; OMPL's self-configured range in the default setting), ``time_limit``,
``guidance_mode`` ("overlapped" or "infer-first"), ``repair`` ("on"/"off"), ``inference_time`` (a warm forward pass), ``inference_time_first`` (the
process's first, cold pass, not counted), ``lost_runs`` (runs OMPL dropped from the log, by planner:
``PRM:1,...`` or ``none``; the summary counts them as failures).

Every task runs in a fresh process: OMPL's global seed (``ou.RNG.setSeed``) can only be set
before its first random number, so a fresh process per task makes each task's results depend
on its seed only, whether tasks run one after another or in parallel.
"""

from __future__ import annotations

import atexit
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
from lwplan_ompl.planners import RANGED

ORACLE_PREFIX = "Oracle-"
GUIDED_PREFIX = "Guided-"
GUIDEDRAW_PREFIX = "GuidedRaw-"
#: Row kinds guided by the network (the others: "unguided", "oracle").
NETWORK_KINDS = ("guided", "guidedraw")
#: Planners run unguided only, and why (measured on the quick suite's junction task, whose
#: optimal path is the straight segment: guided AIT* kept drawing inside OMPL's
#: RejectionInfSampler, 0.5-4 million draws in 18-50 s for a 0.5 s limit, because AIT* adds
#: samples without checking the termination condition and a near-optimal informed set is a
#: near-zero share of where the guided sampler draws; BIT*, ABIT* and EIT* stop once their
#: solution meets the lower bound).
UNGUIDED_ONLY = {
    "AITstar": "guided AIT* can loop in OMPL's RejectionInfSampler past its time limit",
}
#: Planners that sample an informed set through OMPL's rejection sampler when guided.
INFORMED = ("InformedRRTstar", "BITstar", "ABITstar", "AITstar", "EITstar")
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
        repair: Guided-* rows use the repaired (connected) network map
            (``GuidanceMap.from_model(..., repair=True)``); False: the raw one.
        overlap: Guided-* rows start planning at once with uniform sampling while the network
            runs in a thread (``GuidanceMap.from_model_async``), nothing added to their times;
            False ("infer first"): the finished map is used from the start and its inference
            time is added to every time figure.
        raw: add GuidedRaw-* rows (the raw network map, no repair) when ``repair`` is on, so
            the network's own quality stays visible.
        tolerance: "near optimal" means within this factor of the near-optimal length.
        ranges: range settings, each "default" (OMPL's self-configured range), "paper"
            (2 cells) or a number of cells; the first is the primary one (pictures).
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
    repair: bool = True
    overlap: bool = True
    raw: bool = True
    tolerance: float = 1.05
    ranges: tuple[str, ...] = ("default", "paper")
    pictures: int = 2
    update_interval: float = 0.02
    max_mem: float = 4096.0
    inference_threads: int = 1

    def to_json(self) -> dict:
        """A JSON-ready dict."""
        d = asdict(self)
        d["planners"] = list(self.planners)
        d["biases"] = list(self.biases)
        d["ranges"] = list(self.ranges)
        return d


#: Named range settings -> cells (None: OMPL's self-configuration).
RANGE_SETTINGS: dict[str, float | None] = {"default": None, "paper": 2.0}
#: Unguided planners that draw through the project's bias-0 sampler (the others keep OMPL's).
COUNTED_UNGUIDED = ("RRT", "RRTstar", "PRM")


def range_cells_of(setting: str) -> float | None:
    """'default' -> None, 'paper' -> 2.0, '4' -> 4.0.

    Raises:
        LwplanError: neither a named setting nor a positive number of cells.
    """
    if setting in RANGE_SETTINGS:
        return RANGE_SETTINGS[setting]
    try:
        v = float(setting)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise L.LwplanError(
            f"range setting {setting!r}: use 'default', 'paper' or a number of cells > 0"
        )
    return v


def job_name(task: Task, setting: str) -> str:
    """Experiment and log name of a task at a range setting: ``rooms-0@default``."""
    return f"{task.name}@{setting}"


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


def planner_specs(
    cfg: BenchConfig, have_model: bool, have_oracle: bool, setting: str = "default"
) -> list[PlannerSpec]:
    """The planner rows of one experiment, in the order they run (at a non-default range
    setting only the planners with a step size)."""
    multi = len(cfg.biases) > 1
    specs = []
    for canon in cfg.planners:
        if setting != "default" and canon not in RANGED:
            continue
        specs.append(PlannerSpec(canon, canon, "unguided", 0.0))
        if canon in UNGUIDED_ONLY:
            continue
        for kind, prefix, ok in (
            ("guided", GUIDED_PREFIX, have_model),
            ("guidedraw", GUIDEDRAW_PREFIX, have_model and raw_rows(cfg)),
            ("oracle", ORACLE_PREFIX, have_oracle),
        ):
            if not ok:
                continue
            for b in cfg.biases:
                name = f"{prefix}{canon}" + (f"-b{b:g}" if multi else "")
                specs.append(PlannerSpec(name, canon, kind, float(b)))
    return specs


def raw_rows(cfg: BenchConfig) -> bool:
    """Whether the configuration has GuidedRaw-* rows (only beside repaired Guided-* ones)."""
    return cfg.raw and cfg.repair


def model_kwargs(cfg: BenchConfig) -> dict:
    """``GuidanceMap.from_model`` keyword arguments of a configuration's model."""
    kw: dict = {"backend": cfg.backend}
    if cfg.model not in ("default", "off"):
        kw["checkpoint"] = cfg.model
    return kw


def model_guidance(
    task: Task, mode: str = "default", backend: str = "auto", repair: bool = True
) -> tuple[L.GuidanceMap | None, str]:
    """The network's guidance for a task.

    Uses ``lwplan_ompl.GuidanceMap.from_model(grid, start, goal[, checkpoint=...])``, which
    resizes maps larger than the network's input itself; a ``LwplanError`` from it (e.g. no
    model shipped) means no model.

    Args:
        task: the task.
        mode: "default" (the shipped model), a checkpoint path, or "off".
        backend: "auto", "onnx" or "torch".
        repair: make the map join start and goal (``from_model(..., repair=...)``).

    Returns:
        (guidance or None, a note on why there is none).
    """
    if mode == "off":
        return None, "model disabled"
    if not hasattr(L.GuidanceMap, "from_model"):
        return None, "lwplan_ompl has no GuidanceMap.from_model (no network support)"
    try:
        if mode == "default":
            gm = L.GuidanceMap.from_model(
                task.grid, task.start, task.goal, backend=backend, repair=repair
            )
        else:
            gm = L.GuidanceMap.from_model(
                task.grid, task.start, task.goal, checkpoint=mode, backend=backend, repair=repair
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
        inference: dict[str, float],
        rec_dir: Path | None,
        tick: Callable[[], None],
        setting: str = "default",
    ) -> None:
        self.task, self.cfg, self.ss = task, cfg, ss
        self.setting = setting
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
        self.near = cfg.tolerance * task.optimal_length if task.reference == "grid" else -1.0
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
        future = None
        seed = _seed_of(self.cfg.seed, self.task.name, name, k)
        # the guided BIT* family needs its own objective; every other run OMPL's path length
        self.objective = L.set_objective(self.ss, spec.canon, spec.kind != "unguided")
        if spec.kind == "unguided":
            if spec.canon in COUNTED_UNGUIDED:
                stats = L.use_guidance(
                    self.ss, self.uniform, 0.0, seed=seed, record=record, repair=False
                )
        else:
            # planners that sample an informed set through OMPL's rejection sampler: the
            # uniform share goes inside the ellipse, guided draws outside it are dropped
            informed = planner if spec.canon in INFORMED else None
            source = self.guidance[spec.kind]
            if spec.kind in NETWORK_KINDS and self.cfg.overlap:
                # overlapped inference: planning starts now with uniform sampling, the
                # samplers switch to the map when it is ready
                future = L.GuidanceMap.from_model_async(
                    self.task.grid,
                    self.task.start,
                    self.task.goal,
                    repair=spec.kind == "guided" and self.cfg.repair,
                    **model_kwargs(self.cfg),
                )
                source = future
            stats = L.use_guidance(
                self.ss,
                source,
                spec.bias,
                seed=seed,
                record=record,
                repair=False,  # the maps are made repaired (Guided-*) or raw already
                informed=informed,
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
            "trace": [],
            "future": future,
            "t0": time.perf_counter(),
        }

    def _samples_now(self) -> int | None:
        c = self.cur
        if c["stats"] is not None:
            return int(c["stats"].samples)
        count = getattr(c["planner"], "numIterations", None)  # BIT* family: none
        return None if count is None else int(count())

    def _on_solution(self, planner, states, cost) -> None:
        # Called from OMPL's planner thread: an exception escaping here aborts the process
        # ("terminate called without an active exception"), so none may.
        try:
            self._record_solution(cost)
        except Exception as exc:  # pragma: no cover - kept for the post-run event to report
            self.cur["error"] = f"{type(exc).__name__}: {exc}"

    def _record_solution(self, cost) -> None:
        c = self.cur
        t = time.perf_counter() - c["t0"]
        v = float(cost.value())
        c["trace"].append((t, v))
        if c["first"] is None:
            c["first"] = (t, self._samples_now(), v)
        if c["near"] is None and v <= self.near:
            c["near"] = t

    def post(self, planner, run) -> None:
        c = self.cur
        if c.get("error"):
            raise RuntimeError(f"intermediate-solution callback failed: {c['error']}")
        spec: PlannerSpec = c["spec"]
        props = {e.key(): e.data() for e in run}
        status = int(float(props.get("status ENUM", "-1") or -1))
        success = status == EXACT_SOLUTION
        run_time = float(props.get("time REAL", "nan") or "nan")
        length = float(props.get("solution length REAL", "nan") or "nan") if success else math.nan
        if c["stats"] is not None:
            samples, guided = int(c["stats"].samples), int(c["stats"].guided_samples)
        else:
            it = props.get("iterations INTEGER", "")
            samples = int(float(it)) if it not in ("", None) else None
            guided = 0
        if c["first_stop"] or c["first"] is None:
            first = (run_time, samples, length) if success else (math.nan, None, math.nan)
        else:
            first = c["first"]
        near = c["near"]
        if near is None and success and c["first_stop"] and length <= self.near:
            near = run_time
        made, ready, repaired, used = self._guidance_facts(spec, run_time)
        inf_t = made if spec.kind in NETWORK_KINDS and not self.cfg.overlap else 0.0
        vals = {
            "samples drawn INTEGER": samples,
            "guided samples INTEGER": guided,
            "first solution samples INTEGER": first[1],
            "first solution time REAL": first[0],
            "first solution length REAL": first[2],
            "inference time REAL": made,
            "inference added REAL": inf_t,
            "guidance ready time REAL": ready,
            "guidance repaired BOOLEAN": repaired,
            "time incl inference REAL": run_time + inf_t,
            "success BOOLEAN": success,
            "bias factor REAL": spec.bias,
            "time to near optimal REAL": near,
            "time to near optimal incl inference REAL": None if near is None else near + inf_t,
        }
        trace = c["trace"] if not c["first_stop"] else []
        if c["first_stop"] and success:
            trace = [(run_time, length)]
        run["cost trace STRING"] = ",".join(f"{t:.6g}:{v:.8g}" for t, v in trace)
        for k, v in vals.items():
            run[k] = _fmt(v)
        if c["record"]:
            self._save_recording(planner, spec, success, first[1], used)
        self.run_index[spec.name] = self.run_index.get(spec.name, 0) + 1
        c["posted"] = True
        self.tick()

    def _guidance_facts(self, spec: PlannerSpec, run_time: float):
        """(seconds the map took to make incl. repair, seconds from the run's start until it
        was ready or None, whether it was repaired, the map) of the current run."""
        if spec.kind == "unguided":
            return 0.0, None, False, None
        fut = self.cur.get("future")
        if fut is None:
            gm = self.guidance[spec.kind]
            made = self.inference.get(spec.kind, 0.0)
            return made, (0.0 if made == 0.0 else None), bool(gm.info.repaired), gm
        # wait for a late map outside the timed run, so that it does not slow the next one
        try:
            gm = fut.result(timeout=120.0)
        except Exception as exc:  # noqa: BLE001 - reported as a failed task
            raise RuntimeError(f"overlapped inference failed: {exc}") from None
        ready = fut.ready_at - self.cur["t0"] if fut.ready_at is not None else None
        if ready is not None and ready > run_time:
            ready = None  # arrived after the run
        return float(gm.info.inference_time_s), ready, bool(gm.info.repaired), gm

    def _save_recording(
        self,
        planner,
        spec: PlannerSpec,
        success: bool,
        first_samples: int | None,
        used: L.GuidanceMap | None = None,
    ) -> None:
        xy, guided = self.cur["stats"].points()
        edges = L.planner_graph_edges(planner, self.si)
        path = L.path_xy(self.pdef.getSolutionPath()) if success else np.zeros((0, 2))
        out = self.rec_dir / f"{job_name(self.task, self.setting)}__{spec.name}.npz"
        tmp = _atomic_path(out.with_suffix(".npz.tmp"))
        extra = {}
        if used is not None:
            extra["guidance"] = used.prob.astype(np.float16)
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
    range_cells = range_cells_of(setting)
    rec_dir = None
    if index < cfg.pictures and setting == cfg.ranges[0]:
        rec_dir = out_dir / "recordings"
        rec_dir.mkdir(parents=True, exist_ok=True)
    L.seed_everything(_seed_of(cfg.seed, task.name, setting))
    gm, note = model_guidance(task, cfg.model, cfg.backend)
    note = note if cfg.model != "off" else cfg.model_note
    first_inference = math.nan
    if gm is not None:
        # PyTorch's first forward pass in a process pays one-off set-up (kernels, thread pools):
        # seconds on a CPU. A deployed planner keeps its model warm, so the recorded inference
        # time is that of a second pass; the first one is kept as `inference_time_first`.
        first_inference = float(gm.info.inference_time_s)
        gm, note = model_guidance(task, cfg.model, cfg.backend, cfg.repair)
    guidance: dict[str, L.GuidanceMap] = {}
    inferences: dict[str, float] = {}
    inference = 0.0
    model_name = ""
    if gm is not None:
        guidance["guided"] = gm
        inference = inferences["guided"] = float(gm.info.inference_time_s)
        model_name = gm.info.source
        if raw_rows(cfg):
            raw, _ = model_guidance(task, cfg.model, cfg.backend, repair=False)
            if raw is not None:
                guidance["guidedraw"] = raw
                inferences["guidedraw"] = float(raw.info.inference_time_s)
    if cfg.oracle and task.oracle is not None:
        guidance["oracle"] = L.GuidanceMap(
            task.oracle, task.grid, info=L.InferenceInfo(source=f"oracle:{task.oracle_source}")
        )
    specs = planner_specs(cfg, "guided" in guidance, "oracle" in guidance, setting)
    if tick is not None and cfg.model != "off" and "guided" not in guidance:
        # the parent counted Guided-* runs for this task that will not happen
        tick(
            cfg.runs * len(planner_specs(cfg, True, False, setting))
            - cfg.runs * len(planner_specs(cfg, False, False, setting))
        )
    ss = L.make_setup(
        task.grid,
        task.start,
        task.goal,
        space=task.space,
        turning_radius=task.turning_radius,
        start_yaw=task.start_yaw,
        goal_yaw=task.goal_yaw,
    )
    si = ss.getSpaceInformation()
    bench = L.ot.Benchmark(ss, exp_name)
    planners = []
    for s in specs:
        p = L.make_planner(
            s.canon,
            si,
            guided=s.kind != "unguided",
            range_cells=range_cells,
            resolution=task.grid.resolution,
        )
        p.setName(s.name)
        planners.append(p)
        bench.addPlanner(p)
    params = [
        ("suite", "TEXT", cfg.suite),
        ("map_name", "TEXT", task.map_name or task.grid.name),
        ("family", "TEXT", task.family),
        ("task", "TEXT", task.name),
        ("range_setting", "TEXT", setting),
        ("space", "TEXT", task.space),
        ("reference", "TEXT", task.reference),
        ("time_limit", "REAL", repr(float(cfg.time * task.time_factor))),
        ("guidance_mode", "TEXT", "overlapped" if cfg.overlap else "infer-first"),
        ("repair", "TEXT", "on" if cfg.repair else "off"),
        ("model", "TEXT", model_name or "none"),
        ("oracle", "TEXT", task.oracle_source if "oracle" in guidance else "none"),
        ("near_optimal_length", "REAL", repr(float(task.optimal_length))),
        ("near_optimal_tolerance", "REAL", repr(float(cfg.tolerance))),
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
    rec = _Recorder(
        task, cfg, ss, specs, guidance, inferences, rec_dir, tick or (lambda: None), setting
    )
    bench.setPreRunEvent(L.ot.PreSetupEvent(rec.pre))
    bench.setPostRunEvent(L.ot.PostSetupEvent(rec.post))
    req = L.ot.Benchmark.Request()
    req.maxTime = float(cfg.time * task.time_factor)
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
    # the step size the tree planners ran with (OMPL's self-configured one in the default
    # setting; planners are set up by now)
    ranged = [p for p in planners if hasattr(p, "getRange")]
    step = float(ranged[0].getRange()) if ranged else si.getMaximumExtent() / 5.0
    bench.addExperimentParameter("step_size", "REAL", repr(step))
    # runs OMPL dropped (see _Recorder.settle), so that readers can count them as failures
    bench.addExperimentParameter(
        "lost_runs", "TEXT", ",".join(f"{k}:{v}" for k, v in sorted(rec.lost.items())) or "none"
    )
    log = out_dir / "logs" / f"{exp_name}.log"
    tmp = _atomic_path(log)
    bench.saveResultsToFile(str(tmp))
    os.replace(tmp, log)
    # Drop the planners' Python-side objects (guided objective, samplers) while the
    # interpreter is alive: AIT* otherwise keeps them until static destruction at exit, where
    # freeing them without the GIL aborts the process.
    for p in planners:
        p.clear()
    bench.clearPlanners()
    ss.clear()
    L.set_objective(ss, "RRT", False)
    del planners
    return TaskResult(
        task=exp_name,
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
    # A worker's results are sent (synchronously) before it exits. Skip the interpreter's
    # finalization: after AIT* runs with a Python objective or sampler (guided AIT*), OMPL 1.7.0
    # frees leftover Python-side objects there without the GIL and aborts the process ("Fatal
    # Python error: PyThreadState_Get"); the pool would survive it, the noise would not help.
    atexit.register(os._exit, 0)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)


def _tick(n: int = 1) -> None:
    if _QUEUE is not None:
        _QUEUE.put(n)


class WorkerError(RuntimeError):
    """A task's worker process failed; the message holds its traceback."""


def _worker(args) -> TaskResult:
    task, cfg, out_dir, index, setting = args
    try:
        return run_task(task, cfg, out_dir, index, _tick, setting)
    except L.LwplanError:
        raise
    except Exception as exc:  # OMPL's Boost.Python errors cannot be pickled back
        import traceback

        raise WorkerError(
            f"task {task.name}: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"
        ) from None


def runs_per_task(cfg: BenchConfig, task: Task, have_model: bool, setting: str = "default") -> int:
    """Runs one task makes at one range setting (for progress bars)."""
    return cfg.runs * len(
        planner_specs(cfg, have_model, cfg.oracle and task.oracle is not None, setting)
    )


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
        skip: job names (``<task>@<setting>``) whose logs are already there (resumed folders).

    Returns:
        One :class:`TaskResult` per task that ran, in the suite's order.
    """
    from tqdm import tqdm

    skip = skip or set()
    todo = [
        (t, cfg, str(out_dir), i, st)
        for st in cfg.ranges
        for i, t in enumerate(tasks)
        if job_name(t, st) not in skip and planner_specs(cfg, True, True, st)
    ]
    if not todo:
        return []
    total = sum(runs_per_task(cfg, t[0], cfg.model != "off", t[4]) for t in todo)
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
