"""Map sources: where the maps of a job come from.

A job draws its maps from a :class:`MapSource`; everything else (the task sampler, the RRT
ground truth, shards, determinism, resume, Dask) is the same for every source:

* :class:`SceneFamilies` -- randomised maps of the five scene families (:mod:`datagen.scenes`),
  drawn again on every attempt (``lwplan-datagen --count N [--families ...]``);
* :class:`MapFiles` -- the user's own map files (``lwplan-datagen --maps MAPDIR``), loaded with
  :func:`lwplan_ompl.load_map` and brought to the dataset's size exactly as the runtime brings a
  map to the network (:func:`nets.resize.to_network_grid`). A file map is fixed: a new
  attempt only draws new tasks on it.

A worker needs only the maps of its own shard: :meth:`MapSource.payload` is what travels with a
shard (nothing for scene families, which a worker draws itself; the shard's resized grids for
files, so Dask workers need no shared file system) and :func:`source_for` rebuilds the source
there.

Families of file maps are named after the map's folder relative to ``MAPDIR`` (``forest/800.png``
is family ``forest``, ``a/b/c.png`` family ``a/b``); files directly in ``MAPDIR`` are family
:data:`TOP_FAMILY`. The manifest lists the names in sorted order.
"""

from __future__ import annotations

import hashlib
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import DatagenError
from .scenes import DEFAULT_FAMILIES, FAMILIES, generate_map

if TYPE_CHECKING:  # pragma: no cover
    from .params import Params
    from .plan import ShardSpec

#: Map attempts per map id of a scene family before the job gives up (a map is redrawn when it
#: cannot yield ``tasks_per_map`` tasks whose RRT runs mostly succeed).
MAX_MAP_ATTEMPTS = 50

#: Attempts per map file (each draws new tasks on the same map) before the job gives up.
FILE_MAP_ATTEMPTS = 4

#: Family of the map files directly in ``MAPDIR``.
TOP_FAMILY = "maps"

#: Most families a dataset can name (the shard field ``family`` is a uint8).
MAX_FAMILIES = 256


class MapSource(ABC):
    """The maps of a job, by map id.

    Attributes:
        families: family names in index order (the manifest's ``families``; a record's
            ``family`` field indexes it).
        max_attempts: attempts per map id before :func:`datagen.records.make_map_records` gives up.
    """

    families: tuple[str, ...]
    max_attempts: int

    @abstractmethod
    def n_maps(self) -> int:
        """Number of maps in the job."""

    @abstractmethod
    def family(self, map_id: int) -> str:
        """Family name of map ``map_id``."""

    def family_index(self, map_id: int) -> int:
        """Index of map ``map_id``'s family in :attr:`families`."""
        return self.families.index(self.family(map_id))

    @abstractmethod
    def describe(self, map_id: int) -> str:
        """The map in a message, e.g. ``map 3 (maze)`` or ``map file forest/800.png``."""

    @abstractmethod
    def draw(self, map_id: int, attempt: int, rng: np.random.Generator) -> np.ndarray:
        """The map of attempt ``attempt``: (H, W) bool, True = free.

        Args:
            map_id: global map id.
            attempt: attempt number (0-based).
            rng: the attempt's random generator (tasks are drawn from it afterwards).
        """

    def payload(self, spec: ShardSpec) -> Any:
        """Picklable data a worker needs to make shard ``spec`` (see :func:`source_for`)."""
        return None

    def manifest_extra(self) -> dict[str, Any]:
        """Keys this source adds to ``manifest.json``."""
        return {}


class SceneFamilies(MapSource):
    """Randomised maps of the scene families, cycled map by map (``Params.families``).

    Args:
        params: the job's parameters.
    """

    max_attempts = MAX_MAP_ATTEMPTS

    def __init__(self, params: Params) -> None:
        self.params = params
        # index order; a job of the default families lists just those, as before shelves
        extra = set(params.families) - set(DEFAULT_FAMILIES)
        self.families: tuple[str, ...] = FAMILIES if extra else DEFAULT_FAMILIES

    def n_maps(self) -> int:
        """``ceil(count / tasks_per_map)``."""
        return math.ceil(self.params.count / self.params.tasks_per_map)

    def family(self, map_id: int) -> str:
        """``params.families[map_id % len(params.families)]``."""
        return self.params.families[map_id % len(self.params.families)]

    def describe(self, map_id: int) -> str:
        """``map J (family)``."""
        return f"map {map_id} ({self.family(map_id)})"

    def draw(self, map_id: int, attempt: int, rng: np.random.Generator) -> np.ndarray:
        """A fresh map of the family, drawn from ``rng``."""
        return generate_map(self.family(map_id), self.params.size, rng)


def family_name(rel_path: str) -> str:
    """Family of a map file: its folder relative to ``MAPDIR``, :data:`TOP_FAMILY` at the top.

    Args:
        rel_path: POSIX path of the file relative to ``MAPDIR``.
    """
    parent = PurePosixPath(rel_path).parent.as_posix()
    return TOP_FAMILY if parent in ("", ".") else parent


class MapFiles(MapSource):
    """Map files, already resized to the dataset's size.

    Args:
        files: POSIX paths relative to ``MAPDIR``, index = map id.
        grids: (n, H, W) bool, the resized maps of ids ``first_map .. first_map + n - 1`` (all
            of them in the coordinating process, one shard's on a worker).
        first_map: id of ``grids[0]``.
        shapes: (rows, columns) of each file's map before resizing (manifest only).
    """

    max_attempts = FILE_MAP_ATTEMPTS

    def __init__(
        self,
        files: Sequence[str],
        grids: np.ndarray,
        first_map: int = 0,
        shapes: Sequence[tuple[int, int]] = (),
    ) -> None:
        self.files = tuple(files)
        self.grids = np.asarray(grids, dtype=bool)
        self.first_map = int(first_map)
        self.shapes = tuple((int(h), int(w)) for h, w in shapes)
        self.families = tuple(sorted({family_name(f) for f in self.files}))
        self._index = {name: i for i, name in enumerate(self.families)}

    def n_maps(self) -> int:
        """Number of files."""
        return len(self.files)

    def family(self, map_id: int) -> str:
        """:func:`family_name` of the file."""
        return family_name(self.files[map_id])

    def family_index(self, map_id: int) -> int:
        """Index of the file's family in :attr:`families`."""
        return self._index[self.family(map_id)]

    def describe(self, map_id: int) -> str:
        """``map file REL/PATH``."""
        return f"map file {self.files[map_id]}"

    def draw(self, map_id: int, attempt: int, rng: np.random.Generator) -> np.ndarray:
        """The file's resized map (the same on every attempt; ``rng`` is not used)."""
        i = map_id - self.first_map
        if not 0 <= i < len(self.grids):
            raise IndexError(f"map {map_id} is not held here (maps {self.first_map}..)")
        return self.grids[i].copy()

    def payload(self, spec: ShardSpec) -> np.ndarray:
        """The resized maps of the shard, (n_maps, H, W) bool."""
        i = spec.first_map - self.first_map
        return self.grids[i : i + spec.n_maps]

    def manifest_extra(self) -> dict[str, Any]:
        """``map_files`` (index = map id) and ``map_shapes`` (rows, columns before resizing)."""
        extra: dict[str, Any] = {"map_files": list(self.files)}
        if self.shapes:
            extra["map_shapes"] = [list(s) for s in self.shapes]
        return extra


def source_for(params: Params, spec: ShardSpec | None = None, payload: Any = None) -> MapSource:
    """The map source a job's parameters describe, rebuilt from a shard's payload on a worker.

    Args:
        params: the job's parameters.
        spec: the shard (needed for map files).
        payload: :meth:`MapSource.payload` of that shard (needed for map files).

    Raises:
        DatagenError: map-file parameters without the maps.
    """
    if not params.map_files:
        return SceneFamilies(params)
    if spec is None or payload is None:
        raise DatagenError(
            "a --maps job needs its maps (run_job(..., source=load_map_folder(...)))"
        )
    return MapFiles(params.map_files, payload, first_map=spec.first_map)


# ------------------------------------------------------------------------------ map folders
def load_map_folder(root: str | os.PathLike[str], size: int) -> tuple[MapFiles, str]:
    """Load every map file of a folder and bring it to the network's ``size`` x ``size``.

    Each map is resized by :func:`nets.resize.to_network_grid`, the function the runtime
    uses before the network sees a map (longer side to ``size``, aspect ratio kept, the rest
    obstacle).

    Args:
        root: the maps folder (``--maps``).
        size: side of the dataset's square maps.

    Returns:
        ``(source, sha256)``: the maps, and a hash of their content as loaded (relative path,
        shape and cells of every map) that the dataset-parameters check compares.

    Raises:
        DatagenError: missing folder, no map file, an unreadable map (naming the file), or more
            than :data:`MAX_FAMILIES` folders.
    """
    from lwplan_ompl.errors import LwplanError
    from lwplan_ompl.maps import MAP_SUFFIXES, list_map_files, load_map
    from nets.resize import to_network_grid

    rootp = Path(root)
    if not rootp.exists():
        raise DatagenError(f"--maps {rootp}: no such directory")
    if not rootp.is_dir():
        raise DatagenError(f"--maps {rootp} is not a directory")
    files = list_map_files(rootp)
    if not files:
        raise DatagenError(f"--maps {rootp} holds no map files ({', '.join(sorted(MAP_SUFFIXES))})")
    digest = hashlib.sha256()
    grids = np.zeros((len(files), size, size), dtype=bool)
    shapes: list[tuple[int, int]] = []
    for i, rel in enumerate(files):
        try:
            grid = load_map(rootp / rel)
        except LwplanError as exc:  # its message names the file
            raise DatagenError(str(exc)) from None
        except (OSError, ValueError) as exc:  # pragma: no cover - load_map raises LwplanError
            raise DatagenError(f"map file {rel}: cannot read it ({exc})") from None
        grids[i] = to_network_grid(grid.free, size)[0]
        shapes.append(grid.shape)
        digest.update(rel.encode("utf-8") + b"\0")
        digest.update(np.asarray(grid.shape, dtype="<i8").tobytes())
        digest.update(np.packbits(grid.free).tobytes())
    source = MapFiles(files, grids, shapes=shapes)
    if len(source.families) > MAX_FAMILIES:
        raise DatagenError(
            f"--maps {rootp}: {len(source.families)} folders, at most {MAX_FAMILIES} families"
        )
    return source, digest.hexdigest()
