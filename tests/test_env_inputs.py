"""Inputs the envs must refuse or handle: the step duration ``dt`` and the substeps it implies, worlds with
triangular and L-shaped blocks beside rectangles (loader, lidar, physics, rasteriser, benchmark), reset options
outside the world or out of reach, vector-env seeds of any size, all-or-nothing vector resets, and one action
check shared by the single and the vector env."""

from __future__ import annotations

import copy
import importlib.util
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import shapely
import yaml

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.cli.benchmark import main as benchmark_main
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import read_ros_map
from uncertnav_env.physics import MAX_SUBSTEPS, Physics
from uncertnav_env.robot import RobotConfig
from uncertnav_env.sensing.lidar import Lidar
from uncertnav_env.world.loader import WORLDS_DIR, load_world
from uncertnav_env.world.raster import rasterize_solids

ROOM = yaml.safe_load((WORLDS_DIR / "teaching_room.yaml").read_text())
TRIANGLE = {"kind": "block", "polygon": [[6, 2], [7, 2], [7, 3]]}
ELL = {"kind": "block", "polygon": [[3, 2], [4, 2], [4, 2.5], [3.5, 2.5], [3.5, 3], [3, 3]], "z_min": 0.5}
"""An L-shaped cabinet above the scan plane: the robot hits it, the lidar misses it (the benchmark scores it)."""
TRIANGLE_INDEX, ELL_INDEX = len(ROOM["obstacles"]), len(ROOM["obstacles"]) + 1
CLOSET = {"kind": "wall", "points": [[6, 5.5], [7.5, 5.5], [7.5, 7], [6, 7], [6, 5.5]]}
"""A closed box of walls in the teaching room: its inside is clear of solids but out of reach."""
RADIUS = RobotConfig().radius


def _write(folder, name: str, *extra: dict) -> str:
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump({**ROOM, "name": name, "obstacles": ROOM["obstacles"] + list(extra)}))
    return str(path)


@pytest.fixture(scope="module")
def shapes_file(tmp_path_factory):
    """The teaching room plus a triangular block and an L-shaped one."""
    return _write(tmp_path_factory.mktemp("worlds"), "shapes_room", TRIANGLE, ELL)


@pytest.fixture(scope="module")
def closet_file(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("worlds"), "closet_room", CLOSET)


def _footprint(world, obstacle: int) -> shapely.Polygon:
    (solid,) = [s for s in world.solids if s.obstacle == obstacle]
    return shapely.Polygon(solid.polygon)


# ---------------------------------------------------------------------------------------------------------
# dt and substeps


@pytest.mark.parametrize("dt", [1e6, 2.0, 0.0, 1e-6, -0.1, math.nan, math.inf, True])
def test_a_step_duration_outside_one_millisecond_to_one_second_is_refused(dt):
    with pytest.raises(
        ValueError, match=r"UncertNavEnv: dt must be a number of seconds in \[0.001, 1\], got"
    ):
        gym.make("UncertNavRoomTask-v0", dt=dt)
    with pytest.raises(ValueError, match=r"dt must be a number of seconds in \[0.001, 1\]"):
        gym.make_vec("UncertNavRoomTask-v0", 2, vectorization_mode="vector_entry_point", dt=dt)


def test_substeps_per_step_are_bounded():
    world = load_world("teaching_room")
    for dt in (0.001, 1.0):  # the ends of the range build and step
        Physics(world, dt=dt).step(1.0, 0.0)
    with pytest.raises(
        ValueError,
        match=rf"substeps must be an integer in \[1, {MAX_SUBSTEPS}\] \(MAX_SUBSTEPS\), got 1000000",
    ):
        Physics(world, substeps=10**6)
    fast = RobotConfig(max_linear_speed=1e5)  # 0.1 s at 100 km/s: 500,000 substeps of 2 cm
    with pytest.raises(ValueError, match=r"dt=0.1 s at max_linear_speed=100000.0 m/s needs 5e\+05 substeps"):
        gym.make("UncertNavRoomTask-v0", robot=fast)


# ---------------------------------------------------------------------------------------------------------
# Triangles and L shapes beside rectangles


def test_a_world_mixing_triangles_and_l_shapes_with_rectangles_loads(shapes_file):
    world = load_world(shapes_file)
    assert len(_footprint(world, TRIANGLE_INDEX).exterior.coords) == 4  # 3 vertices, closed
    assert _footprint(world, ELL_INDEX).area == pytest.approx(0.75)
    env = gym.make("UncertNavRoomTask-v0", world=shapes_file)
    env.reset(seed=0)
    env.step(env.action_space.sample())


def test_the_lidar_sees_a_triangle(shapes_file):
    world = load_world(shapes_file)
    pose = np.array([6.2, 2.8, -math.pi / 4])  # facing the triangle's long side, 0.42 m away
    lidar = Lidar(world)
    x, y = lidar.native_scan(pose)
    angles = pose[2] + lidar.native_angles
    ahead = np.flatnonzero(np.abs(lidar.native_angles) < math.radians(20))
    origin = shapely.Point(pose[:2])
    triangle = _footprint(world, TRIANGLE_INDEX)
    for i in ahead:
        ray = shapely.LineString(
            [pose[:2], pose[:2] + 10.0 * np.array([math.cos(angles[i]), math.sin(angles[i])])]
        )
        expected = origin.distance(ray.intersection(triangle.exterior))
        assert x[i] == pytest.approx(expected, abs=1e-4) and y[i] == pytest.approx(expected, abs=1e-4)
    assert x[ahead].min() == pytest.approx(0.3 * math.sqrt(2), abs=1e-3)


@pytest.mark.parametrize(
    ("start", "obstacle"),
    [((6.2, 2.8, -math.pi / 4), TRIANGLE_INDEX), ((4.2, 3.2, -3 * math.pi / 4), ELL_INDEX)],
)
def test_the_robot_collides_with_a_triangle_and_in_an_l_shapes_inner_corner(shapes_file, start, obstacle):
    env = gym.make("UncertNavTeaching-v0", world=shapes_file, collision="continue")
    env.reset(seed=0, options={"start": start, "goal": "corner"})
    footprint = _footprint(env.unwrapped.world, obstacle)
    hits = []
    for _ in range(15):
        _, _, _, _, info = env.step(np.array([1.0, 0.0], np.float32))
        hits.append(info["collision_obstacle"])
        assert footprint.distance(shapely.Point(info["pose"][:2])) >= RADIUS - 2e-3  # never more than 2 mm in
    assert hits[-1] == obstacle and info["collision_part"] == "block"


def test_the_rasteriser_fills_triangles_and_l_shapes(shapes_file):
    world = load_world(shapes_file)
    solids = [s for s in world.solids if s.obstacle in (TRIANGLE_INDEX, ELL_INDEX, 0)]  # with the walls
    grid = GridSpec((0.0, 0.0), 0.1, (80, 100))
    hit = rasterize_solids(solids, grid, cells="centres")
    centres = shapely.points(
        np.stack(np.meshgrid((np.arange(100) + 0.5) * 0.1, (np.arange(80) + 0.5) * 0.1), -1)
    )
    for obstacle in (TRIANGLE_INDEX, ELL_INDEX):
        inside = shapely.contains(_footprint(world, obstacle), centres)
        assert inside.sum() > 10 and hit[inside].all()
    assert not hit[40, 50]  # the room's middle


@pytest.mark.timeout(120)
def test_the_collision_benchmark_runs_on_a_world_with_triangles_and_l_shapes(shapes_file, tmp_path):
    args = [
        "--world",
        shapes_file,
        "--trips",
        "2",
        "--methods",
        "slam",
        "--viewpoint-rounds",
        "0",
        "--no-drive",
    ]
    assert benchmark_main([*args, "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "results.json").read_text())["rows"]
    assert [r["trips"] for r in rows] == [2]
    truth = read_ros_map(tmp_path / "maps" / "ground_truth.yaml")  # the solids the lidar misses
    for xy, occupied in (((3.25, 2.75), True), ((3.9, 2.1), True), ((3.75, 2.75), False)):  # the L, its notch
        row, col = truth.grid.world_to_cell(np.array(xy))
        assert (truth.image[row, col] == 0) == occupied


# ---------------------------------------------------------------------------------------------------------
# Reset options


def test_reset_refuses_starts_and_goals_outside_the_world():
    env = gym.make("UncertNavTeaching-v0")
    env.reset(seed=0)
    with pytest.raises(
        ValueError, match=r"options\['start'\] \[-50.0, -50.0, 0.0\] lies outside world 'teaching_room'"
    ):
        env.reset(options={"start": [-50, -50, 0]})
    with pytest.raises(
        ValueError, match=r"options\['goal'\] \[500.0, 500.0\] lies outside world .*x in \[-0.1, 10.1\] m"
    ):
        env.reset(options={"goal": [500, 500]})
    for bad in ([True, 1.0, 0.0], ["1", "2", "0"], [1.0, 2.0]):
        with pytest.raises(ValueError, match=r"options\['start'\] must be finite"):
            env.reset(options={"start": bad})


def test_reset_refuses_places_the_robot_cannot_reach(closet_file):
    env = gym.make("UncertNavTeaching-v0", world=closet_file)
    inside = [6.75, 6.25]  # 0.6 m clear of the closet's walls
    with pytest.raises(
        ValueError, match=r"options\['goal'\] \[6.75, 6.25\] is unreachable: a robot of radius"
    ):
        env.reset(options={"goal": inside})
    with pytest.raises(ValueError, match=r"options\['start'\] \[6.75, 6.25, 0.0\] is unreachable"):
        env.reset(options={"start": [*inside, 0.0]})
    with pytest.raises(ValueError, match=r"options\['start'\] \[5.0, 2.5, 0.0\] has no room for the robot"):
        env.reset(options={"start": [5.0, 2.5, 0.0]})
    _, info = env.reset(seed=0, options={"start": [8.0, 5.0, 0.0], "goal": [5.5, 7.5]})  # around the closet
    assert info["goal_xy"].tolist() == [5.5, 7.5]


def test_the_vector_env_refuses_the_same_options_and_changes_no_robot():
    venv = gym.make_vec(
        "UncertNavTeaching-v0", 2, vectorization_mode="vector_entry_point", collision="continue"
    )
    venv.reset(seed=3)
    venv.step(np.array([[1.0, 0.3], [0.5, -0.2]], np.float32))
    twin = copy.deepcopy(venv)
    for options in (
        {"goal": [500, 500]},
        [{}, {"start": [5.0, 2.5, 0.0]}],
        [{"goal": "door"}, {"goal": "moon"}],
    ):
        with pytest.raises(ValueError, match="reset: "):
            venv.reset(seed=9, options=options)
    action = np.array([[0.8, 0.1], [1.0, 0.0]], np.float32)
    for _ in range(5):  # every robot goes on with its episode as if the resets had not been tried
        got, want = venv.step(action), twin.step(action)
        for key in got[0]:
            np.testing.assert_array_equal(got[0][key], want[0][key])
        np.testing.assert_array_equal(got[1], want[1])


def test_a_reset_that_fails_on_a_procedural_floor_must_be_followed_by_a_reset():
    kwargs = {"procedural_floors": 1}
    env = gym.make("UncertNavProceduralRoomTask-v0", **kwargs).unwrapped
    venv = gym.make_vec(
        "UncertNavProceduralRoomTask-v0", 2, vectorization_mode="vector_entry_point", **kwargs
    )
    for e, options, action in (
        (env, {"start": [-50, -50, 0]}, [0.5, 0.0]),
        (venv, [{}, {"start": [-50, -50, 0]}], [[0.5, 0.0]] * 2),
    ):
        e.reset(seed=0)
        with pytest.raises(ValueError, match="lies outside world"):
            e.reset(options=options)
        with pytest.raises(RuntimeError, match="reset failed; call reset"):
            e.step(np.array(action, np.float32))
        e.reset(seed=1)
        e.step(np.array(action, np.float32))


# ---------------------------------------------------------------------------------------------------------
# Vector seeds


@pytest.mark.parametrize("seed", [2**63, 2**63 - 2, 2**64 - 1, 2**80])
def test_vector_seeds_of_any_size_seed_robot_i_with_seed_plus_i_as_sync_does(seed):
    native = gym.make_vec("UncertNavTeaching-v0", 3, vectorization_mode="vector_entry_point")
    sync = gym.make_vec("UncertNavTeaching-v0", 3, vectorization_mode="sync")
    obs_n, info_n = native.reset(seed=seed)
    obs_s, info_s = sync.reset(seed=seed)
    for key in obs_n:
        np.testing.assert_array_equal(obs_n[key], obs_s[key])
    np.testing.assert_array_equal(info_n["goal_xy"], info_s["goal_xy"])


def test_negative_and_non_integer_vector_seeds_are_refused_before_any_robot_changes():
    venv = gym.make_vec("UncertNavTeaching-v0", 2, vectorization_mode="vector_entry_point")
    first, _ = venv.reset(seed=5)
    for bad in (-1, [0, -3], [0, 1.5], [True, 0]):
        with pytest.raises(ValueError, match="reset: seed must be"):
            venv.reset(seed=bad)
    twin = gym.make_vec("UncertNavTeaching-v0", 2, vectorization_mode="vector_entry_point")
    twin.reset(seed=5)
    action = np.array([[0.6, 0.2]] * 2, np.float32)
    np.testing.assert_array_equal(venv.step(action)[0]["laser"], twin.step(action)[0]["laser"])


# ---------------------------------------------------------------------------------------------------------
# Actions


@pytest.mark.parametrize(
    "bad",
    [[True, False], np.array([True, False]), [1j, 0], np.array([0.5 + 1j, 0.0]), ["1", "0"], np.array(["1", "0"]),
     [None, 0.0], [[0.5], [0.1, 0.2]]],
    ids=["bools", "bool_array", "complex", "complex_array", "strings", "string_array", "none", "ragged"],
)  # fmt: skip
def test_single_and_vector_env_refuse_the_same_actions(bad):
    env = gym.make("UncertNavTeaching-v0").unwrapped
    env.reset(seed=0)
    venv = gym.make_vec("UncertNavTeaching-v0", 1, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"step: action must be real numbers \(int or float\) shaped \(2,\)"):
        env.step(bad)
    with pytest.raises(
        ValueError, match=r"step: actions must be real numbers \(int or float\) shaped \(1, 2\)"
    ):
        venv.step([bad])


def test_single_and_vector_env_take_ints_and_floats_alike():
    env = gym.make("UncertNavTeaching-v0").unwrapped
    venv = gym.make_vec("UncertNavTeaching-v0", 1, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    venv.reset(seed=0)
    for action in ([1, 0], np.array([1, -1], np.int8), (0.5, 0.25), np.array([0.5, 0.25], np.float16)):
        single = env.step(action)[0]["laser"]
        np.testing.assert_array_equal(venv.step([action])[0]["laser"][0], single)
    with pytest.raises(ValueError, match="step: action must be finite"):
        env.step([math.nan, 0])
    with pytest.raises(ValueError, match=r"step: actions\[0\] must be finite"):
        venv.step([[math.nan, 0]])


# ---------------------------------------------------------------------------------------------------------
# The soak benchmark's own measures


def _soak_module():
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "vector_soak.py"
    spec = importlib.util.spec_from_file_location("benchmark_vector_soak", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_soak_measures_penetration_on_the_world_polygons():
    soak = _soak_module()
    depth = soak.Penetration(load_world("teaching_room"), RADIUS, 1.2)
    got, deepest = depth(np.array([[0.2, 4.0], [5.0, 2.5], [2.0, 6.0]]))  # 0.1 m from a wall, in a pane, free
    np.testing.assert_allclose(got, [RADIUS - 0.1, RADIUS + 0.01, 0.0], atol=1e-9)
    assert [depth.describe(k) for k in deepest[:2]] == ["obstacles[0] (wall)", "obstacles[1] (pane)"]
    assert deepest[2] == -1


@pytest.mark.timeout(120)
def test_a_short_soak_passes_its_checks_and_writes_its_json(tmp_path, capsys):
    out = tmp_path / "soak.json"
    args = ["--steps", "2000", "--robots", "8", "--checkpoints", "5", "--hold", "5", "--out", str(out)]
    assert _soak_module().main(args) == 0
    result = json.loads(out.read_text())
    assert result["summary"]["robot_steps"] == 2000 and len(result["checkpoints"]) == 5
    assert all(result["checks"].values()) and result["summary"]["contact_fraction"] > 0
    assert result["summary"]["max_penetration_mm"] <= 5.0
