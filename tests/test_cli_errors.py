"""Every CLI, every option, bad values: exit 2, one line on stderr, nothing written, no traceback.

The table runs each tool's ``main(argv)`` in this process (an uncaught exception would be the
traceback a user sees, and fails the row); a few rows also run the installed console scripts.
Each row runs in a fresh folder whose contents are compared before and after.
"""

from __future__ import annotations

import contextlib
import os
import resource
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

import lwplan_ompl as L
from benchmarks import cli as bench_cli
from datagen import cli as datagen_cli
from lwplan_ompl import cli as lwplan_cli
from nets.checkpoint import save_checkpoint
from nets.training import evaluate as eval_cli
from nets.training import train as train_cli
from nets.training.factory import define_G
from nets.training.synthetic import make_synthetic_dataset
from tests.conftest import DEMO_MAPS

DEMO = DEMO_MAPS / "demo_rooms.png"
MAINS = {
    "lwplan": lwplan_cli.main,
    "lwplan-bench": bench_cli.main,
    "lwplan-datagen": datagen_cli.main,
    "lwplan-train": train_cli.main,
    "lwplan-eval-net": eval_cli.main,
}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """Files the rows refer to (outside each row's working folder)."""
    d = tmp_path_factory.mktemp("inputs")
    ds = make_synthetic_dataset(d / "ds", n_train=16, n_test=4, size=32, shard_size=8)
    maps = d / "maps"
    maps.mkdir()
    img = np.full((32, 32), 255, np.uint8)
    img[10:20, 15] = 0
    cv2.imwrite(str(maps / "tiny.png"), img)
    ckpt = save_checkpoint(d / "g.pt", define_G("lwnet"), epoch=1)
    data = torch.load(ckpt, weights_only=True)
    data["model_config"]["encoder_channels"] = [2048] * 4
    data["model_config"]["decoder_channels"] = [2048] * 4
    data["state_dict"] = {}
    torch.save(data, d / "inflated.pt")
    (d / "junk.pt").write_bytes(b"junk")
    (d / "junk.png").write_bytes(b"not an image")
    (d / "bin.yaml").write_bytes(bytes(range(256)))
    (d / "adir").mkdir()
    np.save(d / "text.npy", np.array([["a", "b"], ["c", "d"]]))
    np.save(d / "nan.npy", np.full((8, 8), np.nan))
    np.save(d / "small.npy", np.ones((5, 5), np.float32))
    np.save(d / "zero.npy", np.zeros(L.load_map(DEMO).shape, np.float32))
    return {
        "ds": ds,
        "maps": maps,
        "ckpt": ckpt,
        "inflated": d / "inflated.pt",
        "junk_pt": d / "junk.pt",
        "junk_png": d / "junk.png",
        "bin_yaml": d / "bin.yaml",
        "adir": d / "adir",
        "text_npy": d / "text.npy",
        "nan_npy": d / "nan.npy",
        "small_npy": d / "small.npy",
        "zero_npy": d / "zero.npy",
    }


def _plan(*extra: str, guided: bool = False) -> list[str]:
    base = ["plan", str(DEMO), "--start", "10", "10", "--goal", "30", "110", "--time", "0.2"]
    return base + ([] if guided else ["--no-guidance"]) + list(extra)


def _plan_map(path: str) -> list[str]:
    return ["plan", path, "--start", "1", "1", "--goal", "3", "3", "--no-guidance"]


def _bench(*extra: str) -> list[str]:
    base = ["--maps", "{maps}", "--tasks", "1", "--runs", "1", "--time", "0.05", "--no-model"]
    return base + ["--no-progress", "--out", "B", *extra]


def _datagen(*extra: str) -> list[str]:
    base = ["--out", "D", "--count", "2", "--size", "32", "--runs", "2", "--workers", "1"]
    return [*base, "--quiet", *extra]


def _train(*extra: str) -> list[str]:
    base = ["--data", "{ds}", "--out", "R", "--epochs", "1", "--batch-size", "8", "--threads", "1"]
    return [*base, "--device", "cpu", "--no-progress", *extra]


def _eval(*extra: str, ckpt: str = "{ckpt}") -> list[str]:
    base = [ckpt, "--data", "{ds}", "--repeats", "1", "--warmup", "0", "--threads", "1"]
    return [*base, "--max", "2", *extra]


# (tool, argv, a word the message must contain)
CASES = [
    # ---------------------------------------------------------------- lwplan plan
    ("lwplan", [], "required"),
    ("lwplan", ["bogus"], "invalid choice"),
    ("lwplan", _plan("--bogus"), "unrecognized arguments"),
    ("lwplan", _plan_map("missing.png"), "no such file"),
    ("lwplan", _plan_map("{adir}"), "directory"),
    ("lwplan", _plan_map("{junk_png}"), "not a readable image"),
    ("lwplan", _plan_map("{bin_yaml}"), "bin.yaml"),
    ("lwplan", _plan_map("{text_npy}"), "must hold numbers"),
    ("lwplan", _plan_map("{nan_npy}"), "NaN"),
    ("lwplan", _plan_map("map.xyz"), "no such file"),
    ("lwplan", _plan("--start", "1"), "expected 2 arguments"),
    ("lwplan", _plan("--start", "a", "b"), "not a number"),
    ("lwplan", _plan("--start", "nan", "5"), "not a finite point"),
    ("lwplan", _plan("--start", "1e9", "5"), "outside the map"),
    ("lwplan", _plan("--goal", "-5", "5"), "outside the map"),
    ("lwplan", _plan("--planner", "Foo"), "unknown planner"),
    ("lwplan", _plan("--guidance", "missing.npy", guided=True), "no such file"),
    ("lwplan", _plan("--guidance", "{adir}", guided=True), "directory"),
    ("lwplan", _plan("--guidance", "{small_npy}", guided=True), "5x5"),
    ("lwplan", _plan("--guidance", "{text_npy}", guided=True), "must hold numbers"),
    ("lwplan", _plan("--guidance", "{junk_png}", guided=True), "not a readable image"),
    ("lwplan", _plan("--guidance", "{small_npy}", "--no-guidance"), "not allowed with"),
    ("lwplan", _plan("--no-repair"), "needs guidance"),
    ("lwplan", _plan("--tta"), "--tta averages"),
    ("lwplan", _plan("--guidance", "{small_npy}", "--tta", guided=True), "uses no network"),
    ("lwplan", _plan("--guidance", "{zero_npy}", "--no-repair", guided=True), "no mass"),
    ("lwplan", _plan("--model", "missing.pt", guided=True), "no such file"),
    ("lwplan", _plan("--model", "{junk_pt}", guided=True), "junk.pt"),
    ("lwplan", _plan("--model", "{inflated}", guided=True), "parameters"),
    ("lwplan", _plan("--bias", "2"), "bias factor"),
    ("lwplan", _plan("--bias", "-0.1"), "bias factor"),
    ("lwplan", _plan("--bias", "nan"), "bias factor"),
    ("lwplan", _plan("--bias", "x"), "not a number"),
    ("lwplan", _plan("--time", "0"), "positive"),
    ("lwplan", _plan("--time", "-1"), "positive"),
    ("lwplan", _plan("--time", "inf"), "positive"),
    ("lwplan", _plan("--time", "x"), "not a number"),
    ("lwplan", _plan("--seed", "-1"), ">= 0"),
    ("lwplan", _plan("--seed", "1.5"), "not an integer"),
    ("lwplan", _plan("--space", "bogus"), "realvector"),
    ("lwplan", _plan("--range", "0"), "positive"),
    ("lwplan", _plan("--range", "x"), "not a number"),
    ("lwplan", _plan("--resolution", "0"), "positive"),
    ("lwplan", _plan("--resolution", "nan"), "positive"),
    ("lwplan", _plan("--robot-radius", "-1"), ">= 0"),
    ("lwplan", _plan("--robot-radius", "nan"), ">= 0"),
    ("lwplan", _plan("--robot-radius", "1e6"), "obstacle"),
    ("lwplan", _plan("--device", "bogus", guided=True), "unknown device"),
    ("lwplan", _plan("--device", "cuda:99", guided=True), "cuda"),
    ("lwplan", _plan("--input-size", "100", guided=True), "--input-size"),
    ("lwplan", _plan("--unknown", "maybe"), "invalid choice"),
    ("lwplan", _plan("--out", "{adir}"), "folder"),
    ("lwplan", _plan("--out", "plan.txt"), ".txt"),
    ("lwplan", _plan("--out", "/proc/x.png"), "cannot create files"),
    ("lwplan", _plan("--out", "afile.txt/x.png"), "not a folder"),
    ("lwplan", _plan("--out", "nodir/x.png"), "does not exist"),
    # ---------------------------------------------------------------- lwplan-bench
    ("lwplan-bench", ["--bogus"], "unrecognized arguments"),
    ("lwplan-bench", ["--suite", "bogus", "--out", "B"], "bogus"),
    ("lwplan-bench", ["--maps", "missing", "--out", "B"], "missing"),
    ("lwplan-bench", _bench("--tasks", "0"), "--tasks"),
    ("lwplan-bench", _bench("--planners", "Foo"), "Foo"),
    ("lwplan-bench", _bench("--runs", "0"), "--runs"),
    ("lwplan-bench", _bench("--time", "0"), "--time"),
    ("lwplan-bench", _bench("--time", "nan"), "--time"),
    ("lwplan-bench", _bench("--seed", "-1"), "--seed"),
    ("lwplan-bench", _bench("--bias", "2"), "bias"),
    ("lwplan-bench", _bench("--model", "missing.pt"), "not allowed with"),
    ("lwplan-bench", _bench("--inference-threads", "0"), "--inference-threads"),
    ("lwplan-bench", _bench("--workers", "0"), "--workers"),
    ("lwplan-bench", _bench("--scheduler", "bogus"), "Dask scheduler bogus"),
    ("lwplan-bench", _bench("--pictures", "-1"), "--pictures"),
    ("lwplan-bench", _bench("--range", "0"), "--range"),
    ("lwplan-bench", _bench("--tolerance", "0.5"), "--tolerance"),
    ("lwplan-bench", [*_bench()[:-2], "--out", "afile.txt/B"], "not a folder"),
    ("lwplan-bench", [*_bench()[:-2], "--out", "/proc/B"], "cannot create files"),
    ("lwplan-bench", [*_bench()[:-2], "--out", "afile.txt"], "not a folder"),
    # ---------------------------------------------------------------- lwplan-datagen
    ("lwplan-datagen", ["--out", "D", "--count", "1", "--bogus"], "unrecognized arguments"),
    ("lwplan-datagen", _datagen("--count", "0"), "--count"),
    ("lwplan-datagen", _datagen("--count", "x"), "--count"),
    ("lwplan-datagen", _datagen("--size", "100000"), "--size"),
    ("lwplan-datagen", _datagen("--size", "100000x64"), "--size"),
    ("lwplan-datagen", _datagen("--size", "0"), "--size"),
    ("lwplan-datagen", _datagen("--size", "abc"), "--size"),
    ("lwplan-datagen", _datagen("--families", "bogus"), "bogus"),
    ("lwplan-datagen", ["--out", "D", "--maps", "missing"], "missing"),
    ("lwplan-datagen", _datagen("--runs", "0"), "--runs"),
    ("lwplan-datagen", _datagen("--runs", "256"), "--runs"),
    ("lwplan-datagen", _datagen("--workers", "0"), "--workers"),
    ("lwplan-datagen", _datagen("--seed", "-1"), "--seed"),
    ("lwplan-datagen", _datagen("--tasks-per-map", "0"), "--tasks-per-map"),
    ("lwplan-datagen", _datagen("--maps-per-shard", "0"), "--maps-per-shard"),
    ("lwplan-datagen", _datagen("--test-fraction", "1.5"), "--test-fraction"),
    ("lwplan-datagen", _datagen("--split", "bogus"), "invalid choice"),
    ("lwplan-datagen", _datagen("--thickness", "-1"), "--thickness"),
    ("lwplan-datagen", _datagen("--min-distance", "-1"), "--min-distance"),
    ("lwplan-datagen", _datagen("--range", "0"), "--range"),
    ("lwplan-datagen", _datagen("--max-iterations", "0"), "--max-iterations"),
    ("lwplan-datagen", _datagen("--min-success", "2"), "--min-success"),
    ("lwplan-datagen", [*_datagen()[2:], "--out", "afile.txt/D"], "afile.txt"),
    ("lwplan-datagen", [*_datagen()[2:], "--out", "/proc/D"], "/proc"),
    # ---------------------------------------------------------------- lwplan-train
    ("lwplan-train", ["--data", "D", "--out", "R", "--bogus"], "unrecognized arguments"),
    ("lwplan-train", ["--data", "missing", "--out", "R"], "missing"),
    ("lwplan-train", _train("--model", "bogus"), "bogus"),
    ("lwplan-train", _train("--epochs", "0"), "--epochs"),
    ("lwplan-train", _train("--unet-width", "8"), "--unet-width"),
    ("lwplan-train", _train("--model", "unet", "--unet-width", "0"), "--unet-width"),
    ("lwplan-train", _train("--batch-size", "0"), "--batch-size"),
    ("lwplan-train", _train("--lr-g", "0"), "--lr-g"),
    ("lwplan-train", _train("--lr-g", "nan"), "--lr-g"),
    ("lwplan-train", _train("--lr-d", "-1"), "--lr-d"),
    ("lwplan-train", _train("--beta1", "2"), "--beta1"),
    ("lwplan-train", _train("--lambda-gan", "-1"), "--lambda-gan"),
    ("lwplan-train", _train("--lambda-l1", "nan"), "--lambda-l1"),
    ("lwplan-train", _train("--lambda-dice", "-1"), "--lambda-dice"),
    ("lwplan-train", _train("--device", "bogus"), "invalid choice"),
    pytest.param(
        "lwplan-train",
        _train("--seed", "-1"),
        "--seed",
    ),
    ("lwplan-train", _train("--max-train", "0"), "--max-train"),
    ("lwplan-train", _train("--max-val", "-1"), "--max-val"),
    ("lwplan-train", _train("--max-test", "-1"), "--max-val"),  # the old name of --max-val
    ("lwplan-train", _train("--workers", "-1"), "--workers"),
    ("lwplan-train", _train("--threads", "-1"), "--threads"),
    pytest.param(
        "lwplan-train",
        [*_train()[:2], *_train()[4:], "--out", "afile.txt/R"],
        "afile.txt",
    ),
    pytest.param(
        "lwplan-train",
        [*_train()[:2], *_train()[4:], "--out", "/proc/R"],
        "/proc",
    ),
    # ---------------------------------------------------------------- lwplan-eval-net
    ("lwplan-eval-net", ["--bogus"], "unrecognized arguments"),
    ("lwplan-eval-net", _eval(ckpt="missing.pt"), "not found"),
    ("lwplan-eval-net", _eval(ckpt="{junk_pt}"), "junk.pt"),
    ("lwplan-eval-net", _eval(ckpt="{inflated}"), "parameters"),
    ("lwplan-eval-net", ["{ckpt}", "--data", "missing"], "missing"),
    ("lwplan-eval-net", _eval("--split", "bogus"), "invalid choice"),
    ("lwplan-eval-net", _eval("--split", "val", "--val-fraction", "0"), "--val-fraction"),
    ("lwplan-eval-net", _eval("--input-size", "100"), "--input-size"),
    ("lwplan-eval-net", _eval("--input-size", "100000"), "LWPLAN_MAX_INPUT_CELLS"),
    ("lwplan-eval-net", _eval("--max", "0"), "--max"),
    ("lwplan-eval-net", _eval("--batch-size", "0"), "--batch-size"),
    ("lwplan-eval-net", _eval("--repeats", "0"), "--repeats"),
    ("lwplan-eval-net", _eval("--warmup", "-1"), "--warmup"),
    ("lwplan-eval-net", _eval("--threads", "0"), "--threads"),
    ("lwplan-eval-net", _eval("--baseline", "missing.pt"), "missing.pt"),
]


def _ids(case) -> str:
    values = case.values if hasattr(case, "values") else case
    tool, argv, _ = values
    return f"{tool} ... {' '.join(Path(a).name if '/' in a else a for a in argv[-3:])}"


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")
    }


@contextlib.contextmanager
def _memory_cap(extra_bytes: int = 3 << 30):
    """Limit this process's address space to what it has plus ``extra_bytes`` while a row runs,
    so a row that failed to refuse a huge size raises MemoryError instead of exhausting the
    shared machine."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    status = Path("/proc/self/status").read_text()
    vm_kb = next(int(ln.split()[1]) for ln in status.splitlines() if ln.startswith("VmSize:"))
    cap = vm_kb * 1024 + extra_bytes
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _fill(argv: list[str], inputs: dict[str, Path]) -> list[str]:
    return [a.format(**{k: str(v) for k, v in inputs.items()}) for a in argv]


@pytest.mark.parametrize("tool, argv, needle", CASES, ids=[_ids(c) for c in CASES])
def test_bad_value_exits_2_with_one_line(tool, argv, needle, inputs, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile.txt").write_text("x")
    before = _snapshot(tmp_path)
    try:
        with _memory_cap():
            rc = MAINS[tool](_fill(argv, inputs))
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (rc, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert needle in lines[0], lines[0]
    assert _snapshot(tmp_path) == before, "files were written"


@pytest.mark.parametrize(
    "argv",
    [
        ["lwplan", *_plan("--seed", "-1")],
        ["lwplan", *_plan("--out", "plan.txt")],
        ["lwplan", *_plan("--device", "cuda", guided=True)],
        ["lwplan-bench", "--out", "afile.txt/B"],
    ],
    ids=lambda a: " ".join(a[:1] + a[-2:]),
)
def test_console_scripts_print_one_line(argv, tmp_path):
    """The installed entry points, as a user runs them."""
    (tmp_path / "afile.txt").write_text("x")
    exe = Path(sys.executable).parent / argv[0]
    proc = subprocess.run(
        [str(exe), *argv[1:]],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "CUDA_VISIBLE_DEVICES": ""},
    )
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt"]


def test_cuda_device_on_a_machine_without_one_is_one_line(tmp_path, monkeypatch, capsys):
    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA GPU")
    monkeypatch.chdir(tmp_path)
    assert lwplan_cli.main(_plan("--device", "cuda", guided=True)) == 2
    line = capsys.readouterr().err.strip()
    assert "cuda" in line and "\n" not in line


# ------------------------------------------------------------------------ the library API
def test_api_bad_inputs_raise_lwplan_error(tmp_path):
    grid = L.OccupancyGrid(np.ones((20, 30), bool))
    with pytest.raises(L.LwplanError, match=r"start must be a pair of numbers"):
        L.plan(grid, (1.0,), (10, 10))
    with pytest.raises(L.LwplanError, match=r"seed must be an integer >= 0, got -1"):
        L.plan(grid, (1, 1), (10, 10), seed=-1)
    with pytest.raises(L.LwplanError, match=r"unknown state space"):
        L.plan(grid, (1, 1), (10, 10), space="bogus")
    with pytest.raises(L.LwplanError, match=r"map origin must be finite"):
        L.OccupancyGrid(np.ones((5, 5), bool), origin=(float("nan"), 0.0))
    with pytest.raises(L.LwplanError, match=r"map origin must be two numbers"):
        L.OccupancyGrid(np.ones((5, 5), bool), origin=(1.0,))
    with pytest.raises(L.LwplanError, match=r"map resolution"):
        L.OccupancyGrid(np.ones((5, 5), bool), resolution="abc")
    with pytest.raises(L.LwplanError, match=r"start \(500, 3\) is outside the map"):
        L.GuidanceMap.from_model(grid, (500.0, 3.0), (10.0, 10.0))
    np.save(tmp_path / "text.npy", np.array([["1", "0"], ["0", "1"]]))
    with pytest.raises(L.LwplanError, match=r"must hold numbers.*text"):
        L.load_map(tmp_path / "text.npy")
    np.save(tmp_path / "nan.npy", np.full((6, 6), np.nan))
    with pytest.raises(L.LwplanError, match=r"36 NaN cells"):
        L.load_map(tmp_path / "nan.npy")


def test_guidance_shape_messages_state_the_real_shapes(tmp_path):
    grid = L.OccupancyGrid(np.ones((201, 201), bool))
    with pytest.raises(L.LwplanError, match=r"shape 201x201x3 .* map's 201x201 cells"):
        L.GuidanceMap(np.ones((201, 201, 3), np.float32), grid)
    with pytest.raises(L.LwplanError, match=r"shape 200x201 .* map's 201x201 cells"):
        L.GuidanceMap(np.ones((200, 201), np.float32), grid)
