"""Model versions: the checkpoint's ``model_version``, the ONNX metadata and what runs report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from onnx import TensorProto, helper

import lwplan_ompl as L
from lwplan_ompl import backends
from lwplan_ompl.cli import main as lwplan_main
from nets import onnx_format
from nets.checkpoint import CheckpointError, load_checkpoint, load_generator, save_checkpoint
from nets.models import build_generator
from nets.training import train
from tests.conftest import one_line_error, train_argv

DEMO = str(Path(L.__path__[0]) / "data" / "maps" / "demo_rooms.png")
TASK = ((10.0, 10.0), (118.0, 118.0))


def _meta(path: Path) -> dict[str, str]:
    return {p.key: p.value for p in onnx.load(str(path)).metadata_props}


def _onnx_model(path: Path, version: str | None) -> Path:
    """A stand-in lwplan ONNX network (the per-cell maximum of its two input channels) whose
    metadata says ``version``; exporting a real one takes most of a minute."""
    c = onnx_format.channels_of("dual")
    x = helper.make_tensor_value_info(onnx_format.INPUT_NAME, TensorProto.FLOAT, [1, c, "h", "w"])
    y = helper.make_tensor_value_info(onnx_format.OUTPUT_NAME, TensorProto.FLOAT, [1, 1, "h", "w"])
    axes = helper.make_tensor("axes", TensorProto.INT64, [1], [1])
    node = helper.make_node(
        "ReduceMax", [onnx_format.INPUT_NAME, "axes"], [onnx_format.OUTPUT_NAME], keepdims=1
    )
    graph = helper.make_graph([node], "g", [x], [y], initializer=[axes])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 9
    props = {onnx_format.META_KIND: onnx_format.KIND, onnx_format.META_INPUT_KIND: "dual"}
    if version is not None:
        props[onnx_format.META_MODEL_VERSION] = version
    helper.set_model_props(model, props)
    onnx.save(model, str(path))
    return path


def _tiny_generator():
    """The smallest lwnet there is (a few thousand parameters), for checkpoint round trips."""
    cfg = {
        "fusion_channels": 2,
        "dilations": [1, 2],
        "task_channels": [2, 2, 2, 2],
        "encoder_channels": [4, 4, 4, 4],
        "encoder_blocks": [1, 1, 1, 1],
        "decoder_channels": [4, 4, 4, 4],
        "head_channels": 2,
    }
    return build_generator({"model_name": "lwnet", "model_config": cfg})


@pytest.mark.parametrize("backend", ["onnx", "torch"])
def test_shipped_model_is_version_1_0(backend: str) -> None:
    grid = L.load_map(DEMO)
    gm = L.GuidanceMap.from_model(grid, *TASK, backend=backend)
    assert (gm.info.backend, gm.info.model_version) == (backend, "1.0")
    # the repair keeps it (dataclasses.replace), and so does the map the planner used
    assert gm.connected(*TASK).info.model_version == "1.0"


def test_shipped_files_carry_the_version_and_onnx_is_still_preferred() -> None:
    assert load_checkpoint(backends.DEFAULT_MODEL)["model_version"] == "1.0"
    meta = _meta(backends.DEFAULT_ONNX)
    assert meta[onnx_format.META_MODEL_VERSION] == "1.0"
    assert meta[onnx_format.META_SOURCE_SHA256] == onnx_format.file_sha256(backends.DEFAULT_MODEL)
    assert backends.resolve(backends.DEFAULT_MODEL, "auto", "cpu")[0] == "onnx"


@pytest.mark.slow
def test_plan_names_the_model_version(capsys) -> None:
    argv = ["plan", DEMO, "--start", "10", "10", "--goal", "118", "118", "--time", "0.5"]
    lwplan_main([*argv, "--infer-first", "--json"])
    assert json.loads(capsys.readouterr().out)["guidance_model_version"] == "1.0"
    lwplan_main([*argv, "--infer-first"])
    assert "(model 1.0)" in capsys.readouterr().out
    lwplan_main([*argv, "--no-guidance", "--json"])
    assert json.loads(capsys.readouterr().out)["guidance_model_version"] is None


def test_checkpoint_without_the_key_loads_unversioned(tmp_path: Path) -> None:
    old = tmp_path / "old.pt"
    save_checkpoint(old, _tiny_generator())
    assert "model_version" not in load_checkpoint(old)  # as files written before versions
    assert load_generator(old)[1]["model_version"] == ""
    grid = L.load_map(DEMO)
    gm = L.GuidanceMap.from_model(grid, *TASK, checkpoint=old, backend="torch", repair=False)
    assert gm.info.model_version == ""
    new = tmp_path / "new.pt"
    save_checkpoint(new, _tiny_generator(), model_version="2.1-rc1")
    assert load_generator(new)[1]["model_version"] == "2.1-rc1"


@pytest.mark.parametrize("bad", [1.0, "1 0", "x" * 33, "1.0\nrm"])
def test_bad_versions_are_one_line_checkpoint_errors(tmp_path: Path, bad) -> None:
    with pytest.raises(CheckpointError, match="model_version") as exc:
        save_checkpoint(tmp_path / "x.pt", _tiny_generator(), model_version=bad)
    assert "\n" not in str(exc.value) and not (tmp_path / "x.pt").exists()
    # a file whose stored value is bad is refused when loaded, in one line naming it
    path = tmp_path / "stored.pt"
    save_checkpoint(path, _tiny_generator())
    data = torch.load(path, weights_only=True)
    data["model_version"] = bad
    torch.save(data, path)
    with pytest.raises(CheckpointError, match=r"stored\.pt: model_version") as exc:
        load_checkpoint(path)
    assert "\n" not in str(exc.value)


@pytest.mark.slow
def test_training_records_the_version(tiny_dataset: Path, tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    argv = train_argv(tiny_dataset, run, "--epochs", "1", "--max-train", "8", "--max-val", "4")
    assert train.main([*argv, "--model-version", "0.1"]) == 0
    for name in ("best.pt", "last.pt"):
        assert load_checkpoint(run / name)["model_version"] == "0.1"
    assert json.loads((run / "config.json").read_text())["model_version"] == "0.1"
    grid = L.load_map(DEMO)
    gm = L.GuidanceMap.from_model(grid, *TASK, checkpoint=run / "best.pt", repair=False)
    assert (gm.info.backend, gm.info.model_version) == ("torch", "0.1")
    # another label on the same run is another configuration
    capsys.readouterr()
    assert train.main([*argv, "--model-version", "0.2"]) == 2
    assert "model_version" in one_line_error(capsys)


@pytest.mark.parametrize("version, expected", [("0.4", "0.4"), (None, "")])
def test_onnx_backend_reads_the_metadata(tmp_path: Path, version, expected: str) -> None:
    path = _onnx_model(tmp_path / f"m{version}.onnx", version)
    assert backends.load_runner(path, backend="onnx").model_version == expected
    grid = L.load_map(DEMO)
    gm = L.GuidanceMap.from_model(grid, *TASK, checkpoint=path, repair=False)
    assert (gm.info.backend, gm.info.model_version) == ("onnx", expected)
    assert np.isfinite(gm.prob).all()


def test_onnx_with_a_bad_version_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    path = _onnx_model(tmp_path / "bad.onnx", "1.0 beta")
    argv = ["plan", DEMO, "--start", "10", "10", "--goal", "118", "118", "--time", "0.5"]
    assert lwplan_main([*argv, "--model", str(path)]) == 2
    line = one_line_error(capsys)
    assert onnx_format.META_MODEL_VERSION in line and "may hold only" in line


@pytest.mark.parametrize(
    "value, needle",
    [("", "must not be empty"), ("1 0", "may hold only"), ("v" * 40, "at most 32")],
)
def test_bad_model_version_option_is_one_line_exit_2(
    tiny_dataset: Path, tmp_path: Path, capsys, value: str, needle: str
) -> None:
    run = tmp_path / "run"
    assert train.main(train_argv(tiny_dataset, run, "--model-version", value)) == 2
    line = one_line_error(capsys)
    assert "--model-version" in line and needle in line
    assert not run.exists()
