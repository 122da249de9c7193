from __future__ import annotations

import subprocess
import sys

import pytest

from lwplan_ompl._ompl import check_ompl_version


def test_import_and_exit_cleanly():
    """The 1.7.0 wheel segfaults at exit unless dll_loader is disabled; we must exit 0."""
    code = "import lwplan_ompl, lwplan_ompl.planning; from lwplan_ompl import og; print(og.RRT)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "RRT" in proc.stdout


def test_planning_then_exit_cleanly():
    code = (
        "import numpy as np, lwplan_ompl as L\n"
        "g = L.OccupancyGrid(np.ones((20, 20), bool))\n"
        "r = L.plan(g, (2, 2), (17, 17), planner='RRT', time_limit=0.5)\n"
        "assert r.solved\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("version", ["2.0.0", "2.1.3", "1.6.0"])
def test_other_ompl_versions_are_refused_with_a_reason(version):
    with pytest.raises(ImportError, match=r"ompl==1\.7\.0.*setStateSamplerAllocator"):
        check_ompl_version(version)


def test_missing_ompl_is_explained():
    with pytest.raises(ImportError, match="not installed"):
        check_ompl_version(None)


def test_only_one_module_imports_ompl():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    offenders = []
    for py in root.rglob("*.py"):
        if ".venv" in py.parts or py.name == "_ompl.py" or "tests" in py.parts:
            continue
        text = py.read_text()
        if "import ompl" in text or "from ompl" in text:
            offenders.append(str(py.relative_to(root)))
    assert offenders == []


def test_nets_never_import_ompl_or_the_runtime():
    import re
    from pathlib import Path

    pattern = re.compile(r"^\s*(import|from)\s+(ompl|lwplan_ompl)\b", re.MULTILINE)
    root = Path(__file__).resolve().parents[1] / "nets"
    for py in root.rglob("*.py"):
        assert not pattern.search(py.read_text()), py


#: What a user needs: ``from lwplan_ompl import *`` gives exactly these.
USER_API = {
    "GuidanceMap",
    "LwplanError",
    "OccupancyGrid",
    "PlanResult",
    "load_map",
    "make_planner",
    "make_setup",
    "ob",
    "og",
    "ot",
    "ou",
    "plan",
    "seed_everything",
    "use_guidance",
}


def test_all_is_the_user_api_and_the_rest_stays_importable():
    import lwplan_ompl as L

    assert set(L.__all__) == USER_API and len(L.__all__) == len(USER_API)
    namespace: dict = {}
    exec("from lwplan_ompl import *", namespace)
    assert {k for k in namespace if not k.startswith("__")} == USER_API
    # out of __all__ but still importable from the package, as code written before reads them
    for name in (
        "GuidanceFuture",
        "InferenceInfo",
        "INFORMED_PLANNERS",
        "PLANNERS",
        "RepairConfig",
        "SamplerStats",
        "SegmentChecker",
        "GridValidityChecker",
        "SegmentMotionValidator",
        "HybridStateSampler",
        "GuidedValidStateSampler",
        "canonical_planner_name",
        "guided_objective",
        "set_objective",
        "planner_label",
        "planner_graph_edges",
        "make_space",
        "make_state",
        "path_xy",
        "validate_task",
        "render_plan",
        "install_validity",
        "segment_validator",
        "wire_planner",
    ):
        assert hasattr(L, name), name
    from lwplan_ompl.sampler import wire_planner

    assert L.wire_planner is wire_planner


def test_the_package_version_is_the_one_released():
    """``lwplan_ompl.__version__``, the version in pyproject.toml and the newest release in
    CHANGELOG.md are the same."""
    import re
    from pathlib import Path

    import lwplan_ompl

    root = Path(__file__).resolve().parents[1]
    toml = (root / "pyproject.toml").read_text()
    declared = re.search(r'^version = "([^"]+)"', toml, re.M).group(1)
    released = re.search(r"^## (\d+\.\d+\.\d+)", (root / "CHANGELOG.md").read_text(), re.M)
    assert lwplan_ompl.__version__ == declared == released.group(1)
