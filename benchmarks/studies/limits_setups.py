"""The planner set-ups of ``benchmarks.studies.guidance_limits``: :class:`Config` and the experiments
(lists of set-ups run on every map); the module docstring there says what each one asks."""

from __future__ import annotations

from dataclasses import dataclass, replace

__all__ = ["EXPERIMENT_NAMES", "UNGUIDED", "Config", "experiments"]

#: ``--experiments`` choices, in the order ``experiments`` lists them.
EXPERIMENT_NAMES: tuple[str, ...] = (
    "throughput",
    "band",
    "radius",
    "range",
    "long",
    "bias",
    "bitstar",
)


@dataclass(frozen=True)
class Config:
    """One planner set-up.

    Attributes:
        name: label in the result file.
        planner: "irrt" (og.InformedRRTstar) or "bitstar" (og.BITstar).
        sampler: "cpp" (OMPL's own informed sampler, unguided) or "python" (our hybrid
            sampler through OMPL's rejection sampler).
        guidance: None (uniform), "grid3", "vis3" or "vis8" (see the module docstring).
        bias: guided share of the draws.
        informed: pass the planner to ``use_guidance(informed=...)``.
        range_cells: step size in cells; None = OMPL's default.
        rewire_scale: multiply OMPL's rewire factor by sqrt(band area / free area).
        knearest: k-nearest instead of r-disc rewiring.
        stop: stop at 1.05 x optimum (False: run the whole CPU limit).
    """

    name: str
    planner: str = "irrt"
    sampler: str = "cpp"
    guidance: str | None = None
    bias: float = 0.9
    informed: bool = True
    range_cells: float | None = None
    rewire_scale: bool = False
    knearest: bool = False
    stop: bool = True


UNGUIDED = Config("unguided")
PY0_REJ = Config("python-bias0-rejection", sampler="python", bias=0.0, informed=False)
PY0_INF = Config("python-bias0-informed", sampler="python", bias=0.0)
G3_REJ = Config("grid3-rejection", sampler="python", guidance="grid3", informed=False)
G3_INF = Config("grid3-informed", sampler="python", guidance="grid3")
V3_INF = Config("vis3-informed", sampler="python", guidance="vis3")
V8_INF = Config("vis8-informed", sampler="python", guidance="vis8")


def _exp_range(short: float) -> list[Config]:
    return [
        replace(UNGUIDED, name=f"unguided-range{short:g}", range_cells=short),
        replace(V3_INF, name=f"vis3-informed-range{short:g}", range_cells=short),
        replace(
            V3_INF,
            name=f"vis3-informed-range{short:g}-rewire",
            range_cells=short,
            rewire_scale=True,
        ),
    ]


def _exp_long(short: float) -> list[Config]:
    rw8 = replace(V8_INF, name="vis8-informed-rewire", rewire_scale=True)
    return [
        UNGUIDED,
        V3_INF,
        rw8,
        replace(rw8, name=f"vis8-informed-rewire-range{short:g}", range_cells=short),
        replace(UNGUIDED, name=f"unguided-range{short:g}", range_cells=short),
    ]


def experiments(short_range: float) -> dict[str, list[Config]]:
    """Each experiment's configurations; ``range`` and ``long`` use ``short_range`` cells."""
    return {
        "throughput": [
            replace(c, name=c.name, stop=False)
            for c in (UNGUIDED, PY0_REJ, PY0_INF, G3_REJ, V3_INF)
        ],
        "band": [UNGUIDED, G3_REJ, G3_INF, V3_INF, V8_INF],
        "radius": [
            UNGUIDED,
            replace(V3_INF, name="vis3-informed-rewire", rewire_scale=True),
            replace(V8_INF, name="vis8-informed-rewire", rewire_scale=True),
            replace(V3_INF, name="vis3-informed-knearest", knearest=True),
            replace(UNGUIDED, name="unguided-knearest", knearest=True),
        ],
        "range": _exp_range(short_range),
        "long": _exp_long(short_range),
        "bias": [
            replace(V3_INF, name="vis3-informed-bias0.5", bias=0.5),
            replace(V3_INF, name="vis3-informed-bias0.5-rewire", bias=0.5, rewire_scale=True),
        ],
        "bitstar": [
            Config("bitstar", planner="bitstar"),
            Config("bitstar-vis3", planner="bitstar", sampler="python", guidance="vis3"),
            Config(
                "bitstar-vis3-bias0.5",
                planner="bitstar",
                sampler="python",
                guidance="vis3",
                bias=0.5,
            ),
        ],
    }
