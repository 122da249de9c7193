"""The interpreter exits cleanly (and with the right status) in every import order of OMPL.

The ompl 1.7.0 wheel maps two copies of libompl when ``ompl.util`` is imported normally and then
frees static objects twice at ``exit()`` (see ``lwplan_ompl/_ompl.py``). Each order runs in its
own interpreter; they run side by side to keep the test short.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from lwplan_ompl._ompl import mapped_ompl_libraries

OMPL_IMPORTS = [
    "import ompl",
    "from ompl import base as ob",
    "from ompl import geometric as og",
    "from ompl import util as ou",
    "from ompl import tools as ot",
    "from ompl import control as oc",
]

# A user's own OMPL script: a SimpleSetup built with ompl.base/geometric directly, our sampler
# installed on it, a solve; then the one-call API.
SOLVE = """
import numpy as np
from ompl import base as _ob, geometric as _og
import lwplan_ompl as L
grid = L.OccupancyGrid(np.ones((24, 24), bool))
space = _ob.RealVectorStateSpace(2)
bounds = _ob.RealVectorBounds(2)
bounds.setLow(0.0)
bounds.setHigh(24.0)
space.setBounds(bounds)
ss = _og.SimpleSetup(space)
ss.setStateValidityChecker(_ob.StateValidityCheckerFn(lambda s: True))
start, goal = _ob.State(space), _ob.State(space)
start[0], start[1], goal[0], goal[1] = 2.0, 2.0, 21.0, 21.0
ss.setStartAndGoalStates(start, goal)
ss.setPlanner(_og.RRT(ss.getSpaceInformation()))
stats = L.use_guidance(ss, L.GuidanceMap.uniform(grid), bias_factor=0.9, seed=0)
assert ss.solve(10.0) and stats.samples > 0  # RRT stops at its first solution
assert L.plan(grid, (2, 2), (21, 21), planner="RRT", time_limit=10.0).solved
print("solved")
"""


def _script(ompl_import: str, first: bool, solve: bool) -> str:
    lines = [ompl_import, "import lwplan_ompl"] if first else ["import lwplan_ompl", ompl_import]
    return "\n".join(lines) + "\n" + (SOLVE if solve else "print('imported')\n")


def _run_all(scripts: list[str], env: dict | None = None) -> list[subprocess.CompletedProcess]:
    """Run each script in its own ``python -W error`` interpreter, all at once."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-W", "error", "-c", s],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for s in scripts
    ]
    done = []
    for s, p in zip(scripts, procs, strict=True):
        out, err = p.communicate(timeout=300)
        done.append(subprocess.CompletedProcess(s, p.returncode, out, err))
    return done


@pytest.mark.slow
@pytest.mark.parametrize("solve", [False, True], ids=["import-only", "solve"])
def test_every_import_order_exits_zero(solve):
    cases = [(imp, first) for imp in OMPL_IMPORTS for first in (True, False)]
    results = _run_all([_script(imp, first, solve) for imp, first in cases])
    failures = [
        f"{'ompl first' if first else 'lwplan first'} [{imp}]: exit {r.returncode}: "
        f"{r.stderr.strip()[-300:]}"
        for (imp, first), r in zip(cases, results, strict=True)
        if r.returncode != 0
        or r.stderr.strip()
        or ("solved" if solve else "imported") not in r.stdout
    ]
    assert failures == []


def test_exit_status_and_output_survive_the_guard():
    """OMPL first: sys.exit's status, an uncaught exception's 1, and buffered C stdio all stay."""
    printf = "import ctypes; ctypes.CDLL(None).printf(b'c-stdio-buffered\\n')"
    scripts = [
        f"from ompl import base\nimport lwplan_ompl, sys\n{printf}\nprint('py-out')\nsys.exit(7)",
        "from ompl import base\nimport lwplan_ompl\nraise KeyError('boom')",
    ]
    exit7, raised = _run_all(scripts)
    assert exit7.returncode == 7, exit7.stderr
    assert "c-stdio-buffered" in exit7.stdout and "py-out" in exit7.stdout
    assert raised.returncode == 1
    assert "KeyError: 'boom'" in raised.stderr


def test_bad_order_really_maps_two_copies_and_crashes_without_the_guard():
    """The control: the cause is still there, so the guard is what makes the exit clean."""
    probe = (
        "from ompl import base\n"
        "import lwplan_ompl._ompl as m, pathlib\n"
        "print(len(m.mapped_ompl_libraries(pathlib.Path('/proc/self/maps').read_text())), "
        "m.EXIT_GUARDED)\n"
    )
    guarded = _run_all([probe])[0]
    assert guarded.returncode == 0 and guarded.stdout.split() == ["2", "True"]
    unguarded = _run_all([probe], env={**os.environ, "LWPLAN_EXIT_GUARD": "0"})[0]
    assert unguarded.returncode != 0


def test_good_order_maps_one_copy_and_installs_no_guard():
    probe = (
        "import lwplan_ompl._ompl as m, pathlib\n"
        "from ompl import base, geometric, util, tools\n"
        "print(len(m.mapped_ompl_libraries(pathlib.Path('/proc/self/maps').read_text())), "
        "m.EXIT_GUARDED)\n"
    )
    r = _run_all([probe])[0]
    assert r.returncode == 0 and r.stdout.split() == ["1", "False"]


def test_mapped_ompl_libraries_parses_proc_maps():
    maps = (
        "7f00-7f10 r--p 00000000 08:01 1 /sp/libompl.so\n"
        "7f10-7f20 r-xp 00010000 08:01 1 /sp/libompl.so\n"
        "7f30-7f40 r--p 00000000 08:01 2 /sp/ompl.libs/libompl-c05b17ef.so.1.7.0\n"
        "7f50-7f60 r--p 00000000 08:01 3 /sp/ompl/base/_base.so\n"
        "7f60-7f70 rw-p 00000000 00:00 0 \n"
    )
    assert mapped_ompl_libraries(maps) == [
        "/sp/libompl.so",
        "/sp/ompl.libs/libompl-c05b17ef.so.1.7.0",
    ]
