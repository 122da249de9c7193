"""What one benchmark run does: configuration, range settings, planner rows (see
:mod:`benchmarks.harness` for what the rows and run properties mean)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from benchmarks.tasks import Task
from lwplan_ompl import INFORMED_PLANNERS, PLANNERS, LwplanError, RepairConfig
from lwplan_ompl.planners import GUIDED_PREFIX, RANGED

#: Row-name prefixes (``Guided-`` is the plugin's own, :func:`lwplan_ompl.planner_label`).
ORACLE_PREFIX = "Oracle-"
GUIDEDRAW_PREFIX = "GuidedRaw-"
#: Rows guided by the learning-free route band (``GuidanceMap.route``).
ROUTE_PREFIX = "Route-"
#: Row kinds guided by the network (the others: "unguided", "route", "oracle").
NETWORK_KINDS = ("guided", "guidedraw")
#: Every row kind, in table order.
ROW_KINDS = ("unguided", "guided", "guidedraw", "route", "oracle")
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
INFORMED = INFORMED_PLANNERS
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
        density_radius: the guided rows' planners with a rewiring radius (RRT*, Informed
            RRT*, BIT*, ABIT*) size it for the density of the guided samples
            (``use_guidance(..., density_radius=True)``, the default there too); False
            (``--no-density-radius``): OMPL's radius (the informed-set one for the informed
            planners).
        tta: the Guided-* maps average the network's maps of each task's symmetric views
            (``GuidanceMap.from_model(..., tta=True)``; recorded only when on).
        route: add the Route-* rows, guided by the learning-free route band
            (``GuidanceMap.route``, made once per task; its set-up time is added to every time
            figure of those rows). Recorded only when on: a folder whose configuration lacks
            it was run without Route-* rows and resumes with ``--no-route``.
        taut_band: the repaired maps' route band follows the route pulled taut
            (``RepairConfig(taut=True)``, the default there too); False (``--no-taut-band``):
            along the 8-connected grid route (for comparison).
    """

    suite: str = "quick"
    planners: tuple[str, ...] = PLANNERS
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
    density_radius: bool = True
    taut_band: bool = True
    tta: bool = False
    route: bool = True

    def to_json(self) -> dict:
        """A JSON-ready dict (``density_radius``, ``taut_band``, ``tta`` and ``route`` only when
        on: a folder whose configuration lacks one was run without it, as every run before the
        option existed was, and such runs still resume with ``--no-density-radius`` /
        ``--no-taut-band`` / no ``--tta`` / ``--no-route``)."""
        d = asdict(self)
        for key in ("density_radius", "taut_band", "tta", "route"):
            if not d[key]:
                del d[key]
        d["planners"] = list(self.planners)
        d["biases"] = list(self.biases)
        d["ranges"] = list(self.ranges)
        return d


#: Named range settings -> cells (None: OMPL's self-configuration).
RANGE_SETTINGS: dict[str, float | None] = {"default": None, "paper": 2.0}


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
        raise LwplanError(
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
    kind: str  # one of ROW_KINDS
    bias: float


#: Planners a space cannot take (``make_planner`` refuses them there): PRM's undirected roadmap
#: drives an edge both ways, and a Dubins curve driven backwards is another, unchecked curve.
NOT_ON_SPACE = {"dubins": frozenset({"PRM"})}


def planner_specs(
    cfg: BenchConfig,
    have_model: bool,
    have_oracle: bool,
    setting: str = "default",
    space: str = "realvector",
) -> list[PlannerSpec]:
    """The planner rows of one experiment, in the order they run (at a non-default range
    setting only the planners with a step size; Route-* rows when ``cfg.route``; on ``space``,
    none of the planners it cannot take, :data:`NOT_ON_SPACE`)."""
    multi = len(cfg.biases) > 1
    specs = []
    left_out = NOT_ON_SPACE.get(space, frozenset())
    for canon in cfg.planners:
        if (setting != "default" and canon not in RANGED) or canon in left_out:
            continue
        specs.append(PlannerSpec(canon, canon, "unguided", 0.0))
        if canon in UNGUIDED_ONLY:
            continue
        for kind, prefix, ok in (
            ("guided", GUIDED_PREFIX, have_model),
            ("guidedraw", GUIDEDRAW_PREFIX, have_model and raw_rows(cfg)),
            ("route", ROUTE_PREFIX, cfg.route),
            ("oracle", ORACLE_PREFIX, have_oracle),
        ):
            if not ok:
                continue
            for b in cfg.biases:
                name = f"{prefix}{canon}" + (f"-b{b:g}" if multi else "")
                specs.append(PlannerSpec(name, canon, kind, float(b)))
    return specs


def time_added(kind: str, cfg: BenchConfig) -> bool:
    """Whether a row kind's guidance time is added to its runs' time figures: the route band's
    always (made before the run), the network's in infer-first mode (overlapped inference runs
    inside the run's clock instead), the oracle's never (it stands for perfect guidance)."""
    return kind == "route" or (kind in NETWORK_KINDS and not cfg.overlap)


def raw_rows(cfg: BenchConfig) -> bool:
    """Whether the configuration has GuidedRaw-* rows (only beside repaired Guided-* ones)."""
    return cfg.raw and cfg.repair


def model_kwargs(cfg: BenchConfig) -> dict:
    """``GuidanceMap.from_model`` keyword arguments of a configuration's model."""
    kw: dict = {"backend": cfg.backend}
    if cfg.tta:
        kw["tta"] = True
    if cfg.model not in ("default", "off"):
        kw["checkpoint"] = cfg.model
    return kw


def repair_setting(cfg: BenchConfig) -> bool | RepairConfig:
    """What the Guided-* rows pass as ``repair`` (``GuidanceMap.from_model``): False, True (the
    default repair) or the grid-band :class:`~lwplan_ompl.RepairConfig`."""
    if not cfg.repair:
        return False
    return True if cfg.taut_band else RepairConfig(taut=False)
