"""``lwplan-datagen``: make a dataset of planning scenarios, preview it, export scenarios.

Usage::

    lwplan-datagen --out DIR --count N [--size 128] [--families maze,corridor,...] [--runs 50]
                   [--workers 2] [--seed 0] [--scheduler ADDRESS] [--force]
    lwplan-datagen --out DIR --maps MAPDIR [--tasks-per-map 4] [--split test] [same options]
    lwplan-datagen preview DIR --out grid.png
    lwplan-datagen export DIR --index I --out FOLDER [--split train]

``generate`` is the default command, so ``lwplan-datagen --out DIR --count N`` works as is.
Bad input prints one line on stderr and exits with code 2; Ctrl-C exits with 130 and the same
command resumes the job.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from nets.cliargs import OUT_OF_MEMORY, OneLineParser, UsageError, is_out_of_memory
from nets.fileio import os_error_message
from nets.processes import sigterm_as_interrupt

from .scenes import DEFAULT_FAMILIES, FAMILIES

PROG = "lwplan-datagen"
COMMANDS = ("generate", "preview", "export")


def _size(text: str) -> tuple[int, int]:
    try:
        if "x" in text.lower():
            h, w = (int(v) for v in text.lower().split("x"))
        else:
            h = w = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or HxW, got {text!r}") from None
    return h, w


def _families(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    for n in names:
        if n not in FAMILIES:
            raise argparse.ArgumentTypeError(
                f"unknown family {n!r}; choose from {','.join(FAMILIES)}"
            )
    return names


def _generate_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=PROG,
        usage=f"{PROG} [generate] --out DIR (--count N | --maps MAPDIR) [options]",
        description=(
            "Make a dataset of planning scenarios: randomised maps of five scene families "
            "(--count) or your own map files (--maps), start/goal tasks, and ground-truth "
            "guidance masks from OMPL RRT runs. Writes DIR/shards/{train,test}-NNNNN.npy and "
            "DIR/manifest.json; re-running the same command resumes an interrupted job."
        ),
    )
    p.add_argument(
        "--out", required=True, metavar="DIR", help="dataset directory (created if missing)"
    )
    p.add_argument(
        "--count",
        type=int,
        default=None,
        metavar="N",
        help="number of scenarios to make (>= 1); required without --maps",
    )
    p.add_argument(
        "--size",
        type=_size,
        default=(128, 128),
        metavar="N|HxW",
        help="map size in cells (default 128, i.e. 128x128)",
    )
    source = p.add_mutually_exclusive_group()
    source.add_argument(
        "--families",
        type=_families,
        default=None,
        metavar="F1,F2,..",
        help=f"scene families, cycled map by map, of {','.join(FAMILIES)} (default: "
        f"{','.join(DEFAULT_FAMILIES)}; shelves, a warehouse floor with aisles as narrow as "
        "one cell, is drawn only when named)",
    )
    source.add_argument(
        "--maps",
        metavar="MAPDIR",
        default=None,
        help="instead of scene families, use every map file under MAPDIR, recursively in sorted "
        "order (PNG/JPG/PGM/BMP/TIF images incl. MP dataset PNGs, ROS .yaml, Moving AI .map, "
        ".npy; an image named by a ROS .yaml is part of that map). Each map is resized to "
        "--size (square) as the runtime does for the network (longer side scaled, aspect kept, "
        "the rest obstacle); --tasks-per-map tasks are drawn on each, so the dataset holds "
        "files x tasks scenarios. A map's family is its folder relative to MAPDIR (files at the "
        "top: 'maps'); manifest.json lists each map's file in map_files (index = map_id)",
    )
    p.add_argument(
        "--runs",
        type=int,
        default=50,
        help="RRT runs per task, 1..255 (default 50, as in the paper)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=2,
        help="local worker processes (default 2); the data do not depend on it",
    )
    p.add_argument("--seed", type=int, default=0, help="global random seed (default 0)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the shards on a Dask distributed cluster at this scheduler address (tcp://host:8786) instead of local workers; start its workers with --nthreads 1",
    )
    p.add_argument(
        "--shards",
        metavar="A:B",
        type=_shard_range,
        default=None,
        help="make only the shards of the plan numbered A to B-1 (0-based over both splits; "
        "A or B may be left out: 300: means from 300 to the end), e.g. to split one job "
        "over machines or make a later part first; the shards are the same as in a full "
        "run, manifest.json lists those that exist (default: all)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a dataset made with other parameters in DIR (it is deleted)",
    )
    p.add_argument(
        "--tasks-per-map",
        type=int,
        default=4,
        help="start/goal tasks drawn on each map (default 4)",
    )
    p.add_argument(
        "--maps-per-shard",
        type=int,
        default=8,
        help="maps per shard file (default 8, so 32 scenarios)",
    )
    p.add_argument(
        "--test-fraction",
        type=float,
        default=0.15,
        help="share of maps in the test split, in [0, 1) (default 0.15, paper 12k/80k)",
    )
    p.add_argument(
        "--split",
        choices=("auto", "test"),
        default="auto",
        help="auto: --test-fraction of the maps to the test split (default); test: everything "
        "in the test split (an evaluation set, e.g. of your own --maps)",
    )
    p.add_argument(
        "--thickness",
        type=int,
        default=3,
        help="width in cells of each rasterised RRT path (default 3)",
    )
    p.add_argument(
        "--min-distance",
        type=float,
        default=None,
        help="smallest start-goal distance in cells (default a third of the map diagonal)",
    )
    p.add_argument(
        "--range",
        dest="range_cells",
        type=float,
        default=2.0,
        help="RRT step size in cells (default 2, as in the paper)",
    )
    p.add_argument(
        "--max-iterations",
        type=int,
        default=20000,
        help="RRT iterations per run before it counts as failed (default 20000; an iteration bound keeps the data deterministic)",
    )
    p.add_argument(
        "--min-success",
        type=float,
        default=0.5,
        help="drop a task when fewer than this share of its runs succeed (default 0.5)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _preview_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=f"{PROG} preview",
        description="Draw one picture laid out like the paper's dataset table: a row per family with map, points, task, guidance and overview.",
    )
    p.add_argument("dir", metavar="DIR", help="dataset directory")
    p.add_argument("--out", required=True, metavar="PNG", help="picture to write")
    p.add_argument(
        "--pick", type=int, default=0, help="show the PICK-th scenario of each family (default 0)"
    )
    return p


def _export_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=f"{PROG} export",
        description="Write one scenario as PNGs in the paper's convention (map, points, task, guidance, overview; white free, black obstacle, blue start, red goal, green guidance) plus counts.png and scenario.json.",
    )
    p.add_argument("dir", metavar="DIR", help="dataset directory")
    p.add_argument(
        "--index",
        type=int,
        required=True,
        help="scenario number within the split (0-based, manifest order)",
    )
    p.add_argument(
        "--split", choices=("train", "test"), default="train", help="split (default train)"
    )
    p.add_argument("--out", required=True, metavar="FOLDER", help="folder to write into")
    return p


def _shard_range(text: str) -> tuple[int | None, int | None]:
    """``A:B`` (either side may be empty) -> (A, B); a bad one is a one-line usage error (exit 2)."""
    a, sep, b = text.partition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected A:B (e.g. 300:500 or 300:), got {text!r}")
    try:
        lo = int(a) if a.strip() else None
        hi = int(b) if b.strip() else None
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers in A:B, got {text!r}") from None
    if (lo is not None and lo < 0) or (lo is not None and hi is not None and hi <= lo):
        raise argparse.ArgumentTypeError(f"need 0 <= A < B, got {text!r}")
    return lo, hi


def _fail(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def _generate(args: argparse.Namespace) -> int:
    from .errors import DatagenError
    from .job import run_job
    from .params import Params, map_params
    from .sources import MapSource, load_map_folder

    common = dict(
        size=args.size,
        runs=args.runs,
        seed=args.seed,
        tasks_per_map=args.tasks_per_map,
        maps_per_shard=args.maps_per_shard,
        test_fraction=args.test_fraction,
        thickness=args.thickness,
        min_distance=args.min_distance,
        range_cells=args.range_cells,
        max_iterations=args.max_iterations,
        min_success_fraction=args.min_success,
        split=args.split,
    )
    source: MapSource | None = None
    if args.maps is not None:
        if args.count is not None:
            raise DatagenError(
                "--count does not go with --maps (the dataset holds --tasks-per-map tasks on "
                "each map file)"
            )
        h, w = args.size
        if h != w:
            raise DatagenError(
                f"--size {h}x{w}: with --maps the size must be square (the network input is)"
            )
        Params(count=1, **common).validate_common()  # bad options before the maps are read
        source, digest = load_map_folder(args.maps, h)
        params = map_params(source, digest, **common)
    else:
        if args.count is None:
            raise DatagenError("--count N (scenarios to make) or --maps MAPDIR is required")
        params = Params(count=args.count, families=args.families or DEFAULT_FAMILIES, **common)
    try:
        result = run_job(
            args.out,
            params,
            workers=args.workers,
            scheduler=args.scheduler,
            force=args.force,
            progress=not args.quiet,
            source=source,
            shards=args.shards,
        )
    except KeyboardInterrupt:
        print(
            f"{PROG}: interrupted; finished shards are kept, run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    if result.shards_made == 0:
        what = "complete" if args.shards is None else "complete in --shards"
        print(
            f"{args.out}: already {what} ({result.shards_total} shards, {params.count} scenarios)"
        )
    else:
        s = result.stats
        print(
            f"{args.out}: made {result.scenarios_made} scenarios in {result.shards_made} shards "
            f"({result.shards_skipped} already done) in {result.seconds:.1f} s, "
            f"{result.scenarios_per_second:.2f} scenarios/s; {s.rrt_runs} RRT runs, "
            f"{s.tasks_dropped} tasks dropped"
        )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``lwplan-datagen``.

    Args:
        argv: arguments without the program name (None = ``sys.argv[1:]``).

    Returns:
        Exit code: 0 done, 2 bad input, out of memory or a failed write (one line; finished
        shards are kept and the same command resumes), 130 interrupted (Ctrl-C or SIGTERM;
        worker processes stop with this one, even when it is killed with SIGKILL).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        _generate_parser().print_help()
        print(
            f"\nother commands: {PROG} preview DIR --out grid.png | {PROG} export DIR --index I --out FOLDER (each with --help)"
        )
        return 0
    command = argv[0] if argv[0] in COMMANDS else "generate"
    rest = argv[1:] if argv[0] in COMMANDS else argv
    from .errors import DatagenError

    try:
        with sigterm_as_interrupt():
            return _dispatch(command, rest)
    except KeyboardInterrupt:  # outside a generation run (reading maps, preview, export)
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        return _fail(OUT_OF_MEMORY)
    except OSError as exc:  # e.g. a full disk; every file is written atomically
        return _fail(f"{os_error_message(exc)}; finished shards are kept, run again to resume")
    except SystemExit as exc:  # argparse: --help
        return int(exc.code) if isinstance(exc.code, int) else 2
    except UsageError as exc:
        print(f"{exc.prog}: error: {exc}", file=sys.stderr)
        return 2
    except DatagenError as exc:
        return _fail(str(exc))
    except Exception as exc:  # OpenCV's out of memory (a cv2.error, not a MemoryError)
        if not is_out_of_memory(exc):
            raise
        return _fail(OUT_OF_MEMORY)


def _dispatch(command: str, rest: list[str]) -> int:
    if command == "generate":
        return _generate(_generate_parser().parse_args(rest))
    if command == "preview":
        from .export import preview

        args = _preview_parser().parse_args(rest)
        print(preview(args.dir, args.out, pick=args.pick))
        return 0
    from .export import export_scenario

    args = _export_parser().parse_args(rest)
    for path in export_scenario(args.dir, args.index, args.out, split=args.split):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
