"""Floors beyond the axes (turned, leaning walls, cut corners, bare panes, glass and walls of map cells, glass door
leaves), the held-out worlds of the generalisation benchmark and its report."""

from __future__ import annotations

import hashlib
import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
import shapely
import yaml

from uncertnav_env.robot import RobotConfig
from uncertnav_env.sensing.lidar import LidarConfig
from uncertnav_env.world.generate import DIVERSE_OFFICE, OfficeGenConfig, generate_office
from uncertnav_env.world.generate.config import (
    CONVERTED_FLOOR_SEED,
    DIVERSE_VARIED_OFFICE,
    GENERALISATION_FLOOR_SEED,
    SCAN_PLANE,
    TRAIN_FLOOR_SEED_BASE,
    VARIED_OFFICE,
)
from uncertnav_env.world.generate.convert import laser_maps
from uncertnav_env.world.generate.heldout import (
    CONVERTED_SOURCE,
    generalisation_worlds,
    obstacle_style,
    varied_floor,
)
from uncertnav_env.world.reachability import reachability

SMALL = OfficeGenConfig(width=(24.0, 24.0), depth=(14.0, 14.0), n_goals=6)
"""A small one-corridor floor: quick to generate and check."""
TWO_CORRIDORS = OfficeGenConfig(width=(34.0, 34.0), depth=(30.0, 30.0), n_goals=6)
DIGESTS = {
    ("default", (0, 1)): "66d402b1c022be36",
    ("diverse", (TRAIN_FLOOR_SEED_BASE, 0)): "69b634d739a1dd88",
}
"""sha256 (first 16 hex digits) of floors generated before the features beyond the axes: a held-out floor of the
benchmark and the collector's first training floor."""


def generate(seed, config):
    return generate_office(np.random.default_rng(seed), config)


def digest(world) -> str:
    return hashlib.sha256(yaml.safe_dump(dict(world.spec), sort_keys=False).encode()).hexdigest()[:16]


def check_valid(world, config):
    """Every goal reachable by the robot's disc in a closed floor, 0.3 m clear of every solid."""
    reach = reachability(world, RobotConfig().radius, 0.05)
    assert reach.enclosed and len(world.goals) == config.n_goals
    assert reach.goals.all(), [g.name for g, ok in zip(world.goals, reach.goals, strict=True) if not ok]
    polys = shapely.polygons([s.polygon for s in world.solids])
    assert min(shapely.distance(polys, shapely.Point(g.xy)).min() for g in world.goals) >= 0.3


def direction_deg(points) -> float:
    (x0, y0), (x1, y1) = points[:2]
    return math.degrees(math.atan2(y1 - y0, x1 - x0)) % 180.0


@pytest.mark.parametrize(("config", "seed"), list(DIGESTS), ids=[c for c, _ in DIGESTS])
def test_floors_of_the_existing_configurations_are_unchanged(config, seed):
    cfg = {"default": OfficeGenConfig(), "diverse": DIVERSE_OFFICE}[config]
    assert digest(generate(list(seed), cfg)) == DIGESTS[config, seed]


def test_the_scan_plane_of_the_glass_frames_is_the_lidars():
    assert SCAN_PLANE == LidarConfig().height


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rotation_deg", (0.0, 400.0)),
        ("partition_slant_deg", (0.0, 31.0)),
        ("cross_corridor_slant_deg", (10.0, 50.0)),
        ("glass_door_open_deg", (45.0, 120.0)),
        ("rail_height", (0.0, 0.1)),
        ("rail_height", (0.1, 0.35)),
        ("transom_height", (0.3, 1.0)),
        ("cell_size", (0.01, 0.05)),
        ("cell_size", (0.05, 0.2)),
        ("chamfer_leg", (0.5, 4.0)),
        ("cell_noise_probability", 1.5),
        ("bare_glass_probability", -0.1),
    ],
)
def test_a_feature_out_of_its_bounds_is_an_error_naming_field_and_value(field, value):
    with pytest.raises(ValueError, match=rf"OfficeGenConfig\.{field}: .*{re_tuple(value)}"):
        OfficeGenConfig(**{field: value})


def re_tuple(value) -> str:
    return "\\" + repr(value)[:-1] + "\\)" if isinstance(value, tuple) else repr(value)


def test_a_turned_floor_is_the_same_floor_turned():
    """A fixed rotation draws nothing: the floor of a seed, every point turned about the floor's centre."""
    plain = generate(3, SMALL)
    turned = generate(3, replace(SMALL, rotation_deg=(30.0, 30.0)))
    assert len(turned.solids) == len(plain.solids)
    x0, y0, x1, y1 = (0.0, 0.0, *plain.spec["obstacles"][0]["points"][2])  # the facade's far corner
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    expected = (plain.goal_points - centre) @ np.array([[c, s], [-s, c]]) + centre
    np.testing.assert_allclose(turned.goal_points, expected, atol=2e-3)
    assert math.degrees(turned.start[2]) == pytest.approx(30.0)
    assert direction_deg(turned.spec["obstacles"][0]["points"]) == pytest.approx(30.0, abs=0.01)
    tables = [(a, b) for a, b in zip(plain.spec["obstacles"], turned.spec["obstacles"], strict=True)
              if a["kind"] == "table"]  # fmt: skip
    assert tables and all(b["yaw_deg"] == pytest.approx((a["yaw_deg"] + 30.0) % 360) for a, b in tables)
    check_valid(turned, SMALL)


def test_walls_between_rooms_lean_and_stay_parallel_within_a_band():
    world = generate(4, replace(SMALL, partition_slant_deg=(20.0, 20.0)))
    check_valid(world, SMALL)
    walls = [o for o in world.spec["obstacles"][1:] if o["kind"] in ("wall", "glass")]
    leaning = Counter(round(direction_deg(o["points"]), 1) for o in walls)
    assert {70.0, 110.0} & set(leaning)  # 20 deg off the perpendicular of the corridor (along x)
    assert all(angle in (0.0, 70.0, 110.0) for angle in leaning)


def test_a_leaning_cross_corridor_meets_the_corridors_at_an_angle():
    world = generate(1, replace(TWO_CORRIDORS, cross_corridor_slant_deg=(35.0, 35.0)))
    check_valid(world, TWO_CORRIDORS)
    angles = {
        round(direction_deg(o["points"]), 1) for o in world.spec["obstacles"][1:] if o["kind"] == "wall"
    }
    assert angles & {55.0, 125.0}
    assert [g for g in world.goals if g.name.endswith("cross_corridor")] or len(world.goals) == 6


def test_cut_corners_end_the_facade_on_a_diagonal_and_keep_the_start():
    config = replace(SMALL, chamfer_probability=1.0, chamfer_leg=(4.0, 5.0))
    world = generate(2, config)
    check_valid(world, config)
    ring = world.spec["obstacles"][0]["points"]
    assert len(ring) >= 7  # a rectangle with at least two corners cut
    diagonals = [direction_deg([a, b]) for a, b in zip(ring[:-1], ring[1:], strict=True)]
    assert sum(5.0 < d < 85.0 or 95.0 < d < 175.0 for d in diagonals) >= 2
    outline = shapely.Polygon(ring).buffer(0.2)
    assert all(outline.contains(shapely.Polygon(s.polygon)) for s in world.solids)


def test_bare_panes_leave_nothing_but_glass_in_the_scan_plane():
    config = replace(
        SMALL, glass_front_probability=1.0, bare_glass_probability=1.0, glass_rail_probability=1.0
    )
    world = generate(5, config)
    check_valid(world, config)
    assert not [o for o in world.spec["obstacles"] if o["kind"] == "glass"]
    assert not [s for s in world.solids if s.part == "mullion"]
    panes = [s for s in world.solids if s.material == "glass"]
    frames = [s for s in world.solids if obstacle_style(world, s.obstacle) in ("bottom rail", "transom")]
    assert len(panes) >= 4 and frames
    assert all(not f.visible_at(SCAN_PLANE) and f.collidable(RobotConfig().height) for f in frames)
    styles = Counter(obstacle_style(world, s.obstacle) for s in panes + frames)
    assert {"bare pane", "bottom rail", "transom"} <= set(styles)


def test_glass_doors_get_an_open_leaf_beside_the_doorway():
    config = replace(SMALL, glass_door_probability=1.0, glass_door_open_deg=(120.0, 120.0))
    world = generate(6, config)
    check_valid(world, config)
    leaves = [s for s in world.solids if s.material == "glass" and s.part == "block"]
    assert len(leaves) >= 3
    lengths = [float(np.hypot(*(s.polygon[1] - s.polygon[0]))) for s in leaves]
    low, high = config.door_width
    assert all(low - 0.05 <= length <= high + 0.05 for length in lengths)
    turned = Counter(round(direction_deg(s.polygon[:2]), 0) for s in leaves)
    assert set(turned) <= {60.0, 90.0, 120.0}  # 120 deg open, or turned back to 90 deg where a wall is near


def test_glass_of_cells_lies_on_the_cell_grid_of_the_turned_floor_without_mullions():
    config = replace(
        SMALL, glass_front_probability=1.0, cell_glass_probability=1.0, rotation_deg=(37.0, 37.0)
    )
    world = generate(7, config)
    check_valid(world, config)
    cells = [s for s in world.solids if s.material == "glass"]
    assert len(cells) > 100 and not [s for s in world.solids if s.part == "mullion"]
    corners = np.vstack([s.polygon for s in cells]) / 0.05
    np.testing.assert_allclose(corners, np.round(corners), atol=1e-6)
    assert {obstacle_style(world, s.obstacle) for s in cells} == {"glass cells"}


def test_walls_of_cells_are_jagged_off_the_axes_and_the_floor_stays_reachable():
    config = replace(SMALL, cell_wall_probability=1.0, cell_noise_probability=0.1, rotation_deg=(45.0, 45.0))
    world = generate(8, config)
    check_valid(world, config)
    assert not [o for o in world.spec["obstacles"] if o["kind"] == "wall"]
    cells = [s for s in world.solids if s.material == "concrete" and s.part == "block"]
    concrete = [s for s in cells if s.polygon[0, 1] == s.polygon[1, 1]]  # on the axes: no (turned) pillar
    assert len(concrete) > 1000  # staircases of runs, not a block a wall
    corners = np.vstack([s.polygon for s in concrete]) / 0.05
    np.testing.assert_allclose(corners, np.round(corners), atol=1e-6)


@pytest.mark.parametrize(
    ("config", "seed"), [(VARIED_OFFICE, 0), (VARIED_OFFICE, 1), (DIVERSE_VARIED_OFFICE, 2)]
)
def test_floors_with_every_feature_are_valid(config, seed):
    world = generate([9, seed], config)
    check_valid(world, config)
    styles = {obstacle_style(world, s.obstacle) for s in world.invisible_solids(1.2, SCAN_PLANE)}
    assert {"glass cells", "bare pane"} <= styles


def test_the_first_held_out_floor_is_the_one_the_committed_results_were_measured_on():
    """benchmarks/results/heldout_generalisation/ was measured on these floors: a change to the generator that
    changes them must regenerate those results."""
    assert digest(varied_floor(0)) == "eacc1ea31874f11d"


def test_the_held_out_worlds_are_named_before_they_are_made_and_never_trained_on():
    worlds = generalisation_worlds()
    assert len([w for w in worlds if w.kind == "generated"]) >= 10
    assert len([w for w in worlds if w.kind == "converted"]) >= 5
    assert len({w.name for w in worlds}) == len(worlds)
    held_out = {0, 1}  # the floor seeds of the other held-out sets
    for seed in (GENERALISATION_FLOOR_SEED, CONVERTED_FLOOR_SEED):
        assert 0 <= seed < TRAIN_FLOOR_SEED_BASE and seed not in held_out
    assert varied_floor(0).name == worlds[0].name


def test_laser_maps_mark_what_the_laser_sees_and_what_it_misses():
    config = replace(
        SMALL, glass_front_probability=1.0, bare_glass_probability=1.0, rotation_deg=(25.0, 25.0)
    )
    world = generate(10, config)
    slam, invisible = laser_maps(world, np.random.default_rng(0))
    values, hidden = slam.ros_values(), invisible.ros_values() == 100
    assert slam.grid == invisible.grid
    assert (values == -1).any() and (values == 100).any() and hidden.any()
    assert not (hidden & (values != 0)).any()  # an invisible cell is free in the SLAM map
    pane = next(s for s in world.solids if s.material == "glass" and s.part == "block")
    centre = pane.polygon.mean(axis=0)
    r, c = slam.grid.world_to_cell(centre[None])[0]
    assert (
        hidden[r - 1 : r + 2, c - 1 : c + 2].any() and values[r, c] == 0
    )  # glass, and no mullion in the map
    goals = slam.grid.world_to_cell(world.goal_points)
    assert (values[goals[:, 0], goals[:, 1]] == 0).all()


@pytest.mark.timeout(120)
def test_a_converted_world_has_a_bare_glass_corridor_wall_off_the_axes(tmp_path):
    """The converted worlds' sources turn 10-80 deg off the axes with bare panes on corridor fronts (along the
    corridors, which run along the start's heading): the first one, converted, has such a pane as glass cells
    without an opaque cell along it."""
    from uncertnav_env.world.generate.heldout import converted_world

    source = generate_office(np.random.default_rng([CONVERTED_FLOOR_SEED, 0]), CONVERTED_SOURCE)
    corridor = math.degrees(source.start[2]) % 180.0
    assert 10.0 <= corridor % 90.0 <= 80.0
    world = converted_world(0, tmp_path)
    assert world.name == f"converted_{source.name}"
    check_valid(world, replace(OfficeGenConfig(), n_goals=len(source.goals)))
    glass = shapely.STRtree([shapely.Polygon(s.polygon) for s in world.solids if s.material == "glass"])
    opaque = shapely.STRtree([shapely.Polygon(s.polygon) for s in world.solids if s.material != "glass"])

    fronts = [
        s for s in source.solids
        if s.material == "glass" and s.part == "block" and float(np.hypot(*(s.polygon[1] - s.polygon[0]))) > 2.0
        and abs(direction_deg(s.polygon[:2]) - corridor) < 1.0
    ]  # fmt: skip
    clear = []
    for pane in fronts:
        a, b = pane.polygon[0], pane.polygon[1]
        along = shapely.points([a + t * (b - a) for t in np.linspace(0.1, 0.9, 9)])
        on_glass = set(glass.query(along, predicate="dwithin", distance=0.05)[0].tolist())
        on_opaque = set(opaque.query(along, predicate="dwithin", distance=0.05)[0].tolist())
        clear.append(on_glass == set(range(9)) and not on_opaque)
    assert fronts and any(clear)


def test_the_report_pools_the_worlds_with_wilson_intervals_and_judges_the_targets():
    import heldout_generalisation as hg

    def row(key, collisions, success, driven=None):
        out = {
            "key": key,
            "trips": 100,
            "collisions": collisions,
            "collisions_pct": float(collisions),
            "disc_collisions": collisions,
            "no_plan": 0,
            "success_pct": float(success),
            "spl": success / 100,
        }
        return out | ({"driven_collisions": driven} if driven is not None else {})  # fmt: skip

    worlds = [
        {"world": "a", "kind": "generated", "rows": {"laplace+": row("laplace+", 2, 98), "oracle": row("oracle", 0, 100, 0)}},
        {"world": "b", "kind": "converted", "rows": {"laplace+": row("laplace+", 20, 80), "oracle": row("oracle", 0, 100, 1)}},
    ]  # fmt: skip
    pool = {m: hg.pooled([w["rows"][m] for w in worlds]) for m in ("laplace+", "oracle")}
    assert pool["laplace+"]["collisions"] == 22 and pool["laplace+"]["collisions_pct"] == 11.0
    lo, hi = pool["laplace+"]["collisions_ci95"]
    assert 7.0 < lo < 11.0 < hi < 17.0
    assert pool["laplace+"]["success"] == 178 and pool["laplace+"]["world_collisions_pct"] == [2.0, 20.0]
    assert "driven_collisions" in pool["oracle"] and "driven_collisions" not in pool["laplace+"]
    verdicts = {t["target"]: t for t in hg.judge(worlds, {"all": pool})}
    met = {name.split(" <= ")[0].split(" >= ")[0]: t["met"] for name, t in verdicts.items()}
    assert met == {
        "Ours-Laplace H+ pooled collisions": False,
        "Ours-Laplace H+ pooled success": False,
        "Ours-Laplace H+ collisions": False,
        "oracle: no collision on any world (collisions, disc_collisions, driven_collisions)": False,
    }
    worst = next(t for t in verdicts.values() if "every world" in t["target"])
    assert worst["worst_world"] == "b"
    oracle = next(t for t in verdicts.values() if t["target"].startswith("oracle"))
    assert oracle["worlds_with_collisions"] == ["b"]


def test_the_benchmark_lists_its_worlds_and_refuses_an_unknown_one(capsys):
    import heldout_generalisation as hg

    assert hg.main(["--list", "--generated", "2", "--converted", "1"]) == 0
    names = capsys.readouterr().out.split()
    assert names == [w.name for w in generalisation_worlds(2, 1)]
    with pytest.raises(SystemExit) as exit_:
        hg.main(["--only", "office_nope", "--out", "/nonexistent/x.json"])
    assert exit_.value.code == 2
    assert "--only office_nope: no such world" in capsys.readouterr().err


def test_the_collector_draws_varied_floors_and_converts_every_fourth():
    from uncertnav_env.estimator_training import collect

    rng = np.random.default_rng([TRAIN_FLOOR_SEED_BASE, 0])
    assert collect.training_floor(0, 0, "varied").spec == generate_office(rng, DIVERSE_VARIED_OFFICE).spec
    assert (
        collect.training_floor(0, 0).spec == generate([TRAIN_FLOOR_SEED_BASE, 0], DIVERSE_OFFICE).spec
    )  # the default: the shipped networks' floors
    converted = collect.training_floor(0, collect.CONVERTED_EVERY - 1, "varied")
    assert converted.name.startswith("converted_office_")
    assert {obstacle_style(converted, s.obstacle) for s in converted.invisible_solids(1.2, SCAN_PLANE)} == {
        "glass cells"
    }
    with pytest.raises(ValueError, match="floors: expected one of diverse, varied, got 'plain'"):
        collect.training_floor(0, 0, "plain")


def test_collect_datasets_records_the_varied_floors_under_their_own_label(tmp_path):
    from uncertnav_env.estimator_training import collect

    paths = collect.collect_datasets(
        tmp_path, seed=1, n_train=40, n_val=10, n_generated=1, show_progress=False, floors="varied"
    )
    train = collect.load_dataset(paths["train"])
    assert train.metadata["worlds"][0]["source"] == "training_floor_varied(1, 0)"
    assert train.metadata["worlds"][0]["name"] == collect.training_floor(1, 0, "varied").name
    with pytest.raises(ValueError, match="floors"):
        collect.collect_datasets(tmp_path / "x", floors="plain", show_progress=False)


def test_uncertnav_collect_refuses_an_unknown_floor_set(capsys):
    from uncertnav_env.cli.collect import main

    with pytest.raises(SystemExit) as exit_:
        main(["--floors", "plain"])
    assert exit_.value.code == 2 and "--floors: invalid choice: 'plain'" in capsys.readouterr().err


def test_the_beam_diagnostics_pool_obstacles_by_style():
    import hidden_obstacle_beams as hb

    rows = [
        {"style": "bare pane", "beams": 100, "laser_sees": 0.2, "h_pulled_in": 0.1, "h_missed": 0.9, "h_vote_mean": -2.0},
        {"style": "bare pane", "beams": 300, "laser_sees": 0.0, "h_pulled_in": 0.5, "h_missed": 0.5, "h_vote_mean": 0.0},
        {"style": "table", "beams": 50, "laser_sees": 0.1, "h_pulled_in": 1.0, "h_missed": 0.0, "h_vote_mean": 1.0},
    ]  # fmt: skip
    pooled = hb.by_style(rows, ["h"])
    assert pooled["bare pane"] == pytest.approx(
        {
            "obstacles": 2,
            "beams": 400,
            "laser_sees": 0.05,
            "h_pulled_in": 0.4,
            "h_missed": 0.6,
            "h_vote_mean": -0.5,
        }
    )
    assert pooled["table"]["obstacles"] == 1


def test_the_laser_sees_a_bare_pane_head_on_only():
    """A bare pane across a room, scanned from in front of it: the beams near its normal return from it (the
    laser sees it there), the oblique ones pass it."""
    import hidden_obstacle_beams as hb

    from uncertnav_env.sensing.lidar import Lidar
    from uncertnav_env.world.fileformat import world_from_dict

    room = [[0, 0], [8, 0], [8, 8], [0, 8], [0, 0]]
    pane = {
        "kind": "block",
        "polygon": [[1, 5], [7, 5], [7, 5.02], [1, 5.02]],
        "height": 2.5,
        "material": "glass",
    }
    world = world_from_dict({"format": "uncertnav-world", "version": 1, "name": "pane", "start": {"xy": [4, 2]},
                             "goals": [{"name": "g", "xy": [4, 7]}],
                             "obstacles": [{"kind": "wall", "points": room}, pane]})  # fmt: skip
    lidar = Lidar(world)
    pose = np.array([[4.0, 2.0, math.pi / 2]])
    x, y = lidar.scan(pose, np.random.default_rng(0))
    scans = (pose, x, y, lidar.config, RobotConfig())
    returns = hb.laser_returns(world, scans, 0.1)
    hidden = int(((x - y) > 0.3).sum())
    assert set(returns) == {1} and 0 < returns[1] < hidden  # obstacles[1]: the pane


def test_the_beam_diagnostics_refuse_an_unknown_held_out_world(monkeypatch, capsys):
    import hidden_obstacle_beams as hb

    for argv, message in (
        (["--heldout", "office_nope"], "--heldout office_nope: no such held-out world"),
        (["--heldout-only"], "--heldout-only: needs --heldout"),
    ):
        monkeypatch.setattr("sys.argv", ["hidden_obstacle_beams.py", *argv, "--out", "/nonexistent/x.json"])
        with pytest.raises(SystemExit) as exit_:
            hb.main()
        assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_touching_invisible_obstacles_form_one_group():
    """A bare pane and its rail touch (one group, named by the lower index); a pane elsewhere is its own."""
    import hidden_obstacle_beams as hb

    from uncertnav_env.world.fileformat import world_from_dict

    def slab(x0, x1, y, **extra):
        return {"kind": "block", "polygon": [[x0, y], [x1, y], [x1, y + 0.02], [x0, y + 0.02]], **extra}

    room = [[0, 0], [8, 0], [8, 8], [0, 8], [0, 0]]
    obstacles = [
        {"kind": "wall", "points": room},
        slab(1, 3, 5, height=2.5, material="glass"),
        slab(1, 3, 5, height=0.1, material="metal"),
        slab(5, 7, 5, height=2.5, material="glass"),
    ]
    world = world_from_dict({"format": "uncertnav-world", "version": 1, "name": "panes", "start": {"xy": [4, 2]},
                             "goals": [{"name": "g", "xy": [4, 7]}], "obstacles": obstacles})  # fmt: skip
    assert hb.touching(world, 1.2, SCAN_PLANE) == {1: [1, 2], 3: [3]}
