"""Training from Python: TrainConfig is the CLI's options, and the GAN step's two halves."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from nets.models import to_model_input
from nets.training import step, train
from nets.training.config import TrainConfig, UsageError
from nets.training.factory import define_D, define_G
from nets.training.loop import train as train_loop
from nets.training.losses import GANLoss, GeneratorObjective, LossWeights
from nets.training.synthetic import make_synthetic_dataset
from tests.conftest import train_argv

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_synthetic_dataset(
        tmp_path_factory.mktemp("data") / "ds", n_train=16, n_test=4, size=32, shard_size=8
    )


def test_parser_defaults_are_the_config_defaults() -> None:
    parsed = train.parse_config(["--data", "d", "--out", "o"])
    assert parsed == TrainConfig(data="d", out="o")
    # every option is a field and every field an option
    dests = {a.dest for a in train.build_parser()._actions if a.dest != "help"}
    assert dests == {f.name for f in dataclasses.fields(TrainConfig)}


def test_parse_config_reads_options() -> None:
    cfg = train.parse_config(
        ["--data", "d", "--out", "o", "--epochs", "3", "--no-augment", "--max-test", "5"]
    )
    assert (cfg.epochs, cfg.augment, cfg.max_val) == (3, False, 5)


def test_config_check_names_the_option() -> None:
    with pytest.raises(UsageError, match="--d-every"):
        TrainConfig(data="d", out="o", d_every=0).check()


@pytest.mark.slow
def test_train_from_python_equals_the_cli(dataset: Path, tmp_path: Path) -> None:
    extra = ("--epochs", "1", "--lambda-gan", "1", "--seed", "3", "--precision", "fp32")
    assert train.main(train_argv(dataset, tmp_path / "cli", *extra)) == 0
    cfg = TrainConfig(
        data=dataset,
        out=tmp_path / "py",
        epochs=1,
        lambda_gan=1.0,
        seed=3,
        precision="fp32",
        batch_size=8,
        threads=1,
        device="cpu",
        onnx=False,
    )
    result = train_loop(cfg)
    assert result["result"]["completed_epochs"] == 1
    cli = json.loads((tmp_path / "cli" / "config.json").read_text())
    assert json.loads((tmp_path / "py" / "config.json").read_text()) == cli
    a = torch.load(tmp_path / "cli" / "last.pt", weights_only=False)
    b = torch.load(tmp_path / "py" / "last.pt", weights_only=False)
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    da, db = a["extra"]["disc_state_dict"], b["extra"]["disc_state_dict"]
    assert all(torch.equal(da[k], db[k]) for k in da)


def _nets():
    torch.manual_seed(0)
    G, D = define_G("lwnet"), define_D()
    opt_g = torch.optim.Adam(G.parameters(), lr=1e-3)
    opt_d = torch.optim.Adam(D.parameters(), lr=1e-3)
    x = torch.rand(2, 2, 32, 32).round()
    y = torch.rand(2, 1, 32, 32).round()
    return G, D, opt_g, opt_d, x, y


def test_discriminator_step_moves_only_d() -> None:
    G, D, _, opt_d, x, y = _nets()
    amp = step.Amp(torch.device("cpu"))
    fake = G(to_model_input(x, G.input_kind)).float()
    g_before = [p.detach().clone() for p in G.parameters()]
    d_before = [p.detach().clone() for p in D.parameters()]
    loss = step.discriminator_step(D, opt_d, x, y, fake, GANLoss(), amp=amp)
    assert loss > 0
    assert all(p.grad is None for p in G.parameters())  # fake was detached
    assert all(torch.equal(a, b) for a, b in zip(g_before, G.parameters(), strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(d_before, D.parameters(), strict=True))


def test_generator_step_freezes_d_and_moves_g() -> None:
    G, D, opt_g, _, x, y = _nets()
    amp = step.Amp(torch.device("cpu"))
    d_before = [p.detach().clone() for p in D.parameters()]
    g_before = [p.detach().clone() for p in G.parameters()]
    objective = GeneratorObjective(LossWeights(gan=1.0))
    parts = step.generator_step(
        D, opt_g, x, y, G(to_model_input(x, G.input_kind)).float(), objective, amp=amp
    )
    assert parts["gan"] > 0 and parts["total"] > 0
    assert all(not p.requires_grad and p.grad is None for p in D.parameters())
    assert all(torch.equal(a, b) for a, b in zip(d_before, D.parameters(), strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(g_before, G.parameters(), strict=True))
    # without D: no adversarial term
    parts = step.generator_step(
        None, opt_g, x, y, G(to_model_input(x, G.input_kind)).float(), objective, amp=amp
    )
    assert parts["gan"] == 0
