"""Size limits checked before any decoding, and the bounded YAML reader.

A map is refused from its header (PNG/PGM/BMP/JPEG/TIFF image header, the Moving AI
``height``/``width`` lines, the ``.npy`` header, the ROS YAML's image) when it has more cells
than :func:`max_cells` allows, so a 950 KB PNG that would decode to 30,000 x 30,000 pixels
costs a few bytes of reading, not gigabytes. Planning needs several arrays of the map's size
(the free mask, the guidance weights, their cumulative sums), so the limit is one on memory.

* Map cells: :data:`DEFAULT_MAX_CELLS` (150 million, e.g. 12,000 x 12,000; a 10,000 x 10,000
  map passes, 20,000 x 20,000 does not); raise it with the environment variable
  ``LWPLAN_MAX_CELLS`` (a positive integer).
* Network input cells (``--input-size N`` makes an ``N x N`` input):
  :data:`DEFAULT_MAX_INPUT_CELLS` (1024 x 1024); raise it with ``LWPLAN_MAX_INPUT_CELLS``. The
  network's activations take roughly 0.5 KB per input cell, so 4096 x 4096 needs over 8 GB.

YAML (ROS ``map_server`` files) is read with PyYAML's safe loader, at most
:data:`MAX_YAML_BYTES` bytes, :data:`MAX_YAML_DEPTH` levels of nesting, :data:`MAX_YAML_ALIASES`
aliases and :data:`MAX_YAML_NODES` nodes counted with every alias expanded: a "billion laughs" document (nested aliases that expand to
billions of nodes) is refused after composing its few hundred nodes, and nothing ever expands
it (error messages use :func:`short_repr`).

Standard library, PyYAML and :mod:`nets.input_limit` (the network input's limit, shared with
the training tools) only; no OMPL.
"""

from __future__ import annotations

import os
import reprlib
import struct
from pathlib import Path

from nets.input_limit import (
    DEFAULT_MAX_INPUT_CELLS,
    MAX_INPUT_CELLS_ENV,
    env_cells,
    input_size_problem,
)

from .errors import LwplanError

#: Default largest map, in cells (rows x columns).
DEFAULT_MAX_CELLS = 150_000_000
#: The environment variable that raises (or lowers) it; the network input's limit
#: (:data:`DEFAULT_MAX_INPUT_CELLS`, ``--input-size`` squared, and ``LWPLAN_MAX_INPUT_CELLS``)
#: lives in :mod:`nets.input_limit`, shared with the training tools.
MAX_CELLS_ENV = "LWPLAN_MAX_CELLS"

#: Largest YAML file read, in bytes (a ROS map's YAML is a few hundred bytes).
MAX_YAML_BYTES = 1 << 20
#: Most aliases (``*name``) a YAML document may use.
MAX_YAML_ALIASES = 100
#: Most nodes a YAML document may hold with its aliases expanded.
MAX_YAML_NODES = 100_000
#: Deepest nesting of lists and mappings in a YAML document (a ROS map's is 2).
MAX_YAML_DEPTH = 64

_REPR = reprlib.Repr()
_REPR.maxstring = 60
_REPR.maxother = 60
_REPR.maxlist = _REPR.maxdict = _REPR.maxtuple = 6
_REPR.maxlevel = 3


def short_repr(value: object) -> str:
    """``repr`` cut to a few dozen characters, for error messages about user data (never
    walks more than a handful of items, so a shared or self-referencing structure is cheap)."""
    return _REPR.repr(value)


def _env_limit(name: str, default: int) -> int:
    try:
        return env_cells(name, default)
    except ValueError as exc:
        raise LwplanError(str(exc)) from None


def max_cells() -> int:
    """The largest map allowed, in cells: ``LWPLAN_MAX_CELLS`` or :data:`DEFAULT_MAX_CELLS`.

    Raises:
        LwplanError: the variable is set but not a positive integer.
    """
    return _env_limit(MAX_CELLS_ENV, DEFAULT_MAX_CELLS)


def max_input_cells() -> int:
    """The largest network input allowed, in cells: ``LWPLAN_MAX_INPUT_CELLS`` or
    :data:`DEFAULT_MAX_INPUT_CELLS`."""
    return _env_limit(MAX_INPUT_CELLS_ENV, DEFAULT_MAX_INPUT_CELLS)


def check_map_cells(height: int, width: int, what: str) -> None:
    """Refuse a map of ``height x width`` cells over :func:`max_cells`, before it is read.

    Args:
        height, width: the size the header states, in cells.
        what: names the file for the message, e.g. "map file big.png".

    Raises:
        LwplanError: one line naming the size, the limit and how to raise it.
    """
    cells = int(height) * int(width)
    limit = max_cells()
    if cells > limit:
        raise LwplanError(
            f"{what} is {int(height)} x {int(width)} = {cells:,} cells, over the limit of "
            f"{limit:,} cells; set {MAX_CELLS_ENV}={cells} to allow it (planning takes "
            "tens of bytes of memory per cell)"
        )


def check_input_size(size: int, what: str = "--input-size") -> None:
    """Refuse a network input of ``size x size`` cells over :func:`max_input_cells`.

    Raises:
        LwplanError: one line naming the size, the limit and how to raise it.
    """
    try:
        problem = input_size_problem(size, what)
    except ValueError as exc:
        raise LwplanError(str(exc)) from None
    if problem:
        raise LwplanError(problem)


# ------------------------------------------------------------------ image headers
def _pnm_size(head: bytes) -> tuple[int, int] | None:
    if head[:2] == b"P7":  # PAM: WIDTH/HEIGHT lines
        fields = dict(
            line.split(None, 1) for line in head.split(b"\n")[1:] if len(line.split(None, 1)) == 2
        )
        try:
            return int(fields[b"HEIGHT"]), int(fields[b"WIDTH"])
        except (KeyError, ValueError):
            return None
    tokens: list[int] = []
    i = 2
    while len(tokens) < 2 and i < len(head):
        c = head[i : i + 1]
        if c == b"#":
            j = head.find(b"\n", i)
            i = len(head) if j < 0 else j + 1
        elif c.isspace():
            i += 1
        else:
            j = i
            while j < len(head) and head[j : j + 1].isdigit():
                j += 1
            if j == i:
                return None
            tokens.append(int(head[i:j]))
            i = j
    return (tokens[1], tokens[0]) if len(tokens) == 2 else None


def _jpeg_size(fh) -> tuple[int, int] | None:
    fh.seek(2)
    sof = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}
    for _ in range(10_000):  # markers before the frame header; bounded for broken files
        byte = fh.read(1)
        while byte and byte != b"\xff":
            byte = fh.read(1)
        while byte == b"\xff":
            byte = fh.read(1)
        if not byte:
            return None
        marker = byte[0]
        if marker in (0x01, *range(0xD0, 0xDA)):
            continue
        raw = fh.read(2)
        if len(raw) < 2:
            return None
        length = struct.unpack(">H", raw)[0]
        if marker in sof:
            data = fh.read(5)
            if len(data) < 5:
                return None
            h, w = struct.unpack(">HH", data[1:5])
            return h, w
        fh.seek(length - 2, 1)
    return None


def _tiff_size(fh, head: bytes) -> tuple[int, int] | None:
    order = "<" if head[:2] == b"II" else ">"
    if struct.unpack(order + "H", head[2:4])[0] != 42:
        return None  # BigTIFF and others: not read here
    fh.seek(struct.unpack(order + "I", head[4:8])[0])
    raw = fh.read(2)
    if len(raw) < 2:
        return None
    dims: dict[int, int] = {}
    for _ in range(min(struct.unpack(order + "H", raw)[0], 4096)):
        entry = fh.read(12)
        if len(entry) < 12:
            break
        tag, kind = struct.unpack(order + "HH", entry[:4])
        if tag in (256, 257):
            fmt = order + ("H" if kind == 3 else "I")
            dims[tag] = struct.unpack(fmt, entry[8 : 8 + struct.calcsize(fmt)])[0]
    if 256 in dims and 257 in dims:
        return dims[257], dims[256]
    return None


def image_header_size(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """``(height, width)`` in pixels from an image file's header, without decoding it.

    Reads PNG, PGM/PPM/PBM/PAM, BMP, JPEG and (classic) TIFF headers: a few bytes, or for JPEG
    the marker lengths up to the frame header.

    Returns:
        The size, or None when the header is not one of those or cannot be read (the decoder
        then reports the file).
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
            if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
                w, h = struct.unpack(">II", head[16:24])
                return h, w
            if head[:1] == b"P" and head[1:2] in b"1234567" and len(head) > 2:
                return _pnm_size(head)
            if head[:2] == b"BM" and len(head) >= 26:
                if struct.unpack("<I", head[14:18])[0] == 12:
                    w, h = struct.unpack("<HH", head[18:22])
                else:
                    w, h = struct.unpack("<ii", head[18:26])
                return abs(h), abs(w)
            if head[:2] == b"\xff\xd8":
                return _jpeg_size(fh)
            if head[:4] in (b"II*\x00", b"MM\x00*"):
                return _tiff_size(fh, head)
    except (OSError, struct.error):
        return None
    return None


def check_image_cells(path: str | os.PathLike[str], what: str) -> None:
    """:func:`check_map_cells` on an image file's header size (nothing when it has none)."""
    size = image_header_size(path)
    if size is not None:
        check_map_cells(size[0], size[1], f"{what} {Path(path)}")


# ------------------------------------------------------------------ YAML
def _expanded_nodes(root, limit: int) -> int:
    """Nodes under ``root`` with every alias expanded (shared nodes counted each time they
    are reached), stopping as soon as the count passes ``limit``."""
    import yaml

    memo: dict[int, int] = {}
    order: list = []
    stack = [root]
    seen: set[int] = set()
    while stack:  # post-order without recursion (documents may nest deeply)
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        order.append(node)
        if isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)
        elif isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                stack.extend((k, v))
    for node in reversed(order):
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [n for kv in node.value for n in kv]
        else:
            children = []
        total = 1 + sum(memo.get(id(c), 1) for c in children)
        memo[id(node)] = min(total, limit + 1)
    return memo.get(id(root), 1)


def load_yaml_bounded(text: str, what: str) -> object:
    """Parse a YAML document safely within :data:`MAX_YAML_BYTES`, :data:`MAX_YAML_ALIASES`
    and :data:`MAX_YAML_NODES` (module docstring).

    Args:
        text: the document.
        what: names the file for the messages, e.g. "map file maps/office.yaml".

    Returns:
        The plain Python value (dicts, lists, strings, numbers, ...).

    Raises:
        LwplanError: invalid YAML, or a document over one of the bounds.
    """
    import yaml

    if len(text) > MAX_YAML_BYTES:
        raise LwplanError(
            f"cannot read {what}: {len(text):,} characters of YAML, more than the "
            f"{MAX_YAML_BYTES:,} a map file may have"
        )
    loader_class = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when there
    aliases = depth = deepest = 0
    try:
        for event in yaml.parse(text, loader_class):
            if isinstance(event, yaml.AliasEvent):
                aliases += 1
            elif isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                depth += 1
                deepest = max(deepest, depth)
                if depth > MAX_YAML_DEPTH:
                    break
            elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                depth -= 1
    except yaml.YAMLError:
        raise LwplanError(f"cannot read {what}: not valid YAML") from None
    if deepest > MAX_YAML_DEPTH:
        raise LwplanError(
            f"cannot read {what}: the YAML is nested more than {MAX_YAML_DEPTH} levels deep"
        )
    if aliases > MAX_YAML_ALIASES:
        raise LwplanError(
            f"cannot read {what}: the YAML uses {aliases} aliases, more than the "
            f"{MAX_YAML_ALIASES} allowed"
        )
    loader = loader_class(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_nodes(node, MAX_YAML_NODES) > MAX_YAML_NODES:
            raise LwplanError(
                f"cannot read {what}: the YAML expands to more than {MAX_YAML_NODES:,} nodes "
                "(nested aliases)"
            )
        return loader.construct_document(node)
    except yaml.YAMLError:
        raise LwplanError(f"cannot read {what}: not valid YAML") from None
    finally:
        loader.dispose()
