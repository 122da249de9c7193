"""``lwplan``: the plugin's command line.

``lwplan plan MAP --start X Y --goal X Y`` plans one query and prints a summary (or one JSON
object with ``--json``); ``--out plan.png`` draws it. Exit codes: 0 solved, 1 no exact solution
within the time limit, 2 bad input, a map over the size limit (docs/limits.md), out of memory or
a failed write (one line on stderr, nothing written), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from nets.cliargs import OneLineParser, UsageError, integer, number

from .backends import BACKENDS
from .errors import LwplanError
from .limits import check_input_size, max_cells, max_input_cells
from .native import status as native_status


def _positive_float(text: str) -> float:
    v = number(text)
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def _range(text: str) -> float | None:
    """argparse type of ``--range``: "default" (OMPL's range: None), "paper" (2 cells) or a
    positive number of cells."""
    from .planners import PAPER_RANGE_CELLS

    key = text.strip().lower()
    if key == "default":
        return None
    if key == "paper":
        return PAPER_RANGE_CELLS
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number, 'default' or 'paper': {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(
            f"must be 'default', 'paper' or a positive number of cells, got {text!r}"
        )
    return v


def _seed(text: str) -> int:
    v = integer(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    from .planners import PLANNERS

    p = OneLineParser(prog="lwplan", description="Guided OMPL planning on 2-D maps.")
    sub = p.add_subparsers(dest="command", required=True)
    q = sub.add_parser(
        "plan",
        help="plan one query on a map",
        description="Plan from --start to --goal on MAP with an OMPL planner, guided by a "
        "guidance map: the shipped default model unless --guidance, --model or --no-guidance.",
    )
    q.add_argument(
        "map",
        help="map file: PNG/JPG/PGM image (white free, black obstacle), ROS "
        "map_server .yaml, Moving AI .map, or .npy (non-zero = free)",
    )
    q.add_argument(
        "--start",
        nargs=2,
        type=number,
        required=True,
        metavar=("X", "Y"),
        help="start position in world units (metres; cells for images, x = column, y = row)",
    )
    q.add_argument(
        "--goal",
        nargs=2,
        type=number,
        required=True,
        metavar=("X", "Y"),
        help="goal position in world units",
    )
    q.add_argument(
        "--planner",
        default="RRTstar",
        help=f"OMPL planner: {', '.join(PLANNERS)} (case-insensitive; rrt*, bit*, ... "
        "also accepted; default RRTstar)",
    )
    g = q.add_mutually_exclusive_group()
    g.add_argument(
        "--guidance",
        metavar="FILE",
        help="guidance map: .npy of the map's shape, or an image (paper format: "
        "green = guidance; grayscale: value/255)",
    )
    g.add_argument(
        "--model",
        metavar="CKPT",
        help="guidance from this generator checkpoint (.pt made by lwplan-train, or .onnx "
        "made by lwplan-export-onnx) instead of the shipped default model",
    )
    g.add_argument(
        "--no-guidance",
        action="store_true",
        help="plan unguided (uniform sampling, counted by the same Python sampler)",
    )
    q.add_argument(
        "--no-repair",
        action="store_true",
        help="use the guidance as it is; by default a map whose sampled region does not join "
        "start and goal gets a least-cost route band between them first (connected guidance)",
    )
    q.add_argument(
        "--no-density-radius",
        action="store_true",
        help="guided RRT*-family planners keep OMPL's rewiring radius; by default it is sized "
        "for the density of the guided samples (fewer neighbours to check in a dense band; "
        "the final factor is in --json's rewire_factor)",
    )
    q.add_argument(
        "--infer-first",
        action="store_true",
        help="wait for the network before planning; by default planning starts at once with "
        "uniform sampling and switches to the guidance when the network (in a second thread) "
        "is done, so guidance never costs waiting time (runs are then not reproducible sample "
        "for sample: use this option for that)",
    )
    q.add_argument(
        "--bias",
        type=number,
        default=0.9,
        help="BiasFactor: probability of drawing from the guidance map, in [0, 1] (default 0.9)",
    )
    q.add_argument(
        "--time",
        type=_positive_float,
        default=1.0,
        help="planning time limit in seconds (> 0, default 1.0); RRT stops at its first solution",
    )
    q.add_argument("--seed", type=_seed, default=0, help="random seed, an integer >= 0 (default 0)")
    q.add_argument(
        "--space",
        default="realvector",
        help="state space: realvector, se2, dubins or reedsshepp (default realvector)",
    )
    q.add_argument(
        "--range",
        type=_range,
        default=None,
        dest="range_cells",
        metavar="{default,paper,CELLS}",
        help="step size of RRT, RRT* and Informed RRT*: default (OMPL's own range, a fifth of "
        "the map's diagonal; the default), paper (the paper's 2 cells) or a number of "
        "cells > 0",
    )
    q.add_argument(
        "--resolution",
        type=_positive_float,
        default=None,
        help="metres per cell for maps that carry none (images, .map, .npy; default 1)",
    )
    q.add_argument(
        "--robot-radius",
        type=number,
        default=0.0,
        help="inflate obstacles by this radius in metres (default 0)",
    )
    q.add_argument(
        "--unknown",
        choices=("obstacle", "free"),
        default="obstacle",
        help="ROS maps: cells that are neither free nor occupied (unknown, or graded in scale/raw "
        "mode) are obstacles (default) or free",
    )
    q.add_argument(
        "--backend",
        choices=BACKENDS,
        default="auto",
        help="what runs the guidance network: onnx (ONNX Runtime, no PyTorch needed), torch, "
        "or auto (default: ONNX Runtime when it and an .onnx model are there, else PyTorch)",
    )
    q.add_argument(
        "--input-size",
        type=_input_size,
        default=None,
        metavar="N",
        help="network input: the map is scaled onto an N x N square, aspect kept "
        "(default: the size the model was trained at, 128); a multiple of 16, at most 1024 "
        "unless LWPLAN_MAX_INPUT_CELLS allows more (docs/limits.md)",
    )
    q.add_argument(
        "--native",
        action="store_true",
        help="network input at the map's own resolution up to --input-size cells on the "
        "longer side (larger maps are shrunk to it); less accurate with the shipped model, "
        "which was trained at one scale",
    )
    q.add_argument(
        "--tta",
        action="store_true",
        help="test-time augmentation: average the network's maps of the task's eight "
        "symmetric views (one batch of 8; more accurate, about 5-6x the inference time at "
        "128 cells with ONNX Runtime: MODEL_CARD.md)",
    )
    q.add_argument(
        "--device",
        default="cpu",
        help="where the guidance network runs: cpu, cuda or cuda:N (default cpu); checked "
        "before planning",
    )
    q.add_argument(
        "--out",
        metavar="PNG",
        help="write a picture: map, guidance, samples, tree and path (.png, .jpg, .bmp, .tif or "
        ".webp; its folder must exist; checked before planning)",
    )
    q.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (solved, path_length, path, samples, "
        "guided_samples, planning_time_s, ...)",
    )
    return p


def _input_size(text: str) -> int:
    """argparse type of ``--input-size``: a positive multiple of 16."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 16 or n % 16:
        raise argparse.ArgumentTypeError(f"must be a positive multiple of 16, got {text!r}")
    return n


def _load_guidance(args, grid):
    """The guidance of the run: None (unguided), a ready map, or a future of the network's."""
    from .guidance import GuidanceMap

    if args.no_guidance:
        return None
    start, goal = tuple(args.start), tuple(args.goal)
    repair = not args.no_repair
    if args.guidance:
        gm = GuidanceMap.from_file(args.guidance, grid, start, goal, repair=repair)
        if gm.is_uniform:
            raise LwplanError(
                f"--guidance {args.guidance} has no mass on free cells and --no-repair keeps it "
                "that way: drop --no-repair (a route band is added) or plan with --no-guidance"
            )
        return gm
    from . import model

    if args.model is None and not model.DEFAULT_MODEL.is_file():
        print("lwplan: no default model is installed; planning unguided", file=sys.stderr)
        return None
    kw = {
        "checkpoint": args.model,
        "device": args.device,
        "backend": args.backend,
        "repair": repair,
        "native": args.native,
        "tta": args.tta,
    }
    if args.input_size is not None:
        kw["input_size"] = args.input_size
    if args.infer_first:
        return GuidanceMap.from_model(grid, start, goal, **kw)
    return GuidanceMap.from_model_async(grid, start, goal, **kw)


def _check_device(device: str) -> None:
    """One-line error unless the guidance network can run on ``device`` here."""
    if device == "cpu":
        return
    from nets.checkpoint import CheckpointError, check_device

    try:
        check_device(device)
    except CheckpointError as exc:
        raise LwplanError(f"--device: {exc}") from None


def _check_args(args) -> Path | None:
    """Every check that needs no map, before any work; returns the --out path."""
    from .outputs import IMAGE_OUTPUT_SUFFIXES, check_output_file
    from .planners import canonical_planner_name
    from .problem import SPACES
    from .sampler import check_bias_factor

    out = check_output_file(args.out, "--out", IMAGE_OUTPUT_SUFFIXES) if args.out else None
    if not math.isfinite(args.time) or args.time <= 0:
        raise LwplanError(f"--time must be a positive number of seconds, got {args.time}")
    canonical_planner_name(args.planner)
    check_bias_factor(args.bias)
    if args.space not in SPACES:
        raise LwplanError(f"--space {args.space!r}: choose one of {', '.join(SPACES)}")
    if not (math.isfinite(args.robot_radius) and args.robot_radius >= 0):
        raise LwplanError(f"--robot-radius must be >= 0 metres, got {args.robot_radius}")
    if args.model is not None and not Path(args.model).is_file():
        raise LwplanError(f"--model {args.model}: no such file")
    if not (args.guidance or args.no_guidance):
        _check_device(args.device)
    if args.no_repair and args.no_guidance:
        raise LwplanError("--no-repair needs guidance (it was given with --no-guidance)")
    if args.tta and (args.guidance or args.no_guidance):
        which = "--guidance" if args.guidance else "--no-guidance"
        raise LwplanError(f"--tta averages the network's maps, but {which} uses no network")
    if args.input_size is not None:
        check_input_size(args.input_size)
    max_cells(), max_input_cells()  # a bad LWPLAN_MAX_* value is refused before any work
    return out


def _cmd_plan(args) -> int:
    from .future import GuidanceFuture
    from .maps import load_map
    from .planning import plan
    from .problem import validate_task
    from .render import render_plan, write_image_atomic

    out = _check_args(args)
    grid = load_map(
        args.map,
        resolution=args.resolution,
        robot_radius=args.robot_radius,
        unknown_free=args.unknown == "free",
    )
    validate_task(grid, tuple(args.start), tuple(args.goal))
    guidance = _load_guidance(args, grid)
    res = plan(
        grid,
        tuple(args.start),
        tuple(args.goal),
        planner=args.planner,
        guidance=guidance,
        bias_factor=args.bias,
        time_limit=args.time,
        seed=args.seed,
        space=args.space,
        range_cells=args.range_cells,
        record=out is not None,
        repair=not args.no_repair,
        density_radius=not args.no_density_radius,
    )
    if isinstance(guidance, GuidanceFuture):
        # the picture shows the map, so it waits for one still in the making; the report alone
        # does not (a failed map raises its error here)
        guidance = guidance.result() if out is not None or guidance.done() else None
    elif guidance is not None and not args.no_repair:
        guidance = guidance.connected(tuple(args.start), tuple(args.goal))  # cached: the map used
    if out is not None:
        share = f"{100 * res.guided_samples / res.samples:.0f}% guided" if res.samples else ""
        length = f"{res.path_length:.1f}" if res.solved else "no path"
        title = f"{res.planner}  length {length}  samples {res.samples} {share}"
        img = render_plan(
            grid,
            tuple(args.start),
            tuple(args.goal),
            res.path,
            guidance,
            res.tree,
            res.sample_points,
            res.sample_guided,
            title,
        )
        write_image_atomic(out, img)
    if args.json:
        d = res.to_json()
        d["map"] = str(args.map)
        d["guidance"] = guidance.info.source if guidance is not None else None
        d["guidance_views"] = guidance.info.views if guidance is not None else None
        # the network's version label; None for an unversioned model or a map from no network
        d["guidance_model_version"] = (
            guidance.info.model_version or None if guidance is not None else None
        )
        d["checks"] = native_status().reason
        print(json.dumps(d))
    else:
        status = (
            "solved" if res.solved else ("approximate only" if res.approximate else "not solved")
        )
        print(
            f"{res.planner}: {status}; length {res.path_length:.3f}; samples {res.samples} "
            f"({res.guided_samples} guided); planning {res.planning_time_s:.3f} s; "
            + (
                "guidance not ready when planning ended (not used)"
                if math.isnan(res.inference_time_s)
                else f"guidance inference {res.inference_time_s * 1000:.1f} ms"
            )
            + (
                f" (model {guidance.info.model_version})"
                if guidance is not None and guidance.info.model_version
                else ""
            )
            + (" (route band added)" if res.repaired else "")
            + (
                f" ({guidance.info.views} views)"
                if guidance is not None and guidance.info.views > 1
                else ""
            )
            + (
                f", in use after {res.guidance_ready_s * 1000:.1f} ms of planning"
                if res.guidance_ready_s is not None
                else ""
            )
        )
        print(f"validity checks and sampler: {native_status().reason}")
        if out is not None:
            print(f"picture: {out}")
    return 0 if res.solved else 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``lwplan``; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(f"{exc.prog}: error: {exc}", file=sys.stderr)
        return 2
    try:
        if args.command == "plan":
            return _cmd_plan(args)
    except LwplanError as exc:
        print(f"lwplan: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled up while writing --out
        from nets.fileio import os_error_message

        print(f"lwplan: error: {os_error_message(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        from nets.cliargs import OUT_OF_MEMORY

        print(f"lwplan: error: {OUT_OF_MEMORY}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lwplan: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # OpenCV's out of memory (a cv2.error, not a MemoryError)
        from nets.cliargs import OUT_OF_MEMORY, is_out_of_memory

        if not is_out_of_memory(exc):
            raise
        print(f"lwplan: error: {OUT_OF_MEMORY}", file=sys.stderr)
        return 2
    return 2


if __name__ == "__main__":
    sys.exit(main())
