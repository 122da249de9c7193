"""Checkpoints: round trip, weights-only safety, corrupt and mismatched files."""

from __future__ import annotations

import os
import pickle

import pytest
import torch

from nets.checkpoint import CheckpointError, load_checkpoint, load_generator, save_checkpoint
from nets.training.factory import define_G

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("name", ["lwnet", "unet"])
def test_round_trip_same_outputs(tmp_path, name: str) -> None:
    torch.manual_seed(0)
    cfg = {"base_channels": 4} if name == "unet" else {"head_channels": 8}
    g = define_G(name, **cfg)
    # Make BatchNorm statistics non-trivial, then compare eval outputs.
    g.train()
    g(torch.rand(4, g.in_channels, 32, 32))
    g.eval()
    x = torch.rand(2, g.in_channels, 32, 32)
    with torch.no_grad():
        ref = g(x)
    path = save_checkpoint(
        tmp_path / "g.pt",
        g,
        train_config={"lr_g": 0.005},
        metrics={"miou": 0.25},
        epoch=7,
        extra={"note": [1, 2]},
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.pt"]  # no temp file left
    model, info = load_generator(path)
    assert not model.training
    assert info["model_name"] == name and info["epoch"] == 7
    assert info["metrics"] == {"miou": 0.25} and info["train_config"] == {"lr_g": 0.005}
    assert info["input_kind"] == g.input_kind
    assert "state_dict" not in info
    with torch.no_grad():
        assert torch.allclose(model(x), ref, atol=1e-5)  # channels-last: rounding only
        exact, exact_info = load_generator(path, channels_last=False, fuse_bn=False)
        assert torch.equal(exact(x), ref)
    assert info["bn_folded"] > 0 and exact_info["bn_folded"] == 0
    assert info["stem_merged"] is (name == "lwnet") and exact_info["stem_merged"] is False
    assert load_checkpoint(path)["extra"] == {"note": [1, 2]}


class _Payload:
    """Unpickling this would create a marker file."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("writer", ["torch", "pickle"])
def test_code_running_pickle_is_refused(tmp_path, writer: str) -> None:
    marker = tmp_path / "PWNED"
    path = tmp_path / "evil.pt"
    obj = {"kind": "lwplan-nets-checkpoint", "x": _Payload(str(marker))}
    if writer == "torch":
        torch.save(obj, path)
    else:
        with open(path, "wb") as fh:
            pickle.dump(obj, fh)
    with pytest.raises(CheckpointError) as err:
        load_generator(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)
    assert not marker.exists()


def test_corrupt_truncated_wrong_format(tmp_path) -> None:
    good = save_checkpoint(tmp_path / "good.pt", define_G("lwnet"))
    raw = good.read_bytes()
    cases = {
        "trunc.pt": raw[: len(raw) // 2],
        "garbage.pt": b"not a checkpoint at all" * 10,
        "empty.pt": b"",
    }
    for fname, data in cases.items():
        (tmp_path / fname).write_bytes(data)
    torch.save({"state_dict": {}}, tmp_path / "foreign.pt")
    torch.save([1, 2, 3], tmp_path / "list.pt")
    for fname in [*cases, "foreign.pt", "list.pt", "missing.pt"]:
        path = tmp_path / fname
        with pytest.raises(CheckpointError) as err:
            load_generator(path)
        msg = str(err.value)
        assert str(path) in msg and "\n" not in msg, msg


def test_architecture_mismatch(tmp_path) -> None:
    path = save_checkpoint(tmp_path / "g.pt", define_G("lwnet"))
    data = torch.load(path, weights_only=True)
    data["model_config"]["head_channels"] = 8
    torch.save(data, tmp_path / "mismatch.pt")
    with pytest.raises(CheckpointError, match="do not match the lwnet architecture"):
        load_generator(tmp_path / "mismatch.pt")
    data["model_name"] = "unet"
    data["model_config"] = {"base_channels": 4}
    torch.save(data, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="unet architecture"):
        load_generator(tmp_path / "other.pt")
    data["model_config"] = {"nonsense": 1}
    torch.save(data, tmp_path / "badcfg.pt")
    with pytest.raises(CheckpointError, match="bad model description"):
        load_generator(tmp_path / "badcfg.pt")
    data["format_version"] = 42
    torch.save(data, tmp_path / "future.pt")
    with pytest.raises(CheckpointError, match="format_version"):
        load_generator(tmp_path / "future.pt")


@pytest.mark.slow
def test_load_generator_imports_no_training_code() -> None:
    # (tqdm is not checked: ``import torch`` itself imports it.)
    import subprocess
    import sys

    code = (
        "import sys, nets.checkpoint as c; "
        "bad = [m for m in ('matplotlib', 'nets.training.train', 'nets.training.evaluate', 'nets.training.losses', "
        "'nets.training.metrics', 'cv2', 'ompl', 'lwplan_ompl') "
        "if m in sys.modules]; print(bad)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=os.path.dirname(os.path.dirname(__file__)),
    )
    assert out.stdout.strip() == "[]"
