from __future__ import annotations

import numpy as np
import pytest

from lwplan_ompl import LwplanError, OccupancyGrid, load_map


def test_world_cell_round_trip():
    g = OccupancyGrid(np.ones((30, 40), bool), resolution=0.05, origin=(-1.0, 2.0))
    rng = np.random.default_rng(0)
    rows = rng.integers(0, 30, 200)
    cols = rng.integers(0, 40, 200)
    x, y = g.cell_to_world(rows, cols)
    r2, c2 = g.world_to_cell(x, y)
    assert (r2 == rows).all() and (c2 == cols).all()
    # x grows with the column, y with the row; the origin is the corner of cell (0, 0)
    assert g.cell_to_world(0, 0) == pytest.approx((-1.0 + 0.025, 2.0 + 0.025))
    assert g.world_to_cell(-1.0 + 0.05 * 3.2, 2.0 + 0.05 * 7.9) == (7, 3)
    assert g.bounds == pytest.approx((-1.0, 1.0, 2.0, 3.5))
    assert not g.contains(1.0, 2.5) and g.contains(0.999, 2.5)


def test_components_and_inflation():
    free = np.ones((20, 20), bool)
    free[:, 10] = False
    g = OccupancyGrid(free)
    assert not g.same_component((2, 2), (15, 2))
    assert g.same_component((2, 2), (5, 18))
    inflated = g.inflate(2.0)
    assert not inflated.free[:, 8:13].any()
    assert inflated.free[:, 7].all() and inflated.free[:, 13].all()
    assert g.clearance_map[5, 7] == pytest.approx(3.0)


def test_paper_convention_colour_image(tmp_path):
    import cv2

    img = np.full((10, 12, 3), 255, np.uint8)
    img[:, 5] = 0  # black wall
    img[2, 2] = (255, 0, 0)  # blue start (BGR)
    img[7, 9] = (0, 0, 255)  # red goal
    img[4, 3] = (0, 255, 0)  # green guidance
    path = tmp_path / "task.png"
    cv2.imwrite(str(path), img)
    g = load_map(path)
    assert g.shape == (10, 12)
    assert not g.free[:, 5].any()
    assert g.free[2, 2] and g.free[7, 9] and g.free[4, 3]


def test_mp_dataset_images(shared_data):
    for family in ("forest", "mazes", "single_bugtrap"):
        g = load_map(shared_data / "mp_validation" / family / "800.png")
        assert g.shape == (201, 201)
        assert 0.2 < g.free.mean() < 1.0


def test_movingai_maps(shared_data):
    g = load_map(shared_data / "movingai" / "orz100d.map")
    assert g.shape == (395, 412)
    text = (shared_data / "movingai" / "orz100d.map").read_text().splitlines()
    row = text[4 + 100]
    assert [c in ".GS" for c in row] == g.free[100].tolist()


def test_movingai_truncated_and_bad_chars(tmp_path):
    p = tmp_path / "m.map"
    p.write_text("type octile\nheight 3\nwidth 3\nmap\n...\n.@.\n")
    with pytest.raises(LwplanError, match="truncated"):
        load_map(p)
    p.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.X.\n")
    with pytest.raises(LwplanError, match="unknown cell characters"):
        load_map(p)


def test_ros_map_server_yaml(tmp_path):
    import cv2

    img = np.full((6, 8), 254, np.uint8)  # free (p ~ 0)
    img[0, :] = 0  # occupied (p = 1) at the top line of the image
    img[3, 3] = 205  # unknown (p ~ 0.196..0.65) -> treated as occupied
    cv2.imwrite(str(tmp_path / "m.pgm"), img)
    (tmp_path / "m.yaml").write_text(
        "image: m.pgm\nresolution: 0.05\norigin: [-2.0, -1.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    g = load_map(tmp_path / "m.yaml")
    assert g.resolution == 0.05 and g.origin == (-2.0, -1.0)
    # rows are flipped: the top line of the image is the last row (largest y)
    assert not g.free[5].any() and g.free[0].all()
    assert not g.free[2, 3]
    # world frame as in ROS: the lower-left pixel's corner is the origin
    assert g.is_free(-2.0 + 0.01, -1.0 + 0.01)
    assert not g.is_free(-2.0 + 0.01, -1.0 + 5 * 0.05 + 0.01)
    (tmp_path / "neg.yaml").write_text("image: m.pgm\nresolution: 0.05\nnegate: 1\n")
    gn = load_map(tmp_path / "neg.yaml")
    assert gn.free[5].all()  # negated: black (0) is free


@pytest.mark.parametrize(
    "content, suffix, message",
    [
        (b"not an image", ".png", "not a readable image"),
        (b"", ".png", "not a readable image"),
        (b"hello", ".xyz", "unknown map format"),
        (b"image: [\n", ".yaml", "not valid YAML"),
        (b"resolution: 1\n", ".yaml", "needs the keys"),
    ],
)
def test_bad_map_files(tmp_path, content, suffix, message):
    p = tmp_path / f"bad{suffix}"
    p.write_bytes(content)
    with pytest.raises(LwplanError, match=message):
        load_map(p)


def test_missing_and_tiny_maps(tmp_path):
    import cv2

    with pytest.raises(LwplanError, match="no such file"):
        load_map(tmp_path / "nope.png")
    cv2.imwrite(str(tmp_path / "one.png"), np.full((1, 1), 255, np.uint8))
    with pytest.raises(LwplanError, match="too small"):
        load_map(tmp_path / "one.png")
    with pytest.raises(LwplanError, match="too small"):
        OccupancyGrid(np.ones((0, 5), bool))
