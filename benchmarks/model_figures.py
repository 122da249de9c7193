"""The model card's figure blocks: the shipped model's evaluations, speed, test-time
augmentation, planning checks, lineage and training run (registered in
:data:`benchmarks.docs_figures.BLOCKS`)."""

from __future__ import annotations

import math

from benchmarks.figures_base import (
    RESULTS,
    ROOT,
    FiguresError,
    command_of,
    f3,
    load,
    table,
)

NET_TEST = (
    (
        "generated scenes, five families (`gen_s13` test split)",
        "data/gen_s13",
        "net_eval_test_s13_model1.0.json",
    ),
    (
        "generated scenes, larger test split (`gen_s14`)",
        "data/gen_s14",
        "net_eval_test_s14_model1.0.json",
    ),
    (
        "warehouse floors (`shelves` test split)",
        "data/shelves",
        "net_eval_test_shelves_model1.0.json",
    ),
    ("MP dataset maps (real, 201-512 cells)", "data/eval_mp", "net_eval_mp_model1.0.json"),
    ("Moving AI maps (real)", "data/eval_movingai", "net_eval_movingai_model1.0.json"),
)
NET_VAL = (
    ("generated validation maps (`val16k`)", "data/val16k", "net_eval_val16k_model1.0.json"),
    (
        "warehouse validation split (`shelves`)",
        "data/shelves",
        "net_eval_val_shelves_model1.0.json",
    ),
)
TTA_FILE = "tta_views_model1.0.json"
TTA_TEST_FILE = "net_eval_test_s13_model1.0_tta.json"
ONNX_FILE = "onnx_speed_model0.8.json"
PLANNING_CHECKS = (
    (
        "40 generated validation tasks x 10 seeds",
        "planning_check/cmp_val40_model1.0_vs_model0.9.json",
    ),
    (
        "42 real-map tasks (MP, Moving AI) x 5 seeds",
        "planning_check/cmp_real_model1.0_vs_model0.9.json",
    ),
)


def _net_rows(sets) -> list[list[str]]:
    rows = []
    for label, data, f in sets:
        d = load(f)
        args = f"--data {data} --split {d.get('split', 'test')} --repeats {d.get('repeats', 3)}"
        rows.append(
            [
                label,
                str(d.get("n", "-")),
                f3(d.get("miou")),
                f3(d.get("mdice")),
                f3(d.get("connectivity")),
                f"`{RESULTS}/{f}` (`{args}`)",
            ]
        )
    return rows


NET_HEADER = [
    "evaluation set",
    "scenarios",
    "mIoU",
    "mDice",
    "connectivity",
    "result file (`lwplan-eval-net` arguments)",
]


def block_net_test() -> str:
    text = table(NET_HEADER, _net_rows(NET_TEST))
    text += (
        "\n\nOne forward pass per scenario (no test-time augmentation); prediction and ground "
        "truth binarised at 0.5, IoU and Dice per scenario, averaged; connectivity: the share of "
        "scenarios whose predicted region holds start and goal in one 8-connected component. "
        "Command: `lwplan-eval-net lwplan_ompl/data/models/default.pt ARGUMENTS --json` "
        "with each row's arguments; the datasets are made by `lwplan-datagen` (commands in "
        "the model card)."
    )
    return text


def block_net_val() -> str:
    text = table(NET_HEADER, _net_rows(NET_VAL))
    text += (
        "\n\nThe sets that chose the epoch (validation, not test; `val16k` is a dataset of its "
        "own, whose one split is called `train`). Command: `lwplan-eval-net "
        "lwplan_ompl/data/models/default.pt ARGUMENTS --json` with each row's arguments."
    )
    return text


def block_net_families() -> str:
    d = load(NET_TEST[0][2])
    fams = d.get("per_family", {})
    rows = [
        [
            name,
            str(int(f.get("n", 0))),
            f3(f.get("miou")),
            f3(f.get("mdice")),
            f3(f.get("connectivity")),
        ]
        for name, f in fams.items()
    ]
    return table(["family", "scenarios", "mIoU", "mDice", "connectivity"], rows) + (
        f"\n\nSource: `{RESULTS}/{NET_TEST[0][2]}` (the first row of the test table)."
    )


def block_net_speed() -> str:
    d = load(NET_TEST[0][2])
    o = load(ONNX_FILE)
    lat = o.get("latency_batch1", {})
    rows = [
        ["parameters", f"{d['params']:,}", f"UNet baseline {d['baseline']['params']:,}"],
        [
            "GFLOPs per 128 x 128 pass",
            f"{d['gflops_128']:.3f}",
            f"UNet {d['baseline']['gflops_128']:.1f}",
        ],
        [
            "PyTorch, batch 1, 2 threads, 128 / 256 cells",
            f"{d['cpu_ms_128']:.1f} / {d['cpu_ms_256']:.1f} ms",
            f"UNet {d['baseline']['cpu_ms_128']:.0f} / {d['baseline']['cpu_ms_256']:.0f} ms",
        ],
    ]
    for threads in (1, 2):
        cells = [lat.get(f"{s}_threads{threads}") for s in (64, 128, 256)]
        if all(cells):
            rows.append(
                [
                    f"ONNX Runtime, batch 1, {threads} thread{'s' if threads > 1 else ''}, 64 / 128 / 256 cells",
                    " / ".join(f"{c['onnx_ms']:.1f}" for c in cells) + " ms",
                    "PyTorch " + " / ".join(f"{c['torch_ms']:.1f}" for c in cells) + " ms",
                ]
            )
    fp = o.get("fresh_process_plan", {})
    if "onnx" in fp and "torch" in fp:
        rows.append(
            [
                "a fresh `lwplan plan` process (import, inference, plan)",
                f"{fp['onnx']['wall_s']:.2f} s, {fp['onnx']['peak_rss_mb']:.0f} MB peak (ONNX Runtime)",
                f"PyTorch {fp['torch']['wall_s']:.2f} s, {fp['torch']['peak_rss_mb']:.0f} MB",
            ]
        )
    agree = o.get("agreement", {})
    if agree:
        worst = max(v["max_abs_diff"] for v in agree.values())
        same = min(v["thresholded_identical_fraction"] for v in agree.values())
        rows.append(
            [
                "ONNX vs PyTorch, largest difference of a cell (64-512 cells)",
                f"{worst:.1e}",
                f"thresholded regions identical on {same * 100:.4g} % of cells",
            ]
        )
    text = table(["figure", "value", "for comparison"], rows)
    text += (
        f"\n\nSources: `lwplan-eval-net` of the test table's first row (`{RESULTS}/{NET_TEST[0][2]}`"
        f", {d.get('cpu_threads', '?')} threads); `{command_of(o, 'python -m benchmarks.onnx_speed')}` "
        f"(`{RESULTS}/{ONNX_FILE}`, run with model 0.8, which has the same architecture and size; "
        "latency does not depend on the weights). Timings are of a shared 2-core cloud machine."
    )
    return text


def block_tta() -> str:
    d = load(TTA_FILE)
    t = load(TTA_TEST_FILE)
    fig = d["figures"]
    names = {
        "identity": "1 (default)",
        "mirror2": "2 (mirror)",
        "turns4": "4 (quarter turns)",
        "d8": "8 (turns and mirrors)",
    }
    rows = [
        [names[k], f3(fig[k]["miou"]), f3(fig[k]["mdice"]), f3(fig[k]["connectivity"])]
        for k in names
        if k in fig
    ]
    text = table(["views averaged", "mIoU", "mDice", "connectivity"], rows)
    text += (
        f"\n\nOn the validation maps, {d.get('n')} scenarios: `{command_of(d, '')}` "
        f"(`{RESULTS}/{TTA_FILE}`). On the `gen_s13` test split with eight views: "
        f"{f3(t['miou'])} / {f3(t['mdice'])} / {f3(t['connectivity'])} at "
        f"{t['cpu_ms_128']:.0f} ms per task (PyTorch, 2 threads) "
        f"(`lwplan-eval-net ... --split test --tta --json`, `{RESULTS}/{TTA_TEST_FILE}`)."
    )
    return text


def block_planning_check() -> str:
    rows = []
    for label, f in PLANNING_CHECKS:
        d = load(f)
        r = d["ranges"]
        cells = [label]
        for rng in ("default", "paper"):
            x = r.get(rng, {})
            cells.append(
                f"{x.get('median_ratio', math.nan):.3f}x ({x.get('faster', 0):g} of {d.get('tasks')} "
                f"tasks faster; never reached: {x.get('never_new', 0)} vs {x.get('never_old', 0)})"
            )
        cells.append(f"`{RESULTS}/{f}`")
        rows.append(cells)
    text = table(
        [
            "tasks",
            "default range: model 1.0 / model 0.9",
            "paper step: model 1.0 / model 0.9",
            "result file",
        ],
        rows,
    )
    text += (
        "\n\nGuided RRT\\*'s time to 1.05x the near-optimal length, model 1.0 over model 0.9, "
        "median over tasks of the per-task ratio, mean over the four pairings of two sittings "
        "per model (tasks faster: mean over the pairings; `python -m benchmarks.studies.model_compare NEW_A.json NEW_B.json --old OLD_A.json "
        "OLD_B.json`, each sitting made by `python -m benchmarks.studies.repair_options`; the exact "
        "commands are in each file's `command`)."
    )
    return text


#: Earlier models: (version, what changed, result file on the `gen_s13` test split or None).
LINEAGE = (
    ("0.1", "first model: 2,400 generated scenarios, L1 + Dice from scratch", None),
    (
        "0.2",
        "fine-tuned on 9,600 generated scenarios; no adversarial term",
        "net_eval_test_s13_model0.2.json",
    ),
    ("0.3", "three datasets at once, warehouse floors added", "net_eval_test_s13_model0.3.json"),
    ("0.4", "first new maps of a 16,000-scenario job", "net_eval_test_s13_model0.4.json"),
    ("0.5", "all of that job's new maps", "net_eval_test_s13_model0.5.json"),
    ("0.6", "a fourth dataset of unseen maps", "net_eval_test_s13_model0.6.json"),
    ("0.7", "the fourth dataset grown", "net_eval_test_s13_model0.7.json"),
    ("0.8", "new maps only", "net_eval_test_s13_model0.8.json"),
    (
        "0.9",
        "plus 8,704 maps labelled by model 0.8's eight-view mean",
        "net_eval_test_s13_model0.9.json",
    ),
    (
        "1.0",
        "model 0.9 trained 7 more epochs on the ground-truth datasets (shipped)",
        "net_eval_test_s13_model1.0.json",
    ),
)
TRAIN_LOG = "training/model1.0.csv"
TRAIN_CONFIG = "training/model1.0_config.json"


def block_lineage() -> str:
    rows = []
    for version, what, f in LINEAGE:
        if f is None:
            rows.append([f"model {version}", what, "-", "-", "-"])
            continue
        d = load(f)
        rows.append(
            [
                f"model {version}",
                what,
                f3(d.get("miou")),
                f3(d.get("connectivity")),
                f"`{RESULTS}/{f}`",
            ]
        )
    text = table(["version", "what changed", "mIoU", "connectivity", "result file"], rows)
    return text + (
        "\n\nEach model continues the one before it. Figures on the `gen_s13` test split (320 "
        "scenarios, `lwplan-eval-net CKPT --data data/gen_s13 --split test --repeats 10 --json`); "
        "model 0.1 was not scored on it. The decisions behind each step: "
        "[docs/history/models.md](docs/history/models.md)."
    )


def block_training() -> str:
    import csv

    path = ROOT / RESULTS / TRAIN_LOG
    try:
        rows = list(csv.DictReader(path.open()))
    except FileNotFoundError as e:
        raise FiguresError(f"result file {RESULTS}/{TRAIN_LOG} is missing") from e
    cfg = load(TRAIN_CONFIG)
    n = cfg["dataset"]["n_train"]
    secs = [float(r["seconds"]) for r in rows]
    best = cfg.get("result", {}).get("best_epoch")
    last = rows[-1]
    parts = " + ".join(f"{p['n_train']:,}" for p in cfg["dataset"]["parts"])
    out = [
        ["training scenarios", f"{n:,} ({parts})"],
        ["validation scenarios (pick the epoch)", f"{cfg['dataset']['n_val']:,}"],
        ["epochs, batch size", f"{len(rows)}, {cfg['batch_size']}"],
        [
            "losses",
            f"L1 x {cfg['lambda_l1']:g} + soft Dice x {cfg['lambda_dice']:g}, adversarial x {cfg['lambda_gan']:g}",
        ],
        [
            "optimiser",
            f"Adam, betas {cfg['betas'][0]:g} / {cfg['betas'][1]:g}, learning rate {cfg['lr_g']:g}, {cfg['lr_schedule']} schedule",
        ],
        ["augmentation", "quarter turns and flips" if cfg.get("augment") else "none"],
        ["precision, device, threads", f"{cfg['precision']}, {cfg['device']}, {cfg['threads']}"],
        [
            "seconds per epoch",
            f"{min(secs):.0f}-{max(secs):.0f} ({min(secs) / n * 1000:.0f}-{max(secs) / n * 1000:.0f} s per 1,000 scenarios)",
        ],
        ["epoch kept", f"{best} (validation mIoU {float(last['val_miou']):.4f} at the last epoch)"],
    ]
    return table(["", "model 1.0"], out) + (
        f"\n\nSource: the run's `log.csv` and `config.json`, committed as `{RESULTS}/{TRAIN_LOG}` "
        f"and `{RESULTS}/{TRAIN_CONFIG}`."
    )
