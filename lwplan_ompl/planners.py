"""A small factory for the planners the project benchmarks: RRT, RRT*, Informed RRT*, PRM.

Defaults follow the paper: the step size (``range``) is 2 cells, i.e. ``2 * grid.resolution``
metres. Guided planners are named ``Guided-<name>`` (``Guided-RRTstar``, ...) so OMPL's logs and
the Planner Arena database keep them apart from their unguided twins.

Informed RRT* with a path-length objective normally uses OMPL's ``PathLengthDirectInfSampler``,
which takes the space's *default* sampler and so never sees a custom one. The guided variant
switches to rejection sampling (``setInformedSampling(False)``, ``setSampleRejection(True)``):
OMPL's ``RejectionInfSampler`` draws from ``space.allocStateSampler()``, i.e. our hybrid sampler,
and rejects draws outside the informed ellipse. The unguided Informed RRT* keeps OMPL's direct
informed sampler: it is the strongest unguided baseline.

RRT* and Informed RRT* use the r-disc rewiring neighbourhood (``setKNearest(False)``) instead of
OMPL's default k-nearest one: asymptotic optimality holds for both, and on these maps the
k-nearest search made the C++ planner itself about 10x slower per iteration (measured: 1.8k vs
18k iterations/s on the 128 x 128 demo map with an all-valid C++ checker).
"""

from __future__ import annotations

from ._ompl import og
from .errors import LwplanError

PLANNERS = ("RRT", "RRTstar", "InformedRRTstar", "PRM")
_ALIASES = {
    "rrt": "RRT",
    "rrtstar": "RRTstar",
    "rrt*": "RRTstar",
    "informedrrtstar": "InformedRRTstar",
    "informedrrt*": "InformedRRTstar",
    "informed-rrt*": "InformedRRTstar",
    "prm": "PRM",
}
GUIDED_PREFIX = "Guided-"


def canonical_planner_name(name: str) -> str:
    """'rrt*', 'RRTstar', 'Guided-RRTstar' -> 'RRTstar' (raises LwplanError if unknown)."""
    key = name.strip()
    if key.startswith(GUIDED_PREFIX):
        key = key[len(GUIDED_PREFIX) :]
    canon = _ALIASES.get(key.lower().replace("_", ""))
    if canon is None:
        raise LwplanError(f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}")
    return canon


def planner_label(name: str, guided: bool) -> str:
    """The name a planner carries in logs: 'RRTstar' or 'Guided-RRTstar'."""
    canon = canonical_planner_name(name)
    return GUIDED_PREFIX + canon if guided else canon


def make_planner(
    name: str, si, guided: bool = False, range_cells: float = 2.0, resolution: float = 1.0
):
    """Build an OMPL planner.

    Args:
        name: one of :data:`PLANNERS` (case-insensitive; 'rrt*' etc. accepted).
        si: the ``ob.SpaceInformation`` to plan in.
        guided: name it ``Guided-...``; for Informed RRT* also route its informed sampling
            through the space's (guided) state sampler.
        range_cells: step size in cells for the tree planners (paper: 2).
        resolution: metres per cell, to turn ``range_cells`` into metres.

    Returns:
        An ``og.Planner`` (not yet set up).
    """
    canon = canonical_planner_name(name)
    if not range_cells > 0:
        raise LwplanError(f"planner range must be > 0 cells, got {range_cells}")
    step = float(range_cells) * float(resolution)
    if canon == "RRT":
        planner = og.RRT(si)
        planner.setRange(step)
    elif canon == "RRTstar":
        planner = og.RRTstar(si)
        planner.setRange(step)
        planner.setKNearest(False)
    elif canon == "InformedRRTstar":
        planner = og.InformedRRTstar(si)
        planner.setRange(step)
        planner.setKNearest(False)
        if guided:
            planner.setInformedSampling(False)
            planner.setSampleRejection(True)
    else:
        planner = og.PRM(si)
    planner.setName(planner_label(canon, guided))
    return planner
