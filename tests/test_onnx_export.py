"""lwplan-export-onnx and lwplan-train's best.onnx: real exports, checked in ONNX Runtime."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import lwplan_ompl as L
from nets import export
from nets.checkpoint import save_checkpoint
from nets.models import GENERATORS
from nets.training import train
from nets.training.synthetic import make_synthetic_dataset


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_export_refuses_bad_input_in_one_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint" * 10)
    cases = [
        ([str(tmp_path / "none.pt")], "file not found"),
        ([str(bad)], "corrupt"),
        ([str(bad), "--out", str(tmp_path / "no" / "m.onnx")], "does not exist"),
        ([str(bad), "--out", str(tmp_path / "m.bin")], "must end in .onnx"),
    ]
    for argv, needle in cases:
        assert export.main(argv) == 2, argv
        assert needle in _one_line(capsys), argv
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.pt"]


@pytest.mark.slow
def test_train_writes_best_onnx_that_the_runtime_prefers(tmp_path: Path, capsys) -> None:
    data = make_synthetic_dataset(tmp_path / "ds", n_train=8, n_test=2, size=32, shard_size=8)
    run = tmp_path / "run"
    argv = ["--data", str(data), "--out", str(run), "--epochs", "1", "--batch-size", "8"]
    argv += ["--model-version", "0.5"]  # the label travels into the run's own export
    assert train.main([*argv, "--threads", "1", "--device", "cpu"]) == 0
    pt, onx = run / "best.pt", run / "best.onnx"
    assert onx.is_file() and "wrote" in capsys.readouterr().out
    assert (onx.stat().st_mode & 0o044) == 0o044  # readable like the other run files
    grid = L.load_map(str(Path(L.__path__[0]) / "data" / "maps" / "demo_rooms.png"))
    task = (grid, (10.0, 10.0), (118.0, 118.0))
    auto = L.GuidanceMap.from_model(*task, checkpoint=pt)
    torch_ = L.GuidanceMap.from_model(*task, checkpoint=pt, backend="torch")
    direct = L.GuidanceMap.from_model(*task, checkpoint=onx)
    assert (auto.info.backend, torch_.info.backend, direct.info.backend) == (
        "onnx",
        "torch",
        "onnx",
    )
    assert np.array_equal(auto.prob, direct.prob)
    assert {auto.info.model_version, torch_.info.model_version, direct.info.model_version} == {
        "0.5"
    }
    # the networks agree; compared before the repair, whose threshold can turn a 1e-7
    # difference into a different route band for this barely trained model (seen on an
    # AMD EPYC: raw maps 6e-8 apart, repaired maps 0.52 apart in 30 cells)
    raw = [
        L.GuidanceMap.from_model(*task, checkpoint=pt, backend=b, repair=False).prob
        for b in ("onnx", "torch")
    ]
    assert np.abs(raw[0] - raw[1]).max() <= 5e-4  # float32 rounding (onnx_speed_model0.5)
    # export_beside leaves a matching export alone
    before = onx.stat().st_mtime_ns
    assert export.export_beside(pt) == onx and onx.stat().st_mtime_ns == before


@pytest.mark.slow
def test_an_export_that_disagrees_beyond_the_tolerance_is_refused_and_leaves_nothing(
    tmp_path: Path, capsys
) -> None:
    """The check's refusal, on a small network that exports in seconds (lwnet's export, 20-30
    s, is checked above): a faithful export differs from PyTorch only by float32 rounding,
    which no tolerance of 1e-30 admits. A Res-UNet of two levels, 4 channels wide: about half
    its output cells differ by an ulp or so (a 2-channel plain UNet can match exactly)."""
    torch.manual_seed(0)
    pt = save_checkpoint(tmp_path / "g.pt", GENERATORS["resunet"](base_channels=4, depth=2))
    out = tmp_path / "strict.onnx"
    assert export.main([str(pt), "--out", str(out), "--tolerance", "1e-30"]) == 2
    line = _one_line(capsys)
    assert "differs from PyTorch by" in line and "nothing written" in line
    # refused for the rounding only: the same export passes the default tolerance
    worst = float(line.split("differs from PyTorch by ")[1].split()[0])
    assert 0 < worst <= export.DEFAULT_TOLERANCE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.pt"]  # no temporary file left
