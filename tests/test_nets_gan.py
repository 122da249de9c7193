"""cGAN options: LSGAN/hinge losses, label smoothing, spectral norm, limited D updates,
instance noise, warm start, and the clDice connectivity term."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from nets.training import step, train
from nets.training.factory import define_D, define_G
from nets.training.losses import (
    GANLoss,
    GeneratorObjective,
    LossWeights,
    cldice_loss,
    soft_skeleton,
)
from nets.training.synthetic import make_synthetic_dataset
from tests.conftest import train_argv

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_synthetic_dataset(
        tmp_path_factory.mktemp("data") / "ds", n_train=16, n_test=4, size=32, shard_size=8
    )


def _args(data: Path, out: Path, *extra: str) -> list[str]:
    return train_argv(data, out, "--precision", "fp32", "--epochs", "1", *extra)


# ----------------------------------------------------------------------------- losses
def test_gan_loss_modes() -> None:
    s = torch.tensor([[2.0, -1.0]])
    ls = GANLoss(mode="lsgan")
    assert ls(s, True).item() == pytest.approx(((2 - 1) ** 2 + (-1 - 1) ** 2) / 2)
    assert ls(s, False).item() == pytest.approx((4 + 1) / 2)
    smooth = GANLoss(real_label=0.9, mode="lsgan")
    assert smooth(s, True).item() == pytest.approx(((2 - 0.9) ** 2 + (-1 - 0.9) ** 2) / 2)
    assert smooth.generator(s).item() == pytest.approx(ls(s, True).item())  # G: no smoothing
    hinge = GANLoss(mode="hinge")
    assert hinge(s, True).item() == pytest.approx((0 + 2) / 2)  # relu(1 - s)
    assert hinge(s, False).item() == pytest.approx((3 + 0) / 2)  # relu(1 + s)
    assert hinge.generator(s).item() == pytest.approx(-0.5)
    bce = GANLoss()
    assert bce.generator(s).item() == pytest.approx(bce(s, True).item())
    with pytest.raises(ValueError, match="GAN mode"):
        GANLoss(mode="wgan")


def _bar(gap: bool = False) -> torch.Tensor:
    t = torch.zeros(1, 1, 16, 32)
    t[..., 7:10, 2:30] = 1.0
    if gap:
        t[..., 7:10, 14:18] = 0.0
    return t


def test_soft_skeleton_thins_a_band_to_its_centre_line() -> None:
    sk = soft_skeleton(_bar())
    rows = sk[0, 0].sum(dim=1)
    assert rows[8] > 0.8 * rows.sum()  # almost all of it on the middle row of the band
    assert sk.max() <= 1.0 + 1e-6 and sk.min() >= 0


def test_cldice_punishes_a_broken_path() -> None:
    target = _bar()
    assert cldice_loss(target, target).item() == pytest.approx(0.0, abs=0.02)
    broken = _bar(gap=True).requires_grad_(True)
    loss = cldice_loss(broken, target)
    assert loss.item() > 0.05
    loss.backward()
    assert broken.grad is not None and broken.grad.abs().sum() > 0
    obj = GeneratorObjective(LossWeights(gan=0.0, cldice=2.0))
    total, parts = obj(_bar(gap=True), target)
    assert parts["cldice"] == pytest.approx(loss.item(), rel=1e-5)
    assert parts["total"] == pytest.approx(
        100 * parts["l1"] + 10 * parts["dice"] + 2 * loss.item(), rel=1e-4
    )


# ----------------------------------------------------------------------------- discriminator
def test_spectral_norm_discriminator_is_lipschitz_bounded() -> None:
    D = define_D(spectral_norm=True, norm="none")
    x = torch.randn(2, 3, 32, 32)
    D.train()
    for _ in range(15):  # power iterations run in training-mode forward passes
        D(x)
    conv = D.features[0]
    w = conv.weight.detach().flatten(1)
    assert torch.linalg.matrix_norm(w, ord=2).item() == pytest.approx(1.0, abs=0.05)
    assert D(x).shape == (2, 1, 2, 2)
    assert define_D().config.spectral_norm is False


def test_discriminator_step_can_be_skipped_and_noise_added() -> None:
    torch.manual_seed(0)
    G, D = define_G("lwnet"), define_D()
    opt_g = torch.optim.Adam(G.parameters(), lr=1e-3)
    opt_d = torch.optim.Adam(D.parameters(), lr=1e-3)
    x = torch.rand(2, 2, 32, 32)
    y = (torch.rand(2, 1, 32, 32) > 0.5).float()
    amp = step.Amp(torch.device("cpu"), "fp32")
    d0 = [p.detach().clone() for p in D.parameters()]
    g0 = [p.detach().clone() for p in G.parameters()]
    obj = GeneratorObjective(LossWeights(gan=1.0, gan_mode="lsgan"))
    gl = GANLoss(real_label=0.9, mode="lsgan")
    sched = step.DiscriminatorSchedule(update=False, noise=0.2)
    loss_d, parts = step.train_step(
        G, D, opt_g, opt_d, x, y, obj, gl, use_d=True, amp=amp, schedule=sched
    )
    assert loss_d == 0.0 and parts["gan"] > 0
    assert all(torch.equal(a, b) for a, b in zip(d0, D.parameters(), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(g0, G.parameters(), strict=True))
    loss_d, _ = step.train_step(G, D, opt_g, opt_d, x, y, obj, gl, use_d=True, amp=amp)
    assert loss_d > 0
    assert not all(torch.equal(a, b) for a, b in zip(d0, D.parameters(), strict=True))
    pair = torch.zeros(1, 3, 4, 4)
    noisy = step._noisy(pair, 0.5)
    assert torch.equal(noisy[:, :2], pair[:, :2]) and noisy[:, 2].abs().sum() > 0


# ----------------------------------------------------------------------------- CLI
@pytest.mark.slow
def test_gan_options_train_from_a_warm_start(
    dataset: Path, tmp_path: Path, capsys, plain_run: Path
) -> None:
    base = plain_run  # an L1 + Dice run (--lambda-gan 0) to warm-start from
    gan = tmp_path / "gan"
    argv = _args(
        dataset,
        gan,
        "--init-from",
        str(base / "best.pt"),
        "--lambda-gan",
        "0.05",
        "--gan-mode",
        "lsgan",
        "--lr-d",
        "0.0002",
        "--d-every",
        "2",
        "--label-smoothing",
        "0.1",
        "--instance-noise",
        "0.1",
        "--spectral-norm",
        "--lambda-cldice",
        "1",
    )
    # the warm start loads the L1 + Dice generator's weights
    setup = train.prepare(train.parse_config(argv))
    want = torch.load(base / "best.pt", weights_only=True)["state_dict"]
    got = setup.G.state_dict()
    assert all(torch.equal(want[k], got[k]) for k in want)
    assert setup.D.config.spectral_norm and setup.D.config.norm == "none"
    assert train.main(argv) == 0
    cfg = json.loads((gan / "config.json").read_text())
    assert cfg["gan_mode"] == "lsgan" and cfg["d_every"] == 2 and cfg["spectral_norm"] is True
    assert cfg["init_from"] == str((base / "best.pt").resolve())
    row = (gan / "log.csv").read_text().splitlines()
    header, values = row[0].split(","), row[1].split(",")
    rec = dict(zip(header, values, strict=True))
    assert float(rec["loss_cldice"]) > 0 and float(rec["loss_d"]) > 0
    # resuming with the same options continues; a mismatching warm start is refused
    assert train.main(argv) == 0  # already complete: nothing to do
    capsys.readouterr()
    bad = _args(dataset, tmp_path / "bad", "--model", "unet", "--init-from", str(base / "best.pt"))
    assert train.main(bad) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--init-from" in err[0]
    assert train.main(_args(dataset, tmp_path / "bad", "--d-every", "0")) == 2
    assert train.main(_args(dataset, tmp_path / "bad", "--label-smoothing", "1")) == 2
    assert not (tmp_path / "bad").exists()
