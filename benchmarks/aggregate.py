"""Per-task aggregation of benchmark runs: what a user reads per map, and the headline figures.

Rules:

* Each run's figures come from :func:`benchmarks.summary.run_figures`; a run that never gets
  within the tolerance of the reference length has ``near_time = inf`` (never), not a missing
  value. A failed run's first-solution time and samples are ``inf`` too.
* Per task, planner and range setting: the median over runs (``inf`` when fewer than half of
  the runs got there) and the success rate.
* Per-task ratio of medians, guided / unguided: ``a / b`` when both are finite; ``inf``
  ("never") when only the guided planner never got there; ``0`` when only the unguided one
  never did; undefined (left out of the median, counted as ``both never``) when neither did.
* Headline: the median over tasks of the per-task ratios (each task counts once), the worst
  task (largest ratio, ``inf`` first) and, beside them, the pooled ratio (medians over all runs
  of all tasks).
* Against the strongest unguided planners: per task, the best (smallest) per-task median of
  :data:`BASELINES` (Informed RRT*, BIT*, AIT*, EIT*, those that ran) is the reference of every
  guided planner's time to near optimal incl. inference.
* Against the learning-free route band: per task, the best per-task median of the Route-*
  rows (``GuidanceMap.route``, set-up time included) is the reference of every network-guided
  (and oracle) row, the same way.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

#: The unguided planners a user would pick instead (time to near optimal).
BASELINES = ("InformedRRTstar", "BITstar", "AITstar", "EITstar")
#: Figures compared per task: (key, label).
TASK_FIGURES = (
    ("near_time", "time to near-opt incl. inference"),
    ("first_time", "first-solution time incl. inference"),
    ("first_samples", "first-solution samples"),
    ("final_length", "final length / reference"),
)


def median_inf(values: list[float]) -> float:
    """Median of values that may hold ``inf`` (NaN dropped; NaN if nothing is left).

    With an even count the two middle values are averaged unless one is ``inf`` (then the
    median is ``inf``): fewer than half of the runs reaching a goal gives ``inf``.
    """
    a = np.sort(np.array([v for v in values if not math.isnan(v)], dtype=float))
    if a.size == 0:
        return math.nan
    k = (a.size - 1) / 2.0
    lo, hi = a[int(math.floor(k))], a[int(math.ceil(k))]
    if math.isinf(lo) or math.isinf(hi):
        return math.inf
    return float((lo + hi) / 2.0)


def ratio_inf(a: float, b: float) -> float:
    """Guided / unguided with the 'never' rules of the module docstring (NaN: undefined)."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if math.isinf(a) and math.isinf(b):
        return math.nan
    if math.isinf(a):
        return math.inf
    if math.isinf(b):
        return 0.0
    if b <= 0:
        return math.nan if a > 0 else 1.0
    return a / b


@dataclass
class Headline:
    """One aggregated comparison over tasks.

    Attributes:
        median: median over tasks of the per-task ratios (NaN: no task defined one).
        worst_task: the task with the largest ratio ("" if none).
        worst: that ratio.
        tasks: tasks with a defined ratio.
        both_never: tasks where neither side got there.
        per_task: task -> ratio (NaN: undefined).
        pooled: ratio of the medians over all runs (NaN where not computed).
    """

    median: float
    worst_task: str
    worst: float
    tasks: int
    both_never: int
    per_task: dict[str, float]
    pooled: float = math.nan

    def to_json(self) -> dict:
        """A JSON-ready dict (inf as "inf", NaN as None)."""
        return {
            "median_over_tasks": json_safe(self.median),
            "worst_task": self.worst_task,
            "worst": json_safe(self.worst),
            "tasks": self.tasks,
            "both_never": self.both_never,
            "pooled": json_safe(self.pooled),
            "per_task": {k: json_safe(v) for k, v in self.per_task.items()},
        }


def json_safe(obj):
    """``obj`` with every float JSON can hold: NaN -> None, +-inf -> ``"inf"`` / ``"-inf"``
    (never, in the benchmarks' terms), through dicts, lists and tuples (as lists). The one
    home of this rule for every benchmark result file."""
    if isinstance(obj, float):
        if math.isnan(obj):
            return None
        return obj if math.isfinite(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def headline(per_task: dict[str, float], pooled: float = math.nan) -> Headline:
    """Median over tasks and worst task of per-task ratios (NaN ratios are 'both never')."""
    defined = {k: v for k, v in per_task.items() if not math.isnan(v)}
    if not defined:
        return Headline(math.nan, "", math.nan, 0, len(per_task), dict(per_task), pooled)
    worst_task = max(defined, key=lambda k: (defined[k], k))
    return Headline(
        median_inf(list(defined.values())),
        worst_task,
        defined[worst_task],
        len(defined),
        len(per_task) - len(defined),
        dict(per_task),
        pooled,
    )


def per_task_medians(rows: list[tuple[str, str, dict]]) -> dict[str, dict[str, dict]]:
    """task -> planner -> {"runs", "success_rate", <figure>: median} from (task, planner,
    figures) rows (figures of :func:`benchmarks.summary.run_figures`; a failed run's first
    time and samples count as ``inf``)."""
    acc: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for task, planner, f in rows:
        acc[task][planner].append(f)
    out: dict[str, dict[str, dict]] = {}
    for task, by in acc.items():
        out[task] = {}
        for planner, figs in by.items():
            e = {
                "runs": len(figs),
                "success_rate": sum(bool(f["success"]) for f in figs) / max(1, len(figs)),
            }
            for key, _ in TASK_FIGURES:
                vals = []
                for f in figs:
                    v = f[key]
                    if key in ("first_time", "first_samples") and not f["success"]:
                        v = math.inf
                    vals.append(v)
                e[key] = median_inf(vals)
            out[task][planner] = e
    return out


def add_lost(per_task: dict[str, dict[str, dict]], lost: dict[str, dict[str, int]]) -> None:
    """Runs OMPL dropped from a log count as failed runs (never reached anything)."""
    for task, by in lost.items():
        for planner, n in by.items():
            e = per_task.setdefault(task, {}).get(planner)
            if e is None or n <= 0:
                continue
            ok = e["success_rate"] * e["runs"]
            e["runs"] += n
            e["success_rate"] = ok / e["runs"]


def guided_vs_unguided(
    per_task: dict[str, dict[str, dict]], guided: str, base: str, key: str
) -> dict[str, float]:
    """task -> per-task ratio of medians of ``guided`` over ``base`` for one figure."""
    out = {}
    for task, by in per_task.items():
        if guided in by and base in by:
            out[task] = ratio_inf(by[guided][key], by[base][key])
    return out


def best_baseline(
    by_planner: dict[str, dict], key: str = "near_time", among: tuple[str, ...] = BASELINES
) -> tuple[str, float]:
    """(planner, per-task median) of the best unguided baseline on one task (or the best of
    the rows ``among``, e.g. the Route-* rows: ``inf`` when none of them got there)."""
    cands = [(by_planner[b][key], b) for b in among if b in by_planner]
    if not cands:
        return "", math.nan
    finite = [c for c in cands if not math.isnan(c[0])]
    if not finite:
        return "", math.nan
    v, b = min(finite)
    return b, v


def versus_best_baseline(
    per_task: dict[str, dict[str, dict]],
    guided: str,
    key: str = "near_time",
    among: tuple[str, ...] = BASELINES,
) -> dict[str, float]:
    """task -> ``guided``'s per-task median over the best baseline's on that task (the best
    of the rows ``among``; NaN on a task where none of them ran)."""
    out = {}
    for task, by in per_task.items():
        if guided not in by:
            continue
        _, ref = best_baseline(by, key, among)
        out[task] = ratio_inf(by[guided][key], ref)
    return out


def best_guided(
    per_task: dict[str, dict[str, dict]], labels: list[str], key: str = "near_time"
) -> tuple[str, Headline | None]:
    """The guided planner (of ``labels``) whose median-over-tasks ratio against the best
    baseline is smallest (ties: the smaller worst task), with that headline."""
    best: tuple[tuple, str, Headline] | None = None
    for lab in labels:
        h = headline(versus_best_baseline(per_task, lab, key))
        if h.tasks == 0:
            continue
        rank = (h.median, h.worst, lab)
        if best is None or rank < best[0]:
            best = (rank, lab, h)
    if best is None:
        return "", None
    return best[1], best[2]
