"""``summary.md`` and ``summary.json`` from a benchmark database.

Per suite (all tasks pooled) and per family, for every planner: success rate and the median
and interquartile range of each figure over all runs; the ratio guided / unguided of the
medians per planner; and the issue's targets checked against the numbers (with the Oracle-*
planners standing in where no network is installed, and saying so).

Figures (runs of all tasks pooled; lengths as a ratio to the task's near-optimal length so
that tasks of different size mix):

* ``first solution samples``: samples drawn up to the first solution; also divided by the
  lower bound ``near-optimal length / step size`` (the fewest steps any tree needs);
* ``first solution time incl inference`` (s): inference time added for Guided-* planners;
* ``first solution length / opt`` and ``final length / opt`` (successful runs);
* ``time to near optimal incl inference`` (s): first time the best path was within the
  tolerance (1.05) of the near-optimal length; runs that never got there count as +inf, so a
  median of ``inf`` means fewer than half of the runs got there;
* ``inference time`` (s): the network's forward pass for the task (0 for unguided and
  Oracle-* planners), the figure added to the two "incl. inference" times;
* ``samples drawn`` (all samples of the run).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

from benchmarks.logdb import read_runs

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


def planner_label(db_name: str) -> str:
    """``geometric_Guided-RRTstar`` -> ``Guided-RRTstar``."""
    return db_name.split("_", 1)[1] if db_name.startswith("geometric_") else db_name


def split_label(label: str) -> tuple[str, str, str]:
    """``Guided-RRTstar-b0.5`` -> (kind "guided", base "RRTstar", bias suffix "-b0.5")."""
    kind = "unguided"
    for prefix, k in (("Guided-", "guided"), ("Oracle-", "oracle")):
        if label.startswith(prefix):
            kind, label = k, label[len(prefix) :]
    base, sep, b = label.partition("-b")
    return kind, base, (sep + b) if sep else ""


def run_figures(r: dict) -> dict:
    """The summary figures of one run (a row of :func:`benchmarks.logdb.read_runs`)."""
    opt = r.get("exp_near_optimal_length") or math.nan
    step = r.get("exp_step_size") or math.nan
    ok = bool(r.get("success"))
    inf_t = r.get("inference_time") or 0.0

    def val(key):
        v = r.get(key)
        return math.nan if v is None else float(v)

    first_s = val("first_solution_samples")
    near = r.get("time_to_near_optimal_incl_inference")
    return {
        "success": ok,
        "first_samples": first_s,
        "samples_vs_bound": first_s / (opt / step) if opt > 0 and step > 0 else math.nan,
        "first_time": val("first_solution_time") + inf_t,
        "first_length": val("first_solution_length") / opt,
        "final_length": val("solution_length") / opt if ok else math.nan,
        "near_time": math.inf if near is None else float(near),
        "inference": float(inf_t),
        "samples": val("samples_drawn"),
        "time_incl": val("time_incl_inference"),
    }


def _stats(values: list[float]) -> dict:
    a = np.sort(np.array([v for v in values if not math.isnan(v)], dtype=float))
    if a.size == 0:
        return {"n": 0, "median": None, "q1": None, "q3": None}

    def j(x: float):
        return x if math.isfinite(x) else "inf"

    return {"n": int(a.size), "median": j(_pct(a, 50)), "q1": j(_pct(a, 25)), "q3": j(_pct(a, 75))}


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


def _experiments(db_path) -> dict[str, tuple[str, str]]:
    """experiment name -> (lost_runs parameter, family) read from the experiments table."""
    import sqlite3

    con = sqlite3.connect(str(db_path))
    try:
        cols = {r[1] for r in con.execute("PRAGMA table_info(experiments)")}
        lost = "lost_runs" if "lost_runs" in cols else "'none'"
        fam = "family" if "family" in cols else "'other'"
        return {
            n: (lr or "none", f or "other")
            for n, lr, f in con.execute(f"SELECT name, {lost}, {fam} FROM experiments")
        }
    finally:
        con.close()


def summarise(db_path: str | Path) -> dict:
    """The summary document (what ``summary.json`` holds, less the run metadata)."""
    runs = read_runs(db_path)
    groups: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    exp_info = _experiments(db_path)
    for r in runs:
        label = planner_label(r["planner"])
        f = run_figures(r)
        groups["all"][label].append(f)
        groups[f"family:{r.get('exp_family') or 'other'}"][label].append(f)
    # runs OMPL dropped from a log (experiment parameter lost_runs, see benchmarks.harness)
    # count as failures
    lost: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for text, fam in exp_info.values():
        for item in [] if text == "none" else str(text).split(","):
            lab, _, k = item.rpartition(":")
            for g in ("all", f"family:{fam}"):
                lost[g][lab] += int(k)
                groups[g].setdefault(lab, [])
    doc: dict = {"groups": {}, "ratios": {}}
    for g, by_planner in groups.items():
        out = {}
        for label, figs in by_planner.items():
            n_lost = lost[g][label]
            entry = {
                "runs": len(figs),
                "lost_runs": n_lost,
                "success_rate": sum(f["success"] for f in figs) / max(1, len(figs) + n_lost),
            }
            for key, _, _ in FIGURES:
                entry[key] = _stats([f[key] for f in figs])
            out[label] = entry
        doc["groups"][g] = dict(sorted(out.items(), key=lambda kv: _order(kv[0])))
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
        doc["ratios"][g] = ratios
    doc["targets"] = check_targets(doc["groups"].get("all", {}))
    return doc


def _order(label: str) -> tuple:
    kind, base, suffix = split_label(label)
    bases = ("RRT", "RRTstar", "InformedRRTstar", "PRM")
    return (
        bases.index(base) if base in bases else 9,
        base,
        ("unguided", "guided", "oracle").index(kind),
        suffix,
    )


def check_targets(all_group: dict) -> list[dict]:
    """The issue's targets, checked on the pooled numbers.

    Uses Guided-* planners, or Oracle-* ones (marked ``stand_in``) when no network ran."""
    prefix = "Guided-" if any(k.startswith("Guided-") for k in all_group) else "Oracle-"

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
                "stand_in": prefix == "Oracle-",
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
def _fmt(x, unit: str = "") -> str:
    x = _num(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "never"
    if unit == "s":
        return f"{x * 1000:.0f} ms" if x < 1 else f"{x:.2f} s"
    if unit == "x":
        return f"{x:.3f}"
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


def _cell(st: dict, unit: str) -> str:
    if st["n"] == 0:
        return "-"
    return f"{_fmt(st['median'], unit)} [{_fmt(st['q1'], unit)}, {_fmt(st['q3'], unit)}]"


def to_markdown(doc: dict, meta: dict) -> str:
    """The human-readable summary."""
    lines = [f"# Benchmark summary: {meta.get('suite', '')}", ""]
    lines.append(
        f"{meta.get('tasks', '?')} tasks, {meta.get('runs', '?')} runs per planner, "
        f"{meta.get('time', '?')} s per run, bias {meta.get('bias', '?')}, seed {meta.get('seed', '?')}; "
        f"guidance model: {meta.get('model') or 'none'}; oracle: {meta.get('oracle', 'none')}; "
        f"OMPL benchmark time {meta.get('benchmark_time_s', 0):.0f} s (sum over tasks), this "
        f"invocation {meta.get('wall_time_s', 0):.0f} s wall, on {meta.get('host', '?')}."
    )
    if meta.get("model_note"):
        lines.append(f"No Guided-* rows: {meta['model_note']}. Oracle-* rows use perfect guidance.")
    lines += [
        "",
        "Medians with [25 %, 75 %] over all runs. Lengths are ratios to the task's near-optimal "
        "length; samples / lower bound divides first-solution samples by near-optimal length / "
        "step size. 'never': the median run did not get within the tolerance of the "
        "near-optimal length. RRT and PRM stop at their first solution. 'lost': runs that "
        "OMPL's Benchmark dropped from the log (it does when extracting a run's results fails, "
        "seen with PRM timing out); they count as failures in the success rate.",
        "",
    ]
    groups = doc["groups"]
    order = ["all"] + sorted(k for k in groups if k != "all")
    for g in order:
        title = "All tasks" if g == "all" else f"Family {g.split(':', 1)[1]}"
        lines += [f"## {title}", ""]
        head = ["planner", "runs", "success"] + [
            lab + (f" ({u})" if u == "s" else "") for _, lab, u in FIGURES[:-2]
        ]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        for label, e in groups[g].items():
            runs_txt = str(e["runs"]) + (f" (+{e['lost_runs']} lost)" if e.get("lost_runs") else "")
            row = [label, runs_txt, f"{100 * e['success_rate']:.0f} %"]
            row += [_cell(e[k], u) for k, _, u in FIGURES[:-2]]
            lines.append("| " + " | ".join(row) + " |")
        ratios = doc["ratios"].get(g, {})
        if ratios:
            lines += [
                "",
                "Guided / unguided (ratio of medians; success: difference in points):",
                "",
            ]
            lines.append(
                "| planner | first-solution samples | first-solution time incl. inference | "
                "final length | time to near-opt incl. inference | success |"
            )
            lines.append("|---|---|---|---|---|---|")
            for label, r in ratios.items():
                cells = [_fmt(r[k], "x") for k in RATIO_FIGURES]
                lines.append(
                    f"| {label} | " + " | ".join(cells) + f" | {100 * r['success_rate']:+.0f} |"
                )
        lines.append("")
    lines += ["## Targets (issue 5)", ""]
    for t in doc.get("targets", []):
        mark = {True: "PASS", False: "FAIL", None: "n/a"}[t["pass"]]
        lim = "" if t["limit"] is None else f" (limit {_fmt(t['limit'], 'x')})"
        note = f"; {t['note']}" if t["note"] else ""
        lines.append(f"- {mark}: {t['target']}: {_fmt(t['value'], 'x')}{lim}{note}")
    if any(t["stand_in"] for t in doc.get("targets", [])):
        lines.append("- (Oracle-* planners stand in for Guided-* ones: no network was installed.)")
    lines.append("")
    return "\n".join(lines)


def _atomic_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def _json_safe(x):
    if isinstance(x, float):
        return None if math.isnan(x) else (x if math.isfinite(x) else "inf")
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    return x


def write_summary(db_path: str | Path, out_dir: str | Path, meta: dict) -> dict:
    """Write ``summary.json`` and ``summary.md`` into ``out_dir``; returns the document."""
    out_dir = Path(out_dir)
    doc = summarise(db_path)
    full = _json_safe({"meta": meta, **doc})
    _atomic_text(out_dir / "summary.json", json.dumps(full, indent=1) + "\n")
    _atomic_text(out_dir / "summary.md", to_markdown(doc, meta))
    return full
