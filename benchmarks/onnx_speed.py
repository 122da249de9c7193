"""ONNX Runtime vs PyTorch for the guidance network, side by side.

1. Agreement: the shipped ``default.onnx`` vs ``default.pt`` on ``--tasks`` tasks (MP dataset
   maps from ``--maps``, each with a seeded random free start and goal at least a quarter of
   the map's diagonal apart), each brought to 64, 128, 256 and 512 cells by the runtime's own
   preprocessing (:func:`nets.resize.prepare_input`). Targets: max |ONNX - PyTorch| <= 1e-4;
   the thresholded (>= 0.1) regions identical on >= 99.9 % of the cells.
2. CPU latency of the forward pass, batch 1, at 64, 128 and 256 cells, with 1 and 2 threads
   (PyTorch ``torch.set_num_threads``, ONNX Runtime ``intra_op_num_threads``); the two
   backends alternate call by call, every configuration ``--repeats`` times, figure = median.
   Target: ONNX Runtime <= 0.5x PyTorch.
3. A fresh process that plans one guided task (``lwplan plan`` on the demo map, RRT, first
   solution) with ``--backend onnx`` and ``--backend torch``, imports included,
   ``OMP_NUM_THREADS=1``: wall time and peak RSS (``wait4``), interleaved, median of
   ``--process-repeats``. Target: ONNX <= 0.5x of both.
4. With ``--light-venv``: a throw-away venv under /tmp with ``pip install .`` only (the
   runtime dependencies: no PyTorch), size of its site-packages next to this interpreter's
   (the full ``.[all]`` install with PyTorch), the fresh-process plan run in it too; the venv
   is deleted afterwards.

Result: ``benchmarks/results/onnx_speed.json`` (atomic write).
Run: ``python -m benchmarks.onnx_speed [--tasks 100] [--repeats 15] [--light-venv]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lwplan_ompl import backends, load_map
from lwplan_ompl.maps import list_map_files
from nets.fileio import atomic_write_text
from nets.resize import prepare_input

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "lwplan_ompl" / "data" / "maps" / "demo_rooms.png"
DEFAULT_MAPS = Path("/work/shared/data/mp_validation")
AGREE_SIZES = (64, 128, 256, 512)
LATENCY_SIZES = (64, 128, 256)
THRESHOLD = 0.1


def random_tasks(maps: Path, n: int, seed: int) -> list[tuple[np.ndarray, tuple, tuple, str]]:
    """``n`` tasks: (free map, start xy, goal xy in cells, map name), maps taken in turn."""
    files = [maps / rel for rel in list_map_files(maps)]
    if not files:
        raise SystemExit(f"onnx_speed: no map files under {maps}")
    rng = np.random.default_rng(seed)
    tasks = []
    for i in range(n):
        path = files[i % len(files)]
        free = load_map(path).free
        cells = np.argwhere(free)
        min_d = 0.25 * float(np.hypot(*free.shape))
        for _ in range(1000):
            a, b = cells[rng.choice(len(cells), 2, replace=False)]
            if np.hypot(*(a - b)) >= min_d:
                break
        s = (a[1] + 0.5, a[0] + 0.5)
        g = (b[1] + 0.5, b[0] + 0.5)
        tasks.append((free, s, g, str(path.relative_to(maps))))
    return tasks


def agreement(tasks, onx: backends.Runner, pt: backends.Runner) -> dict:
    """Max abs difference and thresholded-region agreement per network size.

    Also each backend's largest difference to the same network in float64 (PyTorch), which
    shows how much of the ONNX-PyTorch difference is float32 rounding on either side.
    """
    import torch

    from nets.checkpoint import load_generator

    ref64 = load_generator(str(pt.path), channels_last=False)[0].double()
    out = {}
    for size in AGREE_SIZES:
        worst, same, total, worst_task = 0.0, 0, 0, 1.0
        onx64, pt64 = 0.0, 0.0
        for free, s, g, _ in tasks:
            x = prepare_input(free, s, g, size).x
            a, b = onx.run(x), pt.run(x)
            with torch.inference_mode():
                r = ref64(torch.from_numpy(x).double()).numpy()
            worst = max(worst, float(np.abs(a - b).max()))
            onx64 = max(onx64, float(np.abs(a - r).max()))
            pt64 = max(pt64, float(np.abs(b - r).max()))
            eq = (a >= THRESHOLD) == (b >= THRESHOLD)
            same += int(eq.sum())
            total += eq.size
            worst_task = min(worst_task, float(eq.mean()))
        out[str(size)] = {
            "max_abs_diff": worst,
            "thresholded_identical_fraction": same / total,
            "worst_task_identical_fraction": worst_task,
            "cells": total,
            "onnx_vs_float64_max_abs_diff": onx64,
            "torch_vs_float64_max_abs_diff": pt64,
        }
        print(
            f"agreement {size}: max diff {worst:.2e}, identical {100 * same / total:.4f} %; "
            f"to float64: onnx {onx64:.2e}, torch {pt64:.2e}"
        )
    return out


def latency(task, repeats: int) -> dict:
    """Median forward-pass times (ms) per size and thread count, backends interleaved."""
    import torch

    free, s, g, _ = task
    out = {}
    for threads in (1, 2):
        torch.set_num_threads(threads)
        onx = backends.load_runner(backend="onnx", threads=threads)
        pt = backends.load_runner(backend="torch")
        times: dict[tuple[int, str], list[float]] = {}
        xs = {size: prepare_input(free, s, g, size).x for size in LATENCY_SIZES}
        for size in LATENCY_SIZES:  # warm-up at every size
            onx.run(xs[size])
            pt.run(xs[size])
        for r in range(repeats):
            for size in LATENCY_SIZES:
                order = (onx, pt) if r % 2 == 0 else (pt, onx)
                for runner in order:
                    t0 = time.perf_counter()
                    runner.run(xs[size])
                    times.setdefault((size, runner.backend), []).append(time.perf_counter() - t0)
        for size in LATENCY_SIZES:
            o = 1000 * statistics.median(times[(size, "onnx")])
            p = 1000 * statistics.median(times[(size, "torch")])
            out[f"{size}_threads{threads}"] = {
                "size": size,
                "threads": threads,
                "onnx_ms": o,
                "torch_ms": p,
                "ratio": o / p,
            }
            print(f"latency {size} x{threads}: onnx {o:.2f} ms, torch {p:.2f} ms ({o / p:.3f}x)")
    return out


#: Runs argv[2:] as its child and writes the child's wall time and peak RSS to argv[1]. The
#: measured process must be a grandchild of this (large) benchmark process: Linux counts the
#: memory of the image a process replaces at exec into its peak RSS, and a direct child
#: replaces a (v)fork of this process, which holds PyTorch.
_LAUNCHER = """
import os, sys, time
t0 = time.perf_counter()
pid = os.fork()
if pid == 0:
    os.execv(sys.argv[2], sys.argv[2:])
_, status, usage = os.wait4(pid, 0)
with open(sys.argv[1], "w") as fh:
    fh.write(f"{time.perf_counter() - t0} {usage.ru_maxrss} {os.waitstatus_to_exitcode(status)}")
"""


def _run_process(python: str, backend: str) -> dict:
    argv = [python, "-m", "lwplan_ompl.cli", "plan", str(DEMO), "--start", "10", "10"]
    argv += ["--goal", "118", "118", "--planner", "RRT", "--time", "2", "--json"]
    argv += ["--backend", backend]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    with tempfile.NamedTemporaryFile("r", suffix=".txt") as report:
        proc = subprocess.run(
            [sys.executable, "-S", "-c", _LAUNCHER, report.name, *argv],
            capture_output=True,
            text=True,
            env=env,
            cwd=tempfile.gettempdir(),
        )
        wall, rss_kb, rc = report.read().split()
    if proc.returncode != 0 or int(rc) != 0:
        raise SystemExit(f"onnx_speed: {' '.join(argv)} failed: {proc.stderr.strip()[-300:]}")
    res = json.loads(proc.stdout)
    return {
        "wall_s": float(wall),
        "peak_rss_mb": int(rss_kb) / 1024,
        "inference_s": res.get("inference_time_s"),
    }


def fresh_process(repeats: int, light_python: str | None) -> dict:
    """Median wall time and peak RSS of one guided ``lwplan plan`` per backend."""
    configs = [("onnx", sys.executable, "onnx"), ("torch", sys.executable, "torch")]
    if light_python:
        configs.append(("onnx_light_install", light_python, "onnx"))
    runs: dict[str, list[dict]] = {name: [] for name, _, _ in configs}
    for r in range(repeats):
        for name, python, backend in configs if r % 2 == 0 else configs[::-1]:
            runs[name].append(_run_process(python, backend))
    out = {}
    for name, rows in runs.items():
        out[name] = {
            key: statistics.median(row[key] for row in rows)
            for key in ("wall_s", "peak_rss_mb", "inference_s")
        }
        out[name]["runs"] = len(rows)
    for name in runs:
        out[name]["wall_ratio_to_torch"] = out[name]["wall_s"] / out["torch"]["wall_s"]
        out[name]["rss_ratio_to_torch"] = out[name]["peak_rss_mb"] / out["torch"]["peak_rss_mb"]
        print(
            f"fresh process {name}: {out[name]['wall_s']:.2f} s, "
            f"{out[name]['peak_rss_mb']:.0f} MB peak RSS"
        )
    return out


def _site_packages(python: str) -> Path:
    code = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    return Path(subprocess.check_output([python, "-c", code], text=True).strip())


def _tree_mb(path: Path) -> float:
    total = 0
    for p in path.rglob("*"):
        if p.is_file() and not p.is_symlink():
            total += p.stat().st_size
    return total / 2**20


def _largest(path: Path, n: int = 10) -> dict[str, float]:
    """The ``n`` largest entries of a site-packages folder, MB."""
    sizes = {
        p.name: _tree_mb(p) if p.is_dir() else p.stat().st_size / 2**20 for p in path.iterdir()
    }
    top = sorted(sizes.items(), key=lambda kv: -kv[1])[:n]
    return {k: round(v, 1) for k, v in top}


def make_light_venv(where: Path) -> str:
    """``python -m venv`` + ``pip install .`` (runtime dependencies only); returns its python."""
    subprocess.run([sys.executable, "-m", "venv", str(where)], check=True)
    python = str(where / "bin" / "python")
    subprocess.run([python, "-m", "pip", "install", "-q", str(ROOT)], check=True)
    return python


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write the JSON result; returns the exit code."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.onnx_speed", description=__doc__)
    p.add_argument(
        "--maps", type=Path, default=DEFAULT_MAPS, help=f"map folder (default {DEFAULT_MAPS})"
    )
    p.add_argument("--tasks", type=int, default=100, help="agreement tasks (default 100)")
    p.add_argument("--repeats", type=int, default=15, help="latency repeats (default 15)")
    p.add_argument(
        "--process-repeats", type=int, default=5, help="fresh-process repeats (default 5)"
    )
    p.add_argument("--seed", type=int, default=0, help="task seed (default 0)")
    p.add_argument(
        "--light-venv",
        action="store_true",
        help="also build a throw-away venv without PyTorch under /tmp, measure and delete it",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=ROOT / "benchmarks" / "results" / "onnx_speed.json",
        help="result file (default benchmarks/results/onnx_speed.json)",
    )
    args = p.parse_args(argv)
    t_start = time.perf_counter()
    import onnxruntime
    import torch

    tasks = random_tasks(args.maps, args.tasks, args.seed)
    torch.set_num_threads(1)
    onx = backends.load_runner(backend="onnx", threads=1)
    pt = backends.load_runner(backend="torch")
    result = {
        "command": "python -m benchmarks.onnx_speed " + " ".join(argv or sys.argv[1:]),
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "loadavg_start": os.getloadavg(),
        },
        "versions": {"onnxruntime": onnxruntime.__version__, "torch": torch.__version__},
        "tasks": {
            "source": f"MP dataset maps under {args.maps}, random free start/goal (seed "
            f"{args.seed}), >= 1/4 of the map diagonal apart",
            "count": len(tasks),
            "maps": sorted({t[3].split("/")[0] for t in tasks}),
        },
        "agreement": agreement(tasks, onx, pt),
        "latency_batch1": latency(tasks[0], args.repeats),
    }
    light_python, light_dir = None, None
    try:
        if args.light_venv:
            light_dir = Path(tempfile.mkdtemp(prefix="lwplan_light_"))
            light_python = make_light_venv(light_dir / "venv")
            probe = "import importlib.util as u; print(u.find_spec('torch') is not None)"
            has_torch = subprocess.check_output([light_python, "-c", probe], text=True).strip()
            full_sp, light_sp = _site_packages(sys.executable), _site_packages(light_python)
            result["install_size"] = {
                "light_site_packages_mb": _tree_mb(light_sp),
                "full_site_packages_mb": _tree_mb(full_sp),
                "light_has_torch": has_torch == "True",
                "light_largest_mb": _largest(light_sp),
                "light": "pip install . (runtime dependencies only)",
                "full": f"this interpreter's venv ({sys.prefix}): torch==2.13.0 CPU + "
                "pip install -e '.[all]'",
            }
            print(
                f"site-packages: light {result['install_size']['light_site_packages_mb']:.0f} "
                f"MB, full {result['install_size']['full_site_packages_mb']:.0f} MB"
            )
        result["fresh_process_plan"] = fresh_process(args.process_repeats, light_python)
    finally:
        if light_dir is not None:
            shutil.rmtree(light_dir, ignore_errors=True)
    result["machine"]["loadavg_end"] = os.getloadavg()
    result["wall_s"] = time.perf_counter() - t_start
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n", make_parents=True)
    print(f"wrote {args.out} ({result['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
