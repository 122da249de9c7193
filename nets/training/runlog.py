"""A training run's per-epoch record: ``log.csv`` and ``curves.png`` in RUNDIR.

Both are redrawn from the whole epoch history after every epoch (atomic writes), so an
interrupted run leaves the files of its last complete epoch.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from nets.fileio import atomic_write_bytes, atomic_write_text

__all__ = ["LOG_COLUMNS", "plot_curves", "write_log"]

#: The columns of ``log.csv``, in order: epoch number (1-based), the training losses' epoch
#: means, the validation metrics, wall-clock seconds of the epoch (training and validation)
#: and training seconds per iteration.
LOG_COLUMNS: tuple[str, ...] = (
    "epoch",
    "loss_d",
    "loss_g",
    "loss_gan",
    "loss_l1",
    "loss_dice",
    "loss_cldice",
    "val_miou",
    "val_mdice",
    "val_connectivity",
    "seconds",
    "sec_per_iter",
)


def write_log(path: Path, history: list[dict[str, float]]) -> None:
    """Rewrite ``log.csv`` from the epoch history (atomic)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(LOG_COLUMNS), extrasaction="ignore")
    writer.writeheader()
    for row in history:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    atomic_write_text(path, buf.getvalue(), make_parents=True)


def plot_curves(path: Path, history: list[dict[str, float]]) -> None:
    """Draw loss and validation curves per epoch to ``path`` (PNG, atomic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [r["epoch"] for r in history]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for key, label in (
        ("loss_g", "G total"),
        ("loss_d", "D"),
        ("loss_gan", "G GAN"),
        ("loss_l1", "L1"),
        ("loss_dice", "Dice"),
    ):
        ax1.plot(ep, [r[key] for r in history], marker="o", label=label)
    ax1.set_yscale("symlog", linthresh=1e-2)
    ax1.set_xlabel("epoch")
    ax1.set_title("training losses (epoch means)")
    ax1.legend()
    for key, label in (
        ("val_miou", "mIoU"),
        ("val_mdice", "mDice"),
        ("val_connectivity", "connectivity"),
    ):
        ax2.plot(ep, [r[key] for r in history], marker="o", label=label)
    ax2.set_ylim(0, 1)
    ax2.set_xlabel("epoch")
    ax2.set_title("validation (held-out maps or val split)")
    ax2.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue(), make_parents=True)
