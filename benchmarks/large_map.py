"""A 200 m ROS map at 5 cm (4000 x 4000 cells): time and memory of load, setup and a guided plan.

Target: the setup of such a map (``make_setup``: start/goal checks, state space,
validity checker, motion validator) takes <= 1 s and <= 500 MB above the map itself, and a
guided plan on it works. The network sees the map shrunk to its 128-cell input
(:func:`lwplan_ompl.model.to_network_grid`: longer side scaled, area averaging) and its
prediction is scaled back to 4000 x 4000; the map is not tiled.

The map is made here (seeded), written as a ROS ``map_server`` PGM + YAML with origin
(-100, -100) and loaded with :func:`lwplan_ompl.load_map`: a floor of 10 m rooms with 30 cm
walls, a 1.5 m door in every wall, and furniture boxes. Each phase runs in a fresh interpreter
(one per repeat, so peak memory is that phase's own), with a thread sampling the resident set
every 2 ms:

* ``model``: importing torch and loading the shipped model (once per process; not setup);
* ``load``: ``load_map`` of the YAML (its resident growth is "the map itself");
* ``setup``: ``make_setup`` on the loaded grid;
* ``guidance``: ``GuidanceMap.from_model`` (shrink, inference, scale back, connectivity repair);
* ``install``: ``use_guidance`` on the setup;
* ``plan``: a 1 s ``solve`` of guided RRT* (range 20 cells = 1 m; the paper's 2 cells is for
  128-cell maps);
* ``route``: ``GuidanceMap.route`` (the learning-free route band: validation, the route on the
  map's blocks, the band and its sampling table), on the loaded grid;
* ``plan_route``: the same 1 s guided RRT* on a second setup, guided by the route band instead
  of the network (``use_guidance`` with the route map; the setup is made outside the phase).

``s`` is wall-clock seconds, ``cpu_s`` the process's CPU seconds (all threads; less sensitive to
other jobs on a shared machine), ``mb`` the peak resident set above the level just before the
phase. With
``--compare DIR`` the same phases also run with the package from another checkout (e.g. the
main branch before this change), interleaved with this one, medians of ``--repeats``.

Run: ``python -m benchmarks.large_map [--repeats 3] [--compare /work/main]``; result in
``benchmarks/results/large_map.json`` (atomic write).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from nets.fileio import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "benchmarks" / "results" / "large_map.json"
SIZE, RES, ORIGIN = 4000, 0.05, (-100.0, -100.0)
START, GOAL = (-95.0, -95.0), (-45.0, -55.0)  # five rooms apart in x, four in y
RANGE_CELLS = 20.0


def make_floor(size: int = SIZE, seed: int = 0) -> np.ndarray:
    """(size, size) uint8 PGM pixels in ROS's convention: 254 free, 0 occupied."""
    rng = np.random.default_rng(seed)
    img = np.full((size, size), 254, np.uint8)
    room, wall, door = 200, 6, 30  # cells: 10 m, 30 cm, 1.5 m
    for k in range(0, size, room):
        img[k : k + wall, :] = 0
        img[:, k : k + wall] = 0
    for k in range(0, size, room):
        for j in range(0, size, room):
            a = j + int(rng.integers(wall + 5, room - door - 5))
            img[k : k + wall, a : a + door] = 254  # door in the horizontal wall
            b = j + int(rng.integers(wall + 5, room - door - 5))
            img[b : b + door, k : k + wall] = 254  # door in the vertical wall
    for _ in range(size * size // 20000):  # furniture: up to 1 m boxes
        r, c = rng.integers(0, size - 20, 2)
        h, w = rng.integers(4, 20, 2)
        img[r : r + h, c : c + w] = 0
    img[size - 2 * room : size - 2 * room + 20, 0:20] = 254  # keep the start's corner clear
    return img


def write_ros_map(folder: Path) -> Path:
    import cv2

    cv2.imwrite(str(folder / "floor.pgm"), make_floor())
    (folder / "floor.yaml").write_text(
        f"image: floor.pgm\nresolution: {RES}\norigin: [{ORIGIN[0]}, {ORIGIN[1]}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return folder / "floor.yaml"


class _Peak:
    """Samples this process's resident set size (MB) in a background thread."""

    def __init__(self) -> None:
        self.page = os.sysconf("SC_PAGE_SIZE") / 2**20
        self.peak = self.now()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def now(self) -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * self.page

    def _run(self) -> None:
        while not self._stop.wait(0.002):
            self.peak = max(self.peak, self.now())

    def reset(self) -> float:
        self.peak = base = self.now()
        return base

    def stop(self) -> None:
        self._stop.set()
        self._t.join()


def run_phases(yaml_path: str) -> dict:
    """All phases in this interpreter; returns {phase: {"s": seconds, "mb": peak MB above}}."""
    from lwplan_ompl import (
        GuidanceMap,
        load_map,
        make_planner,
        make_setup,
        seed_everything,
        use_guidance,
    )
    from lwplan_ompl.model import load_model

    peak = _Peak()
    out: dict = {}

    def phase(name, fn):
        base = peak.reset()
        c0, t0 = time.process_time(), time.perf_counter()
        value = fn()
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        peak.peak = max(peak.peak, peak.now())
        out[name] = {"s": round(dt, 3), "cpu_s": round(cpu, 3), "mb": round(peak.peak - base, 1)}
        return value

    phase("model", lambda: load_model())
    grid = phase("load", lambda: load_map(yaml_path))
    out["load"]["map_shape"] = list(grid.shape)
    ss = phase("setup", lambda: make_setup(grid, START, GOAL))
    gm = phase("guidance", lambda: GuidanceMap.from_model(grid, START, GOAL))
    stats = phase("install", lambda: use_guidance(ss, gm, bias_factor=0.9, seed=0))
    si = ss.getSpaceInformation()
    ss.setPlanner(make_planner("RRTstar", si, guided=True, range_cells=RANGE_CELLS, resolution=RES))
    seed_everything(0)
    phase("plan", lambda: ss.solve(1.0))
    out["plan"].update(
        solved=bool(ss.haveExactSolutionPath()),
        path_length_m=round(float(ss.getSolutionPath().length()), 2)
        if ss.haveExactSolutionPath()
        else None,
        samples=int(stats.samples),
        guided_samples=int(stats.guided_samples),
    )
    out["guidance"]["inference_time_s"] = round(gm.info.inference_time_s, 3)
    rgm = phase("route", lambda: GuidanceMap.route(grid, START, GOAL))
    out["route"]["band_cells"] = int(rgm.band.sum())
    ss2 = make_setup(grid, START, GOAL)
    rstats = use_guidance(ss2, rgm, bias_factor=0.9, seed=0)
    si2 = ss2.getSpaceInformation()
    ss2.setPlanner(
        make_planner("RRTstar", si2, guided=True, range_cells=RANGE_CELLS, resolution=RES)
    )
    seed_everything(0)
    phase("plan_route", lambda: ss2.solve(1.0))
    solved = bool(ss2.haveExactSolutionPath())
    out["plan_route"].update(
        solved=solved,
        path_length_m=round(float(ss2.getSolutionPath().length()), 2) if solved else None,
        samples=int(rstats.samples),
        guided_samples=int(rstats.guided_samples),
    )
    peak.stop()
    return out


def _child(yaml_path: Path, code: Path | None) -> dict:
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = str(code) + os.pathsep + env.get("PYTHONPATH", "")
    src = (
        "import importlib.util, json, sys\n"
        "spec = importlib.util.spec_from_file_location('large_map_bench', sys.argv[2])\n"
        "mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)\n"
        "print(json.dumps(mod.run_phases(sys.argv[1])))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", src, str(yaml_path), str(Path(__file__).resolve())],
        capture_output=True,
        text=True,
        env=env,
        cwd=str(code or ROOT),
        timeout=600,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"phase run failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _median(runs: list[dict]) -> dict:
    out: dict = {}
    for name in runs[0]:
        out[name] = {}
        for key, v in runs[0][name].items():
            vals = [r[name][key] for r in runs]
            is_num = isinstance(v, (int, float)) and not isinstance(v, bool)
            out[name][key] = statistics.median(vals) if is_num and v is not None else vals[-1]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.large_map", description=__doc__)
    p.add_argument("--repeats", type=int, default=3, help="fresh interpreters per code version")
    p.add_argument(
        "--compare",
        type=Path,
        default=None,
        help="a checkout whose lwplan_ompl runs the same phases, interleaved (e.g. /work/main)",
    )
    p.add_argument("--label", default=None, help="what the --compare checkout is, for the JSON")
    p.add_argument("--out", type=Path, default=RESULT, help="result JSON (default %(default)s)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        yaml_path = write_ros_map(Path(tmp))
        ours, theirs = [], []
        for _ in range(args.repeats):
            ours.append(_child(yaml_path, None))
            if args.compare is not None:
                theirs.append(_child(yaml_path, args.compare))
    result = {
        "what": "4000 x 4000 ROS map (200 m at 5 cm, origin -100 -100): per-phase seconds and "
        "peak resident MB above the level before the phase; medians of fresh interpreters",
        "command": "python -m benchmarks.large_map"
        + (f" --repeats {args.repeats}" if args.repeats != 3 else "")
        + (f" --compare {args.compare}" if args.compare else "")
        + (f" --label {args.label!r}" if args.label else ""),
        "start": START,
        "goal": GOAL,
        "planner": f"guided RRT*, bias 0.9, range {RANGE_CELLS:g} cells, 1 s",
        "network_input": "the map shrunk to 128 cells on its longer side (not tiled)",
        "targets": {"setup_s": 1.0, "setup_mb_above_map": 500},
        "this_branch": _median(ours),
        "runs": ours,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_at_end": round(os.getloadavg()[0], 1),
        },
    }
    if theirs:
        result["compare"] = {"code": args.label or str(args.compare), **_median(theirs)}
        result["compare_runs"] = theirs
    setup = result["this_branch"]["setup"]
    result["met"] = {
        "setup_s": setup["s"] <= 1.0,
        "setup_mb": setup["mb"] <= 500,
        "plan_solved": result["this_branch"]["plan"]["solved"],
    }
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n", make_parents=True)
    print(json.dumps({k: result[k] for k in ("this_branch", "met")}, indent=1))
    if theirs:
        print(json.dumps(result["compare"], indent=1)[:3000])
    return 0


if __name__ == "__main__":
    sys.exit(main())
