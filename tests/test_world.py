"""World model and world files: built-in worlds, solid semantics, errors, save/load, reachability."""

import copy
import json
import math
from collections import Counter

import numpy as np
import pytest
import shapely
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

import uncertnav_env.world.fileformat as fileformat
from uncertnav_env import safe_io
from uncertnav_env.robot import ROBOT_RADIUS
from uncertnav_env.world.fileformat import WorldFileError, load_goals, save_world, world_from_dict
from uncertnav_env.world.loader import WORLDS_DIR, available_worlds, load_world
from uncertnav_env.world.reachability import reachability

ROBOT_HEIGHT, LIDAR_HEIGHT = 1.2, 0.3


def room(obstacles, goals=None, start=(1.0, 1.0)):
    """A 10 x 8 m walled room around the given obstacles."""
    return {
        "format": "uncertnav-world",
        "version": 1,
        "name": "test_room",
        "start": {"xy": list(start)},
        "goals": goals if goals is not None else [{"name": "g", "xy": [9.0, 7.0]}],
        "obstacles": [{"kind": "wall", "points": [[0, 0], [10, 0], [10, 8], [0, 8], [0, 0]]}] + obstacles,
    }


def footprints(world):
    return shapely.polygons([s.polygon for s in world.solids])


def test_builtin_worlds_are_listed():
    assert {"university_floor", "office_floor3", "teaching_room"} <= set(available_worlds())


@pytest.mark.parametrize("name", available_worlds())
def test_builtin_world_loads_valid_and_all_goals_reachable(name):
    world = load_world(name)
    assert world.name == name
    assert world.source == str(WORLDS_DIR / f"{name}.yaml")
    assert world.invisible_solids(ROBOT_HEIGHT, LIDAR_HEIGHT)
    reach = reachability(world, ROBOT_RADIUS, 0.05)
    assert reach.enclosed, "the walls must enclose the start"
    unreached = [g.name for g, ok in zip(world.goals, reach.goals, strict=True) if not ok]
    assert not unreached
    for solid in world.solids:
        assert shapely.Polygon(solid.polygon).is_valid
        assert solid.z_min < solid.z_max


@pytest.mark.parametrize("name", ["university_floor", "office_floor3"])
def test_floor_goals_keep_half_a_metre_from_obstacles(name):
    world = load_world(name)
    polys = footprints(world)
    for goal in world.goals:
        assert shapely.distance(polys, shapely.Point(goal.xy)).min() >= 0.5, goal.name


def test_university_floor_matches_the_paper_setting():
    world = load_world("university_floor")
    x0, y0, x1, y1 = world.bounds
    assert 50 <= x1 - x0 <= 70 and 25 <= y1 - y0 <= 40
    assert len(world.goals) == 15
    kinds = Counter(o["kind"] for o in world.spec["obstacles"])
    assert kinds["glass"] == 6
    assert 15 <= kinds["table"] + kinds["bench"] <= 25
    parts = Counter(s.part for s in world.invisible_solids(ROBOT_HEIGHT, LIDAR_HEIGHT))
    assert parts["top"] + parts["seat"] == kinds["table"] + kinds["bench"]
    spread = world.goal_points.max(axis=0) - world.goal_points.min(axis=0)
    assert spread[0] > 0.8 * (x1 - x0) and spread[1] > 0.6 * (y1 - y0)


def test_office_floor3_differs_from_university_floor():
    a, b = load_world("university_floor"), load_world("office_floor3")
    assert 10 <= len(b.goals) <= 15
    assert a.bounds != b.bounds
    assert {g.name for g in a.goals}.isdisjoint({g.name for g in b.goals})


def test_solid_semantics_of_every_part():
    world = world_from_dict(
        room(
            [
                {"kind": "glass", "points": [[5, 0], [5, 6]], "mullion_spacing": 1.5},
                {"kind": "table", "center": [2.5, 4.0], "size": [1.6, 0.8]},
                {"kind": "bench", "center": [7.5, 4.0], "size": [1.5, 0.4], "yaw_deg": 90},
                {"kind": "shelf", "center": [8.0, 7.5], "size": [1.2, 0.4]},
                {
                    "kind": "block",
                    "polygon": [[3, 6.8], [3.6, 6.8], [3.6, 7.4], [3, 7.4]],
                    "z_min": 1.5,
                    "height": 2.0,
                },
            ]
        )
    )
    by_part = {}
    for s in world.solids:
        by_part.setdefault(s.part, []).append(s)
    assert len(by_part["pane"]) == 1 and len(by_part["mullion"]) == 5  # 6 m at 1.5 m spacing: 4 panes' joints
    pane = by_part["pane"][0]
    assert pane.specular and pane.material == "glass"
    assert pane.collidable(ROBOT_HEIGHT) and pane.visible_at(LIDAR_HEIGHT)
    for mullion in by_part["mullion"]:
        assert not mullion.specular and mullion.visible_at(LIDAR_HEIGHT)
    (top,) = by_part["top"]
    assert (top.z_min, top.z_max) == pytest.approx((0.71, 0.75))
    assert not top.visible_at(LIDAR_HEIGHT) and top.collidable(ROBOT_HEIGHT)
    (seat,) = by_part["seat"]
    assert not seat.visible_at(LIDAR_HEIGHT) and seat.collidable(ROBOT_HEIGHT)
    assert len(by_part["leg"]) == 8
    top_poly = shapely.Polygon(top.polygon)
    for leg in by_part["leg"]:
        assert leg.visible_at(LIDAR_HEIGHT) and leg.collidable(ROBOT_HEIGHT) and not leg.specular
    table_legs = [leg for leg in by_part["leg"] if leg.obstacle == top.obstacle]
    assert len(table_legs) == 4 and all(top_poly.contains(shapely.Polygon(leg.polygon)) for leg in table_legs)
    assert all(not b.visible_at(LIDAR_HEIGHT) for b in by_part["board"])
    assert [b.collidable(ROBOT_HEIGHT) for b in by_part["board"]] == [True, True, False, False]
    assert len(by_part["post"]) == 4 and all(p.visible_at(LIDAR_HEIGHT) for p in by_part["post"])
    (cabinet,) = by_part["block"]
    assert not cabinet.collidable(ROBOT_HEIGHT) and cabinet.collidable(1.8)
    assert all(w.visible_at(LIDAR_HEIGHT) and not w.specular for w in by_part["wall"])
    invisible = world.invisible_solids(ROBOT_HEIGHT, LIDAR_HEIGHT)
    assert Counter(s.part for s in invisible) == {"pane": 1, "top": 1, "seat": 1, "board": 2}
    # footprints are counter-clockwise
    for s in world.solids:
        x, y = s.polygon.T
        assert np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0


def test_table_yaw_rotates_the_footprint():
    world = world_from_dict(room([{"kind": "table", "center": [5, 4], "size": [2.0, 1.0], "yaw_deg": 90}]))
    top = next(s for s in world.solids if s.part == "top")
    assert np.ptp(top.polygon, axis=0) == pytest.approx([1.0, 2.0])


# ---------------------------------------------------------------------------------------------------------
# Malformed world files


def write_and_load(tmp_path, data):
    path = tmp_path / "broken.yaml"
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    with pytest.raises(WorldFileError) as info:
        load_world(path)
    assert str(path) in str(info.value)
    return info.value


def base():
    return room([{"kind": "table", "center": [5, 4], "size": [1.2, 0.8]}])


def edit(fn):
    data = copy.deepcopy(base())
    fn(data)
    return data


@pytest.mark.parametrize(
    ("mutate", "field", "words"),
    [
        (lambda d: d.pop("start"), "start", "missing"),
        (lambda d: d["obstacles"][1].pop("size"), "obstacles[1].size", "missing"),
        (lambda d: d["goals"][0].pop("name"), "goals[0].name", "missing"),
        (lambda d: d["obstacles"][1].update(kind="sofa"), "obstacles[1].kind", "unknown kind"),
        (lambda d: d["obstacles"][1].update(colour="red"), "obstacles[1].colour", "unknown field"),
        (lambda d: d.update(extra=1), "extra", "unknown field"),
        (lambda d: d["start"].update(yaw=0), "start.yaw", "unknown field"),
        (
            lambda d: d["obstacles"].append({"kind": "block", "polygon": [[1, 5], [2, 6], [2, 5], [1, 6]]}),
            "obstacles[2].polygon",
            "not a simple polygon",
        ),
        (lambda d: d["goals"].append({"name": "in_table", "xy": [5.0, 4.0]}), "goals[1].xy", "inside"),
        (lambda d: d["goals"].append({"name": "near", "xy": [5.0, 4.5]}), "goals[1].xy", "within"),
        (lambda d: d["start"].update(xy=[0.05, 4.0]), "start.xy", "inside"),
        (lambda d: d.update(version=2), "version", "unsupported version"),
        (lambda d: d.update(format="other"), "format", "expected"),
        (lambda d: d["obstacles"][0].update(thickness=float("nan")), "obstacles[0].thickness", "finite"),
        (lambda d: d["obstacles"][1].update(center=[5.0, float("inf")]), "obstacles[1].center", "number"),
        (lambda d: d["obstacles"][1].update(size=[1.2, -0.8]), "obstacles[1].size", "positive"),
        (lambda d: d["obstacles"][0].update(material="cheese"), "obstacles[0].material", "unknown material"),
        (lambda d: d["obstacles"][0].update(points=[[1, 1], [1, 1]]), "obstacles[0].points", "differ"),
        (lambda d: d["goals"].append({"name": "g", "xy": [8.0, 2.0]}), "goals[1].name", "duplicate"),
        (lambda d: d.update(obstacles=[]), "obstacles", "non-empty"),
        (lambda d: d.update(name=""), "name", "non-empty"),
    ],
)
def test_malformed_world_file_names_file_and_field(tmp_path, mutate, field, words):
    error = write_and_load(tmp_path, edit(mutate))
    assert error.field_path == field
    assert f": {field}: " in str(error) and words in str(error)


def test_invalid_yaml_names_the_file(tmp_path):
    error = write_and_load(tmp_path, "format: [unclosed\n")
    assert error.field_path == "<yaml>"


def test_missing_world_is_a_clear_error():
    with pytest.raises(FileNotFoundError, match="university_floor"):
        load_world("no_such_world")


# ---------------------------------------------------------------------------------------------------------
# Save / load


def assert_same_world(a, b):
    assert a.name == b.name and a.description == b.description
    assert a.start == pytest.approx(b.start)
    assert [(g.name, g.xy) for g in a.goals] == [(g.name, g.xy) for g in b.goals]
    assert len(a.solids) == len(b.solids)
    for s, t in zip(a.solids, b.solids, strict=True):
        assert (s.material, s.part, s.obstacle) == (t.material, t.part, t.obstacle)
        assert (s.z_min, s.z_max) == (t.z_min, t.z_max)
        np.testing.assert_array_equal(s.polygon, t.polygon)


@pytest.mark.parametrize("name", available_worlds())
def test_save_load_round_trip(tmp_path, name):
    world = load_world(name)
    path = tmp_path / f"{name}.yaml"
    save_world(world, path)
    assert_same_world(world, load_world(path))


# ---------------------------------------------------------------------------------------------------------
# Reachability on the raster


def reach_of(obstacles, **kw):
    return reachability(world_from_dict(room(obstacles, **kw)), ROBOT_RADIUS, 0.05)


@pytest.mark.parametrize(("door", "passes"), [(1.0, True), (0.5, True), (0.34, False), (0.0, False)])
def test_a_wall_with_a_door_blocks_only_when_the_door_is_narrower_than_the_robot(door, passes):
    wall_pieces = [{"kind": "wall", "points": [[5, 0], [5, 4 - door / 2]]}]
    if door > 0:
        wall_pieces.append({"kind": "wall", "points": [[5, 4 + door / 2], [5, 8]]})
    else:
        wall_pieces[0]["points"][1] = [5, 8]
    reach = reach_of(wall_pieces)
    assert reach.enclosed and reach.goals.tolist() == [passes]


def test_a_thin_glass_pane_blocks_but_a_table_top_above_the_robot_does_not():
    glass = {"kind": "glass", "points": [[5, 0], [5, 8]], "mullion_spacing": 0, "thickness": 0.005}
    assert reach_of([glass]).goals.tolist() == [False]
    high = {"kind": "block", "polygon": [[4.8, 0], [5.2, 0], [5.2, 8], [4.8, 8]], "z_min": 1.3, "height": 2.0}
    assert reach_of([high]).goals.tolist() == [True]


def test_an_open_world_is_not_enclosed():
    data = room([])
    data["obstacles"][0]["points"] = [[0, 0], [10, 0], [10, 8], [0, 8]]  # west wall missing
    assert not reachability(world_from_dict(data), ROBOT_RADIUS, 0.05).enclosed


def test_free_cells_agree_with_exact_distances():
    """Slow obvious reference: a cell is free iff its centre is farther than the radius from every solid."""
    world = load_world("teaching_room")
    reach = reachability(world, ROBOT_RADIUS, 0.05)
    rng = np.random.default_rng(0)
    rows = rng.integers(0, reach.free.shape[0], 3000)
    cols = rng.integers(0, reach.free.shape[1], 3000)
    xy = np.column_stack([reach.origin[0] + (cols + 0.5) * 0.05, reach.origin[1] + (rows + 0.5) * 0.05])
    polys = shapely.polygons([s.polygon for s in world.collidable_solids(ROBOT_HEIGHT)])
    dist = shapely.distance(polys[None, :], shapely.points(xy)[:, None]).min(axis=1)
    clear = np.abs(dist - ROBOT_RADIUS) > ROBOT_RADIUS * (1 - math.cos(math.pi / 16)) + 1e-9
    np.testing.assert_array_equal(reach.free[rows, cols][clear], (dist > ROBOT_RADIUS)[clear])
    assert clear.mean() > 0.9


def test_solids_of_different_vertex_counts_load():
    """An L-shaped block (6 vertices) beside 4-vertex walls: footprints of mixed sizes are validated together."""
    data = {
        "format": "uncertnav-world",
        "version": 1,
        "name": "mixed",
        "start": {"xy": [0.5, 0.5]},
        "goals": [{"name": "a", "xy": [3.0, 3.0]}],
        "obstacles": [
            {"kind": "block", "polygon": [[1, 1], [2, 1], [2, 1.5], [1.5, 1.5], [1.5, 2], [1, 2]]},
            {"kind": "wall", "points": [[0, 0], [5, 0]]},
        ],
    }
    world = world_from_dict(data)
    assert [len(s.polygon) for s in world.solids] == [6, 4]
    data["goals"] = [{"name": "a", "xy": [1.2, 1.8]}]  # inside the L's upright bar
    with pytest.raises(WorldFileError, match=r"goals\[0\]\.xy.*inside obstacles\[0\]"):
        world_from_dict(data)


# ---------------------------------------------------------------------------------------------------------
# Limits: inputs that would hang the loader or exhaust memory fail fast, naming the file and the field


def _bomb(levels: int = 9, width: int = 10) -> str:
    """A flow-style YAML list whose aliases expand to ``width ** levels`` scalars (a "billion laughs")."""
    parts = ["&a0 [" + ", ".join(["lol"] * width) + "]"]
    parts += [f"&a{k} [" + ", ".join([f"*a{k - 1}"] * width) + "]" for k in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


def room_yaml(description: str = "''", points: str = "[[0, 0], [10, 0], [10, 8], [0, 8], [0, 0]]") -> str:
    """The YAML text of a walled room with its ``description`` and wall ``points`` given as raw YAML."""
    return (
        "format: uncertnav-world\nversion: 1\nname: bomb\n"
        f"description: {description}\n"
        "start: {xy: [1, 1]}\ngoals: [{name: g, xy: [9, 7]}]\n"
        f"obstacles:\n- kind: wall\n  points: {points}\n"
    )


@pytest.mark.timeout(10)
@pytest.mark.parametrize(
    ("text", "field"),
    [
        (room_yaml(description=_bomb()), "description"),
        (room_yaml(points=_bomb()), "obstacles[0].points"),
        (room_yaml(description="&loop [*loop]"), "<yaml>"),
    ],
)
def test_yaml_alias_bombs_fail_fast(tmp_path, text, field):
    error = write_and_load(tmp_path, text)
    assert error.field_path.startswith(field), error
    assert "alias" in str(error)


@pytest.mark.timeout(10)
@pytest.mark.parametrize(
    ("obstacle", "field", "words"),
    [
        ({"kind": "shelf", "center": [5, 4], "size": [1, 0.4], "boards": 100_000_000}, "boards", "limit"),
        ({"kind": "glass", "points": [[2, 2], [8, 2]], "mullion_spacing": 1e-6}, "mullion_spacing", "limit"),
        (
            {"kind": "glass", "points": [[2, 2], [8, 2]], "mullion_spacing": 1e-300},
            "mullion_spacing",
            "limit",
        ),
        ({"kind": "block", "polygon": [[2, 2], [1e12, 2], [2, 3]]}, "polygon", "beyond"),
        ({"kind": "table", "center": [5, -1e12], "size": [1, 1]}, "center", "beyond"),
    ],
)
def test_obstacle_limits_name_the_field(tmp_path, obstacle, field, words):
    error = write_and_load(tmp_path, room([obstacle]))
    assert error.field_path == f"obstacles[1].{field}"
    assert words in str(error)


def test_a_size_that_pushes_a_solid_out_of_range_is_an_error(tmp_path):
    error = write_and_load(tmp_path, room([{"kind": "wall", "points": [[2, 2], [3, 2]], "thickness": 1e12}]))
    assert error.field_path == "obstacles[1]" and "beyond" in str(error)


def test_world_and_file_size_limits(tmp_path, monkeypatch):
    monkeypatch.setattr(fileformat, "MAX_SOLIDS", 10)
    error = write_and_load(tmp_path, room([{"kind": "table", "center": [5, 4], "size": [1, 1]}] * 2))
    assert error.field_path == "obstacles[2]" and "10 solids" in str(error)
    monkeypatch.setattr(fileformat, "MAX_PIECES", 20)
    error = write_and_load(tmp_path, room([{"kind": "wall", "points": [[x / 4, 2] for x in range(4, 30)]}]))
    assert error.field_path == "obstacles[1].points" and "26 points" in str(error)
    monkeypatch.setattr(fileformat, "MAX_GOALS", 3)
    error = write_and_load(
        tmp_path, room([], goals=[{"name": f"g{i}", "xy": [2.0 + i, 4.0]} for i in range(4)])
    )
    assert error.field_path == "goals" and "4 goals" in str(error)
    monkeypatch.setattr(safe_io, "MAX_FILE_BYTES", 100)
    error = write_and_load(tmp_path, base())
    assert error.field_path == "<file>" and "limit of 100 bytes" in str(error)


# ---------------------------------------------------------------------------------------------------------
# Files and values that are no world file


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", "not UTF-8"),
        ("format: uncertnav-world\ndescription: caf\xe9\n".encode("latin-1"), "not UTF-8"),
        (b"\x00\x00\x00\x00", "not valid YAML"),
    ],
)
@pytest.mark.parametrize("loader", [load_world, load_goals])
def test_binary_and_latin1_files_name_the_file(tmp_path, content, words, loader):
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    with pytest.raises(WorldFileError, match=words) as info:
        loader(path)
    assert str(path) in str(info.value)


def test_a_directory_is_not_a_world_file(tmp_path):
    with pytest.raises(WorldFileError, match="is a directory") as info:
        load_world(tmp_path)
    assert str(tmp_path) in str(info.value)


@pytest.mark.parametrize("world", [123, 1.5, None, ["university_floor"]])
def test_a_world_of_the_wrong_type_is_a_type_error(world):
    with pytest.raises(TypeError, match="world: expected a built-in world name"):
        load_world(world)


def test_gym_make_reports_a_directory_and_a_number_as_world(tmp_path):
    import gymnasium as gym

    import uncertnav_env  # noqa: F401  (registers the ids)

    with pytest.raises(WorldFileError, match="is a directory"):
        gym.make("UncertNav-v0", world=str(tmp_path))
    with pytest.raises(TypeError, match="world: expected"):
        gym.make("UncertNav-v0", world=123)


def test_builtin_worlds_are_read_through_importlib_resources():
    """The built-in worlds are the data package uncertnav_env.worlds (the top-level worlds/ folder)."""
    import importlib.resources

    names = {p.name for p in importlib.resources.files("uncertnav_env.worlds").iterdir()}
    assert {f"{n}.yaml" for n in available_worlds()} <= names
    assert load_world("teaching_room").name == "teaching_room"


# ---------------------------------------------------------------------------------------------------------
# Big worlds: JSON world files, the convex fast path of blocks


def blocks_room(n: int) -> dict:
    """The test room with ``n`` small square blocks along y = 4 m (a map-derived world in miniature)."""
    squares = [
        [[2.0 + 0.5 * i, 4.0], [2.3 + 0.5 * i, 4.0], [2.3 + 0.5 * i, 4.3], [2.0 + 0.5 * i, 4.3]]
        for i in range(n)
    ]
    return room([{"kind": "block", "polygon": sq, "height": 2.5} for sq in squares])


def test_a_big_world_saves_as_json_that_is_also_yaml_and_loads_the_same(tmp_path, monkeypatch):
    monkeypatch.setattr(fileformat, "JSON_SAVE_OBSTACLES", 5)
    world = world_from_dict(blocks_room(8), "mem")
    save_world(world, tmp_path / "big.yaml")
    text = (tmp_path / "big.yaml").read_text()
    assert text.startswith("{") and yaml.safe_load(text) == json.loads(text) == dict(world.spec)
    assert len(text.splitlines()) > len(world.spec["obstacles"])  # one obstacle a line, not one long line
    assert_same_world(world, load_world(tmp_path / "big.yaml"))
    small = world_from_dict(blocks_room(2), "mem")
    save_world(small, tmp_path / "small.yaml")
    assert not (tmp_path / "small.yaml").read_text().startswith("{")


def test_saved_worlds_carry_no_yaml_aliases(tmp_path):
    data = blocks_room(1)
    data["goals"].append({"name": "back", "xy": data["start"]["xy"]})  # one list object in two fields
    save_world(world_from_dict(data), tmp_path / "w.yaml")
    text = (tmp_path / "w.yaml").read_text()
    assert "*" not in text and "&" not in text


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        (
            lambda d: json.dumps(d).replace('"thickness"', '"thickness_cm"'),
            "obstacles[0].thickness_cm",
            "unknown",
        ),
        (lambda d: json.dumps(d).replace('"version": 1', '"version": NaN'), "version", "unsupported"),
        (lambda d: '{"a": ' + "[" * 100_000 + "]" * 100_000 + "}", "<yaml>", "nested too deeply"),
        (lambda d: json.dumps(d)[:-1], "<yaml>", "not valid YAML"),  # cut off: neither JSON nor YAML
        (
            lambda d: json.dumps(d).replace("0.1", "1" + "0" * 400),
            "obstacles[0].thickness",
            "finite",
        ),  # > float
        (
            lambda d: json.dumps(d).replace("[10, 0]", "[1" + "0" * 400 + ", 0]"),
            "obstacles[0].points",
            "pairs",
        ),
    ],
)
def test_json_world_files_fail_as_clearly_as_yaml(tmp_path, text, field, words):
    data = room([])
    data["obstacles"][0]["thickness"] = 0.1
    error = write_and_load(tmp_path, text(data))
    assert error.field_path == field and words in str(error)


def test_json_files_keep_the_size_limit_and_yaml_flow_mappings_still_load(tmp_path, monkeypatch):
    path = tmp_path / "w.yaml"
    path.write_text("{format: uncertnav-world, version: 1, name: flow, start: {xy: [1, 1]}, "
                    "goals: [{name: g, xy: [9, 7]}], obstacles: [{kind: wall, points: [[0, 0], [10, 0]]}]}")  # fmt: skip
    assert load_world(path, check_reachable=False).name == "flow"  # starts with "{" but is no JSON
    monkeypatch.setattr(safe_io, "MAX_FILE_BYTES", 100)
    error = write_and_load(tmp_path, json.dumps(blocks_room(3)))
    assert error.field_path == "<file>" and "limit of 100 bytes" in str(error)


STAR = [[0.0, 1.0], [0.59, -0.81], [-0.95, 0.31], [0.95, 0.31], [-0.59, -0.81]]  # turns one way, winds twice


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(-4, 4), st.integers(-4, 4)), min_size=3, max_size=7))
def test_convex_fast_path_agrees_with_geos(points):
    polygon = [[float(x), float(y)] for x, y in points]
    turn = fileformat._convex_turn(polygon)
    geom = shapely.Polygon(polygon)
    if turn:  # claims a strictly convex, simple polygon of that orientation
        assert geom.is_valid and geom.area > 0
        assert turn == (1 if shapely.is_ccw(geom.exterior) else -1)
    assert fileformat._convex_turn(STAR) == 0


def test_blocks_load_counter_clockwise_and_a_star_is_refused():
    square = [[3.0, 4.0], [3.0, 5.0], [4.0, 5.0], [4.0, 4.0]]  # clockwise
    world = world_from_dict(room([{"kind": "block", "polygon": square}]))
    block = world.solids[-1].polygon
    assert shapely.is_ccw(shapely.LinearRing(block)) and sorted(block.tolist()) == sorted(square)
    star = [[5 + x, 4 + y] for x, y in STAR]
    with pytest.raises(WorldFileError, match=r"obstacles\[1\]\.polygon: not a simple polygon"):
        world_from_dict(room([{"kind": "block", "polygon": star}]))
