"""The pre- and post-run events of one OMPL Benchmark experiment: which sampler and objective a
run gets, and the run properties it adds (see :mod:`benchmarks.harness` for their meaning)."""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.config import (
    EXACT_SOLUTION,
    INFORMED,
    NETWORK_KINDS,
    PICTURE_PLANNERS,
    BenchConfig,
    PlannerSpec,
    job_name,
    repair_setting,
    time_added,
)
from benchmarks.tasks import Task
from lwplan_ompl import (
    GuidanceFuture,
    GuidanceMap,
    SamplerStats,
    ob,
    path_xy,
    planner_graph_edges,
    segment_validator,
    set_objective,
    use_guidance,
)
from lwplan_ompl.planners import COUNTED_UNGUIDED
from nets.fileio import atomic_writer


def _ignore_solution(planner, states, cost) -> None:
    """An intermediate-solution callback that refers to nothing (see below)."""


def detach_solution_callback(pdef) -> None:
    """Give a ProblemDefinition an intermediate-solution callback that holds nothing.

    A Python callback that can reach the planner or the setup (a closure over the planner, a
    bound method of an object holding the setup) closes a reference cycle through C++: planner
    or setup -> problem definition -> callback -> planner or setup. Python's garbage collector
    cannot see the C++ half, so the setup, its validity tables and the planner's tree are never
    freed: about 80 MB per run on the real suite's 2048 x 2048 map (a probe: flat without the
    callback, or with one that reaches the planner through a weak reference). Call this once
    the runs that needed the callback are done.
    """
    pdef.setIntermediateSolutionCallback(ob.ReportIntermediateSolutionFn(_ignore_solution))


@dataclass
class TaskGuidance:
    """The guidance maps one task's experiment can use, made before its runs.

    Attributes:
        guided: the network's map (repaired when ``BenchConfig.repair``), or None.
        raw: the network's raw map (``GuidedRaw-*`` rows), or None.
        oracle: the task's perfect guidance (``Oracle-*`` rows), or None.
        route: the learning-free route band (``Route-*`` rows, ``GuidanceMap.route``), or None.
        first_inference: seconds of the process's first, cold forward pass (NaN: none).
        first_route: seconds of the process's first route call (imports, the grid's
            free-component labels; NaN: none); ``route.info.inference_time_s`` is the median of
            three more calls.
        note: why there is no network map (empty when there is one).
        worker: the :class:`~lwplan_ompl.worker.GuidanceWorker` that makes the overlapped
            runs' maps (None in infer-first mode and without a network); :meth:`close` stops it.
    """

    guided: GuidanceMap | None = None
    raw: GuidanceMap | None = None
    oracle: GuidanceMap | None = None
    route: GuidanceMap | None = None
    first_inference: float = math.nan
    first_route: float = math.nan
    note: str = ""
    worker: Any = None

    def close(self) -> None:
        """Stop the worker, if any."""
        if self.worker is not None:
            self.worker.close()
            self.worker = None

    @property
    def model_name(self) -> str:
        """The network's name, or "" without one."""
        return self.guided.info.source if self.guided is not None else ""

    @property
    def inference(self) -> float:
        """Seconds the (warm) network map took to make, incl. repair; 0 without one."""
        return float(self.guided.info.inference_time_s) if self.guided is not None else 0.0

    @property
    def route_time(self) -> float:
        """Seconds the route band took to make (warm calls' median); 0 without one."""
        return float(self.route.info.inference_time_s) if self.route is not None else 0.0

    def map_for(self, kind: str) -> GuidanceMap | None:
        """The map of a row kind ("guided", "guidedraw", "route" or "oracle")."""
        maps = {"guided": self.guided, "guidedraw": self.raw, "oracle": self.oracle}
        return self.route if kind == "route" else maps[kind]

    def inference_for(self, kind: str) -> float:
        """Seconds the map of a row kind took to make (0 for the oracle)."""
        gm = self.map_for(kind) if kind in (*NETWORK_KINDS, "route") else None
        return float(gm.info.inference_time_s) if gm is not None else 0.0


@dataclass
class _Run:
    """The run in progress: set by the pre-run event, completed by the post-run event.

    Attributes:
        spec: its planner row.
        stats: the project sampler's counters (None: OMPL's own sampler).
        planner: the OMPL planner.
        first_stop: the planner stops at its first solution (RRT, PRM).
        record: its samples are recorded for pictures.
        future: overlapped inference's pending map, or None.
        t0: ``time.perf_counter()`` at its start.
        first: (seconds, samples drawn, cost) of its first solution, from the callback.
        near_time: seconds until a solution within the tolerance, from the callback.
        trace: every improved solution as (seconds, cost).
        posted: its post-run event came.
        error: what went wrong in the solution callback (raised in the post-run event).
    """

    spec: PlannerSpec
    stats: SamplerStats | None
    planner: Any
    first_stop: bool
    record: bool
    future: GuidanceFuture | None
    t0: float
    first: tuple[float, int | None, float] | None = None
    near_time: float | None = None
    trace: list[tuple[float, float]] = field(default_factory=list)
    posted: bool = False
    error: str = ""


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


class _Recorder:
    """State shared by the pre- and post-run events of one experiment."""

    def __init__(
        self,
        task: Task,
        cfg: BenchConfig,
        ss,
        specs: list[PlannerSpec],
        guidance: TaskGuidance,
        rec_dir: Path | None,
        tick: Callable[[], None],
        setting: str = "default",
    ) -> None:
        self.task, self.cfg, self.ss = task, cfg, ss
        self.setting = setting
        self.by_name = {s.name: s for s in specs}
        self.guidance = guidance
        self.uniform = GuidanceMap.uniform(task.grid)
        self.rec_dir = rec_dir
        self.tick = tick
        self.pdef = ss.getProblemDefinition()
        self.objective = self.pdef.getOptimizationObjective()
        self.si = ss.getSpaceInformation()
        # our segment validator: OMPL's own "valid segment fraction" stays 0 with it (its
        # counters cannot be updated from Python), so the fraction is our own run property
        self.motion_validator = segment_validator(self.si)
        self.run_index: dict[str, int] = {}
        # cost (metres) that counts as near optimal; -1: judged later, from the best cost
        self.near_cost = cfg.tolerance * task.optimal_length if task.reference == "grid" else -1.0
        self.recordings: list[str] = []
        self.lost: dict[str, int] = {}
        self.cur: _Run | None = None
        self._callback = ob.ReportIntermediateSolutionFn(self._on_solution)

    # -- events -------------------------------------------------------------------
    def settle(self) -> None:
        """Account for a run whose post-run event never came: OMPL 1.7.0's Benchmark drops a
        run when extracting its results throws (seen with PRM timing out on a large map:
        "There was an error in the extraction of planner results ... No solution path")."""
        c = self.cur
        if c is not None and not c.posted:
            name = c.spec.name
            self.run_index[name] = self.run_index.get(name, 0) + 1
            self.lost[name] = self.lost.get(name, 0) + 1
            c.posted = True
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
        self.objective = set_objective(self.ss, spec.canon, spec.kind != "unguided")
        if spec.kind == "unguided":
            if spec.canon in COUNTED_UNGUIDED:
                stats = use_guidance(
                    self.ss, self.uniform, 0.0, seed=seed, record=record, repair=False
                )
        else:
            # planners that sample an informed set through OMPL's rejection sampler: the
            # uniform share goes inside the ellipse, guided draws outside it are dropped
            informed = planner if spec.canon in INFORMED else None
            source = self.guidance.map_for(spec.kind)
            if spec.kind in NETWORK_KINDS and self.guidance.worker is not None:
                # overlapped inference in the worker process: planning starts now with uniform
                # sampling; the samplers take the route band (Guided-*) and then the network's
                # map over when each is ready
                future = self.guidance.worker.submit(
                    self.task.grid,
                    self.task.start,
                    self.task.goal,
                    repair=spec.kind == "guided" and repair_setting(self.cfg),
                    route_first=spec.kind == "guided",
                    **({"tta": True} if self.cfg.tta else {}),
                )
                source = future
            stats = use_guidance(
                self.ss,
                source,
                spec.bias,
                seed=seed,
                record=record,
                repair=False,  # the maps are made repaired (Guided-*) or raw already
                informed=informed,
                planner=planner,  # guided Informed RRT*: its radius shrinks with the informed set
                density_radius=self.cfg.density_radius,
            )
        first_stop = spec.canon in ("RRT", "PRM")
        self.objective.setCostThreshold(ob.Cost(math.inf if spec.canon == "PRM" else 0.0))
        self.pdef.setIntermediateSolutionCallback(self._callback)
        if self.motion_validator is not None:
            self.motion_validator.reset_counts()
        self.cur = _Run(spec, stats, planner, first_stop, record, future, time.perf_counter())

    def _samples_now(self) -> int | None:
        c = self.cur
        if c.stats is not None:
            return int(c.stats.samples)
        count = getattr(c.planner, "numIterations", None)  # BIT* family: none
        return None if count is None else int(count())

    def _on_solution(self, planner, states, cost) -> None:
        # Called from OMPL's planner thread: an exception escaping here aborts the process
        # ("terminate called without an active exception"), so none may.
        try:
            self._record_solution(cost)
        except Exception as exc:  # pragma: no cover - kept for the post-run event to report
            self.cur.error = f"{type(exc).__name__}: {exc}"

    def _record_solution(self, cost) -> None:
        c = self.cur
        t = time.perf_counter() - c.t0
        v = float(cost.value())
        c.trace.append((t, v))
        if c.first is None:
            c.first = (t, self._samples_now(), v)
        if c.near_time is None and v <= self.near_cost:
            c.near_time = t

    def post(self, planner, run) -> None:
        c = self.cur
        if c.error:
            raise RuntimeError(f"intermediate-solution callback failed: {c.error}")
        spec = c.spec
        props = {e.key(): e.data() for e in run}
        status = int(float(props.get("status ENUM", "-1") or -1))
        success = status == EXACT_SOLUTION
        run_time = float(props.get("time REAL", "nan") or "nan")
        length = float(props.get("solution length REAL", "nan") or "nan") if success else math.nan
        if c.stats is not None:
            samples, guided = int(c.stats.samples), int(c.stats.guided_samples)
        else:
            it = props.get("iterations INTEGER", "")
            samples = int(float(it)) if it not in ("", None) else None
            guided = 0
        if c.first_stop or c.first is None:
            first = (run_time, samples, length) if success else (math.nan, None, math.nan)
        else:
            first = c.first
        near = c.near_time
        if near is None and success and c.first_stop and length <= self.near_cost:
            near = run_time
        made, ready, repaired, used = self._guidance_facts(spec, run_time)
        inf_t = made if time_added(spec.kind, self.cfg) else 0.0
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
            "segment valid fraction REAL": (
                None if self.motion_validator is None else self.motion_validator.valid_fraction()
            ),
            # what the run ended with (RRT* family, BIT*, ABIT*, AIT*: the rewire tuner may
            # have changed OMPL's factor during the run); empty for planners without one
            "rewire factor REAL": (
                float(planner.getRewireFactor()) if hasattr(planner, "getRewireFactor") else None
            ),
        }
        trace = c.trace if not c.first_stop else []
        if c.first_stop and success:
            trace = [(run_time, length)]
        run["cost trace STRING"] = ",".join(f"{t:.6g}:{v:.8g}" for t, v in trace)
        for k, v in vals.items():
            run[k] = _fmt(v)
        if c.record:
            self._save_recording(planner, spec, success, first[1], used)
        self.run_index[spec.name] = self.run_index.get(spec.name, 0) + 1
        c.posted = True
        self.tick()

    def _guidance_facts(self, spec: PlannerSpec, run_time: float):
        """(seconds the map took to make incl. repair, seconds from the run's start until it
        was ready or None, whether it was repaired, the map) of the current run."""
        if spec.kind == "unguided":
            return 0.0, None, False, None
        fut = self.cur.future
        if fut is None:
            gm = self.guidance.map_for(spec.kind)
            made = self.guidance.inference_for(spec.kind)
            return made, (0.0 if made == 0.0 else None), bool(gm.info.repaired), gm
        # wait for a late map outside the timed run, so that it does not slow the next one
        try:
            gm = fut.result(timeout=120.0)
        except Exception as exc:  # noqa: BLE001 - reported as a failed task
            raise RuntimeError(f"overlapped inference failed: {exc}") from None
        # inference starts just before the run's clock (the sampler is set up in between), so a
        # small map can be ready before the run starts: it was in use from the start, 0 s
        ready = max(0.0, fut.ready_at - self.cur.t0) if fut.ready_at is not None else None
        if ready is not None and ready > run_time:
            ready = None  # arrived after the run
        return float(gm.info.inference_time_s), ready, bool(gm.info.repaired), gm

    def _save_recording(
        self,
        planner,
        spec: PlannerSpec,
        success: bool,
        first_samples: int | None,
        used: GuidanceMap | None = None,
    ) -> None:
        xy, guided = self.cur.stats.points()
        edges = planner_graph_edges(planner, self.si)
        path = path_xy(self.pdef.getSolutionPath()) if success else np.zeros((0, 2))
        out = self.rec_dir / f"{job_name(self.task, self.setting)}__{spec.name}.npz"
        extra = {}
        if used is not None:
            extra["guidance"] = used.prob.astype(np.float16)
        with atomic_writer(out) as f:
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
        self.recordings.append(str(out))
