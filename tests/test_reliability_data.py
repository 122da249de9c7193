"""Damaged datasets: checksums per shard in the manifest, checked by lwplan-train and
lwplan-eval-net before use and by a rerun of lwplan-datagen (which makes the shard again);
NaN and out-of-range values refused with the shard named; manifests without checksums load."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from datagen import cli as datagen_cli
from nets.checkpoint import save_checkpoint
from nets.training import evaluate as eval_cli
from nets.training import integrity, shards
from nets.training import train as train_cli
from nets.training.factory import define_G
from nets.training.synthetic import make_synthetic_dataset

GEN = ["--count", "4", "--size", "32", "--runs", "4", "--tasks-per-map", "2"]
GEN += ["--maps-per-shard", "1", "--seed", "2", "--workers", "1", "--quiet"]


def _byte_offset(path: Path, record: int, field: str) -> int:
    """Where ``field`` of ``record`` starts in the shard file."""
    arr = shards.read_shard(path)
    return int(arr.offset) + record * arr.dtype.itemsize + arr.dtype.fields[field][1]


def _flip_map_cell(path: Path) -> None:
    """A same-size overwrite that keeps every value legal: one map cell 0 <-> 1."""
    at = _byte_offset(path, 0, "map")
    data = bytearray(path.read_bytes())
    data[at] = 1 - data[at]
    path.write_bytes(bytes(data))


def _dataset_bytes(directory: Path) -> dict[str, bytes]:
    files = sorted((directory / "shards").glob("*.npy")) + [directory / "manifest.json"]
    return {f.name: f.read_bytes() for f in files}


def _one_line(capsys, code: int, *words: str) -> str:
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("note:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in lines[0], err
    return lines[0]


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("gen") / "ds"
    assert datagen_cli.main(["--out", str(out), *GEN]) == 0
    return out


def test_manifest_records_a_checksum_per_shard(generated):
    m = shards.read_manifest(generated)
    assert m["shards"]
    for e in m["shards"]:
        assert e["sha256"] == integrity.file_sha256(generated / e["file"])


def test_rerun_makes_a_damaged_shard_again(generated, tmp_path, capsys):
    out = tmp_path / "ds"
    assert datagen_cli.main(["--out", str(out), *GEN]) == 0
    victim = out / shards.read_manifest(out)["shards"][1]["file"]
    _flip_map_cell(victim)
    capsys.readouterr()
    assert datagen_cli.main(["--out", str(out), *GEN]) == 0
    captured = capsys.readouterr()
    assert "checksum mismatch" in captured.err and victim.name in captured.err
    assert "made" in captured.out and "already complete" not in captured.out
    assert _dataset_bytes(out) == _dataset_bytes(generated)
    assert datagen_cli.main(["--out", str(out), *GEN]) == 0
    assert "already complete" in capsys.readouterr().out


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    return save_checkpoint(tmp_path_factory.mktemp("ck") / "g.pt", define_G("lwnet"), epoch=1)


def _train(data: Path, out: Path) -> int:
    argv = ["--data", str(data), "--out", str(out), "--epochs", "1", "--batch-size", "8"]
    return train_cli.main([*argv, "--threads", "1", "--device", "cpu", "--no-progress"])


def _eval(ckpt: Path, data: Path, split: str = "test") -> int:
    argv = [str(ckpt), "--data", str(data), "--split", split, "--repeats", "1", "--warmup", "0"]
    return eval_cli.main([*argv, "--threads", "1", "--max", "2"])


def test_same_size_overwrite_is_refused_by_train_and_eval(tmp_path, capsys, checkpoint):
    ds = make_synthetic_dataset(tmp_path / "ds", n_train=8, n_test=4, size=32, shard_size=4)
    m = shards.read_manifest(ds)
    train_file = ds / shards.split_shards(m, "train")[1]["file"]
    test_file = ds / shards.split_shards(m, "test")[0]["file"]
    _flip_map_cell(train_file)
    _flip_map_cell(test_file)
    _one_line(capsys, _train(ds, tmp_path / "run"), str(train_file), "checksum mismatch")
    assert not (tmp_path / "run" / "last.pt").exists()
    _one_line(capsys, _eval(checkpoint, ds), str(test_file), "checksum mismatch")


def _write_records(path: Path, change) -> None:
    """Rewrite a shard with ``change(records)`` applied (a shard a faulty tool produced)."""
    recs = np.array(shards.read_shard(path))
    change(recs)
    shards.write_shard(path, recs)


def _strip_checksums(ds: Path) -> None:
    m = json.loads((ds / "manifest.json").read_text())
    for e in m["shards"]:
        e.pop("sha256", None)
    (ds / "manifest.json").write_text(json.dumps(m))


@pytest.mark.parametrize(
    "field, change, words",
    [
        ("start", lambda r: r["start"].__setitem__((1, 0), np.nan), ["NaN", "'start'"]),
        ("goal", lambda r: r["goal"].__setitem__((0, 1), 1e6), ["'goal' outside the 32x32"]),
        ("counts", lambda r: r["counts"].__setitem__((0, 3, 3), 200), ["'counts' above"]),
        ("map", lambda r: r["map"].__setitem__((0, 5, 5), 7), ["'map' values other"]),
        ("family", lambda r: r["family"].__setitem__(0, 9), ["'family' index"]),
    ],
)
def test_bad_values_are_refused_naming_the_shard(tmp_path, capsys, field, change, words):
    ds = make_synthetic_dataset(tmp_path / "ds", n_train=8, n_test=4, size=32, shard_size=4)
    victim = ds / shards.split_shards(shards.read_manifest(ds), "train")[0]["file"]
    _write_records(victim, change)
    _strip_checksums(ds)  # an older manifest: values are still checked
    _one_line(capsys, _train(ds, tmp_path / "run"), str(victim), *words)


def test_manifest_without_checksums_loads_and_says_so_once(tmp_path, capsys):
    ds = make_synthetic_dataset(tmp_path / "ds", n_train=8, n_test=4, size=32, shard_size=4)
    _strip_checksums(ds)
    for _ in range(3):
        assert len(shards.ScenarioDataset(ds, "train")) == 8
    err = capsys.readouterr().err
    assert err.count("records no checksum") == 1 and "layout and values only" in err
