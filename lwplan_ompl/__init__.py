"""lwplan-ompl: learned guidance maps as a hybrid OMPL sampler.

Swap the sampler of an existing OMPL ``SimpleSetup`` in one call::

    import lwplan_ompl
    grid = lwplan_ompl.load_map("map.png")
    guidance = lwplan_ompl.GuidanceMap.from_file("guide.png", grid)
    stats = lwplan_ompl.use_guidance(simple_setup, guidance, bias_factor=0.9, seed=0)
    simple_setup.solve(1.0)
    stats.samples, stats.guided_samples

OMPL is imported through :mod:`lwplan_ompl._ompl` only (it pins ompl 1.7.0 and fixes the
1.7.0 wheel's crash at interpreter exit); ``lwplan_ompl.ob``, ``og``, ``ou``, ``ot`` re-export it.
"""

from __future__ import annotations

from ._ompl import ob, og, ot, ou
from .errors import LwplanError
from .grid import OccupancyGrid
from .guidance import GuidanceFuture, GuidanceMap, InferenceInfo
from .maps import load_map
from .planners import (
    INFORMED_PLANNERS,
    PLANNERS,
    canonical_planner_name,
    guided_objective,
    make_planner,
    planner_label,
    set_objective,
)
from .planning import PlanResult, plan, planner_graph_edges
from .problem import make_setup, make_space, make_state, path_xy, validate_task
from .render import render_plan
from .repair import RepairConfig
from .sampler import GuidedValidStateSampler, HybridStateSampler, SamplerStats, use_guidance
from .seeding import seed_everything
from .segments import SegmentChecker
from .validity import (
    GridValidityChecker,
    SegmentMotionValidator,
    install_validity,
    segment_validator,
)

__version__ = "0.1.0"

__all__ = [
    "INFORMED_PLANNERS",
    "PLANNERS",
    "GridValidityChecker",
    "GuidanceFuture",
    "GuidanceMap",
    "GuidedValidStateSampler",
    "HybridStateSampler",
    "InferenceInfo",
    "LwplanError",
    "OccupancyGrid",
    "PlanResult",
    "RepairConfig",
    "SamplerStats",
    "SegmentChecker",
    "SegmentMotionValidator",
    "canonical_planner_name",
    "guided_objective",
    "install_validity",
    "load_map",
    "make_planner",
    "make_setup",
    "make_space",
    "make_state",
    "ob",
    "og",
    "ot",
    "ou",
    "path_xy",
    "plan",
    "planner_graph_edges",
    "planner_label",
    "render_plan",
    "seed_everything",
    "segment_validator",
    "set_objective",
    "use_guidance",
    "validate_task",
]
