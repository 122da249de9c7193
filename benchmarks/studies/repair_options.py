"""How should a disconnected guidance map be repaired? Options measured on real maps.

``python -m benchmarks.studies.repair_options [--maps-root DIR] [--seeds 5] [--out FILE]``

For one far-apart task on each real map from outside the training data (by default two images
of each MP-dataset family and the Moving AI maps in ``../shared/data``), the shipped network's
raw guidance is computed once and then used, at bias 0.9, in these forms:

* ``uniform``: no guidance (bias 0), the reference;
* ``raw``: the network's map as it is (no repair);
* ``max``: a 3-cell route band of value 1 joined to the raw map by ``max`` when the support is
  disconnected (the first probe of disconnected maps);
* ``share-Q``: the band gets a share Q of the guided draws when disconnected
  (:class:`lwplan_ompl.RepairConfig` ``route_share``);
* ``always-Q``: the same, also when the raw support is already connected (``always-0.5`` was
  the default before the taut band);
* ``corridor``: guided draws only within 8 cells of the route (raw weights there, plus the
  band at share 0.5), when disconnected;
* ``wide``: share 0.5 with a 7-cell band.
* ``taut-Q`` (Q = 0.25, 0.5, 0.75): ``always-Q`` with the band painted along the route pulled
  taut (``RepairConfig(taut=True)``; ``taut-0.5`` is the default now); ``taut-wide``:
  ``taut-0.5`` with a 7-cell band; ``taut-share-0.5``: ``taut-0.5`` only when disconnected;
* ``weight-5``: ``always-0.5`` with the route cost ``1 + 5 (1 - p)`` instead of ``1 + 20 (1 - p)``.

Every option but the ``taut-*`` ones paints its band along the 8-connected route itself.

Any option may carry a softening of the network's raw map, applied before the option's repair:
``OPTION+powG`` raises every cell's probability to the power G (G < 1 lifts the unsure cells:
with the support threshold 0.1 and G = 0.5, cells from p = 0.01 get draws), ``OPTION+haloS``
takes the cell-wise maximum of the map and its Gaussian blur of S cells (a graded fringe around
a sharp map, the map's own cells unchanged). ``--options taut-0.5 taut-0.5+pow0.5`` measures both
in one sitting, task by task; ``benchmarks.studies.model_compare --old-option`` compares them.

``--dataset DIR`` takes the tasks from a ``lwplan-datagen`` dataset instead (its scenarios'
own start and goal, one per map, ``--per-family`` maps of each family, from ``--split``):
the validation set is where the options are chosen; the real maps are for the honest figures.
``--checkpoint`` picks the model (default the shipped one).

Figures per task (median over seeds): RRT's samples to its first solution at OMPL's default
range and at the paper's 2-cell step, or with ``--planner RRTstar`` the seconds until the best
path is within 1.05 x the near-optimal length (a run that does not get there within the time
limit counts as infinite). Summary: the median over tasks of the per-task ratio to uniform, the
worst task's ratio, how many tasks are worse than uniform and how many were never reached
(median infinite). The result file is ``benchmarks/results/repair_options.json`` (``--out``).
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from benchmarks.probe_io import cpu_model, git_commit, probe_parser, write_result
from benchmarks.tasks import paper_tasks, random_tasks
from lwplan_ompl import (
    GuidanceMap,
    LwplanError,
    OccupancyGrid,
    RepairConfig,
    load_map,
    make_setup,
    ob,
    og,
    seed_everything,
    use_guidance,
)
from lwplan_ompl.repair import connect, find_route, paint_band, task_cells

BASE_OPTIONS = (
    "uniform",
    "raw",
    "max",
    "share-0.5",
    "share-0.75",
    "always-0.5",
    "always-0.75",
    "corridor",
    "wide",
    "taut-0.5",
    "taut-0.25",
    "taut-0.75",
    "taut-wide",
    "taut-share-0.5",
    "weight-5",
)
SOFTENINGS = ("pow", "halo")


def parse_option(text: str) -> tuple[str, str | None, float]:
    """``OPTION[+powG|+haloS]`` -> (option, softening or None, its parameter).

    Raises:
        ValueError: an unknown option or softening, or a parameter that is not a positive number.
    """
    base, plus, soft = text.partition("+")
    if base not in BASE_OPTIONS:
        raise ValueError(f"unknown option '{base}' (choose from {' '.join(BASE_OPTIONS)})")
    if not plus:
        return base, None, 0.0
    kind = next((k for k in SOFTENINGS if soft.startswith(k)), None)
    try:
        value = float(soft[len(kind) :]) if kind else math.nan
    except ValueError:
        value = math.nan
    if kind is None or not (value > 0.0 and math.isfinite(value)):
        raise ValueError(f"softening '+{soft}' is not powG or haloS with G, S > 0")
    return base, kind, value


def soften(raw: GuidanceMap, kind: str | None, value: float) -> GuidanceMap:
    """The network's raw map softened (``pow``: p ** value; ``halo``: max(p, blur(p)) with a
    Gaussian of ``value`` cells standard deviation); ``kind`` None returns ``raw`` itself."""
    if kind is None:
        return raw
    prob = raw.prob.astype(np.float32)
    if kind == "pow":
        out = np.power(prob, np.float32(value))
    else:
        import cv2

        out = np.maximum(prob, cv2.GaussianBlur(prob, (0, 0), sigmaX=value, sigmaY=value))
    return GuidanceMap(out, raw.grid, threshold=raw.threshold, info=raw.info)


def real_maps(root: Path, per_family: int) -> list[Path]:
    """MP-dataset images (``per_family`` of each family) and every Moving AI map under root."""
    out: list[Path] = []
    mp = root / "mp_validation"
    for fam in sorted(p for p in mp.iterdir() if p.is_dir()):
        out.extend(sorted(fam.glob("*.png"))[:per_family])
    out.extend(sorted((root / "movingai").glob("*.map")))
    return out


def real_queries(root: Path, per_family: int, tasks_per_map: int):
    """(name, grid, start, goal, near-optimal length) of far-apart random tasks on the real
    maps (a generator: each map is loaded when its tasks are due)."""
    for i, path in enumerate(real_maps(root, per_family)):
        grid = load_map(path)
        for j, (s, g, opt) in enumerate(
            random_tasks(grid, tasks_per_map, np.random.default_rng([0, i]))
        ):
            yield f"{path.parent.name}/{path.name}#{j}", grid, s, g, opt.length


def dataset_queries(folder: Path, split: str, per_family: int) -> list[tuple]:
    """The same for a dataset's scenarios: one per map, ``per_family`` maps of each family.

    Raises:
        LwplanError: no dataset there, or no such split.
    """
    tasks = paper_tasks(folder, per_family, oracle=False, split=split, one_per_map=True)
    return [(t.name, t.grid, t.start, t.goal, t.optimal_length) for t in tasks]


#: the band along the 8-connected route itself (the default before ``taut``), which every
#: option but the ``taut-*`` ones uses
GRID = RepairConfig(taut=False)


def variant(name: str, raw: GuidanceMap, s, g) -> GuidanceMap | None:
    """The guidance map of option ``name`` (None = unguided)."""
    if name == "uniform":
        return None
    if name == "raw":
        return raw
    grid = raw.grid
    rep = connect(raw.prob, raw.support, grid, s, g, GRID)
    if name == "taut-wide":
        return raw.connected(s, g, RepairConfig(band_cells=7.0, taut=True))
    if name.startswith("taut-") and name[5:].replace(".", "", 1).isdigit():
        return raw.connected(s, g, RepairConfig(route_share=float(name[5:]), taut=True))
    if name == "weight-5":
        return raw.connected(s, g, RepairConfig(cost_weight=5.0, taut=False))
    if name.startswith("always-"):
        return raw.connected(
            s, g, RepairConfig(route_share=float(name[7:]), always=True, taut=False)
        )
    if rep.connected_before:
        return raw
    if name == "max":
        return GuidanceMap(np.maximum(raw.prob, rep.band.astype(np.float32)), grid)
    if name.startswith("share-"):
        return raw.connected(
            s, g, RepairConfig(route_share=float(name[6:]), always=False, taut=False)
        )
    if name == "taut-share-0.5":
        return raw.connected(s, g, RepairConfig(taut=True, always=False))
    if name == "wide":
        return raw.connected(s, g, RepairConfig(band_cells=7.0, always=False, taut=False))
    if name == "corridor":
        sc, gc = task_cells(grid, s, g)
        route = find_route(raw.prob, grid.free, sc, gc, GRID)
        corridor = paint_band(route, grid.free, 17.0)
        prob = np.where(corridor, raw.prob, 0.0)
        return GuidanceMap(prob, grid, band=rep.band, route_share=0.5)
    raise ValueError(name)


def run_once(planner: str, task, gm, bias: float, seed: int, range_cells, limit: float) -> float:
    """RRT: samples to its first solution; RRT*: seconds until its best path is within 1.05 x
    the task's near-optimal length. Inf when the run does not get there within ``limit``."""
    grid, s, g, opt = task
    seed_everything(seed)
    ss = make_setup(grid, s, g, check=False)
    stats = use_guidance(
        ss,
        gm if gm is not None else GuidanceMap.uniform(grid),
        bias if gm is not None else 0.0,
        seed=seed,
        repair=False,
    )
    si = ss.getSpaceInformation()
    p = og.RRT(si) if planner == "RRT" else og.RRTstar(si)
    if range_cells is not None:
        p.setRange(range_cells * grid.resolution)
    if planner == "RRT":
        ss.setPlanner(p)
        ss.solve(limit)
        return float(stats.samples) if ss.haveExactSolutionPath() else math.inf
    p.setKNearest(False)
    ss.setPlanner(p)
    pdef = ss.getProblemDefinition()
    pdef.getOptimizationObjective().setCostThreshold(ob.Cost(1.05 * opt))
    t0 = time.perf_counter()
    hit = []

    def on_solution(planner_, states, cost):
        if not hit and cost.value() <= 1.05 * opt:
            hit.append(time.perf_counter() - t0)

    pdef.setIntermediateSolutionCallback(ob.ReportIntermediateSolutionFn(on_solution))
    ss.solve(limit)
    return hit[0] if hit else math.inf


def measure(name: str, grid: OccupancyGrid, s, g, opt: float, args) -> dict:
    """One task's figures for every option at both ranges."""
    raw = GuidanceMap.from_model(grid, s, g, checkpoint=args.checkpoint, repair=False, tta=args.tta)
    rep = connect(raw.prob, raw.support, grid, s, g)
    row = {
        "task": name,
        "shape": list(grid.shape),
        "start": list(s),
        "goal": list(g),
        "near_optimal_length": opt,
        "connected": rep.connected_before,
        "samples" if args.planner == "RRT" else "seconds": {},
    }
    figures = row["samples" if args.planner == "RRT" else "seconds"]
    for rng_name, rc in (("default", None), ("paper", 2.0)):
        for option in args.options:
            base, kind, value = parse_option(option)
            gm = variant(base, soften(raw, kind, value), s, g)
            vals = [
                run_once(args.planner, (grid, s, g, opt), gm, 0.9, k, rc, args.time)
                for k in range(args.seeds)
            ]
            figures[f"{rng_name}/{option}"] = float(np.median(vals))
    return row


def ratio(a: float, b: float) -> float:
    if math.isinf(a) and math.isinf(b):
        return 1.0
    return a / b if b > 0 else math.inf


def main(argv: list[str] | None = None) -> int:
    ap = probe_parser("python -m benchmarks.studies.repair_options", __doc__, None)
    ap.add_argument("--per-family", type=int, default=2, help="MP images per family (default 2)")
    ap.add_argument(
        "--tasks-per-map", type=int, default=2, help="far-apart random tasks per map (default 2)"
    )
    ap.add_argument("--seeds", type=int, default=5, help="RRT runs per task and option (default 5)")
    ap.add_argument("--time", type=float, default=3.0, help="time limit per run, s (default 3)")
    ap.add_argument(
        "--planner",
        choices=("RRT", "RRTstar"),
        default="RRT",
        help="RRT: samples to the first solution (default); RRTstar: seconds to 1.05 x the "
        "near-optimal length",
    )
    ap.add_argument(
        "--options",
        nargs="+",
        default=list(BASE_OPTIONS),
        metavar="OPTION",
        help=f"options to measure (default all: {' '.join(BASE_OPTIONS)}), each optionally "
        "with a softening of the raw map, +powG or +haloS (see above); uniform is always added",
    )
    ap.add_argument(
        "--dataset",
        type=Path,
        default=None,
        help="take the tasks from this lwplan-datagen dataset (one scenario per map, "
        "--per-family maps of each family) instead of the real maps under --maps-root",
    )
    ap.add_argument(
        "--split",
        choices=("train", "test"),
        default="train",
        help="the dataset's split to take them from (default train: a validation dataset "
        "made with --test-fraction 0 holds only that one)",
    )
    ap.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="model file (.pt or .onnx; default the shipped model)",
    )
    ap.add_argument(
        "--tta",
        action="store_true",
        help="the network's map averaged over each task's symmetric views "
        "(GuidanceMap.from_model(..., tta=True))",
    )
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.per_family < 1 or args.tasks_per_map < 1 or not args.time > 0:
        print(
            "repair_options: error: --seeds, --per-family and --tasks-per-map must be >= 1 "
            "and --time > 0",
            file=sys.stderr,
        )
        return 2
    for option in args.options:
        try:
            parse_option(option)
        except ValueError as exc:
            print(f"repair_options: error: {exc}", file=sys.stderr)
            return 2
    if args.checkpoint is not None and not args.checkpoint.is_file():
        print(f"repair_options: error: no model file {args.checkpoint}", file=sys.stderr)
        return 2
    # uniform first (the summary's reference), once, whatever the order given
    args.options = ["uniform", *dict.fromkeys(o for o in args.options if o != "uniform")]
    if args.out is None:
        suffix = "" if args.planner == "RRT" else "_rrtstar"
        args.out = Path(f"benchmarks/results/repair_options{suffix}.json")
    key = "samples" if args.planner == "RRT" else "seconds"
    if args.dataset is not None:
        try:
            queries = dataset_queries(args.dataset, args.split, args.per_family)
        except LwplanError as exc:
            print(f"repair_options: error: {exc}", file=sys.stderr)
            return 2
    elif not (args.maps_root / "mp_validation").is_dir():
        print(f"repair_options: error: no mp_validation/ under {args.maps_root}", file=sys.stderr)
        return 2
    else:
        queries = real_queries(args.maps_root, args.per_family, args.tasks_per_map)
    warnings.simplefilter("ignore", RuntimeWarning)
    rows = []
    for name, grid, s, g, opt in queries:
        rows.append(measure(name, grid, s, g, opt, args))
        row = rows[-1]
        scale = 1.0 if args.planner == "RRT" else 1000.0  # samples, or milliseconds
        shown = {
            k[6:]: round(v * scale) if math.isfinite(v) else "inf"
            for k, v in row[key].items()
            if k.startswith("paper")
        }
        print(row["task"], "connected" if row["connected"] else "DISCONNECTED", shown, flush=True)
    summary = {}
    for rng_name in ("default", "paper"):
        for name in args.options[1:]:
            r = [ratio(x[key][f"{rng_name}/{name}"], x[key][f"{rng_name}/uniform"]) for x in rows]
            worst = int(np.argmax(r))
            summary[f"{rng_name}/{name}"] = {
                "median_ratio_to_uniform": float(np.median(r)),
                "worst_ratio": r[worst],
                "worst_task": rows[worst]["task"],
                "tasks_worse_than_uniform": int(sum(v > 1.0 for v in r)),
                "tasks_never": int(sum(math.isinf(x[key][f"{rng_name}/{name}"]) for x in rows)),
                "disconnected_tasks_median_ratio": float(
                    np.median(
                        [v for v, x in zip(r, rows, strict=True) if not x["connected"]]
                        or [math.nan]
                    )
                ),
            }
    out = {
        "command": "python -m benchmarks.studies.repair_options " + " ".join(argv or sys.argv[1:]),
        "commit": git_commit(Path(__file__).resolve().parents[2]),
        "cpu": cpu_model(),
        "seeds": args.seeds,
        "time_limit_s": args.time,
        "tasks": rows,
        "uniform_tasks_never": {
            rng: int(sum(math.isinf(x[key][f"{rng}/uniform"]) for x in rows))
            for rng in ("default", "paper")
        },
        "summary": summary,
    }
    write_result(args.out, out)
    for k, v in summary.items():
        print(
            f"{k:22s} median x{v['median_ratio_to_uniform']:.2f}  worst x{v['worst_ratio']:.2f} "
            f"({v['worst_task']})  worse than uniform: {v['tasks_worse_than_uniform']}  "
            f"never: {v['tasks_never']}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
