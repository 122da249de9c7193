"""``summary.md`` and ``summary.json`` from a benchmark database.

Per suite (all tasks pooled) and per family, for every planner: success rate and the median
and interquartile range of each figure over all runs; the ratio guided / unguided of the
medians per planner; and the targets checked against the numbers (with the Oracle-*
planners standing in where no network is installed, and saying so).

Figures (runs of all tasks pooled; lengths as a ratio to the task's near-optimal length so
that tasks of different size mix):

* ``first solution samples``: samples drawn up to the first solution; also divided by the
  lower bound ``near-optimal length / step size`` (the fewest steps any tree needs);
* ``first solution time incl inference`` (s): inference time added for Guided-* planners in
  infer-first mode, the route band's set-up time for Route-* planners;
* ``first solution length / opt`` and ``final length / opt`` (successful runs);
* ``time to near optimal incl inference`` (s): first time the best path was within the
  tolerance (1.05) of the near-optimal length; runs that never got there count as +inf, so a
  median of ``inf`` means fewer than half of the runs got there;
* ``inference time`` (s): the network's forward pass for the task, or the route band's set-up
  for Route-* planners (0 for unguided and Oracle-* planners);
* ``samples drawn`` (all samples of the run).
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.aggregate import json_safe
from benchmarks.config import (
    GUIDED_PREFIX,
    GUIDEDRAW_PREFIX,
    ORACLE_PREFIX,
    ROUTE_PREFIX,
    ROW_KINDS,
)
from benchmarks.logdb import read_progress, read_runs
from lwplan_ompl import PLANNERS
from nets.fileio import atomic_write_text

#: (key, label, unit) of every summarised figure, in table order.
FIGURES = (
    ("first_samples", "first-solution samples", ""),
    ("samples_vs_bound", "samples / lower bound", "x"),
    ("first_time", "first-solution time incl. inference", "s"),
    ("first_length", "first-solution length / opt", "x"),
    ("final_length", "final length / opt", "x"),
    ("near_time", "time to near-opt incl. inference", "s"),
    ("inference", "inference time", "s"),
    ("samples", "samples drawn", ""),
    ("time_incl", "time incl. inference", "s"),
)
RATIO_FIGURES = ("first_samples", "first_time", "final_length", "near_time")


#: Row-name prefixes and their kinds (GuidedRaw- before Guided-).
KIND_PREFIXES = (
    (GUIDEDRAW_PREFIX, "guidedraw"),
    (GUIDED_PREFIX, "guided"),
    (ROUTE_PREFIX, "route"),
    (ORACLE_PREFIX, "oracle"),
)
KINDS = ROW_KINDS


def label_from_db(db_name: str) -> str:
    """``geometric_Guided-RRTstar`` -> ``Guided-RRTstar``."""
    return db_name.split("_", 1)[1] if db_name.startswith("geometric_") else db_name


def split_label(label: str) -> tuple[str, str, str]:
    """``Guided-RRTstar-b0.5`` -> (kind "guided", base "RRTstar", bias suffix "-b0.5")."""
    kind = "unguided"
    for prefix, k in KIND_PREFIXES:
        if label.startswith(prefix):
            kind, label = k, label[len(prefix) :]
            break
    base, sep, b = label.partition("-b")
    return kind, base, (sep + b) if sep else ""


def parse_trace(text) -> list[tuple[float, float]]:
    """``cost trace STRING`` ("t:c,t:c") -> [(seconds, cost)]."""
    out = []
    for item in str(text or "").split(","):
        t, sep, c = item.partition(":")
        if sep:
            try:
                out.append((float(t), float(c)))
            except ValueError:
                continue
    return out


def run_figures(
    r: dict,
    ref: float | None = None,
    tolerance: float | None = None,
    trace: list[tuple[float, float]] | None = None,
) -> dict:
    """The summary figures of one run (a row of :func:`benchmarks.logdb.read_runs`).

    Args:
        r: the run.
        ref: reference length (default: the experiment's near-optimal length).
        tolerance: "near optimal" factor (default: the experiment's).
        trace: (time, cost) of every improved solution (default: the run's cost trace); when
            given or recorded, the time to near optimal is taken from it.
    """
    opt = r.get("exp_near_optimal_length") or math.nan
    if ref is not None and math.isfinite(ref):
        opt = ref
    step = r.get("exp_step_size") or math.nan
    ok = bool(r.get("success"))
    # what was added to the run's times (infer-first); older databases added inference_time
    inf_t = (r.get("inference_added") if "inference_added" in r else r.get("inference_time")) or 0.0

    def val(key):
        v = r.get(key)
        return math.nan if v is None else float(v)

    first_s = val("first_solution_samples")
    near = r.get("time_to_near_optimal_incl_inference")
    if trace is None:
        trace = parse_trace(r.get("cost_trace")) if r.get("cost_trace") else None
    tol = tolerance or r.get("exp_near_optimal_tolerance") or 1.05
    first_t = val("first_solution_time")
    if trace is not None:
        hits = [t for t, c in trace if c <= tol * opt * (1 + 1e-12)]
        near = hits[0] + inf_t if hits else None
        if trace and math.isnan(first_t):
            first_t = trace[0][0]
    return {
        "success": ok,
        "first_samples": first_s,
        "samples_vs_bound": first_s / (opt / step) if opt > 0 and step > 0 else math.nan,
        "first_time": first_t + inf_t,
        "first_length": val("first_solution_length") / opt,
        "final_length": val("solution_length") / opt if ok else math.nan,
        "near_time": math.inf if near is None else float(near),
        "inference": float(r.get("inference_time") or 0.0),  # what the map cost to make
        "samples": val("samples_drawn"),
        "time_incl": val("time_incl_inference"),
    }


_QUARTILES = (("median", 50), ("q1", 25), ("q3", 75))


def _stats(values: list[float]) -> dict:
    a = np.sort(np.array([v for v in values if not math.isnan(v)], dtype=float))
    if a.size == 0:
        return {"n": 0, "median": None, "q1": None, "q3": None}
    return {"n": int(a.size), **{k: json_safe(_pct(a, q)) for k, q in _QUARTILES}}


def _pct(s: np.ndarray, q: float) -> float:
    """Linear-interpolation percentile of sorted values that may hold +inf."""
    k = (len(s) - 1) * q / 100.0
    lo, hi = int(math.floor(k)), int(math.ceil(k))
    frac = k - lo
    if math.isinf(s[lo]) or (math.isinf(s[hi]) and frac > 0):
        return math.inf
    return float(s[lo] + (s[hi] - s[lo]) * frac) if frac > 0 else float(s[lo])


def _num(x) -> float:
    if x is None:
        return math.nan
    return math.inf if x == "inf" else float(x)


@dataclass(frozen=True)
class ExperimentInfo:
    """What the summary reads from the experiments table for one experiment."""

    lost_runs: str
    family: str
    setting: str
    task: str


def _experiments(db_path) -> dict[str, ExperimentInfo]:
    """experiment name -> :class:`ExperimentInfo` (older databases lack some columns)."""
    import sqlite3

    con = sqlite3.connect(str(db_path))
    try:
        cols = {r[1] for r in con.execute("PRAGMA table_info(experiments)")}

        def col(c, default):
            return c if c in cols else f"'{default}'"

        sql = (
            f"SELECT name, {col('lost_runs', 'none')}, {col('family', 'other')}, "
            f"{col('range_setting', '')}, {col('task', '')} FROM experiments"
        )
        return {
            n: ExperimentInfo(lr or "none", f or "other", st or DEFAULT_SETTING, t or n)
            for n, lr, f, st, t in con.execute(sql)
        }
    finally:
        con.close()


#: Range setting of runs whose database does not record one (databases written before the range
#: setting was recorded ran at the paper's 2-cell step).
DEFAULT_SETTING = "paper"
#: Key of the paper-step targets in ``summary.json`` files written by earlier versions (read by
#: :mod:`benchmarks.report` as ``targets_paper_step``).
OLD_PAPER_STEP_KEY = "targets_" + "issue5"
#: Planners that stop at their first solution.
FIRST_STOP = ("RRT", "PRM")


def _run_trace(r: dict, progress: dict[int, list[tuple[float, float]]]):
    """(time, cost) of a run's improved solutions: its cost trace, else (a planner that does
    not report intermediate solutions, AIT*) OMPL's progress samples; None for databases
    without cost traces."""
    if "cost_trace" not in r:
        return None
    if r.get("cost_trace"):
        return parse_trace(r["cost_trace"])
    base = split_label(label_from_db(r["planner"]))[1]
    if base in FIRST_STOP or not r.get("success"):
        return []
    return progress.get(r["id"], [])


def _progress_costs(db_path) -> dict[int, list[tuple[float, float]]]:
    out: dict[int, list[tuple[float, float]]] = defaultdict(list)
    best: dict[int, float] = {}
    for g in read_progress(db_path):
        c = g.get("best_cost")
        if c is None or not math.isfinite(float(c)):
            continue
        rid = g["runid"]
        if float(c) < best.get(rid, math.inf):
            best[rid] = float(c)
            out[rid].append((float(g["time"]), float(c)))
    return out


def summarise(db_path: str | Path) -> dict:
    """The summary document (what ``summary.json`` holds, less the run metadata).

    Per range setting: pooled groups (all tasks, per family), guided / unguided ratios of the
    pooled medians, per-task medians, and the per-task headline aggregates of
    :mod:`benchmarks.aggregate`; then the targets (:mod:`benchmarks.targets`).
    ``groups`` and ``ratios`` at the top level are those of the first (headline) setting.
    """
    from benchmarks import aggregate as A
    from benchmarks.targets import check_per_task_targets

    runs = read_runs(db_path)
    progress = _progress_costs(db_path)
    exp_info = _experiments(db_path)
    traces = {r["id"]: _run_trace(r, progress) for r in runs}
    # reference length per experiment: the near-optimal length, or the best cost found
    refs: dict[str, float] = {}
    for r in runs:
        e = r["experiment"]
        if (r.get("exp_reference") or "grid") != "best":
            refs[e] = r.get("exp_near_optimal_length") or math.nan
            continue
        costs = [c for _, c in traces[r["id"]] or []]
        if r.get("success") and r.get("solution_length") is not None:
            costs.append(float(r["solution_length"]))
        refs[e] = min([refs.get(e, math.inf), *costs])
    settings: dict[str, dict] = {}
    order: list[str] = []
    pooled: dict[str, dict[str, dict[str, list[dict]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list))
    )
    task_rows: dict[str, list] = defaultdict(list)
    task_family: dict[str, str] = {}
    for r in runs:
        info = exp_info.get(r["experiment"], ExperimentInfo("none", "other", DEFAULT_SETTING, ""))
        st = r.get("exp_range_setting") or info.setting
        if st not in order:
            order.append(st)
        ref = refs.get(r["experiment"], math.nan)
        f = run_figures(r, ref if math.isfinite(ref) else None, None, traces[r["id"]])
        label = label_from_db(r["planner"])
        fam = r.get("exp_family") or "other"
        pooled[st]["all"][label].append(f)
        pooled[st][f"family:{fam}"][label].append(f)
        task = r.get("exp_task") or info.task or r["experiment"]
        task_rows[st].append((task, label, f))
        task_family[task] = fam
    # runs OMPL dropped from a log (experiment parameter lost_runs, see benchmarks.harness)
    # count as failures
    lost: dict[str, dict[str, dict[str, int]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(int))
    )
    lost_task: dict[str, dict[str, dict[str, int]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(int))
    )
    for info in exp_info.values():
        for item in [] if info.lost_runs == "none" else str(info.lost_runs).split(","):
            lab, _, k = item.rpartition(":")
            for g in ("all", f"family:{info.family}"):
                lost[info.setting][g][lab] += int(k)
                pooled[info.setting][g].setdefault(lab, [])
            lost_task[info.setting][info.task][lab] += int(k)
    for st in order:
        groups_doc, ratios_doc = {}, {}
        for g, by_planner in pooled[st].items():
            groups_doc[g], ratios_doc[g] = _group(by_planner, lost[st][g])
        per_task = A.per_task_medians(task_rows[st])
        A.add_lost(per_task, lost_task[st])
        settings[st] = {
            "groups": dict(sorted(groups_doc.items(), key=lambda kv: (kv[0] != "all", kv[0]))),
            "ratios": ratios_doc,
            "per_task": {
                t: dict(sorted(by.items(), key=lambda kv: _order(kv[0])))
                for t, by in sorted(per_task.items())
            },
            "task_family": {t: task_family[t] for t in sorted(per_task)},
            "headlines": _headlines(per_task, groups_doc.get("all", {})),
        }
    first = order[0] if order else DEFAULT_SETTING
    doc: dict = {
        "settings_order": order,
        "settings": settings,
        "groups": settings.get(first, {}).get("groups", {}),
        "ratios": settings.get(first, {}).get("ratios", {}),
    }
    paper = settings.get("paper", settings.get(first, {}))
    doc["targets_paper_step"] = check_targets(paper.get("groups", {}).get("all", {}))
    suites = sorted({str(r.get("exp_suite") or "") for r in runs})
    doc["targets"] = check_per_task_targets(settings, suites[0] if len(suites) == 1 else "")
    return doc


def _group(by_planner: dict[str, list[dict]], lost: dict[str, int]) -> tuple[dict, dict]:
    """Pooled entries (success, median/IQR of every figure) and guided / unguided ratios."""
    out = {}
    for label, figs in by_planner.items():
        n_lost = lost.get(label, 0)
        entry = {
            "runs": len(figs),
            "lost_runs": n_lost,
            "success_rate": sum(f["success"] for f in figs) / max(1, len(figs) + n_lost),
        }
        for key, _, _ in FIGURES:
            entry[key] = _stats([f[key] for f in figs])
        out[label] = entry
    ratios = {}
    for label, entry in out.items():
        kind, base, suffix = split_label(label)
        if kind == "unguided" or base not in out:
            continue
        ref = out[base]
        rr = {}
        for key in RATIO_FIGURES:
            a, b = _num(entry[key]["median"]), _num(ref[key]["median"])
            rr[key] = None if not (math.isfinite(a) and math.isfinite(b) and b > 0) else a / b
        rr["success_rate"] = entry["success_rate"] - ref["success_rate"]
        ratios[label] = rr
    return dict(sorted(out.items(), key=lambda kv: _order(kv[0]))), ratios


def _headlines(per_task: dict[str, dict[str, dict]], pooled_all: dict) -> dict:
    """Per guided-like planner: per-task headline of each figure vs its unguided twin, and
    of the time to near optimal vs the best baseline; plus the best guided planner of each
    kind.

    Against the learning-free route band (only where Route-* rows ran): ``vs_best_route``,
    every network-guided and oracle row's time to near optimal over the best Route-* row's
    per task (tasks with Route-* rows only); ``network_vs_route``, the best network-guided
    planner (``best_guided["guided"]``) against the best unguided baseline and against the
    best Route-* row, side by side; ``route_per_task``, the best Route-* row of each task."""
    from benchmarks import aggregate as A

    labels = sorted({p for by in per_task.values() for p in by}, key=_order)
    routes = tuple(lab for lab in labels if split_label(lab)[0] == "route")
    routed = {t: by for t, by in per_task.items() if any(r in by for r in routes)}
    out: dict = {
        "vs_unguided": {},
        "vs_best_baseline": {},
        "vs_best_route": {},
        "best_guided": {},
    }
    for lab in labels:
        kind, base, _ = split_label(lab)
        if kind == "unguided":
            continue
        figs = {}
        for key, _ in A.TASK_FIGURES:
            per = A.guided_vs_unguided(per_task, lab, base, key)
            if not per:
                continue
            a = _num(pooled_all.get(lab, {}).get(key, {}).get("median"))
            b = _num(pooled_all.get(base, {}).get(key, {}).get("median"))
            figs[key] = A.headline(per, A.ratio_inf(a, b)).to_json()
        if figs:
            out["vs_unguided"][lab] = figs
        out["vs_best_baseline"][lab] = A.headline(A.versus_best_baseline(per_task, lab)).to_json()
        if routed and kind != "route":
            per = A.versus_best_baseline(routed, lab, among=routes)
            out["vs_best_route"][lab] = A.headline(per).to_json()
    for kind in ROW_KINDS[1:]:
        cands = [lab for lab in labels if split_label(lab)[0] == kind]
        name, h = A.best_guided(per_task, cands)
        if h is not None:
            out["best_guided"][kind] = {"planner": name, **h.to_json()}
    out["baseline_per_task"] = {
        t: dict(zip(("planner", "median"), A.best_baseline(by), strict=True))
        for t, by in per_task.items()
    }
    if routed:
        out["route_per_task"] = {
            t: dict(zip(("planner", "median"), A.best_baseline(by, among=routes), strict=True))
            for t, by in routed.items()
        }
        net = out["best_guided"].get("guided")
        if net is not None:
            out["network_vs_route"] = {
                "planner": net["planner"],
                "vs_best_baseline": out["vs_best_baseline"][net["planner"]],
                "vs_best_route": out["vs_best_route"][net["planner"]],
            }
    return out


def _order(label: str) -> tuple:
    kind, base, suffix = split_label(label)
    bases = PLANNERS
    return (
        bases.index(base) if base in bases else 99,
        base,
        KINDS.index(kind),
        suffix,
    )


def check_targets(all_group: dict) -> list[dict]:
    """The paper-step targets, checked on the pooled numbers.

    Uses Guided-* planners, or Oracle-* ones (marked ``stand_in``) when no network ran."""
    guided = any(k.startswith(GUIDED_PREFIX) for k in all_group)
    prefix = GUIDED_PREFIX if guided else ORACLE_PREFIX

    def med(label, key):
        e = all_group.get(label)
        return math.nan if e is None else _num(e[key]["median"])

    g_rrts, g_irrts, g_rrt = prefix + "RRTstar", prefix + "InformedRRTstar", prefix + "RRT"
    out = []

    def add(name, value, limit, ok, note=""):
        out.append(
            {
                "target": name,
                "value": value,
                "limit": limit,
                "pass": None if ok is None else bool(ok),
                "planner_kind": prefix.rstrip("-"),
                "stand_in": prefix == ORACLE_PREFIX,
                "note": note,
            }
        )

    def ratio(a, b):
        return a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.nan

    def verdict(x, lim):
        return None if math.isnan(x) else x <= lim

    t_g, t_r, t_i = (
        med(g_rrts, "near_time"),
        med("RRTstar", "near_time"),
        med("InformedRRTstar", "near_time"),
    )
    if math.isinf(t_g):
        add(
            f"{g_rrts} time to near-opt <= 0.2x RRTstar's",
            math.inf,
            0.2,
            False,
            "median never reached",
        )
    else:
        r = 0.0 if math.isinf(t_r) else ratio(t_g, t_r)
        add(
            f"{g_rrts} time to near-opt <= 0.2x RRTstar's",
            r,
            0.2,
            verdict(r, 0.2),
            "RRTstar never reached it (median)" if math.isinf(t_r) else "",
        )
        r = 0.0 if math.isinf(t_i) else ratio(t_g, t_i)
        add(
            f"{g_rrts} time to near-opt <= 0.5x InformedRRTstar's",
            r,
            0.5,
            verdict(r, 0.5),
            "InformedRRTstar never reached it (median)" if math.isinf(t_i) else "",
        )
    lg = med(g_rrts, "final_length")
    lr, li = med("RRTstar", "final_length"), med("InformedRRTstar", "final_length")
    add(
        f"{g_rrts} median final length below RRTstar's and InformedRRTstar's",
        lg,
        min(lr, li),
        None if math.isnan(lg) else lg < min(lr, li),
    )
    lgi = med(g_irrts, "final_length")
    add(
        f"{g_irrts} final length <= {g_rrts}'s and < InformedRRTstar's",
        lgi,
        min(lg, li),
        None if math.isnan(lgi) else (lgi <= lg and lgi < li),
    )
    s_g, s_r = med(g_rrt, "first_samples"), med("RRT", "first_samples")
    r = ratio(s_g, s_r)
    add(f"{g_rrt} median first-solution samples <= 0.5x RRT's", r, 0.5, verdict(r, 0.5))
    sg = all_group.get(g_rrt, {}).get("success_rate", math.nan)
    sr = all_group.get("RRT", {}).get("success_rate", math.nan)
    add(
        f"{g_rrt} success rate >= RRT's",
        sg,
        sr,
        None if math.isnan(sg) or math.isnan(sr) else sg >= sr,
    )
    tg, tr = med(g_rrt, "first_time"), med("RRT", "first_time")
    add(
        f"{g_rrt} first-solution time incl. inference vs RRT's (reported, no target)",
        ratio(tg, tr),
        None,
        None,
    )
    return out


# ------------------------------------------------------------------ writing


def write_summary(db_path: str | Path, out_dir: str | Path, meta: dict) -> dict:
    """Write ``summary.json`` and ``summary.md`` into ``out_dir``; returns the document."""
    out_dir = Path(out_dir)
    doc = summarise(db_path)
    full = json_safe({"meta": meta, **doc})
    atomic_write_text(out_dir / "summary.json", json.dumps(full, indent=1) + "\n")
    from benchmarks.report import to_markdown

    atomic_write_text(out_dir / "summary.md", to_markdown(doc, meta))
    return full
