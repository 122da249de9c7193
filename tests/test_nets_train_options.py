"""lwplan-train: validation split by map, bf16 precision, device and output-path checks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from nets.training import step, train
from nets.training.shards import (
    ScenarioDataset,
    ScenarioUnion,
    ShardError,
    map_ids,
    read_manifest,
    split_by_map,
    write_manifest,
)
from nets.training.synthetic import make_synthetic_dataset
from tests.conftest import one_line_error, train_argv

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def dataset(tiny_dataset: Path) -> Path:
    """20 training scenarios, one map each (read only)."""
    return tiny_dataset


def _args(data: Path, out: Path, *extra: str) -> list[str]:
    return train_argv(data, out, "--lambda-gan", "0", "--epochs", "1", *extra)


# ----------------------------------------------------------------------------- split by map
def test_split_by_map_keeps_maps_apart() -> None:
    ids = np.repeat(np.arange(30), 4)[np.random.default_rng(0).permutation(120)]
    keep, held = split_by_map(ids, 0.1)
    assert len(keep) + len(held) == 120
    assert not set(ids[keep]) & set(ids[held])
    assert len(np.unique(ids[held])) == 3  # 10 % of 30 maps
    again = split_by_map(ids, 0.1)
    assert np.array_equal(again[1], held)  # a property of the data, not of a seed
    assert len(split_by_map(np.array([7, 7, 7]), 0.5)[1]) == 0  # one map: nothing to hold out
    two = split_by_map(np.array([1, 2, 2]), 0.05)
    assert len(two[1]) >= 1 and len(two[0]) >= 1  # at least one map each side


def test_dataset_indices_select_scenarios(dataset: Path) -> None:
    full = ScenarioDataset(dataset, "train")
    sub = ScenarioDataset(dataset, "train", indices=[3, 0, 11])
    assert len(sub) == 3
    for i, j in enumerate([3, 0, 11]):
        assert sub.record(i)["task_id"] == full.record(j)["task_id"]
    assert len(map_ids(full)) == len(full)


def test_training_validates_on_held_out_training_maps(plain_run: Path) -> None:
    # a run on the 20 maps of ``dataset``
    cfg = json.loads((plain_run / "config.json").read_text())
    assert cfg["validation"]["split"] == "train maps held out"
    assert cfg["validation"]["maps_held_out"] == 2  # 10 % of 20 maps
    assert cfg["dataset"]["n_train"] + cfg["dataset"]["n_val"] == 20
    assert "n_test" not in cfg["dataset"]  # the test split is not touched


def test_training_uses_a_val_split_when_there_is_one(tmp_path: Path) -> None:
    data = make_synthetic_dataset(tmp_path / "ds", n_train=16, n_test=8, size=32, shard_size=8)
    m = read_manifest(data)
    for e in m["shards"]:
        if e["split"] == "test":
            e["split"] = "val"
    write_manifest(data, m)
    out = tmp_path / "run"
    assert train.main(_args(data, out)) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["validation"]["split"] == "val"
    assert cfg["dataset"]["n_train"] == 16 and cfg["dataset"]["n_val"] == 8


def test_val_data_validates_on_another_dataset(dataset: Path, tmp_path: Path, capsys) -> None:
    other = make_synthetic_dataset(tmp_path / "other", n_train=8, n_test=4, size=32, seed=7)
    out = tmp_path / "run"
    assert train.main(_args(dataset, out, "--val-data", str(other))) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["validation"]["split"] == "--val-data train"
    assert cfg["val_data"] == str(other.resolve())
    # all of --data's training maps train; the other dataset's 8 training scenarios validate
    assert cfg["dataset"]["n_train"] == 20 and cfg["dataset"]["n_val"] == 8
    # the one-line refusals, before anything is written
    small = make_synthetic_dataset(tmp_path / "small", n_train=4, n_test=2, size=16)
    for val, needle in ((tmp_path / "none", "does not exist"), (small, "16x16 cells")):
        bad = tmp_path / "bad"
        assert train.main(_args(dataset, bad, "--val-data", str(val))) == 2
        assert needle in one_line_error(capsys)
        assert not bad.exists()


@pytest.mark.slow
def test_several_datasets_train_together(dataset: Path, tmp_path: Path, capsys) -> None:
    other = make_synthetic_dataset(tmp_path / "other", n_train=12, n_test=4, size=32, seed=5)
    out = tmp_path / "run"
    assert train.main(_args(dataset, out, "--data", str(dataset), str(other))) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["data"] == [str(dataset.resolve()), str(other.resolve())]
    # each dataset holds out its own maps: 2 of the first's 20, 1 of the other's 12
    assert cfg["validation"]["split"] == "each --data dataset's own"
    assert [p["maps_held_out"] for p in cfg["validation"]["parts"]] == [2, 1]
    assert [p["n_train"] for p in cfg["dataset"]["parts"]] == [18, 11]
    assert [p["seed"] for p in cfg["dataset"]["parts"]] == [0, 5]
    assert cfg["dataset"]["n_train"] == 29 and cfg["dataset"]["n_val"] == 3
    # with --val-data every training scenario of both trains; --max-train counts over both
    run2 = tmp_path / "run2"
    both = ("--data", str(dataset), str(other), "--val-data", str(other), "--max-train", "25")
    assert train.main(_args(dataset, run2, *both)) == 0
    cfg = json.loads((run2 / "config.json").read_text())
    assert cfg["dataset"]["n_train"] == 25 and cfg["dataset"]["n_val"] == 12
    # refusals: one line, exit 2, nothing written
    small = make_synthetic_dataset(tmp_path / "small", n_train=4, n_test=2, size=16)
    refusals = (
        ((str(dataset), str(small)), "16x16 cells"),
        ((str(dataset), str(dataset)), "twice"),
        ((str(dataset), str(tmp_path / "none")), "does not exist"),
    )
    for dirs, needle in refusals:
        bad = tmp_path / "bad"
        assert train.main(_args(dataset, bad, "--data", *dirs)) == 2
        assert needle in one_line_error(capsys)
        assert not bad.exists()


def test_scenario_union_reads_its_parts_in_order(dataset: Path, tmp_path: Path) -> None:
    other = make_synthetic_dataset(tmp_path / "other", n_train=12, n_test=4, size=32, seed=5)
    a, b = ScenarioDataset(dataset, "train"), ScenarioDataset(other, "train")
    union = ScenarioUnion([a, b], limit=25)
    assert len(union) == 25 and union.size == (32, 32)
    for i, (part, j) in {0: (a, 0), 19: (a, 19), 20: (b, 0), 24: (b, 4), -1: (b, 4)}.items():
        assert all(np.array_equal(u, p) for u, p in zip(union[i], part[j], strict=True))
    with pytest.raises(IndexError):
        union[25]
    with pytest.raises(ShardError, match="16x16"):
        small = make_synthetic_dataset(tmp_path / "small", n_train=4, n_test=2, size=16)
        ScenarioUnion([a, ScenarioDataset(small, "train")])


def test_no_validation_split_and_fraction_zero_is_refused(
    dataset: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "run"
    assert train.main(_args(dataset, out, "--val-fraction", "0")) == 2
    assert "no 'val' split" in one_line_error(capsys)
    assert not out.exists()
    assert train.main(_args(dataset, out, "--val-fraction", "1.5")) == 2
    assert "--val-fraction" in one_line_error(capsys)


# ----------------------------------------------------------------------------- output paths
def test_out_below_a_file_is_refused_before_work(dataset: Path, tmp_path: Path, capsys) -> None:
    afile = tmp_path / "afile.txt"
    afile.write_text("x")
    missing_data = tmp_path / "no-such-data"
    # the output check comes first: even with missing data, the --out problem is named
    assert train.main(_args(missing_data, afile / "R")) == 2
    line = one_line_error(capsys)
    assert "afile.txt" in line and "not a directory" in line
    assert afile.read_text() == "x" and sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt"]


def test_out_in_proc_is_refused(dataset: Path, capsys) -> None:
    if not Path("/proc").is_dir():
        pytest.skip("no /proc")
    assert train.main(_args(dataset, Path("/proc/R"))) == 2
    assert "/proc" in one_line_error(capsys)
    assert not Path("/proc/R").exists()


def test_out_is_a_file(dataset: Path, tmp_path: Path, capsys) -> None:
    f = tmp_path / "f"
    f.write_text("x")
    assert train.main(_args(dataset, f)) == 2
    assert "not a directory" in one_line_error(capsys)


# ----------------------------------------------------------------------------- device
@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_is_one_line(dataset: Path, tmp_path: Path, capsys) -> None:
    argv = _args(dataset, tmp_path / "run")
    argv[argv.index("cpu")] = "cuda"
    assert train.main(argv) == 2
    assert "CUDA" in one_line_error(capsys)
    assert not (tmp_path / "run").exists()


# ----------------------------------------------------------------------------- precision
def test_bf16_request_without_hardware_falls_back_with_one_warning(monkeypatch, capsys) -> None:
    monkeypatch.setattr(step, "cpu_has_bf16", lambda: False)
    cpu = torch.device("cpu")
    assert step.resolve_precision("bf16", cpu) == "fp32"
    line = one_line_error(capsys)
    assert "warning" in line and "bf16" in line
    assert step.resolve_precision("auto", cpu) == "fp32"
    assert capsys.readouterr().err == ""  # auto falls back silently
    assert step.resolve_precision("fp32", cpu) == "fp32"
    monkeypatch.setattr(step, "cpu_has_bf16", lambda: True)
    assert step.resolve_precision("auto", cpu) == step.AUTO_PRECISION["cpu"] == "bf16"
    assert capsys.readouterr().err == ""


@pytest.mark.skipif(not train.cpu_has_bf16(), reason="this CPU has no bf16")
def test_bf16_training_runs_and_is_recorded(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert train.main(_args(dataset, out, "--precision", "bf16", "--lambda-gan", "1")) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["precision"] == "bf16"
    rows = (out / "log.csv").read_text().splitlines()
    assert len(rows) == 2
    state = torch.load(out / "best.pt", weights_only=True)
    weights = state["state_dict"]
    assert all(v.dtype in (torch.float32, torch.int64) for v in weights.values())


def test_autocast_context_runs_convolutions_in_bf16() -> None:
    conv = torch.nn.Conv2d(2, 4, 3)
    x = torch.randn(1, 2, 8, 8)
    with step.Amp(torch.device("cpu"), "bf16")():
        assert conv(x).dtype == torch.bfloat16
    with step.Amp(torch.device("cpu"), "fp32")():
        assert conv(x).dtype == torch.float32


# ----------------------------------------------------------------------------- lr schedule
def test_cosine_lr_decays_to_zero_and_depends_on_the_step_only() -> None:
    opt = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    assert train.set_cosine_lr(opt, 0.004, 0, 100) == pytest.approx(0.004)
    assert train.set_cosine_lr(opt, 0.004, 50, 100) == pytest.approx(0.002)
    assert train.set_cosine_lr(opt, 0.004, 100, 100) == pytest.approx(0.0, abs=1e-12)
    assert opt.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)
    lrs = [train.set_cosine_lr(opt, 1.0, k, 10) for k in range(11)]
    assert all(a > b for a, b in zip(lrs, lrs[1:], strict=False))


def test_cosine_schedule_run_ends_near_zero(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "cos"
    argv = _args(dataset, out, "--lr-schedule", "cosine", "--lr-g", "0.002")
    assert train.main(argv) == 0
    last = torch.load(out / "last.pt", weights_only=True)
    lr = last["extra"]["opt_g"]["param_groups"][0]["lr"]
    assert 0 < lr < 0.002 / 2  # the last step of the only epoch: well down the curve
    assert json.loads((out / "config.json").read_text())["lr_schedule"] == "cosine"


def test_width_reduced_unet_trains_and_reloads(dataset: Path, tmp_path: Path) -> None:
    from nets.checkpoint import load_generator

    out = tmp_path / "unet8"
    assert train.main(_args(dataset, out, "--model", "unet", "--unet-width", "8")) == 0
    model, info = load_generator(out / "last.pt")
    assert info["model_name"] == "unet" and model.config.base_channels == 8
    assert sum(p.numel() for p in model.parameters()) < 1_000_000
