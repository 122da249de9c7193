"""Map loaders: images (paper convention, MP dataset), ROS map_server YAML+PGM, Moving AI
``.map`` and ``.npy`` arrays, all returning an :class:`~lwplan_ompl.grid.OccupancyGrid`.

Pixel rules:

* grayscale image (PNG/JPG/PGM/BMP, MP dataset): a pixel is free when its value is >= 128
  (white free, black obstacle);
* colour image in the paper's convention (white free, black obstacle, blue start, red goal,
  green guidance): a pixel is an obstacle when all of its channels are < 128, so the coloured
  marks of a task image count as free;
* ROS ``map_server`` YAML: ``p = (255 - v) / 255`` (or ``v / 255`` with ``negate: 1``); occupied
  when ``p > occupied_thresh``, free when ``p < free_thresh``, unknown otherwise. Unknown cells
  are treated as occupied (a planner must not drive through unmapped space). Rows are flipped so
  that world y points up, as in ROS;
* Moving AI ``.map``: ``.``, ``G`` and ``S`` are passable, ``@``, ``O``, ``T`` and ``W`` are blocked;
* ``.npy``: a 2-D array, non-zero = free.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import cv2
import numpy as np

from .errors import LwplanError
from .grid import OccupancyGrid

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".tif", ".tiff"}
MAP_SUFFIXES = IMAGE_SUFFIXES | {".yaml", ".yml", ".map", ".npy"}

_MOVINGAI_FREE = set(".GS")
_MOVINGAI_BLOCKED = set("@OTW")


def _read_image(path: Path) -> np.ndarray:
    data = np.fromfile(str(path), dtype=np.uint8) if path.is_file() else None
    if data is None:
        raise LwplanError(f"cannot read map file {path}: no such file")
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise LwplanError(f"cannot read map file {path}: not a readable image")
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


def load_ros_map(path: str | Path) -> OccupancyGrid:
    """ROS ``map_server`` YAML (with its PGM/PNG image) -> grid in ROS's world frame."""
    import yaml

    path = Path(path)
    try:
        meta = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise LwplanError(f"cannot read map file {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError:
        raise LwplanError(f"cannot read map file {path}: not valid YAML") from None
    if not isinstance(meta, dict) or "image" not in meta or "resolution" not in meta:
        raise LwplanError(f"ROS map {path} needs the keys 'image' and 'resolution'")
    try:
        resolution = float(meta["resolution"])
        origin = [float(v) for v in meta.get("origin", [0.0, 0.0, 0.0])]
        negate = int(meta.get("negate", 0))
        occ_t = float(meta.get("occupied_thresh", 0.65))
        free_t = float(meta.get("free_thresh", 0.196))
    except (TypeError, ValueError):
        raise LwplanError(f"ROS map {path} has a non-numeric resolution/origin/threshold") from None
    if len(origin) < 2:
        raise LwplanError(f"ROS map {path}: origin must be [x, y, yaw]")
    if len(origin) > 2 and abs(origin[2]) > 1e-9:
        warnings.warn(f"ROS map {path}: origin yaw {origin[2]} is ignored", stacklevel=2)
    image_path = Path(str(meta["image"]))
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    img = _read_image(image_path)
    if img.ndim == 3:
        img = img[:, :, :3].mean(axis=2)
    v = img.astype(np.float64)
    p = v / 255.0 if negate else (255.0 - v) / 255.0
    free = p < free_t
    free &= ~(p > occ_t)
    return OccupancyGrid(
        free[::-1].copy(), resolution, (origin[0], origin[1]), path.stem, y_up=True
    )


def load_movingai_map(path: str | Path, resolution: float = 1.0) -> OccupancyGrid:
    """Moving AI ``.map`` (``type``/``height``/``width``/``map`` header) -> grid."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise LwplanError(f"cannot read map file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise LwplanError(f"cannot read map file {path}: not a text .map file") from None
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip().lower() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0].lower()] = parts[1]
        i += 1
    try:
        h, w = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise LwplanError(f"Moving AI map {path}: missing or bad 'height'/'width' header") from None
    rows = [ln.rstrip("\r\n") for ln in lines[i + 1 : i + 1 + h]]
    if len(rows) != h or any(len(r) < w for r in rows):
        raise LwplanError(
            f"Moving AI map {path}: expected {h} rows of {w} cells, file is truncated"
        )
    chars = np.array([list(r[:w]) for r in rows])
    unknown = set(np.unique(chars)) - _MOVINGAI_FREE - _MOVINGAI_BLOCKED
    if unknown:
        raise LwplanError(f"Moving AI map {path}: unknown cell characters {sorted(unknown)}")
    free = np.isin(chars, list(_MOVINGAI_FREE))
    return OccupancyGrid(free, resolution, (0.0, 0.0), path.stem)


def load_npy_map(path: str | Path, resolution: float = 1.0) -> OccupancyGrid:
    """``.npy`` 2-D array (non-zero = free) -> grid."""
    path = Path(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise LwplanError(f"cannot read map file {path}: {exc}") from None
    return OccupancyGrid(np.asarray(arr) != 0, resolution, (0.0, 0.0), path.stem)


def load_map(
    path: str | Path, resolution: float | None = None, robot_radius: float = 0.0
) -> OccupancyGrid:
    """Load any supported map file, picking the loader by suffix.

    Args:
        path: ``.png/.jpg/.jpeg/.bmp/.pgm/.tif`` image, ROS ``.yaml``, Moving AI ``.map`` or ``.npy``.
        resolution: metres per cell for formats that carry none (images, ``.map``, ``.npy``);
            default 1.0. Ignored for ROS YAML, which states its own.
        robot_radius: obstacles are inflated by this many metres (0 = point robot).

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
        grid = load_ros_map(path)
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
