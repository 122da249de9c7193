"""BatchNorm folding for inference: same outputs, no BatchNorm left, refused in training mode."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from nets.models import GENERATORS
from nets.models.fuse import count_batchnorm, fold_for_inference, fuse_batchnorm
from nets.models.lwnet import STEM_MAX_PIXELS, LWNet, LWNetConfig

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SMALL = {
    "lwnet": {"head_channels": 8},
    "unet": {"base_channels": 4},
    "resunet": {"base_channels": 4},
    "nestunet": {"base_channels": 4},
    "fastfcn": {"base_channels": 4},
}


def _trained_looking(name: str) -> nn.Module:
    """A generator whose BatchNorms hold non-trivial statistics and affine parameters."""
    torch.manual_seed(3)
    g = GENERATORS[name](**SMALL[name])
    for m in g.modules():
        if isinstance(m, nn.BatchNorm2d):
            n = m.num_features
            m.running_mean.copy_(torch.randn(n) * 0.5)
            m.running_var.copy_(torch.rand(n) * 2.0 + 0.1)
            m.weight.data.copy_(torch.randn(n))
            m.bias.data.copy_(torch.randn(n) * 0.3)
    return g.eval()


@pytest.mark.parametrize("name", sorted(GENERATORS))
@pytest.mark.parametrize("layout", [torch.contiguous_format, torch.channels_last])
def test_folded_model_computes_the_same(name: str, layout: torch.memory_format) -> None:
    g = _trained_looking(name)
    x = torch.rand(2, g.in_channels, 48, 64)
    with torch.inference_mode():
        ref = g.forward_logits(x)
    n_bn = count_batchnorm(g)
    assert n_bn > 0
    assert fuse_batchnorm(g) == n_bn
    assert count_batchnorm(g) == 0
    g = g.to(memory_format=layout)
    with torch.inference_mode():
        out = g.forward_logits(x.to(memory_format=layout))
    # the statistics above move the logits by O(1): a missed or wrong fold is far off
    assert (ref - out).abs().max().item() < 1e-4 * (1.0 + ref.abs().max().item())


@pytest.mark.parametrize(
    "cfg",
    [{"head_channels": 8}, {}, {"dilations": (1, 4), "fusion_channels": 6}],
    ids=["small", "default", "other-dilations"],
)
def test_merged_stem_computes_the_same(cfg: dict) -> None:
    torch.manual_seed(5)
    g = GENERATORS["lwnet"](**cfg)
    for m in g.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.running_mean.copy_(torch.randn(m.num_features) * 0.5)
            m.bias.data.copy_(torch.randn(m.num_features) * 0.3)
    g.eval()
    # a map-like input: the map channel 0/1, two points in the other
    x = torch.zeros(2, 2, 64, 48)
    x[:, 0] = (torch.rand(2, 64, 48) > 0.3).float()
    x[:, 1, 5, 7] = 1.0
    x[:, 1, 50, 40] = 1.0
    with torch.inference_mode():
        ref = g.forward_logits(x)
    assert g.merge_stem() is False  # BatchNorm still there: nothing merged
    assert g.stem is None
    fold = fold_for_inference(g)
    assert fold.stem_merged and fold.bn_folded > 0
    assert isinstance(g.stem[0], nn.Conv2d) and g.stem[0].in_channels == 2
    with torch.inference_mode():
        out = g.forward_logits(x)
        out_cl = g.to(memory_format=torch.channels_last).forward_logits(
            x.to(memory_format=torch.channels_last)
        )
    tol = 1e-4 * (1.0 + ref.abs().max().item())
    assert (ref - out).abs().max().item() < tol
    assert (ref - out_cl).abs().max().item() < tol


def test_merged_stem_is_used_up_to_its_size() -> None:
    """Small inputs run the merged convolution, larger ones the original branches."""
    g = LWNet(LWNetConfig(head_channels=8)).eval()
    fold_for_inference(g)
    for branch in g.fusion.branches:
        branch[0].weight.data.fill_(float("nan"))
    g.task[0][0].weight.data.fill_(float("nan"))
    side = 16 * math.ceil(math.sqrt(STEM_MAX_PIXELS) / 16)  # the first size above the limit
    with torch.inference_mode():
        assert torch.isfinite(g(torch.rand(1, 2, 32, 32))).all()
        assert torch.isfinite(g(torch.rand(1, 2, 128, 128))).all()
        assert torch.isnan(g(torch.rand(1, 2, side, side))).all()
        assert torch.isnan(g(torch.rand(2, 2, 128, 128))).all()


def test_training_mode_is_refused() -> None:
    g = GENERATORS["lwnet"](**SMALL["lwnet"]).train()
    with pytest.raises(ValueError, match="eval mode"):
        fuse_batchnorm(g)
    assert count_batchnorm(g) > 0


def test_only_conv_then_batchnorm_is_folded() -> None:
    seq = nn.Sequential(nn.BatchNorm2d(3), nn.Conv2d(3, 4, 1), nn.ReLU(), nn.BatchNorm2d(4))
    assert fuse_batchnorm(seq.eval()) == 0
    assert count_batchnorm(seq) == 2


@pytest.mark.slow
def test_fold_benchmark_writes_a_result(tmp_path, monkeypatch) -> None:
    import json

    from benchmarks.studies import bn_fold_speed

    # its sizes, 128 and 256, cost the full-width UNet seconds a call on one thread; two
    # smaller sides go through the same code (the shipped model's merged stem at both)
    monkeypatch.setattr(bn_fold_speed, "SIZES", (32, 64))
    out = tmp_path / "fold.json"
    argv = ["--rounds", "1", "--calls", "1", "--unet-calls", "1", "--warmup", "0"]
    assert bn_fold_speed.main([*argv, "--threads", "1", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["models"]["shipped"]["variants"] == ["bn", "full", "plain"]
    assert res["models"]["unet"]["variants"] == ["bn", "plain"]
    for label in ("shipped", "unet"):
        entry = res["models"][label]
        assert entry["bn_folded"] > 0
        assert {k for k in entry if k.isdigit()} == {"32", "64"}
        for size in ("32", "64"):
            for v in entry["variants"]:
                assert entry[size][f"{v}_ms"] > 0
            for v in set(entry["variants"]) - {"plain"}:
                assert entry[size][f"{v}_max_abs_difference"] < 1e-3


@pytest.mark.parametrize(
    "argv",
    [
        ["--rounds", "0"],
        ["--unet-calls", "0"],
        ["--checkpoint", "/nonexistent/x.pt"],
        ["--out", "/no/dir/x.json"],
    ],
)
def test_fold_benchmark_bad_input(argv, tmp_path, capsys) -> None:
    from benchmarks.studies import bn_fold_speed

    assert bn_fold_speed.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bn_fold_speed: ") and "\n" not in err
