"""``summary.md``: the human-readable form of :func:`benchmarks.summary.summarise`'s document.

Per range setting (the headline one first): the per-task headline figures (median over tasks
of the per-task ratio of medians, worst task, pooled ratio beside them), the comparison with
the strongest unguided planners, per-task tables (what a user reads per map), and the pooled
table over all runs; then the targets, checked against those numbers.
"""

from __future__ import annotations

import math

from benchmarks.summary import FIGURES, KIND_PREFIXES, OLD_PAPER_STEP_KEY, _num, split_label

SETTING_TITLES = {
    "default": "left to OMPL's self-configuration, what OMPL users run",
    "paper": "the paper's 2-cell step",
}


def _fmt(x, unit: str = "") -> str:
    x = _num(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "never"
    if unit == "s":
        return f"{x * 1000:.0f} ms" if x < 1 else f"{x:.2f} s"
    if unit == "x":
        return f"{x:.3f}" if x < 10 else f"{x:.1f}"
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


def _cell(st: dict, unit: str) -> str:
    if st["n"] == 0:
        return "-"
    return f"{_fmt(st['median'], unit)} [{_fmt(st['q1'], unit)}, {_fmt(st['q3'], unit)}]"


def _row(cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _head(cells) -> list[str]:
    return [_row(cells), "|" + "---|" * len(cells)]


def _hl(h: dict | None) -> str:
    """'0.42 (worst: maze-0 3.1)' from a headline's JSON."""
    if not h or not h.get("tasks"):
        return "-"
    txt = f"{_fmt(h['median_over_tasks'], 'x')} (worst {h['worst_task']}: {_fmt(h['worst'], 'x')})"
    if h.get("both_never"):
        txt += f", {h['both_never']} both never"
    return txt


def _short(label: str) -> str:
    for prefix, k in KIND_PREFIXES:
        if label.startswith(prefix):
            short = {"guided": "G-", "guidedraw": "GR-", "route": "R-", "oracle": "O-"}[k]
            return short + label[len(prefix) :]
    return label


def _setting_section(st: str, sd: dict, meta: dict) -> list[str]:
    title = SETTING_TITLES.get(st, f"a {st}-cell step")
    lines = [f"## Range: {st} ({title})", ""]
    h = sd["headlines"]
    lines += [
        "Per task: the median over its runs; per-task ratio guided / unguided of those medians; "
        "figures: the median of the per-task ratios over tasks (each task counts once) with the "
        "worst task, and the pooled ratio (medians over all runs of all tasks) beside it. "
        "'never': fewer than half of the runs got there (or, as a ratio, only the guided side "
        "never did); '0.000': only the unguided side never did; 'both never' tasks are left "
        "out. Times include the network's inference.",
        "",
    ]
    lines += _head(
        [
            "planner",
            "time to near-opt: per-task ratio",
            "pooled",
            "first-solution time",
            "pooled",
            "first-solution samples",
            "final length",
        ]
    )
    for lab, figs in h["vs_unguided"].items():

        def pooled(key, figs=figs):
            return _fmt(figs.get(key, {}).get("pooled"), "x")

        lines.append(
            _row(
                [
                    f"{lab} / {split_label(lab)[1]}",
                    _hl(figs.get("near_time")),
                    pooled("near_time"),
                    _hl(figs.get("first_time")),
                    pooled("first_time"),
                    _hl(figs.get("first_samples")),
                    _hl(figs.get("final_length")),
                ]
            )
        )
    lines += [
        "",
        "Against what users would pick instead: per task, the best (smallest median) time to "
        "near-opt of Informed RRT*, BIT*, AIT*, EIT* (those that ran) is the reference.",
        "",
    ]
    lines += _head(["planner", "time to near-opt / best unguided baseline (per task)"])
    for lab, hh in h["vs_best_baseline"].items():
        lines.append(_row([lab, _hl(hh)]))
    for kind, b in h.get("best_guided", {}).items():
        lines.append("")
        lines.append(f"Best {kind} planner against the baseline: **{b['planner']}**, {_hl(b)}.")
    lines.append("")
    lines += _route_lines(h)
    # per-task tables
    per_task = sd["per_task"]
    tasks = list(per_task)
    labels: list[str] = []
    for by in per_task.values():
        for lab in by:
            if lab not in labels:
                labels.append(lab)
    from benchmarks.summary import _order

    labels.sort(key=_order)
    base = h.get("baseline_per_task", {})
    for key, what, unit in (
        ("near_time", "time to near-opt incl. inference (median of runs) and success", "s"),
        ("first_time", "first-solution time incl. inference (median of runs)", "s"),
        ("first_samples", "first-solution samples (median of runs)", ""),
    ):
        lines += [f"Per task: {what}.", ""]
        lines += _head(["planner", *tasks])
        for lab in labels:
            cells = [_short(lab)]
            for t in tasks:
                e = per_task[t].get(lab)
                if e is None:
                    cells.append("")
                    continue
                c = _fmt(e[key], unit)
                if key == "near_time":
                    c += f" ({100 * e['success_rate']:.0f} %)"
                cells.append(c)
            lines.append(_row(cells))
        if key == "near_time":
            for what_row, best in (
                ("best baseline", base),
                ("best route", h.get("route_per_task")),
            ):
                if best is None:
                    continue
                lines.append(
                    _row(
                        [what_row]
                        + [
                            f"{_short(best.get(t, {}).get('planner', '')) or '-'} "
                            f"{_fmt(best.get(t, {}).get('median'), 's')}"
                            for t in tasks
                        ]
                    )
                )
        lines.append("")
    lines += [
        "Pooled over all runs of all tasks: medians with [25 %, 75 %]. Lengths are ratios to the "
        "task's reference length; samples / lower bound divides first-solution samples by "
        "reference length / step size. RRT and PRM stop at their first solution. 'lost': runs "
        "OMPL's Benchmark dropped from the log; they count as failures.",
        "",
    ]
    figs = FIGURES[:-2]
    lines += _head(
        ["planner", "runs", "success"]
        + [lab + (f" ({u})" if u == "s" else "") for _, lab, u in figs]
    )
    for label, e in sd["groups"].get("all", {}).items():
        runs_txt = str(e["runs"]) + (f" (+{e['lost_runs']} lost)" if e.get("lost_runs") else "")
        row = [label, runs_txt, f"{100 * e['success_rate']:.0f} %"]
        row += [_cell(e[k], u) for k, _, u in figs]
        lines.append(_row(row))
    lines.append("")
    return lines


def _route_lines(h: dict) -> list[str]:
    """The comparison with the learning-free route band (none without Route-* rows)."""
    if not h.get("vs_best_route"):
        return []
    lines = [
        "Against the learning-free route band (Route-* rows: `GuidanceMap.route`, the band "
        "along the shortest route pulled taut, no network; its set-up time included): per task, "
        "the best (smallest median) time to near-opt of the Route-* rows is the reference.",
        "",
    ]
    net = h.get("network_vs_route")
    if net is not None:
        lines += [
            f"Best network-guided planner **{net['planner']}**: against the best unguided "
            f"baseline {_hl(net['vs_best_baseline'])}; against the best Route-* row "
            f"{_hl(net['vs_best_route'])}.",
            "",
        ]
    lines += _head(["planner", "time to near-opt / best Route-* row (per task)"])
    for lab, hh in h["vs_best_route"].items():
        lines.append(_row([lab, _hl(hh)]))
    lines.append("")
    return lines


def _targets(title: str, targets: list[dict]) -> list[str]:
    lines = [f"## {title}", ""]
    for t in targets:
        mark = {True: "PASS", False: "FAIL", None: "n/a"}[t["pass"]]
        lim = "" if t["limit"] is None else f" (limit {_fmt(t['limit'], 'x')})"
        val = _fmt(t["value"], "x") if not isinstance(t["value"], int) else str(t["value"])
        note = f"; {t['note']}" if t.get("note") else ""
        lines.append(f"- {mark}: {t['target']}: {val}{lim}{note}")
    if any(t.get("stand_in") for t in targets):
        lines.append("- (Oracle-* planners stand in for Guided-* ones: no network was installed.)")
    lines.append("")
    return lines


def to_markdown(doc: dict, meta: dict) -> str:
    """The human-readable summary."""
    lines = [f"# Benchmark summary: {meta.get('suite', '')}", ""]
    lines.append(
        f"{meta.get('tasks', '?')} tasks, {meta.get('runs', '?')} runs per planner, "
        f"{meta.get('time', '?')} s per run (scaled per task where the suite says so), bias "
        f"{meta.get('bias', '?')}, seed {meta.get('seed', '?')}, range settings "
        f"{', '.join(doc.get('settings_order', []))}; guidance model: "
        f"{meta.get('model') or 'none'}; oracle: {meta.get('oracle', 'none')}; OMPL benchmark "
        f"time {meta.get('benchmark_time_s', 0):.0f} s (sum over experiments), this invocation "
        f"{meta.get('wall_time_s', 0):.0f} s wall, on {meta.get('host', '?')}."
    )
    if meta.get("model_note"):
        lines.append(f"No Guided-* rows: {meta['model_note']}. Oracle-* rows use perfect guidance.")
    if meta.get("config", {}).get("density_radius"):
        lines.append(
            "Rewiring radius of the guided rows sized for the guided samples' density "
            "(`--density-radius`, the default)."
        )
    elif meta.get("model", "none") != "none":  # only when there are guided rows to speak of
        lines.append("Guided rows keep OMPL's rewiring radius (`--no-density-radius`).")
    cfg = meta.get("config", {})
    if meta.get("model", "none") != "none" and cfg.get("tta"):
        lines.append("Guided maps averaged over each task's symmetric views (`--tta`).")
    if meta.get("model", "none") != "none" and cfg.get("repair", True):
        if cfg.get("taut_band"):
            lines.append(
                "Route band of the repaired maps along the route pulled taut (`--taut-band`, "
                "the default)."
            )
        else:
            lines.append("Route band of the repaired maps along the grid route (`--no-taut-band`).")
    lines.append("")
    lines += _targets("Targets", doc.get("targets", []))
    for st in doc.get("settings_order", []):
        lines += _setting_section(st, doc["settings"][st], meta)
    paper_step = doc.get("targets_paper_step", doc.get(OLD_PAPER_STEP_KEY, []))
    lines += _targets("Targets at the paper's step (pooled medians)", paper_step)
    return "\n".join(lines)
