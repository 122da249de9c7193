"""lwplan-ompl: learned guidance maps as a hybrid OMPL sampler on 2-D maps.

Guide the planner of an existing OMPL ``SimpleSetup`` in one call, after ``ss.setPlanner``::

    import lwplan_ompl as L
    grid = L.load_map("lwplan_ompl/data/maps/demo_rooms.png")
    start, goal = (10, 10), (118, 118)
    ss = L.make_setup(grid, start, goal)
    ss.setPlanner(L.og.InformedRRTstar(ss.getSpaceInformation()))
    stats = L.use_guidance(ss, L.GuidanceMap.from_model(grid, start, goal))
    ss.solve(1.0)
    stats.samples, stats.guided_samples, stats.wired

``__all__`` holds what a user needs; everything else is importable from its module
(``lwplan_ompl.planners``, ``lwplan_ompl.sampler``, ...) and, for the names imported below,
from the package. OMPL is imported through :mod:`lwplan_ompl._ompl` only (it pins ompl 1.7.0
and fixes the 1.7.0 wheel's crash at interpreter exit); ``lwplan_ompl.ob``, ``og``, ``ou``,
``ot`` re-export it.
"""

from __future__ import annotations

# ``X as X``: importable from the package, kept out of ``__all__`` (documented in its module)
from ._ompl import ob, og, ot, ou
from .errors import LwplanError
from .future import GuidanceFuture as GuidanceFuture
from .grid import OccupancyGrid
from .guidance import GuidanceMap
from .guidance import InferenceInfo as InferenceInfo
from .maps import load_map
from .planners import INFORMED_PLANNERS as INFORMED_PLANNERS
from .planners import PLANNERS as PLANNERS
from .planners import canonical_planner_name as canonical_planner_name
from .planners import guided_objective as guided_objective
from .planners import make_planner
from .planners import planner_label as planner_label
from .planners import set_objective as set_objective
from .planning import PlanResult, plan
from .planning import planner_graph_edges as planner_graph_edges
from .problem import make_setup
from .problem import make_space as make_space
from .problem import make_state as make_state
from .problem import path_xy as path_xy
from .problem import validate_task as validate_task
from .render import render_plan as render_plan
from .repair import RepairConfig as RepairConfig
from .sampler import GuidedValidStateSampler as GuidedValidStateSampler
from .sampler import HybridStateSampler as HybridStateSampler
from .sampler import SamplerStats as SamplerStats
from .sampler import use_guidance
from .sampler import wire_planner as wire_planner
from .seeding import seed_everything
from .segments import SegmentChecker as SegmentChecker
from .validity import GridValidityChecker as GridValidityChecker
from .validity import SegmentMotionValidator as SegmentMotionValidator
from .validity import install_validity as install_validity
from .validity import segment_validator as segment_validator

__version__ = "0.2.1"

__all__ = [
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
]
