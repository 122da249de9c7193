from __future__ import annotations

import json

import numpy as np
import pytest

import lwplan_ompl as L
from lwplan_ompl.cli import main
from tests.conftest import DEMO_MAPS, dense_segment_hits

DEMO = DEMO_MAPS / "demo_rooms.png"


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["RRT", "RRTstar", "InformedRRTstar", "PRM"])
def test_paths_on_a_maze_are_collision_free_by_a_dense_check(shared_data, planner):
    grid = L.load_map(shared_data / "mp_validation" / "mazes" / "800.png")
    free_cells = np.argwhere(grid.free)
    rng = np.random.default_rng(5)
    solved = 0
    for k in range(3):
        while True:
            a, b = free_cells[rng.integers(len(free_cells), size=2)]
            start = (a[1] + 0.5, a[0] + 0.5)
            goal = (b[1] + 0.5, b[0] + 0.5)
            if grid.same_component(start, goal) and np.hypot(*np.subtract(start, goal)) > 40:
                break
        res = L.plan(grid, start, goal, planner=planner, time_limit=1.0, seed=k)
        if not res.solved:
            continue
        solved += 1
        assert np.allclose(res.path[0], start) and np.allclose(res.path[-1], goal)
        for p, q in zip(res.path[:-1], res.path[1:], strict=True):
            assert not dense_segment_hits(grid.free, p, q), (planner, p, q)
    assert solved >= 1


def test_cli_json_output(capsys, tmp_path):
    out = tmp_path / "plan.png"
    rc = main(
        [
            "plan",
            str(DEMO),
            "--start",
            "10",
            "10",
            "--goal",
            "30",
            "110",
            "--planner",
            "RRT",
            "--no-guidance",
            "--time",
            "2",
            "--json",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("solved", "path_length", "path", "samples", "guided_samples", "planning_time_s"):
        assert key in d
    assert d["solved"] is True and d["samples"] > 0 and d["guided_samples"] == 0
    assert d["path"][0] == [10.0, 10.0]
    assert out.is_file() and out.stat().st_size > 1000
    assert list(tmp_path.iterdir()) == [out]  # no temporary files left


def test_cli_with_guidance_file(capsys, tmp_path):
    grid = L.load_map(DEMO)
    prob = np.zeros(grid.shape, np.float32)
    prob[5:20, 5:40] = 1
    np.save(tmp_path / "g.npy", prob)
    rc = main(
        [
            "plan",
            str(DEMO),
            "--start",
            "10",
            "10",
            "--goal",
            "35",
            "12",
            "--planner",
            "RRT",
            "--guidance",
            str(tmp_path / "g.npy"),
            "--bias",
            "0.8",
            "--json",
        ]
    )
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["guided_samples"] > 0.6 * d["samples"]
    assert d["rewire_factor"] is None  # RRT does not rewire


def test_cli_density_radius_by_default_and_off(capsys, tmp_path):
    """Guided RRT* ends with a rewire factor below OMPL's (sized for the dense guided samples),
    and with OMPL's own with --no-density-radius, as unguided RRT* does."""
    grid = L.load_map(DEMO)
    prob = np.zeros(grid.shape, np.float32)
    prob[5:20, 5:40] = 1
    np.save(tmp_path / "g.npy", prob)
    base = ["plan", str(DEMO), "--start", "10", "10", "--goal", "35", "12", "--time", "0.2"]
    base += ["--planner", "RRTstar", "--json"]
    factors = {}
    for name, extra in (
        ("unguided", ["--no-guidance"]),
        ("default", ["--guidance", str(tmp_path / "g.npy")]),
        ("off", ["--guidance", str(tmp_path / "g.npy"), "--no-density-radius"]),
    ):
        main([*base, *extra])
        factors[name] = json.loads(capsys.readouterr().out)["rewire_factor"]
    assert factors["off"] == pytest.approx(factors["unguided"])
    assert factors["default"] < 0.95 * factors["unguided"]


BAD = [
    (["plan", "nope.png", "--start", "1", "1", "--goal", "2", "2"], "no such file"),
    (["plan", str(DEMO), "--start", "-5", "10", "--goal", "30", "110"], "start .* outside the map"),
    (["plan", str(DEMO), "--start", "10", "10", "--goal", "1", "1"], "goal .* inside an obstacle"),
    (
        ["plan", str(DEMO), "--start", "10", "10", "--goal", "30", "110", "--bias", "1.5"],
        "bias factor",
    ),
    (
        ["plan", str(DEMO), "--start", "10", "10", "--goal", "30", "110", "--bias", "nan"],
        "bias factor",
    ),
    (["plan", str(DEMO), "--start", "10", "10", "--goal", "30", "110", "--time", "-1"], "--time"),
    (
        ["plan", str(DEMO), "--start", "10", "10", "--goal", "30", "110", "--planner", "AStar"],
        "unknown planner",
    ),
]


@pytest.mark.parametrize("argv, message", BAD)
def test_cli_bad_input_one_line_exit_2(capsys, argv, message):
    import re

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert re.search(message, err), err


def test_cli_bad_files(capsys, tmp_path):
    import cv2

    (tmp_path / "bad.png").write_bytes(b"garbage")
    cv2.imwrite(str(tmp_path / "px.png"), np.full((1, 1), 255, np.uint8))
    free = np.full((20, 20), 255, np.uint8)
    free[:, 10] = 0
    cv2.imwrite(str(tmp_path / "split.png"), free)
    np.save(tmp_path / "g.npy", np.ones((5, 5), np.float32))
    cases = [
        (
            [str(tmp_path / "bad.png"), "--start", "1", "1", "--goal", "2", "2"],
            "not a readable image",
        ),
        ([str(tmp_path / "px.png"), "--start", "0", "0", "--goal", "0", "0"], "too small"),
        (
            [str(tmp_path / "split.png"), "--start", "2", "2", "--goal", "15", "2"],
            "different free components",
        ),
        (
            [
                str(DEMO),
                "--start",
                "10",
                "10",
                "--goal",
                "30",
                "110",
                "--guidance",
                str(tmp_path / "g.npy"),
            ],
            "does not match",
        ),
        (
            [
                str(DEMO),
                "--start",
                "10",
                "10",
                "--goal",
                "30",
                "110",
                "--out",
                str(tmp_path / "no" / "dir.png"),
            ],
            "does not exist",
        ),
    ]
    import time

    for argv, message in cases:
        t0 = time.perf_counter()
        assert main(["plan", *argv]) == 2
        assert time.perf_counter() - t0 < 5  # refused up front, not after the time limit
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err


def test_cli_help_explains_every_option(capsys):
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    text = capsys.readouterr().out
    for opt in (
        "--start",
        "--goal",
        "--planner",
        "--guidance",
        "--no-guidance",
        "--bias",
        "--time",
        "--seed",
        "--out",
        "--json",
        "--space",
        "--range",
        "--resolution",
        "--robot-radius",
        "--tta",
    ):
        assert opt in text


@pytest.mark.slow
def test_plan_overlaps_inference_by_default_and_reports_it(tmp_path):
    """lwplan plan starts planning at once and switches to the network's map when it is ready;
    --infer-first waits for it (then no 'in use after' time); --no-repair keeps the raw map."""
    import json
    import subprocess
    import sys

    from tests.conftest import DEMO_MAPS

    base = [
        sys.executable,
        "-m",
        "lwplan_ompl.cli",
        "plan",
        str(DEMO_MAPS / "demo_rooms.png"),
        "--start",
        "10",
        "10",
        "--goal",
        "30",
        "110",
        "--planner",
        "RRTstar",
        "--json",
    ]
    runs = {}
    for name, extra in (
        ("overlap", ["--time", "1.0"]),
        ("first", ["--infer-first", "--time", "0.3"]),
        ("raw", ["--no-repair", "--infer-first", "--time", "0.3"]),
        ("tta", ["--tta", "--infer-first", "--time", "0.3"]),
    ):
        out = subprocess.run(base + extra, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        runs[name] = json.loads(out.stdout)
    ov = runs["overlap"]
    assert ov["guidance_ready_s"] is not None and 0 <= ov["guidance_ready_s"] < 1.0
    assert 0 < ov["guided_samples"] < ov["samples"]  # uniform until the map came, guided after
    assert runs["first"]["guidance_ready_s"] is None
    assert runs["raw"]["repaired"] is False
    assert runs["tta"]["repaired"] is True and runs["tta"]["guided_samples"] > 0
    assert runs["tta"]["guidance_views"] == 8 and runs["first"]["guidance_views"] == 1


def test_range_is_ompls_by_default_paper_or_cells_when_asked(capsys):
    """--range: OMPL's self-configured range unless 'paper' (2 cells) or a number is given;
    make_planner and plan default to OMPL's range as well."""
    import inspect

    from lwplan_ompl.cli import build_parser
    from lwplan_ompl.planners import PAPER_RANGE_CELLS

    base = ["plan", str(DEMO), "--start", "10", "10", "--goal", "30", "110"]

    def parsed(*extra):
        return build_parser().parse_args([*base, *extra]).range_cells

    assert parsed() is None and parsed("--range", "default") is None
    assert parsed("--range", "paper") == PAPER_RANGE_CELLS == 2.0
    assert parsed("--range", "3.5") == 3.5
    assert inspect.signature(L.plan).parameters["range_cells"].default is None
    grid = L.OccupancyGrid(np.ones((50, 50), bool), resolution=0.5)
    ranges = {}
    for label, kw in (("ours", {}), ("paper", {"range_cells": PAPER_RANGE_CELLS})):
        ss = L.make_setup(grid, (2, 2), (22, 22))
        p = L.make_planner("RRTstar", ss.getSpaceInformation(), resolution=0.5, **kw)
        ss.setPlanner(p)
        ss.setup()
        ranges[label] = p.getRange()
    ss = L.make_setup(grid, (2, 2), (22, 22))
    ompl = L.og.RRTstar(ss.getSpaceInformation())
    ss.setPlanner(ompl)
    ss.setup()
    assert ranges["ours"] == pytest.approx(ompl.getRange())  # a fifth of the diagonal
    assert ranges["paper"] == pytest.approx(1.0)  # 2 cells of 0.5 m
    rc = main([*base, "--planner", "RRT", "--no-guidance", "--time", "2", "--range", "paper"])
    assert rc == 0 and "RRT: solved" in capsys.readouterr().out


def test_plan_that_ends_before_its_map_reports_at_once_and_exits_cleanly():
    """RRT on the demo map is done in about a millisecond, long before the network's map (eight
    views of the task with --tta: eight forward passes): the report says the map was not used
    (nothing waited for it), and the process still exits 0 (a map thread inside ONNX Runtime at
    interpreter shutdown used to abort it)."""
    import json
    import subprocess
    import sys

    from tests.conftest import DEMO_MAPS

    base = [sys.executable, "-m", "lwplan_ompl.cli", "plan", str(DEMO_MAPS / "demo_rooms.png")]
    base += ["--start", "10", "10", "--goal", "118", "118", "--planner", "RRT", "--time", "1"]
    base += ["--tta"]
    for extra in ([], ["--json"]):
        out = subprocess.run(base + extra, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert "terminate called" not in out.stderr
        if extra:
            res = json.loads(out.stdout)
            assert res["solved"] and res["guided_samples"] == 0
            assert res["inference_time_s"] is None and res["guidance_ready_s"] is None
        else:
            assert "guidance not ready when planning ended (not used)" in out.stdout
