"""lwplan-distill (teacher maps of a dataset's training split) and lwplan-train --teacher."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from nets.checkpoint import load_generator
from nets.models import to_model_input
from nets.training import distill, train
from nets.training.distill import TARGETS_NAME, TEACHER_NAME, TeacherError, TeacherTargets
from nets.training.shards import ScenarioDataset
from nets.training.synthetic import make_synthetic_dataset
from nets.tta import predict_tta
from tests.conftest import one_line_error, train_argv

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def setup(tmp_path_factory) -> tuple[Path, Path, Path]:
    """(dataset, teacher checkpoint, finished teacher folder)."""
    root = tmp_path_factory.mktemp("distill")
    data = make_synthetic_dataset(root / "ds", n_train=12, n_test=4, size=32, shard_size=8)
    # a briefly trained teacher (a fresh network's map is the same flat 0.5 everywhere)
    run = root / "run"
    assert train.main(train_argv(data, run, "--lambda-gan", "0", "--epochs", "2")) == 0
    ckpt = run / "best.pt"
    folder = root / "teacher"
    assert distill.main([str(ckpt), "--data", str(data), "--out", str(folder)]) == 0
    return data, ckpt, folder


@pytest.mark.slow
def test_targets_are_the_eight_view_mean_of_every_training_scenario(setup) -> None:
    data, ckpt, folder = setup
    targets = np.load(folder / TARGETS_NAME)
    record = json.loads((folder / TEACHER_NAME).read_text())
    assert targets.shape == (12, 32, 32) and targets.dtype == np.uint8
    assert record["done"] == record["n"] == 12 and record["views"] == 8
    assert not (folder / "targets.partial.npy").exists()
    model, _ = load_generator(ckpt)
    ds = ScenarioDataset(data, "train")

    def run(a: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return model(to_model_input(torch.from_numpy(a), model.input_kind)).numpy()

    for i in (0, 5, 11):
        want = predict_tta(run, ds[i][0][None])[0, 0]
        assert np.abs(targets[i] / 255.0 - want).max() <= 0.5 / 255 + 1e-4
    assert len({targets[i].tobytes() for i in range(12)}) > 1  # one map per scenario


def test_an_interrupted_run_resumes(setup, tmp_path: Path) -> None:
    data, ckpt, folder = setup
    copy = tmp_path / "t"
    shutil.copytree(folder, copy)
    full = np.load(copy / TARGETS_NAME)
    # as if stopped after 8 scenarios: the partial file holds those, the record says 8
    part = full.copy()
    part[8:] = 0
    (copy / TARGETS_NAME).unlink()
    np.save(copy / "targets.partial.npy", part)
    record = json.loads((copy / TEACHER_NAME).read_text())
    record["done"] = 8
    (copy / TEACHER_NAME).write_text(json.dumps(record))
    assert distill.main([str(ckpt), "--data", str(data), "--out", str(copy)]) == 0
    assert np.array_equal(np.load(copy / TARGETS_NAME), full)


@pytest.mark.slow
def test_bad_input_is_one_line_and_exit_2(setup, tmp_path: Path, capsys) -> None:
    data, ckpt, folder = setup
    cases = [
        [str(tmp_path / "none.pt"), "--data", str(data), "--out", str(tmp_path / "a")],
        [str(ckpt), "--data", str(tmp_path / "nodata"), "--out", str(tmp_path / "b")],
        [str(ckpt), "--data", str(data), "--out", str(tmp_path / "c"), "--batch-size", "0"],
    ]
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "keep.txt").write_text("x")
    cases.append([str(ckpt), "--data", str(data), "--out", str(tmp_path / "mine"), "--force"])
    for argv in cases:
        assert distill.main(argv) == 2
        assert "lwplan-distill: error:" in one_line_error(capsys)
    assert (tmp_path / "mine" / "keep.txt").read_text() == "x"  # not a teacher folder: kept
    # a folder made for another dataset is refused without --force, nothing touched
    other = make_synthetic_dataset(tmp_path / "other", n_train=8, size=32, seed=3)
    before = (folder / TARGETS_NAME).read_bytes()
    assert distill.main([str(ckpt), "--data", str(other), "--out", str(folder)]) == 2
    assert "another checkpoint or dataset" in one_line_error(capsys)
    assert (folder / TARGETS_NAME).read_bytes() == before
    with pytest.raises(TeacherError, match="another dataset"):
        TeacherTargets.open(folder, other)
    broken = tmp_path / "broken"
    shutil.copytree(folder, broken)
    (broken / TARGETS_NAME).write_bytes(b"not an npy file")
    with pytest.raises(TeacherError, match="unreadable"):
        TeacherTargets.open(broken, data)
    (broken / TEACHER_NAME).write_text("[1, 2]")  # JSON, but not a teacher record
    with pytest.raises(TeacherError, match="another dataset"):
        TeacherTargets.open(broken, data)
    assert distill.main([str(ckpt), "--data", str(data), "--out", str(broken)]) == 2
    assert "another checkpoint or dataset" in one_line_error(capsys)


def test_dataset_blends_the_teacher_into_the_target(setup) -> None:
    data, _, folder = setup
    targets = np.load(folder / TARGETS_NAME)
    plain = ScenarioDataset(data, "train", indices=[7, 2])
    blend = ScenarioDataset(
        data, "train", indices=[7, 2], teacher=folder / TARGETS_NAME, teacher_weight=0.25
    )
    for i, pos in enumerate((7, 2)):
        mask = plain[i][1][0]
        want = 0.75 * mask + 0.25 * targets[pos] / 255.0
        assert np.allclose(blend[i][1][0], want, atol=1e-6)
        assert not np.allclose(blend[i][1][0], mask)
        assert np.array_equal(blend[i][0], plain[i][0])  # the input is untouched


def _weights(path: Path) -> torch.Tensor:
    model, _ = load_generator(path, fuse_bn=False)
    return torch.cat([p.detach().flatten() for p in model.parameters()])


@pytest.mark.slow
def test_training_with_a_teacher_trains_on_its_maps(setup, tmp_path: Path) -> None:
    data, _, folder = setup
    base = ("--lambda-gan", "0", "--epochs", "1", "--seed", "0")
    runs = {}
    for weight in ("0", "0.9"):
        out = tmp_path / f"w{weight}"
        argv = train_argv(data, out, *base, "--teacher", str(folder), "--teacher-weight", weight)
        assert train.main(argv) == 0
        runs[weight] = out
    cfg = json.loads((runs["0.9"] / "config.json").read_text())
    assert cfg["target"] == "mask + teacher" and cfg["teacher_weight"] == [0.9]
    assert cfg["teacher"][0]["folder"] == str(folder.resolve())
    # same seed, same order, different targets: different weights
    assert not torch.allclose(_weights(runs["0"] / "last.pt"), _weights(runs["0.9"] / "last.pt"))
    plain = tmp_path / "plain"
    assert train.main(train_argv(data, plain, *base)) == 0
    plain_cfg = json.loads((plain / "config.json").read_text())
    assert plain_cfg["target"] == "mask" and "teacher" not in plain_cfg
    # a teacher weight of 0 is the plain run
    assert torch.allclose(_weights(runs["0"] / "last.pt"), _weights(plain / "last.pt"))


def test_training_refuses_a_teacher_that_does_not_fit(setup, tmp_path: Path, capsys) -> None:
    data, _, folder = setup
    other = make_synthetic_dataset(tmp_path / "other", n_train=8, size=32, seed=3)
    base = ("--lambda-gan", "0", "--epochs", "1")
    cases = {
        "another dataset": train_argv(other, tmp_path / "a", *base, "--teacher", str(folder)),
        "one per dataset": train_argv(
            data, tmp_path / "b", *base, "--teacher", str(folder), str(folder)
        ),
        "--teacher-weight": train_argv(
            data, tmp_path / "c", *base, "--teacher", str(folder), "--teacher-weight", "1.5"
        ),
        "no readable": train_argv(data, tmp_path / "d", *base, "--teacher", str(tmp_path)),
        "one for all or one per teacher": train_argv(
            data, tmp_path / "e", *base, "--teacher", str(folder), "--teacher-weight", "0", "1"
        ),
        "--teacher-weight needs --teacher": train_argv(
            data, tmp_path / "g", *base, "--teacher-weight", "0.3"
        ),
        "give --val-data": train_argv(
            data, tmp_path / "f", *base, "--teacher", str(folder), "--teacher-weight", "1"
        ),
    }
    for expect, argv in cases.items():
        assert train.main(argv) == 2
        assert expect in one_line_error(capsys)
    for name in "abcdefg":
        assert not (tmp_path / name / "best.pt").exists()


def test_each_teacher_gets_its_own_weight(setup, tmp_path: Path) -> None:
    from nets.training.config import TrainConfig
    from nets.training.setup import prepare

    data, ckpt, folder = setup
    other = make_synthetic_dataset(tmp_path / "other", n_train=8, size=32, seed=3)
    t_other = tmp_path / "t_other"
    assert distill.main([str(ckpt), "--data", str(other), "--out", str(t_other)]) == 0
    cfg = TrainConfig(
        data=[data, other],
        out=tmp_path / "run",
        teacher=[folder, t_other],
        teacher_weight=(0.0, 1.0),
        device="cpu",
    )
    parts = prepare(cfg).train_set.parts
    assert [p.teacher_weight for p in parts] == [0.0, 1.0]
    # weight 1: the target is the teacher's map alone, whatever the ground truth
    want = np.load(t_other / TARGETS_NAME)[parts[1].position(0)] / 255.0
    assert np.allclose(parts[1][0][1][0], want, atol=1e-6)
    # the teacher-labelled dataset does not validate: all of it trains
    assert len(parts[1]) == 8 and prepare(cfg).config["validation"]["parts"][1] is None
    one = prepare(
        TrainConfig(
            data=[data, other],
            out=tmp_path / "r1",
            teacher=[folder, t_other],
            teacher_weight=0.3,
            device="cpu",
        )
    )
    assert [p.teacher_weight for p in one.train_set.parts] == [0.3, 0.3]
    # "none": a dataset without a teacher trains on its masks, the other on its teacher's maps
    mixed = prepare(
        TrainConfig(
            data=[data, other],
            out=tmp_path / "r2",
            teacher=["none", t_other],
            teacher_weight=1.0,
            device="cpu",
        )
    )
    first, second = mixed.train_set.parts
    assert first.teacher is None and second.teacher is not None
    mask = (first.record(0)["mask"] != 0).astype(np.float32)
    assert np.array_equal(first[0][1][0], mask)
    assert mixed.config["teacher"][0] is None and mixed.config["validation"]["parts"][1] is None
