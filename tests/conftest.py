from __future__ import annotations

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    # one compute thread per worker (and per process a test starts): the workers already use
    # every CPU, and threads that wait on each other's cores spin instead of computing. Set
    # before numpy, whose BLAS reads it when it loads.
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import json  # noqa: E402
import shutil  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

#: Most worker processes ``-n auto`` starts (each holds PyTorch and its own session fixtures).
MAX_WORKERS = 8


def pytest_xdist_auto_num_workers(config) -> int | None:
    """``-n auto``: the CPUs this process may run on (not the host's, as psutil counts in a
    container), at most :data:`MAX_WORKERS`; ``PYTEST_XDIST_AUTO_NUM_WORKERS`` still decides
    where it is set (None leaves it to pytest-xdist)."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n = os.cpu_count() or 1
    return max(1, min(n, MAX_WORKERS))


REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"
DEMO_MAPS = REPO / "lwplan_ompl" / "data" / "maps"


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is not present")
    return SHARED_DATA


@pytest.fixture
def wall_grid():
    """60x60 map with a vertical wall (gap at the bottom) between start (5, 30) and goal (55, 30)."""
    from lwplan_ompl import OccupancyGrid

    free = np.ones((60, 60), dtype=bool)
    free[0:50, 28:32] = False
    return OccupancyGrid(free, name="wall")


def dense_segment_hits(free: np.ndarray, p: np.ndarray, q: np.ndarray, step: float = 0.002) -> bool:
    """Independent reference: sample the segment (cell coordinates) every ``step`` cells."""
    n = max(2, int(np.ceil(np.hypot(*(q - p)) / step)) + 1)
    t = np.linspace(0.0, 1.0, n)
    pts = p[None, :] + t[:, None] * (q - p)[None, :]
    cols = np.floor(pts[:, 0]).astype(int)
    rows = np.floor(pts[:, 1]).astype(int)
    h, w = free.shape
    if (cols < 0).any() or (rows < 0).any() or (cols >= w).any() or (rows >= h).any():
        return True
    return bool((~free[rows, cols]).any())


def cell_weights(gm) -> np.ndarray:
    """A guidance map's draw weight per cell, (H, W) float64, read back from its sampling
    table (the running sum over the cells of non-zero weight)."""
    w = np.zeros(gm.grid.height * gm.grid.width)
    table = gm._table()
    if table is not None:
        cells, cum = table
        w[cells] = np.diff(cum, prepend=0.0)
    return w.reshape(gm.grid.shape)


@pytest.fixture
def one_torch_thread():
    """One torch thread for the test: far faster than two on a shared CPU (no spin-waits)."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def train_argv(data: Path, out: Path, *extra: str) -> list[str]:
    """``lwplan-train`` arguments for a tiny CPU run on ``data`` into ``out``, plus ``extra``;
    without the ONNX export at the end (``--no-onnx``: the export and its check take far
    longer than such a run; ``test_onnx_export`` checks them)."""
    base = ["--data", str(data), "--out", str(out), "--batch-size", "8", "--threads", "1"]
    return [*base, "--device", "cpu", "--no-onnx", *extra]


#: The finished run of :func:`plain_run`: ``lwplan-train`` options beyond :func:`train_argv`'s.
PLAIN_RUN_OPTIONS = ("--lambda-gan", "0", "--epochs", "2", "--seed", "0")


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    """Synthetic scenes shared by the tests that only read them: 20 training scenarios (one
    map each) and 4 test scenarios of 32x32 cells, shards of 8."""
    from nets.training.synthetic import make_synthetic_dataset

    root = tmp_path_factory.mktemp("tiny-dataset")
    return make_synthetic_dataset(root / "ds", n_train=20, n_test=4, size=32, shard_size=8)


@pytest.fixture(scope="session")
def plain_run(tiny_dataset: Path, tmp_path_factory) -> Path:
    """A finished ``lwplan-train`` run on :func:`tiny_dataset` (L1 + Dice, no discriminator,
    2 epochs: :data:`PLAIN_RUN_OPTIONS`), trained once for the tests that only read a run
    (its ``best.pt``, ``config.json``, ``log.csv``); they must not write into it."""
    import torch

    from nets.training import train

    out = tmp_path_factory.mktemp("plain-run") / "run"
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        assert train.main(train_argv(tiny_dataset, out, *PLAIN_RUN_OPTIONS)) == 0
    finally:
        torch.set_num_threads(threads)
    return out


def one_line_error(capsys) -> str:
    """The one line a CLI wrote to stderr (asserting there is exactly one, no traceback)."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def quick_suite_subset(folder: Path, names: tuple[str, ...]) -> Path:
    """A maps folder holding the quick suite's tasks ``names`` (maps, oracle masks and a
    ``tasks.json``), for ``lwplan-bench --maps folder --tasks folder/tasks.json``."""
    from benchmarks.tasks import QUICK_DIR

    folder.mkdir(parents=True)
    doc = json.loads((QUICK_DIR / "tasks.json").read_text())
    entries = [e for e in doc["tasks"] if e["name"] in names]
    for e in entries:
        shutil.copy(QUICK_DIR / e["map"], folder / e["map"])
        shutil.copy(QUICK_DIR / e["oracle"], folder / e["oracle"])
    (folder / "tasks.json").write_text(json.dumps({"tasks": entries}))
    return folder


#: ``lwplan-bench`` tests read what the runs did, not their timings: two experiments at a time
#: (the default on a 2-core machine is one, so that each guided run has a core for its maps)
BENCH_WORKERS = ("--workers", "2")


def tiny_bench_argv(maps: Path, out: Path, *extra: str) -> list[str]:
    """``lwplan-bench`` arguments for a tiny run (2 runs of 0.25 s, no network, no Route-* rows,
    pictures of the first task) of the tasks file of :func:`quick_suite_subset` into ``out``,
    plus ``extra`` (``--route`` puts the Route-* rows back)."""
    base = ["--maps", str(maps), "--tasks", str(maps / "tasks.json"), "--out", str(out)]
    return [
        *base,
        "--runs",
        "2",
        "--time",
        "0.25",
        "--no-progress",
        *BENCH_WORKERS,
        "--pictures",
        "1",
        "--no-model",
        "--no-route",
        *extra,
    ]
