"""Test-time augmentation (nets.tta, predict_guidance(tta=True), lwplan-eval-net --tta)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nets.tta import D8, SHAPE_KEEPING, forward_view, inverse_view, predict_tta, views_for


@pytest.mark.parametrize("view", D8)
def test_every_view_is_undone_and_distinct(view):
    a = np.arange(2 * 3 * 6 * 6, dtype=np.float32).reshape(2, 3, 6, 6)
    seen = forward_view(a, view)
    assert np.array_equal(inverse_view(seen, view), a)
    others = [forward_view(a, v) for v in D8 if v != view]
    assert not any(np.array_equal(seen, o) for o in others)  # eight different views


def test_non_square_inputs_get_the_four_shape_keeping_views():
    assert views_for((16, 16)) == D8 and len(set(D8)) == 8
    assert views_for((16, 32)) == SHAPE_KEEPING
    a = np.zeros((1, 2, 16, 32), np.float32)
    assert all(forward_view(a, v).shape == a.shape for v in SHAPE_KEEPING)


def test_an_equivariant_network_is_unchanged_and_the_views_go_in_one_batch():
    rng = np.random.default_rng(0)
    x = rng.random((3, 2, 8, 8)).astype(np.float32)
    calls = []

    def pointwise(batch):  # commutes with every view
        calls.append(batch.shape)
        return 1.0 / (1.0 + np.exp(-(batch[:, :1] - 0.5 * batch[:, 1:2])))

    out = predict_tta(pointwise, x)
    assert calls == [(24, 2, 8, 8)]
    np.testing.assert_allclose(out, pointwise(x), rtol=1e-6)


def test_a_network_that_is_not_equivariant_gets_the_mean_of_its_views():
    x = np.zeros((1, 1, 4, 4), np.float32)
    ramp = np.arange(4, dtype=np.float32)[None, None, None, :].repeat(4, axis=2)

    def biased(batch):  # the same column ramp whatever the input: not equivariant
        return np.broadcast_to(ramp, batch[:, :1].shape).copy()

    out = predict_tta(biased, x)
    want = np.mean([inverse_view(ramp, v) for v in D8], axis=0)
    np.testing.assert_allclose(out, want, rtol=1e-6)
    assert np.allclose(out, out.mean())  # the eight turned ramps average out flat
    assert not np.allclose(biased(x), out)


def test_guidance_with_tta_uses_eight_views_and_differs():
    import lwplan_ompl as L

    free = np.ones((64, 64), bool)
    free[16:48, 30:34] = False
    grid = L.OccupancyGrid(free)
    s, g = (4.5, 32.5), (60.5, 30.5)
    plain = L.GuidanceMap.from_model(grid, s, g, repair=False)
    tta = L.GuidanceMap.from_model(grid, s, g, repair=False, tta=True)
    assert plain.info.views == 1 and tta.info.views == 8
    assert tta.prob.shape == plain.prob.shape
    assert tta.prob.min() >= 0.0 and tta.prob.max() <= 1.0
    assert not np.allclose(tta.prob, plain.prob)
    assert np.corrcoef(tta.prob.ravel(), plain.prob.ravel())[0, 1] > 0.8  # the same map, steadier
    wide = L.OccupancyGrid(np.ones((32, 64), bool))
    native = L.GuidanceMap.from_model(wide, (2.5, 16.5), (60.5, 16.5), native=True, tta=True)
    assert native.info.views == 4 and native.info.input_shape == (32, 64)


@pytest.mark.slow
def test_eval_net_tta_scores_the_mean_map_and_times_a_batch_of_eight(tmp_path: Path, capsys):
    import nets.training.evaluate as evaluate
    from nets.checkpoint import save_checkpoint
    from nets.training.factory import define_G
    from nets.training.synthetic import make_synthetic_dataset

    data = make_synthetic_dataset(tmp_path / "ds", n_train=4, n_test=4, size=32, shard_size=4)
    ckpt = save_checkpoint(tmp_path / "g.pt", define_G("lwnet"), epoch=1)
    # a narrow UNet baseline: the default one (31 M parameters) is timed and counted at 128
    # and 256 cells in each run, most of the test's time
    unet = save_checkpoint(tmp_path / "unet.pt", define_G("unet", base_channels=4), epoch=1)
    base = [str(ckpt), "--data", str(data), "--json", "--repeats", "1", "--warmup", "0"]
    base += ["--threads", "1", "--baseline", str(unet)]
    results = {}
    for flag in ([], ["--tta"]):
        assert evaluate.main([*base, *flag]) == 0
        results[bool(flag)] = json.loads(capsys.readouterr().out)
    assert results[False]["views"] == 1 and results[True]["views"] == 8
    assert results[True]["tta"] is True and results[False]["tta"] is False
    assert results[True]["baseline"]["views"] == 1  # the baseline stays at batch 1
    assert results[True]["baseline"]["model_config"]["base_channels"] == 4
    for r in results.values():
        assert 0.0 <= r["miou"] <= 1.0 and r["n"] == 4
