"""BatchNorm folding for inference: same outputs, no BatchNorm left, refused in training mode."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from nets.models import GENERATORS
from nets.models.fuse import count_batchnorm, fuse_batchnorm

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SMALL = {"lwnet": {"head_channels": 8}, "unet": {"base_channels": 4}}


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


def test_training_mode_is_refused() -> None:
    g = GENERATORS["lwnet"](**SMALL["lwnet"]).train()
    with pytest.raises(ValueError, match="eval mode"):
        fuse_batchnorm(g)
    assert count_batchnorm(g) > 0


def test_only_conv_then_batchnorm_is_folded() -> None:
    seq = nn.Sequential(nn.BatchNorm2d(3), nn.Conv2d(3, 4, 1), nn.ReLU(), nn.BatchNorm2d(4))
    assert fuse_batchnorm(seq.eval()) == 0
    assert count_batchnorm(seq) == 2


def test_fold_benchmark_writes_a_result(tmp_path) -> None:
    import json

    from benchmarks import bn_fold_speed

    out = tmp_path / "fold.json"
    argv = ["--rounds", "1", "--calls", "1", "--warmup", "0", "--threads", "1", "--out", str(out)]
    assert bn_fold_speed.main(argv) == 0
    res = json.loads(out.read_text())
    for label in ("shipped", "unet"):
        entry = res["models"][label]
        assert entry["bn_folded"] > 0
        for size in ("128", "256"):
            assert entry[size]["plain_ms"] > 0 and entry[size]["folded_ms"] > 0
            assert entry[size]["max_abs_difference"] < 1e-3


@pytest.mark.parametrize(
    "argv", [["--rounds", "0"], ["--checkpoint", "/nonexistent/x.pt"], ["--out", "/no/dir/x.json"]]
)
def test_fold_benchmark_bad_input(argv, tmp_path, capsys) -> None:
    from benchmarks import bn_fold_speed

    assert bn_fold_speed.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bn_fold_speed: ") and "\n" not in err
