"""lwplan-train --family-weight: the epoch sampler, family names per scenario, and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nets.training import train
from nets.training.config import TrainConfig
from nets.training.sampling import EpochOrder, family_item_weights, item_families
from nets.training.shards import ScenarioDataset, ScenarioUnion, read_manifest, write_manifest
from nets.training.synthetic import make_synthetic_dataset
from tests.conftest import one_line_error, train_argv

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_synthetic_dataset(
        tmp_path_factory.mktemp("data") / "ds", n_train=40, n_test=4, size=32, shard_size=8
    )


def _families_from_records(directory: Path) -> list[str]:
    """Reference: family names read record by record through ``ScenarioDataset.record``."""
    ds = ScenarioDataset(directory, "train")
    names = read_manifest(directory)["families"]
    return [names[int(ds.record(i)["family"])] for i in range(len(ds))]


def test_plain_order_is_the_seeded_permutation() -> None:
    order = EpochOrder(50, seed=7)
    order.epoch = 3
    expected = np.random.default_rng([7, 3]).permutation(50).tolist()
    assert list(order) == expected and len(order) == 50
    order.epoch = 4
    assert list(order) != expected and sorted(order) == list(range(50))


def test_weighted_order_repeats_thins_and_leaves_out() -> None:
    # positions 0-9 weight 2, 10-19 weight 0.5, 20-29 weight 0, 30-39 weight 1, 40-44 weight 1.4
    w = np.array([2.0] * 10 + [0.5] * 10 + [0.0] * 10 + [1.0] * 10 + [1.4] * 5)
    order = EpochOrder(len(w), seed=1, weights=w)
    assert len(order) == 20 + 5 + 0 + 10 + (5 + 2)
    subsets = set()
    for epoch in range(6):
        order.epoch = epoch
        drawn = np.array(list(order))
        assert len(drawn) == len(order)
        counts = np.bincount(drawn, minlength=len(w))
        assert np.all(counts[:10] == 2)
        assert np.all(counts[20:30] == 0)
        assert np.all(counts[30:40] == 1)
        half = counts[10:20]
        assert set(half.tolist()) <= {0, 1} and half.sum() == 5
        extra = counts[40:45]
        assert set(extra.tolist()) <= {1, 2} and extra.sum() == 7
        subsets.add(tuple(np.flatnonzero(half)))
        again = EpochOrder(len(w), seed=1, weights=w)
        again.epoch = epoch
        assert list(again) == drawn.tolist()  # the same (seed, epoch), the same epoch
    assert len(subsets) > 1  # the thinned share is drawn anew each epoch


@pytest.mark.parametrize("weights", [[1.0, -1.0], [1.0, np.nan], [0.0, 0.0], [1.0], [0.1, 0.1]])
def test_bad_weights_are_refused(weights) -> None:
    with pytest.raises(ValueError):
        EpochOrder(2, seed=0, weights=np.array(weights))


def test_item_families_follow_each_datasets_manifest(dataset: Path, tmp_path: Path) -> None:
    ds = ScenarioDataset(dataset, "train")
    assert item_families(ds).tolist() == _families_from_records(dataset)
    # a second dataset whose manifest lists its families in another order: the same indices
    # name other families there, and a union reads each part with its own list
    other = make_synthetic_dataset(tmp_path / "other", n_train=12, n_test=4, size=32, seed=5)
    manifest = read_manifest(other)
    manifest["families"] = list(reversed(manifest["families"]))
    write_manifest(other, manifest)
    union = ScenarioUnion([ds, ScenarioDataset(other, "train")], limit=45)
    names = item_families(union).tolist()
    assert names == (_families_from_records(dataset) + _families_from_records(other))[:45]
    # positions selected by indices and a limit
    part = ScenarioDataset(dataset, "train", indices=[5, 2, 30], limit=2)
    ref = _families_from_records(dataset)
    assert item_families(part).tolist() == [ref[5], ref[2]]


def test_config_takes_a_mapping_of_family_weights() -> None:
    cfg = TrainConfig(data="d", out="o", family_weights={"maze": 2, "rooms": 0.5})
    assert cfg.family_weights == (("maze", 2.0), ("rooms", 0.5))
    assert TrainConfig(data="d", out="o").family_weights == ()


def test_family_item_weights(dataset: Path) -> None:
    ds = ScenarioDataset(dataset, "train")
    names = item_families(ds)
    present = sorted(set(names.tolist()))
    first = present[0]
    w, counts = family_item_weights(ds, [(first, 3.0)])
    assert counts == {f: int((names == f).sum()) for f in present}
    assert np.array_equal(w, np.where(names == first, 3.0, 1.0))
    with pytest.raises(ValueError, match="shelves"):
        family_item_weights(ds, [("shelves", 2.0)])
    with pytest.raises(ValueError, match="no training scenario"):
        family_item_weights(ds, [(f, 0.0) for f in present])


@pytest.mark.slow
def test_family_weight_trains_and_is_recorded(
    dataset: Path, tmp_path: Path, plain_run: Path
) -> None:
    names = item_families(ScenarioDataset(dataset, "train"))  # 36 train after 4 held out
    out = tmp_path / "run"
    args = train_argv(dataset, out, "--lambda-gan", "0", "--epochs", "1")
    assert train.main([*args, "--family-weight", "maze=2", "--family-weight", "rooms=0"]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["family_weights"] == {"maze": 2.0, "rooms": 0.0}
    counts = cfg["family_counts"]
    assert sum(counts.values()) == cfg["dataset"]["n_train"] < len(names)
    n_other = cfg["dataset"]["n_train"] - counts.get("maze", 0) - counts.get("rooms", 0)
    assert cfg["epoch_scenarios"] == 2 * counts.get("maze", 0) + n_other
    assert (out / "best.pt").is_file()
    # the same run resumes (nothing to do); other weights are another run's configuration
    assert train.main([*args, "--family-weight", "maze=2", "--family-weight", "rooms=0"]) == 0
    assert train.main([*args, "--family-weight", "maze=3"]) == 2
    # a plain run records none of it (its record, and resuming older runs, are unchanged)
    assert "family_weights" not in json.loads((plain_run / "config.json").read_text())


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (("--family-weight", "maze"), "NAME=W"),
        (("--family-weight", "maze=x"), "NAME=W"),
        (("--family-weight", "maze=-1"), "[0, 100]"),
        (("--family-weight", "maze=2", "--family-weight", "maze=3"), "twice"),
        (("--family-weight", "shelves=2"), "no training scenario of that family"),
        (
            tuple(
                a
                for f in ("maze", "corridor", "rooms", "junction", "objects")
                for a in ("--family-weight", f"{f}=0")
            ),
            "leaves no training scenario",
        ),
        (
            tuple(
                a
                for f in ("maze", "corridor", "rooms", "junction", "objects")
                for a in ("--family-weight", f"{f}=0.001")
            ),
            "no training scenario in an epoch",
        ),
    ],
)
def test_bad_family_weight_is_one_line(dataset: Path, tmp_path: Path, capsys, extra, needle):
    out = tmp_path / "run"
    assert train.main(train_argv(dataset, out, "--epochs", "1", *extra)) == 2
    assert needle in one_line_error(capsys)
    assert not out.exists()
