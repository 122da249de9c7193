"""Multi-scale training (``lwplan-train --multiscale``): the rescaled batch and the option."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from nets.checkpoint import load_checkpoint
from nets.encoding import draw_points, encode_task
from nets.training import train
from nets.training.multiscale import parse_sides, rescale_batch, scaled_shape
from nets.training.synthetic import make_synthetic_dataset
from tests.conftest import one_line_error, train_argv

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _scene(size: int = 64) -> tuple[np.ndarray, np.ndarray, tuple, tuple]:
    """A map with a 4-cell wall (gap at the bottom) and a 3-cell path band around it."""
    free = np.ones((size, size), np.uint8)
    free[: size * 3 // 4, size // 2 - 2 : size // 2 + 2] = 0
    mask = np.zeros_like(free)
    r = size * 7 // 8
    mask[r - 1 : r + 2, 8 : size - 8] = 1  # horizontal band, 3 cells
    mask[10 : r + 2, 7:10] = 1  # vertical bands, 3 cells
    mask[10 : r + 2, size - 10 : size - 7] = 1
    start, goal = (8.5, 10.5), (size - 8.5, 10.5)
    return free, mask, start, goal


def _batch(size: int = 64):
    free, mask, start, goal = _scene(size)
    x = torch.from_numpy(encode_task(free, start, goal))[None]
    y = torch.from_numpy(mask.astype(np.float32))[None, None]
    return x, y, torch.tensor([start], dtype=torch.float32), torch.tensor([goal])


def test_parse_sides_and_shape() -> None:
    assert parse_sides("64, 96,256") == (64, 96, 256)
    for bad in ("", "64,x", "100", "8", "2048", "-16"):
        with pytest.raises(ValueError):
            parse_sides(bad)
    assert scaled_shape((128, 128), 192) == (192, 192)
    assert scaled_shape((128, 64), 256) == (256, 128)  # aspect kept
    assert scaled_shape((128, 32), 64) == (64, 16)  # never below one multiple of 16


@pytest.mark.parametrize("side", [32, 96, 128, 256])
def test_rescaled_batch_matches_an_encoding_at_that_size(side: int) -> None:
    x, y, s, g = _batch(64)
    x2, y2 = rescale_batch(x, y, s, g, side, point_radius=2.0)
    assert x2.shape == (1, 2, side, side) and y2.shape == (1, 1, side, side)
    f = side / 64
    # the discs are drawn again at the new size with the same radius in cells, not resampled
    want = draw_points((side, side), [(8.5 * f, 10.5 * f), ((64 - 8.5) * f, 10.5 * f)], 2.0)
    assert np.array_equal(x2[0, 1].numpy(), want)
    # the wall keeps its place and its share of the map; the target only covers free cells
    free2 = x2[0, 0].numpy()
    assert abs((1 - free2).mean() - (1 - x[0, 0].numpy()).mean()) < 0.02
    assert free2[int(10 * f), int(32 * f)] == 0 and free2[int(60 * f), int(32 * f)] == 1
    assert not (y2[0, 0].numpy() * (1 - free2)).any()
    # the path bands stay about the generator's 3 cells wide at any size
    across = y2[0, 0, int(30 * f), : side // 2].numpy()  # the left vertical band
    assert 2 <= across.sum() <= 5, across.sum()
    down = y2[0, 0, :, side // 4].numpy()  # the horizontal band
    assert 2 <= down.sum() <= 5, down.sum()


def test_same_shape_is_the_batch_itself() -> None:
    x, y, s, g = _batch(64)
    x2, y2 = rescale_batch(x, y, s, g, 64, point_radius=2.0)
    assert x2 is x and y2 is y


def test_single_channel_input_is_refused() -> None:
    x, y, s, g = _batch(64)
    with pytest.raises(ValueError, match="dual"):
        rescale_batch(x[:, :1], y, s, g, 128, point_radius=2.0)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_synthetic_dataset(
        tmp_path_factory.mktemp("data") / "ds", n_train=24, n_test=4, size=32, shard_size=8
    )


def _args(data: Path, out: Path, *extra: str) -> list[str]:
    return train_argv(data, out, "--lambda-gan", "0", "--epochs", "1", "--seed", "3", *extra)


@pytest.mark.slow
def test_multiscale_training_runs_records_and_changes_the_weights(
    dataset: Path, tmp_path: Path
) -> None:
    assert train.main(_args(dataset, tmp_path / "plain")) == 0
    ms = ["--multiscale", "1", "--multiscale-sides", "16,48,64"]
    assert train.main(_args(dataset, tmp_path / "ms", *ms)) == 0
    assert train.main(_args(dataset, tmp_path / "ms2", *ms)) == 0
    cfg = json.loads((tmp_path / "ms" / "config.json").read_text())
    assert cfg["multiscale"] == 1.0 and cfg["multiscale_sides"] == [16, 48, 64]
    assert json.loads((tmp_path / "plain" / "config.json").read_text())["multiscale"] == 0.0

    def weights(run: str) -> dict:
        return load_checkpoint(tmp_path / run / "last.pt")["state_dict"]

    plain, ms_a, ms_b = weights("plain"), weights("ms"), weights("ms2")
    assert all(torch.equal(ms_a[k], ms_b[k]) for k in ms_a)  # seeded: reproducible
    assert not all(torch.equal(plain[k], ms_a[k]) for k in plain)  # the batches did change


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--multiscale", "1.5"], "--multiscale must be in [0, 1]"),
        (["--multiscale-sides", "64,100"], "multiple of 16"),
    ],
)
def test_bad_multiscale_options(dataset, tmp_path, capsys, extra, needle) -> None:
    assert train.main(_args(dataset, tmp_path / "bad", *extra)) == 2
    assert needle in one_line_error(capsys)
    assert not (tmp_path / "bad").exists()
