"""Why perfect guidance does not speed up Informed RRT* at OMPL's default range.

``python -m benchmarks.studies.guidance_limits [--maps-root DIR] [--maps NAME ...] [--experiments ...]``

Each task is one far-apart random task per Moving AI map (``benchmarks.tasks.random_tasks``,
seed ``(0, i)``), its near-optimal length from ``benchmarks.optimal``. Every run is one
Informed RRT* (or BIT*) solve on a fresh ``SimpleSetup`` that stops at 1.05 x the near-optimal
length or after ``--cpu-limit`` seconds of *process CPU time* (the machine is shared, so CPU
time, not wall time, is the clock; a termination condition reads it once per iteration).
Seeds and configurations are interleaved (seed-major). Figures per run: CPU seconds and
planner iterations to 1.05 x optimum (inf when not reached), the best ratio reached, motion
checks per iteration and the share of them that hit a wall, the samples our sampler served
per planner iteration after the first solution (OMPL's rejection sampler discards draws
outside the informed set), and the share of the final path inside the guidance band.

Guidance ("the best a network could say", value 1 on free cells, 0 elsewhere):

* ``grid3``: free cells within 3 cells of the 16-connected grid shortest path (7 cells wide:
  the band of the first probe of disconnected maps);
* ``vis3`` / ``vis8``: within 3 / 8 cells of the visibility-graph near-optimal path
  (``benchmarks.optimal.oracle_band``), which hugs the corners.

Experiments (``--experiments``; each a list of configurations run on every map):

* ``throughput``: iterations per CPU second for 1 s runs that never stop early; OMPL's C++
  direct informed sampler vs our Python sampler at bias 0 (rejection sampling, and with
  ``use_guidance(..., informed=planner)``) vs band guidance; plus a cProfile split of one run
  of each (sampling / motion checks / state checks / the rest: OMPL's nearest-neighbour
  search, rewiring and bookkeeping in C++);
* ``band``: unguided vs guided (bias 0.9) with each band, rejection sampling and ``informed=``;
* ``radius``: the rewiring neighbourhood: r-disc with the rewire factor scaled to the band's
  share of the free area (OMPL's radius assumes uniform density over the whole space), and
  k-nearest rewiring;
* ``range``: the step size set to the corridor scale (``--short-range`` cells) instead of
  OMPL's default (a fifth of the map's extent);
* ``bias``: bias 0.5 vs 0.9;
* ``bitstar``: BIT*, unguided vs guided through ``ob.MultiOptimizationObjective``;
* ``long``: the most promising set-ups side by side (meant for a longer ``--cpu-limit`` on the
  mazes, where nothing reaches a first solution in 4 s).

The result file is ``benchmarks/results/guidance_limits.json`` (written atomically); the
findings are in ``benchmarks/results/guidance_limits.md``.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import math
import pstats
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from skimage.graph import MCP_Geometric

from benchmarks.aggregate import json_safe
from benchmarks.optimal import grid_path, oracle_band
from benchmarks.recorder import detach_solution_callback
from benchmarks.studies.limits_setups import EXPERIMENT_NAMES, Config, experiments
from benchmarks.tasks import random_tasks
from lwplan_ompl import (
    GuidanceMap,
    OccupancyGrid,
    load_map,
    make_setup,
    ob,
    og,
    path_xy,
    seed_everything,
    use_guidance,
)
from lwplan_ompl.validity import SegmentMotionValidator
from nets.fileio import atomic_write_text

#: ``shared/data/movingai`` beside the checkout (or beside the worktrees' folder).
DEFAULT_ROOT = next(
    (
        p / "shared" / "data" / "movingai"
        for p in Path(__file__).resolve().parents[3:5]
        if (p / "shared" / "data" / "movingai").is_dir()
    ),
    Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai",
)
DEFAULT_MAPS = ("maze512-16-1", "maze512-4-1", "warehouse-10-20-10-2-2", "Paris_1_256")
DEFAULT_OUT = Path("benchmarks/results/guidance_limits.json")
TOLERANCE = 1.05


@dataclass
class TaskInfo:
    """One task and its oracle bands."""

    name: str
    grid: OccupancyGrid
    start: tuple[float, float]
    goal: tuple[float, float]
    optimal: float
    vis_path: np.ndarray
    grid_poly: np.ndarray
    bands: dict[str, np.ndarray] = field(default_factory=dict)
    goal_dist: np.ndarray | None = None


@dataclass
class RunResult:
    """Figures of one run (times in CPU seconds)."""

    config: str
    seed: int
    cpu_to_tol: float
    wall_to_tol: float
    iters_to_tol: float
    first_solution_cpu: float
    best_ratio: float
    iterations: int
    cpu_s: float
    iters_per_cpu_s: float
    motion_checks_per_iter: float
    motion_invalid_share: float
    mean_checked_length_cells: float
    motion_check_time_share: float
    draws_per_iter_informed: float
    guided_share: float
    final_in_band: float
    tree_vertices: int
    route_progress: float
    range_cells: float
    rewire_factor: float


class CountingValidator(SegmentMotionValidator):
    """The project's segment validator, counting calls, checked length (cells) and the wall
    time spent in it (two ``perf_counter`` reads per call, about 0.2 us)."""

    def __init__(self, si, grid: OccupancyGrid) -> None:
        super().__init__(si, grid)
        self.calls = 0
        self.length = 0.0
        self.seconds = 0.0  # wall seconds inside the checks

    def checkMotion(self, s1, s2, last_valid=None) -> bool:  # noqa: N802 (OMPL's name)
        self.calls += 1
        self.length += math.hypot(s2[0] - s1[0], s2[1] - s1[1])
        t0 = time.perf_counter()
        ok = SegmentMotionValidator.checkMotion(self, s1, s2, last_valid)
        self.seconds += time.perf_counter() - t0
        return ok


def polyline_in_band(grid: OccupancyGrid, path: np.ndarray, band: np.ndarray) -> float:
    """Share of the length of ``path`` ((N, 2) world metres) whose points lie in band cells
    (sampled every 0.1 cell)."""
    inside, total = 0.0, 0.0
    for a, b in zip(path[:-1], path[1:], strict=True):
        seg = float(np.hypot(*(b - a)))
        n = max(2, int(seg / (0.1 * grid.resolution)) + 1)
        t = np.linspace(0.0, 1.0, n)
        pts = a[None, :] + t[:, None] * (b - a)[None, :]
        rows, cols = grid.world_to_cell(pts[:, 0], pts[:, 1])
        rows = np.clip(rows, 0, grid.height - 1)
        cols = np.clip(cols, 0, grid.width - 1)
        inside += seg * float(band[rows, cols].mean())
        total += seg
    return inside / total if total else math.nan


def make_task(root: Path, name: str, index: int) -> TaskInfo:
    """The map's far-apart random task with its bands."""
    grid = load_map(root / f"{name}.map")
    s, g, opt = random_tasks(grid, 1, np.random.default_rng([0, index]))[0]
    _, cells = grid_path(grid.free, grid.world_to_cell(*s), grid.world_to_cell(*g))
    poly = np.array([grid.cell_to_world(r, c) for r, c in cells], float)
    poly = np.concatenate([[s], poly, [g]])
    t = TaskInfo(name, grid, s, g, opt.length, np.asarray(opt.path, float), poly)
    t.bands["grid3"] = oracle_band(grid, poly, 3.0)
    t.bands["vis3"] = oracle_band(grid, t.vis_path, 3.0)
    t.bands["vis8"] = oracle_band(grid, t.vis_path, 8.0)
    cost = np.where(grid.free, 1.0, np.inf)
    gr, gc = grid.world_to_cell(*g)
    t.goal_dist, _ = MCP_Geometric(cost).find_costs([(int(gr), int(gc))])
    return t


def route_progress(task: TaskInfo, planner, si) -> tuple[int, float]:
    """(tree vertices, how far the tree got towards the goal): 1 - (least geodesic distance
    from a tree vertex to the goal) / (the start's), so 0 = no progress, 1 = reached."""
    pd = ob.PlannerData(si)
    planner.getPlannerData(pd)
    n = pd.numVertices()
    if n == 0:
        return 0, 0.0
    xy = np.array(
        [(pd.getVertex(i).getState()[0], pd.getVertex(i).getState()[1]) for i in range(n)]
    )
    rows, cols = task.grid.world_to_cell(xy[:, 0], xy[:, 1])
    ok = (rows >= 0) & (rows < task.grid.height) & (cols >= 0) & (cols < task.grid.width)
    d = task.goal_dist[rows[ok], cols[ok]]
    sr, sc = task.grid.world_to_cell(*task.start)
    d0 = float(task.goal_dist[sr, sc])
    return n, float(1.0 - np.min(d) / d0) if d0 > 0 and d.size else 0.0


def _prop(planner, prefix: str) -> str:
    props = planner.getPlannerProgressProperties()
    key = next(k for k in props.keys() if k.startswith(prefix))  # noqa: SIM118 (Boost map)
    return props[key]()


def _iterations(planner) -> int:
    """RRT* iterations; for BIT* the edge collision checks (it has no iteration counter)."""
    if isinstance(planner, og.InformedRRTstar):
        return int(_prop(planner, "iterations"))
    return int(_prop(planner, "edge collision checks"))


def run_one(task: TaskInfo, cfg: Config, seed: int, cpu_limit: float) -> RunResult:
    """One solve; see the module docstring for the figures."""
    seed_everything(seed)
    grid = task.grid
    ss = make_setup(grid, task.start, task.goal, check=False)
    si = ss.getSpaceInformation()
    mv = CountingValidator(si, grid)
    si.setMotionValidator(mv)
    if cfg.planner == "bitstar" and cfg.sampler == "python":
        obj = ob.MultiOptimizationObjective(si)
        obj.addObjective(ob.PathLengthOptimizationObjective(si), 1.0)
        ss.setOptimizationObjective(obj)
    objective = ss.getProblemDefinition().getOptimizationObjective()
    if cfg.stop:
        objective.setCostThreshold(ob.Cost(TOLERANCE * task.optimal))
    if cfg.planner == "irrt":
        planner = og.InformedRRTstar(si)
        planner.setKNearest(cfg.knearest)
        if cfg.sampler == "python":
            planner.setInformedSampling(False)
            planner.setSampleRejection(True)
    else:
        planner = og.BITstar(si)
    band = task.bands.get(cfg.guidance) if cfg.guidance else None
    stats = None
    if cfg.sampler == "python":
        gm = GuidanceMap(band, grid) if band is not None else GuidanceMap.uniform(grid)
        stats = use_guidance(
            ss,
            gm,
            cfg.bias if band is not None else 0.0,
            seed=seed,
            repair=False,
            informed=planner if cfg.informed else None,
        )
    ss.setPlanner(planner)
    ss.setup()
    if cfg.planner == "irrt":
        if cfg.range_cells is not None:
            planner.setRange(cfg.range_cells * grid.resolution)
        if cfg.rewire_scale and band is not None:
            share = cfg.bias * band.sum() / grid.free.sum() + (1 - cfg.bias)
            planner.setRewireFactor(planner.getRewireFactor() * math.sqrt(share))
    rng_cells = planner.getRange() / grid.resolution if hasattr(planner, "getRange") else math.nan
    rewire = planner.getRewireFactor() if hasattr(planner, "getRewireFactor") else math.nan
    pdef = ss.getProblemDefinition()
    hit: list = []
    first: list = []
    mark: list = []
    c0, w0 = time.process_time(), time.perf_counter()

    def on_solution(_planner, _states, cost) -> None:
        c = cost.value()
        if not first:
            first.append(time.process_time() - c0)
            mark.append((_iterations(planner), stats.samples if stats else 0))
        if not hit and c <= TOLERANCE * task.optimal:
            hit.append((time.process_time() - c0, time.perf_counter() - w0, _iterations(planner)))

    pdef.setIntermediateSolutionCallback(ob.ReportIntermediateSolutionFn(on_solution))
    deadline = c0 + cpu_limit
    ptc = ob.PlannerTerminationCondition(
        ob.PlannerTerminationConditionFn(lambda: time.process_time() > deadline)
    )
    ss.solve(ptc)
    cpu = time.process_time() - c0
    detach_solution_callback(pdef)  # on_solution holds the planner
    n_vertices, progress = route_progress(task, planner, si)
    wall = time.perf_counter() - w0
    iters = _iterations(planner)
    best = math.inf
    final_in = math.nan
    if ss.haveExactSolutionPath():
        path = path_xy(ss.getSolutionPath())
        best = float(np.sum(np.hypot(*np.diff(path, axis=0).T))) / task.optimal
        final_in = polyline_in_band(
            grid, path, task.bands["grid3" if band is None else cfg.guidance] > 0
        )
    if hit:  # the callback saw it first
        best = min(best, TOLERANCE)
    draws = math.nan
    if stats is not None and mark and iters > mark[0][0]:
        draws = (stats.samples - mark[0][1]) / (iters - mark[0][0])
    return RunResult(
        config=cfg.name,
        seed=seed,
        cpu_to_tol=hit[0][0] if hit else math.inf,
        wall_to_tol=hit[0][1] if hit else math.inf,
        iters_to_tol=hit[0][2] if hit else math.inf,
        first_solution_cpu=first[0] if first else math.inf,
        best_ratio=best,
        iterations=iters,
        cpu_s=cpu,
        iters_per_cpu_s=iters / cpu if cpu > 0 else math.nan,
        motion_checks_per_iter=mv.calls / iters if iters else math.nan,
        motion_invalid_share=mv.invalid / mv.calls if mv.calls else math.nan,
        mean_checked_length_cells=mv.length / mv.calls / grid.resolution if mv.calls else 0.0,
        motion_check_time_share=mv.seconds / wall if wall > 0 else math.nan,
        draws_per_iter_informed=draws,
        guided_share=stats.guided_share if stats else 0.0,
        final_in_band=final_in,
        tree_vertices=n_vertices,
        route_progress=progress,
        range_cells=rng_cells,
        rewire_factor=rewire,
    )


def profile_split(task: TaskInfo, cfg: Config, seed: int, cpu_limit: float) -> dict:
    """cProfile one run: shares of CPU time in our Python callbacks and in OMPL's C++ (the
    profiler's own per-call overhead inflates the Python shares)."""
    prof = cProfile.Profile()
    prof.enable()
    res = run_one(task, cfg, seed, cpu_limit)
    prof.disable()
    st = pstats.Stats(prof)
    split: dict[str, float] = {}
    for (file, line, func), (_cc, _nc, tt, _ct, _callers) in st.stats.items():
        where = f"{Path(file).name}:{line}({func})"
        group = "other Python"
        if func == "run_one":  # OMPL's solve is no Python function: its C++ time lands here
            group = "OMPL C++ (nearest neighbours, rewiring, bookkeeping)"
        elif func == "isValid":
            group = "state checks"
        elif func in ("checkMotion", "first_hit", "_cell") or any(
            b in func for b in ("builtins.min", "builtins.max", "builtins.abs", "math.")
        ):
            group = "motion checks"
        elif "sampler.py" in where or "guidance.py" in where:
            group = "sampling (our sampler)"
        elif func in ("<lambda>", "<built-in method time.process_time>"):
            group = "termination check"
        split[group] = split.get(group, 0.0) + tt
    total = sum(split.values())
    return {
        "config": cfg.name,
        "iterations": res.iterations,
        "cpu_s_profiled": total,
        "share": {k: v / total for k, v in sorted(split.items())},
    }


def median(vals: list[float]) -> float:
    v = [x for x in vals if not math.isnan(x)]
    return float(np.median(v)) if v else math.nan


def summarize(runs: list[RunResult]) -> dict:
    """Medians over seeds per configuration (inf counts as never)."""
    out = {}
    for name in dict.fromkeys(r.config for r in runs):
        rs = [r for r in runs if r.config == name]
        out[name] = {
            "success": sum(math.isfinite(r.cpu_to_tol) for r in rs) / len(rs),
            **{
                k: median([getattr(r, k) for r in rs])
                for k in (
                    "cpu_to_tol",
                    "iters_to_tol",
                    "first_solution_cpu",
                    "best_ratio",
                    "iters_per_cpu_s",
                    "motion_checks_per_iter",
                    "motion_invalid_share",
                    "mean_checked_length_cells",
                    "motion_check_time_share",
                    "draws_per_iter_informed",
                    "guided_share",
                    "final_in_band",
                    "tree_vertices",
                    "route_progress",
                    "range_cells",
                    "rewire_factor",
                )
            },
        }
    return out


def write_json(path: Path, doc: dict) -> None:
    """Write atomically (temp file in the same folder, then rename)."""
    atomic_write_text(path, json.dumps(json_safe(doc), indent=1), make_parents=True)


def merge_results(files: list[Path], out: Path) -> int:
    """Merge result files into ``out`` (per map and experiment; commands concatenated)."""
    doc: dict = {"maps": {}, "tolerance": TOLERANCE, "commands": []}
    for f in files:
        try:
            part = json.loads(f.read_text())
            maps = part["maps"]
        except (OSError, ValueError, KeyError, TypeError):
            print(f"guidance_limits: error: {f} is not a result file", file=sys.stderr)
            return 2
        doc["commands"] += part.get("commands", [])
        for name, entry in maps.items():
            doc["maps"].setdefault(name, {}).update(entry)
    write_json(out, doc)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.guidance_limits",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--maps-root",
        type=Path,
        default=DEFAULT_ROOT,
        help="folder of Moving AI .map files (default ../shared/data/movingai)",
    )
    ap.add_argument(
        "--maps",
        nargs="+",
        default=list(DEFAULT_MAPS),
        metavar="NAME",
        help="map names without .map (default: %(default)s)",
    )
    ap.add_argument(
        "--experiments",
        nargs="+",
        default=["throughput", "band"],
        choices=EXPERIMENT_NAMES,
        metavar="EXP",
        help=f"experiments to run, of {' '.join(EXPERIMENT_NAMES)} (default: throughput band)",
    )
    ap.add_argument("--seeds", type=int, default=3, help="runs per configuration (default 3)")
    ap.add_argument(
        "--cpu-limit",
        type=float,
        default=4.0,
        help="CPU seconds per run on maps of 512 cells, scaled by the longer side "
        "(min 1 s) on smaller maps (default 4)",
    )
    ap.add_argument(
        "--short-range",
        type=float,
        default=8.0,
        help="step size in cells for the range experiment (default 8)",
    )
    ap.add_argument(
        "--no-profile",
        action="store_true",
        help="skip the cProfile split of the throughput experiment",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        help="result file; an existing one is updated per map and experiment (default %(default)s)",
    )
    ap.add_argument(
        "--merge",
        nargs="+",
        type=Path,
        default=None,
        metavar="FILE",
        help="instead of running: merge these result files (of runs made in "
        "parallel with different --out) into --out, later files winning per map "
        "and experiment",
    )
    args = ap.parse_args(argv)
    if args.merge:
        return merge_results(args.merge, args.out)
    if args.seeds < 1 or not args.cpu_limit > 0 or not args.short_range > 0:
        print(
            "guidance_limits: error: --seeds, --cpu-limit, --short-range must be > 0",
            file=sys.stderr,
        )
        return 2
    missing = [m for m in args.maps if not (args.maps_root / f"{m}.map").is_file()]
    if missing:
        print(
            f"guidance_limits: error: no {missing[0]}.map under {args.maps_root}", file=sys.stderr
        )
        return 2
    setups = experiments(args.short_range)
    warnings.simplefilter("ignore", RuntimeWarning)
    doc: dict = {}
    if args.out.is_file():
        try:
            doc = json.loads(args.out.read_text())
        except (OSError, ValueError):
            doc = {}
    doc.setdefault("maps", {})
    doc["tolerance"] = TOLERANCE
    doc.setdefault("commands", []).append(
        "python -m benchmarks.studies.guidance_limits "
        + " ".join(argv if argv is not None else sys.argv[1:])
    )
    for name in args.maps:
        index = list(DEFAULT_MAPS).index(name) if name in DEFAULT_MAPS else len(DEFAULT_MAPS)
        task = make_task(args.maps_root, name, index)
        limit = max(1.0, args.cpu_limit * max(task.grid.shape) / 512)
        free = float(task.grid.free.sum())
        entry = doc["maps"].setdefault(name, {})
        entry["task"] = {
            "shape": list(task.grid.shape),
            "start": list(task.start),
            "goal": list(task.goal),
            "near_optimal_length": task.optimal,
            "straight_distance": math.dist(task.start, task.goal),
            "vis_path_bends": len(task.vis_path) - 2,
            "band_area_share_of_free": {k: float(v.sum()) / free for k, v in task.bands.items()},
            "vis_path_in_grid3_band": polyline_in_band(
                task.grid, task.vis_path, task.bands["grid3"] > 0
            ),
            "grid_path_in_vis3_band": polyline_in_band(
                task.grid, task.grid_poly, task.bands["vis3"] > 0
            ),
        }
        print(name, json.dumps(json_safe(entry["task"])), flush=True)
        for exp in args.experiments:
            cfgs = setups[exp]
            cpu = 1.0 if exp == "throughput" else limit
            runs = []
            for seed in range(args.seeds):
                for cfg in cfgs:
                    r = run_one(task, cfg, seed, cpu)
                    runs.append(r)
                    print(
                        f"  {exp:10s} {cfg.name:34s} seed {seed}: to-tol {r.cpu_to_tol:.2f} s "
                        f"ratio {r.best_ratio:.3f} it/s {r.iters_per_cpu_s:.0f} "
                        f"mc/it {r.motion_checks_per_iter:.1f} draws/it "
                        f"{r.draws_per_iter_informed:.2f} progress {r.route_progress:.2f}",
                        flush=True,
                    )
            res = {
                "cpu_limit_s": cpu,
                "seeds": args.seeds,
                "summary": summarize(runs),
                "runs": [asdict(r) for r in runs],
            }
            if exp == "throughput" and not args.no_profile:
                res["profile"] = [profile_split(task, c, 0, cpu) for c in cfgs]
            entry[exp] = res
            write_json(args.out, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
