"""The compiled grid checks: the same answers as the Python checks, inside OMPL's planners."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

import lwplan_ompl as L
from lwplan_ompl import (
    GridValidityChecker,
    OccupancyGrid,
    SegmentChecker,
    install_validity,
    load_map,
    make_setup,
    ob,
    og,
    path_xy,
    segment_validator,
)
from lwplan_ompl import native as nat
from tests.conftest import DEMO_MAPS, REPO

pytestmark = pytest.mark.skipif(
    not nat.status().available, reason=f"compiled checks unavailable: {nat.status().reason}"
)

N_CHECKS = 100_000


def _ros_grid(tmp_path) -> OccupancyGrid:
    """A non-square ROS map (y up) with a negative origin and 5 cm cells."""
    rng = np.random.default_rng(3)
    img = np.full((90, 140), 254, np.uint8)
    for _ in range(25):
        r, c = rng.integers(0, 85), rng.integers(0, 135)
        img[r : r + rng.integers(1, 6), c : c + rng.integers(1, 6)] = 0
    img[40, :100] = 0  # a one-cell wall
    assert cv2.imwrite(str(tmp_path / "m.png"), img)
    (tmp_path / "m.yaml").write_text(
        "image: m.png\nresolution: 0.05\norigin: [-3.2, -1.45, 0.0]\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n"
    )
    return load_map(tmp_path / "m.yaml")


def _movingai_grid(tmp_path) -> OccupancyGrid:
    rng = np.random.default_rng(5)
    rows = ["".join("@" if rng.random() < 0.3 else "." for _ in range(70)) for _ in range(50)]
    text = "type octile\nheight 50\nwidth 70\nmap\n" + "\n".join(rows) + "\n"
    (tmp_path / "m.map").write_text(text)
    return load_map(tmp_path / "m.map")


def _big_grid() -> OccupancyGrid:
    """Over 2**20 cells: the coarse (block) clearance bound and its jumps."""
    free = np.ones((1100, 1000), bool)
    free[200:900:97, 100:900] = False
    free[500:520, 300:320] = False
    return OccupancyGrid(free, resolution=0.125, origin=(-10.0, 4.0), name="big")


@pytest.fixture(params=["png", "ros", "movingai", "big"])
def grid(request, tmp_path):
    if request.param == "png":
        return load_map(DEMO_MAPS / "demo_rooms.png")
    if request.param == "ros":
        return _ros_grid(tmp_path)
    if request.param == "movingai":
        return _movingai_grid(tmp_path)
    return _big_grid()


def _random_points(grid: OccupancyGrid, rng, n: int) -> np.ndarray:
    """World points over the map and a margin around it; a quarter on cell edges / corners."""
    x0, x1, y0, y1 = grid.bounds
    mx, my = 0.05 * (x1 - x0), 0.05 * (y1 - y0)
    pts = np.column_stack([rng.uniform(x0 - mx, x1 + mx, n), rng.uniform(y0 - my, y1 + my, n)])
    edge = rng.random(n) < 0.25
    cells = np.round((pts - grid.origin) / grid.resolution)
    pts[edge] = cells[edge] * grid.resolution + np.asarray(grid.origin)
    return pts


@pytest.mark.slow
def test_same_answers_as_python_on_random_states_and_segments(grid):
    rng = np.random.default_rng(11)
    ref = SegmentChecker(grid)
    walk = nat.native_grid(grid)
    assert walk.skips == ref.skips and walk.block == ref._k
    pts = _random_points(grid, rng, N_CHECKS)
    got = [walk.point_free(x, y) for x, y in pts.tolist()]
    want = [ref.point_free(x, y) for x, y in pts.tolist()]
    assert got == want
    assert 0 < sum(got) < N_CHECKS
    # segments: short (planner steps of about 2 cells) and long (across the map)
    starts = _random_points(grid, rng, N_CHECKS)
    lengths = np.where(rng.random(N_CHECKS) < 0.5, 2.0, 0.5 * max(grid.shape)) * grid.resolution
    angle = rng.uniform(0.0, 2.0 * math.pi, N_CHECKS)
    ends = starts + lengths[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    segs = np.hstack([starts, ends]).tolist()
    got = [walk.first_hit(*s) for s in segs]
    want = [ref.first_hit(*s) for s in segs]
    assert got == want  # the same cells, the same float round-off: bit-identical
    hits = sum(h is not None for h in got)
    assert 0 < hits < N_CHECKS


def test_installed_checker_answers_through_ompl(grid):
    """OMPL's own SpaceInformation calls reach the compiled checks (virtual slots)."""
    rng = np.random.default_rng(2)
    ss = make_setup(grid, _free_point(grid, rng), _free_point(grid, rng), native=True)
    si = ss.getSpaceInformation()
    checker = si.getStateValidityChecker()
    assert not isinstance(checker, GridValidityChecker)
    ref = SegmentChecker(grid)
    space = si.getStateSpace()
    a, b = ob.State(space), ob.State(space)
    pts = _random_points(grid, rng, 4000)
    for (x0, y0), (x1, y1) in zip(pts[:2000].tolist(), pts[2000:].tolist(), strict=True):
        a[0], a[1], b[0], b[1] = x0, y0, x1, y1
        assert si.isValid(a()) == ref.point_free(x0, y0)
        if ref.point_free(x0, y0):
            assert si.checkMotion(a(), b()) == ref.segment_free(x0, y0, x1, y1)
            row, col = grid.world_to_cell(x0, y0)
            if 0 <= row < grid.height and 0 <= col < grid.width:
                assert checker.clearance(a()) == pytest.approx(grid.clearance_map[row, col])
    mv = segment_validator(si)
    assert mv.checked > 0 and 0 < mv.valid_fraction() <= 1.0
    mv.reset_counts()
    assert mv.checked == 0 and math.isnan(mv.valid_fraction())


def _free_point(grid: OccupancyGrid, rng) -> tuple[float, float]:
    rows, cols = np.nonzero(grid.free)
    i = int(rng.integers(len(rows)))
    return grid.cell_to_world(rows[i], cols[i])


@pytest.mark.parametrize("space", ["realvector", "se2"])
def test_same_seed_same_path_on_both_paths(space):
    from lwplan_ompl import seed_everything

    grid = load_map(DEMO_MAPS / "demo_rooms.png")

    def run(native: bool) -> np.ndarray:
        seed_everything(7)
        ss = make_setup(grid, (10.0, 10.0), (118.0, 118.0), space=space, native=native)
        planner = og.RRTConnect(ss.getSpaceInformation())
        planner.setRange(6.0)
        ss.setPlanner(planner)
        ss.solve(_iterations(20_000))
        assert ss.haveExactSolutionPath()
        return path_xy(ss.getSolutionPath())

    python_path = run(False)
    native_path = run(True)
    assert len(python_path) > 2
    np.testing.assert_array_equal(native_path, python_path)


def _iterations(n: int):
    """A termination condition that is true after ``n`` checks (no clock: reproducible)."""
    import functools
    import itertools

    fn = functools.partial(next, itertools.repeat(False, n), True)
    return ob.PlannerTerminationCondition(ob.PlannerTerminationConditionFn(fn))


def test_prm_threads_use_the_compiled_checker():
    grid = load_map(DEMO_MAPS / "demo_rooms.png")
    ss = make_setup(grid, (10.0, 10.0), (118.0, 118.0), native=True)
    planner = og.PRM(ss.getSpaceInformation())
    ss.setPlanner(planner)
    ss.solve(0.5)
    assert ss.haveExactSolutionPath()
    xy = path_xy(ss.getSolutionPath())
    ref = SegmentChecker(grid)
    for (x0, y0), (x1, y1) in zip(xy[:-1], xy[1:], strict=True):
        assert ref.segment_free(x0, y0, x1, y1)


def test_benchmark_log_gets_ompl_motion_counters(tmp_path, monkeypatch):
    """OMPL's own valid / invalid motion counters (read by ompl.tools.Benchmark at the wheel's
    offsets) are the compiled validator's."""
    from lwplan_ompl import ot

    monkeypatch.chdir(tmp_path)  # the benchmark writes its console log to the working folder
    grid = load_map(DEMO_MAPS / "demo_rooms.png")
    ss = make_setup(grid, (10.0, 10.0), (118.0, 118.0), native=True)
    bench = ot.Benchmark(ss, "counters")
    bench.addPlanner(og.RRT(ss.getSpaceInformation()))
    req = ot.Benchmark.Request()
    req.maxTime, req.runCount, req.displayProgress, req.simplify = 0.2, 1, False, False
    bench.benchmark(req)
    log = tmp_path / "b.log"
    bench.saveResultsToFile(str(log))
    text = log.read_text()
    fraction = _run_value(text, "valid segment fraction")
    assert 0.0 < fraction < 1.0  # a Python motion validator leaves this at 0


def _run_value(log_text: str, prop: str) -> float:
    lines = log_text.splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.endswith("properties for each run"))
    n = int(lines[i].split()[0])
    names = [lines[i + 1 + j].rsplit(" ", 1)[0] for j in range(n)]
    run = lines[i + 2 + n].rstrip().rstrip(";").split("; ")
    return float(run[names.index(prop)])


def test_no_memory_growth_over_many_setups():
    import resource

    grid = load_map(DEMO_MAPS / "demo_rooms.png")

    def cycle(n: int) -> None:
        for _ in range(n):
            ss = make_setup(grid, (10.0, 10.0), (118.0, 118.0), native=True)
            ss.setPlanner(og.RRT(ss.getSpaceInformation()))
            ss.setup()

    cycle(100)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    cycle(1000)
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert after - before < 20_000  # KiB: a leak of the grid copy would be 80 MB here


def test_wrong_arguments_raise_one_line():
    grid = OccupancyGrid(np.ones((4, 4), bool))
    walk = nat.native_grid(grid)
    with pytest.raises(ValueError, match="space kind"):
        nat._module.GridChecker(walk, 5)
    with pytest.raises(ValueError, match="at least 2 dimensions"):
        nat._module.SegmentValidator(walk, 0, 1)
    with pytest.raises(ValueError, match="occupancy: buffer has"):
        nat._module.Grid(b"\0" * 3, b"\0" * 64, b"\0" * 64, 4, 4, 0.0, 0.0, 1.0, 1, 4, False)
    with pytest.raises(ValueError, match="resolution"):
        nat._module.Grid(b"\0" * 16, b"\0" * 64, b"\0" * 64, 4, 4, 0.0, 0.0, 0.0, 1, 4, False)
    space = ob.SO2StateSpace()
    si = ob.SpaceInformation(space)
    with pytest.raises(TypeError, match="unsupported state space SO2StateSpace"):
        install_validity(si, grid, native=True)


def test_switch_off_with_environment_variable():
    code = (
        "from lwplan_ompl import native, make_setup, OccupancyGrid, GridValidityChecker\n"
        "import numpy as np\n"
        "g = OccupancyGrid(np.ones((8, 8), bool))\n"
        "ss = make_setup(g, (1.0, 1.0), (6.0, 6.0))\n"
        "c = ss.getSpaceInformation().getStateValidityChecker()\n"
        "print(native.status().reason, isinstance(c, GridValidityChecker))\n"
    )
    env = dict(os.environ, LWPLAN_NATIVE="0")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=env
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "Python checks (LWPLAN_NATIVE=0) True"
    assert "Warning" not in out.stderr


def test_large_map_clearance_is_left_until_asked():
    grid = _big_grid()
    ss = make_setup(grid, (-9.0, 5.0), (110.0, 140.0), native=True)
    checker = ss.getSpaceInformation().getStateValidityChecker()
    assert "clearance_map" not in vars(grid)  # no distance transform of the whole map yet
    s = ob.State(ss.getStateSpace())
    s[0], s[1] = 30.06, 60.31
    value = checker.clearance(s())
    row, col = grid.world_to_cell(30.06, 60.31)
    assert value == pytest.approx(float(grid.clearance_map[row, col])) and value > 0


@pytest.mark.parametrize("switch", ["1", "0"])
def test_lwplan_says_which_path_it_uses(switch):
    env = dict(os.environ, LWPLAN_NATIVE=switch)
    demo = str(DEMO_MAPS / "demo_rooms.png")
    args = [sys.executable, "-m", "lwplan_ompl.cli", "plan", demo, "--start", "10", "10"]
    args += ["--goal", "118", "118", "--time", "0.2", "--no-guidance"]
    out = subprocess.run(args, capture_output=True, text=True, cwd=REPO, env=env)
    assert out.returncode == 0, out.stderr
    want = "compiled checks and sampler" if switch == "1" else "Python checks (LWPLAN_NATIVE=0)"
    assert f"validity checks and sampler: {want}" in out.stdout


@pytest.mark.parametrize("first", ["native", "table"])
def test_dataset_ground_truth_is_the_same_on_both_paths(first):
    """A fresh process (the extension's self-check must not shift OMPL's seeds between a
    seed_everything() and the first planner): the generator's stacked RRT paths are
    byte-identical with the compiled checks and with the Python table validator."""
    second = "table" if first == "native" else "native"
    code = (
        "import numpy as np\n"
        "from datagen.groundtruth import ground_truth\n"
        "free = np.ones((48, 48), bool); free[8:40, 20:24] = False\n"
        f"a = ground_truth(free, (5.5, 24.5), (42.5, 24.5), runs=8, seed=3, min_successes=1, validator={first!r})\n"
        f"b = ground_truth(free, (5.5, 24.5), (42.5, 24.5), runs=8, seed=3, min_successes=1, validator={second!r})\n"
        "print(a.successes, np.array_equal(a.counts, b.counts), a.iterations == b.iterations)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    successes, same_counts, same_iterations = out.stdout.split()
    assert int(successes) > 0 and same_counts == "True" and same_iterations == "True"


def test_a_grid_and_its_compiled_copy_go_together():
    import gc
    import weakref

    grid = _big_grid()
    ss = make_setup(grid, (-9.0, 5.0), (110.0, 140.0), native=True)
    ref = weakref.ref(grid)
    del ss, grid
    gc.collect()
    assert ref() is None  # no cache keeps a map (and its copies) alive


@pytest.mark.skipif(not nat.status().enabled, reason="no compiled part")
def test_plane_nearest_finds_the_paths_of_ompls_own_structure() -> None:
    # OMPL's RRT with the compiled plane nearest neighbours: the same seeded paths as with
    # OMPL's default structure (the same nearest motion, the same seeds), run after run
    grid = L.load_map(DEMO_MAPS / "demo_rooms.png")
    start, goal = (10.5, 10.5), (118.5, 118.5)

    def paths(plane: bool) -> list:
        L.seed_everything(3)
        ss = L.make_setup(grid, start, goal, native=True)
        p = L.make_planner("RRT", ss.getSpaceInformation(), range_cells=2.0)
        ss.setPlanner(p)
        if plane:
            assert nat.plane_nearest(p, ss.getStateSpace())
        assert p.getGoalBias() == 0.05 and p.getRange() == 2.0  # put back
        ss.setup()
        out = []
        for _ in range(6):
            ss.clear()
            assert ss.solve(5.0) and ss.haveExactSolutionPath()
            out.append([(s[0], s[1]) for s in ss.getSolutionPath().getStates()])
        return out

    assert paths(True) == paths(False)


@pytest.mark.skipif(not nat.status().enabled, reason="no compiled part")
def test_plane_nearest_leaves_other_planners_and_set_up_ones_alone() -> None:
    grid = L.OccupancyGrid(np.ones((20, 20), bool))
    ss = L.make_setup(grid, (1.5, 1.5), (18.5, 18.5), native=True)
    si, space = ss.getSpaceInformation(), ss.getStateSpace()
    assert not nat.plane_nearest(L.og.RRTstar(si), space)  # not RRT
    ready = L.og.RRT(si)
    ss.setPlanner(ready)
    ss.setup()
    assert not nat.plane_nearest(ready, space)  # its structure is made already
    se2 = L.make_setup(grid, (1.5, 1.5), (18.5, 18.5), space="se2", native=True)
    assert not nat.plane_nearest(L.og.RRT(se2.getSpaceInformation()), se2.getStateSpace())
