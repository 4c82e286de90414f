"""What ``from_ros_map`` makes of unknown map cells: solid (the default), free, or free only near known free
space (``unknown="near-free"``, ``--unknown near-free --unknown-margin``); a goal refused because of unknown
cells is refused with a message naming the mode that accepts it."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from uncertnav_env.cli.world import main as world_main
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap, write_ros_map
from uncertnav_env.world.fileformat import WorldFileError
from uncertnav_env.world.from_map import UNKNOWN_MARGIN, from_ros_map, unknown_solid
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.raster import rasterize_solids
from uncertnav_env.world.reachability import reachability

GRID = GridSpec((0.0, 0.0), 0.05, (80, 120))  # 6 x 4 m


def building(folder, goal_b=(3.32, 2.0)):
    """A room of 5 x 3 m behind 0.1 m walls, in 0.5 m of unknown space, with a door in its right wall (y
    1.5-2.5 m) into that unknown space and a 0.2 m unknown strip inside; goal ``b`` beside the strip."""
    v = np.full(GRID.shape, -1, dtype=np.int8)
    v[10:70, 10:110] = 100
    v[12:68, 12:108] = 0
    v[30:50, 108:110] = 0  # the door
    v[30:50, 60:64] = -1  # the strip, x 3.0-3.2 m
    write_ros_map(folder / "slam.yaml", RosMap.from_ros_values(v, GRID))
    goals = {"format": "uncertnav-goals", "version": 1,
             "goals": [{"name": "a", "xy": [1.5, 2.0]}, {"name": "b", "xy": list(goal_b)}]}  # fmt: skip
    (folder / "goals.yaml").write_text(yaml.safe_dump(goals))
    return folder / "slam.yaml", folder / "goals.yaml"


def test_near_free_frees_unknown_cells_within_the_margin_of_free_cells_only():
    values = np.array([[0, -1, -1, -1, -1, 100, -1, -1, -1]], dtype=np.int8)
    solid_after = {  # which cells are unknown and stay solid, at each margin [m]
        0.0: [False, True, True, True, True, False, True, True, True],
        0.05: [False, False, True, True, True, False, True, True, True],
        0.1: [False, False, False, True, True, False, True, True, True],
        0.3: [False, False, False, False, False, False, False, True, True],  # 6 cells away, across the wall
    }
    for margin, solid in solid_after.items():
        assert unknown_solid(values, 0.05, "near-free", margin)[0].tolist() == solid, margin
    assert unknown_solid(values, 0.05, "solid", None)[0].tolist() == (values[0] < 0).tolist()
    assert not unknown_solid(values, 0.05, "free", None).any()
    nothing_free = np.full((3, 3), -1, dtype=np.int8)  # no known free cell: everything unknown stays solid
    assert unknown_solid(nothing_free, 0.05, "near-free", 10.0).all()


def test_solid_refuses_a_goal_beside_an_unknown_strip_and_names_near_free(tmp_path):
    slam, goals = building(tmp_path)
    with pytest.raises(WorldFileError) as refused:
        from_ros_map(slam, goals=goals)
    message = str(refused.value)
    assert message.startswith(f"{slam}: goals[1].xy: [3.32, 2.0] is within 0.2 m of obstacles[")
    assert (
        f"unknown map cells are in the way: with --unknown near-free (unknown='near-free': unknown cells "
        f"within {UNKNOWN_MARGIN:g} m of known free space are free) they pass" in message
    )


def test_near_free_opens_the_strip_and_keeps_the_robot_in_the_building(tmp_path):
    slam, goals = building(tmp_path)
    world = from_ros_map(slam, goals=goals, unknown="near-free")
    reach = reachability(world)
    assert reach.goals.all() and reach.enclosed  # out of the door: 0.3 m of free space, then solid
    solid = rasterize_solids(world.solids, GRID, cells="centres")
    assert not solid[30:50, 60:64].any()  # the strip is free
    assert not solid[30:50, 110:116].any() and solid[30:50, 116:].all()  # free 0.3 m beyond the door only
    assert solid[:4, :4].all() and solid[10:70, 10:12].all()  # far unknown space, walls
    same = from_ros_map(slam, goals=goals, unknown="near-free", unknown_margin=UNKNOWN_MARGIN)
    assert [s.polygon.tolist() for s in same.solids] == [s.polygon.tolist() for s in world.solids]


def test_free_lets_the_robot_out_of_the_door(tmp_path):
    slam, goals = building(tmp_path)
    world = from_ros_map(slam, goals=goals, unknown="free")
    reach = reachability(world)
    assert reach.goals.all() and not reach.enclosed


def test_a_margin_too_small_for_the_strip_names_free_and_a_larger_margin(tmp_path):
    slam, goals = building(tmp_path)
    from_ros_map(slam, goals=goals, unknown="near-free", unknown_margin=0.1)  # 0.2 m strip: all within 0.1 m
    with pytest.raises(WorldFileError) as refused:
        from_ros_map(slam, goals=goals, unknown="near-free", unknown_margin=0.05)
    assert str(refused.value).endswith(
        "unknown map cells are in the way: with --unknown free (unknown='free': every unknown cell is free) "
        "they pass; --unknown near-free with an --unknown-margin above 0.05 m may too"
    )


def test_a_refusal_that_unknown_space_does_not_cause_has_no_hint(tmp_path):
    slam, goals = building(tmp_path, goal_b=(0.55, 2.0))  # inside the left wall
    with pytest.raises(WorldFileError) as refused:
        from_ros_map(slam, goals=goals)
    assert "unknown map cells" not in str(refused.value) and "goals[1].xy" in str(refused.value)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"unknown": "near-free", "unknown_margin": -0.1}, "unknown_margin: expected a number of metres >= 0, got -0.1"),
        ({"unknown": "near-free", "unknown_margin": math.nan}, "unknown_margin: expected a number of metres >= 0, got nan"),
        ({"unknown": "near-free", "unknown_margin": True}, "unknown_margin: expected a number of metres >= 0, got True"),
        ({"unknown": "solid", "unknown_margin": 0.3}, "unknown_margin: applies to unknown='near-free' only, not unknown='solid'"),
        ({"unknown": "near"}, "unknown: expected one of 'solid', 'near-free', 'free', got 'near'"),
    ],
)  # fmt: skip
def test_bad_unknown_options_are_refused_by_name(tmp_path, kwargs, message):
    slam, goals = building(tmp_path)
    with pytest.raises(ValueError) as refused:
        from_ros_map(slam, goals=goals, **kwargs)
    assert str(refused.value) == message


def test_cli_near_free_writes_the_world_and_solid_names_the_option(tmp_path, capsys):
    slam, goals = building(tmp_path)
    out = tmp_path / "floor.yaml"
    base = ["from-ros-map", str(slam), "--goals", str(goals), "--out", str(out)]
    assert world_main(base) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("uncertnav-world: error: ") and "with --unknown near-free" in err and not out.exists()
    )
    assert world_main([*base, "--unknown", "near-free", "--unknown-margin", "0.2"]) == 0
    assert [g.name for g in load_world(out).goals] == ["a", "b"]
    assert world_main([*base[:-1], str(tmp_path / "x.yaml"), "--unknown-margin", "0.2"]) == 2
    assert capsys.readouterr().err.endswith(
        "error: --unknown-margin applies to --unknown near-free only, not --unknown solid\n"
    )
    with pytest.raises(SystemExit) as bad:
        world_main([*base, "--unknown", "near-free", "--unknown-margin", "-1"])
    assert bad.value.code == 2
    assert "argument --unknown-margin: expected a number of metres >= 0, got '-1'" in capsys.readouterr().err
