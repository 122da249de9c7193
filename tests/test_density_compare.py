"""benchmarks.studies.density_compare: per-task ratios, 'never' handling, bad input."""

from __future__ import annotations

import json
import math

import pytest

from benchmarks.studies import density_compare as dc


def _summary(path, times: dict[str, object]) -> None:
    per_task = {
        t: {row: {"near_time": v, "success_rate": 1.0} for row in dc.ROWS} for t, v in times.items()
    }
    path.mkdir()
    doc = {"settings": {"default": {"per_task": per_task}}}
    (path / "summary.json").write_text(json.dumps(doc))


def test_task_ratio_counts_never_as_never() -> None:
    assert dc.task_ratio({"near_time": 2.0}, {"near_time": 1.0}) == 0.5
    assert dc.task_ratio({"near_time": "inf"}, {"near_time": 1.0}) == 0.0
    assert dc.task_ratio({"near_time": 1.0}, {"near_time": None}) == math.inf
    assert math.isnan(dc.task_ratio({"near_time": "inf"}, {"near_time": "inf"}))


def test_compare_each_task_once(tmp_path, capsys) -> None:
    _summary(tmp_path / "off", {"a": 1.0, "b": 1.0, "c": "inf", "d": 1.0})
    _summary(tmp_path / "on", {"a": 0.5, "b": 3.0, "c": 1.0, "d": "inf"})
    assert dc.main([str(tmp_path / "off"), str(tmp_path / "on")]) == 0
    out = capsys.readouterr().out
    # ratios 0.5, 3, 0 (only on), inf (only off): median 1.75, 2 faster, 2 slower
    assert "Guided-RRTstar: median 1.75, on faster 2, slower 2" in out


@pytest.mark.parametrize("which", ["odd", "missing"])
def test_bad_input(tmp_path, capsys, which) -> None:
    _summary(tmp_path / "off", {"a": 1.0})
    argv = [str(tmp_path / "off")] if which == "odd" else [str(tmp_path / "off"), str(tmp_path)]
    assert dc.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("density_compare: ") and "\n" not in err
