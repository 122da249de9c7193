"""ROS map_server maps read as nav2's map_server reads them, and guidance on them."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from lwplan_ompl import GuidanceMap, LwplanError, load_map
from lwplan_ompl.maps import RosMapMeta, ros_cell_values

YAML = "image: {image}\nresolution: 0.1\norigin: [-3.0, -1.5, 0.0]\n{extra}"


def _ros_map(tmp_path, img: np.ndarray, extra: str = "", name: str = "m", suffix: str = ".png"):
    image = f"{name}{suffix}"
    if img.ndim == 3 and img.shape[2] == 4:
        assert cv2.imwrite(str(tmp_path / image), img)  # BGRA
    else:
        assert cv2.imwrite(str(tmp_path / image), img)
    (tmp_path / f"{name}.yaml").write_text(YAML.format(image=image, extra=extra))
    return tmp_path / f"{name}.yaml"


def test_trinary_thresholds_are_strict_and_unknown_is_an_obstacle(tmp_path):
    # occ = (255 - v) / 255. free_thresh 0.196 -> free when v > 205.02; occupied_thresh 0.65
    # -> occupied when v < 89.25. v = 205 (ROS's unknown grey) is unknown.
    row = np.array([[254, 206, 205, 150, 90, 89, 0, 254]], np.uint8)
    path = _ros_map(tmp_path, np.repeat(row, 3, axis=0), "mode: trinary\n")
    g = load_map(path)
    assert g.free[0].tolist() == [True, True, False, False, False, False, False, True]
    gu = load_map(path, unknown_free=True)
    assert gu.free[0].tolist() == [True, True, True, True, True, False, False, True]


def test_cell_values_match_map_server(tmp_path):
    row = np.array([[254, 206, 205, 150, 90, 89, 0]], np.uint8)
    meta = RosMapMeta(image=tmp_path, resolution=0.1, origin=(0, 0, 0))
    assert ros_cell_values(row, meta).tolist() == [[0, 0, -1, -1, -1, 100, 100]]
    negated = RosMapMeta(image=tmp_path, resolution=0.1, origin=(0, 0, 0), negate=True)
    assert ros_cell_values(row, negated).tolist() == [[100, 100, 100, -1, -1, -1, 0]]
    # scale: between the thresholds a graded value, rint(100 (occ - free) / (occ_t - free))
    scale = RosMapMeta(image=tmp_path, resolution=0.1, origin=(0, 0, 0), mode="scale")
    graded = [round(100 * ((255 - v) / 255 - 0.196) / (0.65 - 0.196)) for v in (205, 150, 90)]
    assert graded == [0, 48, 99]
    assert ros_cell_values(row, scale).tolist() == [[0, 0, *graded, 100, 100]]


def test_custom_thresholds_and_negate(tmp_path):
    row = np.array([[0, 100, 200, 255]], np.uint8)
    extra = "negate: 1\noccupied_thresh: 0.5\nfree_thresh: 0.3\n"
    g = load_map(_ros_map(tmp_path, np.repeat(row, 2, axis=0), extra))
    # negate: occ = v / 255 -> 0, 0.39 (unknown), 0.78, 1.0
    assert g.free[0].tolist() == [True, False, False, False]


def test_scale_mode_transparent_pixels_are_unknown(tmp_path):
    img = np.zeros((2, 4, 4), np.uint8)
    img[..., :3] = 254  # white
    img[..., 3] = 255  # opaque
    img[:, 1, 3] = 0  # transparent white
    img[:, 2, :3] = 0  # opaque black
    img[:, 3, :3] = 150  # opaque grey between the thresholds
    path = _ros_map(tmp_path, img, "mode: scale\n")
    assert load_map(path).free[0].tolist() == [True, False, False, False]
    assert load_map(path, unknown_free=True).free[0].tolist() == [True, True, False, True]


def test_trinary_mode_averages_alpha_in_as_nav2_does(tmp_path):
    img = np.zeros((2, 3, 4), np.uint8)
    img[..., :3] = 255
    img[..., 3] = 255
    img[:, 1, 3] = 0  # transparent white: shade (3 * 255 + 0) / 4 / 255 = 0.75 -> unknown
    img[:, 2, :3] = 0  # opaque black: shade 0.25 -> occ 0.75 -> occupied
    path = _ros_map(tmp_path, img)
    assert load_map(path).free[0].tolist() == [True, False, False]
    assert load_map(path, unknown_free=True).free[0].tolist() == [True, True, False]


def test_raw_mode_takes_values_as_they_are(tmp_path):
    row = np.array([[0, 100, 50, 101, 255]], np.uint8)
    meta = RosMapMeta(image=tmp_path, resolution=0.1, origin=(0, 0, 0), mode="raw", negate=True)
    assert ros_cell_values(row, meta).tolist() == [[0, 100, 50, -1, -1]]  # negate ignored
    path = _ros_map(tmp_path, np.repeat(row, 2, axis=0), "mode: raw\n", suffix=".pgm")
    assert load_map(path).free[0].tolist() == [True, False, False, False, False]
    assert load_map(path, unknown_free=True).free[0].tolist() == [True, False, True, True, True]


def test_sixteen_bit_image(tmp_path):
    row = np.array([[65535, 0, 40000]], np.uint16)
    g = load_map(_ros_map(tmp_path, np.repeat(row, 2, axis=0), suffix=".png"))
    # occ = 1 - v / 65535: 0 (free), 1 (occupied), 0.39 (unknown)
    assert g.free[0].tolist() == [True, False, False]


@pytest.mark.parametrize(
    "body, message",
    [
        (
            "image: m.png\nresolution: 0.1\nmode: fancy\n",
            r"unknown mode 'fancy'; use one of trinary, scale, raw",
        ),
        ("image: m.png\nresolution: .nan\n", r"'resolution' must be a finite number, got nan"),
        ("image: m.png\nresolution: -0.1\n", r"'resolution' must be > 0 metres"),
        ("image: m.png\nresolution: abc\n", r"'resolution' must be a number, got 'abc'"),
        (
            "image: m.png\nresolution: 0.1\norigin: [.nan, 0.0, 0.0]\n",
            r"'origin' must be a finite number, got nan",
        ),
        (
            "image: m.png\nresolution: 0.1\norigin: [1.0, .inf, 0.0]\n",
            r"'origin' must be a finite number, got inf",
        ),
        ("image: m.png\nresolution: 0.1\norigin: 3\n", r"'origin' must be \[x, y, yaw\]"),
        ("image: m.png\nresolution: 0.1\nnegate: maybe\n", r"'negate' must be 0 or 1"),
        ("image: m.png\nresolution: 0.1\nfree_thresh: 1.5\n", r"'free_thresh' must be in \[0, 1\]"),
        ("image: 12\nresolution: 0.1\n", r"'image' must be a file name"),
        (
            "image: nothere.png\nresolution: 0.1\n",
            r"cannot read map image .*nothere.png: no such file",
        ),
        ("image: adir\nresolution: 0.1\n", r"cannot read map image .*adir: it is a directory"),
        ("image: m.png\nresolution: 0.1\x00\n", r"not valid YAML"),
    ],
)
def test_bad_ros_yaml_gives_one_line_errors(tmp_path, body, message):
    cv2.imwrite(str(tmp_path / "m.png"), np.full((4, 4), 254, np.uint8))
    (tmp_path / "adir").mkdir()
    (tmp_path / "bad.yaml").write_text(body)
    with pytest.raises(LwplanError, match=message) as info:
        load_map(tmp_path / "bad.yaml")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "content", [bytes(range(256)), b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", b"\xff\xfeimage"]
)
def test_binary_yaml_is_refused_in_one_line(tmp_path, content):
    (tmp_path / "bin.yaml").write_bytes(content)
    with pytest.raises(LwplanError, match=r"bin.yaml: not (a UTF-8 text YAML file|valid YAML)"):
        load_map(tmp_path / "bin.yaml")


def test_directory_as_map_and_as_guidance(tmp_path):
    (tmp_path / "d.png").mkdir()
    with pytest.raises(LwplanError, match="it is a directory"):
        load_map(tmp_path / "d.png")
    grid = load_map(_ros_map(tmp_path, np.full((4, 5), 254, np.uint8)))
    with pytest.raises(LwplanError, match="guidance file .*d.png: it is a directory"):
        GuidanceMap.from_file(tmp_path / "d.png", grid)


def test_guidance_image_and_npy_agree_on_a_non_square_ros_map(tmp_path):
    """One convention for arrays (rows as load_map returns them), images are pictures."""
    h, w = 30, 50
    path = _ros_map(tmp_path, np.full((h, w), 254, np.uint8))
    grid = load_map(path)
    assert grid.shape == (h, w) and grid.origin == (-3.0, -1.5) and grid.y_up
    # Guidance painted on the picture: image rows 2..4 (near the top), columns 5..8.
    picture = np.zeros((h, w, 3), np.uint8)
    picture[2:5, 5:9] = (0, 255, 0)
    cv2.imwrite(str(tmp_path / "guide.png"), picture)
    from_png = GuidanceMap.from_file(tmp_path / "guide.png", grid, repair=False)
    # The top of the picture is the top of the world: y near the map's upper edge.
    rows, cols = np.nonzero(from_png.prob)
    assert sorted(set(rows)) == [h - 5, h - 4, h - 3] and sorted(set(cols)) == [5, 6, 7, 8]
    x, y = -3.0 + 6.5 * 0.1, -1.5 + (h - 3.5) * 0.1  # a point inside the painted block
    assert from_png.mass_at(np.array([x]), np.array([y]))[0]
    # The same guidance as an array, in load_map's rows, saved and read back: identical.
    np.save(tmp_path / "guide.npy", from_png.prob)
    from_npy = GuidanceMap.from_file(tmp_path / "guide.npy", grid, repair=False)
    assert np.array_equal(from_npy.prob, from_png.prob)
    # An array made from world coordinates lands at those coordinates.
    arr = np.zeros((h, w), np.float32)
    r, c = grid.world_to_cell(x, y)
    arr[r, c] = 1.0
    np.save(tmp_path / "point.npy", arr)
    point = GuidanceMap.from_file(tmp_path / "point.npy", grid, repair=False)
    pts = point.sample(200, np.random.default_rng(0))
    assert np.all(np.abs(pts[:, 0] - x) <= 0.05 + 1e-9) and np.all(
        np.abs(pts[:, 1] - y) <= 0.05 + 1e-9
    )
    # The picture's own pixel rows as an array are the mirror image (documented convention).
    np.save(tmp_path / "pixels.npy", picture[:, :, 1] / 255.0)
    pixels = GuidanceMap.from_file(tmp_path / "pixels.npy", grid, repair=False)
    assert np.array_equal(pixels.prob[::-1], from_png.prob)


def test_world_frame_of_a_ros_map(tmp_path):
    img = np.full((30, 50), 254, np.uint8)
    img[0, 49] = 0  # top-right pixel occupied
    grid = load_map(_ros_map(tmp_path, img))
    x0, x1, y0, y1 = grid.bounds
    assert (x0, y0) == (-3.0, -1.5)
    assert math.isclose(x1, 2.0) and math.isclose(y1, 1.5)
    assert not grid.is_free(1.95, 1.45) and grid.is_free(-2.95, -1.45)


def test_cli_unknown_option(tmp_path, capsys):
    from lwplan_ompl.cli import main

    img = np.full((40, 60), 254, np.uint8)
    img[:, 28:32] = 205  # a band of unknown cells between start and goal
    path = _ros_map(tmp_path, img)
    argv = ["plan", str(path), "--start", "-2.5", "0.5", "--goal", "2.5", "0.5", "--no-guidance"]
    assert main([*argv, "--time", "0.5"]) == 2
    assert "different free components" in capsys.readouterr().err
    assert main([*argv, "--time", "0.5", "--unknown", "free", "--planner", "RRT"]) == 0
    assert "solved" in capsys.readouterr().out
