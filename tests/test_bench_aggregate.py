"""Aggregation rules of the benchmark summary on a small constructed database:
per-task medians, never = inf, per-task ratio of medians, median over tasks, worst task, the
best unguided baseline per task, the targets and the markdown."""

from __future__ import annotations

import math

import pytest

from benchmarks import aggregate as A
from benchmarks.logdb import logs_to_db
from benchmarks.report import to_markdown
from benchmarks.summary import summarise

PROPS = (
    ("status", "ENUM"),
    ("success", "BOOLEAN"),
    ("time", "REAL"),
    ("solution length", "REAL"),
    ("first solution time", "REAL"),
    ("first solution samples", "INTEGER"),
    ("inference time", "REAL"),
    ("inference added", "REAL"),
    ("time incl inference", "REAL"),
    ("cost trace", "STRING"),
)
OPT = 100.0  # near-optimal length of every constructed task


def _run(near: float | None, first: float = 0.01, samples: int = 50) -> list[str]:
    """A successful run whose best cost reaches 1.05 x OPT at ``near`` (None: never)."""
    trace = [(first, 1.3 * OPT)]
    if near is not None:
        trace.append((near, 1.01 * OPT))
    final = trace[-1][1]
    return [
        "6",
        "1",
        "1.0",
        repr(final),
        repr(first),
        str(samples),
        "0.02",
        "0",
        "1.0",
        ",".join(f"{t}:{c}" for t, c in trace),
    ]


def _log(name: str, task: str, planners: dict[str, list[list[str]]], setting="default") -> str:
    lines = [
        "OMPL version 1.7.0",
        f"Experiment {name}",
        "7 experiment properties",
        f"task TEXT = {task}",
        f"range_setting TEXT = {setting}",
        "family TEXT = demo",
        "suite TEXT = quick",
        "reference TEXT = grid",
        f"near_optimal_length REAL = {OPT}",
        "near_optimal_tolerance REAL = 1.05",
        "Running on host",
        "Starting at 2026-01-01 10:00:00",
        "<<<|",
        "setup",
        "|>>>",
        "0 is the random seed",
        "1 seconds per run",
        "100 MB per run",
        "3 runs per planner",
        "1 seconds spent to collect the data",
        f"{len(planners)} planners",
    ]
    for p, runs in planners.items():
        lines += [f"geometric_{p}", "0 common properties", f"{len(PROPS)} properties for each run"]
        lines += [f"{n} {t}" for n, t in PROPS]
        lines.append(f"{len(runs)} runs")
        lines += ["; ".join(r) + "; " for r in runs]
        lines.append(".")
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    d = tmp_path_factory.mktemp("agg")
    never = None
    tasks = {
        # guided median 0.2 vs unguided 0.4: ratio 0.5
        "a": {
            "RRTstar": [_run(0.2), _run(0.4), _run(0.6)],
            "Guided-RRTstar": [_run(0.1), _run(0.2), _run(0.3)],
            "InformedRRTstar": [_run(0.25), _run(0.25), _run(0.25)],
            "BITstar": [_run(0.5), _run(0.5), _run(0.5)],
        },
        # guided: 2 of 3 runs never get there -> median never -> ratio never (worst task)
        "b": {
            "RRTstar": [_run(0.3), _run(0.3), _run(0.3)],
            "Guided-RRTstar": [_run(0.1), _run(never), _run(never)],
            "InformedRRTstar": [_run(never), _run(never), _run(never)],
            "BITstar": [_run(0.2), _run(0.2), _run(0.2)],
        },
        # unguided never, guided does: ratio 0
        "c": {
            "RRTstar": [_run(never), _run(never), _run(0.9)],
            "Guided-RRTstar": [_run(0.5), _run(0.5), _run(0.5)],
            "InformedRRTstar": [_run(never), _run(never), _run(never)],
            "BITstar": [_run(never), _run(never), _run(never)],
        },
        # neither: left out of the median
        "d": {
            "RRTstar": [_run(never)] * 3,
            "Guided-RRTstar": [_run(never)] * 3,
            "InformedRRTstar": [_run(never)] * 3,
            "BITstar": [_run(never)] * 3,
        },
    }
    logs = []
    for t, planners in tasks.items():
        p = d / f"{t}.log"
        p.write_text(_log(f"{t}@default", t, planners))
        logs.append(p)
    return A.json_safe(summarise(logs_to_db(logs, d / "agg.db")))  # as summary.json holds it


def test_median_and_ratio_rules():
    assert A.median_inf([1.0, 3.0, math.inf]) == 3.0
    assert A.median_inf([1.0, math.inf]) == math.inf  # half never: never
    assert A.median_inf([1.0, 2.0, math.inf, math.inf, math.inf]) == math.inf
    assert A.median_inf([1.0, 2.0, 4.0, math.inf]) == 3.0
    assert math.isnan(A.median_inf([math.nan]))
    assert A.ratio_inf(1.0, 4.0) == 0.25
    assert A.ratio_inf(math.inf, 4.0) == math.inf
    assert A.ratio_inf(1.0, math.inf) == 0.0
    assert math.isnan(A.ratio_inf(math.inf, math.inf))
    h = A.headline({"a": 0.5, "b": math.inf, "c": 0.0, "d": math.nan})
    assert h.median == 0.5 and h.worst_task == "b" and h.worst == math.inf
    assert h.tasks == 3 and h.both_never == 1


def test_per_task_medians_and_headline(doc):
    sd = doc["settings"]["default"]
    pt = sd["per_task"]
    assert pt["a"]["Guided-RRTstar"]["near_time"] == pytest.approx(0.2)
    assert pt["a"]["RRTstar"]["near_time"] == pytest.approx(0.4)
    assert pt["b"]["Guided-RRTstar"]["near_time"] == "inf"  # never, not missing
    assert pt["c"]["RRTstar"]["near_time"] == "inf"
    assert pt["a"]["RRTstar"]["success_rate"] == 1.0
    h = sd["headlines"]["vs_unguided"]["Guided-RRTstar"]["near_time"]
    assert h["per_task"] == {"a": pytest.approx(0.5), "b": "inf", "c": 0.0, "d": None}
    assert h["median_over_tasks"] == pytest.approx(0.5)
    assert h["worst_task"] == "b" and h["worst"] == "inf"
    assert h["tasks"] == 3 and h["both_never"] == 1
    # pooled beside it: medians over all 12 runs of each planner, 0.5 s vs 0.75 s
    assert h["pooled"] == pytest.approx(0.5 / 0.75)


def test_best_baseline_per_task(doc):
    h = doc["settings"]["default"]["headlines"]
    base = h["baseline_per_task"]
    assert base["a"]["planner"] == "InformedRRTstar" and base["a"]["median"] == pytest.approx(0.25)
    assert base["b"]["planner"] == "BITstar" and base["b"]["median"] == pytest.approx(0.2)
    vs = h["vs_best_baseline"]["Guided-RRTstar"]
    assert vs["per_task"]["a"] == pytest.approx(0.2 / 0.25)
    assert vs["per_task"]["b"] == "inf" and vs["per_task"]["c"] == 0.0
    assert vs["median_over_tasks"] == pytest.approx(0.8) and vs["worst_task"] == "b"
    assert h["best_guided"]["guided"]["planner"] == "Guided-RRTstar"


def test_targets_and_markdown(doc):
    t = {x["target"].split(":")[0]: x for x in doc["targets"]}
    best = next(x for x in doc["targets"] if "best Guided-* (Guided-RRTstar)" in x["target"])
    assert best["value"] == pytest.approx(0.8) and best["limit"] == 1.0 and best["pass"] is True
    worst = next(x for x in doc["targets"] if x["target"].startswith("range default: worst"))
    assert worst["value"] == "inf" and worst["pass"] is False and worst["worst_task"] == "b"
    assert "range default" in t
    md = to_markdown(doc, {"suite": "constructed"})
    assert "| Guided-RRTstar / RRTstar | 0.500 (worst b: never), 1 both never | 0.667 |" in md
    assert "| planner | a | b | c | d |" in md
    assert "FAIL: range default: worst task of Guided-RRTstar" in md


def test_markdown_reads_summaries_written_with_the_old_paper_step_key(doc):
    from benchmarks.summary import OLD_PAPER_STEP_KEY

    assert doc["targets_paper_step"]
    md = to_markdown(doc, {"suite": "constructed"})
    assert "## Targets\n" in md and "## Targets at the paper's step (pooled medians)" in md
    old = {k: v for k, v in doc.items() if k != "targets_paper_step"}
    old[OLD_PAPER_STEP_KEY] = doc["targets_paper_step"]
    assert to_markdown(old, {"suite": "constructed"}) == md


def test_json_safe_keeps_never_and_drops_undefined() -> None:
    doc = {"t": [1.5, math.inf, -math.inf, math.nan], "n": (2.0,), "s": "inf"}
    assert A.json_safe(doc) == {"t": [1.5, "inf", "-inf", None], "n": [2.0], "s": "inf"}


def test_rewire_density_summary_counts_each_task_once_and_never_as_worst():
    from benchmarks.studies.rewire_tuner import tuner_summary

    inf = math.inf

    def row(name, tuned, plain):
        secs = {}
        for canon in ("RRTstar", "InformedRRTstar"):
            secs[f"{canon}/guided+density"] = tuned
            secs[f"{canon}/guided"] = plain
        return {"task": name, "seconds": secs}

    rows = [row("a", 1.0, 2.0), row("b", 3.0, 1.0), row("c", inf, 1.0), row("d", inf, inf)]
    rows.append(row("e", 0.5, inf))
    s = tuner_summary(rows)["RRTstar"]
    assert s["median_ratio_density_vs_default"] == pytest.approx(1.75)  # 0, 0.5, 3, inf
    assert s["worst_ratio"] == inf and s["worst_task"] == "c"
    assert s["tasks_only_default_reached"] == ["c"]
    assert s["tasks_only_density_reached"] == ["e"]
    assert s["tasks_neither_reached"] == ["d"]


def test_presolution_summary_counts_a_run_without_solution_as_never():
    from benchmarks.studies.presolution_cost import same_first_solution
    from benchmarks.studies.presolution_cost import summarise as presolution_summary

    inf = math.inf

    def run(config, seed, it, t):
        return {
            "config": config,
            "seed": seed,
            "solved": math.isfinite(it),
            "first_iteration": it,
            "first_time_s": t,
            "near_time_s": t,
            "iterations_per_s": 1000.0,
            "checks_per_iteration": 2.0,
        }

    runs = [
        run("Guided-RRTstar", 0, 100, 0.1),
        run("Guided-RRTstar", 1, 300, 0.3),
        run("Guided-RRTstar", 2, inf, inf),
        run("Guided-InformedRRTstar-rejection-only", 0, 100, 0.2),
        run("Guided-InformedRRTstar-rejection-only", 1, 250, 0.2),
        run("Guided-InformedRRTstar-rejection-only", 2, 400, 0.4),
    ]
    s = presolution_summary(runs)
    assert s["Guided-RRTstar"]["solved"] == 2 and s["Guided-RRTstar"]["runs"] == 3
    assert s["Guided-RRTstar"]["median_first_iteration"] == 300  # of 100, 300 and never
    assert s["Guided-RRTstar"]["median_first_time_s"] == pytest.approx(0.3)
    assert "Uniform-RRTstar" not in s  # configurations without runs are left out
    same = same_first_solution(runs)["Guided-RRTstar / Guided-InformedRRTstar-rejection-only"]
    assert same == {0: True, 1: False, 2: None}


def test_presolution_cost_refuses_bad_input_before_any_run(tmp_path, capsys):
    from benchmarks.studies.presolution_cost import main

    out = tmp_path / "r.json"
    assert main(["--seeds", "0", "--out", str(out)]) == 2
    bad = tmp_path / "tasks.json"
    bad.write_text('{"tasks": [{"map": "missing.png", "start": [1, 1], "goal": [2, 2]}]}')
    assert main(["--tasks", str(bad), "--maps", str(tmp_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "missing.png" in err[1] and not out.exists()
