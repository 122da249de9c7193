"""Training speed: seconds per training step in fp32 and bf16, and per epoch of 10,000 scenarios.

Times :func:`nets.training.step.train_step` (the very step ``lwplan-train`` runs: channels-last
tensors, bf16 forward passes under ``torch.autocast`` or none) at 128 x 128 with batch 16:

* ``steps``: wall and CPU seconds (``time.process_time``, all threads) per step, for the
  shipped recipe (``--lambda-gan 0``: generator only) and the paper's
  (``--lambda-gan 1``: discriminator step plus generator step), fp32 and bf16 interleaved
  (the order alternates between rounds), ``--steps`` timed steps after 2 warm-up steps per
  round; the median over rounds of the mean step time;
* ``loading``: seconds per batch of the training DataLoader (``--workers 0``, as the
  default) over a synthetic dataset: the part of an epoch that is not the step;
* ``epoch_s_per_10000`` (wall) and ``epoch_cpu_s_per_10000`` (CPU seconds, the figure that
  holds on a shared machine): (step + loading) x 10,000 / batch size, per recipe and
  precision;
* ``accuracy`` (unless ``--no-accuracy``): validation mIoU / mDice / connectivity after a
  short ``lwplan-train`` run (``--acc-epochs`` epochs) on a small synthetic dataset
  (:func:`nets.training.synthetic.make_synthetic_dataset`), fp32 vs bf16, same seed.

Usage::

    python benchmarks/studies/train_speed.py [--rounds 3] [--steps 5] [--size 128] [--batch-size 16]
        [--threads 0] [--device cpu|cuda] [--acc-epochs 4] [--no-accuracy]
        [--out benchmarks/results/train_speed.json]

The machine may be shared: the load average before and after is recorded, and the ratio
comes from interleaved rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import torch  # noqa: E402

from benchmarks.probe_io import cpu_model, git_commit  # noqa: E402
from nets.fileio import atomic_write_text  # noqa: E402
from nets.training import step  # noqa: E402
from nets.training import train as tr  # noqa: E402
from nets.training.factory import define_D, define_G  # noqa: E402
from nets.training.losses import GANLoss, GeneratorObjective, LossWeights  # noqa: E402
from nets.training.seeding import seed_torch  # noqa: E402
from nets.training.shards import ScenarioDataset  # noqa: E402
from nets.training.synthetic import make_synthetic_dataset  # noqa: E402


def _batches(data: Path, batch_size: int, n: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    from torch.utils.data import DataLoader

    loader = DataLoader(ScenarioDataset(data, "train"), batch_size=batch_size, shuffle=False)
    out = []
    for x, y in loader:
        out.append(
            (
                x.contiguous(memory_format=torch.channels_last),
                y.contiguous(memory_format=torch.channels_last),
            )
        )
        if len(out) == n:
            break
    return out


def _time_steps(
    batches: list[tuple[torch.Tensor, torch.Tensor]],
    lambda_gan: float,
    precision: str,
    steps: int,
    seed: int,
    device: torch.device,
) -> tuple[float, float]:
    """Mean (wall, CPU) seconds per step over ``steps`` steps after 2 warm-up steps (fresh
    networks)."""
    seed_torch(seed)
    G = define_G("lwnet").to(device=device, memory_format=torch.channels_last)
    D = define_D().to(device=device, memory_format=torch.channels_last)
    opt_g = torch.optim.Adam(G.parameters(), lr=0.005, betas=(0.5, 0.999))
    opt_d = torch.optim.Adam(D.parameters(), lr=0.001, betas=(0.5, 0.999))
    objective = GeneratorObjective(LossWeights(lambda_gan, 100.0, 10.0))
    gan_loss = GANLoss()
    amp = step.Amp(device, precision)
    G.train()
    D.train()
    t0 = c0 = 0.0
    for i in range(steps + 2):
        if i == 2:
            t0, c0 = time.perf_counter(), time.process_time()
        x, y = batches[i % len(batches)]
        step.train_step(
            G, D, opt_g, opt_d, x, y, objective, gan_loss, use_d=lambda_gan > 0, amp=amp
        )
    return (time.perf_counter() - t0) / steps, (time.process_time() - c0) / steps


def _loading_s_per_batch(data: Path, batch_size: int) -> float:
    from torch.utils.data import DataLoader

    ds = ScenarioDataset(data, "train")
    loader = DataLoader(ds, batch_size=batch_size, shuffle=True, num_workers=0)
    t0 = time.perf_counter()
    n = 0
    for _ in loader:
        n += 1
    return (time.perf_counter() - t0) / max(n, 1)


def _accuracy_run(
    data: Path, out: Path, precision: str, epochs: int, threads: int, device: str
) -> dict:
    argv = [
        "--data",
        str(data),
        "--out",
        str(out),
        "--epochs",
        str(epochs),
        "--batch-size",
        "16",
        "--lambda-gan",
        "0",
        "--precision",
        precision,
        "--device",
        device,
        "--seed",
        "0",
        "--no-progress",
    ]
    if threads:
        argv += ["--threads", str(threads)]
    t0 = time.perf_counter()
    rc = tr.main(argv)
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"lwplan-train {' '.join(argv)} exited {rc}")
    cfg = json.loads((out / "config.json").read_text())
    import csv

    rows = list(csv.DictReader((out / "log.csv").open()))
    last = rows[-1]
    return {
        "precision": cfg["precision"],
        "epochs": epochs,
        "wall_s": round(wall, 1),
        "best_val_miou": round(float(cfg["result"]["best_val_miou"]), 4),
        "last_epoch": {
            k: round(float(last[k]), 4)
            for k in ("val_miou", "val_mdice", "val_connectivity", "loss_l1", "loss_dice")
        },
        "sec_per_iter_per_epoch": [round(float(r["sec_per_iter"]), 3) for r in rows],
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    p.add_argument("--steps", type=int, default=5, help="timed steps per round (default 5)")
    p.add_argument("--size", type=int, default=128, help="map side in cells (default 128)")
    p.add_argument("--batch-size", type=int, default=16, help="batch size (default 16)")
    p.add_argument(
        "--threads", type=int, default=0, help="torch threads (default 0 = torch's default)"
    )
    p.add_argument(
        "--device",
        default="cpu",
        choices=("cpu", "cuda"),
        help="where the steps run (default cpu; the accuracy runs use it too)",
    )
    p.add_argument(
        "--acc-epochs", type=int, default=4, help="epochs of each accuracy run (default 4)"
    )
    p.add_argument(
        "--accuracy",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also compare accuracy after a short run (default on)",
    )
    p.add_argument(
        "--out",
        default=str(REPO / "benchmarks" / "results" / "train_speed.json"),
        help="result JSON",
    )
    args = p.parse_args(argv)
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        print("train_speed.py: error: --device cuda but no CUDA device", file=sys.stderr)
        return 2
    if args.threads:
        torch.set_num_threads(args.threads)
    precisions = ["fp32", "bf16"]
    has_bf16 = step.bf16_supported(device)
    result: dict = {
        "benchmark": "train_speed",
        "command": " ".join(
            [
                "python",
                "benchmarks/studies/train_speed.py",
                *(argv if argv is not None else sys.argv[1:]),
            ]
        ),
        "commit": git_commit(REPO),
        "machine": {
            "cpu": cpu_model(),
            "cores": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "device": str(device),
            "bf16_supported": has_bf16,
            "torch": torch.__version__,
            "load_avg_at_start": [round(v, 2) for v in os.getloadavg()],
        },
        "settings": {"size": args.size, "batch_size": args.batch_size, "model": "lwnet"},
    }
    if not has_bf16:
        print(f"this {device.type} has no bf16: the bf16 rows run in fp32", file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix="train-speed-") as tmp:
        data = make_synthetic_dataset(
            Path(tmp) / "ds",
            n_train=8 * args.batch_size,
            n_test=args.batch_size,
            size=args.size,
            seed=0,
        )
        batches = _batches(data, args.batch_size, 4)
        times: dict[str, dict[str, list[float]]] = {
            r: {q: [] for q in precisions} for r in ("no_gan", "gan")
        }
        cpu: dict[str, dict[str, list[float]]] = {
            r: {q: [] for q in precisions} for r in ("no_gan", "gan")
        }
        for rnd in range(args.rounds):
            order = precisions if rnd % 2 == 0 else precisions[::-1]
            for recipe, lam in (("no_gan", 0.0), ("gan", 1.0)):
                for prec in order:
                    wall, cpu_s = _time_steps(batches, lam, prec, args.steps, rnd, device)
                    times[recipe][prec].append(wall)
                    cpu[recipe][prec].append(cpu_s)
                    print(
                        f"round {rnd} {recipe:6s} {prec}: {wall:.3f} s/step wall, "
                        f"{cpu_s:.3f} CPU-s/step (load {os.getloadavg()[0]:.1f})",
                        flush=True,
                    )
        loading = statistics.median(_loading_s_per_batch(data, args.batch_size) for _ in range(3))
        steps: dict = {}
        for recipe, per in times.items():
            med = {q: statistics.median(v) for q, v in per.items()}
            med_cpu = {q: statistics.median(v) for q, v in cpu[recipe].items()}
            steps[recipe] = {
                **{
                    q: {
                        "median_s_per_step": round(med[q], 4),
                        "median_cpu_s_per_step": round(med_cpu[q], 4),
                        "rounds_s_per_step": [round(v, 4) for v in per[q]],
                        "rounds_cpu_s_per_step": [round(v, 4) for v in cpu[recipe][q]],
                        "epoch_s_per_10000": round((med[q] + loading) * 10000 / args.batch_size, 1),
                        "epoch_cpu_s_per_10000": round(
                            (med_cpu[q] + loading) * 10000 / args.batch_size, 1
                        ),
                    }
                    for q in precisions
                },
                "speedup_bf16_over_fp32": round(med["fp32"] / med["bf16"], 2),
                "speedup_bf16_over_fp32_cpu_time": round(med_cpu["fp32"] / med_cpu["bf16"], 2),
            }
        result["steps"] = steps
        result["loading_s_per_batch"] = round(loading, 4)
        for recipe, v in steps.items():
            print(
                f"{recipe}: fp32 {v['fp32']['median_cpu_s_per_step']:.3f} CPU-s/step, bf16 "
                f"{v['bf16']['median_cpu_s_per_step']:.3f} CPU-s/step "
                f"({v['speedup_bf16_over_fp32_cpu_time']}x; wall {v['speedup_bf16_over_fp32']}x); "
                f"epoch of 10,000: {v['fp32']['epoch_s_per_10000']:.0f} s fp32, "
                f"{v['bf16']['epoch_s_per_10000']:.0f} s bf16",
                flush=True,
            )
        print(f"loading: {loading:.3f} s/batch", flush=True)
        if args.accuracy:
            acc_data = make_synthetic_dataset(
                Path(tmp) / "acc", n_train=320, n_test=16, size=64, seed=1, shard_size=32
            )
            acc = {}
            for prec in precisions:
                acc[prec] = _accuracy_run(
                    acc_data,
                    Path(tmp) / f"run-{prec}",
                    prec,
                    args.acc_epochs,
                    args.threads,
                    args.device,
                )
                print(f"accuracy {prec}: {acc[prec]}", flush=True)
            result["accuracy"] = {
                "dataset": "nets.training.synthetic.make_synthetic_dataset(n_train=320, size=64, seed=1); "
                "validation: 10 % of the training maps held out (lwplan-train's default)",
                "recipe": "lwplan-train --lambda-gan 0 --batch-size 16 --seed 0",
                **acc,
            }
    result["machine"]["load_avg_at_end"] = [round(v, 2) for v in os.getloadavg()]
    out = Path(args.out)
    atomic_write_text(out, json.dumps(result, indent=2) + "\n", make_parents=True)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
