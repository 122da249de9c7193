"""The parameters of a generation job (:class:`Params`): everything that determines a
dataset's bytes, with their validation (one-line :class:`~datagen.errors.DatagenError`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from .errors import DatagenError
from .scenes import DEFAULT_FAMILIES, FAMILIES, MIN_SIZE
from .sources import MAX_FAMILIES, MapFiles, family_name
from .tasks import default_min_distance

GENERATOR_VERSION = "lwplan-datagen 2"

#: Dataset splits a job can make: ``auto`` (``test_fraction`` of the shards to test) or ``test``
#: (everything in the test split: an evaluation set).
SPLIT_MODES = ("auto", "test")
#: Largest map side, cells: each scenario keeps several (H, W) arrays (map, counts, mask)
#: in memory and on disk; beyond this a typo such as ``--size 100000`` would try to allocate
#: tens of GB before failing.
MAX_SIZE = 2048


@dataclass(frozen=True)
class Params:
    """Everything that determines a dataset's bytes.

    Attributes:
        count: number of scenarios (>= 1); with ``map_files`` exactly
            ``len(map_files) * tasks_per_map``.
        size: (H, W) of every map, cells (square with ``map_files``).
        families: scene families used, cycled map by map; with ``map_files`` the families of
            the files (:func:`datagen.sources.family_name`), sorted.
        runs: RRT runs per task (1..255).
        seed: global seed (>= 0).
        tasks_per_map: start/goal tasks drawn on each map.
        maps_per_shard: maps per shard file.
        test_fraction: share of shards (so of maps) in the test split, in [0, 1).
        thickness: width in cells of each rasterised RRT path.
        min_distance: smallest start-goal distance in cells; None = a third of the diagonal.
        range_cells: RRT step size in cells (paper: 2).
        max_iterations: RRT iterations allowed per run.
        min_success_fraction: a task is dropped when fewer than this share of its runs succeed.
        map_files: the user's map files (POSIX paths relative to ``--maps``, sorted, index =
            map id); empty = scene families.
        maps_sha256: content hash of those maps as loaded (:func:`load_map_folder`).
        split: one of :data:`SPLIT_MODES`.

    ``map_files``, ``maps_sha256`` and ``split`` are left out of :meth:`to_json` at their
    defaults, so a scene-family dataset records the same parameters as before they existed.
    """

    count: int
    size: tuple[int, int] = (128, 128)
    families: tuple[str, ...] = DEFAULT_FAMILIES
    runs: int = 50
    seed: int = 0
    tasks_per_map: int = 4
    maps_per_shard: int = 8
    test_fraction: float = 0.15
    thickness: int = 3
    min_distance: float | None = None
    range_cells: float = 2.0
    max_iterations: int = 20000
    min_success_fraction: float = 0.5
    map_files: tuple[str, ...] = ()
    maps_sha256: str = ""
    split: str = "auto"

    def validate(self) -> None:
        """Raise :class:`DatagenError` with a one-line message on the first bad value."""
        if not isinstance(self.count, int) or self.count < 1:
            raise DatagenError(f"--count must be at least 1, got {self.count}")
        h, w = self.size
        if h < 1 or w < 1:
            raise DatagenError(f"--size must be positive, got {h}x{w}")
        if self.map_files:
            self._validate_maps()
        else:
            self._validate_families()
        self.validate_common()

    def _validate_maps(self) -> None:
        h, w = self.size
        if h != w:
            raise DatagenError(
                f"--size {h}x{w}: with --maps the size must be square (the network input is)"
            )
        if h < 8:
            raise DatagenError(f"--size {h} is too small for map files (needs at least 8)")
        want = tuple(sorted({family_name(f) for f in self.map_files}))
        if self.families != want:
            raise DatagenError(
                f"families {','.join(self.families)} do not match the map files' folders "
                f"{','.join(want)}"
            )
        if len(want) > MAX_FAMILIES:
            raise DatagenError(f"{len(want)} map folders; at most {MAX_FAMILIES} families")
        if self.tasks_per_map >= 1 and self.count != len(self.map_files) * self.tasks_per_map:
            raise DatagenError(
                f"count {self.count} must be {len(self.map_files)} map files x "
                f"{self.tasks_per_map} tasks per map"
            )
        if not self.maps_sha256:
            raise DatagenError("maps_sha256 is missing (use map_params or load_map_folder)")

    def _validate_families(self) -> None:
        h, w = self.size
        if self.maps_sha256:
            raise DatagenError("maps_sha256 without map_files")
        if not self.families:
            raise DatagenError("--families is empty")
        for f in self.families:
            if f not in FAMILIES:
                raise DatagenError(f"unknown family {f!r}; choose from {','.join(FAMILIES)}")
        if len(set(self.families)) != len(self.families):
            raise DatagenError(f"--families lists a family twice: {','.join(self.families)}")
        for f in self.families:
            if min(h, w) < MIN_SIZE[f]:
                raise DatagenError(
                    f"--size {h}x{w} is too small for family {f!r} (needs at least "
                    f"{MIN_SIZE[f]}x{MIN_SIZE[f]})"
                )

    def validate_common(self) -> None:
        """The checks that hold for every map source (all but count, families, map files).

        Raises:
            DatagenError: one line naming the first bad value.
        """
        h, w = self.size
        if h < 1 or w < 1:
            raise DatagenError(f"--size must be positive, got {h}x{w}")
        if h > MAX_SIZE or w > MAX_SIZE:
            raise DatagenError(f"--size {h}x{w} is too large (at most {MAX_SIZE} cells a side)")
        if self.split not in SPLIT_MODES:
            raise DatagenError(
                f"--split must be one of {', '.join(SPLIT_MODES)}, got {self.split!r}"
            )
        if not 1 <= self.runs <= 255:
            raise DatagenError(
                f"--runs must be in 1..255 (counts are stored as uint8), got {self.runs}"
            )
        if self.seed < 0:
            raise DatagenError(f"--seed must be >= 0, got {self.seed}")
        if self.tasks_per_map < 1:
            raise DatagenError(f"--tasks-per-map must be at least 1, got {self.tasks_per_map}")
        if self.maps_per_shard < 1:
            raise DatagenError(f"--maps-per-shard must be at least 1, got {self.maps_per_shard}")
        if not 0.0 <= self.test_fraction < 1.0:
            raise DatagenError(f"--test-fraction must be in [0, 1), got {self.test_fraction}")
        if self.thickness < 1:
            raise DatagenError(f"--thickness must be at least 1 cell, got {self.thickness}")
        if self.min_distance is not None and not self.min_distance >= 0:
            raise DatagenError(f"--min-distance must be >= 0, got {self.min_distance}")
        if self.min_distance is not None and self.min_distance > math.hypot(h, w) * 0.9:
            raise DatagenError(
                f"--min-distance {self.min_distance:g} is too large for a {h}x{w} map"
            )
        if not self.range_cells > 0:
            raise DatagenError(f"--range must be > 0 cells, got {self.range_cells}")
        if self.max_iterations < 1:
            raise DatagenError(f"--max-iterations must be at least 1, got {self.max_iterations}")
        if not 0.0 < self.min_success_fraction <= 1.0:
            raise DatagenError(f"--min-success must be in (0, 1], got {self.min_success_fraction}")

    @property
    def resolved_min_distance(self) -> float:
        """Start-goal distance in cells actually used."""
        if self.min_distance is None:
            return round(default_min_distance(*self.size), 3)
        return float(self.min_distance)

    @property
    def min_successes(self) -> int:
        """Successful runs a task needs to be kept."""
        return max(1, math.ceil(self.runs * self.min_success_fraction - 1e-9))

    def to_json(self) -> dict[str, Any]:
        """The parameters as a JSON-ready dict (with the resolved min_distance)."""
        d = asdict(self)
        d["size"] = [int(self.size[0]), int(self.size[1])]
        d["families"] = list(self.families)
        d["min_distance"] = self.resolved_min_distance
        if self.map_files:
            d["map_files"] = list(self.map_files)
        else:
            del d["map_files"], d["maps_sha256"]
        if self.split == "auto":
            del d["split"]
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Params:
        """Inverse of :meth:`to_json`."""
        d = dict(d)
        d["size"] = tuple(d["size"])
        d["families"] = tuple(d["families"])
        d["map_files"] = tuple(d.get("map_files", ()))
        return cls(**d)


def map_params(source: MapFiles, maps_sha256: str, **kwargs: Any) -> Params:
    """Parameters of a job on map files (``count`` and ``families`` follow from the files).

    Args:
        source: the maps (:func:`load_map_folder`).
        maps_sha256: their content hash (:func:`load_map_folder`).
        **kwargs: the other :class:`Params` fields (not ``count``, ``families``, ``map_files``).

    Returns:
        The parameters (not yet validated).
    """
    tpm = int(kwargs.get("tasks_per_map", Params.__dataclass_fields__["tasks_per_map"].default))
    return Params(
        count=max(1, len(source.files) * tpm),
        families=source.families,
        map_files=source.files,
        maps_sha256=maps_sha256,
        **kwargs,
    )
