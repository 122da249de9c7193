"""``python -m benchmarks.table_one``: the comparison table from real (tiny) checkpoints, and its
one-line refusals of bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from benchmarks import table_one
from nets.checkpoint import save_checkpoint
from nets.models import GENERATORS
from nets.training.synthetic import make_synthetic_dataset

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = {"lwnet": {"head_channels": 8}, "unet": {"base_channels": 2},
        "resunet": {"base_channels": 2}, "nestunet": {"base_channels": 2},
        "fastfcn": {"base_channels": 2}}  # fmt: skip


@pytest.fixture(scope="module")
def setup(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("table")
    data = make_synthetic_dataset(root / "ds", n_train=8, n_test=4, size=32, shard_size=4)
    runs = root / "runs"
    for name in table_one.ORDER:
        torch.manual_seed(1)
        save_checkpoint(runs / name / "best.pt", GENERATORS[name](**TINY[name]), epoch=1)
    return data, runs


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.slow
def test_table_from_checkpoints(setup, tmp_path: Path, capsys) -> None:
    data, runs = setup
    out = tmp_path / "t1"
    argv = ["--data", str(data), "--runs", str(runs), "--shipped", str(runs / "lwnet/best.pt"),
            "--sizes", "16,32", "--repeats", "1", "--warmup", "0", "--device", "cpu",
            "--out", str(out)]  # fmt: skip
    assert table_one.main(argv) == 0
    res = json.loads(out.with_suffix(".json").read_text())
    md = out.with_suffix(".md").read_text()
    assert [r["model"] for r in res["rows"]] == list(table_one.ORDER)
    for r in res["rows"]:
        fw, tr = r["full_width"], r["trained"]
        assert fw["params"] > tr["params"] > 0 or r["model"] == "lwnet"
        assert fw["cpu_ms_16"] > 0 and fw["cpu_ms_32"] > 0 and tr["cpu_ms_32"] > 0
        assert 0 <= tr["miou"] <= 1 and tr["n"] == 4 and r["label"] in md
    full = {r["model"]: r["full_width"] for r in res["rows"]}
    assert full["nestunet"]["gflops_128"] > full["unet"]["gflops_128"]
    assert full["lwnet"]["params"] < 0.1 * full["unet"]["params"]
    assert res["shipped"]["n"] == 4 and res["targets"]["best_baseline"] in table_one.BASELINES
    assert "Orig-UNet" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--models", "unet,segnet"], "registered: lwnet"),
        (["--sizes", "100"], "multiples of 16"),
        (["--sizes", "a"], "integers"),
        (["--repeats", "0"], "--repeats"),
        (["--checkpoint", "unet"], "NAME=CKPT"),
        (["--checkpoint", "unet=/nonexistent/best.pt"], "does not exist"),
        (["--shipped", "/nonexistent.pt"], "does not exist"),
    ],
)
def test_bad_input_one_line(setup, extra: list[str], needle: str, capsys) -> None:
    data, runs = setup
    assert table_one.main(["--data", str(data), "--runs", str(runs), *extra]) == 2
    assert needle in _one_line(capsys)


def test_missing_data_and_runs(setup, tmp_path: Path, capsys) -> None:
    data, runs = setup
    assert table_one.main(["--data", str(tmp_path / "none"), "--runs", str(runs)]) == 2
    assert "manifest.json missing" in _one_line(capsys)
    assert table_one.main(["--data", str(data), "--runs", str(tmp_path)]) == 2
    assert "does not exist" in _one_line(capsys)
    assert table_one.main(["train", "--data", str(data), "--models", "x"]) == 2
    assert "registered" in _one_line(capsys)


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_cuda_without_cuda(setup, capsys) -> None:
    data, runs = setup
    assert table_one.main(["--data", str(data), "--runs", str(runs), "--device", "cuda"]) == 2
    assert "no CUDA" in _one_line(capsys)


@pytest.mark.slow
def test_train_equal_budget_then_resume(setup, tmp_path: Path, capsys) -> None:
    data, _ = setup
    runs = tmp_path / "runs"
    argv = ["train", "--data", str(data), "--runs", str(runs), "--models", "unet,lwnet",
            "--width", "2", "--budget", "0.5"]  # fmt: skip
    assert table_one.main(argv) == 0
    for name in ("unet", "lwnet"):
        rec = table_one.training_record(runs / name)
        assert rec["train_seconds"] >= 0.5 and rec["steps"] >= 1
        assert len(json.loads((runs / name / "log.json").read_text())["history"]) == 4
        assert (runs / name / "best.pt").is_file()
    before = (runs / "unet" / "log.json").read_text()
    assert table_one.main(argv) == 0  # finished runs are not trained again
    assert (runs / "unet" / "log.json").read_text() == before
    capsys.readouterr()
