"""Dependencies point training -> networks <- runtime, and the log converter needs no OMPL.

Rules:

* ``lwplan_ompl/`` and ``nets/`` outside ``nets/training/`` never import training code,
  ``datagen`` or ``benchmarks``;
* ``nets/`` never imports OMPL or ``lwplan_ompl``;
* ``GuidanceMap.from_model`` (ONNX and PyTorch backends) loads no ``nets.training`` module;
* ``benchmarks/logdb.py`` imports and converts a log without OMPL.

Each rule is checked twice: statically (every ``import`` statement, also those inside
functions, parsed with :mod:`ast`) and dynamically (every module imported in a fresh
interpreter, then ``sys.modules`` inspected), so neither a lazy import nor an import reached
through another module slips by.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.test_bench import SYNTHETIC

ROOT = Path(__file__).resolve().parents[1]

#: Top-level names the run-time side may never import (``nets.training`` is a prefix rule).
TRAINING_SIDE = ("nets.training", "datagen", "benchmarks")


def _module_name(py: Path) -> str:
    parts = list(py.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(py: Path) -> set[str]:
    """Every module name ``py`` imports (relative imports resolved; ``from a import b`` also
    yields ``a.b``, since ``b`` may be a submodule)."""
    tree = ast.parse(py.read_text(encoding="utf-8"), str(py))
    package = _module_name(py).split(".")
    if py.name != "__init__.py":
        package = package[:-1]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)
    return found


def _within(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _runtime_side_files() -> list[Path]:
    files = sorted((ROOT / "lwplan_ompl").rglob("*.py")) + sorted((ROOT / "nets").rglob("*.py"))
    return [p for p in files if not _within(_module_name(p), ("nets.training",))]


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )


def test_the_runtime_side_imports_no_training_code_datagen_or_benchmarks() -> None:
    files = _runtime_side_files()
    assert len(files) > 20 and ROOT / "nets" / "checkpoint.py" in files
    bad = {
        str(p.relative_to(ROOT)): sorted(m for m in _imports(p) if _within(m, TRAINING_SIDE))
        for p in files
    }
    assert {k: v for k, v in bad.items() if v} == {}


def test_nets_imports_neither_ompl_nor_the_runtime() -> None:
    files = sorted((ROOT / "nets").rglob("*.py"))
    assert ROOT / "nets" / "training" / "train.py" in files
    bad = {
        str(p.relative_to(ROOT)): sorted(
            m for m in _imports(p) if _within(m, ("ompl", "lwplan_ompl"))
        )
        for p in files
    }
    assert {k: v for k, v in bad.items() if v} == {}


def test_the_checker_sees_lazy_and_relative_imports() -> None:
    """The static check is only as good as its parser: a function-level and a relative import
    are both found."""
    py = ROOT / "nets" / "export.py"  # imports nets.checkpoint inside a function
    assert "nets.checkpoint" in _imports(py)
    assert "lwplan_ompl.errors" in _imports(ROOT / "lwplan_ompl" / "grid.py")  # ``from .errors``


def _all_modules(packages: tuple[str, ...]) -> list[str]:
    names = []
    for pkg in packages:
        for py in sorted((ROOT / pkg).rglob("*.py")):
            name = _module_name(py)
            if py.name != "__main__.py":
                names.append(name)
    return names


@pytest.mark.slow
def test_importing_every_runtime_module_loads_no_training_code() -> None:
    modules = [
        m for m in _all_modules(("lwplan_ompl", "nets")) if not _within(m, ("nets.training",))
    ]
    proc = _run(
        f"""
        import importlib, json, sys
        for name in {modules!r}:
            importlib.import_module(name)
        side = {TRAINING_SIDE!r}
        print(json.dumps(sorted(m for m in sys.modules
                                if any(m == p or m.startswith(p + ".") for p in side))))
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == []


@pytest.mark.slow
def test_importing_every_nets_module_needs_no_ompl() -> None:
    modules = _all_modules(("nets",))
    assert "nets.training.train" in modules
    proc = _run(
        f"""
        import importlib, json, sys
        sys.modules["ompl"] = None  # as if OMPL were not installed: importing it fails
        for name in {modules!r}:
            importlib.import_module(name)
        print(json.dumps(sorted(m for m in sys.modules
                                if m.split(".")[0] in ("lwplan_ompl", "datagen", "benchmarks"))))
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == []


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["onnx", "torch"])
def test_from_model_loads_no_training_module(backend: str) -> None:
    demo = ROOT / "lwplan_ompl" / "data" / "maps" / "demo_rooms.png"
    proc = _run(
        f"""
        import json, sys
        import lwplan_ompl as L
        grid = L.load_map({str(demo)!r})
        g = L.GuidanceMap.from_model(grid, (10, 10), (118, 118), backend={backend!r})
        loaded = sorted(m for m in sys.modules if m.startswith("nets"))
        print(json.dumps({{"backend": g.info.backend, "loaded": loaded}}))
        """
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["backend"] == backend
    assert "nets.resize" in out["loaded"]  # the check looks at the right names
    assert [m for m in out["loaded"] if _within(m, ("nets.training",))] == []


def test_log_converter_runs_without_ompl(tmp_path: Path) -> None:
    log = tmp_path / "demo.log"
    log.write_text(SYNTHETIC, encoding="utf-8")
    db = tmp_path / "out.db"
    proc = _run(
        f"""
        import json, sys
        sys.modules["ompl"] = None  # as if OMPL were not installed
        from benchmarks.logdb import LogFormatError, logs_to_db, read_runs
        logs_to_db([{str(log)!r}], {str(db)!r})
        runs = read_runs({str(db)!r})
        print(json.dumps({{"runs": len(runs), "plugin": "lwplan_ompl" in sys.modules,
                           "value_error": issubclass(LogFormatError, ValueError)}}))
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {"runs": 2, "plugin": False, "value_error": True}


def test_log_format_errors_are_the_plugins_errors_in_either_import_order(tmp_path: Path) -> None:
    """The bench CLI catches ``LwplanError``: a bad log raises one, whichever of the converter
    and the plugin was imported first (the converter itself never imports the plugin)."""
    bad = tmp_path / "bad.log"
    bad.write_text("not a log\n", encoding="utf-8")
    for first, second in (("benchmarks.logdb", "lwplan_ompl"), ("lwplan_ompl", "benchmarks.logdb")):
        proc = _run(
            f"""
            import importlib
            importlib.import_module({first!r}); importlib.import_module({second!r})
            import lwplan_ompl
            from benchmarks.logdb import LogFormatError, parse_log
            try:
                parse_log({str(bad)!r})
            except lwplan_ompl.LwplanError as exc:
                assert isinstance(exc, LogFormatError), type(exc).__mro__
                print("caught:", exc)
            """
        )
        assert proc.returncode == 0, (first, proc.stderr)
        assert proc.stdout.startswith("caught: "), (first, proc.stdout)
