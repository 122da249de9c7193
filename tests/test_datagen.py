"""Dataset generator: scene families, tasks, RRT ground truth, shards, resume, Dask, CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from datagen import cli
from datagen.groundtruth import ground_truth, rasterise_path
from datagen.job import DatagenError, Params, plan_shards, run_job
from datagen.scenes import DEFAULT_FAMILIES, FAMILIES, MIN_SIZE, generate_map
from datagen.tasks import TaskSampler, default_min_distance
from nets.training import shards

SMALL = dict(count=6, size=(48, 48), runs=5, tasks_per_map=2, maps_per_shard=1, seed=3)


def _bytes(directory: Path) -> dict[str, bytes]:
    files = sorted((directory / "shards").glob("*.npy")) + [directory / "manifest.json"]
    return {str(f.relative_to(directory)): f.read_bytes() for f in files}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The SMALL dataset made in this process (workers=1)."""
    out = tmp_path_factory.mktemp("ref") / "ds"
    run_job(out, Params(**SMALL), workers=1, progress=False)
    return out


# ------------------------------------------------------------------------------ families
# (free-fraction range, family) sanity bounds: solid-rock families are mostly obstacle,
# open families mostly free
FREE_RANGE = {
    "maze": (0.35, 0.9),
    "corridor": (0.05, 0.6),
    "rooms": (0.7, 0.97),
    "junction": (0.08, 0.6),
    "objects": (0.6, 0.93),
    "shelves": (0.4, 0.95),
}


@pytest.mark.parametrize("family", FAMILIES)
def test_family_makes_solvable_tasks(family: str) -> None:
    size = (48, 48)
    runs = 5
    kept = 0
    for i in range(3):
        rng = np.random.default_rng(100 + i)
        free = generate_map(family, size, rng)
        assert free.shape == size and free.dtype == bool
        lo, hi = FREE_RANGE[family]
        assert lo <= free.mean() <= hi, f"{family} map {i}: free fraction {free.mean():.2f}"
        task = TaskSampler(free, default_min_distance(*size)).sample(rng)
        assert task is not None
        (sx, sy), (gx, gy) = task
        assert math.hypot(gx - sx, gy - sy) >= default_min_distance(*size)
        gt = ground_truth(free, task.start, task.goal, runs=runs, seed=1 + i, min_successes=3)
        if not gt.kept:
            continue
        kept += 1
        assert 3 <= gt.successes <= runs
        assert gt.counts.dtype == np.uint8 and gt.mask.dtype == np.uint8
        assert gt.counts.max() <= gt.successes <= runs
        assert np.array_equal(gt.mask != 0, gt.counts > 0)
        assert not (gt.mask.astype(bool) & ~free).any(), "mask must hold only free cells"
        for x, y in (task.start, task.goal):
            assert gt.mask[int(y), int(x)] == 1
            assert gt.counts[int(y), int(x)] == gt.successes
    assert kept >= 2, f"{family}: most tasks unsolvable"


def test_families_are_seeded_and_distinct() -> None:
    for family in FAMILIES:
        a = generate_map(family, (64, 64), np.random.default_rng(7))
        b = generate_map(family, (64, 64), np.random.default_rng(7))
        c = generate_map(family, (64, 64), np.random.default_rng(8))
        assert np.array_equal(a, b)
        assert not np.array_equal(a, c)
    # non-square sizes work too
    for family in FAMILIES:
        assert generate_map(family, (40, 72), np.random.default_rng(1)).shape == (40, 72)


def test_shelves_have_aisles_one_cell_wide_and_one_floor() -> None:
    narrow = 0
    for k in range(12):
        free = generate_map("shelves", (128, 128), np.random.default_rng([3, k]))
        n, _ = cv2.connectedComponents(free.astype(np.uint8), connectivity=8)
        assert n - 1 == 1, f"shelves map {k}: {n - 1} free components"
        # a free cell between two rack cells: an aisle or cross aisle one cell wide
        rows = free[1:-1, :] & ~free[:-2, :] & ~free[2:, :]
        cols = free[:, 1:-1] & ~free[:, :-2] & ~free[:, 2:]
        narrow += bool(rows.any() or cols.any())
    assert narrow >= 3  # width 1 is one of the three aisle widths drawn


def test_shelves_job_lists_every_family(tmp_path: Path) -> None:
    out = tmp_path / "sh"
    params = Params(**{**SMALL, "count": 4, "families": ("shelves",), "maps_per_shard": 1})
    run_job(out, params, workers=1, progress=False)
    m = shards.read_manifest(out)
    assert m["families"] == list(FAMILIES) and FAMILIES[-1] == "shelves"
    fam = np.concatenate([shards.read_shard(out / e["file"])["family"] for e in m["shards"]])
    assert set(fam.tolist()) == {FAMILIES.index("shelves")}
    assert sum(m["counts"]["train"].values()) + sum(m["counts"]["test"].values()) == 4


def test_rasterise_path_thickness_and_clipping() -> None:
    free = np.ones((20, 20), bool)
    free[:, 10] = False
    pts = np.array([[2.5, 5.5], [17.5, 5.5]])
    thin = rasterise_path(pts, free, 1)
    thick = rasterise_path(pts, free, 3)
    assert thin[5, 2:10].all() and thin[4].sum() == 0
    assert thick[4:7, 3:10].all() and thick[3, 5] == 0 and thick[8, 5] == 0
    assert thick[:, 10].sum() == 0  # clipped to free cells
    assert thick[5, 2] == 1 and thick[5, 17] == 1


# ------------------------------------------------------------------------------ plan
def test_plan_split_is_by_map_and_exact() -> None:
    p = Params(count=1001, tasks_per_map=4, maps_per_shard=8)
    plan = plan_shards(p)
    assert sum(s.n_scenarios for s in plan) == 1001
    test = [s for s in plan if s.split == "test"]
    frac = sum(s.n_scenarios for s in test) / 1001
    assert 0.10 < frac < 0.20
    maps = {s.split: set() for s in plan}
    for s in plan:
        maps[s.split].update(range(s.first_map, s.first_map + s.n_maps))
    assert not maps["train"] & maps["test"]
    assert [s.split_index for s in test] == list(range(len(test)))


def test_reference_dataset(reference: Path) -> None:
    m = shards.read_manifest(reference)
    assert m["complete"] is True
    # a job of the default families records just those five, as before shelves existed
    assert m["families"] == list(DEFAULT_FAMILIES) == list(shards.FAMILIES[:5])
    assert m["size"] == [48, 48] and m["runs"] == 5
    total = sum(sum(c.values()) for c in m["counts"].values())
    assert total == SMALL["count"] == sum(e["count"] for e in m["shards"])
    ids = {"train": set(), "test": set()}
    for e in m["shards"]:
        arr = shards.read_shard(reference / e["file"], m["size"])
        assert len(arr) == e["count"]
        ids[e["split"]].update(int(v) for v in arr["map_id"])
        assert (arr["counts"] <= 5).all() and (arr["successes"] >= 3).all()
        assert not ((arr["mask"] != 0) & (arr["map"] == 0)).any()
    assert ids["test"] and not ids["train"] & ids["test"]
    train = shards.ScenarioDataset(reference, "train")
    assert len(train) == m["counts"]["train"]["maze"] + sum(
        v for k, v in m["counts"]["train"].items() if k != "maze"
    )


# ------------------------------------------------------------------------------ determinism
def test_same_bytes_with_two_workers(reference: Path, tmp_path: Path) -> None:
    run_job(tmp_path / "w2", Params(**SMALL), workers=2, progress=False)
    assert _bytes(tmp_path / "w2") == _bytes(reference)


def test_resume_after_interruption_gives_same_bytes(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    made = []

    def interrupt(spec) -> None:
        made.append(spec)
        if len(made) == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_job(out, Params(**SMALL), workers=1, progress=False, on_shard=interrupt)
    m = shards.read_manifest(out)
    assert m["complete"] is False and len(m["shards"]) == 1
    # a half-written shard left by a killed process is never counted or read
    stale = out / "shards" / ".train-00001.npy.abc123.tmp"
    stale.write_bytes(b"\x93NUMPY garbage")
    r = run_job(out, Params(**SMALL), workers=1, progress=False)
    assert r.shards_skipped == 1 and r.shards_made == len(plan_shards(Params(**SMALL))) - 1
    assert not stale.exists()
    assert _bytes(out) == _bytes(reference)
    assert run_job(out, Params(**SMALL), workers=1, progress=False).shards_made == 0


def test_shard_window_makes_the_same_shards_in_any_order(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    params = Params(**SMALL)
    assert len(plan_shards(params)) == 3
    r = run_job(out, params, workers=1, progress=False, shards=(2, None))
    assert r.shards_made == 1
    m = shards.read_manifest(out)
    assert m["complete"] is False and len(m["shards"]) == 1
    f = m["shards"][0]["file"]
    assert (out / f).read_bytes() == (reference / f).read_bytes()
    assert run_job(out, params, workers=1, progress=False, shards=(2, None)).shards_made == 0
    assert run_job(out, params, workers=1, progress=False, shards=(None, 2)).shards_made == 2
    assert _bytes(out) == _bytes(reference)
    with pytest.raises(DatagenError, match="outside the plan"):
        run_job(out, params, workers=1, progress=False, shards=(1, 9))


@pytest.mark.parametrize("window", ["3:9", "2:1", "x", "1-2", ":0"])
def test_cli_refuses_a_bad_shard_window_before_writing(window: str, tmp_path: Path, capsys) -> None:
    out = tmp_path / "ds"
    args = ["--out", str(out), "--count", "6", "--size", "48", "--runs", "5"]
    args += ["--tasks-per-map", "2", "--maps-per-shard", "1", "--workers", "1", "--quiet"]
    assert cli.main([*args, "--shards", window]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--shards" in err
    assert not out.exists()


def test_truncated_shard_is_made_again(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    run_job(out, Params(**SMALL), workers=1, progress=False)
    victim = out / shards.read_manifest(out)["shards"][0]["file"]
    victim.write_bytes(victim.read_bytes()[:500])
    run_job(out, Params(**SMALL), workers=1, progress=False)
    assert _bytes(out) == _bytes(reference)


@pytest.mark.slow
def test_dask_local_cluster_gives_same_bytes(reference: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None
    ) as cluster:
        run_job(
            tmp_path / "dask", Params(**SMALL), scheduler=cluster.scheduler_address, progress=False
        )
    assert _bytes(tmp_path / "dask") == _bytes(reference)


# ------------------------------------------------------------------------------ CLI
def _run_cli(args: list[str], capsys) -> tuple[int, str, str]:
    code = cli.main(args)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--families", "maze,castle"], "unknown family 'castle'"),
        (["--count", "0"], "--count must be at least 1"),
        (["--size", "20"], "too small for family"),
        (["--runs", "0"], "--runs must be in 1..255"),
        (["--runs", "300"], "--runs must be in 1..255"),
        (["--size", "big"], "expected N or HxW"),
    ],
)
def test_cli_bad_input(tmp_path: Path, capsys, extra: list[str], needle: str) -> None:
    out = tmp_path / "ds"
    args = ["--out", str(out), "--count", "2", "--quiet", *extra]
    code, _, err = _run_cli(args, capsys)
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_cli_unwritable_output(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = _run_cli(["--out", str(blocker / "ds"), "--count", "2", "--quiet"], capsys)
    assert code == 2 and "cannot create output directory" in err
    code, _, err = _run_cli(["--out", str(blocker), "--count", "2", "--quiet"], capsys)
    assert code == 2 and "not a directory" in err


def test_cli_refuses_other_dataset_unless_force(reference: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "ds"
    base = [
        "--out",
        str(out),
        "--size",
        "48",
        "--runs",
        "3",
        "--tasks-per-map",
        "1",
        "--maps-per-shard",
        "1",
        "--quiet",
        "--workers",
        "1",
    ]
    assert _run_cli([*base, "--count", "2"], capsys)[0] == 0
    before = _bytes(out)
    code, _, err = _run_cli([*base, "--count", "3"], capsys)
    assert code == 2 and "other parameters" in err and "count 2 -> 3" in err
    assert _bytes(out) == before
    code, _, _ = _run_cli([*base, "--count", "3", "--force"], capsys)
    assert code == 0
    m = shards.read_manifest(out)
    assert m["params"]["count"] == 3 and sum(e["count"] for e in m["shards"]) == 3
    assert len(list((out / "shards").glob("*.npy"))) == 3  # old shards gone, never mixed
    # a foreign dataset (no job file) is refused too
    code, _, err = _run_cli(["--out", str(reference), "--count", "2", "--quiet"], capsys)
    assert code == 2 and "already holds" in err


def test_force_deletes_nothing_while_another_run_holds_the_directory(
    reference: Path, tmp_path: Path
) -> None:
    import shutil

    from datagen.outdir import locked

    out = tmp_path / "ds"
    shutil.copytree(reference, out)
    before = _bytes(out)
    with locked(out), pytest.raises(DatagenError, match="another lwplan-datagen run"):
        run_job(out, Params(**{**SMALL, "count": 4}), force=True, progress=False)
    assert _bytes(out) == before


def test_cli_corrupt_shard_is_named(reference: Path, tmp_path: Path, capsys) -> None:
    import shutil

    ds = tmp_path / "ds"
    shutil.copytree(reference, ds)
    shard = ds / shards.read_manifest(ds)["shards"][0]["file"]
    shard.write_bytes(shard.read_bytes()[:1000])
    code, _, err = _run_cli(["preview", str(ds), "--out", str(tmp_path / "p.png")], capsys)
    assert code == 2 and str(shard) in err and len(err.strip().splitlines()) == 1
    code, _, err = _run_cli(
        ["export", str(ds), "--index", "0", "--out", str(tmp_path / "e")], capsys
    )
    assert code == 2 and str(shard) in err
    assert not (tmp_path / "p.png").exists()


def test_export_and_preview(reference: Path, tmp_path: Path, capsys) -> None:
    import cv2

    code, out, _ = _run_cli(
        ["export", str(reference), "--index", "1", "--out", str(tmp_path / "e")], capsys
    )
    assert code == 0
    meta = json.loads((tmp_path / "e" / "scenario.json").read_text())
    rec = shards.ScenarioDataset(reference, "train").record(1)
    assert meta["start"] == [float(v) for v in rec["start"]]
    guide = cv2.imread(str(tmp_path / "e" / "guidance.png"))[..., ::-1]
    mp = cv2.imread(str(tmp_path / "e" / "map.png"), cv2.IMREAD_GRAYSCALE)
    assert set(np.unique(mp)) <= {0, 255}
    assert np.array_equal(mp == 255, rec["map"] == 1)
    green = (guide == [0, 200, 0]).all(-1)
    assert green.any() and not (green & (rec["map"] == 0)).any()
    sx, sy = (int(v) for v in rec["start"])
    gx, gy = (int(v) for v in rec["goal"])
    assert (guide[sy, sx] == [0, 0, 255]).all() and (guide[gy, gx] == [255, 0, 0]).all()
    counts = cv2.imread(str(tmp_path / "e" / "counts.png"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(counts, rec["counts"])
    code, _, err = _run_cli(
        ["export", str(reference), "--index", "999", "--out", str(tmp_path / "x")], capsys
    )
    assert code == 2 and "out of range" in err
    code, _, _ = _run_cli(["preview", str(reference), "--out", str(tmp_path / "grid.png")], capsys)
    assert code == 0
    grid = cv2.imread(str(tmp_path / "grid.png"))
    assert grid is not None and grid.shape[0] > 300


def test_min_size_table_matches_generators() -> None:
    for family, n in MIN_SIZE.items():
        generate_map(family, (n, n), np.random.default_rng(0))
        with pytest.raises(ValueError):
            generate_map(family, (n - 1, n - 1), np.random.default_rng(0))
    with pytest.raises(DatagenError):
        Params(count=1, size=(20, 20), families=("maze",)).validate()


@pytest.mark.slow
def test_killed_process_resumes_to_same_bytes(tmp_path: Path) -> None:
    """SIGKILL a real ``lwplan-datagen`` mid-job, run it again, compare with an uninterrupted run."""
    import os
    import signal
    import subprocess
    import sys
    import time

    repo = Path(__file__).resolve().parents[1]
    params = dict(count=8, size=(48, 48), runs=30, tasks_per_map=1, maps_per_shard=1, seed=5)
    args = [
        "--count",
        "8",
        "--size",
        "48",
        "--runs",
        "30",
        "--tasks-per-map",
        "1",
        "--maps-per-shard",
        "1",
        "--seed",
        "5",
        "--workers",
        "1",
        "--quiet",
    ]
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(repo)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "datagen", "--out", str(out), *args], cwd=repo, env=env
    )
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                if len(shards.read_manifest(out)["shards"]) >= 2:
                    break
            except shards.ShardError:
                pass
            time.sleep(0.005)
        was_running = proc.poll() is None
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert was_running, "the job finished before it could be killed"
    m = shards.read_manifest(out)
    assert m["complete"] is False and 2 <= len(m["shards"]) < 8
    for e in m["shards"]:  # whatever the manifest lists is complete
        shards.read_shard(out / e["file"], m["size"])
    code = subprocess.run(
        [sys.executable, "-m", "datagen", "--out", str(out), *args], cwd=repo, env=env
    ).returncode
    assert code == 0
    ref = tmp_path / "ref"
    run_job(ref, Params(**params), workers=1, progress=False)
    assert _bytes(out) == _bytes(ref)


@pytest.mark.slow
def test_ctrl_c_with_two_workers_exits_130_and_resumes(tmp_path: Path) -> None:
    """SIGINT to a real ``lwplan-datagen --workers 2``: exit 130, one line, finished shards kept."""
    import os
    import signal
    import subprocess
    import sys
    import time

    repo = Path(__file__).resolve().parents[1]
    args = [
        "--count",
        "8",
        "--size",
        "48",
        "--runs",
        "30",
        "--tasks-per-map",
        "1",
        "--maps-per-shard",
        "1",
        "--seed",
        "6",
        "--workers",
        "2",
        "--quiet",
    ]
    out = tmp_path / "ds"
    env = {**os.environ, "PYTHONPATH": str(repo)}
    cmd = [sys.executable, "-m", "datagen", "--out", str(out), *args]
    # a background job of a non-interactive shell starts with SIGINT ignored, and a child would
    # inherit that: give the generator the default disposition, as a terminal would
    proc = subprocess.Popen(
        cmd,
        cwd=repo,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if len(shards.read_manifest(out)["shards"]) >= 1:
                break
        except shards.ShardError:
            pass
        time.sleep(0.005)
    assert proc.poll() is None, "the job finished before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    m = shards.read_manifest(out)
    assert not m["complete"] and len(m["shards"]) < 8
    assert subprocess.run(cmd, cwd=repo, env=env).returncode == 0
    assert shards.read_manifest(out)["complete"] is True


# ------------------------------------------------------------------ lineage accounting
def test_trained_scenarios_counts_what_training_sees(
    reference: Path, tmp_path: Path, capsys
) -> None:
    """``benchmarks.studies.trained_scenarios`` counts the scenarios lwplan-train keeps after its
    by-map hold-out, from the plan for a window, and each scenario once over stages."""
    from benchmarks.studies import trained_scenarios as ts

    params = Params(**SMALL)
    train_specs = [s for s in plan_shards(params) if s.split == "train"]
    assert len(train_specs) == 2  # 2 maps x 2 tasks in the train split
    ds = shards.ScenarioDataset(reference, "train")
    keep, held = shards.held_out_maps(ds, 0.5)
    assert len(keep) == 2 and len(held) == 2
    out = tmp_path / "count.json"
    whole = f"{reference}@0:{len(plan_shards(params))}"
    first = f"{reference}@{train_specs[0].index}:{train_specs[0].index + 1}"
    argv = [
        "--val-fraction",
        "0.5",
        "--stage",
        "a",
        str(reference),
        "--stage",
        "b",
        whole,
        "--stage",
        "c",
        first,
        "--out",
        str(out),
    ]
    assert ts.main(argv) == 0
    doc = json.loads(out.read_text())
    by_stage = {r["stage"]: r for r in doc["stages"]}
    assert by_stage["a"]["trained_on"] == by_stage["b"]["trained_on"] == len(keep)
    assert by_stage["a"]["train_split_scenarios"] == len(ds) == 4
    # one map alone: nothing can be held out, so both of its tasks are trained on; together
    # with stage a's map that makes every train-split scenario, each counted once
    assert by_stage["c"]["trained_on"] == 2
    assert by_stage["c"]["train_shards_on_disk_now"] == by_stage["c"]["train_shards"] == 1
    held_map = int(np.unique(ds.record(int(held[0]))["map_id"])[0])
    assert doc["distinct_total"] == (4 if train_specs[0].first_map == held_map else 2)
    capsys.readouterr()
    assert ts.main(["--stage", "x", f"{reference}@2:1"]) == 2
    assert "bad plan window" in capsys.readouterr().err
    assert ts.main(["--stage", "x", f"{reference}@0:99"]) == 2
    assert "outside" in capsys.readouterr().err
