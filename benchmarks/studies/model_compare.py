"""Two models' planning side by side: the ship rule's planning check, per task.

``python -m benchmarks.studies.model_compare NEW.json OLD.json [--option taut-0.5] [--old-option O] [--out FILE]``
``python -m benchmarks.studies.model_compare NEW1.json NEW2.json ... --old OLD1.json OLD2.json ... [--pairing all]``

``NEW.json`` and ``OLD.json`` are ``benchmarks.studies.repair_options`` results of the same tasks and
seeds, one with the candidate model (``--checkpoint``) and one with the shipped model, run in
one sitting on the same machine. For each range setting (OMPL's default range and the paper's
2-cell step) and the chosen option, the figure of each task (median over seeds: seconds to
1.05 x near optimal with ``--planner RRTstar``, samples to the first solution with RRT) gives
the ratio new / old (a task neither run reached counts as 1, one only the old run reached as
infinite). ``--old-option`` reads another option from ``OLD.json``: with one file given twice,
``--option taut-0.5+pow0.5 --old-option taut-0.5`` compares a softening with none, task by task
in one sitting. Reported: the median over tasks of that ratio, how many tasks are faster and slower,
the worst and best task, and how many tasks each model never reached.

Several sittings: with ``--old``, the positional files are the new model's sittings and the
files after ``--old`` the old model's; every new sitting is compared with every old one
(``--pairing all``, the default) or the i-th with the i-th (``--pairing same``, e.g. one model's
files given twice with ``--old-option``), and each figure (median ratio, faster, slower) is
also given as the mean over the pairings. The sittings' drift is large on a shared machine (the
same model 0.89x-0.94x against itself half an hour later), so two sittings of each
model, alternating, and the mean over the pairings are what the ship rule reads.

The ship rule's planning part (model card, "Ship rule for the next model"): at the paper step
the median per-task ratio is at most 1.1 and the new model never reaches no more tasks than the
old one. ``pass`` in the result says whether it holds.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from benchmarks.probe_io import write_result
from benchmarks.studies.repair_options import ratio

#: The ship rule's bound on the median per-task ratio at the paper step.
MEDIAN_LIMIT = 1.1
RANGES = ("default", "paper")


class CompareError(ValueError):
    """The two result files cannot be compared (one line, for the CLI)."""


def _load(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise CompareError(f"cannot read {path}: {exc.strerror or exc}") from None
    except ValueError:
        raise CompareError(f"{path} is not JSON") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("tasks"), list) or not doc["tasks"]:
        raise CompareError(f"{path} is not a benchmarks.studies.repair_options result (no tasks)")
    return doc


def _figures(doc: dict, path: Path, option: str) -> tuple[str, list[str], dict[str, list]]:
    """(figure key, task names, {range: per-task figures}) of one result file."""
    if not all(isinstance(t, dict) for t in doc["tasks"]):
        raise CompareError(f"{path}: a task that is not a record")
    key = "seconds" if "seconds" in doc["tasks"][0] else "samples"
    names, per_range = [], {r: [] for r in RANGES}
    for t in doc["tasks"]:
        figs = t.get(key)
        if not isinstance(figs, dict):
            raise CompareError(f"{path}: task without '{key}' figures")
        names.append(str(t.get("task")))
        for r in RANGES:
            value = figs.get(f"{r}/{option}")
            if value is None:
                measured = sorted({k.partition("/")[2] for k in figs})
                raise CompareError(
                    f"{path} has no option '{option}' (measured: {', '.join(measured)})"
                )
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise CompareError(f"{path}: {t.get('task')} {r}/{option} is not a number")
            per_range[r].append(float(value))
    return key, names, per_range


def compare(
    new: dict,
    old: dict,
    option: str = "taut-0.5",
    *,
    old_option: str | None = None,
    paths=("new", "old"),
) -> dict:
    """The per-task comparison of two ``repair_options`` results.

    Args:
        new: the candidate model's result document.
        old: the shipped model's result document (same tasks, seeds and time limit).
        option: the repair option compared (``taut-0.5`` is the default repair).
        old_option: the option read from ``old`` (default ``option``).
        paths: names of the two documents for error messages.

    Returns:
        ``{"option", "figure", "tasks", "ranges": {range: {...}}, "pass"}``; each range has
        ``median_ratio``, ``faster``, ``slower``, ``worst_ratio`` / ``worst_task``,
        ``best_ratio`` / ``best_task``, ``never_new``, ``never_old``.

    Raises:
        CompareError: the documents measured different tasks, seeds, time limits or planners,
            or lack the option.
    """
    key_n, names_n, fig_n = _figures(new, Path(paths[0]), option)
    old_option = option if old_option is None else old_option
    key_o, names_o, fig_o = _figures(old, Path(paths[1]), old_option)
    if key_n != key_o:
        raise CompareError(f"{paths[0]} counts {key_n} and {paths[1]} {key_o}: different planners")
    if names_n != names_o:
        raise CompareError(f"{paths[0]} and {paths[1]} measured different tasks")
    for field in ("seeds", "time_limit_s"):
        if new.get(field) != old.get(field):
            raise CompareError(
                f"{paths[0]} and {paths[1]} differ in {field} ({new.get(field)} vs {old.get(field)})"
            )
    ranges = {}
    for r in RANGES:
        rs = [ratio(a, b) for a, b in zip(fig_n[r], fig_o[r], strict=True)]
        worst, best = int(np.argmax(rs)), int(np.argmin(rs))
        ranges[r] = {
            "median_ratio": float(np.median(rs)),
            "faster": int(sum(v < 1.0 for v in rs)),
            "slower": int(sum(v > 1.0 for v in rs)),
            "worst_ratio": rs[worst],
            "worst_task": names_n[worst],
            "best_ratio": rs[best],
            "best_task": names_n[best],
            "never_new": int(sum(math.isinf(v) for v in fig_n[r])),
            "never_old": int(sum(math.isinf(v) for v in fig_o[r])),
        }
    paper = ranges["paper"]
    ok = paper["median_ratio"] <= MEDIAN_LIMIT and paper["never_new"] <= paper["never_old"]
    return {
        "option": option,
        "old_option": old_option,
        "figure": key_n,
        "tasks": len(names_n),
        "ranges": ranges,
        "pass": ok,
    }


def compare_sittings(
    news: list[tuple[str, dict]],
    olds: list[tuple[str, dict]],
    option: str = "taut-0.5",
    *,
    old_option: str | None = None,
    pairing: str = "all",
) -> dict:
    """:func:`compare` over several sittings of each model, and the mean over the pairings.

    Args:
        news, olds: (path, result document) of each sitting of the new and the old model.
        option, old_option: as in :func:`compare`.
        pairing: "all" (every new sitting with every old one) or "same" (the i-th with the
            i-th; both lists as long).

    Returns:
        ``{"option", "old_option", "figure", "tasks", "pairs": [each pairing's compare() with
        "new" / "old" paths], "ranges": {range: {"median_ratio", "faster", "slower"} as means
        over the pairings, "never_new", "never_old" as maxima}, "pass"}``; ``pass``: the mean
        paper-step median ratio within the ship rule's bound and no pairing with more never.

    Raises:
        CompareError: as :func:`compare`, or ``same`` pairing of lists of different lengths.
    """
    if pairing == "same":
        if len(news) != len(olds):
            raise CompareError(
                f"--pairing same needs as many new files as old ({len(news)} vs {len(olds)})"
            )
        pairs = list(zip(news, olds, strict=True))
    else:
        pairs = [(n, o) for n in news for o in olds]
    results = []
    for (pn, dn), (po, do) in pairs:
        res = compare(dn, do, option, old_option=old_option, paths=(pn, po))
        res["new"], res["old"] = pn, po
        results.append(res)
    ranges = {}
    for r in RANGES:
        per = [x["ranges"][r] for x in results]
        ranges[r] = {
            k: float(np.mean([v[k] for v in per])) for k in ("median_ratio", "faster", "slower")
        }
        ranges[r]["never_new"] = max(v["never_new"] for v in per)
        ranges[r]["never_old"] = max(v["never_old"] for v in per)
    ok = ranges["paper"]["median_ratio"] <= MEDIAN_LIMIT and all(
        x["ranges"]["paper"]["never_new"] <= x["ranges"]["paper"]["never_old"] for x in results
    )
    first = results[0]
    return {
        "option": first["option"],
        "old_option": first["old_option"],
        "figure": first["figure"],
        "tasks": first["tasks"],
        "pairing": pairing,
        "pairs": results,
        "ranges": ranges,
        "pass": ok,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.model_compare",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "files",
        type=Path,
        nargs="+",
        metavar="FILE",
        help="NEW.json OLD.json: repair_options results with the candidate and with the shipped "
        "model; with --old, the candidate's sittings only",
    )
    ap.add_argument(
        "--old",
        type=Path,
        nargs="+",
        default=None,
        metavar="OLD",
        help="the shipped model's sittings (then every FILE is a sitting of the candidate)",
    )
    ap.add_argument(
        "--pairing",
        choices=("all", "same"),
        default="all",
        help="with --old: compare every new sitting with every old one (all, default) or the "
        "i-th with the i-th (same)",
    )
    ap.add_argument(
        "--option",
        default="taut-0.5",
        help="repair option to compare (default taut-0.5, the default repair)",
    )
    ap.add_argument(
        "--old-option",
        default=None,
        help="option read from OLD.json (default --option): compares two options, e.g. a "
        "softening with none in one file given twice",
    )
    ap.add_argument("--out", type=Path, default=None, help="also write the comparison as JSON")
    args = ap.parse_args(argv)
    if args.old is None and args.pairing != "all":
        print(
            "model_compare: error: --pairing needs --old (the old model's sittings)",
            file=sys.stderr,
        )
        return 2
    if args.old is None and len(args.files) != 2:
        print(
            "model_compare: error: give NEW.json OLD.json, or the new sittings and --old with "
            f"the old ones (got {len(args.files)} files and no --old)",
            file=sys.stderr,
        )
        return 2
    try:
        if args.old is None:
            new, old = args.files
            res = compare(
                _load(new),
                _load(old),
                args.option,
                old_option=args.old_option,
                paths=(str(new), str(old)),
            )
            res["new"], res["old"] = str(new), str(old)
        else:
            res = compare_sittings(
                [(str(f), _load(f)) for f in args.files],
                [(str(f), _load(f)) for f in args.old],
                args.option,
                old_option=args.old_option,
                pairing=args.pairing,
            )
    except CompareError as exc:
        print(f"model_compare: error: {exc}", file=sys.stderr)
        return 2
    res["command"] = "python -m benchmarks.studies.model_compare " + " ".join(argv or sys.argv[1:])
    for pair in res.get("pairs", [res]):
        for r, v in pair["ranges"].items():
            print(
                f"{r:8s} new/old median x{v['median_ratio']:.2f} over {res['tasks']} tasks "
                f"({v['faster']} faster, {v['slower']} slower); worst x{v['worst_ratio']:.2f} "
                f"({v['worst_task']}), best x{v['best_ratio']:.2f} ({v['best_task']}); "
                f"never: new {v['never_new']}, old {v['never_old']}"
                + (
                    f"  [{Path(pair['new']).name} / {Path(pair['old']).name}]"
                    if "pairs" in res
                    else ""
                )
            )
    if "pairs" in res:
        for r, v in res["ranges"].items():
            print(
                f"{r:8s} mean over {len(res['pairs'])} pairings: median x{v['median_ratio']:.3f}, "
                f"faster {v['faster']:.1f}, slower {v['slower']:.1f} of {res['tasks']}"
            )
    print(
        f"ship rule, planning part (paper median <= {MEDIAN_LIMIT}, no more never): "
        + ("met" if res["pass"] else "NOT met")
    )
    if args.out is not None:
        write_result(args.out, res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
