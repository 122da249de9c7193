"""Guidance maps: where on the grid paths are likely, and batched sampling from it.

A :class:`GuidanceMap` holds a float32 (H, W) probability map in [0, 1] over the cells of an
:class:`~lwplan_ompl.grid.OccupancyGrid`. Sampling draws a cell with probability proportional to
its *weight* and then a uniform point inside that cell (continuous world coordinates). The
weight of a cell is its value, set to 0 where the value is below :attr:`GuidanceMap.threshold`
(default 0.1, so a network's faint background does not spread samples over the whole map) and
on occupied cells (a sample there would only be rejected). A map with no weight left (all zero,
all NaN, or all below the threshold) falls back to uniform sampling over the grid, with one
warning.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from .backends import INPUT_SIZE
from .errors import LwplanError
from .future import GuidanceFuture
from .grid import OccupancyGrid
from .repair import RepairConfig, connect, route_band

DEFAULT_THRESHOLD = 0.1


@dataclass(frozen=True)
class InferenceInfo:
    """Where a guidance map came from and what it cost.

    Attributes:
        source: "array", a file path, "model:<path>", "oracle", ...
        inference_time_s: seconds spent making the map: the network's forward pass incl.
            resizing, plus the connectivity check and repair (``repair_time_s``); for maps read
            from files only the latter.
        band_added: a route band from start to goal was added (:mod:`lwplan_ompl.repair`).
            The default repair (``RepairConfig(always=True)``) adds one to every map it is
            given, connected or not, so this says what the map holds, not that it was broken;
            ``was_connected`` says that. ``repaired`` is a read-only alias.
        repair_time_s: seconds the connectivity check and the repair took (part of
            ``inference_time_s``).
        backend: what ran the network, "onnx" or "torch"; "" for maps not from a network.
        was_connected: whether the map's own support (the cells that get guided draws) already
            joined start and goal before any band was added (None: not checked); False means
            the band was needed for a connected map.
        input_shape: ``(rows, cols)`` of the network's input canvas, cells (see
            :mod:`nets.resize`); None for maps not from a network.
        views: how many views of the task the network's map averages (test-time
            augmentation, :mod:`nets.tta`: 8, or 4 for a non-square input); 1 without it.
        model_version: the version label of the network that made the map, as its file
            records it (e.g. ``"1.0"`` for the shipped model; ONNX metadata or the
            checkpoint's ``model_version``); ``""`` for an unversioned model and for maps not
            from a network.
    """

    source: str = "array"
    inference_time_s: float = 0.0
    band_added: bool = False
    repair_time_s: float = 0.0
    backend: str = ""
    was_connected: bool | None = None
    input_shape: tuple[int, int] | None = None
    views: int = 1
    model_version: str = ""

    @property
    def repaired(self) -> bool:
        """Read-only alias of :attr:`band_added` (a route band was added)."""
        return self.band_added


#: marks "this map itself" in :attr:`GuidanceMap._connected` (see :meth:`GuidanceMap.connected`);
#: ``Ellipsis``, a singleton that stays itself through ``copy.deepcopy`` and pickling
_ITSELF = Ellipsis


class GuidanceMap:
    """A probability map over a grid's cells, with fast batched sampling.

    Args:
        prob: (H, W) array of the grid's shape; values are clipped to [0, 1] and NaN becomes 0.
            A bool array is a map of 0 and 1 (taken without the clipping passes).
        grid: the map the values belong to.
        threshold: values below it get zero weight (see the module docstring).
        info: provenance and inference time.
        band: optional (H, W) bool route band (:meth:`connected` sets it): a share
            ``route_share`` of the draws lands uniformly on its cells, the rest follows the
            thresholded values.
        route_share: the band's share of the draws, in (0, 1].

    Raises:
        LwplanError: shape differs from the grid, or threshold outside [0, 1].
    """

    def __init__(
        self,
        prob: np.ndarray,
        grid: OccupancyGrid,
        threshold: float = DEFAULT_THRESHOLD,
        info: InferenceInfo | None = None,
        band: np.ndarray | None = None,
        route_share: float = 0.5,
    ) -> None:
        arr = np.asarray(prob)
        mask = arr.dtype == np.bool_
        if not mask:
            arr = arr.astype(np.float32, copy=False)
        if arr.ndim == 3 and arr.shape[0] == 1:
            arr = arr[0]
        if arr.shape != grid.shape:
            shape = "x".join(str(d) for d in arr.shape) or "scalar"
            raise LwplanError(
                f"guidance map shape {shape} does not match the map's "
                f"{grid.height}x{grid.width} cells"
            )
        if not (0.0 <= threshold <= 1.0):
            raise LwplanError(f"guidance threshold must be in [0, 1], got {threshold}")
        self.grid = grid
        if mask:  # 0 and 1 already
            self.prob = arr.astype(np.float32)
        else:  # NaN and -inf -> 0 (fmax skips NaN), +inf -> 1: one new array, two passes
            self.prob = np.fmax(arr, np.float32(0.0))
            np.minimum(self.prob, np.float32(1.0), out=self.prob)
        self.threshold = float(threshold)
        self.info = info or InferenceInfo()
        self.band = None if band is None else (np.asarray(band, dtype=bool) & grid.free)
        self.route_share = float(route_share)
        self._connected: dict = {}
        # the support (cells of non-zero weight, see _weights) without the weights themselves:
        # maps can have 100 M cells, and every full-size array costs a pass and 4 bytes a cell
        keep = self._kept()
        total = float(np.sum(self.prob, where=keep, dtype=np.float64))
        if self.band is not None and self.band.any():
            if total > 0.0 and self.route_share < 1.0:
                keep |= self.band
            else:
                keep = self.band.copy()
            total = 1.0
        self.support = keep
        self.is_uniform = not (total > 0.0 and np.isfinite(total))
        self._warned = False  # the uniform fallback warns once, when it is first sampled
        # the sampling table is made at the first guided draw, not here: a map that is never
        # drawn from (bias 0, an unguided run's counting sampler) would pay seconds for it on
        # a 10,000 x 10,000 map
        self._table_memo: tuple[np.ndarray, np.ndarray] | None = None

    def _kept(self) -> np.ndarray:
        """``(H, W)`` bool: free cells whose value passes the threshold (above 0 at 0)."""
        keep = self.prob >= self.threshold if self.threshold > 0.0 else self.prob > 0.0
        keep &= self.grid.free
        return keep

    def _weights(self) -> tuple[np.ndarray, float]:
        """``(weights, total)``: each cell's share of the guided draws, unnormalised
        (``(H, W)`` float32; 0 off the support), and their sum (0: no mass). With a band, a
        share ``route_share`` is spread evenly over the band and the rest follows the values
        (the weights then sum to 1)."""
        keep = self._kept()
        weights = np.where(keep, self.prob, np.float32(0.0))
        del keep
        total = float(weights.sum(dtype=np.float64))
        if self.band is not None and self.band.any():
            share = self.route_share if total > 0.0 else 1.0
            if total > 0.0:  # in place: no second full-size array
                weights *= np.float32((1.0 - share) / total)
            per_cell = np.float32(share / float(np.count_nonzero(self.band)))
            np.add(weights, per_cell, out=weights, where=self.band)
            total = 1.0
        return weights, total

    def _table(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The sampling table, made at its first use: the row-major indices of the cells of
        non-zero weight (int64, ascending) and the running sum of their weights (float64, the
        same sums as over every cell, zeros adding nothing); None for a map without mass. A
        draw ``u`` in ``[0, cum[-1])`` takes the first cell whose sum exceeds it."""
        if self.is_uniform:
            return None
        if self._table_memo is None:
            weights, _ = self._weights()
            flat = weights.ravel()
            cells = np.flatnonzero(flat).astype(np.int64, copy=False)
            self._table_memo = (cells, np.cumsum(flat[cells], dtype=np.float64))
        return self._table_memo

    def _wire(self, with_prob: bool = True) -> dict:
        """This map as plain arrays and values for another process (the guidance worker,
        :mod:`lwplan_ompl.worker`), everything :meth:`__init__` derives already made, the
        sampling table included: the receiving planning thread only copies it
        (:meth:`_from_wire`). ``with_prob`` False leaves the values out for a band map, whose
        values are its band (:meth:`band_map`)."""
        return {
            "prob": self.prob if with_prob else None,
            "threshold": self.threshold,
            "info": asdict(self.info),
            "band": self.band,
            "route_share": self.route_share,
            "support": self.support,
            "is_uniform": self.is_uniform,
            "table": self._table(),
        }

    @classmethod
    def _from_wire(cls, parts: dict, grid: OccupancyGrid) -> GuidanceMap:
        """The map :meth:`_wire` describes, on ``grid`` (the map it was made on), rebuilt
        without recomputing anything (a full pass over a 2048 x 2048 map costs milliseconds
        of the planning thread that receives it)."""
        gm = cls.__new__(cls)
        gm.grid = grid
        band = parts["band"]
        gm.prob = parts["prob"] if parts["prob"] is not None else band.astype(np.float32)
        gm.threshold = float(parts["threshold"])
        info = dict(parts["info"])
        if info.get("input_shape") is not None:
            info["input_shape"] = tuple(info["input_shape"])
        gm.info = InferenceInfo(**info)
        gm.band = band
        gm.route_share = float(parts["route_share"])
        gm._connected = {}
        gm.support = parts["support"]
        gm.is_uniform = bool(parts["is_uniform"])
        gm._warned = False
        gm._table_memo = parts["table"]
        return gm

    # ------------------------------------------------------------------ connectivity
    def connected(
        self,
        start: tuple[float, float],
        goal: tuple[float, float],
        config: RepairConfig | None = None,
    ) -> GuidanceMap:
        """This map, made to join ``start`` and ``goal`` (see :mod:`lwplan_ompl.repair`).

        A new map with a route band from start to goal (``info.band_added`` True; whether the
        map's own support already joined them in ``info.was_connected``; the check's and the
        repair's time in ``info.repair_time_s``, also added to ``info.inference_time_s``),
        without mass where the start cannot reach. With ``RepairConfig(always=False)`` the band
        is added only when the support (the cells that get guided draws) does not hold start
        and goal in one 8-connected component; a map that needs nothing is returned itself.
        Results are cached per (start, goal, config).

        Args:
            start, goal: world (x, y), metres.
            config: repair settings (default :class:`~lwplan_ompl.repair.RepairConfig`).

        Raises:
            LwplanError: start or goal not free, or not connected in free space.
        """
        cfg = config or RepairConfig()
        key = (float(start[0]), float(start[1]), float(goal[0]), float(goal[1]), cfg)
        hit = self._connected.get(key)
        if hit is not None:
            return self if hit is _ITSELF else hit
        rep = connect(self.prob, self.support, self.grid, start, goal, cfg)
        # mass in free space the start cannot reach (a closed room) is dropped as well
        labels = self.grid.component_labels
        reach = labels == labels[self.grid.world_to_cell(*start)]
        stray = bool(np.count_nonzero(self.support) > np.count_nonzero(self.support & reach))
        if not rep.repaired and not stray:
            out = self
            if self.info.was_connected is None:
                self.info = replace(self.info, was_connected=True)
        else:
            band = rep.band if self.band is None else (rep.band | self.band)
            info = replace(
                self.info,
                band_added=True,
                was_connected=rep.connected_before,
                repair_time_s=self.info.repair_time_s + rep.time_s,
                inference_time_s=self.info.inference_time_s + rep.time_s,
            )
            # max(prob, band) on the cells the start reaches, in one new array
            prob = np.maximum(self.prob, band, dtype=np.float32)
            np.multiply(prob, reach, out=prob)
            del reach
            out = GuidanceMap(
                prob,
                self.grid,
                threshold=self.threshold,
                info=info,
                band=band,
                route_share=cfg.route_share,
            )
            out._connected[key] = _ITSELF
        # the memo never holds the map itself: a map in a reference cycle with itself (with its
        # full-resolution arrays, some 100 MB on a 2048 x 2048 map) waits for Python's cyclic
        # garbage collector, which large arrays do not prompt, so memory piled up run by run
        self._connected[key] = _ITSELF if out is self else out
        return out

    def _finish(self, start, goal, repair: bool | RepairConfig) -> GuidanceMap:
        """``connected(start, goal)`` when asked for and both points are given."""
        if repair is False or start is None or goal is None:
            return self
        return self.connected(start, goal, repair if isinstance(repair, RepairConfig) else None)

    # ------------------------------------------------------------------ sources
    @classmethod
    def from_array(
        cls,
        prob: np.ndarray,
        grid: OccupancyGrid,
        start: tuple[float, float] | None = None,
        goal: tuple[float, float] | None = None,
        repair: bool | RepairConfig = True,
        **kw,
    ) -> GuidanceMap:
        """From an (H, W) array of the grid's shape (rows as the grid's: row 0 is ``y`` =
        origin). With ``start`` and ``goal``, made connected unless ``repair`` is False (see
        :meth:`connected`; ``use_guidance`` does the same with the setup's start and goal)."""
        return cls(prob, grid, **kw)._finish(start, goal, repair)

    @classmethod
    def from_image(cls, path: str | Path, grid: OccupancyGrid, **kw) -> GuidanceMap:
        """From an image. Colour images follow the paper's convention (guidance painted green
        over a white/black map): the value is ``(G - max(R, B)) / 255`` clipped to [0, 1], so
        white, black, blue and red pixels give 0 and pure green gives 1. Grayscale images give
        ``value / 255`` (16-bit images: ``/ 65535``).

        An image is a picture of the map, top line first: on a ROS map (``grid.y_up``) it is
        flipped like the map's own image, so it lands where :meth:`from_npy` puts the same
        guidance given in array rows."""
        from .maps import read_image_file

        path = Path(path)
        raw = read_image_file(path, "guidance file")
        img = raw.astype(np.float32) / float(np.iinfo(raw.dtype).max)
        if img.ndim == 3 and img.shape[2] >= 3:
            b, g, r = img[:, :, 0], img[:, :, 1], img[:, :, 2]
            prob = np.clip(g - np.maximum(r, b), 0.0, 1.0)
        elif img.ndim == 2:
            prob = img
        else:
            raise LwplanError(f"guidance image {path} has unsupported shape {img.shape}")
        if grid.y_up:
            prob = prob[::-1]
        kw.setdefault("info", InferenceInfo(source=str(path)))
        return cls(prob, grid, **kw)

    @classmethod
    def from_npy(cls, path: str | Path, grid: OccupancyGrid, **kw) -> GuidanceMap:
        """From a ``.npy`` float array of the grid's shape (values in [0, 1], NaN = 0).

        Rows as :func:`~lwplan_ompl.load_map` returns them (the layout of ``grid.free`` and
        ``GuidanceMap.prob``; on a ROS map row 0 is the bottom line of the map image, as in a
        ``nav_msgs/OccupancyGrid``), so ``np.save(f, guidance.prob)`` reloads in place."""
        from .maps import read_npy_array

        path = Path(path)
        arr = read_npy_array(path, "guidance file", allow_nan=True, require_2d=False)
        kw.setdefault("info", InferenceInfo(source=str(path)))
        return cls(arr, grid, **kw)

    @classmethod
    def from_file(
        cls,
        path: str | Path,
        grid: OccupancyGrid,
        start: tuple[float, float] | None = None,
        goal: tuple[float, float] | None = None,
        repair: bool | RepairConfig = True,
        **kw,
    ) -> GuidanceMap:
        """From ``.npy`` (array rows, :meth:`from_npy`) or any image file (a picture,
        :meth:`from_image`), picked by suffix. With ``start`` and ``goal``, made connected
        unless ``repair`` is False (see :meth:`connected`)."""
        path = Path(path)
        if path.is_dir():
            raise LwplanError(f"cannot read guidance file {path}: it is a directory")
        if not path.is_file():
            raise LwplanError(f"cannot read guidance file {path}: no such file")
        if path.suffix.lower() == ".npy":
            return cls.from_npy(path, grid, **kw)._finish(start, goal, repair)
        return cls.from_image(path, grid, **kw)._finish(start, goal, repair)

    @classmethod
    def from_model(
        cls,
        grid: OccupancyGrid,
        start: tuple[float, float],
        goal: tuple[float, float],
        checkpoint: str | Path | None = None,
        device: str = "cpu",
        backend: str = "auto",
        repair: bool | RepairConfig = True,
        input_size: int = INPUT_SIZE,
        native: bool = False,
        tta: bool = False,
    ) -> GuidanceMap:
        """From the generator network (the shipped default model unless ``checkpoint``).

        Args:
            grid: the map (any size: see ``input_size`` and :mod:`lwplan_ompl.model`).
            start, goal: world (x, y) in metres.
            checkpoint: a ``.pt`` file made by ``lwplan-train`` or an ``.onnx`` file made by
                ``lwplan-export-onnx``; None = the shipped default.
            device: "cpu" or "cuda".
            backend: "auto" (ONNX Runtime when it and an ``.onnx`` model are there, else
                PyTorch), "onnx" or "torch"; see :mod:`lwplan_ompl.backends`.
            repair: make the map join start and goal (:meth:`connected`; default on), or a
                :class:`~lwplan_ompl.repair.RepairConfig`; False = the network's raw map.
            input_size: every map is scaled onto an ``input_size`` square (the default, the
                training scale); with ``native``, maps whose longer side is at most this
                many cells keep their own resolution and larger ones are shrunk to it;
                cells, a multiple of 16.
            native: native-resolution input instead of the fixed square (less accurate with
                the shipped model: MODEL_CARD.md, "Native resolution").
            tta: average the network's maps of the task's symmetric views (8 passes in one
                batch; :mod:`nets.tta`): more accurate, several times the inference time.

        Returns:
            The predicted map; ``info.inference_time_s`` is the wall time of this call after
            the model is loaded (prediction, repair and the maps' set-up),
            ``info.input_shape`` the network input's size.
        """
        from .backends import load_runner
        from .model import predict_guidance

        load_runner(checkpoint, backend, device)  # once per process: not part of the map's cost
        t0 = time.perf_counter()
        gm = predict_guidance(
            grid,
            start,
            goal,
            checkpoint=checkpoint,
            device=device,
            backend=backend,
            input_size=input_size,
            native=native,
            tta=tta,
        )
        out = gm._finish(start, goal, repair)
        # everything this call spent after loading the model (the repaired map's set-up
        # included, which the repair's own time leaves out): what a caller waits for
        out.info = replace(out.info, inference_time_s=time.perf_counter() - t0)
        return out

    @classmethod
    def from_model_async(
        cls,
        grid: OccupancyGrid,
        start: tuple[float, float],
        goal: tuple[float, float],
        **kw,
    ) -> GuidanceFuture:
        """Start :meth:`from_model` in a background thread and return at once.

        Hand the result to :func:`lwplan_ompl.use_guidance`: the planner starts at once with
        uniform sampling and switches to the guidance map at its next sample batch after the
        map is ready (see :class:`GuidanceFuture`). Same arguments as :meth:`from_model`.
        """
        # load (and check) the model here, so that a bad model file fails in the caller
        from .backends import load_runner

        load_runner(kw.get("checkpoint"), kw.get("backend", "auto"), kw.get("device", "cpu"))
        return GuidanceFuture(lambda: cls.from_model(grid, start, goal, **kw), grid)

    @classmethod
    def route(
        cls,
        grid: OccupancyGrid,
        start: tuple[float, float],
        goal: tuple[float, float],
        config: RepairConfig | None = None,
    ) -> GuidanceMap:
        """Learning-free guidance: the band along the shortest route from start to goal.

        The band the connectivity repair adds (:func:`~lwplan_ompl.repair.route_band`): the
        shortest route over free cells (16 neighbours where the compiled part is in use, see
        :mod:`lwplan_ompl.repair`) pulled taut into straight collision-free segments, painted
        ``config.band_cells`` cells wide (default 3) on free cells; every guided draw lands
        uniformly on the band. No network: a grid search of a few
        milliseconds that tells a planner which way round the obstacles the shortest path goes,
        so it is the baseline a learned map has to beat. Maps of more than
        ``config.large_cells`` cells (default 1024 x 1024) are routed on blocks of
        ``ceil(longer side / config.large_side)`` cells and the band is the route's blocks.

        Cost (``python -m benchmarks.route_speed``, ``benchmarks/results/route_speed.json``,
        with the compiled route search): 2.4-4.4 ms on 201 x 201 maps, 4 ms on a 256 x 256 street
        map, 41-63 ms on 512 x 512 mazes, 0.2 s on a 4000 x 4000 map; the time is in
        ``info.inference_time_s``. The map is made for this start and goal: ``use_guidance``
        finds it connected and does not repair it again.

        Args:
            grid: the map the planner sees (robot radius already applied).
            start, goal: world (x, y), metres.
            config: band width and search settings (default
                :class:`~lwplan_ompl.repair.RepairConfig`).

        Returns:
            The map (``info.source`` "route", ``info.band_added`` True).

        Raises:
            LwplanError: start or goal outside the map or in an obstacle, or start and goal in
                different free components (no path exists); checked before any search.
        """
        t0 = time.perf_counter()
        cfg = config or RepairConfig()
        rep = route_band(grid, start, goal, cfg)
        return cls.band_map(rep.band, grid, start, goal, cfg, t0=t0)

    @classmethod
    def band_map(
        cls,
        band: np.ndarray,
        grid: OccupancyGrid,
        start: tuple[float, float],
        goal: tuple[float, float],
        config: RepairConfig | None = None,
        t0: float | None = None,
        made: float = 0.0,
    ) -> GuidanceMap:
        """A route band (an (H, W) bool array, :meth:`route`'s ``band``) as the map
        :meth:`route` returns: every guided draw on it, made for this start and goal (so
        ``use_guidance`` does not repair it). ``info.inference_time_s`` is ``made`` seconds,
        or the time since ``t0`` (``time.perf_counter()``) when that is given."""
        gm = cls(band.astype(np.float32), grid, band=band, route_share=1.0)
        if t0 is not None:
            made = time.perf_counter() - t0
        gm.info = InferenceInfo(
            source="route",
            inference_time_s=made,
            band_added=True,
            repair_time_s=made,
            was_connected=True,
        )
        gm._made_for(start, goal, config or RepairConfig(), RepairConfig())
        return gm

    def _made_for(self, start, goal, *configs: RepairConfig) -> None:
        """Mark this map as made for ``start`` and ``goal`` under each repair configuration:
        :meth:`connected` (and so ``use_guidance``'s repair) returns the map itself."""
        for c in set(configs):
            key = (float(start[0]), float(start[1]), float(goal[0]), float(goal[1]), c)
            self._connected[key] = _ITSELF

    @classmethod
    def uniform(cls, grid: OccupancyGrid) -> GuidanceMap:
        """All free cells equally likely (useful as a control)."""
        return cls(grid.free, grid, threshold=0.0, info=InferenceInfo("uniform"))

    # ------------------------------------------------------------------ sampling
    def warn_if_uniform(self) -> None:
        """Warn once (at its first use) that this map has no mass and sampling is uniform."""
        if self.is_uniform and not self._warned:
            self._warned = True
            warnings.warn(
                f"guidance map ({self.info.source}) has no mass on free cells; "
                "falling back to uniform sampling (its draws count as uniform)",
                RuntimeWarning,
                stacklevel=3,
            )

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` world points.

        Args:
            n: number of points.
            rng: numpy Generator (the only source of randomness).

        Returns:
            (n, 2) float64 array of world (x, y) in metres.
        """
        g = self.grid
        table = self._table()
        if table is None:
            self.warn_if_uniform()
            x0, x1, y0, y1 = g.bounds
            return np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
        cells, cum = table
        u = rng.random(n) * cum[-1]
        idx = np.searchsorted(cum, u, side="right")
        np.minimum(idx, cum.size - 1, out=idx)
        rows, cols = np.divmod(cells[idx], g.width)
        jitter = rng.random((n, 2))
        x = g.origin[0] + (cols + jitter[:, 0]) * g.resolution
        y = g.origin[1] + (rows + jitter[:, 1]) * g.resolution
        return np.column_stack([x, y])

    def mass_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bool array: which world points fall in a cell with non-zero sampling weight."""
        g = self.grid
        rows, cols = g.world_to_cell(np.asarray(x), np.asarray(y))
        inside = (rows >= 0) & (rows < g.height) & (cols >= 0) & (cols < g.width)
        out = np.zeros(np.shape(rows), dtype=bool)
        out[inside] = self.support[rows[inside], cols[inside]]
        return out
