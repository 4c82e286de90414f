"""Procedural office floors: determinism, validity, reachability, furniture spacing, save/load."""

import itertools
from collections import Counter

import numpy as np
import pytest
import shapely
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uncertnav_env.world.fileformat import save_world, world_from_dict
from uncertnav_env.world.generate import DIVERSE_OFFICE, OfficeGenConfig, generate_office
from uncertnav_env.world.generate.furniture import Furnisher
from uncertnav_env.world.generate.plan import Piece, Plan
from uncertnav_env.world.generate.repair import connect
from uncertnav_env.world.generate.structure import Structure
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.reachability import reachability

CONFIG = OfficeGenConfig()
DEFAULT_FLOOR_5_DIGEST = "64429396f6fbad68"
"""sha256 of the default floor of seed 5 (as generated before the optional features were added)."""


def generate(seed, config=CONFIG):
    return generate_office(np.random.default_rng(seed), config)


def dump(world):
    return yaml.safe_dump(dict(world.spec), sort_keys=False)


def check_valid(world, config=CONFIG):
    assert len(world.goals) == config.n_goals
    reach = reachability(world, config.robot_radius, config.resolution)
    assert reach.enclosed
    assert reach.goals.all(), [g.name for g, ok in zip(world.goals, reach.goals, strict=True) if not ok]
    polys = shapely.polygons([s.polygon for s in world.solids])
    for goal in world.goals:
        assert shapely.distance(polys, shapely.Point(goal.xy)).min() >= config.goal_clearance - 1e-3
    x0, y0, x1, y1 = world.bounds
    half = config.facade_thickness / 2
    assert config.width[0] - 1e-3 <= x1 - x0 - 2 * half <= config.width[1] + 1e-3
    assert config.depth[0] - 1e-3 <= y1 - y0 - 2 * half <= config.depth[1] + 1e-3
    # the mapping is a valid world file on its own
    again = world_from_dict(yaml.safe_load(dump(world)))
    assert len(again.solids) == len(world.solids)


def test_same_seed_same_world():
    a, b = generate(7), generate(7)
    assert dump(a) == dump(b)
    for s, t in zip(a.solids, b.solids, strict=True):
        np.testing.assert_array_equal(s.polygon, t.polygon)


def test_different_seeds_different_worlds():
    dumps = {dump(generate(seed)) for seed in range(6)}
    assert len(dumps) == 6


def test_generator_only_uses_the_given_rng():
    rng = np.random.default_rng(3)
    first = generate_office(rng)
    second = generate_office(rng)
    assert dump(first) != dump(second)
    replay = np.random.default_rng(3)
    assert dump(generate_office(replay)) == dump(first)
    assert dump(generate_office(replay)) == dump(second)


@pytest.mark.parametrize("seed", range(12))
def test_generated_worlds_are_valid_and_reachable(seed):
    check_valid(generate(seed))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**63 - 1))
def test_generated_worlds_are_valid_for_any_seed(seed):  # 12 fixed seeds above, 8 drawn ones here
    check_valid(generate(seed))


def test_generated_worlds_hold_every_obstacle_kind():
    kinds = Counter()
    parts = Counter()
    for seed in range(8):
        world = generate(seed)
        kinds.update(o["kind"] for o in world.spec["obstacles"])
        parts.update(s.part for s in world.invisible_solids(1.2, 0.3))
    assert {"wall", "glass", "table", "bench", "shelf", "block"} <= set(kinds)
    assert {"pane", "top", "seat", "board"} <= set(parts)


def test_furniture_leaves_room_to_pass():
    """Furniture (and pillars) keep at least the passage gap between each other: the robot fits between."""
    for seed in range(8):
        world = generate(seed)
        pieces = {}
        for solid in world.solids:
            if world.spec["obstacles"][solid.obstacle]["kind"] in ("table", "bench", "shelf", "block"):
                pieces.setdefault(solid.obstacle, []).append(shapely.Polygon(solid.polygon))
        footprints = [shapely.union_all(p) for p in pieces.values()]
        assert len(footprints) > 5
        for a, b in itertools.combinations(footprints, 2):
            assert (
                a.equals(b) or a.distance(b) >= CONFIG.passage - 1e-3
            )  # equal: a pillar shared by two rooms


def test_config_is_respected():
    config = OfficeGenConfig(width=(20.0, 20.0), depth=(14.0, 14.0), n_goals=5, tables=(2, 2), benches=(0, 0))
    world = generate(1, config)
    check_valid(world, config)
    kinds = Counter(o["kind"] for o in world.spec["obstacles"])
    assert kinds["table"] <= 2 and kinds["bench"] == 0


@pytest.mark.parametrize("depth", [(14.0, 16.0), (30.0, 36.0)])
def test_one_and_two_corridor_floors_are_valid(depth):
    config = OfficeGenConfig(depth=depth)
    for seed in range(3):
        check_valid(generate(seed, config), config)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"width": (40.0, 30.0)}, "width"),
        ({"tables": (-1, 3)}, "tables"),
        ({"glass_front_probability": 1.5}, "glass_front_probability"),
        ({"door_width": (0.3, 0.5)}, "door_width"),
        ({"corridor_width": (1.0, 1.2)}, "corridor_width"),
    ],
)
def test_bad_config_is_a_clear_error(kwargs, field):
    with pytest.raises(ValueError, match=field):
        OfficeGenConfig(**kwargs)


def test_generated_world_save_load_round_trip(tmp_path):
    world = generate(11)
    path = tmp_path / "gen.yaml"
    save_world(world, path)
    loaded = load_world(path)
    assert [g.xy for g in loaded.goals] == [g.xy for g in world.goals]
    for s, t in zip(world.solids, loaded.solids, strict=True):
        np.testing.assert_array_equal(s.polygon, t.polygon)
        assert (s.material, s.part, s.z_min, s.z_max) == (t.material, t.part, t.z_min, t.z_max)


def test_furniture_that_cuts_the_floor_apart_is_resampled():
    """A cabinet placed across the main corridor cuts the floor in two; the generator must move it."""
    rng, plan = np.random.default_rng(2), Plan()
    Structure(rng, CONFIG, plan).build()
    corridor = next(r for r in plan.regions if r.name == "corridor0")
    x = plan.width / 2 + 3.0
    box = (x, corridor.box[1], x + 0.6, corridor.box[3])
    entry = {
        "kind": "block",
        "polygon": [[box[0], box[1]], [box[2], box[1]], [box[2], box[3]], [box[0], box[3]]],
    }
    plan.pieces.append(Piece("cabinet", entry, box))
    cut_world = world_from_dict(
        plan.mapping("cut", [{"name": "east", "xy": [plan.width - 1.0, plan.start[1]]}])
    )
    assert not reachability(cut_world).goals.any()
    _, reach = connect(plan, Furnisher(rng, CONFIG, plan), "fixed")
    assert all(p.box != box for p in plan.pieces)
    rows, cols = reach.cell(np.asarray(plan.anchors)).T
    assert reach.reached[rows, cols].all()


def test_default_floors_are_unchanged_by_the_optional_features():
    """Features that are off draw no random numbers: the default floor of a seed is pinned by a digest."""
    import hashlib

    digest = hashlib.sha256(dump(generate(5)).encode()).hexdigest()[:16]
    assert digest == DEFAULT_FLOOR_5_DIGEST


@pytest.mark.parametrize("seed", range(2))
def test_diverse_floors_are_valid_and_hold_the_extra_variety(seed):
    world = generate(seed, DIVERSE_OFFICE)
    check_valid(world, DIVERSE_OFFICE)
    obstacles = world.spec["obstacles"]
    glass = [o for o in obstacles if o["kind"] == "glass"]
    assert glass and any("mullion_spacing" in o for o in glass)
    assert any(o["kind"] == "block" and o["height"] < 0.3 or "z_min" in o for o in obstacles)
    heights = {o.get("height") for o in obstacles if o["kind"] == "table"}
    assert len(heights) > 3


def test_diverse_floors_hold_every_glass_variant_and_low_furniture():
    parts, low_tops, frames, sills, bare = Counter(), 0, 0, 0, 0
    for seed in range(2, 5):
        world = generate(seed, DIVERSE_OFFICE)
        parts.update(s.part for s in world.invisible_solids(1.2, 0.3))
        obstacles = world.spec["obstacles"]
        low_tops += sum(o["kind"] == "table" and o["height"] < 0.5 for o in obstacles)
        sills += sum(o["kind"] == "wall" and "thickness" in o and o["height"] < 1.0 for o in obstacles)
        bare += sum(o["kind"] == "glass" and o.get("mullion_spacing") == 0.0 for o in obstacles)
        walls = [o for o in obstacles if o["kind"] == "wall" and len(o["points"]) == 2]
        frames += sum(np.hypot(*np.subtract(*o["points"])) < 0.16 for o in walls)
    assert {"pane", "top", "seat", "block"} <= set(parts)
    assert low_tops and sills and bare and frames


def test_diverse_floors_hold_free_standing_shelves_of_many_builds():
    """Open shelves stand against walls and free as room dividers; their lowest board lies below or above the
    scan plane (0.3 m), their posts and boards vary."""
    free, against, lowest, builds = 0, 0, [], set()
    for seed in range(2, 5):
        world = generate(seed, DIVERSE_OFFICE)
        obstacles = world.spec["obstacles"]
        walls = shapely.union_all(
            [
                shapely.Polygon(s.polygon)
                for s in world.solids
                if obstacles[s.obstacle]["kind"] in ("wall", "glass")
            ]
        )
        for idx, shelf in enumerate(obstacles):
            if shelf["kind"] != "shelf":
                continue
            footprint = shapely.union_all(
                [shapely.Polygon(s.polygon) for s in world.solids if s.obstacle == idx]
            )
            gap = footprint.distance(walls)
            free += gap >= DIVERSE_OFFICE.passage - 1e-3
            against += gap < 2 * DIVERSE_OFFICE.robot_radius  # no way behind it
            lowest.append(shelf["lowest_board"])
            builds.add((shelf["boards"], shelf["post_size"], shelf["height"]))
            assert shelf["lowest_board"] < shelf["height"]
    assert free and against
    assert min(lowest) < 0.3 < max(lowest)
    assert len(builds) == len(lowest) > 5


def test_shelf_whose_lowest_board_is_not_below_its_top_is_a_clear_error():
    with pytest.raises(ValueError, match="shelf_lowest_board"):
        OfficeGenConfig(shelf_lowest_board=(0.5, 1.0), shelf_height=(0.9, 1.5))


def test_diverse_furniture_backs_onto_its_wall_flush_or_up_to_the_wall_gap():
    """Furniture against a wall stands ``wall_gap`` off it (some clearly off, none as far as a passage);
    free-standing furniture keeps the passage all round."""
    low, high = DIVERSE_OFFICE.wall_gap
    against = []
    for seed in range(2):
        rng, plan = np.random.default_rng(seed), Plan()
        Structure(rng, DIVERSE_OFFICE, plan).build()
        Furnisher(rng, DIVERSE_OFFICE, plan).build()
        for piece in plan.pieces:
            x0, y0, x1, y1 = piece.box
            region = next(
                r.box
                for r in plan.regions
                if r.box[0] <= x0 and r.box[1] <= y0 and x1 <= r.box[2] and y1 <= r.box[3]
            )
            gap = min(x0 - region[0], y0 - region[1], region[2] - x1, region[3] - y1)
            assert gap >= low - 1e-9 and not high + 1e-9 < gap < DIVERSE_OFFICE.passage - 1e-9
            against += [gap] if gap < DIVERSE_OFFICE.passage else []
    assert max(against) > 0.2 and min(against) < 0.1


def test_crowded_doors_get_furniture_partly_in_front_and_stay_passable():
    """A crowded door gets a table, bench or shelf inside its room, ``wall_gap`` off the door's wall and partly
    in front of the door; the repair step keeps every door passable (all anchors reachable)."""
    from dataclasses import replace

    config = replace(DIVERSE_OFFICE, crowded_door_probability=0.5)
    low, high = config.wall_gap
    half_wall = config.wall_thickness / 2
    crowding, kinds = 0, set()
    for seed in range(2):
        rng, plan = np.random.default_rng(seed), Plan()
        Structure(rng, config, plan).build()
        furnisher = Furnisher(rng, config, plan)
        furnisher.build()
        _, reach = connect(plan, furnisher, "crowded")
        rows, cols = reach.cell(np.asarray(plan.anchors)).T
        assert reach.reached[rows, cols].all()
        assert plan.crowded_doors
        for d0, d1, y, side in plan.crowded_doors:
            for piece in plan.pieces:
                x0, y0, x1, y1 = piece.box
                gap = (y0 - y) if side > 0 else (y - y1)
                cover = min(x1, d1) - max(x0, d0)
                if low - 1e-9 <= gap - half_wall <= high + 1e-9 and 0 < cover < d1 - d0:
                    crowding += 1
                    kinds.add(piece.kind)
    assert crowding >= 4 and kinds == {"shelf", "table", "bench"}


def test_wall_gap_the_robot_could_enter_is_a_clear_error():
    with pytest.raises(ValueError, match="wall_gap"):
        OfficeGenConfig(wall_gap=(0.05, 0.5))
