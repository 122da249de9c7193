"""Learning-free route guidance (``GuidanceMap.route``) and its Route-* benchmark rows."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from benchmarks import cli
from benchmarks.harness import BenchConfig, planner_specs
from benchmarks.logdb import read_runs
from benchmarks.optimal import near_optimal_path
from benchmarks.report import to_markdown
from benchmarks.summary import _headlines
from lwplan_ompl import GuidanceMap, LwplanError, OccupancyGrid, RepairConfig
from tests.conftest import quick_suite_subset, tiny_bench_argv

#: World metres: either side of the wall of :func:`two_rooms`.
START, GOAL = (5.0, 5.0), (35.0, 20.0)


@pytest.fixture
def two_rooms():
    """60 x 80 cells at 0.5 m: a wall at x = 19-21 m with one gap (y = 24-27 m), and a closed
    box whose inside (x = 31-36.5 m, y = 3.5-6.5 m) is free but cut off."""
    free = np.ones((60, 80), dtype=bool)
    free[:, 38:42] = False
    free[48:54, 38:42] = True
    free[5:15, 60:75] = False
    free[7:13, 62:73] = True
    return OccupancyGrid(free, resolution=0.5, origin=(0.0, 0.0), name="two-rooms")


def _joined(band: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    _, labels = cv2.connectedComponents(band.astype(np.uint8), connectivity=8)
    return bool(labels[a] != 0 and labels[a] == labels[b])


def test_route_band_covers_the_shortest_path_and_joins_start_and_goal(two_rooms):
    gm = GuidanceMap.route(two_rooms, START, GOAL)
    s, g = two_rooms.world_to_cell(*START), two_rooms.world_to_cell(*GOAL)
    assert gm.band[s] and gm.band[g] and _joined(gm.band, s, g)
    assert not (gm.band & ~two_rooms.free).any()
    assert gm.info.source == "route" and gm.info.repaired and gm.info.inference_time_s > 0
    assert gm.band[48:54, 38:42].any()  # through the gap
    # every point of the near-optimal path lies within 2 cells of the band
    path = near_optimal_path(two_rooms, START, GOAL).path
    dense = np.concatenate(
        [np.linspace(a, b, 20, endpoint=False) for a, b in zip(path[:-1], path[1:], strict=True)]
    )
    near = cv2.dilate(gm.band.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    rows, cols = two_rooms.world_to_cell(dense[:, 0], dense[:, 1])
    assert near[rows, cols].all()
    assert gm.band.sum() < 0.15 * two_rooms.free.sum()  # a corridor, not the map


def test_route_draws_land_on_the_band_only(two_rooms):
    gm = GuidanceMap.route(two_rooms, START, GOAL)
    pts = gm.sample(2000, np.random.default_rng(0))
    assert gm.mass_at(pts[:, 0], pts[:, 1]).all()
    assert np.array_equal(gm.support, gm.band)
    wide = GuidanceMap.route(two_rooms, START, GOAL, RepairConfig(band_cells=7.0))
    assert wide.band.sum() > gm.band.sum()


def test_route_is_deterministic_and_needs_no_second_repair(two_rooms):
    a = GuidanceMap.route(two_rooms, START, GOAL)
    b = GuidanceMap.route(two_rooms, START, GOAL)
    assert np.array_equal(a.band, b.band) and np.array_equal(a.prob, b.prob)
    # made for this start and goal: the repair that use_guidance runs returns the map itself
    assert a.connected(START, GOAL) is a
    assert a.connected(GOAL, START) is not a  # another task is repaired as usual


def test_route_on_a_large_map_is_routed_on_blocks_and_joins(two_rooms):
    big = OccupancyGrid(np.kron(two_rooms.free, np.ones((4, 4), bool)), resolution=0.125)
    cfg = RepairConfig(large_cells=10_000, large_side=80)  # 240 x 320 cells count as large
    gm = GuidanceMap.route(big, START, GOAL, cfg)
    s, g = big.world_to_cell(*START), big.world_to_cell(*GOAL)
    assert _joined(gm.band, s, g) and gm.band[192:216, 152:168].any()


def test_route_band_does_not_lead_through_a_corner_pinch():
    """A wall whose two halves touch at a corner: 8-connected on the grid, but no motion
    passes there; the band takes the real gap at the bottom."""
    from lwplan_ompl.repair import pinch_steps, route_band

    free = np.ones((40, 40), dtype=bool)
    free[0:20, 20] = False
    free[20:40, 21] = False
    free[36:40, 21] = True
    grid = OccupancyGrid(free)
    start, goal = (5.5, 10.5), (35.5, 10.5)
    rep = route_band(grid, start, goal)
    assert not pinch_steps(rep.route, free).any()
    assert (rep.route[:, 0] >= 36).any()
    gm = GuidanceMap.route(grid, start, goal)
    assert gm.band[36:40, 21].any() and not (gm.band[19, 21] and gm.band[20, 20])


@pytest.mark.parametrize(
    ("start", "goal", "message"),
    [
        (START, (20.0, 5.0), "goal (20, 5) is inside an obstacle"),
        ((-1.0, 5.0), GOAL, "start (-1, 5) is outside the map"),
        (START, (34.0, 5.0), "are in different free components: no path exists"),
        (START, "here", "goal must be a world point (x, y)"),
    ],
)
def test_route_refuses_bad_tasks_in_one_line(two_rooms, start, goal, message):
    with pytest.raises(LwplanError) as exc:
        GuidanceMap.route(two_rooms, start, goal)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_route_rows_are_listed_and_can_be_left_out():
    cfg = BenchConfig(planners=("RRT", "AITstar"))
    names = [s.name for s in planner_specs(cfg, have_model=True, have_oracle=True)]
    assert names == ["RRT", "Guided-RRT", "GuidedRaw-RRT", "Route-RRT", "Oracle-RRT", "AITstar"]
    off = BenchConfig(planners=("RRT",), route=False)
    assert [s.name for s in planner_specs(off, True, True)] == [
        "RRT",
        "Guided-RRT",
        "GuidedRaw-RRT",
        "Oracle-RRT",
    ]
    # recorded only when on: folders made before the rows existed resume with --no-route
    assert cfg.to_json()["route"] is True and "route" not in off.to_json()
    assert cli.build_parser().parse_args(["--no-route"]).route is False
    assert cli.build_parser().parse_args([]).route is True


def _entry(t: float) -> dict:
    return {"runs": 3, "success_rate": 0.0 if math.isinf(t) else 1.0, "near_time": t}


def test_summary_sets_the_network_against_the_best_route_row_per_task():
    inf = math.inf
    per_task = {
        "a": {"InformedRRTstar": 0.2, "Guided-RRTstar": 0.1, "Route-RRTstar": 0.05},
        "b": {"InformedRRTstar": 1.0, "Guided-RRTstar": 0.3, "Route-RRTstar": inf},
        "c": {"InformedRRTstar": inf, "Guided-RRTstar": inf, "Route-RRTstar": 2.0},
    }
    per_task = {t: {p: _entry(v) for p, v in by.items()} for t, by in per_task.items()}
    for by in per_task.values():
        for e in by.values():
            e.update(first_time=e["near_time"], first_samples=1.0, final_length=1.0)
    h = _headlines(per_task, {})
    net = h["network_vs_route"]
    assert net["planner"] == "Guided-RRTstar"
    r = net["vs_best_route"]
    # per task: 0.1 / 0.05, 0.3 / never (route never got there), never / 2.0 (only the network
    # never did): the worst task is c
    assert r["per_task"] == {"a": 2.0, "b": 0.0, "c": "inf"}
    assert r["worst_task"] == "c" and r["worst"] == "inf"
    assert net["vs_best_baseline"]["per_task"]["a"] == pytest.approx(0.5)
    assert h["route_per_task"]["b"] == {"planner": "Route-RRTstar", "median": inf}
    assert h["best_guided"]["route"]["planner"] == "Route-RRTstar"
    md = to_markdown(
        {"settings_order": ["default"], "settings": {"default": _doc(h, per_task)}}, {}
    )
    assert "against the best Route-* row" in md and "| best route |" in md


def _doc(h: dict, per_task: dict) -> dict:
    return {"headlines": h, "per_task": per_task, "groups": {"all": {}}}


def test_old_summaries_without_route_rows_have_no_route_comparison():
    per_task = {"a": {"InformedRRTstar": _entry(0.2), "Guided-RRTstar": _entry(0.1)}}
    for e in per_task["a"].values():
        e.update(first_time=0.1, first_samples=1.0, final_length=1.0)
    h = _headlines(per_task, {})
    assert h["vs_best_route"] == {} and "network_vs_route" not in h
    md = to_markdown(
        {"settings_order": ["default"], "settings": {"default": _doc(h, per_task)}}, {}
    )
    assert "Route-*" not in md


@pytest.mark.slow
def test_tiny_benchmark_has_route_rows_with_their_time_included(tmp_path):
    maps = quick_suite_subset(tmp_path / "maps", ("corridor-0",))
    out = tmp_path / "out"
    argv = tiny_bench_argv(maps, out, "--route", "--planners", "RRT", "InformedRRTstar")
    argv += ["--runs", "1", "--time", "0.1", "--range", "default", "--pictures", "0"]
    assert cli.main(argv) == 0
    runs = read_runs(out / "benchmark.db")
    by = {r["planner"].split("_", 1)[1]: r for r in runs}
    assert {"Route-RRT", "Route-InformedRRTstar", "RRT", "InformedRRTstar"} <= set(by)
    for name in ("Route-RRT", "Route-InformedRRTstar"):
        r = by[name]
        assert r["guided_samples"] > 0 and r["guidance_repaired"]
        assert r["inference_time"] > 0 and r["inference_added"] == r["inference_time"]
        assert r["time_incl_inference"] == pytest.approx(r["time"] + r["inference_time"])
        assert r["exp_route_time"] == pytest.approx(r["inference_time"])
    assert by["RRT"]["inference_added"] == 0
    summary = json.loads((out / "summary.json").read_text())
    h = summary["settings"]["default"]["headlines"]
    assert set(h["vs_best_route"]) == {"Oracle-RRT", "Oracle-InformedRRTstar"}
    assert h["route_per_task"]["corridor-0"]["planner"].startswith("Route-")
    assert h["best_guided"]["route"]["planner"].startswith("Route-")
    assert "Route-InformedRRTstar" in h["vs_best_baseline"]
    assert "best Route-* row" in (out / "summary.md").read_text()


def test_early_waypoints_are_the_first_guided_draws_then_the_band(two_rooms):
    from benchmarks.studies.route_waypoints import EarlyWaypoints, waypoints

    gm = GuidanceMap.route(two_rooms, START, GOAL)
    pts = waypoints(two_rooms, START, GOAL, spacing=2.0)
    assert np.allclose(pts[-1], GOAL) and (np.hypot(*np.diff(pts, axis=0).T) <= 2.0 + 1e-9).all()
    early = EarlyWaypoints(gm, pts)
    rng = np.random.default_rng(0)
    head = early.sample(len(pts) - 1, rng)
    tail = early.sample(50, rng)
    assert np.array_equal(head, pts[:-1]) and np.array_equal(tail[0], pts[-1])
    assert gm.mass_at(tail[1:, 0], tail[1:, 1]).all()


@pytest.mark.parametrize(
    ("module", "argv"),
    [("studies.route_waypoints", ["--runs", "0"]), ("route_speed", ["--repeats", "0"])],
)
def test_route_scripts_refuse_bad_numbers_in_one_line(module, argv, tmp_path, capsys):
    import importlib

    main = importlib.import_module(f"benchmarks.{module}").main
    assert main([*argv, "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err
    assert not (tmp_path / "x.json").exists()


def test_block_route_does_not_step_past_two_unusable_blocks():
    """The same wall on blocks: its halves touch at a block corner; the band takes the gap."""
    free = np.ones((40, 40), dtype=bool)
    free[0:20, 20] = False
    free[20:40, 21] = False
    free[36:40, 21] = True
    big = OccupancyGrid(np.kron(free, np.ones((4, 4), bool)), resolution=0.25)
    cfg = RepairConfig(large_cells=10_000, large_side=40)  # 4 x 4-cell blocks: the 40-cell map
    gm = GuidanceMap.route(big, (5.5, 10.5), (35.5, 10.5), cfg)
    assert gm.band[144:160, 84:88].any()  # the gap
    assert not (gm.band[76:80, 84:88].any() and gm.band[80:84, 80:84].any())  # the pinch
