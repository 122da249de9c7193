"""The guidance network through ONNX Runtime: shipped model, backends, no-PyTorch runtime."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

import lwplan_ompl as L
from lwplan_ompl import backends
from lwplan_ompl.cli import main as lwplan_main
from nets import onnx_format
from nets.export import check_tasks
from nets.resize import prepare_input

DEMO = str(Path(L.__path__[0]) / "data" / "maps" / "demo_rooms.png")
PLAN = ["plan", DEMO, "--start", "10", "10", "--goal", "118", "118", "--time", "1", "--json"]


def _subprocess(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300
    )


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_shipped_onnx_is_an_export_of_the_shipped_checkpoint() -> None:
    meta = {p.key: p.value for p in onnx.load(str(backends.DEFAULT_ONNX)).metadata_props}
    assert (
        meta[onnx_format.META_KIND] == onnx_format.KIND
        and meta[onnx_format.META_INPUT_KIND] == "dual"
    )
    assert meta[onnx_format.META_SOURCE_SHA256] == onnx_format.file_sha256(backends.DEFAULT_MODEL)
    onx = backends.load_runner(backend="onnx")
    pt = backends.load_runner(backend="torch")
    assert (onx.backend, pt.backend) == ("onnx", "torch")
    # random tasks (not the exporter's own check tasks) at several sizes, square and not
    for x in check_tasks("dual", seed=7) + [
        prepare_input(np.ones((40, 200)), (3, 3), (190, 30), 256).x
    ]:
        a, b = onx.run(x), pt.run(x)
        assert a.shape == b.shape == (1, 1, *x.shape[2:])
        # float32 rounding of either backend (benchmarks/results/onnx_speed_model0.5.json)
        assert np.abs(a - b).max() <= 5e-4
        assert ((a >= 0.1) == (b >= 0.1)).mean() >= 0.999


def test_backends_give_the_same_guidance_and_record_themselves() -> None:
    grid = L.load_map(DEMO)
    maps = {
        # the raw maps: the route band of the repair may follow either of two equal routes
        b: L.GuidanceMap.from_model(grid, (10.0, 10.0), (118.0, 118.0), backend=b, repair=False)
        for b in ("auto", "onnx", "torch")
    }
    assert maps["auto"].info.backend == "onnx" and maps["auto"].info.source == "model:default.onnx"
    assert maps["torch"].info.backend == "torch" and maps["torch"].info.source == "model:default.pt"
    assert np.abs(maps["onnx"].prob - maps["torch"].prob).max() <= 5e-4
    assert np.array_equal(maps["onnx"].support, maps["auto"].support)
    assert L.GuidanceMap.from_array(grid.free.astype(np.float32), grid).info.backend == ""
    with pytest.raises(L.LwplanError, match="unknown backend"):
        L.GuidanceMap.from_model(grid, (10.0, 10.0), (118.0, 118.0), backend="tflite")


def test_runtime_imports_no_extras_and_onnx_backend_no_torch() -> None:
    proc = _subprocess(
        f"""
        import sys
        import lwplan_ompl as L
        import lwplan_ompl.cli
        import lwplan_ompl.model
        extras = ("torch", "matplotlib", "scipy", "dask", "tqdm")  # not runtime dependencies
        print([m for m in extras if m in sys.modules])
        grid = L.load_map({DEMO!r})
        g = L.GuidanceMap.from_model(grid, (10, 10), (118, 118), backend="onnx")
        # (scipy may come with scikit-image, a runtime dependency, once a map is processed)
        heavy = ("torch", "nets.checkpoint", "nets.training.train", "matplotlib", "dask", "tqdm")
        print(g.info.backend, [m for m in heavy if m in sys.modules])
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["[]", "onnx", "[]"]


@pytest.mark.slow
def test_runtime_works_end_to_end_without_torch(tmp_path: Path) -> None:
    """torch blocked: lwplan plan and use_guidance run; the PyTorch tools say so in one line."""
    proc = _subprocess(
        f"""
        import sys
        sys.modules["torch"] = None  # as if PyTorch were not installed
        import json
        import lwplan_ompl as L
        from lwplan_ompl.cli import main
        assert main({PLAN!r}) == 0
        grid = L.load_map({DEMO!r})
        ss = L.make_setup(grid, (10, 10), (118, 118))
        g = L.GuidanceMap.from_model(grid, (10, 10), (118, 118))
        stats = L.use_guidance(ss, g, bias_factor=0.9, seed=0)
        ss.setPlanner(L.make_planner("RRTstar", ss.getSpaceInformation(), guided=True))
        solved = bool(ss.solve(1.0))
        print(json.dumps({{"solved": solved, "guided": int(stats.guided_samples),
                           "backend": g.info.backend}}))
        try:
            L.GuidanceMap.from_model(grid, (10, 10), (118, 118), backend="torch")
        except L.LwplanError as exc:
            print("torch backend:", exc)
        from nets import entry
        for tool in (entry.train, entry.evaluate, entry.export):
            assert tool(["--help"]) == 2
        """
    )
    assert proc.returncode == 0, proc.stderr
    plan, ours, torch_line = proc.stdout.strip().splitlines()
    plan = json.loads(plan)
    assert plan["solved"] and plan["guided_samples"] > 0
    assert plan["guidance"] == "model:default.onnx"
    ours = json.loads(ours)
    assert ours == {"solved": True, "guided": ours["guided"], "backend": "onnx"}
    assert ours["guided"] > 0
    assert "needs PyTorch" in torch_line
    err = proc.stderr.strip().splitlines()
    assert len(err) == 3 and all("PyTorch is not installed" in ln for ln in err), proc.stderr
    assert [ln.split(":")[0] for ln in err] == [
        "lwplan-train",
        "lwplan-eval-net",
        "lwplan-export-onnx",
    ]


def test_dataset_generator_needs_no_torch(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    proc = _subprocess(
        f"""
        import sys
        sys.modules["torch"] = None
        from datagen.cli import main
        sys.exit(main(["--out", {str(out)!r}, "--count", "2", "--size", "48", "--runs", "3",
                       "--quiet", "--workers", "1"]))
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "manifest.json").is_file()


@pytest.mark.slow
def test_missing_onnxruntime() -> None:
    proc = _subprocess(
        f"""
        import sys
        sys.modules["onnxruntime"] = None
        import lwplan_ompl as L
        from lwplan_ompl.cli import main
        grid = L.load_map({DEMO!r})
        g = L.GuidanceMap.from_model(grid, (10, 10), (118, 118))  # auto: falls back to torch
        print(g.info.backend)
        sys.exit(main({PLAN + ["--backend", "onnx"]!r}))
        """
    )
    assert proc.returncode == 2 and proc.stdout.strip() == "torch"
    assert "needs onnxruntime" in _one_line(proc.stderr)


def _foreign_model(path: Path, in_name: str, channels: int, ours: bool) -> Path:
    """A valid ONNX graph (identity) that is not an lwplan network in some respect."""
    x = helper.make_tensor_value_info(in_name, TensorProto.FLOAT, [1, channels, "h", "w"])
    y = helper.make_tensor_value_info(
        onnx_format.OUTPUT_NAME, TensorProto.FLOAT, [1, channels, "h", "w"]
    )
    graph = helper.make_graph(
        [helper.make_node("Identity", [in_name], [onnx_format.OUTPUT_NAME])], "g", [x], [y]
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 9
    if ours:
        helper.set_model_props(
            model, {onnx_format.META_KIND: onnx_format.KIND, onnx_format.META_INPUT_KIND: "dual"}
        )
    onnx.save(model, str(path))
    return path


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda p: p.write_bytes(b"\x08\x07not a protobuf" * 50) and p, "not a valid ONNX model"),
        (lambda p: _foreign_model(p, "x", 2, ours=True), "not an lwplan guidance network's"),
        (lambda p: _foreign_model(p, onnx_format.INPUT_NAME, 3, ours=True), "2 channel(s)"),
        (
            lambda p: _foreign_model(p, onnx_format.INPUT_NAME, 2, ours=False),
            "not an lwplan guidance",
        ),
    ],
    ids=["corrupt", "input-names", "channels", "not-ours"],
)
def test_bad_onnx_models_are_one_line_exit_2(tmp_path: Path, capsys, make, needle) -> None:
    path = tmp_path / "model.onnx"
    make(path)
    grid = L.load_map(DEMO)
    with pytest.raises(L.LwplanError, match="ONNX model") as exc:
        L.GuidanceMap.from_model(grid, (10, 10), (118, 118), checkpoint=path)
    assert needle in str(exc.value) and "\n" not in str(exc.value)
    out = tmp_path / "plan.png"
    assert lwplan_main([*PLAN, "--model", str(path), "--out", str(out)]) == 2
    assert needle in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_backend_mismatches_are_one_line(tmp_path: Path, capsys) -> None:
    grid = L.load_map(DEMO)
    with pytest.raises(L.LwplanError, match="runs with backend 'onnx'"):
        L.GuidanceMap.from_model(
            grid, (10, 10), (118, 118), checkpoint=backends.DEFAULT_ONNX, backend="torch"
        )
    pt = tmp_path / "copy.pt"
    pt.write_bytes(backends.DEFAULT_MODEL.read_bytes())
    assert lwplan_main([*PLAN, "--model", str(pt), "--backend", "onnx"]) == 2
    assert "lwplan-export-onnx" in _one_line(capsys.readouterr().err)
    # a .pt without an .onnx beside it: auto runs it in PyTorch
    g = L.GuidanceMap.from_model(grid, (10, 10), (118, 118), checkpoint=pt)
    assert g.info.backend == "torch"
    # a stale .onnx beside it (exported from another file) is not taken either
    stale = tmp_path / "copy.onnx"
    stale.write_bytes(
        _foreign_model(tmp_path / "x.onnx", onnx_format.INPUT_NAME, 2, ours=True).read_bytes()
    )
    assert (
        L.GuidanceMap.from_model(grid, (10, 10), (118, 118), checkpoint=pt).info.backend == "torch"
    )
