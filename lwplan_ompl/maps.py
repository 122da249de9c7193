"""Map loaders: images (paper convention, MP dataset), ROS map_server YAML+PGM, Moving AI
``.map`` and ``.npy`` arrays, all returning an :class:`~lwplan_ompl.grid.OccupancyGrid`.

Pixel rules:

* grayscale image (PNG/JPG/PGM/BMP, MP dataset): a pixel is free when its value is >= 128
  (white free, black obstacle);
* colour image in the paper's convention (white free, black obstacle, blue start, red goal,
  green guidance): a pixel is an obstacle when all of its channels are < 128, so the coloured
  marks of a task image count as free;
* ROS ``map_server`` YAML: read as nav2's ``map_server`` reads it (see :func:`ros_cell_values`),
  ``mode`` ``trinary`` (default), ``scale`` or ``raw``. A cell whose value is 0 is free, 100 is
  occupied; everything else (unknown, -1, and the graded values of ``scale``/``raw``) counts
  as an obstacle unless ``unknown_free=True`` (a planner must not drive through unmapped
  space). Rows are flipped so that world y points up, as in ROS;
* Moving AI ``.map``: ``.``, ``G`` and ``S`` are passable, ``@``, ``O``, ``T`` and ``W`` are blocked;
* ``.npy``: a 2-D array of numbers (bool, integer or finite float), non-zero = free.

Arrays (``.npy`` maps and guidance, :attr:`OccupancyGrid.free`, ``GuidanceMap.from_array``) are
always in the rows :func:`load_map` returns: row ``i`` covers ``y`` from ``origin_y + i * res``.
For a ROS map that is the layout of a ``nav_msgs/OccupancyGrid`` (row 0 at the origin, the
bottom line of the image); image files are pictures (top line first) and are flipped on load.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .errors import LwplanError
from .grid import OccupancyGrid
from .limits import MAX_YAML_BYTES, check_image_cells, check_map_cells, load_yaml_bounded
from .limits import short_repr as _r

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".tif", ".tiff"}
MAP_SUFFIXES = IMAGE_SUFFIXES | {".yaml", ".yml", ".map", ".npy"}

_MOVINGAI_FREE = set(".GS")
_MOVINGAI_BLOCKED = set("@OTW")


def read_image_file(path: Path, what: str = "map file") -> np.ndarray:
    """Decode an image file as stored (maps and guidance images).

    Args:
        path: the file.
        what: what the file is, for the messages ("map file", "guidance file", ...).

    Returns:
        (H, W) or (H, W, C) uint8 or uint16 array, channels B, G, R(, A) as OpenCV gives them.

    Raises:
        LwplanError: a directory, a missing file, not a readable 8/16-bit image, or an image
            whose header states more cells than :func:`lwplan_ompl.limits.max_cells` (checked
            before decoding).
    """
    if path.is_dir():
        raise LwplanError(f"cannot read {what} {path}: it is a directory")
    if not path.is_file():
        raise LwplanError(f"cannot read {what} {path}: no such file")
    check_image_cells(path, what)
    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except OSError as exc:
        raise LwplanError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    try:
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    except cv2.error as exc:
        if exc.code == cv2.Error.StsNoMem:
            raise MemoryError(f"decoding {what} {path}") from None
        img = None
    if img is None:
        raise LwplanError(f"cannot read {what} {path}: not a readable image")
    if img.dtype not in (np.uint8, np.uint16) or img.ndim not in (2, 3):
        raise LwplanError(
            f"cannot read {what} {path}: unsupported image ({img.dtype}, shape {img.shape})"
        )
    return img


def _read_image(path: Path) -> np.ndarray:
    img = read_image_file(path)
    if img.dtype != np.uint8:  # 16-bit PNG etc.
        img = (img.astype(np.float64) / np.iinfo(img.dtype).max * 255).astype(np.uint8)
    return img


def image_to_free(img: np.ndarray) -> np.ndarray:
    """Image array (H, W) or (H, W, C) uint8 -> (H, W) bool free mask (rules in the module
    docstring; a 4th alpha channel is ignored)."""
    if img.ndim == 2:
        return img >= 128
    if img.ndim == 3:
        return img[:, :, :3].max(axis=2) >= 128
    raise LwplanError(f"image has unsupported shape {img.shape}")


def load_image_map(path: str | Path, resolution: float = 1.0) -> OccupancyGrid:
    """PNG/JPG/PGM/BMP image -> grid (row 0 = top line of the image, y down on screen)."""
    path = Path(path)
    free = image_to_free(_read_image(path))
    return OccupancyGrid(free, resolution, (0.0, 0.0), path.stem)


ROS_MODES = ("trinary", "scale", "raw")

#: Cell values of a ``nav_msgs/OccupancyGrid``.
ROS_FREE, ROS_OCCUPIED, ROS_UNKNOWN = 0, 100, -1


@dataclass(frozen=True)
class RosMapMeta:
    """The fields of a ROS ``map_server`` YAML file.

    Attributes:
        image: path of the map image (relative paths resolved against the YAML's folder).
        resolution: metres per cell.
        origin: (x, y, yaw) of the lower-left pixel's corner, metres and radians.
        mode: "trinary", "scale" or "raw".
        negate: True when black means free.
        occupied_thresh: occupancy above which a cell is occupied (0..1).
        free_thresh: occupancy below which a cell is free (0..1).
    """

    image: Path
    resolution: float
    origin: tuple[float, float, float]
    mode: str = "trinary"
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196


def _number(meta: dict, key: str, default: float | None, path: Path) -> float:
    value = meta.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LwplanError(f"ROS map {path}: '{key}' must be a number, got {_r(value)}")
    value = float(value)
    if not np.isfinite(value):
        raise LwplanError(f"ROS map {path}: '{key}' must be a finite number, got {value}")
    return value


def read_ros_yaml(path: str | Path) -> RosMapMeta:
    """Parse and check a ROS ``map_server`` YAML file.

    ``image`` and ``resolution`` are required; ``origin`` defaults to [0, 0, 0], ``mode`` to
    trinary, ``negate`` to 0, ``occupied_thresh`` to 0.65 and ``free_thresh`` to 0.196 (the
    values of ROS's map_server documentation).

    The YAML is read by :func:`lwplan_ompl.limits.load_yaml_bounded` (safe loader, bounded
    size and aliases) and messages quote values cut short, so a hostile document costs
    milliseconds.

    Raises:
        LwplanError: unreadable, binary or non-UTF-8 file, invalid or oversized YAML, a
            missing key, a non-numeric, NaN or out-of-range value, or an unknown ``mode``.
    """
    path = Path(path)
    try:
        if path.stat().st_size > MAX_YAML_BYTES:
            raise LwplanError(
                f"cannot read map file {path}: {path.stat().st_size:,} bytes, more than the "
                f"{MAX_YAML_BYTES:,} a ROS map YAML may have"
            )
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise LwplanError(f"cannot read map file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise LwplanError(f"cannot read map file {path}: not a UTF-8 text YAML file") from None
    meta = load_yaml_bounded(text, f"map file {path}")
    if not isinstance(meta, dict) or "image" not in meta or "resolution" not in meta:
        raise LwplanError(f"ROS map {path} needs the keys 'image' and 'resolution'")
    if not isinstance(meta["image"], str) or not meta["image"].strip():
        raise LwplanError(f"ROS map {path}: 'image' must be a file name, got {_r(meta['image'])}")
    resolution = _number(meta, "resolution", None, path)
    if resolution <= 0:
        raise LwplanError(f"ROS map {path}: 'resolution' must be > 0 metres, got {resolution}")
    origin = meta.get("origin", [0.0, 0.0, 0.0])
    if not isinstance(origin, list) or len(origin) not in (2, 3):
        raise LwplanError(f"ROS map {path}: 'origin' must be [x, y, yaw], got {_r(origin)}")
    origin_xyz = [_number({"origin": v}, "origin", None, path) for v in origin] + [0.0]
    mode = meta.get("mode", "trinary")
    if not isinstance(mode, str) or mode.lower() not in ROS_MODES:
        raise LwplanError(
            f"ROS map {path}: unknown mode {_r(mode)}; use one of {', '.join(ROS_MODES)}"
        )
    negate = meta.get("negate", 0)
    if not isinstance(negate, (bool, int)):
        raise LwplanError(f"ROS map {path}: 'negate' must be 0 or 1, got {_r(negate)}")
    thresholds = {}
    for key, default in (("occupied_thresh", 0.65), ("free_thresh", 0.196)):
        thresholds[key] = _number(meta, key, default, path)
        if not 0.0 <= thresholds[key] <= 1.0:
            raise LwplanError(f"ROS map {path}: '{key}' must be in [0, 1], got {thresholds[key]}")
    image = Path(meta["image"])
    return RosMapMeta(
        image=image if image.is_absolute() else path.parent / image,
        resolution=resolution,
        origin=(origin_xyz[0], origin_xyz[1], origin_xyz[2]),
        mode=mode.lower(),
        negate=bool(negate),
        **thresholds,
    )


def _cells_from_shade(shade: np.ndarray, opaque: np.ndarray | bool, meta: RosMapMeta) -> np.ndarray:
    """nav2's per-pixel rule on ``shade`` in [0, 1] (see :func:`ros_cell_values`)."""
    if meta.mode == "raw":
        value = np.rint(shade * 255.0)
        return np.where(value <= 100, value, ROS_UNKNOWN).astype(np.int8)
    occ = shade if meta.negate else 1.0 - shade
    out = np.full(occ.shape, ROS_UNKNOWN, np.int8)
    if meta.mode == "scale":
        span = meta.occupied_thresh - meta.free_thresh
        graded = np.rint((occ - meta.free_thresh) / span * 100.0) if span > 0 else occ * 0
        out[:] = np.clip(graded, 0, 100).astype(np.int8)
    out[occ < meta.free_thresh] = ROS_FREE
    out[occ > meta.occupied_thresh] = ROS_OCCUPIED
    if meta.mode == "scale":
        out[~np.broadcast_to(opaque, out.shape)] = ROS_UNKNOWN
    return out


def ros_cell_values(img: np.ndarray, meta: RosMapMeta) -> np.ndarray:
    """Image -> the int8 cell values nav2's ``map_server`` publishes, in image rows.

    ``shade`` is the mean of the colour channels divided by the largest pixel value (in
    trinary mode the alpha channel, opaque = largest, is averaged in as well, as nav2 does);
    ``occ = shade`` with ``negate`` and ``1 - shade`` otherwise.

    * trinary: 100 where ``occ > occupied_thresh``, 0 where ``occ < free_thresh``, else -1;
    * scale: -1 where the pixel is not opaque, otherwise as trinary but the cells between the
      thresholds get ``round(100 * (occ - free) / (occupied - free))``;
    * raw: ``round(255 * shade)`` (negate does not apply) where it is 0..100, else -1.

    Grayscale images (the usual PGM) go through a table of every possible pixel value, so a
    4000 x 4000 map costs one look-up per pixel.

    Args:
        img: (H, W) or (H, W, C) uint8/uint16 image as decoded (channels B, G, R(, A)).
        meta: the YAML's fields.

    Returns:
        (H, W) int8 array, row 0 = top line of the image.
    """
    top = float(np.iinfo(img.dtype).max)
    if img.ndim == 2 or img.shape[2] == 1:
        table = _cells_from_shade(np.arange(int(top) + 1) / top, True, meta)
        return table[img.reshape(img.shape[:2])]
    n = img.shape[2]
    has_alpha = n in (2, 4)
    colour = img[:, :, : n - 1] if has_alpha else img
    total = colour.sum(axis=2, dtype=np.float64)
    if colour.shape[2] == 1:
        total *= 3.0  # gray + alpha: the gray value stands for R, G and B
    if has_alpha:
        alpha = img[:, :, n - 1]
        opaque = alpha == top
        trinary = meta.mode == "trinary"
        shade = (total + alpha) / (4.0 * top) if trinary else total / (3.0 * top)
    else:
        opaque = True
        shade = total / (3.0 * top)
    return _cells_from_shade(shade, opaque, meta)


def load_ros_map(path: str | Path, unknown_free: bool = False) -> OccupancyGrid:
    """ROS ``map_server`` YAML (with its PGM/PNG image) -> grid in ROS's world frame.

    Args:
        path: the ``.yaml`` file.
        unknown_free: treat cells that are neither free (0) nor occupied (100) as free
            (default: as obstacles).

    Returns:
        The grid, rows flipped so that row 0 is the bottom line of the image (world y up) and
        cell (0, 0)'s corner is ROS's ``origin``.
    """
    path = Path(path)
    meta = read_ros_yaml(path)
    if abs(meta.origin[2]) > 1e-9:
        warnings.warn(f"ROS map {path}: origin yaw {meta.origin[2]} is ignored", stacklevel=2)
    values = ros_cell_values(read_image_file(meta.image, "map image"), meta)
    free = values != ROS_OCCUPIED if unknown_free else values == ROS_FREE
    return OccupancyGrid(free[::-1].copy(), meta.resolution, meta.origin[:2], path.stem, y_up=True)


def load_movingai_map(path: str | Path, resolution: float = 1.0) -> OccupancyGrid:
    """Moving AI ``.map`` (``type``/``height``/``width``/``map`` header) -> grid.

    The header's size is checked against :func:`lwplan_ompl.limits.max_cells` before the
    cells are read; the cells cost 4 bytes each while they are parsed.
    """
    path = Path(path)
    header: dict[str, str] = {}
    try:
        with open(path, encoding="utf-8") as fh:
            for line in fh:
                if line.strip().lower() == "map":
                    break
                parts = line.split()
                if len(parts) == 2:
                    header[parts[0].lower()] = parts[1]
            try:
                h, w = int(header["height"]), int(header["width"])
            except (KeyError, ValueError):
                raise LwplanError(
                    f"Moving AI map {path}: missing or bad 'height'/'width' header"
                ) from None
            if h < 1 or w < 1:
                raise LwplanError(f"Moving AI map {path}: bad size {h} x {w} in its header")
            check_map_cells(h, w, f"map file {path}")
            rows = [fh.readline().rstrip("\r\n") for _ in range(h)]
    except OSError as exc:
        raise LwplanError(f"cannot read map file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise LwplanError(f"cannot read map file {path}: not a text .map file") from None
    if any(len(r) < w for r in rows):
        raise LwplanError(
            f"Moving AI map {path}: expected {h} rows of {w} cells, file is truncated"
        )
    codes = np.frombuffer("".join(r[:w] for r in rows).encode("utf-32-le"), "<u4").reshape(h, w)
    unknown = {chr(c) for c in np.unique(codes)} - _MOVINGAI_FREE - _MOVINGAI_BLOCKED
    if unknown:
        raise LwplanError(f"Moving AI map {path}: unknown cell characters {sorted(unknown)}")
    free = np.isin(codes, [ord(c) for c in _MOVINGAI_FREE])
    return OccupancyGrid(free, resolution, (0.0, 0.0), path.stem)


def read_npy_array(
    path: str | Path, what: str, allow_nan: bool = False, require_2d: bool = True
) -> np.ndarray:
    """An array of real numbers from a ``.npy`` file (no pickles).

    Args:
        path: the file.
        what: "map file" or "guidance file", for the messages.
        allow_nan: accept NaN values (a guidance map treats them as 0).
        require_2d: refuse arrays that are not 2-D.

    Raises:
        LwplanError: unreadable file, pickled objects, text, complex numbers, NaN, not 2-D, or
            a header stating more cells than :func:`lwplan_ompl.limits.max_cells` (checked
            before the data is read).
    """
    path = Path(path)
    _check_npy_header(path, what)
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        reason = "it holds pickled objects" if "pickle" in str(exc) else str(exc)
        raise LwplanError(f"cannot read {what} {path}: {reason}") from None
    if not isinstance(arr, np.ndarray):
        raise LwplanError(f"cannot read {what} {path}: not a single .npy array")
    if arr.dtype.kind not in "biuf":
        raise LwplanError(
            f"{what} {path} must hold numbers, got an array of dtype {arr.dtype} "
            f"({'text' if arr.dtype.kind in 'US' else arr.dtype.kind})"
        )
    if require_2d and arr.ndim != 2:
        raise LwplanError(f"{what} {path} must be a 2-D array, got shape {arr.shape}")
    if not allow_nan and arr.dtype.kind == "f" and np.isnan(arr).any():
        raise LwplanError(f"{what} {path} has {int(np.isnan(arr).sum())} NaN cells")
    return arr


def _check_npy_header(path: Path, what: str) -> None:
    """Refuse an ``.npy`` array whose header states more cells than the limit."""
    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            read = (
                np.lib.format.read_array_header_1_0
                if version == (1, 0)
                else np.lib.format.read_array_header_2_0
            )
            shape = read(fh)[0]
    except (OSError, ValueError, EOFError, SyntaxError):
        return  # np.load reports it
    if len(shape) == 2:
        check_map_cells(shape[0], shape[1], f"{what} {path}")
    elif int(np.prod(shape, dtype=np.float64)) > 0:
        check_map_cells(int(np.prod(shape, dtype=np.float64)), 1, f"{what} {path}")


def load_npy_map(path: str | Path, resolution: float = 1.0) -> OccupancyGrid:
    """``.npy`` 2-D array (non-zero = free, rows as :func:`load_map` returns them) -> grid."""
    path = Path(path)
    arr = read_npy_array(path, "map file")
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise LwplanError(f"map file {path} has infinite cells")
    return OccupancyGrid(arr != 0, resolution, (0.0, 0.0), path.stem)


def load_map(
    path: str | Path,
    resolution: float | None = None,
    robot_radius: float = 0.0,
    unknown_free: bool = False,
) -> OccupancyGrid:
    """Load any supported map file, picking the loader by suffix.

    Args:
        path: ``.png/.jpg/.jpeg/.bmp/.pgm/.tif`` image, ROS ``.yaml``, Moving AI ``.map`` or ``.npy``.
        resolution: metres per cell for formats that carry none (images, ``.map``, ``.npy``);
            default 1.0. Ignored for ROS YAML, which states its own.
        robot_radius: obstacles are inflated by this many metres (0 = point robot).
        unknown_free: ROS maps only: cells that are neither free nor occupied (unknown, or
            graded in ``scale``/``raw`` mode) are free instead of obstacles.

    Raises:
        LwplanError: unreadable, truncated or unknown file, or a map smaller than 2x2 cells.
    """
    path = Path(path)
    if not path.exists():
        raise LwplanError(f"cannot read map file {path}: no such file")
    if path.is_dir():
        raise LwplanError(f"cannot read map file {path}: it is a directory")
    suffix = path.suffix.lower()
    res = 1.0 if resolution is None else resolution
    if suffix in IMAGE_SUFFIXES:
        grid = load_image_map(path, res)
    elif suffix in (".yaml", ".yml"):
        grid = load_ros_map(path, unknown_free=unknown_free)
    elif suffix == ".map":
        grid = load_movingai_map(path, res)
    elif suffix == ".npy":
        grid = load_npy_map(path, res)
    else:
        raise LwplanError(
            f"unknown map format {suffix or '(no suffix)'} for {path}; "
            f"use one of {', '.join(sorted(MAP_SUFFIXES))}"
        )
    if robot_radius:
        grid = grid.inflate(robot_radius)
    return grid


def list_map_files(root: str | os.PathLike[str]) -> list[str]:
    """The map files under a folder, recursively, as sorted POSIX paths relative to it.

    The one map-folder lister (``lwplan-datagen --maps``, ``lwplan-bench --maps``). Files
    whose suffix :func:`load_map` supports (:data:`MAP_SUFFIXES`) count; hidden files and folders
    (name starting with ``.``) do not, nor does an image that a ROS ``.yaml`` in the listing
    names as its ``image`` (it is part of that map).

    Args:
        root: the folder.
    """
    rootp = Path(root)
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(rootp):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for name in filenames:
            if not name.startswith(".") and Path(name).suffix.lower() in MAP_SUFFIXES:
                found.append(Path(dirpath) / name)
    referenced: set[Path] = set()
    for p in found:
        if p.suffix.lower() not in (".yaml", ".yml"):
            continue
        try:
            if p.stat().st_size > MAX_YAML_BYTES:
                continue  # load_map reports it
            meta = load_yaml_bounded(p.read_text(errors="replace"), f"map file {p}")
        except (OSError, LwplanError):
            continue  # load_map reports it
        if isinstance(meta, dict) and isinstance(meta.get("image"), str):
            image = Path(meta["image"])
            referenced.add((image if image.is_absolute() else p.parent / image).resolve())
    keep = [p for p in found if p.resolve() not in referenced]
    return sorted(p.relative_to(rootp).as_posix() for p in keep)
