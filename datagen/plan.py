"""The shard plan of a job: which maps (and so which scenarios) make each shard file, and which
shards are the test split (the rules are in :mod:`datagen.job`'s docstring)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from nets.training.shards import shard_filename

from .params import Params
from .sources import MapSource, SceneFamilies


@dataclass(frozen=True)
class ShardSpec:
    """One shard of the plan.

    Attributes:
        index: position in the plan (0-based, over both splits).
        split: "train" or "test".
        split_index: shard number within its split (its file name).
        first_map: id of its first map.
        n_maps: number of maps.
        n_scenarios: number of scenarios (records).
    """

    index: int
    split: str
    split_index: int
    first_map: int
    n_maps: int
    n_scenarios: int

    @property
    def file(self) -> str:
        """Path relative to the dataset directory."""
        return shard_filename(self.split, self.split_index)


def tasks_on_map(params: Params, map_id: int) -> int:
    """Number of tasks drawn on map ``map_id`` (``tasks_per_map`` except on the last map)."""
    return min(params.tasks_per_map, params.count - map_id * params.tasks_per_map)


def family_of(params: Params, map_id: int) -> str:
    """Scene family of map ``map_id`` (a scene-family job; see :meth:`MapSource.family`)."""
    return params.families[map_id % len(params.families)]


def plan_shards(params: Params, source: MapSource | None = None) -> list[ShardSpec]:
    """Split the job into shards (see the module docstring).

    Args:
        params: validated parameters.
        source: the maps (None = :func:`datagen.sources.source_for` ``(params)``, which needs
            no maps; the plan depends only on the number of maps).

    Returns:
        Shards in plan order.
    """
    n_maps = (
        source.n_maps()
        if source is not None
        else len(params.map_files) or math.ceil(params.count / params.tasks_per_map)
    )
    n_shards = math.ceil(n_maps / params.maps_per_shard)
    if params.split == "test":
        n_test = n_shards
    else:
        n_test = round(n_shards * params.test_fraction)
        if params.test_fraction > 0 and n_shards >= 2:
            n_test = max(1, n_test)
        n_test = min(n_test, n_shards - 1)
    test = {int((i + 0.5) * n_shards / n_test) for i in range(n_test)} if n_test else set()
    out: list[ShardSpec] = []
    counters = {"train": 0, "test": 0}
    for g in range(n_shards):
        first = g * params.maps_per_shard
        n = min(params.maps_per_shard, n_maps - first)
        scen = sum(tasks_on_map(params, j) for j in range(first, first + n))
        split = "test" if g in test else "train"
        out.append(ShardSpec(g, split, counters[split], first, n, scen))
        counters[split] += 1
    return out


def shard_family_counts(
    params: Params, spec: ShardSpec, source: MapSource | None = None
) -> dict[str, int]:
    """Scenarios per family in a shard (known from the plan, without reading it).

    Args:
        params: the parameters.
        spec: the shard.
        source: the maps (None = scene families of ``params``).
    """
    source = source if source is not None else SceneFamilies(params)
    counts = dict.fromkeys(source.families, 0)
    for j in range(spec.first_map, spec.first_map + spec.n_maps):
        counts[source.family(j)] += tasks_on_map(params, j)
    return counts
