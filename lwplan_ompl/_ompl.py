"""The project's only door to OMPL.

Every other module gets OMPL from here (``from ._ompl import ob, og, ou, ot``). Importing it:

1. checks that the installed wheel is ``ompl==1.7.0``. The 2.x wheels (nanobind bindings) do
   not bind ``StateSpace.setStateSamplerAllocator`` nor ``InformedSampler``, so no OMPL planner
   of the RRT family could ever be handed a Python sampler there;
2. disables ``ompl.dll_loader`` before the first ``ompl.*`` submodule is imported. The 1.7.0
   wheel ships extra copies of ``libompl.so`` in the site-packages root which ``dll_loader``
   maps with ``RTLD_GLOBAL`` while the extension modules link the vendored
   ``ompl.libs/libompl-*.so``; two copies of the library's static objects are then destroyed
   twice and the interpreter dies with SIGSEGV at exit. With the loader disabled only the
   vendored copy is mapped and the exit code is 0.
"""

from __future__ import annotations

from importlib import metadata

REQUIRED_OMPL = "1.7.0"


def check_ompl_version(version: str | None) -> None:
    """Raise ImportError unless ``version`` is the OMPL release this project is built for.

    Args:
        version: the installed ``ompl`` distribution's version, or None if it is missing.

    Raises:
        ImportError: with a one-line explanation of why 1.7.0 is needed.
    """
    if version is None:
        raise ImportError(
            f"lwplan_ompl needs the OMPL Python wheel ompl=={REQUIRED_OMPL}; it is not installed "
            f"(pip install ompl=={REQUIRED_OMPL})"
        )
    if version != REQUIRED_OMPL:
        raise ImportError(
            f"lwplan_ompl needs ompl=={REQUIRED_OMPL} but ompl=={version} is installed: the 2.x "
            "wheels do not bind StateSpace.setStateSamplerAllocator or InformedSampler, so OMPL "
            f"planners cannot use a Python sampler (pip install ompl=={REQUIRED_OMPL})"
        )


def _installed_version() -> str | None:
    try:
        return metadata.version("ompl")
    except metadata.PackageNotFoundError:
        return None


check_ompl_version(_installed_version())

import ompl  # noqa: E402

ompl.dll_loader = lambda *args, **kwargs: None  # see the module docstring, point 2

from ompl import base as ob  # noqa: E402
from ompl import geometric as og  # noqa: E402
from ompl import tools as ot  # noqa: E402
from ompl import util as ou  # noqa: E402

ou.setLogLevel(ou.LOG_WARN)

__all__ = ["REQUIRED_OMPL", "check_ompl_version", "ob", "og", "ot", "ou"]
