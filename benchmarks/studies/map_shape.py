"""How sharp and how wide are a model's maps? Shape figures beside mIoU, per checkpoint.

``python -m benchmarks.studies.map_shape CKPT [CKPT ...] --data DIR [--split train] [--out FILE]``

mIoU scores a thresholded map against the RRT mask; the sampler draws from the probabilities
themselves, so two models with the same mIoU can guide differently. For every scenario of the
split, each checkpoint's single-pass map ``p`` (``(H, W)`` in [0, 1]) is compared with the
scenario's mask (cells on any of its RRT paths), and these figures are reported:

* ``area_ratio``: median over scenarios of the cells with ``p > 0.5`` over the mask's cells;
* ``mass_ratio``: median over scenarios of the sum of ``p`` over the mask's cells (how much
  probability the map spends, in units of the mask's area);
* ``p_on_mask``: mean ``p`` on mask cells, and ``p_off_mask``: mean ``p`` on free cells off
  the mask (all scenarios pooled);
* ``graded_share``: of the cells with ``p > 0.2``, the share with ``p < 0.8`` (pooled): near 0
  for a map that is all but binary, larger for one that grades its band.

It was used to compare two candidates for model 1.0 that scored differently on accuracy and on
the planning check (``docs/history/models.md``). Run on validation data.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from benchmarks.probe_io import (
    ProbeInputError,
    add_scoring_options,
    git_commit,
    open_models_and_split,
    write_result,
)

FIGURES = ("area_ratio", "mass_ratio", "p_on_mask", "p_off_mask", "graded_share")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.map_shape",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("checkpoints", type=Path, nargs="+", help="generator checkpoints (.pt)")
    add_scoring_options(ap, "benchmarks/results/map_shape.json")
    return ap


class ShapeAccumulator:
    """The figures of the module docstring, gathered batch by batch (only per-scenario ratios
    and pooled sums are kept, so memory does not grow with the maps)."""

    def __init__(self) -> None:
        self.area: list[np.ndarray] = []
        self.mass: list[np.ndarray] = []
        self.sums = np.zeros(6)  # p on mask, mask cells, p off mask, off cells, >0.2, graded

    def update(self, prob: np.ndarray, mask: np.ndarray, free: np.ndarray) -> None:
        """Add a batch: ``prob`` ``(N, H, W)`` float in [0, 1], ``mask`` and ``free``
        ``(N, H, W)`` bool (cells on an RRT path; free cells)."""
        cells = np.maximum(mask.sum(axis=(1, 2)), 1)
        self.area.append((prob > 0.5).sum(axis=(1, 2)) / cells)
        self.mass.append(prob.sum(axis=(1, 2)) / cells)
        off = free & ~mask
        above = prob > 0.2
        self.sums += [
            prob[mask].sum(),
            mask.sum(),
            prob[off].sum(),
            off.sum(),
            above.sum(),
            (above & (prob < 0.8)).sum(),
        ]

    def compute(self) -> dict[str, float]:
        """``{name: value}`` for every name in :data:`FIGURES`."""
        on, n_on, off, n_off, above, graded = self.sums
        return {
            "area_ratio": float(np.median(np.concatenate(self.area))),
            "mass_ratio": float(np.median(np.concatenate(self.mass))),
            "p_on_mask": float(on / n_on) if n_on else float("nan"),
            "p_off_mask": float(off / n_off) if n_off else float("nan"),
            "graded_share": float(graded / max(above, 1)),
        }


def shape_figures(prob: np.ndarray, mask: np.ndarray, free: np.ndarray) -> dict[str, float]:
    """The figures of the module docstring for one stack of maps (shapes as
    :meth:`ShapeAccumulator.update`)."""
    acc = ShapeAccumulator()
    acc.update(prob, mask, free)
    return acc.compute()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        models, dataset = open_models_and_split(
            args.checkpoints, args.data, args.split, args.batch_size
        )
    except ProbeInputError as exc:
        print(f"map_shape: error: {exc}", file=sys.stderr)
        return 2
    import torch
    from torch.utils.data import DataLoader

    from nets.models import to_model_input

    accs = [ShapeAccumulator() for _ in models]
    with torch.inference_mode():
        for x, y in DataLoader(dataset, batch_size=args.batch_size):
            mask, free = y[:, 0].numpy() > 0.5, x[:, 0].numpy() > 0.5
            for acc, model in zip(accs, models, strict=True):
                prob = model(to_model_input(x, model.input_kind))[:, 0].numpy()
                acc.update(prob, mask, free)
    rows = {}
    for ck, acc in zip(args.checkpoints, accs, strict=True):
        rows[str(ck)] = acc.compute()
        print(f"{str(ck):32s} " + " ".join(f"{k} {v:.4f}" for k, v in rows[str(ck)].items()))
    write_result(
        args.out,
        {
            "command": "python -m benchmarks.studies.map_shape " + " ".join(argv or sys.argv[1:]),
            "commit": git_commit(Path(__file__).resolve().parents[2]),
            "data": str(args.data),
            "split": args.split,
            "n": len(dataset),
            "figures": rows,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
