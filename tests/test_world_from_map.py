"""Worlds from ROS maps: rectangles cover the occupied cells exactly, glass stays invisible at oblique incidence,
goals are reachable, the CLI writes a loadable world file, bad inputs name the file."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.cli.world import main as world_main
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap, write_ros_map
from uncertnav_env.sensing.lidar import Lidar
from uncertnav_env.world.from_map import from_ros_map, rectangles, synthetic_slam_maps
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.reachability import reachability

GRID = GridSpec((0.0, 0.0), 0.05, (160, 200))  # 10 x 8 m


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 30), st.integers(1, 30), st.floats(0.1, 0.9), st.integers(0, 2**31 - 1))
def test_rectangles_cover_the_cells_exactly_once(rows, cols, p, seed):
    mask = np.random.default_rng(seed).random((rows, cols)) < p
    cover = np.zeros((rows, cols), dtype=int)
    for r0, c0, r1, c1 in rectangles(mask):
        assert r0 < r1 and c0 < c1
        cover[r0:r1, c0:c1] += 1
    np.testing.assert_array_equal(cover, mask.astype(int))


def room(tmp_path, unknown_corner=False):
    occ = np.zeros(GRID.shape)
    occ[:3, :] = occ[-3:, :] = occ[:, :3] = occ[:, -3:] = 1.0  # walls
    occ[60:65, 40:80] = 1.0  # a cabinet
    if unknown_corner:
        occ[140:157, 150:197] = np.nan
    glass = np.zeros(GRID.shape)
    glass[100, 20:150] = 1.0  # a 6.5 m pane at y = 5.0-5.05 m the laser does not see
    write_ros_map(tmp_path / "slam.yaml", RosMap.from_occupancy(occ, GRID, mode="trinary"))
    write_ros_map(tmp_path / "gt.yaml", RosMap.from_occupancy(glass, GRID, mode="trinary"))
    return tmp_path / "slam.yaml", tmp_path / "gt.yaml"


def test_a_room_with_an_invisible_pane(tmp_path):
    slam, gt = room(tmp_path)
    world = from_ros_map(slam, gt)
    glass = [s for s in world.solids if s.material == "glass"]
    assert len(glass) == 1 and len(world.solids) == 6  # 4 walls + cabinet merged into rectangles, 1 pane
    assert glass[0].polygon.min(axis=0) == pytest.approx((1.0, 5.0))
    lidar = Lidar(world)
    # below the pane, looking up at it head-on and at 45 degrees: seen, then missed (true distance still hits)
    x, y = lidar.native_scan(np.array([5.0, 3.5, math.pi / 2]))
    mid = len(x) // 2
    assert x[mid] == pytest.approx(1.5, abs=0.01) and y[mid] == pytest.approx(1.5, abs=0.01)
    x, y = lidar.native_scan(np.array([5.0, 3.5, math.pi / 4]))
    assert y[mid] == pytest.approx(1.5 * math.sqrt(2), abs=0.03) and x[mid] > y[mid] + 0.5
    assert len(world.goals) == 8
    env = gym.make("UncertNav-v0", world=world)
    obs, info = env.reset(seed=0)
    assert obs["laser"].shape == (128,)


def test_opaque_invisible_material_is_a_slab_above_the_scan_plane_and_unknown_is_solid(tmp_path):
    slam, gt = room(tmp_path, unknown_corner=True)
    world = from_ros_map(slam, gt, invisible_material="wood")
    top = next(s for s in world.solids if s.material == "wood")
    assert (top.z_min, top.z_max) == (0.70, 0.75)
    assert not top.visible_at(0.3) and top.collidable(1.2)
    free = from_ros_map(slam, gt, unknown="free")
    assert len(free.solids) < len(world.solids)


def test_cli_writes_a_world_file_and_bad_input_names_the_file(tmp_path, capsys):
    slam, gt = room(tmp_path)
    out = tmp_path / "lab.yaml"
    assert (
        world_main(["from-ros-map", str(slam), "--invisible", str(gt), "--out", str(out), "--name", "lab"])
        == 0
    )
    world = load_world(out)
    assert world.name == "lab" and any(s.material == "glass" for s in world.solids)
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    assert world_main(["from-ros-map", str(bad), "--out", str(tmp_path / "x.yaml")]) == 2
    assert "bad.yaml" in capsys.readouterr().err
    other = GridSpec((0.0, 0.0), 0.1, (10, 10))
    write_ros_map(tmp_path / "small.yaml", RosMap.from_occupancy(np.ones((10, 10)), other, mode="trinary"))
    with pytest.raises(ValueError, match="small.yaml: grid"):
        from_ros_map(slam, tmp_path / "small.yaml")


def test_synthetic_slam_maps_are_seeded_and_convert_into_an_enclosed_world(tmp_path):
    slam, invisible = synthetic_slam_maps(np.random.default_rng(5), (160, 240))
    again, _ = synthetic_slam_maps(np.random.default_rng(5), (160, 240))
    other, _ = synthetic_slam_maps(np.random.default_rng(6), (160, 240))
    np.testing.assert_array_equal(slam.image, again.image)
    assert not np.array_equal(slam.image, other.image)
    values = slam.ros_values()
    assert (values[:40] == -1).all() and (values[80, 40:-40] >= 0).all()  # 2 m of unknown around the building
    assert not np.any((invisible.ros_values() == 100) & (values != 0))  # glass only where the laser saw free
    write_ros_map(tmp_path / "slam.yaml", slam)
    world = from_ros_map(tmp_path / "slam.yaml")
    assert len(world.solids) > 100 and reachability(world).enclosed
