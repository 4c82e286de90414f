"""ROS map_server format: round trips, ROS value semantics, and clear errors for malformed maps."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from uncertnav_env.mapping import GridSpec, RosMap, RosMapError, read_ros_map, write_ros_map

GRID = GridSpec((-1.5, 2.25), 0.05, (7, 11))


def _yaml(path: Path, **fields) -> Path:
    doc = {
        "image": "m.pgm",
        "resolution": 0.05,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    doc.update(fields)
    lines = [f"{k}: {v}" for k, v in doc.items() if v is not None]
    path.write_text("\n".join(lines) + "\n")
    return path


def _pgm(path: Path, top_first: np.ndarray) -> None:
    h, w = top_first.shape
    path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + top_first.astype(np.uint8).tobytes())


@pytest.mark.parametrize("image", ["m.pgm", "m.png"])
@pytest.mark.parametrize("negate", [False, True])
def test_scale_round_trip_lossless_within_quantisation(tmp_path, image, negate):
    occ = np.random.default_rng(0).uniform(0, 1, GRID.shape)
    written = RosMap.from_occupancy(
        occ, GRID, mode="scale", occupied_thresh=0.75, free_thresh=0.02, negate=negate
    )
    write_ros_map(tmp_path / "m.yaml", written, image=image)
    back = read_ros_map(tmp_path / "m.yaml")
    assert back.grid == GRID and back.mode == "scale" and back.negate == negate
    assert (back.occupied_thresh, back.free_thresh) == (0.75, 0.02)
    assert np.abs(back.occupancy() - occ).max() <= 0.5 / 255 + 1e-12
    np.testing.assert_array_equal(back.ros_values(), written.ros_values())
    # scale-mode ROS values: the map_server formula on the read-back occupancy
    o = back.occupancy()
    expected = np.where(o > 0.75, 100, np.where(o < 0.02, 0, np.trunc(1 + 98 * (o - 0.02) / 0.73)))
    np.testing.assert_array_equal(back.ros_values(), expected.astype(np.int8))


@pytest.mark.parametrize("image", ["t.pgm", "t.png"])
def test_trinary_round_trip_like_map_saver(tmp_path, image):
    values = np.random.default_rng(1).choice(np.array([-1, 0, 100], dtype=np.int8), GRID.shape)
    write_ros_map(tmp_path / "t.yaml", RosMap.from_ros_values(values, GRID), image=image)
    back = read_ros_map(tmp_path / "t.yaml")
    np.testing.assert_array_equal(back.ros_values(), values)
    assert back.mode == "trinary"
    # map_saver's pixel values: 0 occupied, 254 free, 205 unknown
    assert set(np.unique(back.image)) <= {0, 205, 254}


def test_image_rows_are_flipped_to_grid_convention(tmp_path):
    top_first = np.full((3, 4), 254, np.uint8)
    top_first[0, 1] = 0  # top row = highest y
    _pgm(tmp_path / "m.pgm", top_first)
    m = read_ros_map(_yaml(tmp_path / "m.yaml", origin=[1.0, -2.0, 0.0]))
    values = m.ros_values()
    assert values[2, 1] == 100 and values.sum() == 100
    assert m.grid.origin == (1.0, -2.0) and m.grid.shape == (3, 4)
    np.testing.assert_allclose(m.grid.cell_center([2, 1]), [1.075, -1.875])
    # and writing puts it back on top
    write_ros_map(tmp_path / "w.yaml", m)
    assert np.asarray(Image.open(tmp_path / "w.pgm"))[0, 1] == 0


def test_thresholds_negate_and_modes(tmp_path):
    pixels = np.array([[0, 50, 89, 90, 200, 205, 206, 254, 255]], np.uint8)  # occ = (255 - v) / 255
    _pgm(tmp_path / "m.pgm", pixels)
    occ = (255 - pixels[0].astype(float)) / 255
    tri = read_ros_map(_yaml(tmp_path / "a.yaml")).ros_values()[0]
    np.testing.assert_array_equal(tri, np.where(occ > 0.65, 100, np.where(occ < 0.196, 0, -1)))
    # 89 -> occ 0.651 > 0.65; 90 -> 0.647; 205 -> 0.19608 (not < 0.196: unknown); 206 -> 0.192
    assert tri.tolist() == [100, 100, 100, -1, -1, -1, 0, 0, 0]
    neg = read_ros_map(_yaml(tmp_path / "b.yaml", negate=1)).ros_values()[0]
    nocc = pixels[0] / 255
    np.testing.assert_array_equal(neg, np.where(nocc > 0.65, 100, np.where(nocc < 0.196, 0, -1)))
    scale = read_ros_map(_yaml(tmp_path / "c.yaml", mode="scale", occupied_thresh=0.9, free_thresh=0.1))
    s = scale.ros_values()[0]
    mid = np.trunc(1 + 98 * (occ - 0.1) / 0.8).astype(np.int8)
    np.testing.assert_array_equal(s, np.where(occ > 0.9, 100, np.where(occ < 0.1, 0, mid)))
    raw_pixels = np.array([[0, 50, 89, 90, 100, 255]], np.uint8)
    _pgm(tmp_path / "raw.pgm", raw_pixels)
    raw = read_ros_map(_yaml(tmp_path / "d.yaml", mode="raw", image="raw.pgm")).ros_values()[0]
    np.testing.assert_array_equal(raw, raw_pixels[0].view(np.int8))  # 255 -> -1, as ROS stores it


def test_a_raw_map_outside_ros_values_names_the_file_and_pixel(tmp_path):
    """A map_saver image (205 = unknown grey) read in raw mode holds no ROS values; the error says where."""
    pixels = np.zeros((3, 4), np.uint8)  # raw 0 = free
    pixels[1, 2] = 205  # row 1 from the top
    _pgm(tmp_path / "m.pgm", pixels)
    path = _yaml(tmp_path / "raw.yaml", mode="raw")
    with pytest.raises(RosMapError, match=r"row 1, column 2 .* ROS value -51") as info:
        read_ros_map(path)
    assert str(path) in str(info.value) and "m.pgm" in str(info.value)


@pytest.mark.parametrize("content", [b"\x89PNG\r\n\x1a\n\x00\xff", "image: caf\xe9.pgm\n".encode("latin-1")])
def test_a_binary_or_latin1_map_yaml_names_the_file(tmp_path, content):
    path = tmp_path / "map.yaml"
    path.write_bytes(content)
    with pytest.raises(RosMapError, match="not UTF-8") as info:
        read_ros_map(path)
    assert str(path) in str(info.value)


def test_alpha_channel_semantics(tmp_path):
    grey = np.array([[128, 128, 0]], np.uint8)
    alpha = np.array([[255, 0, 0]], np.uint8)
    Image.fromarray(np.stack([grey, alpha], -1), mode="LA").save(tmp_path / "m.png")
    scale = read_ros_map(_yaml(tmp_path / "s.yaml", image="m.png", mode="scale")).ros_values()[0]
    # opaque mid-grey is a scaled value; transparent mid-grey is unknown; a black pixel is occupied first
    assert 1 <= scale[0] <= 99 and scale[1] == -1 and scale[2] == 100
    tri = read_ros_map(_yaml(tmp_path / "t.yaml", image="m.png")).occupancy()[0]
    np.testing.assert_allclose(
        tri, (255 - (grey[0] + alpha[0].astype(float)) / 2) / 255
    )  # ROS averages alpha in
    with_unknown = np.full(GRID.shape, 0.3)
    with_unknown[2, 3] = np.nan
    write_ros_map(
        tmp_path / "u.yaml", RosMap.from_occupancy(with_unknown, GRID, occupied_thresh=0.75, free_thresh=0.02)
    )
    v = read_ros_map(tmp_path / "u.yaml").ros_values()
    assert v[2, 3] == -1 and np.all(np.delete(v.ravel(), 2 * 11 + 3) > 0)
    with pytest.raises(ValueError, match="PGM"):
        write_ros_map(tmp_path / "x.yaml", RosMap.from_occupancy(with_unknown, GRID), image="x.pgm")


def test_rgb_images_average_their_channels(tmp_path):
    rgb = np.array([[[0, 0, 0], [255, 255, 255], [30, 60, 90]]], np.uint8)
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "m.png")
    m = read_ros_map(_yaml(tmp_path / "m.yaml", image="m.png"))
    np.testing.assert_allclose(m.occupancy()[0], [1.0, 0.0, (255 - 60) / 255])


@pytest.mark.parametrize(
    ("fields", "field"),
    [
        (dict(resolution=None), "resolution"),
        (dict(resolution=-0.05), "resolution"),
        (dict(resolution="'fine'"), "resolution"),
        (dict(origin="[0.0, 0.0]"), "origin"),
        (dict(origin="[0.0, 0.0, 0.5]"), "origin[2]"),
        (dict(negate=2), "negate"),
        (dict(occupied_thresh=1.5), "occupied_thresh"),
        (dict(free_thresh=0.9), "free_thresh"),
        (dict(mode="fancy"), "mode"),
        (dict(image=None), "image"),
        (dict(colour="red"), "colour"),
        (dict(image="missing.pgm"), "image"),
    ],
)
def test_malformed_yaml_fields_name_file_and_field(tmp_path, fields, field):
    _pgm(tmp_path / "m.pgm", np.zeros((2, 2), np.uint8))
    path = _yaml(tmp_path / "m.yaml", **fields)
    with pytest.raises(RosMapError) as err:
        read_ros_map(path)
    assert err.value.field.startswith(field)
    assert str(path) in str(err.value) and field in str(err.value)


def test_origin_yaw_is_unsupported(tmp_path):
    _pgm(tmp_path / "m.pgm", np.zeros((2, 2), np.uint8))
    with pytest.raises(RosMapError, match="yaw .* not supported"):
        read_ros_map(_yaml(tmp_path / "m.yaml", origin=[0.0, 0.0, 1.57]))


def test_malformed_yaml_and_images(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: [unclosed\nresolution: 0.05\n")
    with pytest.raises(RosMapError, match="bad.yaml: <yaml>: not valid YAML"):
        read_ros_map(bad)
    bad.write_text("- just\n- a list\n")
    with pytest.raises(RosMapError, match="mapping"):
        read_ros_map(bad)
    with pytest.raises(RosMapError, match="file"):
        read_ros_map(tmp_path / "nowhere.yaml")
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 4\n255\n\x00\x01")  # truncated pixel data
    with pytest.raises(RosMapError, match=r"image \(.*m.pgm\): unreadable"):
        read_ros_map(_yaml(tmp_path / "m.yaml"))
    (tmp_path / "m.pgm").write_bytes(b"this is not an image")
    with pytest.raises(RosMapError, match="unreadable"):
        read_ros_map(_yaml(tmp_path / "m.yaml"))
    Image.fromarray(np.zeros((2, 2), np.uint16)).save(tmp_path / "deep.png")
    with pytest.raises(RosMapError, match="unsupported image mode"):
        read_ros_map(_yaml(tmp_path / "m.yaml", image="deep.png"))


def test_ros_map_validates_sizes():
    with pytest.raises(ValueError, match="does not match grid"):
        RosMap(np.zeros((3, 3), np.uint8), GRID)
    with pytest.raises(ValueError, match="does not match grid"):
        RosMap.from_occupancy(np.zeros((3, 3)), GRID)
    with pytest.raises(ValueError, match="thresholds"):
        RosMap(np.zeros(GRID.shape, np.uint8), GRID, occupied_thresh=0.1, free_thresh=0.2)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        RosMap.from_occupancy(np.full(GRID.shape, 1.5), GRID)


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    ros_map = RosMap.from_occupancy(np.full(GRID.shape, 0.5), GRID)
    real_replace = os.replace

    def failing_replace(src, dst):
        if str(dst).endswith(".yaml"):
            raise OSError("disk full")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        write_ros_map(tmp_path / "m.yaml", ros_map)
    assert list(tmp_path.iterdir()) == []  # neither the image nor a temporary file remains
    monkeypatch.setattr(os, "replace", real_replace)
    write_ros_map(tmp_path / "m.yaml", ros_map)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pgm", "m.yaml"]
