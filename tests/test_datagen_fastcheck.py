"""The generator's table motion validator gives exactly the segment walk's answers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import lwplan_ompl
from datagen.fastcheck import (
    IterationLimit,
    TableMotionValidator,
    box_free_table,
    end_cell_codes,
    reach_for,
)
from datagen.groundtruth import ground_truth
from datagen.job import Params, run_job
from datagen.scenes import generate_map
from datagen.tasks import TaskSampler, default_min_distance
from lwplan_ompl.segments import SegmentChecker

#: the generator's paths here: the Python ones, and the compiled one where it is built
VALIDATORS_HERE = ("segment", "table") + (
    ("native",) if lwplan_ompl.native.status().enabled else ()
)


def _maps() -> list[np.ndarray]:
    rng = np.random.default_rng(5)
    maps = [generate_map(f, (40, 40), rng) for f in ("maze", "objects", "rooms")]
    noise = rng.random((30, 30)) > 0.25  # many isolated obstacle cells: corners everywhere
    maps.append(noise)
    return maps


def _segments(rng: np.random.Generator, h: int, w: int, n: int, reach: float) -> np.ndarray:
    """(n, 4) segments of length <= reach inside [0, w] x [0, h]; a third snapped to the
    quarter-cell lattice (exact corners, borders, axis-aligned motions)."""
    p0 = rng.uniform((0, 0), (w, h), size=(n, 2))
    ang = rng.uniform(0, 2 * math.pi, n)
    length = reach * np.sqrt(rng.uniform(0, 1, n))
    length[: n // 10] = reach  # RRT's full steps
    p1 = p0 + length[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    seg = np.concatenate([p0, p1], 1)
    snap = rng.random(n) < 1 / 3
    seg[snap] = np.round(seg[snap] * 4) / 4
    seg[:, [0, 2]] = seg[:, [0, 2]].clip(0, w)
    seg[:, [1, 3]] = seg[:, [1, 3]].clip(0, h)
    d = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    return seg[d <= reach]


@pytest.mark.parametrize("index", range(4))
def test_table_validator_matches_the_segment_walk(index: int) -> None:
    free = _maps()[index]
    h, w = free.shape
    grid = lwplan_ompl.OccupancyGrid(free)
    ss = lwplan_ompl.make_setup(grid, (0.5, 0.5), (1.5, 1.5), check=False)
    si = ss.getSpaceInformation()
    validator = TableMotionValidator(si, grid, reach=2)
    walk = SegmentChecker(grid).first_hit
    rng = np.random.default_rng(index)
    decided = {True: 0, False: 0}
    for x0, y0, x1, y1 in _segments(rng, h, w, 20000, 2.0):
        want = walk(x0, y0, x1, y1) is None
        got = validator.checkMotion((x0, y0), (x1, y1))
        assert got == want, f"map {index}: ({x0}, {y0}) -> ({x1}, {y1}): {got}, walk {want}"
        decided[want] += 1
    assert decided[True] > 100 and decided[False] > 100  # both answers were exercised


def test_table_validator_through_ompl() -> None:
    """Installed on a SpaceInformation, OMPL's own checkMotion calls reach it."""
    free = _maps()[0]
    grid = lwplan_ompl.OccupancyGrid(free)
    ss = lwplan_ompl.make_setup(grid, (0.5, 0.5), (1.5, 1.5), check=False)
    si = ss.getSpaceInformation()
    si.setMotionValidator(TableMotionValidator(si, grid))
    walk = SegmentChecker(grid).first_hit
    sp = si.getStateSpace()
    rng = np.random.default_rng(1)
    for x0, y0, x1, y1 in _segments(rng, *free.shape, 500, 2.0):
        a, b = lwplan_ompl.make_state(sp, x0, y0), lwplan_ompl.make_state(sp, x1, y1)
        assert si.checkMotion(a(), b()) == (walk(x0, y0, x1, y1) is None)


def test_tables_on_a_small_map() -> None:
    free = np.ones((4, 5), bool)
    free[1, 2] = False
    table = box_free_table(free, 1)
    side = 3
    bit = lambda dr, dc: (dr + 1) * side + (dc + 1)  # noqa: E731
    t = lambda r, c: table[r * 5 + c]  # noqa: E731
    assert t(0, 0) >> bit(1, 1) & 1  # (0,0)-(1,1): free
    assert not t(0, 1) >> bit(1, 1) & 1  # (0,1)-(1,2) holds the obstacle
    assert not t(0, 0) >> bit(-1, 0) & 1  # leaves the map
    assert t(3, 4) >> bit(0, 0) & 1
    grid = lwplan_ompl.OccupancyGrid(np.pad(np.ones((8, 8), bool), 4, constant_values=False))
    codes = np.array(end_cell_codes(grid, 1)).reshape(16, 16)
    assert codes[0, 0] == 0 and codes[4, 4] == 2
    assert (codes[7:9, 7:9] == 1).all()  # 3.5 cells from every obstacle centre > 1 + sqrt(2)
    assert reach_for(2.0) == 2 and reach_for(2.5) == 3 and reach_for(0.5) == 1


def test_table_validator_needs_a_unit_grid() -> None:
    grid = lwplan_ompl.OccupancyGrid(np.ones((8, 8), bool), resolution=0.5)
    ss = lwplan_ompl.make_setup(grid, (0.5, 0.5), (1.5, 1.5), check=False)
    with pytest.raises(ValueError, match="unit grid"):
        TableMotionValidator(ss.getSpaceInformation(), grid)


def test_iteration_limit_counts_like_the_closure() -> None:
    lim = IterationLimit(3)
    fn = lim._left  # the answers come from this iterator
    assert lim.calls == 0
    assert [next(fn, True) for _ in range(5)] == [False, False, False, True, True]
    assert lim.calls == 3


@pytest.mark.parametrize("family", ["maze", "objects"])
def test_ground_truth_is_the_same_with_either_validator(family: str) -> None:
    rng = np.random.default_rng(11)
    free = generate_map(family, (64, 64), rng)
    task = TaskSampler(free, default_min_distance(64, 64)).sample(rng)
    kw = dict(runs=8, seed=5, min_successes=1, max_iterations=5000)
    a = ground_truth(free, task.start, task.goal, validator="segment", **kw)
    assert a.successes > 0
    for v in VALIDATORS_HERE[1:]:  # the compiled path with its own nearest neighbours too
        b = ground_truth(free, task.start, task.goal, validator=v, **kw)
        assert (a.successes, a.runs, a.iterations, a.kept) == (
            b.successes,
            b.runs,
            b.iterations,
            b.kept,
        ), v
        assert np.array_equal(a.counts, b.counts), v


def test_dataset_bytes_do_not_depend_on_the_validator(tmp_path: Path, monkeypatch) -> None:
    params = dict(count=4, size=(48, 48), runs=4, tasks_per_map=2, maps_per_shard=1, seed=8)
    out = {}
    for v in VALIDATORS_HERE:
        monkeypatch.setenv("LWPLAN_DATAGEN_VALIDATOR", v)
        run_job(tmp_path / v, Params(**params), workers=1, progress=False)
        files = sorted((tmp_path / v / "shards").glob("*.npy")) + [tmp_path / v / "manifest.json"]
        out[v] = {f.name: f.read_bytes() for f in files}
    for v in VALIDATORS_HERE[1:]:
        assert out["segment"] == out[v], v


def test_floor_benchmark_replays_the_same_trees(tmp_path: Path) -> None:
    """benchmarks/studies/datagen_floor.py: every check grows the recorded tree (a wrong replay does
    not), and the result holds each check's time and speed-up."""
    import json

    from benchmarks.studies import datagen_floor as floor

    task = floor.make_tasks(["objects"], 1, seed=3)[0]
    ref = floor.run_task(task, "record", 3)
    assert ref.answers and ref.iterations == len(ref.answers) and ref.solved == 3
    for mode in floor.MODES:
        r = floor.run_task(task, mode, 3, ref.answers)
        assert (r.iterations, r.solved) == (ref.iterations, ref.solved), mode
    wrong = floor.run_task(task, "replay", 3, [True] * (20000 * 3))
    assert wrong.iterations != ref.iterations  # every motion valid: another tree

    out = tmp_path / "floor.json"
    argv = ["--maps", "1", "--runs", "2", "--repeats", "2", "--families", "maze,objects"]
    assert floor.main([*argv, "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert set(res["per_family"]) == {"maze", "objects"}
    summ = res["all_families"]
    assert set(summ["median_cpu_us_per_iteration"]) == set(floor.MODES)
    assert summ["speedup_over_segment"]["segment"] == 1.0
    assert all(v > 0 for v in summ["median_cpu_us_per_iteration"].values())
    assert all(len(v) == 2 for v in summ["rounds_cpu_us_per_iteration"].values())


def test_floor_benchmark_runs_end_at_the_limit_in_every_mode(monkeypatch) -> None:
    """With a limit the runs cannot beat, every check stops them after exactly that many
    iterations (the C++-terminated mode included)."""
    from benchmarks.studies import datagen_floor as floor

    monkeypatch.setattr(floor, "MAX_ITERATIONS", 40)
    task = floor.make_tasks(["maze"], 1, seed=5)[0]
    ref = floor.run_task(task, "record", 2)
    assert (ref.iterations, ref.solved) == (80, 0)
    for mode in floor.MODES:
        r = floor.run_task(task, mode, 2, ref.answers)
        assert (r.iterations, r.solved) == (80, 0), mode


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--families", "maze,nope"], "unknown family 'nope'"),
        (["--runs", "0"], "--runs must be >= 1"),
        (["--families", ","], "none given"),
        (["--seed", "-1"], "--seed must be >= 0"),
    ],
)
def test_floor_benchmark_bad_input(tmp_path: Path, capsys, argv: list[str], words: str) -> None:
    from benchmarks.studies import datagen_floor as floor

    out = tmp_path / "floor.json"
    assert floor.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1
    assert not out.exists()
