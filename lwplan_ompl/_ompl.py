"""The project's only door to OMPL.

Every other module gets OMPL from here (``from ._ompl import ob, og, ou, ot``). Importing it:

1. checks that the installed wheel is ``ompl==1.7.0``. The 2.x wheels (nanobind bindings) do
   not bind ``StateSpace.setStateSamplerAllocator`` nor ``InformedSampler``, so no OMPL planner
   of the RRT family could ever be handed a Python sampler there;
2. keeps the interpreter's exit clean in every import order (see :func:`exit_guard`).

Why the 1.7.0 wheel crashes at exit: it carries the same ``libompl`` build twice (identical
build id), as ``site-packages/libompl.so*`` (soname ``libompl.so.18``) and as the vendored
``ompl.libs/libompl-<hash>.so.1.7.0`` that the extension modules link. ``ompl/util/__init__.py``
calls ``ompl.dll_loader``, which maps the root copy with ``RTLD_GLOBAL``; the vendored copy is
loaded next, and its exported symbols (13,036 bindings) resolve to the root copy's. Its static
constructors therefore build the root copy's global objects a second time, and both copies
register destructors for the same objects: at ``exit()`` ``DubinsStateSpace``'s static table of
path types is freed twice (valgrind: allocated by the vendored ``_GLOBAL__sub_I_DubinsStateSpace``,
freed twice by ``~vector`` in the root copy), so the process aborts (134) or segfaults (139).
Plain ``python -c "from ompl import base"`` does it without this package.

Two cases:

- OMPL's submodules are not loaded yet (``import lwplan_ompl`` first, or only ``import ompl``):
  ``ompl.dll_loader`` is replaced by a no-op before they load, so only the vendored copy is
  ever mapped. Nothing else changes.
- They are already loaded (``from ompl import base`` first, the usual order in a user's own
  script): both copies are mapped and nothing can unmap them. Then :func:`exit_guard` registers
  two C-level exit handlers with glibc: ``fflush(NULL)`` and ``_exit(status)``. They run after
  Python has finished its own shutdown (atexit callbacks, flushing ``sys.stdout``), inside
  ``exit()``, before the destructors registered when the libraries were loaded; the exit status
  is the one Python passes to ``exit()``. The skipped destructors only free memory of a process
  that is ending anyway.
"""

from __future__ import annotations

import ctypes
import os
import warnings
from importlib import metadata
from pathlib import Path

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


def mapped_ompl_libraries(maps_text: str) -> list[str]:
    """Distinct ``libompl`` shared objects mapped into a process.

    Args:
        maps_text: the contents of ``/proc/<pid>/maps``.

    Returns:
        Sorted paths of the mapped files whose name starts with ``libompl`` and contains ``.so``;
        two entries mean the 1.7.0 wheel's two copies are both loaded.
    """
    paths = set()
    for line in maps_text.splitlines():
        fields = line.split(maxsplit=5)
        if len(fields) == 6:
            name = Path(fields[5].strip()).name
            if name.startswith("libompl") and ".so" in name:
                paths.add(fields[5].strip())
    return sorted(paths)


def _read_own_maps() -> str:
    try:
        return Path("/proc/self/maps").read_text()
    except OSError:
        return ""


def exit_guard() -> bool:
    """Make ``exit()`` skip the C++ destructors that would run twice; keep status and output.

    Registers ``_exit`` with glibc's ``on_exit`` (it receives the exit status) and then
    ``fflush(NULL)`` with ``__cxa_atexit``. glibc runs exit handlers in reverse order of
    registration, so at ``exit(status)`` C stdio buffers are flushed, then the process ends with
    ``status`` before reaching the handlers registered earlier by the two OMPL copies.

    Returns:
        True if both handlers were registered (glibc), False where they are not available.
    """
    try:
        libc = ctypes.CDLL(None)
        on_exit = libc.on_exit
        cxa_atexit = libc.__cxa_atexit
        exit_now = ctypes.cast(libc._exit, ctypes.c_void_p)
        flush_all = ctypes.cast(libc.fflush, ctypes.c_void_p)
    except (OSError, AttributeError):
        return False
    on_exit.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    if on_exit(exit_now, None) != 0:
        return False
    return cxa_atexit(flush_all, None, None) == 0


#: Set when OMPL had been imported before this module with both copies of libompl mapped.
EXIT_GUARDED = False

import ompl  # noqa: E402

ompl.dll_loader = lambda *args, **kwargs: None  # see the module docstring

from ompl import base as ob  # noqa: E402
from ompl import geometric as og  # noqa: E402
from ompl import tools as ot  # noqa: E402
from ompl import util as ou  # noqa: E402

if len(mapped_ompl_libraries(_read_own_maps())) > 1 and os.environ.get("LWPLAN_EXIT_GUARD") != "0":
    EXIT_GUARDED = exit_guard()
    if not EXIT_GUARDED:
        warnings.warn(
            "OMPL was imported before lwplan_ompl, so the ompl 1.7.0 wheel's two copies of "
            "libompl are both loaded and the interpreter will crash at exit; import lwplan_ompl "
            "before any ompl module",
            RuntimeWarning,
            stacklevel=2,
        )

ou.setLogLevel(ou.LOG_WARN)

__all__ = [
    "EXIT_GUARDED",
    "REQUIRED_OMPL",
    "check_ompl_version",
    "exit_guard",
    "mapped_ompl_libraries",
    "ob",
    "og",
    "ot",
    "ou",
]
