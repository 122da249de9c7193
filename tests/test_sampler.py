from __future__ import annotations

import math

import numpy as np
import pytest

import lwplan_ompl as L


def _band_guidance(grid: L.OccupancyGrid) -> L.GuidanceMap:
    """Guidance on a horizontal band of rows 40..49 (through the wall's gap at the bottom)."""
    prob = np.zeros(grid.shape, np.float32)
    prob[50:58, :] = 1.0
    prob[:, 2:8] = 1.0
    prob[:, 52:58] = 1.0
    return L.GuidanceMap(prob, grid)


@pytest.mark.parametrize("planner", ["RRT", "RRTstar", "InformedRRTstar", "PRM"])
def test_every_planner_really_calls_the_guided_sampler(wall_grid, planner):
    L.seed_everything(0)
    ss = L.make_setup(wall_grid, (5, 30), (55, 30))
    stats = L.use_guidance(ss, _band_guidance(wall_grid), bias_factor=0.9, seed=0)
    # the paper's 2-cell step: RRT, which stops at its first path, then draws a few hundred
    p = L.make_planner(planner, ss.getSpaceInformation(), guided=True, range_cells=2.0)
    ss.setPlanner(p)
    ss.solve(0.3)
    assert p.getName() == f"Guided-{planner}"
    assert stats.samples > 50
    assert stats.guided_samples > 0.7 * stats.samples


def test_unguided_informed_rrtstar_keeps_ompls_direct_sampler(wall_grid):
    L.seed_everything(0)
    ss = L.make_setup(wall_grid, (5, 30), (55, 30))
    stats = L.use_guidance(ss, _band_guidance(wall_grid), bias_factor=0.9, seed=0)
    p = L.make_planner("InformedRRTstar", ss.getSpaceInformation(), guided=False)
    ss.setPlanner(p)
    ss.solve(0.3)
    assert ss.haveExactSolutionPath()
    # before the first solution Informed RRT* samples uniformly with the *default* sampler
    assert stats.samples == 0


@pytest.mark.parametrize("bias", [0.1, 0.5, 0.9])
def test_guided_share_matches_bias_factor(wall_grid, bias):
    ss = L.make_setup(wall_grid, (5, 30), (55, 30))
    stats = L.use_guidance(ss, _band_guidance(wall_grid), bias_factor=bias, seed=3)
    space = ss.getStateSpace()
    sampler = space.allocStateSampler()
    st = L.ob.State(space)
    n = 20000
    for _ in range(n):
        sampler.sampleUniform(st())
    assert stats.samples == n
    sigma = math.sqrt(n * bias * (1 - bias))
    assert abs(stats.guided_samples - n * bias) < 5 * sigma


def _draw(ss, n, record=True):
    space = ss.getStateSpace()
    sampler = space.allocStateSampler()
    st = L.ob.State(space)
    out = []
    for _ in range(n):
        sampler.sampleUniform(st())
        s = st()
        try:
            out.append((s.getX(), s.getY(), s.getYaw()))
        except AttributeError:
            out.append((s[0], s[1], 0.0))
    return np.array(out)


def test_bias_zero_is_uniform_and_bias_one_stays_in_the_guidance(wall_grid):
    gm = _band_guidance(wall_grid)
    ss = L.make_setup(wall_grid, (5, 30), (55, 30))
    stats = L.use_guidance(ss, gm, bias_factor=0.0, seed=1)
    pts = _draw(ss, 20000)
    assert stats.guided_samples == 0
    hist, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=4, range=[[0, 60], [0, 60]])
    assert hist.min() > 0.9 * 20000 / 16 and hist.max() < 1.1 * 20000 / 16
    ss1 = L.make_setup(wall_grid, (5, 30), (55, 30))
    st1 = L.use_guidance(ss1, gm, bias_factor=1.0, seed=1)
    pts1 = _draw(ss1, 5000)
    assert st1.guidance.mass_at(pts1[:, 0], pts1[:, 1]).all()  # the (repaired) map in use


@pytest.mark.parametrize("space", ["se2", "dubins", "reedsshepp"])
def test_se2_like_spaces_get_uniform_yaw(wall_grid, space):
    ss = L.make_setup(wall_grid, (5, 30), (55, 30), space=space)
    gm = _band_guidance(wall_grid)
    st = L.use_guidance(ss, gm, bias_factor=0.9, seed=2)
    pts = _draw(ss, 8000)
    yaw = pts[:, 2]
    assert yaw.min() >= -math.pi and yaw.max() < math.pi
    hist, _ = np.histogram(yaw, bins=8, range=(-math.pi, math.pi))
    assert hist.min() > 0.85 * 1000
    assert st.guidance.mass_at(pts[:, 0], pts[:, 1]).mean() > 0.88


@pytest.mark.parametrize("space", ["se2", "dubins"])
def test_planning_in_se2_like_spaces_uses_the_sampler(wall_grid, space):
    L.seed_everything(0)
    ss = L.make_setup(wall_grid, (5, 30), (55, 30), space=space)
    stats = L.use_guidance(ss, _band_guidance(wall_grid), bias_factor=0.9, seed=0)
    ss.setPlanner(L.make_planner("RRT", ss.getSpaceInformation(), guided=True))
    ss.solve(1.0)
    assert stats.samples > 0 and stats.guided_samples > 0


def test_seeded_runs_are_reproducible(wall_grid):
    def once():
        r = L.plan(
            wall_grid,
            (5, 30),
            (55, 30),
            planner="RRT",
            guidance=_band_guidance(wall_grid),
            seed=7,
            time_limit=2.0,
        )
        return r.samples, r.guided_samples, r.path.round(9).tolist()

    assert once() == once()
    r2 = L.plan(
        wall_grid,
        (5, 30),
        (55, 30),
        planner="RRT",
        guidance=_band_guidance(wall_grid),
        seed=8,
        time_limit=2.0,
    )
    assert r2.path.round(9).tolist() != once()[2]


@pytest.mark.parametrize("bias", [-0.1, 1.5, float("nan"), "x"])
def test_bad_bias_factor(wall_grid, bias):
    ss = L.make_setup(wall_grid, (5, 30), (55, 30))
    with pytest.raises(L.LwplanError, match="bias factor"):
        L.use_guidance(ss, _band_guidance(wall_grid), bias_factor=bias)


def test_valid_state_sampler_serves_only_free_states(wall_grid):
    ss = L.make_setup(wall_grid, (5, 30), (55, 30))
    stats = L.use_guidance(ss, _band_guidance(wall_grid), bias_factor=0.5, seed=0)
    si = ss.getSpaceInformation()
    vs = si.allocValidStateSampler()
    st = L.ob.State(ss.getStateSpace())
    for _ in range(3000):
        assert vs.sample(st())
        assert wall_grid.is_free(st()[0], st()[1])
    assert stats.samples == 3000


def test_near_and_gaussian_sampling_behave_like_ompls(wall_grid):
    ss = L.make_setup(wall_grid, (5, 30), (55, 30))
    stats = L.use_guidance(ss, _band_guidance(wall_grid), bias_factor=1.0, seed=0)
    space = ss.getStateSpace()
    sampler = space.allocStateSampler()
    near = L.make_state(space, 20.0, 10.0)
    st = L.ob.State(space)
    pts = []
    for _ in range(2000):
        sampler.sampleUniformNear(st(), near(), 3.0)
        pts.append((st()[0], st()[1]))
    pts = np.array(pts)
    assert np.abs(pts - [20.0, 10.0]).max() <= 3.0 + 1e-9  # a box of half-width 3, like OMPL's
    assert np.abs(pts - [20.0, 10.0]).max() > 2.9
    g = []
    for _ in range(4000):
        sampler.sampleGaussian(st(), near(), 2.0)
        g.append((st()[0], st()[1]))
    g = np.array(g)
    assert np.allclose(g.mean(axis=0), [20.0, 10.0], atol=0.15)
    assert np.allclose(g.std(axis=0), 2.0, rtol=0.1)
    assert stats.near_samples == 6000 and stats.samples == 0


@pytest.mark.slow
def test_repeated_planning_frees_its_samplers_and_setups():
    """plan() in a loop (a robot replanning) must not keep samplers or setups alive: OMPL
    holds them from C++, so a Python-side cycle (a bound method stored on the sampler, a
    validator keeping its SpaceInformation) would leak every setup."""
    import gc
    from collections import Counter

    import lwplan_ompl as L

    grid = L.OccupancyGrid(np.ones((60, 60), bool))
    names = ("GridValidityChecker", "SegmentMotionValidator", "SamplerStats", "GuidanceMap")

    def alive() -> Counter:
        gc.collect()
        return Counter(
            type(o).__name__
            for o in gc.get_objects()
            if type(o).__name__ in names or "StateSampler" in type(o).__name__
        )

    before = alive()
    for i, planner in enumerate(["RRTstar", "PRM", "RRT"] * 3):
        L.plan(
            grid,
            (2.5, 2.5),
            (57.5, 57.5),
            planner=planner,
            time_limit=0.05,
            seed=i,
            guidance=L.GuidanceMap.uniform(grid) if i % 2 else None,
        )
    after = alive()
    assert {k: after[k] - before[k] for k in after if after[k] > before[k]} == {}


def test_informed_set_draws_inside_its_ellipse_uniformly():
    from lwplan_ompl.informed import InformedSet

    inf = InformedSet((10.0, 10.0), (30.0, 20.0), lambda: 30.0)
    rng = np.random.default_rng(0)
    xy = inf.sample(20000, 30.0, rng)
    assert inf.inside(xy, 30.0 + 1e-9).all()
    # uniform: the share in the half towards the goal is one half
    mid = np.array([20.0, 15.0])
    towards = (xy - mid) @ np.array([20.0, 10.0]) > 0
    assert abs(towards.mean() - 0.5) < 0.02
    # and it fills the ellipse: some points near its far ends
    d = np.hypot(*(xy - mid).T)
    assert d.max() > 0.95 * 15.0


def test_informed_sampling_keeps_draws_in_the_ellipse_once_there_is_a_cost():
    import lwplan_ompl as L
    from lwplan_ompl.informed import INFORMED_BATCH, planner_best_cost

    grid = L.OccupancyGrid(np.ones((80, 80), bool))
    start, goal = (10.5, 40.5), (70.5, 40.5)
    ss = L.make_setup(grid, start, goal)
    best = [math.inf]
    stats = L.use_guidance(ss, L.GuidanceMap.uniform(grid), 0.5, seed=0, informed=lambda: best[0])
    pts = _draw(ss, 5000)  # no solution yet: the whole map
    ds = np.hypot(pts[:, 0] - start[0], pts[:, 1] - start[1])
    dg = np.hypot(pts[:, 0] - goal[0], pts[:, 1] - goal[1])
    assert (ds + dg > 70.0).mean() > 0.3
    best[0] = 70.0  # a solution of length 70: from the next batch on, only its ellipse
    pts = _draw(ss, 3 * INFORMED_BATCH)[-INFORMED_BATCH:]
    ds = np.hypot(pts[:, 0] - start[0], pts[:, 1] - start[1])
    dg = np.hypot(pts[:, 0] - goal[0], pts[:, 1] - goal[1])
    assert (ds + dg <= 70.0).all()
    assert stats.guided_samples > 0
    # the planner form reads the planner's own best cost
    planner = L.make_planner("InformedRRTstar", ss.getSpaceInformation(), guided=True)
    ss.setPlanner(planner)
    ss.solve(0.2)
    assert ss.haveExactSolutionPath()
    assert planner_best_cost(planner)() == pytest.approx(ss.getSolutionPath().length(), rel=1e-6)


def test_informed_sampler_reaches_a_first_solutions_ellipse_within_one_short_batch():
    """One sampler across the first solution: its ellipse reaches the draws within
    INFORMED_BATCH draws of the cost appearing (the sampler reads the cost once per batch)."""
    from lwplan_ompl.informed import INFORMED_BATCH

    grid = L.OccupancyGrid(np.ones((80, 80), bool))
    start, goal = (10.5, 40.5), (70.5, 40.5)
    ss = L.make_setup(grid, start, goal)
    best = [math.inf]
    L.use_guidance(ss, L.GuidanceMap.uniform(grid), 0.5, seed=0, informed=lambda: best[0])
    space = ss.getStateSpace()
    sampler = space.allocStateSampler()
    st = L.ob.State(space)

    def draw(n):
        out = np.empty((n, 2))
        for i in range(n):
            sampler.sampleUniform(st())
            out[i] = st()[0], st()[1]
        return np.hypot(*(out - start).T) + np.hypot(*(out - goal).T)

    assert (draw(1500) > 70.0).mean() > 0.3  # no solution yet: the whole map
    best[0] = 70.0
    draw(INFORMED_BATCH)  # the rest of the batch drawn before the cost was there
    assert (draw(INFORMED_BATCH) <= 70.0).all()


def test_rewire_tuner_sizes_the_radius_for_guided_samples():
    import lwplan_ompl as L

    grid = L.OccupancyGrid(np.ones((60, 60), bool))
    ss = L.make_setup(grid, (2.5, 2.5), (57.5, 57.5))
    prob = np.zeros(grid.shape, np.float32)
    prob[:15, :] = 1.0  # a quarter of the free area
    gm = L.GuidanceMap(prob, grid)
    p = L.make_planner("RRTstar", ss.getSpaceInformation(), guided=True, range_cells=None)
    base = p.getRewireFactor()
    # RRT* (no informed set) keeps OMPL's radius when told to
    L.use_guidance(ss, gm, 0.9, seed=0, planner=p, repair=False, density_radius=False)
    _draw(ss, 10)
    assert p.getRewireFactor() == pytest.approx(base)
    # by default the radius is sized for the guided samples' density
    L.use_guidance(ss, gm, 0.9, seed=0, planner=p, repair=False)
    _draw(ss, 10)
    assert p.getRewireFactor() == pytest.approx(base * math.sqrt(0.9 * 0.25 + 0.1), rel=1e-6)
    # a second set-up of the same planner starts from OMPL's factor again, not from ours
    L.use_guidance(ss, gm, 0.9, seed=0, planner=p, repair=False, density_radius=True)
    _draw(ss, 10)
    assert p.getRewireFactor() == pytest.approx(base * math.sqrt(0.9 * 0.25 + 0.1), rel=1e-6)
    # set up again without the scaling: OMPL's factor comes back
    L.use_guidance(ss, gm, 0.9, seed=0, planner=p, repair=False, density_radius=False)
    _draw(ss, 10)
    assert p.getRewireFactor() == pytest.approx(base)
    # bias 0 (unguided rows) leaves the planner alone
    q = L.make_planner("RRTstar", ss.getSpaceInformation(), range_cells=None)
    L.use_guidance(ss, gm, 0.0, seed=0, planner=q, repair=False, density_radius=True)
    _draw(ss, 10)
    assert q.getRewireFactor() == pytest.approx(base)


def test_rewire_tuner_leaves_k_nearest_planners_alone():
    import lwplan_ompl as L
    from lwplan_ompl.informed import uses_k_nearest
    from lwplan_ompl.sampler import BATCH

    grid = L.OccupancyGrid(np.ones((60, 60), bool))
    ss = L.make_setup(grid, (2.5, 2.5), (57.5, 57.5))
    prob = np.zeros(grid.shape, np.float32)
    prob[:15, :] = 1.0
    gm = L.GuidanceMap(prob, grid)
    p = L.og.RRTstar(ss.getSpaceInformation())  # OMPL's default: k-nearest rewiring
    assert uses_k_nearest(p)
    base = p.getRewireFactor()
    L.use_guidance(ss, gm, 0.9, seed=0, planner=p, repair=False, density_radius=True)
    _draw(ss, 10)
    assert p.getRewireFactor() == pytest.approx(base)  # k does not depend on the density
    p.setKNearest(False)  # switched to r-disc after use_guidance: the next batch scales it
    _draw(ss, BATCH + 10)
    assert not uses_k_nearest(p)
    assert p.getRewireFactor() == pytest.approx(base * math.sqrt(0.9 * 0.25 + 0.1), rel=1e-6)
    bit = L.og.BITstar(ss.getSpaceInformation())
    assert uses_k_nearest(bit)
    bit.setUseKNearest(False)
    assert not uses_k_nearest(bit)
    assert not uses_k_nearest(L.og.RRT(ss.getSpaceInformation()))


def test_rewire_tuner_shrinks_with_the_informed_ellipse():
    import lwplan_ompl as L

    grid = L.OccupancyGrid(np.ones((80, 80), bool))
    start, goal = (10.5, 40.5), (70.5, 40.5)
    ss = L.make_setup(grid, start, goal)
    best = [math.inf]
    p = L.make_planner("InformedRRTstar", ss.getSpaceInformation(), guided=True)
    base = p.getRewireFactor()
    L.use_guidance(
        ss, L.GuidanceMap.uniform(grid), 0.5, seed=0, planner=p, informed=lambda: best[0]
    )
    _draw(ss, 10)
    assert p.getRewireFactor() == pytest.approx(base)  # uniform map, no solution yet
    best[0] = 62.0
    _draw(ss, 10)
    ellipse = math.pi / 4 * 62.0 * math.sqrt(62.0**2 - 60.0**2)
    assert p.getRewireFactor() == pytest.approx(base * math.sqrt(ellipse / 6400.0), rel=1e-6)
    # a band map: the informed set alone shrinks the radius; the density when it is on
    prob = np.zeros(grid.shape, np.float32)
    prob[30:50, :] = 1.0  # a quarter of the free area
    band = L.GuidanceMap(prob, grid)
    for density, scale in ((False, 1.0), (True, math.sqrt(0.5 * 0.25 + 0.5))):
        best[0] = math.inf
        L.use_guidance(
            ss, band, 0.5, seed=0, planner=p, informed=lambda: best[0], density_radius=density
        )
        _draw(ss, 10)
        assert p.getRewireFactor() == pytest.approx(base * scale, rel=1e-6)
