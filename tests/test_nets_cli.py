"""End-to-end CLIs: lwplan-train (tiny synthetic data) and lwplan-eval-net."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import torch

import nets.training.evaluate as evaluate
from lwplan_ompl.backends import DEFAULT_MODEL
from nets.checkpoint import load_checkpoint, load_generator, save_checkpoint
from nets.training import train
from nets.training.config import defaults
from nets.training.factory import define_G
from nets.training.shards import ScenarioDataset, read_manifest, write_manifest
from nets.training.synthetic import make_synthetic_dataset
from tests.conftest import one_line_error, train_argv

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_synthetic_dataset(
        tmp_path_factory.mktemp("data") / "ds", n_train=16, n_test=4, size=32, shard_size=8
    )


#: the paper's recipe (adversarial term, constant learning rates): the resume check below
#: covers the discriminator's state too; the defaults are the shipped model's (next test)
PAPER = ("--lambda-gan", "1", "--lr-g", "0.005", "--lr-schedule", "constant")


def test_train_defaults_are_the_shipped_models_recipe() -> None:
    """``lwplan-train`` with no recipe options trains the way the shipped model was trained."""
    shipped = load_checkpoint(DEFAULT_MODEL)["train_config"]
    ours = defaults()
    for key in ("lambda_gan", "lr_g", "lr_schedule", "lambda_l1", "lambda_dice", "batch_size"):
        assert ours[key] == shipped[key], key


@pytest.mark.slow
def test_train_end_to_end_and_resume(dataset: Path, tmp_path: Path, capsys) -> None:
    full = tmp_path / "full"
    assert train.main(train_argv(dataset, full, "--epochs", "2", *PAPER)) == 0
    for name in ("log.csv", "curves.png", "best.pt", "last.pt", "config.json"):
        assert (full / name).is_file(), name
    assert not (full / "best.onnx").exists()  # --no-onnx (test_onnx_export: the export)
    assert not list(full.glob("*.tmp")) and not list(full.glob(".*"))
    rows = list(csv.DictReader((full / "log.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    assert set(train.LOG_COLUMNS) == set(rows[0])
    config = json.loads((full / "config.json").read_text())
    assert config["model"] == "lwnet" and config["lr_g"] == 0.005 and config["epochs"] == 2
    assert config["result"]["completed_epochs"] == 2
    model, info = load_generator(full / "best.pt")
    assert info["model_name"] == "lwnet" and info["train_config"]["batch_size"] == 8
    assert 0.0 <= info["metrics"]["miou"] <= 1.0

    # Interrupted after epoch 1 (simulated by --epochs 1), then resumed to 2 epochs.
    part = tmp_path / "part"
    assert train.main(train_argv(dataset, part, "--epochs", "1", *PAPER)) == 0
    assert load_checkpoint(part / "last.pt")["epoch"] == 1
    assert train.main(train_argv(dataset, part, "--epochs", "2", *PAPER)) == 0
    a = load_checkpoint(full / "last.pt")
    b = load_checkpoint(part / "last.pt")
    assert b["epoch"] == 2
    for key, value in a["state_dict"].items():
        assert torch.allclose(value.float(), b["state_dict"][key].float(), atol=1e-6), key
    rows_b = list(csv.DictReader((part / "log.csv").open()))
    assert [r["loss_g"] for r in rows_b] == [r["loss_g"] for r in rows]

    # A finished run is left alone; a different configuration is refused...
    capsys.readouterr()
    assert train.main(train_argv(dataset, full, "--epochs", "2", *PAPER)) == 0
    assert train.main(train_argv(dataset, full, "--epochs", "2", *PAPER, "--lr-g", "0.002")) == 2
    assert "lr_g" in one_line_error(capsys)
    assert train.main(train_argv(dataset, full, "--epochs", "2", *PAPER, "--no-resume")) == 2
    assert "--force" in one_line_error(capsys)
    # ...unless forced, which starts over (here with the default recipe).
    assert train.main(train_argv(dataset, full, "--epochs", "1", "--force")) == 0
    assert len(list(csv.DictReader((full / "log.csv").open()))) == 1


def test_train_without_discriminator_and_unet(
    dataset: Path, tmp_path: Path, plain_run: Path
) -> None:
    # --lambda-gan 0 (the shared run): no discriminator loss, no adversarial term, any epoch
    rows = list(csv.DictReader((plain_run / "log.csv").open()))
    assert rows and all(float(r["loss_d"]) == 0.0 == float(r["loss_gan"]) for r in rows)
    assert float(rows[0]["loss_l1"]) > 0 and float(rows[0]["loss_dice"]) > 0
    # UNet baseline (single input) through the same loop, at a tiny width
    out2 = tmp_path / "unet"
    argv = ["--epochs", "1", "--model", "unet", "--width", "8", "--max-train", "8"]
    assert train.main(train_argv(dataset, out2, *argv, "--max-test", "2")) == 0
    assert load_generator(out2 / "best.pt")[1]["input_kind"] == "single"


def _bad_train_cases(dataset: Path, tmp_path: Path) -> dict[str, list[str]]:
    empty = tmp_path / "empty"
    empty.mkdir()
    corrupt = tmp_path / "corrupt"
    make_synthetic_dataset(corrupt, n_train=4, n_test=2, size=32)
    shard = corrupt / "shards" / "train-00000.npy"
    shard.write_bytes(shard.read_bytes()[:300])
    odd = tmp_path / "odd"
    make_synthetic_dataset(odd, n_train=2, n_test=1, size=24)
    out = tmp_path / "out"
    return {
        "does not exist": train_argv(tmp_path / "missing", out),
        "manifest": train_argv(empty, out),
        "epochs": train_argv(dataset, out, "--epochs", "0"),
        "batch-size": [*train_argv(dataset, out), "--batch-size", "0"],
        "unknown model": train_argv(dataset, out, "--model", "resnet"),
        "train-00000.npy": train_argv(corrupt, out),
        "divisible by 16": train_argv(odd, out),
        "unrecognized arguments": train_argv(dataset, out, "--bogus"),
        "--data": ["--out", str(out)],
        "invalid int": train_argv(dataset, out, "--epochs", "many"),
    }


def test_train_bad_inputs(dataset: Path, tmp_path: Path, capsys) -> None:
    for needle, argv in _bad_train_cases(dataset, tmp_path).items():
        capsys.readouterr()
        assert train.main(argv) == 2, needle
        line = one_line_error(capsys)
        assert needle in line, (needle, line)
        assert not (tmp_path / "out").exists(), needle  # nothing half-written


def test_train_help(capsys) -> None:
    assert train.main(["--help"]) == 0
    text = capsys.readouterr().out
    for opt in (
        "--data",
        "--out",
        "--model",
        "--epochs",
        "--batch-size",
        "--lr-g",
        "--lr-d",
        "--lambda-gan",
        "--lambda-l1",
        "--lambda-dice",
        "--device",
        "--seed",
        "--max-train",
        "--max-test",
        "--workers",
        "--resume",
        "--force",
        "--no-onnx",
    ):
        assert opt in text, opt


def test_eval_json(tmp_path: Path, dataset: Path, capsys) -> None:
    ckpt = save_checkpoint(tmp_path / "g.pt", define_G("lwnet"), epoch=1)
    base = save_checkpoint(tmp_path / "u.pt", define_G("unet", base_channels=4), epoch=1)
    argv = [
        str(ckpt),
        "--data",
        str(dataset),
        "--json",
        "--repeats",
        "1",
        "--warmup",
        "0",
        "--threads",
        "1",
        "--max",
        "3",
        "--baseline",
        str(base),
    ]
    assert evaluate.main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    keys = ("miou", "mdice", "connectivity", "params", "gflops_128", "cpu_ms_128", "cpu_ms_256")
    for key in keys:
        assert key in result and key in result["baseline"], key
    assert result["n"] == 3 and result["cpu_threads"] == 1
    # the breakdown per family: the three scenarios' families, the worst of them named
    test = ScenarioDataset(dataset, "test")
    want = sorted({test.manifest["families"][int(test.record(i)["family"])] for i in range(3)})
    per = result["per_family"]
    assert sorted(per) == want and sum(v["n"] for v in per.values()) == 3
    assert result["worst_family"] == min(per, key=lambda k: (per[k]["miou"], k))
    assert "per_map" not in result  # generated scenes have no map files
    assert 0.0 <= result["miou"] <= 1.0 and 0.0 <= result["baseline"]["mdice"] <= 1.0
    assert result["params"] < 4.42e6 and result["gflops_128"] < 3.22
    assert result["baseline"]["model"] == "unet" and result["baseline"]["checkpoint"]
    if torch.cuda.is_available():
        assert "cuda_ms_128" in result and "cuda_ms_256" in result["baseline"]


def test_eval_groups_name_each_scenarios_map_file(tmp_path: Path) -> None:
    data = make_synthetic_dataset(tmp_path / "ds", n_train=4, n_test=6, size=32, seed=3)
    m = read_manifest(data)
    m["families"] = ["a", "b", "c", "d", "e"]
    m["map_files"] = [f"m{i}.png" for i in range(10)]  # index = map_id, as --maps writes
    write_manifest(data, m)
    ds = ScenarioDataset(data, "test", return_points=True)
    groups = evaluate.scenario_groups(ds)
    recs = [ds.record(i) for i in range(len(ds))]
    assert groups["map"] == [f"m{int(r['map_id'])}.png" for r in recs]
    assert groups["family"] == ["abcde"[int(r["family"])] for r in recs]
    model = define_G("lwnet")
    res = evaluate.evaluate_accuracy(model, ds, groups=groups)
    assert sum(v["n"] for v in res["per_map"].values()) == len(ds) == res["n"]
    weighted = sum(v["miou"] * v["n"] for v in res["per_map"].values()) / len(ds)
    assert weighted == pytest.approx(res["miou"])  # the groups split the same scores


def test_eval_bad_inputs(tmp_path: Path, dataset: Path, capsys, monkeypatch) -> None:
    ckpt = save_checkpoint(tmp_path / "g.pt", define_G("lwnet"))
    (tmp_path / "bad.pt").write_bytes(b"junk")
    cases = {
        "not found": [str(tmp_path / "missing.pt")],
        "bad.pt": [str(tmp_path / "bad.pt")],
        "does not exist": [str(ckpt), "--data", str(tmp_path / "nodata")],
        "manifest": [str(ckpt), "--data", str(tmp_path)],
        "--repeats": [str(ckpt), "--repeats", "0"],
        "invalid choice": [str(ckpt), "--split", "bogus"],
        "--val-fraction": [
            str(ckpt),
            "--data",
            str(dataset),
            "--split",
            "val",
            "--val-fraction",
            "1",
        ],
        "--input-size": [str(ckpt), "--input-size", "100"],
    }
    for needle, argv in cases.items():
        capsys.readouterr()
        assert evaluate.main(argv) == 2, needle
        assert needle in one_line_error(capsys), needle
    # the default is the plugin's shipped model (a wrong path went unnoticed once)
    from lwplan_ompl.backends import DEFAULT_MODEL as RUNTIME_DEFAULT

    assert evaluate.DEFAULT_MODEL == RUNTIME_DEFAULT and evaluate.DEFAULT_MODEL.is_file()
    monkeypatch.setattr(evaluate, "DEFAULT_MODEL", tmp_path / "default.pt")
    assert evaluate.main(["--json"]) == 2
    assert "default model" in one_line_error(capsys)


@pytest.mark.slow
def test_eval_val_split_is_the_training_runs_held_out_maps(
    dataset: Path, tmp_path: Path, capsys
) -> None:
    from nets.training.shards import ScenarioDataset, map_ids, split_by_map

    ckpt = save_checkpoint(tmp_path / "g.pt", define_G("lwnet"))
    argv = [str(ckpt), "--data", str(dataset), "--split", "val", "--json", "--repeats", "1"]
    assert evaluate.main([*argv, "--warmup", "0", "--threads", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    held = split_by_map(map_ids(ScenarioDataset(dataset, "train")), 0.1)[1]
    assert result["split"] == "val" and result["n"] == len(held) > 0
