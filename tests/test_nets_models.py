"""Generators, discriminator, factories, FLOP budget and the input encoding."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nets.encoding import POINT_VALUE, draw_points, encode_single_image, encode_task
from nets.models import LWNetConfig, to_model_input
from nets.models.lwnet import channel_shuffle
from nets.training.factory import GENERATORS, build_generator, define_D, define_G, generator_spec
from nets.training.flops import count_flops, count_params, model_cost

PAPER_PARAMS = 4.42e6
PAPER_GFLOPS = 3.22


@pytest.fixture(autouse=True)
def _seed_one_thread():
    """Seed, and use one torch thread: far faster than two when the CPU is shared."""
    torch.manual_seed(0)
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


@pytest.mark.parametrize("name", ["lwnet", "unet"])
def test_generator_shape_range_backward(name: str) -> None:
    g = define_G(name)
    assert g.input_kind in ("dual", "single")
    assert g.in_channels == (2 if g.input_kind == "dual" else 1)
    x = torch.rand(2, g.in_channels, 32, 32)
    y = g(x)
    assert y.shape == (2, 1, 32, 32)
    assert torch.isfinite(y).all()
    assert float(y.detach().min()) >= 0.0 and float(y.detach().max()) <= 1.0
    y.mean().backward()
    grads = [p.grad for p in g.parameters() if p.requires_grad]
    assert all(gr is not None and torch.isfinite(gr).all() for gr in grads)
    assert any(float(gr.abs().sum()) > 0 for gr in grads)


@pytest.mark.parametrize("size", [128, 256])
def test_lwnet_sizes(size: int) -> None:
    g = define_G("lwnet").eval()
    with torch.inference_mode():
        y = g(torch.rand(1, 2, size, size))
    assert y.shape == (1, 1, size, size)


def test_lwnet_rejects_bad_input() -> None:
    g = define_G("lwnet")
    with pytest.raises(ValueError, match="divisible by 16"):
        g(torch.rand(1, 2, 40, 40))
    with pytest.raises(ValueError, match="2, H, W"):
        g(torch.rand(1, 1, 32, 32))


def test_lwnet_budget() -> None:
    g = define_G("lwnet")
    cost = model_cost(g, 128)
    assert cost["params"] <= PAPER_PARAMS
    # gflops counts 2 FLOPs per multiply-add, the stricter reading of the paper's 3.22.
    assert cost["gflops"] <= PAPER_GFLOPS
    assert cost["gmacs"] == pytest.approx(cost["gflops"] / 2)


def test_flop_counter_convention() -> None:
    conv = torch.nn.Conv2d(3, 8, 3, padding=1, bias=False)
    flops = count_flops(conv, (1, 3, 10, 10))
    assert flops["flops"] == 2 * 8 * 3 * 9 * 100
    dw = torch.nn.Conv2d(8, 8, 3, padding=1, groups=8, bias=False)
    assert count_flops(dw, (1, 8, 10, 10))["flops"] == 2 * 8 * 9 * 100
    assert count_params(conv) == 8 * 3 * 9


def test_unet_is_much_bigger_than_lwnet() -> None:
    lw, un = define_G("lwnet"), define_G("unet")
    assert count_params(un) > 10 * count_params(lw)


def test_factory_round_trip_and_errors() -> None:
    assert set(GENERATORS) == {"lwnet", "unet", "resunet", "nestunet", "fastfcn"}
    g = define_G("lwnet", head_channels=8)
    spec = generator_spec(g)
    assert spec["model_name"] == "lwnet" and spec["model_config"]["head_channels"] == 8
    g2 = build_generator(spec)
    assert g2.config == g.config
    assert LWNetConfig.from_dict(g.config.to_dict()) == g.config
    with pytest.raises(ValueError, match="unknown generator"):
        define_G("resnet")
    with pytest.raises(ValueError, match="unknown LWNet config"):
        define_G("lwnet", widths=3)
    with pytest.raises(ValueError):
        define_G("unet", depth=1)


def test_discriminator_patch_logits() -> None:
    d = define_D()
    out = d(torch.rand(2, 3, 64, 64))
    assert out.shape == (2, 1, 4, 4)
    out.mean().backward()
    with pytest.raises(ValueError):
        d(torch.rand(2, 2, 64, 64))


def test_channel_shuffle_keeps_layout() -> None:
    x = torch.arange(2 * 8 * 3 * 3, dtype=torch.float32).view(2, 8, 3, 3)
    ref = channel_shuffle(x)
    assert torch.equal(ref[:, 1], x[:, 4]) and torch.equal(ref[:, 2], x[:, 1])
    cl = channel_shuffle(x.contiguous(memory_format=torch.channels_last))
    assert torch.equal(cl, ref)
    assert cl.is_contiguous(memory_format=torch.channels_last)


def test_channels_last_same_output() -> None:
    g = define_G("lwnet").eval()
    x = torch.rand(1, 2, 32, 32)
    with torch.inference_mode():
        a = g(x)
        b = g.to(memory_format=torch.channels_last)(x.contiguous(memory_format=torch.channels_last))
    assert torch.allclose(a, b, atol=1e-5)


def test_encode_task_channels_and_discs() -> None:
    free = np.ones((16, 20), dtype=np.uint8)
    free[0, 0] = 0
    enc = encode_task(free, (10.5, 8.5), (2.5, 3.5), point_radius=2.0)
    assert enc.shape == (2, 16, 20) and enc.dtype == np.float32
    assert enc[0, 0, 0] == 0 and enc[0, 5, 5] == 1
    # x = column, y = row: the start disc is centred on cell (row 8, col 10).
    assert enc[1, 8, 10] == 1 and enc[1, 8, 12] == 1 and enc[1, 8, 13] == 0
    assert enc[1, 10, 10] == 1 and enc[1, 11, 10] == 0
    # A radius-2 disc around a cell centre covers 13 cells; two disjoint discs.
    assert enc[1].sum() == 26


def test_draw_points_small_radius_and_outside() -> None:
    p = draw_points((5, 5), [(2.9, 1.1)], point_radius=0.1)
    assert p.sum() == 1 and p[1, 2] == 1
    q = draw_points((5, 5), [(-10.0, -10.0)], point_radius=2.0)
    assert q.sum() == 0


def test_single_image_encoding() -> None:
    free = np.zeros((8, 8), dtype=bool)
    free[:, 4:] = True
    img = encode_single_image(free, (6.5, 1.5), (1.5, 6.5), point_radius=0.5)
    assert img.shape == (1, 8, 8)
    assert img[0, 1, 6] == POINT_VALUE and img[0, 6, 1] == POINT_VALUE
    assert img[0, 0, 0] == 0 and img[0, 0, 7] == 1
    dual = torch.from_numpy(encode_task(free, (6.5, 1.5), (1.5, 6.5), 0.5))[None]
    assert torch.equal(to_model_input(dual, "single")[0], torch.from_numpy(img))
    assert to_model_input(dual, "dual") is dual
