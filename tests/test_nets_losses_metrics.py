"""Losses, metrics and a short optimisation sanity check."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nets.training.factory import define_G
from nets.training.losses import GANLoss, GeneratorObjective, LossWeights, dice_loss, l1_loss
from nets.training.metrics import (
    MetricAccumulator,
    connected,
    connectivity_per_sample,
    dice_per_sample,
    iou_per_sample,
)
from nets.training.seeding import seed_torch
from nets.training.shards import ScenarioDataset
from nets.training.synthetic import make_synthetic_dataset

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_gan_loss_targets() -> None:
    gan = GANLoss()
    big = torch.full((2, 1, 4, 4), 20.0)
    assert float(gan(big, True)) < 1e-6
    assert float(gan(big, False)) == pytest.approx(20.0, rel=1e-4)
    zero = torch.zeros(3, 1, 2, 2)
    assert float(gan(zero, True)) == pytest.approx(np.log(2.0), rel=1e-6)


def test_l1_and_dice() -> None:
    y = torch.zeros(2, 1, 4, 4)
    y[:, :, :2] = 1  # 8 positives per sample
    assert float(l1_loss(y, y)) == 0
    assert float(dice_loss(y, y, smooth=0.0)) == pytest.approx(0.0)
    assert float(dice_loss(1 - y, y, smooth=0.0)) == pytest.approx(1.0)
    half = torch.full_like(y, 0.5)
    # 2*sum(p*y) = 8, sum(p) + sum(y) = 8 + 8 -> 1 - 8/16 per sample
    assert float(dice_loss(half, y, smooth=0.0)) == pytest.approx(0.5)
    # Empty prediction and target: smoothing makes it a perfect score.
    empty = torch.zeros(1, 1, 4, 4)
    assert float(dice_loss(empty, empty, smooth=1.0)) == pytest.approx(0.0)


def test_generator_objective_weights() -> None:
    y = torch.zeros(1, 1, 4, 4)
    y[..., 0, 0] = 1
    p = torch.full_like(y, 0.25)
    obj = GeneratorObjective(LossWeights(gan=2.0, l1=10.0, dice=3.0, dice_smooth=0.0))
    logits = torch.zeros(1, 1, 2, 2)
    total, parts = obj(p, y, logits)
    expected = 2.0 * np.log(2.0) + 10.0 * float(l1_loss(p, y)) + 3.0 * float(dice_loss(p, y, 0.0))
    assert float(total) == pytest.approx(expected, rel=1e-5)
    assert parts["total"] == pytest.approx(expected, rel=1e-5)
    _, parts_no_gan = obj(p, y, None)
    assert parts_no_gan["gan"] == 0.0


def test_iou_dice_by_hand() -> None:
    pred = np.zeros((3, 1, 4, 4), dtype=np.float32)
    target = np.zeros_like(pred)
    # sample 0: pred 4 cells, target 2 of them + 2 others -> inter 2, union 6
    pred[0, 0, 0, :] = 0.9
    target[0, 0, 0, :2] = 1
    target[0, 0, 1, :2] = 1
    # sample 1: both empty -> 1 by definition
    # sample 2: empty prediction, non-empty target -> 0
    target[2, 0, 3, 3] = 1
    pred[2, 0, 3, 3] = 0.49  # below threshold
    iou = iou_per_sample(pred, target)
    dice = dice_per_sample(pred, target)
    assert iou == pytest.approx([2 / 6, 1.0, 0.0])
    assert dice == pytest.approx([4 / 8, 1.0, 0.0])
    # threshold is inclusive
    assert iou_per_sample(np.full((4, 4), 0.5), np.ones((4, 4)))[0] == 1.0


def test_connectivity_by_hand() -> None:
    region = np.zeros((5, 5), dtype=bool)
    region[0, 0] = region[1, 1] = region[2, 2] = True  # diagonal chain: 8-connected
    region[4, 4] = True
    assert connected(region, (0.5, 0.5), (2.5, 2.5))
    assert not connected(region, (0.5, 0.5), (4.5, 4.5))  # separate component
    assert not connected(region, (3.5, 0.5), (2.5, 2.5))  # start cell not predicted
    # x = column, y = row: (x=2.2, y=2.9) is cell (2, 2)
    assert connected(region, (2.2, 2.9), (0.1, 0.1))
    pred = np.stack([region, region])[:, None].astype(np.float32)
    conn = connectivity_per_sample(pred, [[0.5, 0.5], [0.5, 0.5]], [[2.5, 2.5], [4.5, 4.5]])
    assert conn.tolist() == [1.0, 0.0]


def test_accumulator_means() -> None:
    acc = MetricAccumulator()
    one = np.ones((1, 1, 2, 2))
    acc.update(one, one, [[0.5, 0.5]], [[1.5, 1.5]])
    acc.update(one, np.zeros_like(one), [[0.5, 0.5]], [[1.5, 1.5]])
    m = acc.compute()
    assert m["miou"] == pytest.approx(0.5) and m["mdice"] == pytest.approx(0.5)
    assert m["connectivity"] == pytest.approx(1.0) and m["n"] == 2
    # per group: the perfect sample and the wrong one apart, in the order they were added
    per = acc.by_group(["rooms", "maze"])
    assert list(per) == ["maze", "rooms"]
    assert per["rooms"]["miou"] == 1.0 and per["maze"]["miou"] == 0.0
    assert per["maze"]["n"] == 1 and per["maze"]["connectivity"] == 1.0
    with pytest.raises(ValueError, match="3 labels for 2 samples"):
        acc.by_group(["a", "b", "c"])


def test_training_steps_lower_loss(tmp_path) -> None:
    seed_torch(0)
    data = make_synthetic_dataset(tmp_path / "d", n_train=8, n_test=1, size=32)
    ds = ScenarioDataset(data, "train")
    x = torch.from_numpy(np.stack([ds[i][0] for i in range(8)]))
    y = torch.from_numpy(np.stack([ds[i][1] for i in range(8)]))
    g = define_G("lwnet")
    obj = GeneratorObjective(LossWeights(gan=0.0))
    opt = torch.optim.Adam(g.parameters(), lr=5e-3, betas=(0.5, 0.999))
    with torch.no_grad():
        first = float(obj(g(x), y)[0])
    for _ in range(15):
        loss, _ = obj(g(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        last = float(obj(g(x), y)[0])
    assert last < 0.6 * first
