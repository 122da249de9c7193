"""The benchmark's targets, checked against a summary's per-task numbers (whatever they are).

* Success: every Guided-* planner's success rate >= its unguided twin's, in every range
  setting, over all tasks and in every family.
* OMPL's default range: the best guided planner vs the best of Informed RRT*, BIT*, AIT*, EIT*
  per task (time to 1.05 x the reference incl. inference), median over tasks <= 1.0 on the quick
  and paper suites and <= 0.5 on the real suite's large and hard tasks (families starting with
  ``large`` or ``hard``); worst task <= 1.2.
* The paper's 2-cell step: Guided-RRT* <= 0.2x RRT* and <= 0.4x Informed RRT* (median over
  tasks of the per-task ratios of the time to near optimal), Guided-RRT samples to the first
  solution <= 0.5x RRT's.
* Guidance in an unreachable pocket still solves every task: not a benchmark figure (the
  guidance tests measure it); listed as not measured here.

Where no network ran, the Oracle-* planners stand in (marked ``stand_in``).
"""

from __future__ import annotations

import math

from benchmarks import aggregate as A

#: Families of the real suite's "large and hard" tasks.
HARD_PREFIXES = ("large", "hard")


def _split(label: str) -> tuple[str, str, str]:
    from benchmarks.summary import split_label

    return split_label(label)


def _target(name, value, limit, ok, kind, note="", task="") -> dict:
    return {
        "target": name,
        "value": value,
        "limit": limit,
        "pass": None if ok is None else bool(ok),
        "planner_kind": kind,
        "stand_in": kind == "Oracle",
        "note": note,
        "worst_task": task,
    }


def _leq(x: float, lim: float):
    return None if math.isnan(x) else x <= lim


def check_per_task_targets(settings: dict, suite: str = "") -> list[dict]:
    """The targets, one dict each (``target``, ``value``, ``limit``, ``pass``, ``note``...).

    Args:
        settings: ``summarise``'s per-setting documents (``groups``, ``per_task``,
            ``task_family``).
        suite: the suite name ("quick", "paper", "real", "real:hard", "maps:...").
    """
    out: list[dict] = []
    labels = {p for st in settings.values() for g in st["groups"].values() for p in g}
    kind = "guided" if any(_split(p)[0] == "guided" for p in labels) else "oracle"
    kname = "Guided" if kind == "guided" else "Oracle"
    # 1. success
    for st, doc in settings.items():
        bad, n = [], 0
        for g, by in doc["groups"].items():
            for lab, e in by.items():
                k, base, _ = _split(lab)
                if k != kind or base not in by:
                    continue
                n += 1
                if e["success_rate"] < by[base]["success_rate"]:
                    bad.append(
                        f"{lab} {100 * e['success_rate']:.0f} % < {base} "
                        f"{100 * by[base]['success_rate']:.0f} % ({g})"
                    )
        out.append(
            _target(
                f"range {st}: every {kname}-* success >= its unguided twin's (all tasks, "
                "every family)",
                len(bad),
                0,
                None if n == 0 else not bad,
                kname,
                "; ".join(bad[:6]) + (f"; ... {len(bad) - 6} more" if len(bad) > 6 else ""),
            )
        )
    # 2. default range vs the strongest unguided planners
    d = settings.get("default")
    if d is not None:
        per_task = d["per_task"]
        cands = sorted({p for by in per_task.values() for p in by if _split(p)[0] == kind})
        real = suite.startswith("real")
        subsets = [("all tasks", per_task, 0.5 if suite == "real:hard" else 1.0)]
        if real:
            hard = {
                t: by
                for t, by in per_task.items()
                if d["task_family"].get(t, "").startswith(HARD_PREFIXES)
            }
            subsets = [("all tasks", per_task, None)]
            if hard:
                subsets.append(("large and hard tasks", hard, 0.5))
        for what, sub, lim in subsets:
            name, h = A.best_guided(sub, cands)
            if h is None:
                out.append(
                    _target(
                        f"range default, {what}: best {kname}-* vs best of Informed RRT*/BIT*/"
                        "AIT*/EIT*, time to near-opt incl. inference (median over tasks)",
                        math.nan,
                        lim,
                        None,
                        kname,
                        "no guided planner or no baseline ran",
                    )
                )
                continue
            out.append(
                _target(
                    f"range default, {what}: best {kname}-* ({name}) vs best of Informed RRT*/"
                    f"BIT*/AIT*/EIT* per task, time to near-opt incl. inference (median over "
                    f"{h.tasks} tasks)",
                    h.median,
                    lim,
                    None if lim is None else _leq(h.median, lim),
                    kname,
                    f"{h.both_never} tasks where neither got there" if h.both_never else "",
                    h.worst_task,
                )
            )
            if what == "all tasks":
                out.append(
                    _target(
                        f"range default: worst task of {name} vs the best baseline",
                        h.worst,
                        1.2,
                        _leq(h.worst, 1.2),
                        kname,
                        f"task {h.worst_task}",
                        h.worst_task,
                    )
                )
    # 3. paper step
    p = settings.get("paper")
    if p is not None:
        per_task = p["per_task"]
        g_rrts, g_rrt = f"{kname}-RRTstar", f"{kname}-RRT"
        for name, a, b, key, lim in (
            (f"{g_rrts} time to near-opt <= 0.2x RRTstar's", g_rrts, "RRTstar", "near_time", 0.2),
            (
                f"{g_rrts} time to near-opt <= 0.4x InformedRRTstar's",
                g_rrts,
                "InformedRRTstar",
                "near_time",
                0.4,
            ),
            (
                f"{g_rrt} first-solution samples <= 0.5x RRT's",
                g_rrt,
                "RRT",
                "first_samples",
                0.5,
            ),
        ):
            h = A.headline(A.guided_vs_unguided(per_task, a, b, key))
            out.append(
                _target(
                    f"range paper: {name} (median over {h.tasks} tasks)",
                    h.median,
                    lim,
                    _leq(h.median, lim),
                    kname,
                    f"worst task {h.worst_task}" if h.worst_task else "not run",
                    h.worst_task,
                )
            )
    out.append(
        _target(
            "guidance in an unreachable pocket solves 100 % of solvable tasks at bias 0.9",
            math.nan,
            None,
            None,
            kname,
            "not a benchmark figure: measured by the guidance-repair tests",
        )
    )
    return out
