"""Every registered generator (lwnet and the comparison's four baselines): shapes, a gradient
step, checkpoint round trip, BatchNorm fold, ONNX export; the baselines' full-width sizes."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from nets.checkpoint import load_generator, save_checkpoint
from nets.export import export_onnx
from nets.models import BASELINES, GENERATORS, build_generator, generator_spec
from nets.models.fuse import count_batchnorm
from nets.training.flops import count_params, model_cost

pytestmark = pytest.mark.usefixtures("one_torch_thread")

#: Tiny widths: the tests exercise the wiring, not the capacity.
TINY: dict[str, dict[str, int]] = {
    "lwnet": {"head_channels": 8},
    "unet": {"base_channels": 2},
    "resunet": {"base_channels": 2},
    "nestunet": {"base_channels": 2},
    "fastfcn": {"base_channels": 2},
}

#: The export test's baselines: tiny widths and the fewest levels (residual units, for
#: Fast-FCN) that still hold every kind of layer of each network. The exporter's time grows with
#: the number of layers traced, not their width: about half that of the five-level networks.
SHALLOW: dict[str, dict[str, int]] = {
    "unet": {"base_channels": 2, "depth": 3},
    "resunet": {"base_channels": 2, "depth": 3},
    "nestunet": {"base_channels": 2, "depth": 3},
    "fastfcn": {"base_channels": 2, "blocks": 1},
}

ALL = sorted(GENERATORS)


def _tiny(name: str) -> torch.nn.Module:
    torch.manual_seed(0)
    return GENERATORS[name](**TINY[name])


def test_every_registered_model_has_a_tiny_config() -> None:
    assert set(TINY) == set(GENERATORS)
    assert set(BASELINES) <= set(GENERATORS) and "lwnet" not in BASELINES


@pytest.mark.parametrize("name", ALL)
def test_shapes_range_and_bad_input(name: str) -> None:
    g = _tiny(name).eval()
    assert g.model_name == name
    assert g.in_channels == (2 if g.input_kind == "dual" else 1)
    with torch.inference_mode():
        y = g(torch.rand(2, g.in_channels, 32, 48))
    assert y.shape == (2, 1, 32, 48)
    assert torch.isfinite(y).all() and float(y.min()) >= 0.0 and float(y.max()) <= 1.0
    with pytest.raises(ValueError, match="divisible by 16"):
        g(torch.rand(1, g.in_channels, 40, 40))
    with pytest.raises(ValueError):
        g(torch.rand(1, 3, 32, 32))


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL)
def test_gradient_steps_lower_the_loss(name: str) -> None:
    g = _tiny(name).train()
    x = torch.rand(4, g.in_channels, 32, 32)
    target = (torch.rand(4, 1, 32, 32) > 0.7).float()
    opt = torch.optim.Adam(g.parameters(), lr=0.01)
    losses = []
    for _ in range(4):
        opt.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(g.forward_logits(x), target)
        loss.backward()
        grads = [p.grad for p in g.parameters()]
        assert all(gr is not None and torch.isfinite(gr).all() for gr in grads)
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < losses[0]


@pytest.mark.parametrize("name", ALL)
def test_checkpoint_round_trip_and_fold(name: str, tmp_path: Path) -> None:
    g = _tiny(name)
    # non-trivial BatchNorm statistics, so that a wrong fold shows
    for m in g.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.3, 0.3)
            m.running_var.uniform_(0.5, 2.0)
    g.eval()
    path = save_checkpoint(tmp_path / f"{name}.pt", g, epoch=1)
    x = torch.rand(1, g.in_channels, 48, 32)
    with torch.inference_mode():
        ref = g(x)
    loaded, info = load_generator(path, fuse_bn=False, channels_last=False)
    assert info["model_name"] == name and info["input_kind"] == g.input_kind
    assert loaded.config == g.config and generator_spec(loaded) == generator_spec(g)
    with torch.inference_mode():
        assert torch.equal(loaded(x), ref)
    folded, info = load_generator(path)
    assert count_batchnorm(folded) == 0 and info["bn_folded"] == count_batchnorm(g)
    with torch.inference_mode():
        assert (folded(x) - ref).abs().max().item() < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("name", BASELINES)
def test_onnx_export_matches_pytorch(name: str, tmp_path: Path) -> None:
    """The project's exporter (``torch.export``, 5-10 s a model at :data:`SHALLOW`'s sizes;
    lwnet's export at its full size is tested in ``test_onnx_export.py``)."""
    pytest.importorskip("onnxruntime")
    assert set(SHALLOW) == set(BASELINES)
    torch.manual_seed(0)
    g = GENERATORS[name](**SHALLOW[name]).eval()
    ckpt = save_checkpoint(tmp_path / f"{name}.pt", g)
    result = export_onnx(ckpt, tmp_path / f"{name}.onnx")
    assert result.path.is_file() and result.max_abs_diff <= 1e-4
    assert (80, 144) in result.checked_shapes


@pytest.mark.parametrize("name", BASELINES)
def test_baseline_width_argument_and_full_size(name: str) -> None:
    small = GENERATORS[name](base_channels=8)
    full = GENERATORS[name]()
    assert full.config.base_channels == 64 and full.input_kind == "single"
    # every level scales with the width: parameters about with its square
    ratio = count_params(full) / count_params(small)
    assert 40 < ratio < 70
    # the comparison networks are an order of magnitude larger than ours, as in the paper
    lw = GENERATORS["lwnet"]()
    assert count_params(lw) < 0.1 * count_params(full)
    assert build_generator(generator_spec(small)).config == small.config
    with pytest.raises(ValueError, match="invalid|unknown"):
        build_generator({"model_name": name, "model_config": {"width": 3}})
    with pytest.raises(ValueError):
        GENERATORS[name](base_channels=0)


def test_full_width_sizes_near_the_papers() -> None:
    params = {n: count_params(GENERATORS[n]()) for n in BASELINES}
    # UNet++ at the UNet's widths is the paper's 36.63 M; the others within a factor 1.5
    assert params["nestunet"] == pytest.approx(36.63e6, rel=0.01)
    assert params["unet"] == pytest.approx(34.17e6, rel=0.15)
    assert params["resunet"] > params["unet"]
    assert params["fastfcn"] == max(params.values())
    # Nest-UNet costs about twice the UNet (paper: 34.68 vs 16.15)
    macs = {n: model_cost(GENERATORS[n](base_channels=8), 64)["gmacs"] for n in BASELINES}
    assert 2.0 < macs["nestunet"] / macs["unet"] < 3.5


def test_unknown_model_names_the_registered_ones() -> None:
    with pytest.raises(ValueError, match="fastfcn"):
        build_generator({"model_name": "segnet", "model_config": {}})
