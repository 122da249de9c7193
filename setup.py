"""Build of the compiled checks, sampler and objective (``lwplan_ompl._native``); everything
else is in pyproject.toml.

The extension links the boost.python library and the libompl that the ``ompl==1.7.0`` wheel
vendors (found by glob in the wheel's ``ompl.libs`` folder, whose file names carry a hash that
differs per Python version and architecture), so that it shares the wheel's class registry and
its objective can inherit OMPL's own code; headers come from the
``libboost-headers==1.87.0`` package (the wheel's boost version). Both are build requirements.
If anything is missing or the compiler fails, the build says so and goes on without the
extension: the package then uses its Python checks (``lwplan`` prints which path is in use).
"""

from __future__ import annotations

import glob
import importlib.util
import os
import sys
import sysconfig
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

SOURCES = ["lwplan_ompl/native_src/module.cpp"]
DEPENDS = [
    "lwplan_ompl/native_src/grid_walk.hpp",
    "lwplan_ompl/native_src/guided_objective.hpp",
    "lwplan_ompl/native_src/guided_sampler.hpp",
    "lwplan_ompl/native_src/ompl_layout.hpp",
    "lwplan_ompl/native_src/plane_nearest.hpp",
    "lwplan_ompl/native_src/route_search.hpp",
]


def _package_dir(name: str) -> Path | None:
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def _wheel_boost_python() -> Path | None:
    """The ompl wheel's vendored libboost_python for this interpreter, or None."""
    ompl_dir = _package_dir("ompl")
    if ompl_dir is None:
        return None
    tag = f"{sys.version_info.major}{sys.version_info.minor}"
    hits = sorted(glob.glob(str(ompl_dir.parent / "ompl.libs" / f"libboost_python{tag}-*.so*")))
    return Path(hits[0]) if hits else None


def _wheel_libompl() -> Path | None:
    """The ompl wheel's vendored libompl, or None."""
    ompl_dir = _package_dir("ompl")
    if ompl_dir is None:
        return None
    hits = sorted(glob.glob(str(ompl_dir.parent / "ompl.libs" / "libompl-*.so*")))
    return Path(hits[0]) if hits else None


def _boost_include() -> Path | None:
    d = _package_dir("libboost_headers")
    inc = d / "include" if d is not None else None
    return inc if inc is not None and (inc / "boost" / "python.hpp").is_file() else None


class OptionalBuildExt(build_ext):
    """Build the extension when its inputs are there; never fail the install over it.

    An extension that is skipped or fails to compile is dropped from the command's list, so
    that the install (editable ones included, which copy the built files next) goes on without
    it.
    """

    def build_extensions(self) -> None:
        for ext in list(self.extensions):
            if not self._build_one(ext):
                self.extensions.remove(ext)

    def _build_one(self, ext: Extension) -> bool:
        if os.environ.get("LWPLAN_NATIVE_BUILD", "1") == "0":
            print("lwplan-ompl: LWPLAN_NATIVE_BUILD=0, compiled checks not built")
            return False
        lib, inc, ompl_lib = _wheel_boost_python(), _boost_include(), _wheel_libompl()
        if lib is None or inc is None or ompl_lib is None:
            missing = (
                "the ompl wheel's libboost_python"
                if lib is None
                else "boost headers"
                if inc is None
                else "the ompl wheel's libompl"
            )
            print(f"lwplan-ompl: {missing} not found, compiled checks not built")
            return False
        ext.include_dirs += [str(inc), sysconfig.get_paths()["include"]]
        ext.library_dirs += [str(lib.parent)]
        ext.extra_link_args += [
            f"-l:{lib.name}",
            f"-l:{ompl_lib.name}",  # the objective's base class (constructor, virtuals)
            "-Wl,--disable-new-dtags",
            # installed: lwplan_ompl/ sits beside ompl.libs/ in site-packages
            "-Wl,-rpath,$ORIGIN/../ompl.libs",
        ]
        try:
            self.build_extension(ext)
        except Exception as exc:  # a compiler error must not fail the install
            print(f"lwplan-ompl: compiled checks not built ({exc}); using the Python checks")
            return False
        return True


setup(
    ext_modules=[
        Extension(
            "lwplan_ompl._native",
            sources=SOURCES,
            depends=DEPENDS,
            language="c++",
            extra_compile_args=[
                "-std=c++17",
                "-O2",
                "-ffp-contract=off",  # the same float results as the Python checks
                "-fvisibility=hidden",
                "-Wno-deprecated-declarations",  # boost.python's own auto_ptr use
            ],
        )
    ],
    cmdclass={"build_ext": OptionalBuildExt},
)
