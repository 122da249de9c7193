"""Pictures of a benchmark (matplotlib, Agg backend), written into ``<out>/plots/``.

* ``lengths.png``: box plots of the path length at the first solution and at the end of the
  run, as a ratio to the task's near-optimal length, per planner (the paper's Fig. 7);
* ``samples.png``: box plots of samples to the first solution per planner, divided by the lower
  bound ``near-optimal length / step size`` and on a log scale (the paper's Fig. 8);
* ``convergence.png``: best cost over time for the RRT* family (OMPL's ``best cost`` progress
  property), median and interquartile band over all runs of all tasks, as a ratio to the
  near-optimal length; Guided-* curves are shifted right by the inference time;
* ``sampling_<task>.png``: the sampling of run 0 side by side, unguided vs guided (the network's
  or else the oracle's) for RRT and RRT* (the paper's Fig. 9), drawn with
  :func:`lwplan_ompl.render.render_plan`.

Every file is written to a temporary name and renamed.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import matplotlib

from nets.fileio import atomic_path

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.config import GUIDED_PREFIX, ORACLE_PREFIX  # noqa: E402
from benchmarks.logdb import read_progress, read_runs  # noqa: E402
from benchmarks.summary import _order, label_from_db, run_figures, split_label  # noqa: E402
from lwplan_ompl import GuidanceMap, render_plan  # noqa: E402

COLOURS = {
    "unguided": "#8c8c8c",
    "guided": "#1f77b4",
    "guidedraw": "#9467bd",
    "route": "#ff7f0e",
    "oracle": "#2ca02c",
}
KIND_NAMES = {
    "unguided": "unguided",
    "guided": "guided (network)",
    "guidedraw": "guided (raw network, no repair)",
    "route": "route band (no network)",
    "oracle": "oracle guidance",
}


def _save(fig, path: Path) -> Path:
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


def _by_planner(runs: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = defaultdict(list)
    for r in runs:
        out[label_from_db(r["planner"])].append(run_figures(r))
    return dict(sorted(out.items(), key=lambda kv: _order(kv[0])))


def _legend(ax, kinds) -> None:
    from matplotlib.patches import Patch

    ax.legend(
        handles=[Patch(facecolor=COLOURS[k], alpha=0.6, label=KIND_NAMES[k]) for k in kinds],
        loc="upper right",
        fontsize=8,
        framealpha=0.9,
    )


def _boxes(ax, labels, data, kinds, log=False) -> None:
    keep = [i for i, d in enumerate(data) if len(d)]
    if not keep:
        ax.text(0.5, 0.5, "no successful runs", ha="center", va="center", transform=ax.transAxes)
        return
    bp = ax.boxplot(
        [data[i] for i in keep],
        patch_artist=True,
        widths=0.6,
        showfliers=True,
        medianprops={"color": "black", "linewidth": 1.5},
        flierprops={"marker": ".", "markersize": 4, "alpha": 0.5},
    )
    for patch, i in zip(bp["boxes"], keep, strict=True):
        patch.set_facecolor(COLOURS[kinds[i]])
        patch.set_alpha(0.6)
    ax.set_xticks(
        range(1, len(keep) + 1), [labels[i] for i in keep], rotation=35, ha="right", fontsize=8
    )
    if log:
        ax.set_yscale("log")
    ax.grid(axis="y", alpha=0.3)


def plot_lengths(runs: list[dict], path: Path, title: str = "") -> Path:
    """Box plots of first-solution and final path length / near-optimal length."""
    bp = _by_planner(runs)
    labels = list(bp)
    kinds = [split_label(lab)[0] for lab in labels]
    fig, axes = plt.subplots(1, 2, figsize=(max(8, 0.75 * len(labels) + 4), 4.2), sharey=True)
    for ax, key, name in (
        (axes[0], "first_length", "at the first solution"),
        (axes[1], "final_length", "at the end of the run"),
    ):
        data = [[f[key] for f in bp[lab] if math.isfinite(f[key])] for lab in labels]
        _boxes(ax, labels, data, kinds)
        ax.axhline(1.0, color="black", linewidth=0.8, linestyle=":")
        ax.set_title(f"path length {name}", fontsize=10)
    axes[0].set_ylabel("path length / near-optimal length")
    _legend(axes[1], sorted(set(kinds), key=list(COLOURS).index))
    fig.suptitle(title or "Path length (successful runs)", fontsize=11)
    return _save(fig, path)


def plot_samples(runs: list[dict], path: Path, title: str = "") -> Path:
    """Box plots of first-solution samples / lower bound (log scale)."""
    bp = _by_planner(runs)
    labels = list(bp)
    kinds = [split_label(lab)[0] for lab in labels]
    fig, ax = plt.subplots(figsize=(max(6, 0.6 * len(labels) + 3), 4.2))
    data = [
        [f["samples_vs_bound"] for f in bp[lab] if math.isfinite(f["samples_vs_bound"])]
        for lab in labels
    ]
    _boxes(ax, labels, data, kinds, log=True)
    ax.axhline(1.0, color="black", linewidth=0.8, linestyle=":")
    ax.text(0.01, 1.0, " lower bound", transform=ax.get_yaxis_transform(), va="bottom", fontsize=8)
    ax.set_ylabel("samples to first solution / (near-optimal length / step)")
    _legend(ax, sorted(set(kinds), key=list(COLOURS).index))
    ax.set_title(title or "Samples drawn to the first solution", fontsize=11)
    return _save(fig, path)


def convergence_curves(
    runs: list[dict], progress: list[dict], grid_t: np.ndarray
) -> dict[str, np.ndarray]:
    """Per RRT*-family planner: (runs, len(grid_t)) best cost / near-optimal length, the best
    cost known at each time (inf before the first solution; guided curves shifted by the
    inference time)."""
    info = {r["id"]: r for r in runs}
    per_run: dict[int, list[tuple[float, float]]] = defaultdict(list)
    for g in progress:
        per_run[g["runid"]].append((g["time"], g.get("best_cost")))
    curves: dict[str, list[np.ndarray]] = defaultdict(list)
    for rid, samples in per_run.items():
        r = info.get(rid)
        if r is None:
            continue
        label = label_from_db(r["planner"])
        if "RRTstar" not in label:
            continue
        opt = r.get("exp_near_optimal_length") or math.nan
        shift = r.get("inference_time") or 0.0
        t = np.array([s[0] for s in samples], float) + shift
        c = np.array([math.inf if s[1] is None else s[1] for s in samples], float) / opt
        c = np.minimum.accumulate(c)
        idx = np.searchsorted(t, grid_t, side="right") - 1
        row = np.where(idx >= 0, c[np.clip(idx, 0, None)], math.inf)
        curves[label].append(row)
    return {k: np.array(v) for k, v in sorted(curves.items(), key=lambda kv: _order(kv[0]))}


def plot_convergence(
    runs: list[dict], progress: list[dict], path: Path, time_limit: float, tolerance: float = 1.05
) -> Path:
    """Best cost over time for the RRT* family (median and IQR band)."""
    grid_t = np.linspace(0.0, time_limit, 200)
    curves = convergence_curves(runs, progress, grid_t)
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    styles = {"RRTstar": "-", "InformedRRTstar": "--"}
    top = 1.0
    for label, arr in curves.items():
        kind, base, _ = split_label(label)
        with np.errstate(invalid="ignore"):
            q1, med, q3 = (np.percentile(arr, q, axis=0) for q in (25, 50, 75))
        col = COLOURS[kind]
        ok = np.isfinite(med)
        if not ok.any():
            continue
        ax.plot(
            grid_t[ok],
            med[ok],
            styles.get(base, "-"),
            color=col,
            linewidth=2,
            label=f"{label} (n={len(arr)})",
        )
        band = np.isfinite(q1) & np.isfinite(q3)
        ax.fill_between(grid_t[band], q1[band], q3[band], color=col, alpha=0.12)
        top = max(top, float(np.nanmax(np.where(np.isfinite(med), med, np.nan))))
    ax.axhline(tolerance, color="black", linewidth=0.8, linestyle=":")
    ax.text(
        0.99,
        tolerance,
        f"{tolerance:g} x near-optimal",
        transform=ax.get_yaxis_transform(),
        ha="right",
        va="bottom",
        fontsize=8,
    )
    ax.set_ylim(0.98, min(top, 2.0) * 1.02 + 0.02)
    ax.set_xlim(0, time_limit)
    ax.set_xlabel("time (s; guided planners include the inference time)")
    ax.set_ylabel("best path length / near-optimal length")
    ax.set_title("RRT* family: best cost over time (median, 25-75 % band)", fontsize=11)
    ax.grid(alpha=0.3)
    if curves:
        ax.legend(fontsize=8, loc="upper right")
    else:
        ax.text(0.5, 0.5, "no RRT* runs", ha="center", va="center", transform=ax.transAxes)
    return _save(fig, path)


def base_of(label: str) -> str:
    """``Oracle-RRTstar-b0.5`` -> ``RRTstar``."""
    return split_label(label)[1]


def plot_sampling(task, recordings: dict[str, Path], path: Path) -> Path | None:
    """Fig. 9 style: run 0 of RRT and RRT*, unguided vs guided, side by side on the map.

    Args:
        task: the :class:`benchmarks.tasks.Task`.
        recordings: planner label -> ``.npz`` recording of that planner's run 0 on this task
            (with the guidance values of guided runs, drawn as the green overlay).
    """
    rows = []
    for base in ("RRT", "RRTstar"):
        guided = next(
            (lab for lab in (GUIDED_PREFIX + base, ORACLE_PREFIX + base) if lab in recordings),
            None,
        )
        if base in recordings and guided:
            rows.append((base, guided))
    if not rows:
        return None
    fig, axes = plt.subplots(len(rows), 2, figsize=(9, 4.6 * len(rows)), squeeze=False)
    for i, (a, b) in enumerate(rows):
        for j, label in enumerate((a, b)):
            d = np.load(recordings[label])
            gm = None
            if "guidance" in d.files and d["guidance"].shape == task.grid.shape:
                gm = GuidanceMap(d["guidance"].astype(np.float32), task.grid, threshold=0.0)
            n_all = len(d["samples"])
            n = n_all
            if (
                base_of(label) != "RRT"
                and "first_samples" in d.files
                and 0 < int(d["first_samples"]) < n_all
            ):
                n = int(d["first_samples"])  # RRT*: the samples up to its first solution
            img = render_plan(
                task.grid,
                task.start,
                task.goal,
                d["path"],
                gm,
                d["tree"],
                d["samples"][:n],
                d["guided"][:n],
            )
            ax = axes[i][j]
            ax.imshow(img[:, :, ::-1], interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ng = int(d["guided"][:n].sum())
            plen = (
                float(np.hypot(*np.diff(d["path"], axis=0).T).sum())
                if len(d["path"]) > 1
                else math.nan
            )
            ratio = plen / task.optimal_length if math.isfinite(plen) else math.nan
            txt = f"{label}: {n} samples" + (f" ({ng} guided)" if ng else "")
            if n < n_all:
                txt += f" to the first solution, {n_all} in all"
            txt += (
                f"\nfinal path {plen:.1f} = {ratio:.3f} x near-optimal"
                if math.isfinite(plen)
                else "\nno path"
            )
            ax.set_title(txt, fontsize=9)
    fig.suptitle(
        f"{task.name}, run 0: orange = guided samples, blue-grey = uniform samples, grey = tree "
        "at the end, magenta = final path, blue = start, red = goal",
        fontsize=9,
    )
    fig.tight_layout()
    return _save(fig, path)


def make_plots(
    db_path: str | Path,
    out_dir: str | Path,
    tasks,
    time_limit: float,
    tolerance: float = 1.05,
    recordings_dir: str | Path | None = None,
    setting: str = "default",
) -> list[Path]:
    """All pictures of a benchmark at one range setting (the headline one); returns the
    written paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = [r for r in read_runs(db_path) if (r.get("exp_range_setting") or setting) == setting]
    ids = {r["id"] for r in runs}
    progress = [g for g in read_progress(db_path) if g["runid"] in ids]
    written = [
        plot_lengths(
            runs, out_dir / "lengths.png", f"Path length (successful runs; range {setting})"
        ),
        plot_samples(
            runs, out_dir / "samples.png", f"Samples drawn to the first solution (range {setting})"
        ),
        plot_convergence(runs, progress, out_dir / "convergence.png", time_limit, tolerance),
    ]
    if recordings_dir is not None and Path(recordings_dir).is_dir():
        for task in tasks:
            recs = {
                p.stem.split("__", 1)[1]: p
                for p in Path(recordings_dir).glob(f"{task.name}@{setting}__*.npz")
            }
            if not recs:
                continue
            p = plot_sampling(task, recs, out_dir / f"sampling_{task.name}.png")
            if p is not None:
                written.append(p)
    return written
