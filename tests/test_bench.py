"""The benchmark harness: a tiny real OMPL run, the log converter, bad input."""

from __future__ import annotations

import json
import math
import sqlite3

import cv2
import numpy as np
import pytest

from benchmarks import cli
from benchmarks.harness import BenchConfig, planner_specs
from benchmarks.logdb import convert_value, logs_to_db, parse_log, parse_log_text, read_runs
from benchmarks.optimal import near_optimal_path
from benchmarks.tasks import quick_tasks
from lwplan_ompl import INFORMED_PLANNERS
from tests.conftest import BENCH_WORKERS, quick_suite_subset, tiny_bench_argv

PLANNERS = ("RRT", "RRTstar", "InformedRRTstar", "PRM", "BITstar")
#: Planners with a step size: the only ones of the 'paper' range setting.
RANGED = ("RRT", "RRTstar", "InformedRRTstar")
TINY_TASKS = ("maze-0", "corridor-0")
BIAS = 0.9


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """2 tasks x 2 runs x (10 planners at OMPL's default range: 5 unguided + 5 oracle; 6 at the
    paper's step), 0.25 s per run."""
    base = tmp_path_factory.mktemp("tiny")
    maps = quick_suite_subset(base / "maps", TINY_TASKS)
    out = base / "out"
    rc = cli.main(tiny_bench_argv(maps, out, "--planners", *PLANNERS))
    assert rc == 0
    return out


@pytest.mark.slow
def test_tiny_run_outputs(tiny):
    logs = sorted(p.stem for p in (tiny / "logs").glob("*.log"))
    assert logs == sorted(f"{t}@{s}" for t in TINY_TASKS for s in ("default", "paper"))
    con = sqlite3.connect(tiny / "benchmark.db")
    names = {r[0] for r in con.execute("SELECT name FROM plannerConfigs")}
    expected = {f"geometric_{p}" for p in PLANNERS} | {f"geometric_Oracle-{p}" for p in PLANNERS}
    assert names == expected
    assert con.execute("SELECT COUNT(*) FROM experiments").fetchone()[0] == 4
    n_rows = 2 * len(PLANNERS) + 2 * len(RANGED)
    assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 2 * 2 * n_rows
    # OMPL's own range in the default setting (a fifth of the 64-cell map's extent), the
    # paper's 2 cells in the other; both recorded
    steps = dict(con.execute("SELECT range_setting, step_size FROM experiments"))
    assert steps["paper"] == 2.0 and 10.0 < steps["default"] < 20.0
    ranges = {
        (e, p): r
        for e, p, r in con.execute(
            "SELECT e.range_setting, p.name, p.settings FROM plannerConfigs p JOIN runs r ON "
            "r.plannerid = p.id JOIN experiments e ON r.experimentid = e.id"
        )
    }
    assert ("paper", "geometric_BITstar") not in ranges
    for table in ("experiments", "plannerConfigs", "enums", "runs", "progress"):
        assert con.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0] > 0, table
    cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
    for c in (
        "samples_drawn",
        "guided_samples",
        "first_solution_samples",
        "first_solution_time",
        "first_solution_length",
        "inference_time",
        "time_incl_inference",
        "best_cost",
    ):
        assert c in cols
    exp_cols = {r[1] for r in con.execute("PRAGMA table_info(experiments)")}
    assert {"bias_factor", "model", "map_name", "family", "near_optimal_length"} <= exp_cols
    for name in ("lengths.png", "samples.png", "convergence.png", f"sampling_{TINY_TASKS[0]}.png"):
        img = cv2.imread(str(tiny / "plots" / name))
        assert img is not None and img.shape[0] > 200 and img.shape[1] > 200, name
    summary = json.loads((tiny / "summary.json").read_text())
    assert set(summary["groups"]["all"]) == {n.split("_", 1)[1] for n in expected}
    assert "Oracle-RRTstar" in summary["ratios"]["all"]
    assert summary["settings_order"] == ["default", "paper"]
    per_task = summary["settings"]["default"]["per_task"]
    assert set(per_task) == set(TINY_TASKS)
    assert set(per_task["maze-0"]) == {n.split("_", 1)[1] for n in expected}
    assert any(t["target"].startswith("range default") for t in summary["targets"])
    assert (tiny / "summary.md").read_text().startswith("# Benchmark summary")


@pytest.mark.slow
def test_guided_run_with_the_shipped_model(tmp_path):
    """The default model guides Guided-RRT; its inference time is recorded and summarised."""
    out = tmp_path / "out"
    argv = ["--planners", "RRT", "--runs", "2", "--time", "1", "--no-oracle", "--pictures", "0"]
    argv += ["--range", "default", "--infer-first", "--no-raw", "--no-route"]
    argv += ["--out", str(out), "--no-progress"]
    argv += BENCH_WORKERS
    assert cli.main(argv) == 0
    runs = read_runs(out / "benchmark.db")
    guided = [r for r in runs if r["planner"].endswith("Guided-RRT")]
    plain = [r for r in runs if r["planner"].endswith("_RRT")]
    assert len(guided) == len(plain) == 2 * 5  # 5 quick tasks x 2 runs
    assert all(r["guided_samples"] > 0 and r["inference_time"] > 0 for r in guided)
    # infer first: the inference time is added to the run's times
    for r in guided:
        assert r["inference_added"] == r["inference_time"]
        assert r["time_incl_inference"] == pytest.approx(r["time"] + r["inference_time"])
    assert all(r["guided_samples"] == 0 and not r["inference_time"] for r in plain)
    share = sum(r["guided_samples"] for r in guided) / sum(r["samples_drawn"] for r in guided)
    assert abs(share - BIAS) < 0.03
    groups = json.loads((out / "summary.json").read_text())["groups"]["all"]
    assert groups["Guided-RRT"]["inference"]["median"] > 0
    assert groups["RRT"]["inference"]["median"] == 0
    assert "inference time (s)" in (out / "summary.md").read_text()


@pytest.mark.slow
def test_overlapped_inference_rows(tmp_path):
    """Default mode: Guided-* runs start at once (nothing added to their times) and draw guided
    samples only once the map is ready; GuidedRaw-* rows use the unrepaired map."""
    out = tmp_path / "out"
    argv = ["--planners", "RRTstar", "--runs", "1", "--time", "0.3", "--no-oracle"]
    argv += ["--pictures", "0", "--range", "default", "--out", str(out), "--no-progress"]
    argv += ["--no-route"]
    argv += BENCH_WORKERS
    assert cli.main(argv) == 0
    runs = read_runs(out / "benchmark.db")
    by = {}
    for r in runs:
        by.setdefault(r["planner"].split("_", 1)[1], []).append(r)
    assert set(by) == {"RRTstar", "Guided-RRTstar", "GuidedRaw-RRTstar"}
    for r in by["Guided-RRTstar"] + by["GuidedRaw-RRTstar"]:
        assert r["inference_added"] == 0 and r["inference_time"] > 0
        assert r["time_incl_inference"] == pytest.approx(r["time"])
        # guided draws only after the map was ready (the samplers switch at their next batch,
        # so a map ready just before the end may see none)
        if r["guidance_ready_time"] is None:
            assert r["guided_samples"] == 0
        else:
            # (a map ready before the run's clock started counts as ready at 0 s)
            assert 0 <= r["guidance_ready_time"] <= r["time"] + 1e-6
    assert not any(r["guidance_repaired"] for r in by["GuidedRaw-RRTstar"])
    assert {r["exp_guidance_mode"] for r in runs} == {"overlapped"}
    assert any(r["guided_samples"] > 0 for r in by["Guided-RRTstar"])


@pytest.mark.slow
def test_guided_share_matches_bias(tiny):
    rows = read_runs(tiny / "benchmark.db")
    by = {}
    for r in rows:
        by.setdefault(r["planner"].split("_", 1)[1], []).append(r)
    for p in PLANNERS:
        unguided = by[p]
        assert all(r["guided_samples"] == 0 for r in unguided), p
        if p != "BITstar":  # OMPL's own sampler, no iteration count
            assert all(r["samples_drawn"] > 0 for r in unguided), p
        # guided BIT* draws through our sampler (the guided objective), with the bias's share
        guided = by[f"Oracle-{p}"]
        n = sum(r["samples_drawn"] for r in guided)
        g = sum(r["guided_samples"] for r in guided)
        assert n > 100, p
        sigma = math.sqrt(n * BIAS * (1 - BIAS))
        if p == "PRM":
            # PRM's valid-state sampler drops invalid uniform draws, so the served share is higher
            assert g >= n * BIAS - 5 * sigma
        elif p in INFORMED_PLANNERS:
            # informed sampling drops guided draws outside the informed ellipse once there is a
            # solution, so the served share is lower (but most guided draws lie inside)
            assert n * 0.5 <= g <= n * BIAS + 5 * sigma, (p, g, n)
        else:
            assert abs(g - n * BIAS) <= 5 * sigma, (p, g, n)
    for r in rows:
        if r["success"]:
            assert r["first_solution_time"] > 0
            if r["first_solution_samples"] is not None:
                assert r["first_solution_samples"] > 0
            assert r["first_solution_length"] >= r["exp_near_optimal_length"] * (1 - 1e-6)
            assert r["solution_length"] <= r["first_solution_length"] * (1 + 1e-6)


@pytest.mark.slow
def test_converter_round_trip(tiny, tmp_path):
    logs = sorted((tiny / "logs").glob("*.log"))
    db = logs_to_db(logs, tmp_path / "rt.db")
    con = sqlite3.connect(db)
    con.row_factory = sqlite3.Row
    for exp_id, path in enumerate(logs, start=1):
        e = parse_log(path)
        row = con.execute("SELECT * FROM experiments WHERE id=?", (exp_id,)).fetchone()
        assert row["name"] == e.name and row["timelimit"] == e.timelimit and row["runcount"] == 2
        assert row["version"] == "OMPL 1.7.0"
        for name, typ, value in e.properties:
            assert row[name] == convert_value(value, typ)
        for p in e.planners:
            settings = "".join(x + "\n;" for x in p.settings)
            pid = con.execute(
                "SELECT id FROM plannerConfigs WHERE name=? AND settings=?", (p.name, settings)
            ).fetchone()[0]
            runs = con.execute(
                "SELECT * FROM runs WHERE experimentid=? AND plannerid=? ORDER BY id", (exp_id, pid)
            ).fetchall()
            assert len(runs) == len(p.runs)
            for raw, db_row in zip(p.runs, runs, strict=True):
                for (prop, typ), v in zip(p.properties, raw, strict=True):
                    assert db_row["_".join(prop.split())] == convert_value(v, typ), prop
            assert len(p.progress) in (0, len(runs))
            for samples, db_row in zip(p.progress, runs, strict=False):
                got = con.execute(
                    "SELECT * FROM progress WHERE runid=? ORDER BY time", (db_row["id"],)
                ).fetchall()
                assert len(got) == len(
                    {s[[n for n, _ in p.progress_properties].index("time")] for s in samples}
                )


SYNTHETIC = """OMPL version 1.7.0
Experiment demo
1 experiment properties
bias_factor REAL = 0.9
Running on host
Starting at 2026-01-01 10:00:00
<<<|
setup line
|>>>
<<<|
cpu
|>>>
7 is the random seed
1.5 seconds per run
100 MB per run
2 runs per planner
3.25 seconds spent to collect the data
1 enum type
status|Unknown status|Exact solution
1 planners
geometric_X
1 common properties
range = 2
3 properties for each run
samples drawn INTEGER
solution length REAL
status ENUM
2 runs
10; 5.5; 1;<SP>
; nan; 0;<SP>
2 progress properties for each run
best cost REAL
time REAL
2 runs
inf,0.1,;7.5,0.2,;
inf,0.1,;
.
""".replace("<SP>", " ")  # OMPL ends every run line with "; "


def test_converter_synthetic(tmp_path):
    log = tmp_path / "demo.log"
    log.write_text(SYNTHETIC)
    e = parse_log(log)
    assert e.name == "demo" and e.seed == "7" and e.runcount == 2 and e.totaltime == 3.25
    assert e.properties == [("bias_factor", "REAL", "0.9")]
    assert e.enums == [("status", ["Unknown status", "Exact solution"])]
    db = logs_to_db([log], tmp_path / "demo.db")
    con = sqlite3.connect(db)
    assert con.execute(
        "SELECT samples_drawn, solution_length, status FROM runs ORDER BY id"
    ).fetchall() == [(10, 5.5, 1), (None, None, 0)]
    assert con.execute(
        "SELECT runid, time, best_cost FROM progress ORDER BY runid, time"
    ).fetchall() == [(1, 0.1, None), (1, 0.2, 7.5), (2, 0.1, None)]
    assert con.execute("SELECT bias_factor, cpuinfo FROM experiments").fetchone() == (0.9, "cpu\n")
    assert con.execute("SELECT * FROM enums ORDER BY value").fetchall() == [
        ("status", 0, "Unknown status"),
        ("status", 1, "Exact solution"),
    ]
    with pytest.raises(ValueError, match="line 29"):
        parse_log_text(SYNTHETIC.replace("10; 5.5; 1; ", "10; 5.5; "), "bad.log")


def test_near_optimal_matches_brute_force():
    for t in quick_tasks(oracle=False):
        fast = near_optimal_path(t.grid, t.start, t.goal)
        brute = near_optimal_path(t.grid, t.start, t.goal, all_corners=True)
        assert fast.length == pytest.approx(brute.length, abs=1e-9)
        assert fast.length == pytest.approx(t.optimal_length, abs=1e-5)
        assert math.dist(t.start, t.goal) <= fast.length <= fast.grid_length + 1e-9
        p = fast.path
        from lwplan_ompl import SegmentChecker

        chk = SegmentChecker(t.grid)
        assert all(chk.segment_free(*a, *b) for a, b in zip(p[:-1], p[1:], strict=True))


def test_planner_specs_sweep():
    cfg = BenchConfig(planners=("RRT", "AITstar"), biases=(0.1, 0.5))
    names = [s.name for s in planner_specs(cfg, have_model=True, have_oracle=True)]
    assert names == [
        "RRT",
        "Guided-RRT-b0.1",
        "Guided-RRT-b0.5",
        "GuidedRaw-RRT-b0.1",
        "GuidedRaw-RRT-b0.5",
        "Route-RRT-b0.1",
        "Route-RRT-b0.5",
        "Oracle-RRT-b0.1",
        "Oracle-RRT-b0.5",
        "AITstar",  # unguided only (see benchmarks.harness.UNGUIDED_ONLY)
    ]
    # the paper step runs only the planners with a step size
    assert [s.name for s in planner_specs(cfg, False, False, "paper")] == [
        "RRT",
        "Route-RRT-b0.1",
        "Route-RRT-b0.5",
    ]


def test_a_dubins_task_runs_no_prm_rows():
    # make_planner refuses PRM on a Dubins space (its roadmap drives edges both ways): the
    # benchmark leaves its rows out there instead of stopping the run
    cfg = BenchConfig(planners=("RRT", "PRM"), biases=(0.9,))
    plain = {s.canon for s in planner_specs(cfg, True, True, "default")}
    dubins = [s for s in planner_specs(cfg, True, True, "default", "dubins")]
    assert plain == {"RRT", "PRM"}
    assert dubins and {s.canon for s in dubins} == {"RRT"}
    assert {s.canon for s in planner_specs(cfg, True, True, "default", "reedsshepp")} == plain


# ------------------------------------------------------------------ bad input
def _bad(capsys, argv):
    rc = cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and "error" in err and "Traceback" not in err
    return err


def test_bad_inputs(tmp_path, capsys):
    out = tmp_path / "out"
    empty = tmp_path / "empty"
    empty.mkdir()
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    img = np.zeros((20, 20), np.uint8)
    img[5, 5] = 255
    cv2.imwrite(str(blocked / "wall.png"), img)
    cases = [
        (["--maps", str(tmp_path / "nope")], "does not exist"),
        (["--maps", str(empty)], "no map files"),
        (["--maps", str(blocked)], "no solvable task"),
        (["--planners", "RRT", "FOO"], "unknown planner"),
        (["--planners", "BITstar", "FOOstar"], "unknown planner"),
        (["--range", "0"], "--range"),
        (["--range", "default", "default"], "--range"),
        (["--part", "hard"], "--part"),
        (["--no-repair", "--no-model"], "--no-repair"),
        (["--no-taut-band", "--no-repair"], "--no-taut-band"),
        (["--no-taut-band", "--no-model"], "--no-taut-band"),
        (["--tta", "--no-model"], "--tta"),
        (["--suite", "nope"], "unknown suite"),
        (["--runs", "0"], "--runs"),
        (["--time", "0"], "--time"),
        (["--time", "-1"], "--time"),
        (["--bias", "1.5"], "--bias"),
        (["--suite", "paper", "--dataset", str(empty)], "no dataset"),
    ]
    for argv, needle in cases:
        err = _bad(capsys, [*argv, "--out", str(out), "--no-progress"])
        assert needle in err, (argv, err)
        assert not out.exists(), argv
    # an output folder that holds another configuration's results
    out.mkdir()
    (out / "config.json").write_text(json.dumps({"format": 1, "config": {"runs": 99}}))
    (out / "logs").mkdir()
    (out / "logs" / "x.log").write_text("old")
    err = _bad(capsys, ["--out", str(out), "--runs", "1", "--no-progress"])
    assert "different configuration" in err and "--force" in err
    assert (out / "logs" / "x.log").read_text() == "old"


def test_help_explains_every_option(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for opt in (
        "--suite",
        "--maps",
        "--tasks",
        "--dataset",
        "--planners",
        "--runs",
        "--time",
        "--seed",
        "--bias",
        "--no-oracle",
        "--no-model",
        "--workers",
        "--out",
        "--force",
        "--pictures",
        "--range",
        "--part",
        "--tolerance",
        "--no-progress",
        "--model",
        "--inference-threads",
        "--infer-first",
        "--no-repair",
        "--no-raw",
        "--backend",
        "--density-radius",
        "--no-density-radius",
        "--taut-band",
        "--no-taut-band",
        "--tta",
    ):
        assert opt in text


@pytest.mark.slow
def test_runs_record_the_segment_validators_valid_fraction(tmp_path):
    """OMPL's 'valid segment fraction' stays 0 with our validator, so each run
    carries our own fraction (in (0, 1] on a map with walls)."""
    from benchmarks.cli import main as bench_main
    from benchmarks.logdb import read_runs

    assert (
        bench_main(
            [
                "--runs",
                "1",
                "--time",
                "0.2",
                "--planners",
                "RRT",
                "--range",
                "default",
                "--no-model",
                "--no-oracle",
                "--no-route",
                "--no-progress",
                "--pictures",
                "0",
                "--out",
                str(tmp_path / "b"),
            ]
        )
        == 0
    )
    runs = read_runs(tmp_path / "b" / "benchmark.db")
    fractions = [r.get("segment_valid_fraction") for r in runs]
    assert fractions and all(f is not None and 0.0 < float(f) <= 1.0 for f in fractions)


def test_paper_tasks_are_the_test_splits_scenarios(tmp_path):
    """The paper suite reads a datagen dataset through nets.training.shards: per family the
    first test scenarios, their start, goal and ground-truth mask as the oracle."""
    from benchmarks.tasks import paper_tasks
    from datagen.job import Params, run_job
    from nets.training.shards import read_manifest, read_shard

    fams = ("maze", "rooms")
    p = Params(count=4, size=(48, 48), runs=3, tasks_per_map=1, maps_per_shard=2, seed=1,
               split="test", families=fams)  # fmt: skip
    run_job(tmp_path, p, progress=False)
    tasks = paper_tasks(tmp_path, per_family=1)
    m = read_manifest(tmp_path)
    recs = np.concatenate([read_shard(tmp_path / s["file"]) for s in m["shards"]])
    first = {m["families"][int(r["family"])]: r for r in recs[::-1]}  # the first of each
    assert [t.family for t in tasks] == list(fams)
    for t in tasks:
        r = first[t.family]
        assert t.name == f"{t.family}-{int(r['map_id'])}-{int(r['task_id'])}"
        assert t.start == tuple(float(v) for v in r["start"])
        assert t.goal == tuple(float(v) for v in r["goal"])
        assert np.array_equal(t.oracle != 0, r["mask"] != 0)
        assert np.array_equal(t.grid.free, r["map"] != 0)
        assert t.oracle_source == "dataset-mask" and math.isfinite(t.optimal_length)


def test_maps_folder_is_listed_like_datagens(tmp_path):
    """``--maps DIR`` takes every map under DIR, subfolders included, through the one lister
    (hidden files and the image a ROS .yaml names are no maps); names carry the subfolder."""
    from benchmarks.tasks import folder_tasks
    from lwplan_ompl.maps import list_map_files

    free = np.full((32, 32), 255, np.uint8)
    (tmp_path / "sub").mkdir()
    for name in ("a.png", "sub/b.png", "sub/office.pgm", ".hidden.png"):
        cv2.imwrite(str(tmp_path / name), free)
    (tmp_path / "sub" / "office.yaml").write_text(
        "image: office.pgm\nresolution: 1.0\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    assert list_map_files(tmp_path) == ["a.png", "sub/b.png", "sub/office.yaml"]
    tasks = folder_tasks(tmp_path, 1, oracle=False)
    assert [t.name for t in tasks] == ["a-0", "sub_b-0", "sub_office-0"]


def test_results_of_another_model_are_not_resumed_and_force_starts_over(tmp_path):
    from lwplan_ompl import LwplanError

    bench_cli = cli
    ckpt = tmp_path / "m.pt"
    ckpt.write_bytes(b"weights one")
    first = bench_cli._model_digest(str(ckpt))
    ckpt.write_bytes(b"weights two")  # retrained: same path, other contents
    assert bench_cli._model_digest(str(ckpt)) != first
    assert bench_cli._model_digest("off") is None
    assert bench_cli._model_digest("default") == bench_cli._model_digest("default")

    out = tmp_path / "out"
    ident = {"format": 1, "model_sha256": first}
    assert bench_cli.prepare_out(out, ident, force=False) == set()
    (out / "logs").mkdir()
    (out / "logs" / "t@default.log").write_text("done")
    assert bench_cli.prepare_out(out, ident, force=False) == {"t@default"}  # resumed
    with pytest.raises(LwplanError, match="different configuration"):
        bench_cli.prepare_out(out, {**ident, "model_sha256": "other"}, force=False)
    assert bench_cli.prepare_out(out, ident, force=True) == set()  # same config, run again
    assert not (out / "logs").exists()


@pytest.mark.slow
def test_density_radius_option_reaches_the_guided_runs(tmp_path):
    """The density radius (the default): the guided RRT* runs end with a rewire factor below
    OMPL's (the tuner scaled it for the guided samples); with --no-density-radius they keep
    OMPL's, as unguided RRT* does. The option is recorded in config.json only when it is on
    (a configuration without it is one with OMPL's radius, as all runs before it were)."""
    from benchmarks.cli import main as bench_main
    from benchmarks.logdb import read_runs

    factors = {}
    for flag in ([], ["--no-density-radius"]):
        on = not flag
        out = tmp_path / ("on" if on else "off")
        argv = ["--planners", "RRTstar", "--runs", "1", "--time", "0.2", "--no-oracle"]
        argv += ["--no-raw", "--infer-first", "--pictures", "0", "--range", "default"]
        argv += ["--out", str(out), "--no-progress", "--no-route", *flag, *BENCH_WORKERS]
        assert bench_main(argv) == 0
        cfg = json.loads((out / "config.json").read_text())["config"]
        assert cfg.get("density_radius", False) == on
        summary = (out / "summary.md").read_text()
        assert ("(`--density-radius`, the default)" in summary) == on
        assert ("(`--no-density-radius`)" in summary) == (not on)
        for r in read_runs(out / "benchmark.db"):
            factors.setdefault((on, r["planner"].split("_", 1)[1]), []).append(
                float(r["rewire_factor"])
            )
    ompl = factors[(False, "RRTstar")][0]
    assert all(f == pytest.approx(ompl) for f in factors[(False, "Guided-RRTstar")])
    assert all(f == pytest.approx(ompl) for f in factors[(True, "RRTstar")])
    assert all(f < 0.95 * ompl for f in factors[(True, "Guided-RRTstar")])


def test_solution_callback_cycle_is_broken_by_detach():
    """A callback closing over the planner keeps the setup alive through C++ (Python's gc
    cannot see the cycle) until it is replaced (benchmarks.recorder.detach_solution_callback)."""
    import gc
    import weakref

    import numpy as np

    import lwplan_ompl as L
    from benchmarks.recorder import detach_solution_callback

    class Marker:
        pass

    def run(detach: bool):
        grid = L.OccupancyGrid(np.ones((20, 20), bool))
        ss = L.make_setup(grid, (1.5, 1.5), (18.5, 18.5))
        p = L.make_planner("RRTstar", ss.getSpaceInformation(), guided=False, range_cells=None)
        ss.setPlanner(p)
        marker = Marker()
        seen = []

        def on_solution(planner, states, cost):
            seen.append((p.numIterations(), marker))

        pdef = ss.getProblemDefinition()
        pdef.setIntermediateSolutionCallback(L.ob.ReportIntermediateSolutionFn(on_solution))
        ss.solve(0.05)
        assert seen
        if detach:
            detach_solution_callback(pdef)
        return weakref.ref(marker)

    kept = run(detach=False)
    freed = run(detach=True)
    gc.collect()
    assert kept() is not None  # the cycle: pdef -> callback -> closure -> planner -> pdef
    assert freed() is None


@pytest.mark.parametrize(
    "argv", [["--runs", "0"], ["--time", "0"], ["--out", "/no/such/dir/x.json"]]
)
def test_callback_memory_bad_input(argv, capsys):
    from benchmarks.studies import callback_memory

    assert callback_memory.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("callback_memory: ") and "\n" not in err


@pytest.mark.parametrize(
    ("model", "config", "line"),
    [
        ("model:default.onnx", {"density_radius": True}, "(`--density-radius`, the default)"),
        ("model:default.onnx", {}, "(`--no-density-radius`)"),
        ("model:default.onnx", {"taut_band": True}, "(`--taut-band`, the default)"),
        ("model:default.onnx", {"tta": True}, "(`--tta`)"),
        ("model:default.onnx", {}, "(`--no-taut-band`)"),
        ("none", {}, None),  # no guided rows: no line about their radius
    ],
)
def test_summary_names_the_guided_radius_only_with_guided_rows(model, config, line):
    from benchmarks.report import to_markdown

    text = to_markdown({"settings_order": [], "settings": {}}, {"model": model, "config": config})
    if line is None:
        assert "density-radius" not in text and "taut-band" not in text and "--tta" not in text
    else:
        assert line in text


def test_taut_band_and_tta_settings_reach_the_guided_maps():
    """--no-taut-band (``taut_band=False``) gives the Guided-* rows the grid route's band, the
    default the taut one; --tta makes their maps average eight views; each is recorded in the
    configuration only when on."""
    import numpy as np

    import lwplan_ompl as L
    from benchmarks.config import BenchConfig, repair_setting
    from benchmarks.harness import model_guidance
    from benchmarks.tasks import Task

    free = np.ones((64, 64), bool)
    free[20:44, 28:36] = False
    task = Task("t", L.OccupancyGrid(free), (4.5, 9.5), (59.5, 54.5))
    bands = {}
    for taut in (True, False):
        cfg = BenchConfig(taut_band=taut)
        assert ("taut_band" in cfg.to_json()) == taut
        gm, _ = model_guidance(task, "default", "auto", repair_setting(cfg))
        assert gm.info.repaired
        bands[taut] = gm.band
    assert repair_setting(BenchConfig(repair=False)) is False
    assert not np.array_equal(bands[True], bands[False])
    for taut in (True, False):
        direct = L.GuidanceMap.from_model(
            task.grid, task.start, task.goal, repair=L.RepairConfig(taut=taut)
        )
        assert np.array_equal(direct.band, bands[taut])
    # --tta reaches the network the same way (BenchConfig.tta -> model_guidance -> from_model)
    cfg = BenchConfig(tta=True)
    assert cfg.to_json()["tta"] is True and "tta" not in BenchConfig().to_json()
    gm, _ = model_guidance(task, "default", "auto", repair_setting(cfg), cfg.tta)
    assert gm.info.views == 8 and gm.info.repaired
    from benchmarks.config import model_kwargs

    assert model_kwargs(cfg)["tta"] is True and "tta" not in model_kwargs(BenchConfig())


@pytest.fixture(scope="module")
def train_split_dataset(tmp_path_factory):
    """A datagen dataset with only a training split and two tasks per map (like val16k)."""
    from datagen.job import Params, run_job

    out = tmp_path_factory.mktemp("valds")
    p = Params(count=8, size=(48, 48), runs=3, tasks_per_map=2, maps_per_shard=2, seed=2,
               test_fraction=0.0, families=("maze", "rooms"))  # fmt: skip
    run_job(out, p, progress=False)
    return out


def test_paper_tasks_from_a_training_split_one_per_map(train_split_dataset):
    import lwplan_ompl as L
    from benchmarks.tasks import paper_tasks

    both = paper_tasks(train_split_dataset, per_family=2, oracle=False, split="train")
    spread = paper_tasks(
        train_split_dataset, per_family=2, oracle=False, split="train", one_per_map=True
    )
    for tasks in (both, spread):
        assert [t.family for t in tasks] == ["maze", "maze", "rooms", "rooms"]
    assert len({t.map_name for t in both}) == 2  # the two tasks of each family's first map
    assert len({t.map_name for t in spread}) == 4  # four different maps
    with pytest.raises(L.LwplanError, match="no test split"):
        paper_tasks(train_split_dataset, split="test")


def test_repair_options_on_a_dataset_writes_every_option_and_counts_never(
    train_split_dataset, tmp_path, capsys
):
    from benchmarks.studies import repair_options

    out = tmp_path / "ro.json"
    argv = ["--dataset", str(train_split_dataset), "--per-family", "1", "--seeds", "1"]
    argv += ["--time", "0.05", "--planner", "RRTstar", "--options", "raw", "uniform", "taut-0.5"]
    argv += ["taut-wide", "raw"]  # uniform given in the middle, raw twice
    assert repair_options.main([*argv, "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert len(res["tasks"]) == 2
    # the summary's ratios are to uniform, for every other option once
    assert set(res["summary"]) == {
        f"{r}/{o}" for r in ("default", "paper") for o in ("raw", "taut-0.5", "taut-wide")
    }
    for t in res["tasks"]:
        assert set(t["seconds"]) == {
            f"{r}/{o}"
            for r in ("default", "paper")
            for o in ("uniform", "raw", "taut-0.5", "taut-wide")
        }
    for key in ("default/raw", "paper/taut-0.5"):
        s = res["summary"][key]
        assert 0 <= s["tasks_never"] <= 2 and s["worst_task"] in {t["task"] for t in res["tasks"]}
    assert set(res["uniform_tasks_never"]) == {"default", "paper"}


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--dataset", "/no/such/dir"], "no dataset"),
        (["--seeds", "0"], "--seeds"),
        (["--time", "0"], "--time"),
        (["--checkpoint", "/no/such.pt"], "no model file"),
    ],
)
def test_repair_options_bad_input_is_one_line_exit_2(argv, needle, tmp_path, capsys):
    from benchmarks.studies import repair_options

    out = tmp_path / "ro.json"
    assert repair_options.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("repair_options: error:") and needle in err and "\n" not in err
    assert not out.exists()


def test_tta_views_scores_every_view_set(tmp_path, capsys):
    from benchmarks.studies import tta_views
    from nets.checkpoint import save_checkpoint
    from nets.training.factory import define_G
    from nets.training.synthetic import make_synthetic_dataset

    data = make_synthetic_dataset(tmp_path / "ds", n_train=4, n_test=4, size=32, shard_size=4)
    ckpt = save_checkpoint(tmp_path / "g.pt", define_G("lwnet"), epoch=1)
    out = tmp_path / "v.json"
    assert (
        tta_views.main([str(ckpt), "--data", str(data), "--split", "test", "--out", str(out)]) == 0
    )
    res = json.loads(out.read_text())
    assert set(res["figures"]) == set(tta_views.SETS) and res["n"] == 4
    assert all(0.0 <= f["miou"] <= 1.0 for f in res["figures"].values())
    for argv, needle in (
        (["/no/such.pt", "--data", str(data)], "no checkpoint"),
        ([str(ckpt), "--data", str(tmp_path)], "no dataset"),
        ([str(ckpt), "--data", str(data), "--batch-size", "0"], "--batch-size"),
    ):
        assert tta_views.main([*argv, "--out", str(tmp_path / "x.json")]) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and "\n" not in err
    assert not (tmp_path / "x.json").exists()


def test_tta_speed_bad_input_is_one_line_exit_2(tmp_path, capsys):
    from benchmarks.studies import tta_speed

    for argv in (["--maps-root", str(tmp_path)], ["--repeats", "0"]):
        assert tta_speed.main([*argv, "--out", str(tmp_path / "t.json")]) == 2
        assert capsys.readouterr().err.startswith("tta_speed: error:")
    assert not (tmp_path / "t.json").exists()


def test_repair_options_variants_are_the_configurations_they_name():
    import lwplan_ompl as L
    from benchmarks.studies.repair_options import variant

    free = np.ones((40, 40), bool)
    free[10:30, 18:22] = False
    grid = L.OccupancyGrid(free)
    s, g = (3.5, 20.5), (36.5, 20.5)
    raw = L.GuidanceMap(np.zeros(grid.shape, np.float32), grid)
    shares = {name: variant(name, raw, s, g).route_share for name in ("taut-0.25", "taut-0.75")}
    assert shares == {"taut-0.25": 0.25, "taut-0.75": 0.75}
    wide, narrow = variant("taut-wide", raw, s, g), variant("taut-0.5", raw, s, g)
    assert wide.band.sum() > narrow.band.sum()  # 7 cells against 3
    grid_band = variant("always-0.5", raw, s, g)
    assert not np.array_equal(grid_band.band, narrow.band)  # the grid route, not the taut one
    assert variant("uniform", raw, s, g) is None and variant("raw", raw, s, g) is raw


def test_repair_options_softenings_parse_and_change_the_map_as_named():
    import lwplan_ompl as L
    from benchmarks.studies.repair_options import parse_option, soften

    assert parse_option("taut-0.5") == ("taut-0.5", None, 0.0)
    assert parse_option("raw+pow0.5") == ("raw", "pow", 0.5)
    assert parse_option("taut-0.5+halo2") == ("taut-0.5", "halo", 2.0)
    for bad in ("nope", "taut-0.5+pow0", "taut-0.5+powx", "taut-0.5+blur1", "raw+halo-1"):
        with pytest.raises(ValueError):
            parse_option(bad)
    grid = L.OccupancyGrid(np.ones((21, 21), bool))
    prob = np.zeros(grid.shape, np.float32)
    prob[10, :] = 1.0  # a sharp one-cell line
    prob[0, 0] = 0.04  # an unsure cell under the 0.1 support threshold
    raw = L.GuidanceMap(prob, grid)
    assert soften(raw, None, 0.0) is raw
    lifted = soften(raw, "pow", 0.5)
    assert lifted.prob[0, 0] == pytest.approx(0.2) and lifted.support[0, 0]
    assert not raw.support[0, 0] and lifted.prob[10, 5] == 1.0
    halo = soften(raw, "halo", 1.0)
    assert np.all(halo.prob >= raw.prob) and halo.prob[10, 5] == 1.0  # own cells unchanged
    assert 0.1 < halo.prob[9, 5] < 1.0 and halo.prob[3, 5] < 0.01  # a graded fringe, not a fill


def test_repair_options_measures_a_softened_option_beside_the_plain_one(
    train_split_dataset, tmp_path, capsys
):
    from benchmarks.studies import model_compare, repair_options

    out = tmp_path / "ro.json"
    argv = ["--dataset", str(train_split_dataset), "--per-family", "1", "--seeds", "1"]
    argv += ["--time", "0.05", "--planner", "RRTstar", "--options", "taut-0.5", "taut-0.5+pow0.5"]
    assert repair_options.main([*argv, "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert {"paper/taut-0.5+pow0.5", "default/taut-0.5"} <= set(res["tasks"][0]["seconds"])
    cmp_out = tmp_path / "cmp.json"
    argv = [str(out), str(out), "--option", "taut-0.5+pow0.5", "--old-option", "taut-0.5"]
    assert model_compare.main([*argv, "--out", str(cmp_out)]) == 0
    cmp = json.loads(cmp_out.read_text())
    assert (cmp["option"], cmp["old_option"]) == ("taut-0.5+pow0.5", "taut-0.5")
    assert cmp["tasks"] == 2
    # a softening that is not one is refused before any planning, in one line
    assert repair_options.main(["--options", "taut-0.5+blur1", "--out", str(tmp_path / "x")]) == 2
    assert "blur1" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_model_compare_old_option_reads_the_other_option(tmp_path):
    from benchmarks.studies.model_compare import compare

    doc = json.loads(
        _ro_result(tmp_path / "a.json", {"a": (0.2, 0.4), "b": (0.5, 0.5)}).read_text()
    )
    res = compare(doc, doc, "taut-0.5", old_option="uniform")
    assert res["ranges"]["paper"]["median_ratio"] == pytest.approx(0.35)  # (0.2 + 0.5) / 2 / 1
    assert res["old_option"] == "uniform"


def _ro_result(path, figures, seeds=5):
    """A repair_options result file: {task: (paper, default)} seconds for option taut-0.5."""
    tasks = [
        {
            "task": name,
            "seconds": {
                "paper/uniform": 1.0,
                "paper/taut-0.5": p,
                "default/uniform": 1.0,
                "default/taut-0.5": d,
            },
        }
        for name, (p, d) in figures.items()
    ]
    path.write_text(json.dumps({"seeds": seeds, "time_limit_s": 1.0, "tasks": tasks}))
    return path


def test_model_compare_ratios_per_task_and_the_ship_rule(tmp_path, capsys):
    from benchmarks.studies import model_compare

    inf = float("inf")
    old = _ro_result(tmp_path / "old.json", {"a": (0.2, 0.4), "b": (0.5, 0.5), "c": (inf, inf)})
    new = _ro_result(tmp_path / "new.json", {"a": (0.1, 0.8), "b": (1.0, 0.25), "c": (inf, 0.3)})
    out = tmp_path / "cmp.json"
    assert model_compare.main([str(new), str(old), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    paper, default = res["ranges"]["paper"], res["ranges"]["default"]
    # paper ratios a 0.5, b 2.0, c never/never = 1: median 1.0, one faster, one slower
    assert paper["median_ratio"] == 1.0 and (paper["faster"], paper["slower"]) == (1, 1)
    assert (paper["worst_task"], paper["worst_ratio"]) == ("b", 2.0)
    assert (paper["best_task"], paper["best_ratio"]) == ("a", 0.5)
    assert (paper["never_new"], paper["never_old"]) == (1, 1)
    # default: a 2.0, b 0.5, c reached only by the new model (ratio 0)
    assert default["median_ratio"] == 0.5 and default["never_new"] == 0
    assert res["pass"] is True
    # the new model never reaching a task the old one reached fails the rule
    worse = _ro_result(tmp_path / "w.json", {"a": (inf, 0.4), "b": (0.5, 0.5), "c": (inf, inf)})
    assert model_compare.main([str(worse), str(old)]) == 0
    assert "NOT met" in capsys.readouterr().out


def test_model_compare_bad_input_is_one_line_exit_2(tmp_path, capsys):
    from benchmarks.studies import model_compare

    old = _ro_result(tmp_path / "old.json", {"a": (0.2, 0.4), "b": (0.5, 0.5)})
    other = _ro_result(tmp_path / "other.json", {"a": (0.2, 0.4), "z": (0.5, 0.5)})
    seeds = _ro_result(tmp_path / "seeds.json", {"a": (0.2, 0.4), "b": (0.5, 0.5)}, seeds=3)
    (tmp_path / "bad.json").write_text("{")
    notnum = _ro_result(tmp_path / "nn.json", {"a": ("x", 0.4), "b": (0.5, 0.5)})
    for argv, needle in (
        ([str(tmp_path / "none.json"), str(old)], "cannot read"),
        ([str(tmp_path / "bad.json"), str(old)], "not JSON"),
        ([str(other), str(old)], "different tasks"),
        ([str(seeds), str(old)], "differ in seeds"),
        ([str(old), str(old), "--option", "raw"], "no option 'raw'"),
        ([str(notnum), str(old)], "is not a number"),
    ):
        assert model_compare.main([*argv, "--out", str(tmp_path / "x.json")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("model_compare: error:") and needle in err and "\n" not in err
    assert not (tmp_path / "x.json").exists()


def test_model_compare_sittings_pairs_and_means(tmp_path, capsys):
    from benchmarks.studies import model_compare

    n1 = _ro_result(tmp_path / "n1.json", {"a": (0.1, 0.2), "b": (0.2, 0.2)})
    n2 = _ro_result(tmp_path / "n2.json", {"a": (0.3, 0.2), "b": (0.4, 0.2)})
    o1 = _ro_result(tmp_path / "o1.json", {"a": (0.2, 0.2), "b": (0.2, 0.2)})
    o2 = _ro_result(tmp_path / "o2.json", {"a": (0.1, 0.4), "b": (0.2, 0.4)})
    out = tmp_path / "all.json"
    argv = [str(n1), str(n2), "--old", str(o1), str(o2), "--out", str(out)]
    assert model_compare.main(argv) == 0
    res = json.loads(out.read_text())
    # paper medians: n1/o1 (0.5 + 1) / 2 = 0.75, n1/o2 (1 + 1) / 2 = 1, n2/o1 1.5 + 2 -> 1.75,
    # n2/o2 3 + 2 -> 2.5; their mean 1.5 breaks the rule's 1.1
    assert [p["ranges"]["paper"]["median_ratio"] for p in res["pairs"]] == [0.75, 1.0, 1.75, 2.5]
    assert res["ranges"]["paper"]["median_ratio"] == 1.5 and res["pass"] is False
    assert res["ranges"]["default"]["median_ratio"] == pytest.approx(0.75)
    assert [(p["new"], p["old"]) for p in res["pairs"]][1] == (str(n1), str(o2))
    out = tmp_path / "same.json"
    argv = [str(n1), str(n2), "--old", str(o1), str(o2), "--pairing", "same", "--out", str(out)]
    assert model_compare.main(argv) == 0
    res = json.loads(out.read_text())
    assert len(res["pairs"]) == 2 and res["ranges"]["paper"]["median_ratio"] == 1.625
    for argv, needle in (
        ([str(n1), str(n2), str(o1)], "--old"),
        ([str(n1), str(n2), "--old", str(o1), "--pairing", "same"], "as many new files"),
        ([str(n1), str(o1), "--pairing", "same"], "--pairing needs --old"),
    ):
        assert model_compare.main([*argv, "--out", str(tmp_path / "x.json")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("model_compare: error:") and needle in err and "\n" not in err
    assert not (tmp_path / "x.json").exists()


def test_map_shape_figures_of_a_binary_and_a_graded_map():
    from benchmarks.studies.map_shape import shape_figures

    mask = np.zeros((1, 4, 4), dtype=bool)
    mask[0, 1, :] = True  # a 4-cell path
    free = np.ones_like(mask)
    binary = mask.astype(np.float32)
    graded = binary * 0.5
    graded[0, 2, :2] = 0.5  # two more cells at 0.5 beside the path
    b, g = shape_figures(binary, mask, free), shape_figures(graded, mask, free)
    assert (b["area_ratio"], b["mass_ratio"], b["p_on_mask"], b["p_off_mask"]) == (1, 1, 1, 0)
    assert b["graded_share"] == 0.0
    assert g["area_ratio"] == 0.0 and g["mass_ratio"] == 0.75 and g["p_on_mask"] == 0.5
    assert g["p_off_mask"] == pytest.approx(1.0 / 12) and g["graded_share"] == 1.0


def test_map_shape_scores_every_checkpoint(tmp_path, capsys):
    from benchmarks.studies import map_shape
    from nets.checkpoint import save_checkpoint
    from nets.training.factory import define_G
    from nets.training.synthetic import make_synthetic_dataset

    data = make_synthetic_dataset(tmp_path / "ds", n_train=4, n_test=4, size=32, shard_size=4)
    a = save_checkpoint(tmp_path / "a.pt", define_G("lwnet"), epoch=1)
    b = save_checkpoint(tmp_path / "b.pt", define_G("lwnet"), epoch=1)
    out = tmp_path / "s.json"
    argv = [str(a), str(b), "--data", str(data), "--split", "test", "--out", str(out)]
    assert map_shape.main(argv) == 0
    res = json.loads(out.read_text())
    assert set(res["figures"]) == {str(a), str(b)} and res["n"] == 4
    for figs in res["figures"].values():
        assert set(figs) == set(map_shape.FIGURES)
        assert 0.0 <= figs["p_on_mask"] <= 1.0 and 0.0 <= figs["graded_share"] <= 1.0
    for argv, needle in (
        ([str(a), "/no/such.pt", "--data", str(data)], "no checkpoint"),
        ([str(a), "--data", str(tmp_path)], "no dataset"),
        ([str(a), "--data", str(data), "--batch-size", "0"], "--batch-size"),
    ):
        assert map_shape.main([*argv, "--out", str(tmp_path / "x.json")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("map_shape: error:") and needle in err and "\n" not in err
    assert not (tmp_path / "x.json").exists()


def test_map_shape_batches_give_the_figures_of_the_whole_stack():
    from benchmarks.studies.map_shape import ShapeAccumulator, shape_figures

    rng = np.random.default_rng(0)
    prob = rng.random((6, 8, 8)).astype(np.float32)
    mask, free = rng.random((6, 8, 8)) < 0.2, rng.random((6, 8, 8)) < 0.8
    acc = ShapeAccumulator()
    for i in range(0, 6, 4):  # batches of 4 and 2
        acc.update(prob[i : i + 4], mask[i : i + 4], free[i : i + 4])
    whole, parts = shape_figures(prob, mask, free), acc.compute()
    assert parts == pytest.approx(whole)
    assert whole["p_on_mask"] == pytest.approx(float(prob[mask].mean()))
