"""``lwplan-export-onnx``: a generator checkpoint as an ONNX model for ONNX Runtime.

``lwplan-export-onnx CKPT [--out MODEL.onnx]`` loads a ``.pt`` checkpoint (``weights_only``),
exports it with PyTorch's ``torch.export``-based ONNX exporter (opset :data:`OPSET`, which the
project's onnxruntime >= 1.17 runs) with a dynamic batch and a dynamic height and width
(multiples of 16, up to :data:`MAX_SIDE` cells), writes the lwplan metadata of
:mod:`nets.onnx_format` (among it the checkpoint's ``model_version``, when it has one), then
runs the file in ONNX Runtime on a few random tasks at several sizes (square and not) and
compares it with PyTorch: if any output differs by more than the
tolerance (default :data:`DEFAULT_TOLERANCE`, 5e-4) nothing is written. The file is written
under a temporary name and renamed, so a failed export leaves nothing behind. Exit codes: 0 written, 2 bad input or an
export that failed or disagreed (one line on stderr).

``lwplan-train`` calls :func:`export_beside` at the end of training (``best.onnx`` beside
``best.pt``). Needs torch, onnx, onnxscript and onnxruntime (the ``train`` extra).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import os
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nets import onnx_format
from nets.encoding import encode_single_image, encode_task
from nets.fileio import atomic_path

PROG = "lwplan-export-onnx"
#: ONNX opset of the exported graph (the exporter's native one; onnxruntime >= 1.17 runs it).
OPSET = 18
#: Largest height/width the exported graph accepts, cells.
MAX_SIDE = 8192
#: (H, W) of the random tasks the export is checked on.
CHECK_SHAPES: tuple[tuple[int, int], ...] = ((64, 64), (128, 128), (80, 144))
#: Largest |ONNX Runtime - PyTorch| an export may show on the check tasks. Both run in
#: float32 and round differently: on 100 MP-map tasks each alone is up to 1.5e-4 (128 cells)
#: to 3.9e-4 (512 cells) from the same network run in float64
#: (``benchmarks/results/onnx_speed_model0.5.json``), and model 0.6's own check found 1.3e-4
#: at 128 cells, so 1e-4 refused faithful exports; a wrong operator or weight is off by far
#: more (tenths).
DEFAULT_TOLERANCE = 5e-4


class ExportError(ValueError):
    """The checkpoint cannot be exported, or the export disagrees with PyTorch (one line)."""


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_onnx` wrote.

    Attributes:
        path: the ``.onnx`` file.
        max_abs_diff: largest |ONNX Runtime - PyTorch| over the check tasks.
        checked_shapes: (H, W) of the check tasks.
        opset: ONNX opset of the graph.
        seconds: wall time of export and check.
    """

    path: Path
    max_abs_diff: float
    checked_shapes: tuple[tuple[int, int], ...]
    opset: int
    seconds: float


def check_tasks(input_kind: str, seed: int = 0) -> list[np.ndarray]:
    """Random encoded tasks, one per :data:`CHECK_SHAPES` entry.

    Maps hold random rectangular obstacles; start and goal are random free cells.

    Returns:
        ``(1, C, H, W)`` float32 arrays.
    """
    rng = np.random.default_rng(seed)
    out = []
    for h, w in CHECK_SHAPES:
        free = np.ones((h, w), dtype=bool)
        for _ in range(6):
            r, c = rng.integers(0, h - 4), rng.integers(0, w - 4)
            free[r : r + rng.integers(3, h // 3), c : c + rng.integers(3, w // 3)] = False
        cells = np.argwhere(free)
        (sr, sc), (gr, gc) = cells[rng.choice(len(cells), 2, replace=False)]
        encode = encode_task if input_kind == "dual" else encode_single_image
        out.append(encode(free, (sc + 0.5, sr + 0.5), (gc + 0.5, gr + 0.5))[None])
    return out


def _require(modules: Sequence[str]) -> None:
    missing = []
    for name in modules:
        try:
            __import__(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise ExportError(
            f"exporting to ONNX needs {', '.join(missing)} (pip install 'lwplan-ompl[train]')"
        )


def export_onnx(
    checkpoint: str | os.PathLike[str],
    out: str | os.PathLike[str],
    tolerance: float = DEFAULT_TOLERANCE,
    seed: int = 0,
) -> ExportResult:
    """Export a checkpoint to ONNX, check it against PyTorch, write it atomically.

    Args:
        checkpoint: ``.pt`` file made by ``lwplan-train`` (loaded with ``weights_only``).
        out: destination ``.onnx`` file (its folder must exist).
        tolerance: largest allowed |ONNX Runtime - PyTorch| on the check tasks.
        seed: seed of the check tasks.

    Returns:
        What was written.

    Raises:
        ExportError: missing packages, unreadable checkpoint, a failed export, or outputs that
            disagree (then nothing is written).
    """
    t0 = time.perf_counter()
    out = Path(out)
    if out.suffix.lower() != ".onnx":
        raise ExportError(f"--out {out}: the file name must end in .onnx")
    if not out.parent.is_dir():
        raise ExportError(f"--out {out}: folder {out.parent} does not exist")
    if not tolerance > 0:
        raise ExportError(f"--tolerance must be > 0, got {tolerance}")
    _require(("torch", "onnx", "onnxscript", "onnxruntime"))
    import onnxruntime as ort
    import torch
    from torch.export import Dim

    from nets.checkpoint import CheckpointError, _one_line, load_generator

    try:
        model, info = load_generator(checkpoint, device="cpu", channels_last=False, fuse_bn=False)
    except CheckpointError as exc:
        raise ExportError(str(exc)) from None
    input_kind = info.get("input_kind") or "dual"
    tasks = check_tasks(input_kind, seed)
    example = torch.from_numpy(np.concatenate([tasks[0], tasks[0]]))  # batch 2: stays dynamic
    side = MAX_SIDE // 16
    dims = {0: Dim("batch", min=1, max=1024)}
    dims.update({2: 16 * Dim("h16", min=1, max=side), 3: 16 * Dim("w16", min=1, max=side)})
    try:
        with (
            contextlib.redirect_stdout(io.StringIO()),
            warnings.catch_warnings(),
            _quiet_loggers(),
        ):
            warnings.simplefilter("ignore")
            program = torch.onnx.export(
                model,
                (example,),
                None,
                input_names=[onnx_format.INPUT_NAME],
                output_names=[onnx_format.OUTPUT_NAME],
                opset_version=OPSET,
                dynamo=True,
                dynamic_shapes=(dims,),
                external_data=False,
                optimize=True,
            )
    except Exception as exc:  # noqa: BLE001 - any exporter failure is one line for the user
        raise ExportError(
            f"checkpoint {checkpoint}: cannot export to ONNX ({_one_line(exc)})"
        ) from None
    meta = program.model.metadata_props
    meta[onnx_format.META_KIND] = onnx_format.KIND
    meta[onnx_format.META_INPUT_KIND] = input_kind
    meta[onnx_format.META_MODEL_NAME] = str(info.get("model_name") or "")
    meta[onnx_format.META_SOURCE_SHA256] = onnx_format.file_sha256(checkpoint)
    if info.get("model_version"):  # unversioned checkpoints export without the key
        meta[onnx_format.META_MODEL_VERSION] = info["model_version"]
    with atomic_path(out) as tmp:  # published only once it matches PyTorch
        program.save(str(tmp), external_data=False)
        opts = ort.SessionOptions()
        opts.log_severity_level = 3
        sess = ort.InferenceSession(str(tmp), opts, providers=["CPUExecutionProvider"])
        worst = 0.0
        with torch.inference_mode():
            for x in tasks:
                ref = model(torch.from_numpy(x)).numpy()
                got = sess.run(None, {onnx_format.INPUT_NAME: x})[0]
                if got.shape != ref.shape:
                    raise ExportError(
                        f"ONNX output shape {got.shape} differs from PyTorch's {ref.shape}"
                    )
                worst = max(worst, float(np.abs(got - ref).max()))
        if not worst <= tolerance:
            raise ExportError(
                f"checkpoint {checkpoint}: the ONNX model differs from PyTorch by {worst:.3g} "
                f"(> tolerance {tolerance:g}); nothing written"
            )
    shapes = tuple(x.shape[2:] for x in tasks)
    return ExportResult(out, worst, shapes, OPSET, time.perf_counter() - t0)


@contextlib.contextmanager
def _quiet_loggers():
    """Silence the exporter's progress and 'torchvision is not installed' log lines."""
    loggers = [logging.getLogger(n) for n in ("torch.onnx", "torch.export", "onnxscript")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    try:
        yield
    finally:
        for lg, lv in zip(loggers, levels, strict=True):
            lg.setLevel(lv)


def export_beside(checkpoint: str | os.PathLike[str], prog: str = "lwplan-train") -> Path | None:
    """Write ``X.onnx`` beside ``X.pt`` unless an export of exactly this file is there.

    Failure is reported on stderr in one line and does not raise: the checkpoint stays the
    result of training, the export can be redone with ``lwplan-export-onnx``.

    Returns:
        The ``.onnx`` path, or None when it could not be written.
    """
    pt = Path(checkpoint)
    dst = pt.with_suffix(".onnx")
    if dst.is_file() and _source_sha256(dst) == onnx_format.file_sha256(pt):
        return dst
    try:
        res = export_onnx(pt, dst)
    except ExportError as exc:
        print(f"{prog}: warning: {dst.name} not written: {exc}", file=sys.stderr)
        return None
    print(f"{prog}: wrote {dst} (ONNX, max diff to PyTorch {res.max_abs_diff:.1e})", flush=True)
    return dst


def _source_sha256(path: Path) -> str:
    try:
        import onnx

        model = onnx.load(str(path), load_external_data=False)
    except Exception:  # noqa: BLE001 - unreadable means "not a matching export"
        return ""
    return {p.key: p.value for p in model.metadata_props}.get(onnx_format.META_SOURCE_SHA256, "")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Export a generator checkpoint (made by lwplan-train) to an ONNX model "
        "that ONNX Runtime runs without PyTorch (lwplan plan --model MODEL.onnx, or "
        "GuidanceMap.from_model(..., checkpoint='MODEL.onnx')). Height and width stay "
        "dynamic (multiples of 16); the file is checked against PyTorch on random tasks "
        "and not written if they disagree.",
    )
    p.add_argument("checkpoint", metavar="CKPT", help="the .pt checkpoint to export")
    p.add_argument(
        "--out",
        metavar="MODEL.onnx",
        default=None,
        help="where to write the ONNX model (default: CKPT with the suffix .onnx, which "
        "the 'auto' backend then prefers for that checkpoint)",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=DEFAULT_TOLERANCE,
        help=f"largest allowed absolute difference to PyTorch on the check tasks "
        f"(default {DEFAULT_TOLERANCE:g})",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random check tasks (default 0)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit code (0 written, 2 bad input or failed export)."""
    args = build_parser().parse_args(argv)
    out = Path(args.out) if args.out else Path(args.checkpoint).with_suffix(".onnx")
    try:
        if not Path(args.checkpoint).is_file():
            raise ExportError(f"checkpoint {args.checkpoint}: file not found")
        res = export_onnx(args.checkpoint, out, tolerance=args.tolerance, seed=args.seed)
    except ExportError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; nothing written", file=sys.stderr)
        return 130
    shapes = ", ".join(f"{h}x{w}" for h, w in res.checked_shapes)
    print(
        f"wrote {res.path} (opset {res.opset}; max |ONNX - PyTorch| {res.max_abs_diff:.1e} on "
        f"{shapes}; {res.seconds:.1f} s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
