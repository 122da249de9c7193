"""``nav_msgs/OccupancyGrid`` <-> :class:`lwplan_ompl.OccupancyGrid`, read as nav2 reads it.

A ``nav_msgs/OccupancyGrid`` holds ``width * height`` int8 cells, row-major, starting with the
cell at ``info.origin`` (the lower-left corner of the map when its orientation is identity),
each row going towards +x and the rows towards +y. That is already the project's layout (see
:mod:`lwplan_ompl.grid`: row 0 is the bottom row, world y up), so no row is flipped here; the
image flip happens only when a map file is read (:func:`map_file_values`).

Cell values, as nav2's static costmap layer reads them: -1 (255 as a byte) is unknown, an
obstacle unless ``unknown_is_free``; every other value at or above the occupied threshold is an
obstacle (so the out-of-spec values -2..-128, 254..128 as bytes, count as obstacles too);
the rest is free.

Only maps whose origin orientation is the identity are accepted: the project's grids are
axis-aligned with the frame, and a rotated map would need every pose rotated into it.

Nothing here imports rclpy; the functions that build messages import the message types when
called.
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import LwplanError
from ..grid import OccupancyGrid

#: The byte of an unknown cell (-1 as int8).
UNKNOWN_BYTE = 255

#: A quaternion component below this counts as zero when checking for an identity rotation.
_ROTATION_EPS = 1e-6


@dataclass(frozen=True, eq=False)
class MapSnapshot:
    """One received map, as it came (the grid for planning is derived per settings).

    Attributes:
        values: (H, W) uint8 cell bytes, row 0 at the origin (255 = unknown).
        resolution: metres per cell.
        origin: world (x, y) of the corner of cell (0, 0), metres.
        frame_id: the map's ``header.frame_id``.
        seq: how many maps the node had received when this one came (1 = the first).
    """

    values: np.ndarray
    resolution: float
    origin: tuple[float, float]
    frame_id: str
    seq: int = 0
    _grids: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in cells."""
        return (int(self.values.shape[0]), int(self.values.shape[1]))

    def grid(
        self, occupied_threshold: int, unknown_is_free: bool, robot_radius: float
    ) -> OccupancyGrid:
        """The planning grid under these settings (cached: a map is converted once per
        setting, not once per plan; the cache holds at most a few entries per map).

        Args:
            occupied_threshold: values >= this (1..100) are obstacles.
            unknown_is_free: -1 cells are free instead of obstacles.
            robot_radius: obstacles grown by this many metres.
        """
        key = (int(occupied_threshold), bool(unknown_is_free), float(robot_radius))
        hit = self._grids.get(key)
        if hit is None:
            free = free_cells(self.values, occupied_threshold, unknown_is_free)
            hit = OccupancyGrid(free, self.resolution, self.origin, self.frame_id, y_up=True)
            if robot_radius > 0:
                hit = hit.inflate(robot_radius)
            if len(self._grids) >= 4:
                self._grids.clear()
            self._grids[key] = hit
        return hit


def free_cells(values: np.ndarray, occupied_threshold: int, unknown_is_free: bool) -> np.ndarray:
    """Cell bytes -> bool free mask by the rules of the module docstring.

    Args:
        values: uint8 cell bytes (int8 values viewed unsigned).
        occupied_threshold: 1..100.
        unknown_is_free: whether 255 (-1) is free.
    """
    free = values < np.uint8(occupied_threshold)
    if unknown_is_free:
        free |= values == UNKNOWN_BYTE
    return free


def is_identity_rotation(x: float, y: float, z: float, w: float) -> bool:
    """True when the quaternion (x, y, z, w) is a rotation by 0 (w of either sign)."""
    return (
        all(math.isfinite(v) for v in (x, y, z, w))
        and max(abs(x), abs(y), abs(z)) < _ROTATION_EPS
        and abs(w) > _ROTATION_EPS
    )


def yaw_of(q) -> float:
    """Yaw (rotation about z), radians, of a ``geometry_msgs/Quaternion``-like object; 0 for
    the all-zero quaternion that an unset message holds."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    if x == y == z == w == 0.0:
        return 0.0
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def snapshot_from_msg(msg, max_cells: int, seq: int = 0) -> MapSnapshot:
    """Check a ``nav_msgs/OccupancyGrid`` and keep its cells (see :func:`make_snapshot`)."""
    info = msg.info
    pos, q = info.origin.position, info.origin.orientation
    return make_snapshot(
        int(info.width),
        int(info.height),
        float(info.resolution),
        (float(pos.x), float(pos.y)),
        (float(q.x), float(q.y), float(q.z), float(q.w)),
        msg.data,
        str(msg.header.frame_id),
        max_cells,
        seq,
    )


def make_snapshot(
    width: int,
    height: int,
    resolution: float,
    origin: tuple[float, float],
    orientation: tuple[float, float, float, float],
    data,
    frame_id: str,
    max_cells: int,
    seq: int = 0,
) -> MapSnapshot:
    """Check a map's fields and keep its cells.

    Args:
        width, height: cells.
        resolution: metres per cell.
        origin: world (x, y) of the origin cell's corner, metres.
        orientation: the origin's quaternion (x, y, z, w).
        data: ``width * height`` int8 cells in message order (any buffer: bytes, array('b')).
        frame_id: the map's frame.
        max_cells: refuse larger maps (checked before the cells are copied).
        seq: stored in the snapshot.

    Raises:
        LwplanError: fewer than 2 x 2 or more than ``max_cells`` cells, ``width * height``
            different from the data's length, a resolution that is not a positive finite
            number, an origin that is not finite, or a rotated origin.
    """
    w, h = int(width), int(height)
    if w < 2 or h < 2:
        raise LwplanError(f"map is {w} x {h} cells; need at least 2 x 2")
    if w * h > max_cells:
        raise LwplanError(f"map is {w} x {h} = {w * h} cells, more than max_cells = {max_cells}")
    n = len(data)
    if n != w * h:
        raise LwplanError(f"map data has {n} cells, but width x height = {w} x {h} = {w * h}")
    res = float(resolution)
    if not (math.isfinite(res) and res > 0):
        raise LwplanError(f"map resolution must be a positive number of metres, got {res}")
    ox, oy = float(origin[0]), float(origin[1])
    if not (math.isfinite(ox) and math.isfinite(oy)):
        raise LwplanError(f"map origin ({ox}, {oy}) is not finite")
    qx, qy, qz, qw = (float(v) for v in orientation)
    if not is_identity_rotation(qx, qy, qz, qw):
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        raise LwplanError(
            f"map origin is rotated (yaw {yaw:.4g} rad, quaternion {qx:g} {qy:g} {qz:g} "
            f"{qw:g}); only maps with an identity origin orientation are supported"
        )
    values = np.frombuffer(data, dtype=np.uint8, count=n).reshape(h, w).copy()
    return MapSnapshot(values, res, (ox, oy), str(frame_id), seq)


def map_file_values(path: str | Path) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """A ROS map_server map file as the cells map_server would publish.

    Args:
        path: the ``.yaml`` file (with its image).

    Returns:
        ``(values, resolution, (x, y, yaw))``: (H, W) int8 cells in message order (row 0 at
        the origin, i.e. the image's bottom line), metres per cell, and the YAML's origin.

    Raises:
        LwplanError: see :func:`lwplan_ompl.maps.read_ros_yaml`.
    """
    from ..maps import read_image_file, read_ros_yaml, ros_cell_values

    meta = read_ros_yaml(path)
    values = ros_cell_values(read_image_file(meta.image, "map image"), meta)
    return np.ascontiguousarray(values[::-1]), meta.resolution, meta.origin


def quaternion_from_yaw(yaw: float):
    """A ``geometry_msgs/Quaternion`` for a rotation by ``yaw`` radians about z."""
    from geometry_msgs.msg import Quaternion

    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def occupancy_msg(
    values: np.ndarray,
    resolution: float,
    origin: tuple[float, float, float],
    frame_id: str,
    stamp=None,
):
    """A ``nav_msgs/OccupancyGrid`` of int8 cells in message order.

    Args:
        values: (H, W) int8 (or uint8 bytes) cells, row 0 at the origin.
        resolution: metres per cell.
        origin: (x, y, yaw) of the origin cell's corner, metres and radians.
        frame_id: the header's frame.
        stamp: ``builtin_interfaces/Time`` for the header and ``map_load_time`` (None: 0).
    """
    from nav_msgs.msg import OccupancyGrid as GridMsg

    cells = np.ascontiguousarray(values)
    msg = GridMsg()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
        msg.info.map_load_time = stamp
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = int(cells.shape[0]), int(cells.shape[1])
    msg.info.origin.position.x = float(origin[0])
    msg.info.origin.position.y = float(origin[1])
    msg.info.origin.orientation = quaternion_from_yaw(float(origin[2]))
    msg.data = array.array("b", cells.astype(np.int8, copy=False).tobytes())
    return msg


def guidance_values(prob: np.ndarray, free: np.ndarray) -> np.ndarray:
    """A guidance map as int8 cells for an ``OccupancyGrid`` display: ``round(100 p)`` on
    free cells, -1 (unknown, drawn apart by RViz) on obstacles."""
    out = np.rint(np.clip(prob, 0.0, 1.0) * 100.0).astype(np.int8)
    out[~free] = -1
    return out
