"""Signals: lwplan-bench, lwplan-datagen and lwplan-train stop on SIGTERM as on Ctrl-C (one
line, exit 130), and no worker process outlives them, not even after SIGKILL of the main
process. Each test starts a real run with worker processes, signals it once the workers are
there, and checks every process it started (found through /proc) is gone.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from nets.training.synthetic import make_synthetic_dataset

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
#: Seconds a test waits for something to happen before it fails (not a timing assertion).
PATIENCE = 60
PR_SET_CHILD_SUBREAPER = 36

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def _parents() -> dict[int, int]:
    out = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            out[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    return out


def _descendants(pid: int) -> set[int]:
    parents = _parents()
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, *argv],
        cwd=REPO,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_workers(proc: subprocess.Popen, n: int) -> set[int]:
    """The process's descendants once there are ``n`` or more (the run must still be going)."""
    deadline = time.monotonic() + PATIENCE
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        kids = _descendants(proc.pid)
        if len(kids) >= n:
            return kids
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} worker processes appeared")


def _assert_all_gone(pids: set[int]) -> None:
    deadline = time.monotonic() + PATIENCE
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    survivors = [p for p in pids if _alive(p)]
    for p in survivors:  # do not leave them running on a shared machine
        os.kill(p, signal.SIGKILL)
    assert not survivors, f"worker processes outlived the run: {survivors}"


def _sigterm(proc: subprocess.Popen, workers: set[int]) -> str:
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=PATIENCE)
    _assert_all_gone(workers | _descendants(proc.pid))
    assert proc.returncode == 130, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "interrupted" in err
    return err


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _sigkill(proc: subprocess.Popen, workers: set[int]) -> None:
    """SIGKILL the main process; each worker must then be killed by the kernel (its
    parent-death signal, SIGKILL), not linger until it notices on its own.

    This process becomes a child subreaper for the test, so the orphaned workers become its
    children and their ends can be read with ``waitpid``. Python's resource tracker is not a
    worker: it exits by itself once the last process holding its pipe is gone.
    """
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    assert libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0
    try:
        workers |= _descendants(proc.pid)
        names = {p: _cmdline(p) for p in workers}
        trackers = {p for p in workers if "resource_tracker" in names[p]}
        # a short-lived helper that had already exited (a zombie: no command line left) ends
        # with its own status; only processes still running can show the parent-death signal
        ended = {p for p in workers if not names[p]}
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=PATIENCE)
        ends = {}
        deadline = time.monotonic() + PATIENCE
        while time.monotonic() < deadline and len(ends) < len(workers):
            for pid in workers - set(ends):
                try:
                    done, status = os.waitpid(pid, os.WNOHANG)
                except ChildProcessError:  # not ours (already reaped elsewhere): gone
                    done, status = (pid, 0) if not _alive(pid) else (0, 0)
                if done:
                    ends[pid] = status
            time.sleep(0.02)
    finally:
        libc.prctl(PR_SET_CHILD_SUBREAPER, 0, 0, 0, 0)
    _assert_all_gone(workers)
    for pid, status in ends.items():
        if pid not in trackers and pid not in ended:
            assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, (
                f"worker {pid} ({names[pid]}) ended with status {status}, "
                "not by its parent-death signal"
            )


@pytest.fixture(scope="module")
def maps(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("maps")
    img = np.full((48, 48), 255, np.uint8)
    img[8:40, 24] = 0
    cv2.imwrite(str(d / "wall.png"), img)
    return d


def _bench(maps: Path, out: Path) -> list[str]:
    return [
        "-m", "benchmarks.cli", "--maps", str(maps), "--tasks", "4", "--runs", "20",
        "--time", "1", "--planners", "RRTstar", "--no-model", "--no-oracle", "--workers", "2",
        "--no-progress", "--pictures", "0", "--out", str(out),
    ]  # fmt: skip


def _datagen(out: Path) -> list[str]:
    return [
        "-m", "datagen", "--out", str(out), "--count", "40", "--size", "48", "--runs", "30",
        "--tasks-per-map", "1", "--maps-per-shard", "1", "--workers", "2", "--quiet",
    ]  # fmt: skip


def _both(argv_term: list[str], argv_kill: list[str], workers: int) -> None:
    """Two runs side by side (they start in the same seconds): SIGTERM the first, SIGKILL the
    second, once each has ``workers`` worker processes."""
    term, kill = _start(argv_term), _start(argv_kill)
    try:
        term_workers = _wait_for_workers(term, workers)
        kill_workers = _wait_for_workers(kill, workers)
        assert "resume" in _sigterm(term, term_workers)
        _sigkill(kill, kill_workers)
    finally:
        for proc in (term, kill):
            if proc.poll() is None:
                proc.kill()
                proc.communicate()


@pytest.mark.slow
def test_bench_stops_on_sigterm_and_its_workers_die_with_it(maps, tmp_path):
    # the progress manager and two task processes
    _both(_bench(maps, tmp_path / "B1"), _bench(maps, tmp_path / "B2"), 3)


def test_datagen_stops_on_sigterm_and_its_workers_die_with_it(tmp_path):
    _both(_datagen(tmp_path / "D1"), _datagen(tmp_path / "D2"), 2)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("train") / "ds"
    return make_synthetic_dataset(d, n_train=32, n_test=4, size=32, shard_size=16)


def _train(data: Path, out: Path) -> list[str]:
    return [
        "-m", "nets.training.train", "--data", str(data), "--out", str(out), "--epochs", "1000",
        "--batch-size", "4", "--threads", "1", "--device", "cpu", "--no-progress",
        "--workers", "1",
    ]  # fmt: skip


@pytest.mark.slow
def test_train_stops_on_sigterm_and_its_loader_workers_die_with_it(dataset, tmp_path):
    _both(_train(dataset, tmp_path / "R1"), _train(dataset, tmp_path / "R2"), 1)


def test_a_loader_worker_stays_quiet_when_the_main_process_drops_its_handle_pipe():
    # multiprocessing's handle-sharing thread (it hands a batch's file descriptors to the main
    # process) reports its errors through sys.excepthook; a pipe the stopping main process
    # reset is not worth a traceback there, any other error still is
    code = (
        "import sys, threading\n"
        "from nets.processes import loader_worker_init\n"
        "loader_worker_init(0)\n"
        "for exc in (ConnectionResetError(104, 'reset'), BrokenPipeError(), EOFError()):\n"
        "    sys.excepthook(type(exc), exc, None)\n"
        "sys.excepthook(ValueError, ValueError('kept'), None)\n"
        "def fail():\n"
        "    raise ConnectionResetError(104, 'reset')\n"
        "t = threading.Thread(target=fail)\n"
        "t.start()\n"
        "t.join()\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, env=ENV, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    assert "ValueError: kept" in r.stderr
    assert "Reset" not in r.stderr and "BrokenPipe" not in r.stderr and "EOFError" not in r.stderr


def test_a_stop_while_workers_start_comes_after_they_started() -> None:
    # a stop that arrived while worker processes were being started is delivered when the
    # start is over: a spawned process cut short in its start prints a traceback of its own
    from nets.processes import interrupts_held, sigterm_as_interrupt

    reached = []
    with sigterm_as_interrupt(), pytest.raises(KeyboardInterrupt), interrupts_held():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)  # the signal has come: the block goes on
        reached.append(True)
    assert reached == [True]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back
