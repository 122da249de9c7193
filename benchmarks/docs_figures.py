"""Regenerate the figure tables of the documentation from the committed result files.

Every table of figures in the documents of :data:`DOC_FILES` (``README.md``, ``docs/results.md``,
``docs/limits.md``, ``docs/route-band.md``, ``MODEL_CARD.md``) sits between two marker comments::

    <!-- figures:NAME -->
    ...generated text...
    <!-- /figures:NAME -->

and is made here from files under ``benchmarks/results/`` (nothing is typed by hand), so a figure
cannot drift from the file it names. Usage::

    python -m benchmarks.docs_figures --check    # exit 1 and name every block that differs
    python -m benchmarks.docs_figures --write    # rewrite the blocks in place
    python -m benchmarks.docs_figures --show NAME  # print one block

``tests/test_docs_figures.py`` runs the check. After rerunning a suite (its ``summary.json``
copied to ``benchmarks/results/quick/`` or ``real/``), run ``--write`` and commit the docs with
the results. Row kinds are read from the row names: ``Guided-*`` (the network's map, repaired),
``GuidedRaw-*`` (its raw map), ``Route-*`` (the learning-free route band, no network),
``Oracle-*`` (perfect guidance), anything else unguided; a kind absent from a summary leaves
its column out.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import sys
from collections.abc import Callable
from pathlib import Path

from nets.fileio import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
RESULTS = "benchmarks/results"

#: Files that hold generated blocks, relative to the repository root.
DOC_FILES = (
    "README.md",
    "docs/results.md",
    "docs/limits.md",
    "docs/route-band.md",
    "MODEL_CARD.md",
)

#: The unguided planners a user would pick instead (as ``benchmarks.aggregate.BASELINES``).
BASELINES = ("InformedRRTstar", "BITstar", "AITstar", "EITstar")

#: Row-name prefix -> (kind, label), longest prefix first.
KINDS = (
    ("GuidedRaw-", "guidedraw", "network, raw map"),
    ("Guided-", "guided", "network (default)"),
    ("Route-", "route", "route band, no network"),
    ("Oracle-", "oracle", "perfect guidance"),
)

SUITES = {
    "quick": ("lwplan-bench", f"{RESULTS}/quick/summary.json"),
    "real": ("lwplan-bench --suite real", f"{RESULTS}/real/summary.json"),
}

#: The shipped model's evaluation files: (set, split and size label, file).
NET_TEST = (
    (
        "generated scenes, five families (`gen_s13` test split)",
        "data/gen_s13",
        "net_eval_test_s13_model1.0.json",
    ),
    (
        "generated scenes, larger test split (`gen_s14`)",
        "data/gen_s14",
        "net_eval_test_s14_model1.0.json",
    ),
    (
        "warehouse floors (`shelves` test split)",
        "data/shelves",
        "net_eval_test_shelves_model1.0.json",
    ),
    ("MP dataset maps (real, 201-512 cells)", "data/eval_mp", "net_eval_mp_model1.0.json"),
    ("Moving AI maps (real)", "data/eval_movingai", "net_eval_movingai_model1.0.json"),
)
NET_VAL = (
    ("generated validation maps (`val16k`)", "data/val16k", "net_eval_val16k_model1.0.json"),
    (
        "warehouse validation split (`shelves`)",
        "data/shelves",
        "net_eval_val_shelves_model1.0.json",
    ),
)
TTA_FILE = "tta_views_model1.0.json"
TTA_TEST_FILE = "net_eval_test_s13_model1.0_tta.json"
ONNX_FILE = "onnx_speed_model0.8.json"
LARGE_FILE = "large_map.json"
HUGE_FILE = "huge_map.json"
ROUTE_SPEED_FILE = "route_speed.json"
PLANNING_CHECKS = (
    (
        "40 generated validation tasks x 10 seeds",
        "planning_check/cmp_val40_model1.0_vs_model0.9.json",
    ),
    (
        "42 real-map tasks (MP, Moving AI) x 5 seeds",
        "planning_check/cmp_real_model1.0_vs_model0.9.json",
    ),
)

MARKER = re.compile(
    r"(<!-- figures:(?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- /figures:(?P=name) -->)",
    re.S,
)


class FiguresError(Exception):
    """A result file is missing or unreadable, or a document names an unknown block."""


# ----------------------------------------------------------------------------- reading


def load(rel: str) -> dict:
    """A result file, by its path under ``benchmarks/results/`` (or from the root, or absolute)."""
    if Path(rel).is_absolute():
        path = Path(rel)
    else:
        path = ROOT / (rel if rel.startswith(RESULTS) else f"{RESULTS}/{rel}")
    try:
        return json.loads(path.read_text())
    except FileNotFoundError as e:
        raise FiguresError(f"result file {rel} is missing") from e
    except json.JSONDecodeError as e:
        raise FiguresError(f"result file {rel} is not JSON: {e}") from e


#: The run that became the shipped ``default.pt`` (the same bytes), as the result files name it.
SHIPPED_RUN = "runs/stage10p/best.pt"
SHIPPED = "lwplan_ompl/data/models/default.pt"


def command_of(d: dict, default: str) -> str:
    """A result file's recorded command, with the shipped checkpoint named by its package path."""
    return str(d.get("command") or default).replace(SHIPPED_RUN, SHIPPED)


def num(x) -> float:
    """A summary value as a float: 'inf' strings and None (undefined) handled."""
    if x is None:
        return math.nan
    if isinstance(x, str):
        return float(x)  # "inf", "-inf", "nan"
    return float(x)


def kind_of(label: str) -> tuple[str, str]:
    """(kind, base planner) of a row name."""
    for prefix, kind, _ in KINDS:
        if label.startswith(prefix):
            return kind, label[len(prefix) :]
    return "unguided", label


def ratio(a: float, b: float) -> float:
    """a / b with the summary's 'never' rules: inf/inf undefined, a never -> inf, b never -> 0."""
    if math.isnan(a) or math.isnan(b) or (math.isinf(a) and math.isinf(b)):
        return math.nan
    if math.isinf(a):
        return math.inf
    if math.isinf(b):
        return 0.0
    if b <= 0:
        return math.nan if a > 0 else 1.0
    return a / b


def median(values: list[float]) -> float:
    """Median over tasks of ratios (NaN dropped; inf allowed; NaN if nothing is left)."""
    vals = sorted(v for v in values if not math.isnan(v))
    if not vals:
        return math.nan
    if any(math.isinf(v) for v in vals):
        n = len(vals)
        mid = vals[(n - 1) // 2 : n // 2 + 1]
        return math.inf if any(math.isinf(v) for v in mid) else statistics.fmean(mid)
    return statistics.median(vals)


class Setting:
    """One range setting of one suite: per-task medians and the best unguided baseline."""

    def __init__(self, suite: str, rng: str, data: dict, meta: dict):
        self.suite, self.range, self.meta = suite, rng, meta
        self.per_task: dict[str, dict[str, dict]] = data["per_task"]
        self.family: dict[str, str] = data.get("task_family", {})
        self.tasks = [t for t in meta.get("task_names", []) if t in self.per_task] or sorted(
            self.per_task
        )
        self.labels = list(dict.fromkeys(lab for t in self.tasks for lab in self.per_task[t]))
        self.picked = {
            kind: e.get("planner")
            for kind, e in data.get("headlines", {}).get("best_guided", {}).items()
            if isinstance(e, dict)
        }

    def value(self, task: str, label: str, key: str = "near_time") -> float:
        entry = self.per_task[task].get(label)
        return math.nan if entry is None else num(entry.get(key))

    def baseline(self, task: str) -> tuple[str, float]:
        """(planner, time to near-opt) of the best unguided baseline that ran on ``task``."""
        cands = [
            (self.value(task, b), b)
            for b in BASELINES
            if b in self.per_task[task] and not math.isnan(self.value(task, b))
        ]
        if not cands:
            return "", math.nan
        v, b = min(cands)
        return b, v

    def vs_baseline(self, label: str, tasks: list[str] | None = None) -> dict[str, float]:
        return {t: ratio(self.value(t, label), self.baseline(t)[1]) for t in tasks or self.tasks}

    def vs_twin(self, label: str, key: str) -> dict[str, float]:
        base = kind_of(label)[1]
        return {t: ratio(self.value(t, label, key), self.value(t, base, key)) for t in self.tasks}

    def rows_of(self, kind: str) -> list[str]:
        return [lab for lab in self.labels if kind_of(lab)[0] == kind]

    def best(self, kind: str) -> str | None:
        """The row of ``kind`` the summary names best against the baseline, or else the one with
        the smallest median over tasks of its ratio to the baseline (then the smallest worst
        finite task)."""
        rows = self.rows_of(kind)
        if self.picked.get(kind) in rows:
            return self.picked[kind]
        scored = []
        for lab in rows:
            vals = list(self.vs_baseline(lab).values())
            m = median(vals)
            if not math.isnan(m):
                finite = [v for v in vals if not math.isnan(v) and not math.isinf(v)]
                scored.append((m, max(finite, default=math.inf), lab))
        return min(scored)[2] if scored else None

    def families(self) -> list[str]:
        return list(dict.fromkeys(self.family.get(t, t) for t in self.tasks))

    def tasks_of(self, family: str) -> list[str]:
        return [t for t in self.tasks if self.family.get(t, t) == family]


def suite_settings(suite: str) -> dict[str, Setting]:
    data = load(SUITES[suite][1])
    meta = data.get("meta", {})
    order = data.get("settings_order") or list(data["settings"])
    return {r: Setting(suite, r, data["settings"][r], meta) for r in order}


# ----------------------------------------------------------------------------- formatting


def fx(r: float) -> str:
    """A ratio: 'never' (only the guided side never got there), 'only guided' (only the
    unguided side never did), '-' (both never)."""
    if math.isnan(r):
        return "-"
    if math.isinf(r):
        return "never"
    if r == 0:
        return "only guided"
    return f"{r:.1f}x" if r >= 10 else f"{r:.2f}x"


def fms(s: float) -> str:
    if math.isnan(s):
        return "-"
    if math.isinf(s):
        return "never"
    ms = s * 1000
    if ms < 1:
        return f"{ms:.1f} ms"
    if ms < 1000:
        return f"{ms:.0f} ms"
    return f"{s:.2f} s"


def f3(x) -> str:
    return "-" if x is None else f"{float(x):.3f}"


def spread(values: list[float]) -> str:
    """Median of per-task ratios; with several tasks also the range of the finite ones, the
    count of faster tasks and those only one side reached."""
    both = sum(math.isnan(v) for v in values)
    vals = [v for v in values if not math.isnan(v)]
    if not vals:
        return "both never" if values else "-"
    m = median(vals)
    if len(vals) == 1:
        return fx(m) + (f" ({both} both never)" if both else "")
    finite = [v for v in vals if 0 < v < math.inf]
    details = []
    if len(finite) > 1:
        details.append(f"{fx(min(finite))}-{fx(max(finite))}")
    details.append(f"faster on {sum(v < 1 for v in vals)} of {len(vals)}")
    zeros = sum(v == 0 for v in vals)
    if zeros:
        details.append(f"only guided reached {zeros}")
    infs = sum(math.isinf(v) for v in vals)
    if infs:
        details.append(f"guided never reached {infs}")
    if both:
        details.append(f"{both} both never")
    return f"{fx(m)} ({'; '.join(details)})"


def verdict(r: float) -> str:
    if math.isnan(r):
        return "-"
    if r <= 0.9:
        return "helps"
    if r < 1.1:
        return "about even"
    return "hurts"


def table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def suite_line(suite: str, meta: dict) -> str:
    cmd, path = SUITES[suite]
    parts = [
        f"{meta.get('tasks', '?')} tasks",
        f"{meta.get('runs', '?')} runs per planner and task",
        f"{meta.get('time', '?')} s per run",
        f"bias {meta.get('bias', '?')}",
    ]
    host = meta.get("host")
    if host:
        parts.append(f"on {host}")
    return f"`{cmd}` ({', '.join(parts)}): `{path}`"


# ----------------------------------------------------------------------------- blocks


def block_guidance_when() -> str:
    """README: per suite and map type, does guidance help (OMPL's default range first)."""
    rows, notes = [], []
    have_route = False
    sources = []
    for suite in SUITES:
        settings = suite_settings(suite)
        default = settings.get("default") or next(iter(settings.values()))
        paper = settings.get("paper")
        g = default.best("guided")
        rt = default.best("route")
        gp = paper.best("guided") if paper else None
        have_route |= rt is not None
        note = f"{suite}: {g or '-'}"
        if rt:
            note += f", {rt}"
        if gp:
            note += f"; paper step {gp}"
        notes.append(note)
        sources.append(suite_line(suite, default.meta))
        for fam in default.families():
            tasks = default.tasks_of(fam)
            base = [default.baseline(t)[1] for t in tasks]
            gv = list(default.vs_baseline(g, tasks).values()) if g else []
            row = [
                f"{suite}: {fam}",
                str(len(tasks)),
                fms(median(base)),
                spread(gv),
            ]
            row.append(spread(list(default.vs_baseline(rt, tasks).values())) if rt else "")
            if paper and gp:
                row.append(
                    spread(list(paper.vs_baseline(gp, paper.tasks_of(fam) or tasks).values()))
                )
            else:
                row.append("-")
            row.append(verdict(median(gv)))
            rows.append(row)
    header = [
        "suite: map type",
        "tasks",
        "OMPL alone, default range: best unguided time",
        "default range: guided / unguided",
        "default range: route band / unguided",
        "paper step: guided / unguided",
        "at OMPL's default range",
    ]
    if not have_route:
        header.pop(4)
        for r in rows:
            r.pop(4)
    text = table(header, rows)
    text += (
        "\n\nTime to a path within 1.05x of the task's near-optimal length, per task (median of "
        "its runs, the network's inference included), as a ratio to the best of Informed RRT\\*, "
        "BIT\\*, AIT\\* and EIT\\* unguided on that task; below 1 the guided planner is faster. "
        "Several tasks: median over tasks (range; tasks faster). 'only guided': the unguided "
        "planners never got there (fewer than half of the runs); 'never': the guided one never "
        "did; 'both never': neither did. Guided planner, the best over tasks of each suite: "
        + "; ".join(notes)
        + ". Sources: "
        + "; ".join(sources)
        + "."
    )
    return text


def _suite_tables(suite: str) -> str:
    settings = suite_settings(suite)
    parts = []
    for rng, st in settings.items():
        best = {kind: st.best(kind) for _, kind, _ in KINDS}
        kinds = [k for k in ("guided", "route", "guidedraw", "oracle") if best[k]]
        header = ["task", "map type", "best unguided (time to 1.05x opt)"] + [
            f"{best[k]} / unguided" for k in kinds
        ]
        rows = []
        for t in st.tasks:
            b, v = st.baseline(t)
            row = [f"`{t}`", st.family.get(t, "-"), f"{b or '-'} {fms(v)}"]
            row += [fx(st.vs_baseline(best[k], [t])[t]) for k in kinds]
            rows.append(row)
        summary = ["**median over tasks**", "", ""] + [
            fx(median(list(st.vs_baseline(best[k]).values()))) for k in kinds
        ]
        rows.append(summary)
        title = (
            "OMPL's default range"
            if rng == "default"
            else ("the paper's 2-cell step" if rng == "paper" else f"range {rng}")
        )
        parts.append(f"**{suite} suite, {title}**\n\n" + table(header, rows))
    meta = next(iter(settings.values())).meta
    parts.append("Source: " + suite_line(suite, meta) + ".")
    return "\n\n".join(parts)


def _twin_table(suite: str) -> str:
    settings = suite_settings(suite)
    parts = []
    for rng, st in settings.items():
        kinds = [k for k in ("guided", "route", "oracle") if st.rows_of(k)]
        header = ["planner"]
        for k in kinds:
            name = {"guided": "Guided", "route": "Route", "oracle": "Oracle"}[k]
            header += [f"{name}: time to 1.05x opt", f"{name}: first solution"]
        rows = []
        bases = [lab for lab in st.labels if kind_of(lab)[0] == "unguided"]
        for base in bases:
            row, any_twin = [base], False
            for k in kinds:
                prefix = next(p for p, kk, _ in KINDS if kk == k)
                lab = prefix + base
                if lab in st.labels:
                    any_twin = True
                    for key in ("near_time", "first_time"):
                        vals = list(st.vs_twin(lab, key).values())
                        both = sum(math.isnan(v) for v in vals)
                        cell = fx(median(vals))
                        if both:
                            cell += f" ({both} both never)"
                        row.append(cell)
                else:
                    row += ["", ""]
            if any_twin:
                rows.append(row)
        title = (
            "OMPL's default range"
            if rng == "default"
            else ("the paper's 2-cell step" if rng == "paper" else f"range {rng}")
        )
        parts.append(
            f"**{suite} suite, {title}**: guided row / its unguided twin, median over "
            "tasks of the per-task ratio\n\n" + table(header, rows)
        )
    return "\n\n".join(parts)


def block_suite_quick() -> str:
    return _suite_tables("quick")


def block_suite_real() -> str:
    return _suite_tables("real")


def block_twins_quick() -> str:
    return (
        _twin_table("quick")
        + "\n\nSource: "
        + suite_line("quick", next(iter(suite_settings("quick").values())).meta)
        + "."
    )


def block_twins_real() -> str:
    return (
        _twin_table("real")
        + "\n\nSource: "
        + suite_line("real", next(iter(suite_settings("real").values())).meta)
        + "."
    )


def block_large_map() -> str:
    d = load(LARGE_FILE)
    b = d["this_branch"]
    rows = [
        ["load the map (`load_map`)", f"{b['load']['s']:.2f} s", f"{b['load']['mb']:.0f} MB"],
        [
            "build the setup (`make_setup`)",
            f"{b['setup']['s']:.2f} s",
            f"{b['setup']['mb']:.0f} MB",
        ],
        [
            "guidance (`GuidanceMap.from_model`, route band included)",
            f"{b['guidance']['s']:.2f} s (inference {b['guidance']['inference_time_s']:.2f} s)",
            f"{b['guidance']['mb']:.0f} MB",
        ],
        [
            f"plan ({d.get('planner', 'guided RRT*')})",
            f"{b['plan']['s']:.2f} s, solved: {'yes' if b['plan']['solved'] else 'no'}",
            f"{b['plan']['mb']:.0f} MB",
        ],
    ]
    n = len(d.get("runs", []))
    text = table(["phase", "wall time", "memory above the level before it"], rows)
    text += (
        f"\n\n{d.get('what', '').split(':')[0]}; medians of {n} fresh processes on "
        f"{d.get('machine', {}).get('cpus', '?')} CPUs. The network sees the map shrunk to its "
        f"128-cell input. Source: `{command_of(d, 'python -m benchmarks.large_map')} "
        f"--repeats {n}`: `{RESULTS}/{LARGE_FILE}`."
    )
    return text


def block_huge_map() -> str:
    d = load(HUGE_FILE)
    rows = []
    for mode, label in (("unguided", "`--no-guidance`"), ("guided", "the shipped model")):
        r = d["runs"][mode]
        rows.append(
            [
                label,
                f"{r['wall_s']:.2f} s (target {r['target_s']:g} s)",
                f"{r['peak_mb']:,.0f} MB (target {r['target_mb']:,.0f} MB)",
                "met" if r["met"] else "not met",
            ]
        )
    text = table(["`lwplan plan`", "wall time, start to exit", "peak memory", "target"], rows)
    text += (
        f"\n\n{d['map']}, start and goal 250 m apart, `--time {d['time_limit_s']:g}`; one "
        f"process each on {d.get('host', '?')}. Source: `python -m benchmarks.huge_map`: "
        f"`{RESULTS}/{HUGE_FILE}`."
    )
    return text


def block_route_speed() -> str:
    d = load(ROUTE_SPEED_FILE)
    groups: dict[tuple[int, int], list[str]] = {}
    for name, m in d["maps"].items():
        groups.setdefault(tuple(m["shape"]), []).append(name)

    def span(names: list[str], search: str, when: str) -> str:
        ms = [d["maps"][n][search][when]["wall_ms_median"] for n in names]
        lo, hi = min(ms), max(ms)
        return f"{lo:.1f} ms" if round(lo, 1) == round(hi, 1) else f"{lo:.1f}-{hi:.1f} ms"

    rows = []
    for shape, names in sorted(groups.items()):
        row = [", ".join(f"`{n}`" for n in names), f"{shape[0]} x {shape[1]}"]
        for when in ("warm", "cold"):
            row.append(f"{span(names, 'compiled', when)} ({span(names, 'scikit-image', when)})")
        rows.append(row)
    head = ["map", "cells", "set-up, warm grid", "fresh grid"]
    text = table(head, rows)
    target = d.get("targets_ms", {}).get("256x256")
    text += (
        "\n\nMedian wall-clock time of a `GuidanceMap.route` call with the compiled route search "
        "(with scikit-image's `MCP_Geometric`, the fallback without the compiled part, in "
        f"brackets; timed in turns in one run on a machine with {d['machine']['cpus']} CPUs, "
        f"load average {d['machine']['load_average_at_end']:g} at the end)"
        + (f"; set-up target {target:g} ms on a 256 x 256 map" if target else "")
        + f". Source: `{d.get('command', 'python -m benchmarks.route_speed')}`: "
        f"`{RESULTS}/{ROUTE_SPEED_FILE}`."
    )
    return text


def _net_rows(sets) -> list[list[str]]:
    rows = []
    for label, data, f in sets:
        d = load(f)
        args = f"--data {data} --split {d.get('split', 'test')} --repeats {d.get('repeats', 3)}"
        rows.append(
            [
                label,
                str(d.get("n", "-")),
                f3(d.get("miou")),
                f3(d.get("mdice")),
                f3(d.get("connectivity")),
                f"`{RESULTS}/{f}` (`{args}`)",
            ]
        )
    return rows


NET_HEADER = [
    "evaluation set",
    "scenarios",
    "mIoU",
    "mDice",
    "connectivity",
    "result file (`lwplan-eval-net` arguments)",
]


def block_net_test() -> str:
    text = table(NET_HEADER, _net_rows(NET_TEST))
    text += (
        "\n\nOne forward pass per scenario (no test-time augmentation); prediction and ground "
        "truth binarised at 0.5, IoU and Dice per scenario, averaged; connectivity: the share of "
        "scenarios whose predicted region holds start and goal in one 8-connected component. "
        "Command: `lwplan-eval-net lwplan_ompl/data/models/default.pt ARGUMENTS --json` "
        "with each row's arguments; the datasets are made by `lwplan-datagen` (commands in "
        "the model card)."
    )
    return text


def block_net_val() -> str:
    text = table(NET_HEADER, _net_rows(NET_VAL))
    text += (
        "\n\nThe sets that chose the epoch (validation, not test; `val16k` is a dataset of its "
        "own, whose one split is called `train`). Command: `lwplan-eval-net "
        "lwplan_ompl/data/models/default.pt ARGUMENTS --json` with each row's arguments."
    )
    return text


def block_net_families() -> str:
    d = load(NET_TEST[0][2])
    fams = d.get("per_family", {})
    rows = [
        [
            name,
            str(int(f.get("n", 0))),
            f3(f.get("miou")),
            f3(f.get("mdice")),
            f3(f.get("connectivity")),
        ]
        for name, f in fams.items()
    ]
    return table(["family", "scenarios", "mIoU", "mDice", "connectivity"], rows) + (
        f"\n\nSource: `{RESULTS}/{NET_TEST[0][2]}` (the first row of the test table)."
    )


def block_net_speed() -> str:
    d = load(NET_TEST[0][2])
    o = load(ONNX_FILE)
    lat = o.get("latency_batch1", {})
    rows = [
        ["parameters", f"{d['params']:,}", f"UNet baseline {d['baseline']['params']:,}"],
        [
            "GFLOPs per 128 x 128 pass",
            f"{d['gflops_128']:.3f}",
            f"UNet {d['baseline']['gflops_128']:.1f}",
        ],
        [
            "PyTorch, batch 1, 2 threads, 128 / 256 cells",
            f"{d['cpu_ms_128']:.1f} / {d['cpu_ms_256']:.1f} ms",
            f"UNet {d['baseline']['cpu_ms_128']:.0f} / {d['baseline']['cpu_ms_256']:.0f} ms",
        ],
    ]
    for threads in (1, 2):
        cells = [lat.get(f"{s}_threads{threads}") for s in (64, 128, 256)]
        if all(cells):
            rows.append(
                [
                    f"ONNX Runtime, batch 1, {threads} thread{'s' if threads > 1 else ''}, 64 / 128 / 256 cells",
                    " / ".join(f"{c['onnx_ms']:.1f}" for c in cells) + " ms",
                    "PyTorch " + " / ".join(f"{c['torch_ms']:.1f}" for c in cells) + " ms",
                ]
            )
    fp = o.get("fresh_process_plan", {})
    if "onnx" in fp and "torch" in fp:
        rows.append(
            [
                "a fresh `lwplan plan` process (import, inference, plan)",
                f"{fp['onnx']['wall_s']:.2f} s, {fp['onnx']['peak_rss_mb']:.0f} MB peak (ONNX Runtime)",
                f"PyTorch {fp['torch']['wall_s']:.2f} s, {fp['torch']['peak_rss_mb']:.0f} MB",
            ]
        )
    agree = o.get("agreement", {})
    if agree:
        worst = max(v["max_abs_diff"] for v in agree.values())
        same = min(v["thresholded_identical_fraction"] for v in agree.values())
        rows.append(
            [
                "ONNX vs PyTorch, largest difference of a cell (64-512 cells)",
                f"{worst:.1e}",
                f"thresholded regions identical on {same * 100:.4g} % of cells",
            ]
        )
    text = table(["figure", "value", "for comparison"], rows)
    text += (
        f"\n\nSources: `lwplan-eval-net` of the test table's first row (`{RESULTS}/{NET_TEST[0][2]}`"
        f", {d.get('cpu_threads', '?')} threads); `{command_of(o, 'python -m benchmarks.onnx_speed')}` "
        f"(`{RESULTS}/{ONNX_FILE}`, run with model 0.8, which has the same architecture and size; "
        "latency does not depend on the weights). Timings are of a shared 2-core cloud machine."
    )
    return text


def block_tta() -> str:
    d = load(TTA_FILE)
    t = load(TTA_TEST_FILE)
    fig = d["figures"]
    names = {
        "identity": "1 (default)",
        "mirror2": "2 (mirror)",
        "turns4": "4 (quarter turns)",
        "d8": "8 (turns and mirrors)",
    }
    rows = [
        [names[k], f3(fig[k]["miou"]), f3(fig[k]["mdice"]), f3(fig[k]["connectivity"])]
        for k in names
        if k in fig
    ]
    text = table(["views averaged", "mIoU", "mDice", "connectivity"], rows)
    text += (
        f"\n\nOn the validation maps, {d.get('n')} scenarios: `{command_of(d, '')}` "
        f"(`{RESULTS}/{TTA_FILE}`). On the `gen_s13` test split with eight views: "
        f"{f3(t['miou'])} / {f3(t['mdice'])} / {f3(t['connectivity'])} at "
        f"{t['cpu_ms_128']:.0f} ms per task (PyTorch, 2 threads) "
        f"(`lwplan-eval-net ... --split test --tta --json`, `{RESULTS}/{TTA_TEST_FILE}`)."
    )
    return text


def block_planning_check() -> str:
    rows = []
    for label, f in PLANNING_CHECKS:
        d = load(f)
        r = d["ranges"]
        cells = [label]
        for rng in ("default", "paper"):
            x = r.get(rng, {})
            cells.append(
                f"{x.get('median_ratio', math.nan):.3f}x ({x.get('faster', 0):g} of {d.get('tasks')} "
                f"tasks faster; never reached: {x.get('never_new', 0)} vs {x.get('never_old', 0)})"
            )
        cells.append(f"`{RESULTS}/{f}`")
        rows.append(cells)
    text = table(
        [
            "tasks",
            "default range: model 1.0 / model 0.9",
            "paper step: model 1.0 / model 0.9",
            "result file",
        ],
        rows,
    )
    text += (
        "\n\nGuided RRT\\*'s time to 1.05x the near-optimal length, model 1.0 over model 0.9, "
        "median over tasks of the per-task ratio, mean over the four pairings of two sittings "
        "per model (tasks faster: mean over the pairings; `python -m benchmarks.studies.model_compare NEW_A.json NEW_B.json --old OLD_A.json "
        "OLD_B.json`, each sitting made by `python -m benchmarks.studies.repair_options`; the exact "
        "commands are in each file's `command`)."
    )
    return text


#: Earlier models: (version, what changed, result file on the `gen_s13` test split or None).
LINEAGE = (
    ("0.1", "first model: 2,400 generated scenarios, L1 + Dice from scratch", None),
    (
        "0.2",
        "fine-tuned on 9,600 generated scenarios; no adversarial term",
        "net_eval_test_s13_model0.2.json",
    ),
    ("0.3", "three datasets at once, warehouse floors added", "net_eval_test_s13_model0.3.json"),
    ("0.4", "first new maps of a 16,000-scenario job", "net_eval_test_s13_model0.4.json"),
    ("0.5", "all of that job's new maps", "net_eval_test_s13_model0.5.json"),
    ("0.6", "a fourth dataset of unseen maps", "net_eval_test_s13_model0.6.json"),
    ("0.7", "the fourth dataset grown", "net_eval_test_s13_model0.7.json"),
    ("0.8", "new maps only", "net_eval_test_s13_model0.8.json"),
    (
        "0.9",
        "plus 8,704 maps labelled by model 0.8's eight-view mean",
        "net_eval_test_s13_model0.9.json",
    ),
    (
        "1.0",
        "model 0.9 trained 7 more epochs on the ground-truth datasets (shipped)",
        "net_eval_test_s13_model1.0.json",
    ),
)
TRAIN_LOG = "training/model1.0.csv"
TRAIN_CONFIG = "training/model1.0_config.json"


def block_lineage() -> str:
    rows = []
    for version, what, f in LINEAGE:
        if f is None:
            rows.append([f"model {version}", what, "-", "-", "-"])
            continue
        d = load(f)
        rows.append(
            [
                f"model {version}",
                what,
                f3(d.get("miou")),
                f3(d.get("connectivity")),
                f"`{RESULTS}/{f}`",
            ]
        )
    text = table(["version", "what changed", "mIoU", "connectivity", "result file"], rows)
    return text + (
        "\n\nEach model continues the one before it. Figures on the `gen_s13` test split (320 "
        "scenarios, `lwplan-eval-net CKPT --data data/gen_s13 --split test --repeats 10 --json`); "
        "model 0.1 was not scored on it. The decisions behind each step: "
        "[docs/history/models.md](docs/history/models.md)."
    )


def block_training() -> str:
    import csv

    path = ROOT / RESULTS / TRAIN_LOG
    try:
        rows = list(csv.DictReader(path.open()))
    except FileNotFoundError as e:
        raise FiguresError(f"result file {RESULTS}/{TRAIN_LOG} is missing") from e
    cfg = load(TRAIN_CONFIG)
    n = cfg["dataset"]["n_train"]
    secs = [float(r["seconds"]) for r in rows]
    best = cfg.get("result", {}).get("best_epoch")
    last = rows[-1]
    parts = " + ".join(f"{p['n_train']:,}" for p in cfg["dataset"]["parts"])
    out = [
        ["training scenarios", f"{n:,} ({parts})"],
        ["validation scenarios (pick the epoch)", f"{cfg['dataset']['n_val']:,}"],
        ["epochs, batch size", f"{len(rows)}, {cfg['batch_size']}"],
        [
            "losses",
            f"L1 x {cfg['lambda_l1']:g} + soft Dice x {cfg['lambda_dice']:g}, adversarial x {cfg['lambda_gan']:g}",
        ],
        [
            "optimiser",
            f"Adam, betas {cfg['betas'][0]:g} / {cfg['betas'][1]:g}, learning rate {cfg['lr_g']:g}, {cfg['lr_schedule']} schedule",
        ],
        ["augmentation", "quarter turns and flips" if cfg.get("augment") else "none"],
        ["precision, device, threads", f"{cfg['precision']}, {cfg['device']}, {cfg['threads']}"],
        [
            "seconds per epoch",
            f"{min(secs):.0f}-{max(secs):.0f} ({min(secs) / n * 1000:.0f}-{max(secs) / n * 1000:.0f} s per 1,000 scenarios)",
        ],
        ["epoch kept", f"{best} (validation mIoU {float(last['val_miou']):.4f} at the last epoch)"],
    ]
    return table(["", "model 1.0"], out) + (
        f"\n\nSource: the run's `log.csv` and `config.json`, committed as `{RESULTS}/{TRAIN_LOG}` "
        f"and `{RESULTS}/{TRAIN_CONFIG}`."
    )


BLOCKS: dict[str, Callable[[], str]] = {
    "lineage": block_lineage,
    "training": block_training,
    "guidance-when": block_guidance_when,
    "suite-quick": block_suite_quick,
    "suite-real": block_suite_real,
    "twins-quick": block_twins_quick,
    "twins-real": block_twins_real,
    "large-map": block_large_map,
    "huge-map": block_huge_map,
    "route-speed": block_route_speed,
    "net-test": block_net_test,
    "net-val": block_net_val,
    "net-families": block_net_families,
    "net-speed": block_net_speed,
    "tta": block_tta,
    "planning-check": block_planning_check,
}


# ----------------------------------------------------------------------------- documents


def render(text: str, cache: dict[str, str] | None = None) -> str:
    """``text`` with every marked block regenerated."""
    cache = {} if cache is None else cache

    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name not in BLOCKS:
            raise FiguresError(f"unknown figures block {name!r} (known: {', '.join(BLOCKS)})")
        if name not in cache:
            cache[name] = BLOCKS[name]().rstrip("\n")
        return f"{m.group(1)}{cache[name]}\n{m.group(4)}"

    return MARKER.sub(sub, text)


def blocks_in(text: str) -> list[str]:
    return [m.group("name") for m in MARKER.finditer(text)]


def _renders(files=None):
    """(file name, path, committed text, generated text) of every existing doc file."""
    cache: dict[str, str] = {}
    for rel in files or DOC_FILES:
        path = ROOT / rel
        if path.exists():
            text = path.read_text()
            yield rel, path, text, render(text, cache)


def check(files=None) -> list[str]:
    """Names 'FILE: block' of every block whose committed text differs from the generated."""
    stale = []
    for rel, _, text, new in _renders(files):
        if new != text:
            old_blocks = {m.group("name"): m.group("body") for m in MARKER.finditer(text)}
            for m in MARKER.finditer(new):
                if old_blocks.get(m.group("name")) != m.group("body"):
                    stale.append(f"{rel}: {m.group('name')}")
    return stale


def write(files=None) -> list[str]:
    """Rewrite the blocks of ``files`` (default :data:`DOC_FILES`); the files changed."""
    changed = []
    for rel, path, text, new in _renders(files):
        if new != text:
            atomic_write_text(path, new)
            changed.append(rel)
    return changed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.docs_figures",
        description="Regenerate (--write) or verify (--check) the figure tables between "
        "'<!-- figures:NAME -->' markers in " + ", ".join(DOC_FILES) + " from "
        "the committed files under benchmarks/results/.",
    )
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--check", action="store_true", help="exit 1 if a block differs")
    g.add_argument("--write", action="store_true", help="rewrite the blocks in place")
    g.add_argument("--show", metavar="NAME", choices=sorted(BLOCKS), help="print one block")
    args = ap.parse_args(argv)
    try:
        if args.show:
            print(BLOCKS[args.show]())
            return 0
        if args.write:
            changed = write()
            print("rewrote: " + ", ".join(changed) if changed else "all figures up to date")
            return 0
        stale = check()
    except FiguresError as e:
        print(f"docs_figures: {e}", file=sys.stderr)
        return 2
    if stale:
        print(
            "figures out of date (run python -m benchmarks.docs_figures --write):", file=sys.stderr
        )
        for s in stale:
            print(f"  {s}", file=sys.stderr)
        return 1
    print("all figures match the committed result files")
    return 0


if __name__ == "__main__":
    sys.exit(main())
