"""Dataset generator on the user's own maps (``lwplan-datagen --maps MAPDIR``)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from datagen import cli
from datagen.sources import TOP_FAMILY, family_name
from datagen.tasks import TaskSampler
from lwplan_ompl import load_map
from lwplan_ompl.maps import list_map_files
from nets.resize import to_network_grid
from nets.training.shards import SPLITS, read_manifest, read_shard

SIZE = 32
ARGS = ["--size", str(SIZE), "--runs", "3", "--tasks-per-map", "1", "--quiet"]
FILES = ["mai/grid.map", "open.png", "ros/office.yaml", "wide/wide.png"]
FAMILIES = ["mai", "maps", "ros", "wide"]


def _make_maps(root: Path) -> Path:
    """Two PNGs (one 48 x 80), a Moving AI .map and a ROS yaml + pgm, each with a wall."""
    (root / "wide").mkdir(parents=True)
    (root / "mai").mkdir()
    (root / "ros").mkdir()
    a = np.full((40, 40), 255, np.uint8)
    a[10:30, 18:22] = 0
    cv2.imwrite(str(root / "open.png"), a)
    b = np.full((48, 80), 255, np.uint8)
    b[0:36, 38:42] = 0
    cv2.imwrite(str(root / "wide" / "wide.png"), b)
    rows = ["." * 10 + ("@@@" if 5 <= i < 30 else "...") + "." * 23 for i in range(36)]
    (root / "mai" / "grid.map").write_text(
        "type octile\nheight 36\nwidth 36\nmap\n" + "\n".join(rows) + "\n"
    )
    c = np.full((40, 40), 254, np.uint8)
    c[5:35, 20:23] = 0
    cv2.imwrite(str(root / "ros" / "office.pgm"), c)
    (root / "ros" / "office.yaml").write_text(
        "image: office.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    (root / "LICENSE").write_text("not a map\n")
    return root


def _bytes(directory: Path) -> dict[str, bytes]:
    files = sorted((directory / "shards").glob("*.npy")) + [directory / "manifest.json"]
    return {str(f.relative_to(directory)): f.read_bytes() for f in files}


def _records(directory: Path) -> tuple[dict, np.ndarray]:
    m = read_manifest(directory)
    recs = [np.asarray(read_shard(directory / s["file"])) for s in m["shards"]]
    return m, np.concatenate(recs)


@pytest.fixture(scope="module")
def maps(tmp_path_factory) -> Path:
    return _make_maps(tmp_path_factory.mktemp("maps") / "maps")


@pytest.fixture(scope="module")
def ref(maps: Path, tmp_path_factory) -> Path:
    """Four maps, one shard each (so one of them in the test split), one process."""
    out = tmp_path_factory.mktemp("ref") / "ds"
    rc = cli.main(
        ["--out", str(out), "--maps", str(maps), "--maps-per-shard", "1", "--workers", "1", *ARGS]
    )
    assert rc == 0
    return out


def test_listing_recursive_sorted_without_yaml_images(maps: Path) -> None:
    assert list_map_files(maps) == FILES  # office.pgm belongs to office.yaml; LICENSE no map
    assert family_name("open.png") == TOP_FAMILY
    assert family_name("forest/800.png") == "forest"
    assert family_name("a/b/c.png") == "a/b"


def test_manifest_names_families_and_files(ref: Path) -> None:
    m, recs = _records(ref)
    assert m["families"] == FAMILIES
    assert m["map_files"] == FILES
    assert m["map_shapes"] == [[36, 36], [40, 40], [40, 40], [48, 80]]
    assert m["params"]["map_files"] == FILES and len(m["params"]["maps_sha256"]) == 64
    assert m["complete"] is True and m["size"] == [SIZE, SIZE] and m["runs"] == 3
    assert [s["split"] for s in m["shards"]].count("test") == 1  # --test-fraction, by map
    assert sorted(recs["map_id"].tolist()) == [0, 1, 2, 3]
    for rec in recs:
        assert m["families"][rec["family"]] == family_name(m["map_files"][rec["map_id"]])
    for split in SPLITS:
        n = sum(s["count"] for s in m["shards"] if s["split"] == split)
        assert sum(m["counts"][split].values()) == n


def test_maps_resized_like_the_runtime(ref: Path, maps: Path) -> None:
    m, recs = _records(ref)
    min_d = m["params"]["min_distance"]
    for rec in recs:
        grid = load_map(maps / m["map_files"][rec["map_id"]])
        canvas, _, _, nh, nw = to_network_grid(grid.free, SIZE)
        free = rec["map"].astype(bool)
        assert np.array_equal(free, canvas)
        mask = rec["mask"].astype(bool)
        assert mask.any() and not (mask & ~free).any(), "mask only on free cells"
        assert np.array_equal(mask, rec["counts"] > 0)
        assert rec["counts"].max() <= rec["successes"] <= 3
        (sx, sy), (gx, gy) = rec["start"], rec["goal"]
        assert free[int(sy), int(sx)] and free[int(gy), int(gx)]
        assert math.hypot(gx - sx, gy - sy) >= min_d - 1e-6
        if m["map_files"][rec["map_id"]] == "wide/wide.png":
            assert (nh, nw) == (19, SIZE)  # 48 x 80 -> 19 x 32, aspect ratio kept
            assert not free[nh:].any() and not rec["counts"][nh:].any(), "padding is obstacle"
            assert free[:nh].mean() > 0.8


def test_same_bytes_with_two_workers(ref: Path, maps: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds2"
    rc = cli.main(
        ["--out", str(out), "--maps", str(maps), "--maps-per-shard", "1", "--workers", "2", *ARGS]
    )
    assert rc == 0
    assert _bytes(out) == _bytes(ref)


def test_split_test_is_an_evaluation_set(ref: Path, maps: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval"
    rc = cli.main(
        [
            "--out",
            str(out),
            "--maps",
            str(maps),
            "--split",
            "test",
            "--maps-per-shard",
            "3",
            "--workers",
            "1",
            *ARGS,
        ]
    )
    assert rc == 0
    m, recs = _records(out)
    assert [s["split"] for s in m["shards"]] == ["test", "test"]
    assert sum(m["counts"]["train"].values()) == 0 and sum(m["counts"]["test"].values()) == 4
    _, ref_recs = _records(ref)  # a scenario depends on its map id only, not on its shard
    order = np.argsort(ref_recs["map_id"])
    assert recs.tobytes() == ref_recs[order].tobytes()
    folder = tmp_path / "scen"
    assert (
        cli.main(["export", str(out), "--index", "3", "--split", "test", "--out", str(folder)]) == 0
    )
    meta = json.loads((folder / "scenario.json").read_text())
    assert meta["map_file"] == "wide/wide.png" and meta["family"] == "wide"


def test_resume_and_parameters_check(maps: Path, tmp_path: Path, capsys) -> None:
    mine = tmp_path / "maps"
    shutil.copytree(maps, mine)
    out = tmp_path / "ds"
    args = ["--out", str(out), "--maps", str(mine), "--workers", "1", *ARGS]
    assert cli.main(args) == 0
    capsys.readouterr()
    assert cli.main(args) == 0
    assert "already complete" in capsys.readouterr().out
    img = cv2.imread(str(mine / "open.png"), cv2.IMREAD_GRAYSCALE)
    img[0:3, 0:3] = 0
    cv2.imwrite(str(mine / "open.png"), img)
    before = _bytes(out)
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "map contents changed" in err
    assert _bytes(out) == before
    (mine / "open.png").rename(mine / "renamed.png")
    assert cli.main(args) == 2
    assert "1 removed (e.g. open.png)" in capsys.readouterr().err
    assert cli.main([*args, "--force"]) == 0
    assert read_manifest(out)["map_files"][1] == "renamed.png"


def _bad_folder(tmp: Path, kind: str, maps: Path) -> Path:
    root = tmp / kind
    if kind == "missing":
        return root
    root.mkdir()
    if kind == "empty":
        (root / "README.txt").write_text("no maps here\n")
    elif kind == "corrupt":
        shutil.copy(maps / "open.png", root / "a.png")
        (root / "b.png").write_bytes(b"\x89PNG broken")
    elif kind == "unsolvable":
        shutil.copy(maps / "open.png", root / "a.png")
        sub = root / "tiny"
        sub.mkdir()
        img = np.zeros((40, 40), np.uint8)
        img[2:6, 2:6] = 255
        cv2.imwrite(str(sub / "pocket.png"), img)
    return root


@pytest.mark.parametrize(
    ("kind", "extra", "needle"),
    [
        ("missing", [], "no such directory"),
        ("empty", [], "holds no map files"),
        ("corrupt", [], "b.png: not a readable image"),
        ("unsolvable", [], "map file tiny/pocket.png: no solvable task"),
        ("ok", ["--families", "maze"], "not allowed with argument --maps"),
        ("ok", ["--count", "4"], "--count does not go with --maps"),
        ("ok", ["--size", "32x48"], "must be square"),
        ("ok", ["--runs", "0"], "--runs must be in 1..255"),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(
    kind: str, extra: list[str], needle: str, maps: Path, tmp_path: Path, capsys
) -> None:
    folder = maps if kind == "ok" else _bad_folder(tmp_path, kind, maps)
    out = tmp_path / "out"
    assert (
        cli.main(["--out", str(out), "--maps", str(folder), "--workers", "1", *ARGS, *extra]) == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()


def test_has_task_is_exact() -> None:
    free = np.zeros((20, 20), bool)
    free[2:5, 2:18] = True  # a 3 x 16 band: interior cells are row 3, columns 3..16
    assert TaskSampler(free, 13.0).has_task()
    assert not TaskSampler(free, 13.5).has_task()
    assert TaskSampler(free, 13.0).sample(np.random.default_rng(0)) is not None


def test_mp_validation_maps(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "mp_validation"
    if not src.is_dir():
        pytest.skip("../shared/data/mp_validation is not present")
    picked = [sorted((src / fam).glob("*.png"))[0] for fam in ("forest", "mazes")]
    root = tmp_path / "mp"
    for p in picked:
        (root / p.parent.name).mkdir(parents=True)
        shutil.copy(p, root / p.parent.name / p.name)
    out = tmp_path / "ds"
    rc = cli.main(
        [
            "--out",
            str(out),
            "--maps",
            str(root),
            "--size",
            "48",
            "--runs",
            "3",
            "--tasks-per-map",
            "1",
            "--workers",
            "1",
            "--quiet",
        ]
    )
    assert rc == 0
    m, recs = _records(out)
    assert m["families"] == ["forest", "mazes"]
    assert m["map_files"] == [f"{p.parent.name}/{p.name}" for p in picked]
    assert m["map_shapes"] == [list(load_map(p).shape) for p in picked]
    for rec in recs:
        canvas = to_network_grid(load_map(root / m["map_files"][rec["map_id"]]).free, 48)[0]
        assert np.array_equal(rec["map"].astype(bool), canvas)
        assert not (rec["mask"].astype(bool) & ~canvas).any()
        assert rec["successes"] >= 2
