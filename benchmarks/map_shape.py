"""How sharp and how wide are a model's maps? Shape figures beside mIoU, per checkpoint.

``python -m benchmarks.map_shape CKPT [CKPT ...] --data DIR [--split train] [--out FILE]``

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

Session 19 used it to look at two candidates that scored differently on accuracy and on the
planning check (model card, "Stage 10 candidates"). Run on validation data.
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
        prog="python -m benchmarks.map_shape",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("checkpoints", type=Path, nargs="+", help="generator checkpoints (.pt)")
    add_scoring_options(ap, "benchmarks/results/map_shape.json")
    return ap


def shape_figures(prob: np.ndarray, mask: np.ndarray, free: np.ndarray) -> dict[str, float]:
    """The figures of the module docstring for a stack of maps.

    Args:
        prob: ``(N, H, W)`` float map values in [0, 1].
        mask: ``(N, H, W)`` bool, cells on an RRT path.
        free: ``(N, H, W)`` bool, free cells.

    Returns:
        ``{name: value}`` for every name in :data:`FIGURES`.
    """
    cells = np.maximum(mask.sum(axis=(1, 2)), 1)
    off = free & ~mask
    above = prob > 0.2
    return {
        "area_ratio": float(np.median((prob > 0.5).sum(axis=(1, 2)) / cells)),
        "mass_ratio": float(np.median(prob.sum(axis=(1, 2)) / cells)),
        "p_on_mask": float(prob[mask].mean()) if mask.any() else float("nan"),
        "p_off_mask": float(prob[off].mean()) if off.any() else float("nan"),
        "graded_share": float((above & (prob < 0.8)).sum() / max(int(above.sum()), 1)),
    }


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

    probs: list[list[np.ndarray]] = [[] for _ in models]
    masks, frees = [], []
    with torch.inference_mode():
        for x, y in DataLoader(dataset, batch_size=args.batch_size):
            masks.append(y[:, 0].numpy() > 0.5)
            frees.append(x[:, 0].numpy() > 0.5)
            for k, model in enumerate(models):
                probs[k].append(model(to_model_input(x, model.input_kind))[:, 0].numpy())
    mask, free = np.concatenate(masks), np.concatenate(frees)
    rows = {}
    for ck, p in zip(args.checkpoints, probs, strict=True):
        rows[str(ck)] = shape_figures(np.concatenate(p), mask, free)
        print(f"{str(ck):32s} " + " ".join(f"{k} {v:.4f}" for k, v in rows[str(ck)].items()))
    write_result(
        args.out,
        {
            "command": "python -m benchmarks.map_shape " + " ".join(argv or sys.argv[1:]),
            "commit": git_commit(Path(__file__).resolve().parents[1]),
            "data": str(args.data),
            "split": args.split,
            "n": len(dataset),
            "figures": rows,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
