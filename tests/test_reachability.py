"""Reachability of a world for the robot's disc: the flood fill against scipy, the load-time check and its
error, the benchmark's exclusion of unreachable goals, and reachable free space for sampling tasks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.ndimage
import shapely
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from uncertnav_env.robot import RobotConfig
from uncertnav_env.world.fileformat import WorldFileError, world_from_dict
from uncertnav_env.world.loader import available_worlds, load_world
from uncertnav_env.world.reachability import (
    UnreachableError,
    UnreachableGoalsWarning,
    check_reachable,
    flood_fill,
    reachability,
    unreachable_places,
    without_unreachable_goals,
)

RADIUS = RobotConfig().radius


def room(obstacles=(), goals=((8.0, 4.0),), start=(2.0, 4.0)):
    """A 10 x 8 m walled room with extra ``obstacles``; goals ``g0, g1, ...``."""
    walls = [{"kind": "wall", "points": [[0, 0], [10, 0], [10, 8], [0, 8], [0, 0]]}]
    return {
        "format": "uncertnav-world",
        "version": 1,
        "name": "room",
        "obstacles": walls + list(obstacles),
        "start": {"xy": list(start)},
        "goals": [{"name": f"g{i}", "xy": list(xy)} for i, xy in enumerate(goals)],
    }


def sealed_room(goals=((8.0, 4.0), (2.0, 6.0), (8.0, 6.0))):
    """Goals east of x = 5 lie behind a wall without a door."""
    return room([{"kind": "wall", "points": [[5, 0], [5, 8]]}], goals=goals)


def write(tmp_path, data):
    path = tmp_path / "w.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.3, 0.8), st.integers(1, 40), st.integers(1, 40))
def test_flood_fill_equals_scipy_label_component(seed, density, rows, cols):
    free = np.random.default_rng(seed).uniform(size=(rows, cols)) < density
    seeds = np.argwhere(free)
    if len(seeds) == 0:
        assert not flood_fill(free, (0, 0)).any()
        return
    seed_cell = tuple(seeds[len(seeds) // 2])
    labels, _ = scipy.ndimage.label(free)  # 4-connectivity by default
    np.testing.assert_array_equal(flood_fill(free, seed_cell), labels == labels[seed_cell])
    assert not flood_fill(free, (rows, 0)).any()  # outside: nothing


@pytest.mark.parametrize("name", available_worlds())
def test_builtin_worlds_are_fully_reachable(name):
    world = load_world(name)  # checks reachability
    reach = reachability(world)
    assert reach.start and reach.enclosed and reach.goals.all()
    assert unreachable_places(world, reach) == []


def test_loading_a_world_with_unreachable_goals_is_an_error_listing_them(tmp_path):
    path = write(tmp_path, sealed_room())
    with pytest.raises(UnreachableError) as info:
        load_world(path)
    err = info.value
    assert isinstance(err, WorldFileError) and str(path) in str(err)
    assert err.places == ["goals[0] 'g0' at [8.0, 4.0]", "goals[2] 'g2' at [8.0, 6.0]"]
    assert "radius 0.18 m" in str(err)
    assert len(load_world(path, check_reachable=False).goals) == 3  # the check can be skipped


def test_an_enclosed_start_reaches_no_goal_and_a_start_without_room_is_reported():
    box = {"kind": "wall", "points": [[1.5, 3.5], [2.5, 3.5], [2.5, 4.5], [1.5, 4.5], [1.5, 3.5]]}
    world = world_from_dict(room([box], goals=((8.0, 4.0), (8.0, 6.0)), start=(2.0, 4.0)))
    with pytest.raises(UnreachableError, match=r"goals: .*'g0' at \[8.0, 4.0\]; goals\[1\] 'g1'"):
        check_reachable(world)
    with pytest.raises(UnreachableError, match="only 0 reachable goal"):
        without_unreachable_goals(world)
    tight = world_from_dict(room(start=(0.075 + 0.25, 4.0)))  # 0.25 m from the west wall's face
    check_reachable(tight)
    with pytest.raises(UnreachableError, match=r"start: .*radius 0.3 m.*start at \[0.325, 4.0\]"):
        check_reachable(tight, robot_radius=0.3)


@pytest.mark.parametrize(("gap", "passes"), [(0.42, True), (0.34, False)])
def test_a_gap_passes_only_when_the_disc_fits(gap, passes):
    wall = [{"kind": "wall", "points": [[5, 0], [5, 4 - gap / 2]]},  # walls end exactly at their points
            {"kind": "wall", "points": [[5, 4 + gap / 2], [5, 8]]}]  # fmt: skip
    assert reachability(world_from_dict(room(wall))).goals.tolist() == [passes]


def test_a_goal_whose_cell_centre_is_too_close_to_a_wall_is_still_reachable():
    # raster columns start at x = -0.355 (walls from -0.075, margin 0.28): the goal's cell spans [7.395, 7.445);
    # the goal is 0.2005 m from the pillar's face, its cell centre (7.42) only 0.1765 m: inside the grown pillar
    face = 7.2435
    pillar = {"kind": "block", "polygon": [[7, 3], [face, 3], [face, 5], [7, 5]]}
    goal = (7.444, 4.0)
    reach = reachability(world_from_dict(room([pillar], goals=(goal,))))
    assert reach.origin[0] == pytest.approx(-0.355)
    assert not reach.free[tuple(reach.cell(np.array(goal)))]
    assert reach.goals.tolist() == [True]
    too_close = (face + 0.17, 4.0)  # inside the robot radius: never reachable, whatever its cell says
    assert not reach.is_reachable(np.array(too_close))


def test_glass_blocks_the_disc_but_a_top_above_the_robot_does_not():
    glass = {"kind": "glass", "points": [[5, 0], [5, 8]], "mullion_spacing": 0, "thickness": 0.005}
    assert reachability(world_from_dict(room([glass]))).goals.tolist() == [False]
    high = {"kind": "block", "polygon": [[4.8, 0], [5.2, 0], [5.2, 8], [4.8, 8]], "z_min": 1.3, "height": 2.0}
    assert reachability(world_from_dict(room([high]))).goals.tolist() == [True]


def test_without_unreachable_goals_warns_and_keeps_the_reachable_ones():
    world = world_from_dict(sealed_room(goals=((8.0, 4.0), (2.0, 6.0), (3.0, 2.0))))
    with pytest.warns(UnreachableGoalsWarning, match=r"EXCLUDED 1 of 3 goals .*'g0'"):
        kept = without_unreachable_goals(world)
    assert [g.name for g in kept.goals] == ["g1", "g2"]
    assert without_unreachable_goals(kept) is kept
    with pytest.raises(UnreachableError, match="only 1 reachable goal"):
        without_unreachable_goals(world_from_dict(sealed_room()))


def test_reachable_points_and_samples_clear_every_solid_and_stay_connected():
    world = world_from_dict(sealed_room())
    reach = reachability(world)
    pts = reach.points()
    assert len(pts) == reach.reached.sum() and (pts[:, 0] < 5).all()  # only the start's side of the wall
    polys = shapely.polygons([s.polygon for s in world.collidable_solids(RobotConfig().height)])
    sample = reach.sample(np.random.default_rng(0), 500)
    dist = shapely.distance(polys[None, :], shapely.points(sample)[:, None]).min(axis=1)
    assert dist.min() > RADIUS * math.cos(math.pi / 16)  # polygon buffer of 4 segments per quarter circle
    np.testing.assert_array_equal(sample, reach.sample(np.random.default_rng(0), 500))
    assert reach.is_reachable(sample).all()
    grid = reach.grid
    np.testing.assert_array_equal(grid.world_to_cell(sample), reach.cell(sample))
    np.testing.assert_allclose(grid.cell_center(np.argwhere(reach.reached)), pts)


def test_the_benchmark_fails_on_unreachable_goals_or_excludes_them_on_request(tmp_path, capsys):
    from uncertnav_env.cli.benchmark import main as benchmark_main
    from uncertnav_env.collision import BenchmarkConfig
    from uncertnav_env.collision.run import _reachable_world

    path = write(tmp_path, sealed_room(goals=((8.0, 4.0), (2.0, 6.0), (3.0, 2.0))))
    assert (
        benchmark_main(["--world", str(path), "--out", str(tmp_path / "out")]) == 2
    )  # before the mapping run
    assert "error:" in (err := capsys.readouterr().err) and "goals[0] 'g0' at [8.0, 4.0]" in err
    assert not (tmp_path / "out").exists()
    with pytest.warns(UnreachableGoalsWarning, match="EXCLUDED 1 of 3"):
        world, excluded = _reachable_world(BenchmarkConfig(world=str(path), allow_unreachable=True))
    assert [g.name for g in world.goals] == ["g1", "g2"] and excluded == ["goals[0] 'g0' at [8.0, 4.0]"]


@pytest.mark.timeout(60)
def test_loading_a_world_with_its_reachability_check_does_not_load_the_physics():
    """The check reads the robot's size from the ground-floor ``robot`` module, not from ``physics``: loading a
    world (reachability checked) imports neither the physics nor Pymunk."""
    import subprocess
    import sys

    code = (
        "import sys; from uncertnav_env.world import load_world; load_world('university_floor'); "
        "print(sorted(m for m in ('pymunk', 'uncertnav_env.physics') if m in sys.modules))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=50, check=True
    )
    assert done.stdout.strip() == "[]", done.stdout + done.stderr
