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
import math
import re
import sys
from collections.abc import Callable

from benchmarks.figures_base import (  # noqa: F401 (ROOT, RESULTS, num: the module's names)
    RESULTS,
    ROOT,
    FiguresError,
    command_of,
    fms,
    fx,
    load,
    median,
    num,
    ratio,
    table,
)
from benchmarks.model_figures import (
    block_lineage,
    block_net_families,
    block_net_speed,
    block_net_test,
    block_net_val,
    block_planning_check,
    block_training,
    block_tta,
)
from nets.fileio import atomic_write_text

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
    "real-hard": ("lwplan-bench --suite real --part hard", f"{RESULTS}/real-hard/summary.json"),
}

#: The shipped model's evaluation files: (set, split and size label, file).
LARGE_FILE = "large_map.json"
HUGE_FILE = "huge_map.json"
ROUTE_SPEED_FILE = "route_speed.json"

MARKER = re.compile(
    r"(<!-- figures:(?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- /figures:(?P=name) -->)",
    re.S,
)


# ----------------------------------------------------------------------------- reading


#: The run that became the shipped ``default.pt`` (the same bytes), as the result files name it.


def kind_of(label: str) -> tuple[str, str]:
    """(kind, base planner) of a row name."""
    for prefix, kind, _ in KINDS:
        if label.startswith(prefix):
            return kind, label[len(prefix) :]
    return "unguided", label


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
    shown: set[str] = set()  # a task in two suites (the large map) is shown once, the first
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
            tasks = [t for t in default.tasks_of(fam) if t not in shown]
            if not tasks:
                continue
            shown.update(tasks)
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


def _twins(suite: str) -> str:
    return (
        _twin_table(suite)
        + "\n\nSource: "
        + suite_line(suite, next(iter(suite_settings(suite).values())).meta)
        + "."
    )


def block_twins_quick() -> str:
    return _twins("quick")


def block_twins_real() -> str:
    return _twins("real")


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
        "(in brackets: the same call searching with scikit-image's `MCP_Geometric`, as without "
        f"the compiled part; timed in turns in one run on a machine with {d['machine']['cpus']} CPUs, "
        f"load average {d['machine']['load_average_at_end']:g} at the end)"
        + (f"; set-up target {target:g} ms on a 256 x 256 map" if target else "")
        + f". Source: `{d.get('command', 'python -m benchmarks.route_speed')}`: "
        f"`{RESULTS}/{ROUTE_SPEED_FILE}`."
    )
    return text


BLOCKS: dict[str, Callable[[], str]] = {
    "lineage": block_lineage,
    "training": block_training,
    "guidance-when": block_guidance_when,
    "suite-quick": block_suite_quick,
    "suite-real": block_suite_real,
    "twins-quick": block_twins_quick,
    "twins-real": block_twins_real,
    "suite-real-hard": lambda: _suite_tables("real-hard"),
    "twins-real-hard": lambda: _twins("real-hard"),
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
