"""Dataset shard/manifest format and ScenarioDataset."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nets.training.shards import (
    FAMILIES,
    MANIFEST_KEYS,
    ScenarioDataset,
    ShardError,
    empty_records,
    read_manifest,
    read_shard,
    scenario_dtype,
    shard_filename,
    write_manifest,
    write_shard,
)
from nets.training.synthetic import make_synthetic_dataset


def _records(n: int = 3, h: int = 16, w: int = 24) -> np.ndarray:
    rng = np.random.default_rng(0)
    rec = empty_records(n, h, w)
    rec["map"] = rng.integers(0, 2, size=(n, h, w))
    rec["start"] = rng.uniform(0, 16, size=(n, 2))
    rec["goal"] = rng.uniform(0, 16, size=(n, 2))
    rec["mask"] = rng.integers(0, 2, size=(n, h, w))
    rec["counts"] = rec["mask"] * 7
    rec["family"] = np.arange(n) % len(FAMILIES)
    rec["map_id"] = np.arange(n) + 100
    rec["task_id"] = np.arange(n) + 1000
    rec["successes"] = 7
    return rec


def test_dtype_fields() -> None:
    dt = scenario_dtype(16, 24)
    assert dt.names == (
        "map",
        "start",
        "goal",
        "mask",
        "counts",
        "family",
        "map_id",
        "task_id",
        "successes",
    )
    assert dt["map"].shape == (16, 24) and dt["map"].base == np.uint8
    assert dt["start"].shape == (2,) and dt["start"].base == np.float32
    assert dt["map_id"] == np.int64
    assert shard_filename("train", 3) == "shards/train-00003.npy"


def test_round_trip_and_mmap(tmp_path) -> None:
    rec = _records()
    path = tmp_path / "shards" / "train-00000.npy"
    write_shard(path, rec)
    assert [p.name for p in path.parent.iterdir()] == ["train-00000.npy"]  # no temp left
    back = read_shard(path, size=(16, 24))
    assert isinstance(back, np.memmap)
    for name in rec.dtype.names:
        np.testing.assert_array_equal(back[name], rec[name])
    plain = np.load(path, mmap_mode="r")  # readable without our code
    assert plain.dtype == rec.dtype


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty", "wrong_dtype", "pickle"])
def test_corrupt_shard_names_file(tmp_path, damage: str) -> None:
    path = tmp_path / "bad-00000.npy"
    write_shard(path, _records())
    raw = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(raw[: len(raw) - 100])
    elif damage == "garbage":
        path.write_bytes(b"\x00garbage" * 50)
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "wrong_dtype":
        np.save(path, np.zeros((3, 4), dtype=np.float32))
    else:
        np.save(path, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ShardError) as err:
        read_shard(path)
    msg = str(err.value)
    assert str(path) in msg and "\n" not in msg
    assert isinstance(err.value, ValueError)


def test_size_mismatch_and_missing(tmp_path) -> None:
    path = tmp_path / "s.npy"
    write_shard(path, _records())
    with pytest.raises(ShardError, match="does not match"):
        read_shard(path, size=(32, 32))
    with pytest.raises(ShardError, match="not found"):
        read_shard(tmp_path / "nope.npy")
    with pytest.raises(ValueError):
        write_shard(path, np.zeros(3))


def test_manifest_round_trip_and_errors(tmp_path) -> None:
    with pytest.raises(ShardError, match="manifest.json: file not found"):
        read_manifest(tmp_path)
    with pytest.raises(ValueError, match="missing keys"):
        write_manifest(tmp_path, {"format_version": 1})
    manifest = {k: None for k in MANIFEST_KEYS}
    manifest.update(
        format_version=1,
        generator_version="t",
        seed=1,
        params={},
        size=[16, 24],
        runs=7,
        families=list(FAMILIES),
        shards=[],
        counts={},
    )
    write_manifest(tmp_path, manifest)
    assert read_manifest(tmp_path) == manifest
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ShardError, match="invalid JSON"):
        read_manifest(tmp_path)
    manifest["format_version"] = 99
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ShardError, match="format_version"):
        read_manifest(tmp_path)


def test_dataset_items(tmp_path) -> None:
    data = make_synthetic_dataset(
        tmp_path / "d", n_train=10, n_test=3, size=32, runs=4, shard_size=4
    )
    manifest = read_manifest(data)
    assert [s["count"] for s in manifest["shards"] if s["split"] == "train"] == [4, 4, 2]
    assert sum(manifest["counts"]["train"].values()) == 10
    ds = ScenarioDataset(data, "train", soft_target=True, return_points=True)
    assert len(ds) == 10
    x, y, soft, start, goal = ds[9]
    assert x.shape == (2, 32, 32) and x.dtype == np.float32
    assert y.shape == (1, 32, 32) and set(np.unique(y)) <= {0.0, 1.0}
    assert soft.max() == pytest.approx(1.0)  # counts = runs on the synthetic mask
    rec = ds.record(9)
    np.testing.assert_array_equal(x[0], rec["map"].astype(np.float32))
    np.testing.assert_array_equal(start, rec["start"])
    single = ScenarioDataset(data, "test", encoding="single", limit=2)
    assert len(single) == 2 and single[0][0].shape == (1, 32, 32)
    with pytest.raises(IndexError):
        ds.record(10)


def test_dataset_reports_bad_shard(tmp_path) -> None:
    data = make_synthetic_dataset(tmp_path / "d", n_train=4, n_test=2, size=32)
    bad = data / "shards" / "test-00000.npy"
    bad.write_bytes(bad.read_bytes()[:200])
    ScenarioDataset(data, "train")  # other split unaffected
    with pytest.raises(ShardError, match="test-00000.npy"):
        ScenarioDataset(data, "test")
