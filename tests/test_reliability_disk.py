"""A full disk while writing: one line naming the file, exit 2, nothing half-written left, and
the same command completes once there is space again.

The disk is a small tmpfs mounted for the test (needs root and ``mount``; otherwise those tests
are skipped) and, always, a file-size limit (``RLIMIT_FSIZE`` with SIGXFSZ ignored, so a write
past it fails with EFBIG as a full disk fails with ENOSPC).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from benchmarks.logdb import logs_to_db, parse_log
from datagen import cli as datagen_cli
from lwplan_ompl import cli as lwplan_cli
from nets.fileio import WriteError
from nets.training import shards
from tests.conftest import DEMO_MAPS

REPO = Path(__file__).resolve().parents[1]
GEN = ["--count", "6", "--size", "48", "--runs", "5", "--tasks-per-map", "1"]
GEN += ["--maps-per-shard", "1", "--seed", "4", "--workers", "1", "--quiet"]


class SmallDisk:
    """A tmpfs of a given size at ``path``, resizable, unmounted at the end."""

    def __init__(self, path: Path, size_kb: int) -> None:
        self.path = path
        path.mkdir()
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(path)],
            capture_output=True,
        )
        if done.returncode != 0:
            pytest.skip("cannot mount a tmpfs here (needs root)")

    def resize(self, size_kb: int) -> None:
        cmd = ["mount", "-o", f"remount,size={size_kb}k", str(self.path)]
        subprocess.run(cmd, check=True)

    def unmount(self) -> None:
        subprocess.run(["umount", str(self.path)], check=False)


@pytest.fixture
def small_disk(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    disks = []

    def make(size_kb: int) -> SmallDisk:
        disks.append(SmallDisk(tmp_path / f"disk{len(disks)}", size_kb))
        return disks[-1]

    yield make
    for disk in disks:
        disk.unmount()


def _one_line(err: str, code: int, *words: str) -> str:
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err
    return err


def _no_partial_files(folder: Path) -> None:
    leftovers = [p for p in folder.rglob(".*") if p.name.endswith(".tmp")]
    assert not leftovers, leftovers


def _dataset_bytes(directory: Path) -> dict[str, bytes]:
    files = sorted((directory / "shards").glob("*.npy")) + [directory / "manifest.json"]
    return {f.name: f.read_bytes() for f in files}


def _check_listed_shards(out: Path) -> None:
    m = shards.read_manifest(out)
    assert not m["complete"]
    for e in m["shards"]:  # whatever the manifest lists is whole
        shards.read_shard(out / e["file"], m["size"])


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ds"
    assert datagen_cli.main(["--out", str(out), *GEN]) == 0
    return out


def test_datagen_full_disk_then_resume(small_disk, reference, capsys):
    disk = small_disk(32)  # the job file, the manifest and about two shards of ~7 KB
    out = disk.path / "ds"
    code = datagen_cli.main(["--out", str(out), *GEN])
    err = _one_line(capsys.readouterr().err, code, "No space left on device", str(out))
    assert "resume" in err
    _no_partial_files(out)
    _check_listed_shards(out)
    disk.resize(4096)
    assert datagen_cli.main(["--out", str(out), *GEN]) == 0
    assert _dataset_bytes(out) == _dataset_bytes(reference)


def test_datagen_file_size_limit_then_resume(tmp_path, reference):
    """The same through a file-size limit: a shard of ~7 KB cannot be written under 4 KB."""
    out = tmp_path / "ds"
    script = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n"
        "from datagen.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-c", script, "--out", str(out), *GEN]
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    _one_line(done.stderr, done.returncode, "File too large", str(out / "shards"))
    _no_partial_files(out)
    _check_listed_shards(out)
    assert datagen_cli.main(["--out", str(out), *GEN]) == 0
    assert _dataset_bytes(out) == _dataset_bytes(reference)


def _bench_argv(maps: Path, out: Path) -> list[str]:
    argv = ["--maps", str(maps), "--tasks", "1", "--runs", "1", "--time", "0.05"]
    argv += ["--planners", "RRT", "--no-model", "--no-oracle", "--workers", "1"]
    return [*argv, "--pictures", "0", "--no-progress", "--out", str(out)]


@pytest.mark.slow
def test_bench_full_disk_then_resume(small_disk, tmp_path):
    """A task's log (written by OMPL, which does not report the error itself) does not fit;
    then, from the finished logs, a database that does not fit (SQLite's own error)."""
    maps = tmp_path / "maps"
    maps.mkdir()
    img = np.full((40, 40), 255, np.uint8)
    img[5:35, 20] = 0
    cv2.imwrite(str(maps / "wall.png"), img)
    disk = small_disk(8)
    out = disk.path / "B"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "benchmarks.cli", *_bench_argv(maps, out)]
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    _one_line(done.stderr, done.returncode, "No space left on device", str(out / "logs"))
    _no_partial_files(out)
    for log in (out / "logs").glob("*.log"):  # a log that is there is whole
        parse_log(log)
    disk.resize(16384)
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    tiny = small_disk(4)
    with pytest.raises(WriteError, match="No space left on device") as info:
        logs_to_db(sorted((out / "logs").glob("*.log")), tiny.path / "benchmark.db")
    assert info.value.filename == str(tiny.path / "benchmark.db")
    assert list(tiny.path.iterdir()) == []
    assert (out / "summary.md").is_file() and (out / "benchmark.db").is_file()


def test_plan_picture_on_a_full_disk(small_disk, capsys):
    disk = small_disk(8)
    (disk.path / "filler").write_bytes(b"\0" * 6 * 1024)  # leaves too little for the picture
    target = disk.path / "plan.png"
    argv = ["plan", str(DEMO_MAPS / "demo_rooms.png"), "--start", "10", "10", "--goal", "30"]
    argv += ["110", "--time", "0.1", "--no-guidance", "--out", str(target)]
    code = lwplan_cli.main(argv)
    _one_line(capsys.readouterr().err, code, "No space left on device", str(target))
    assert not target.exists()
    _no_partial_files(disk.path)
