"""The documentation's figures match the committed result files, and the README's example runs.

Fast: reads JSON files and runs one 1-second plan.
"""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys

import pytest

from benchmarks import docs_figures as F


def test_committed_docs_match_the_result_files():
    stale = F.check()
    assert not stale, (
        "figures out of date, run `python -m benchmarks.docs_figures --write`: " + ", ".join(stale)
    )


def test_every_doc_file_has_its_blocks():
    readme = (F.ROOT / "README.md").read_text()
    assert "guidance-when" in F.blocks_in(readme)
    results = F.ROOT / "docs" / "results.md"
    assert {"suite-quick", "suite-real", "large-map", "net-test"} <= set(
        F.blocks_in(results.read_text())
    )


def _same(a: float, b) -> bool:
    b = F.num(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


@pytest.mark.parametrize("suite", list(F.SUITES))
def test_ratios_are_the_summarys_own(suite):
    """Per-task ratios to the best baseline computed here equal those the summary stored."""
    data = F.load(F.SUITES[suite][1])
    for rng, st in F.suite_settings(suite).items():
        stored = data["settings"][rng]["headlines"]["vs_best_baseline"]
        assert stored
        for label, entry in stored.items():
            mine = st.vs_baseline(label)
            for task, value in entry["per_task"].items():
                assert _same(mine[task], value), (suite, rng, label, task, mine[task], value)
            assert _same(F.median(list(mine.values())), entry["median_over_tasks"])


def _with_route_rows(tmp_path, suite: str) -> str:
    """A copy of a committed summary with Route-* rows added (copies of the Guided-* rows,
    times doubled), as a rerun with the route-band baseline would have them."""
    data = json.loads((F.ROOT / F.SUITES[suite][1]).read_text())
    for setting in data["settings"].values():
        setting.get("headlines", {}).get("best_guided", {}).pop("route", None)
        for rows in setting["per_task"].values():
            for label in list(rows):
                if label.startswith("Guided-"):
                    entry = copy.deepcopy(rows[label])
                    nt = F.num(entry.get("near_time"))
                    entry["near_time"] = "inf" if math.isinf(nt) else 2 * nt
                    rows["Route-" + label[len("Guided-") :]] = entry
    path = tmp_path / f"{suite}.json"
    path.write_text(json.dumps(data))
    return str(path)


def test_route_rows_get_their_own_column(tmp_path, monkeypatch):
    suites = {s: (cmd, _with_route_rows(tmp_path, s)) for s, (cmd, _) in F.SUITES.items()}
    monkeypatch.setattr(F, "SUITES", suites)
    text = F.block_guidance_when()
    header = text.splitlines()[0]
    assert "route band / unguided" in header
    assert "Route-" in text
    quick = F.block_suite_quick()
    assert re.search(r"\| Route-\w+ / unguided \|", quick)
    # the route copy is twice as slow as its guided original on every task
    st = F.suite_settings("quick")["default"]
    g, r = st.best("guided"), st.best("route")
    assert r == "Route-" + g[len("Guided-") :]
    for t in st.tasks:
        a, b = st.vs_baseline(g, [t])[t], st.vs_baseline(r, [t])[t]
        if 0 < a < math.inf:
            assert b == pytest.approx(2 * a)
    assert "Route" in F.block_twins_quick()


def test_without_route_rows_no_route_column(tmp_path, monkeypatch):
    """A summary without Route-* rows (as before they existed) gets no route column."""
    suites = {}
    for suite, (cmd, rel) in F.SUITES.items():
        data = json.loads((F.ROOT / rel).read_text())
        for setting in data["settings"].values():
            for rows in setting["per_task"].values():
                for label in [lab for lab in rows if lab.startswith("Route-")]:
                    del rows[label]
            setting.get("headlines", {}).get("best_guided", {}).pop("route", None)
        path = tmp_path / f"{suite}.json"
        path.write_text(json.dumps(data))
        suites[suite] = (cmd, str(path))
    monkeypatch.setattr(F, "SUITES", suites)
    assert "route band" not in F.block_guidance_when().splitlines()[0]
    assert "Route-" not in F.block_suite_real()


def test_unknown_block_is_refused():
    with pytest.raises(F.FiguresError, match="unknown figures block"):
        F.render("<!-- figures:nope -->\n<!-- /figures:nope -->\n")


def test_missing_result_file_is_one_line(monkeypatch, capsys):
    monkeypatch.setattr(F, "LARGE_FILE", "no_such_file.json")
    monkeypatch.setattr(F, "DOC_FILES", ("docs/results.md",))
    assert F.main(["--check"]) == 2
    err = capsys.readouterr().err
    assert "no_such_file.json is missing" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_readme_example_runs():
    """The README's Python example reaches a planned path as written (repository root)."""
    readme = (F.ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", readme, re.S).group(1)
    assert len(code.strip().splitlines()) <= 15
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=F.ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "path of" in out.stdout and "samples came from the guidance map" in out.stdout


def test_readme_cli_table_names_every_console_script():
    text = (F.ROOT / "pyproject.toml").read_text()
    section = re.search(r"^\[project\.scripts\]\n(.*?)(?:^\[|\Z)", text, re.S | re.M).group(1)
    scripts = re.findall(r"^([A-Za-z0-9_-]+)\s*=", section, re.M)
    assert scripts
    readme = (F.ROOT / "README.md").read_text()
    rows = [line for line in readme.splitlines() if line.startswith("| `")]
    missing = [
        s
        for s in scripts
        if not any(r.startswith(f"| `{s} ") or r.startswith(f"| `{s}`") for r in rows)
    ]
    assert not missing, f"README's command table lacks {missing}"
