"""Hostile and huge inputs: size limits read from headers before decoding, bounded YAML, one
line and exit 2 for a MemoryError, no repair on unguided runs, the full planner list in help.

Small files stand in for huge ones: a header that states 20,000 x 20,000 cells (the data after
it is missing, so decoding would fail or take gigabytes), or a real map under a lowered
``LWPLAN_MAX_CELLS``.
"""

from __future__ import annotations

import contextlib
import resource
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

import lwplan_ompl as L
from benchmarks import cli as bench_cli
from datagen import cli as datagen_cli
from lwplan_ompl import cli as lwplan_cli
from lwplan_ompl import limits
from lwplan_ompl.planners import PLANNERS
from tests.conftest import DEMO_MAPS


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data) & 0xFFFFFFFF
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def png_header_only(path: Path, h: int, w: int) -> Path:
    """A PNG whose header claims ``h x w`` pixels (the decompression-bomb case: a few bytes
    on disk, gigabytes decoded)."""
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IEND", b""))
    return path


def billion_laughs(path: Path, levels: int = 9) -> Path:
    """A ROS map YAML whose ``image`` expands to 9**levels strings through nested aliases."""
    lines = ["a0: &a0 [" + ", ".join(['"lol"'] * 9) + "]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    lines += [f"image: *a{levels - 1}", "resolution: 0.05"]
    path.write_text("\n".join(lines) + "\n")
    return path


def _one_line_error(capsys, code: int, *words: str) -> str:
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err
    return err


def _plan_argv(map_path: Path, *extra: str) -> list[str]:
    return ["plan", str(map_path), "--start", "1", "1", "--goal", "3", "3", "--no-guidance", *extra]


# ------------------------------------------------------------------ header size limits
def test_default_limit_lets_10k_through_and_refuses_20k_and_30k():
    assert limits.DEFAULT_MAX_CELLS >= 10_000 * 10_000
    assert limits.DEFAULT_MAX_CELLS < 20_000 * 20_000
    limits.check_map_cells(10_000, 10_000, "map")
    for side in (20_000, 30_000):
        with pytest.raises(L.LwplanError, match=rf"{side} x {side}.*LWPLAN_MAX_CELLS="):
            limits.check_map_cells(side, side, "map")


@pytest.mark.parametrize("side", [20_000, 30_000])
def test_png_bomb_refused_from_its_header(tmp_path, capsys, side):
    bomb = png_header_only(tmp_path / "bomb.png", side, side)
    code = lwplan_cli.main(_plan_argv(bomb))
    _one_line_error(capsys, code, f"{side} x {side}", f"{side * side:,} cells", "LWPLAN_MAX_CELLS")


def _pgm(path: Path, h: int, w: int, data: bool = False) -> Path:
    body = np.full((h, w), 254, np.uint8).tobytes() if data else b""
    path.write_bytes(b"P5\n# made by a test\n%d %d\n255\n" % (w, h) + body)
    return path


def test_ros_yaml_image_checked_before_decoding(tmp_path, capsys):
    _pgm(tmp_path / "big.pgm", 20_000, 20_000)
    (tmp_path / "big.yaml").write_text("image: big.pgm\nresolution: 0.05\n")
    code = lwplan_cli.main(_plan_argv(tmp_path / "big.yaml"))
    _one_line_error(capsys, code, "big.pgm", "20000 x 20000", "LWPLAN_MAX_CELLS")


def test_movingai_and_npy_headers_checked(tmp_path, capsys):
    (tmp_path / "big.map").write_text("type octile\nheight 20000\nwidth 20000\nmap\n...\n")
    code = lwplan_cli.main(_plan_argv(tmp_path / "big.map"))
    _one_line_error(capsys, code, "20000 x 20000")
    with open(tmp_path / "big.npy", "wb") as fh:  # the header of a 20,000 x 20,000 array only
        np.lib.format.write_array_header_1_0(
            fh, {"descr": "|u1", "fortran_order": False, "shape": (20_000, 20_000)}
        )
    code = lwplan_cli.main(_plan_argv(tmp_path / "big.npy"))
    _one_line_error(capsys, code, "20000 x 20000")


@pytest.mark.parametrize("suffix", [".png", ".pgm", ".bmp", ".jpg", ".tif"])
def test_header_sizes_match_the_decoder(tmp_path, suffix):
    img = np.full((37, 53), 255, np.uint8)
    path = tmp_path / f"m{suffix}"
    assert cv2.imwrite(str(path), img)
    assert limits.image_header_size(path) == (37, 53)


def test_raised_limit_lets_a_map_through_and_lowered_one_refuses_it(tmp_path, capsys, monkeypatch):
    path = _pgm(tmp_path / "m.pgm", 40, 50, data=True)
    monkeypatch.setenv("LWPLAN_MAX_CELLS", "1999")
    code = lwplan_cli.main(_plan_argv(path))
    _one_line_error(
        capsys, code, "40 x 50 = 2,000 cells", "limit of 1,999", "LWPLAN_MAX_CELLS=2000"
    )
    monkeypatch.setenv("LWPLAN_MAX_CELLS", "2000")
    assert L.load_map(path).shape == (40, 50)
    monkeypatch.setenv("LWPLAN_MAX_CELLS", "lots")
    code = lwplan_cli.main(_plan_argv(path))
    _one_line_error(capsys, code, "LWPLAN_MAX_CELLS must be a positive integer")


def test_input_size_limit(capsys, monkeypatch):
    demo = DEMO_MAPS / "demo_rooms.png"
    argv = ["plan", str(demo), "--start", "10", "10", "--goal", "30", "110"]
    code = lwplan_cli.main([*argv, "--input-size", "4096"])
    _one_line_error(capsys, code, "4096 x 4096", "LWPLAN_MAX_INPUT_CELLS=16777216")
    monkeypatch.setenv("LWPLAN_MAX_INPUT_CELLS", "1000")
    with pytest.raises(L.LwplanError, match="network input size 32"):
        L.GuidanceMap.from_model(L.load_map(demo), (10, 10), (30, 110), input_size=32)


def test_maps_folders_refuse_a_bomb(tmp_path, capsys):
    maps = tmp_path / "maps"
    maps.mkdir()
    png_header_only(maps / "bomb.png", 30_000, 30_000)
    code = bench_cli.main(["--maps", str(maps), "--no-model", "--out", str(tmp_path / "B")])
    _one_line_error(capsys, code, "30000 x 30000")
    code = datagen_cli.main(["--maps", str(maps), "--out", str(tmp_path / "D"), "--quiet"])
    _one_line_error(capsys, code, "30000 x 30000")
    assert not (tmp_path / "B").exists()


# ------------------------------------------------------------------ YAML
def test_billion_laughs_fails_fast_everywhere(tmp_path, capsys):
    maps = tmp_path / "maps"
    maps.mkdir()
    laugh = billion_laughs(maps / "laugh.yaml")
    code = lwplan_cli.main(_plan_argv(laugh))
    _one_line_error(capsys, code, "laugh.yaml", "nested aliases")
    code = bench_cli.main(["--maps", str(maps), "--no-model", "--out", str(tmp_path / "B")])
    _one_line_error(capsys, code, "laugh.yaml")
    code = datagen_cli.main(["--maps", str(maps), "--out", str(tmp_path / "D"), "--quiet"])
    _one_line_error(capsys, code, "laugh.yaml")
    assert L.maps.list_map_files(maps) == ["laugh.yaml"]


def test_yaml_bounds_and_short_messages(tmp_path):
    many = "\n".join(f"k{i}: &x{i} 1" for i in range(200))
    many += "\nimage: [" + ", ".join(f"*x{i}" for i in range(200)) + "]\nresolution: 1\n"
    with pytest.raises(L.LwplanError, match="200 aliases"):
        limits.load_yaml_bounded(many, "map file t.yaml")
    with pytest.raises(L.LwplanError, match="nested more than 64 levels"):
        limits.load_yaml_bounded("[" * 100 + "]" * 100, "map file t.yaml")
    big = tmp_path / "big.yaml"
    big.write_text("image: m.png\nresolution: 1\n" + "# pad\n" * 200_000)
    with pytest.raises(L.LwplanError, match="more than the 1,048,576"):
        L.maps.read_ros_yaml(big)
    long = tmp_path / "long.yaml"
    long.write_text("image: [" + ", ".join(str(i) for i in range(500)) + "]\nresolution: 1\n")
    with pytest.raises(L.LwplanError) as info:
        L.maps.read_ros_yaml(long)
    assert len(str(info.value)) < 200
    ok = limits.load_yaml_bounded("a: &a [1, 2]\nb: *a\n", "f")
    assert ok == {"a": [1, 2], "b": [1, 2]}


def test_python_tags_are_not_constructed():
    with pytest.raises(L.LwplanError, match="not valid YAML"):
        limits.load_yaml_bounded("!!python/object/apply:os.system ['true']", "f")


# ------------------------------------------------------------------ MemoryError
@contextlib.contextmanager
def _address_space(extra_bytes: int):
    """Cap this process's address space at what it uses now plus ``extra_bytes``: the next
    large allocation raises a real MemoryError."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    status = Path("/proc/self/status").read_text()
    vm_kb = next(int(ln.split()[1]) for ln in status.splitlines() if ln.startswith("VmSize:"))
    cap = vm_kb * 1024 + extra_bytes
    resource.setrlimit(
        resource.RLIMIT_AS, (cap if hard == resource.RLIM_INFINITY else min(cap, hard), hard)
    )
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def test_memory_error_is_one_line(tmp_path, capsys):
    """A map within the cell limit but beyond the memory left: one line, exit 2, in lwplan,
    lwplan-bench --maps and lwplan-datagen --maps (each loads the map in its main process)."""
    maps = tmp_path / "maps"
    maps.mkdir()
    # 64 M cells: each 64 MB array is above glibc's largest mmap threshold (32 MB), so it needs
    # new address space and cannot come from memory the heap already holds (a 16 MB map could).
    _pgm(maps / "wide.pgm", 8000, 8000, data=True)
    runs = [
        (lwplan_cli.main, _plan_argv(maps / "wide.pgm")),
        (bench_cli.main, ["--maps", str(maps), "--no-model", "--out", str(tmp_path / "B")]),
        (datagen_cli.main, ["--maps", str(maps), "--out", str(tmp_path / "D"), "--quiet"]),
    ]
    for main, argv in runs:
        with _address_space(24 << 20):
            code = main(argv)
        _one_line_error(capsys, code, "out of memory")


# ------------------------------------------------------------------ unguided work, help
def test_unguided_plan_runs_no_repair(monkeypatch):
    calls = []
    real = L.GuidanceMap.connected

    def counting(self, *args, **kwargs):
        calls.append(self.info.source)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(L.GuidanceMap, "connected", counting)
    grid = L.OccupancyGrid(np.ones((40, 40), bool))
    for planner in ("RRT", "RRTstar", "PRM"):
        res = L.plan(grid, (2, 2), (37, 37), planner=planner, time_limit=0.05)
        assert res.solved and not res.repaired
    assert calls == []


def test_planner_help_names_every_planner(capsys):
    with pytest.raises(SystemExit):
        lwplan_cli.main(["plan", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    start = text.index("--planner PLANNER OMPL")
    for name in PLANNERS:
        assert name in text[start : start + 300], name
