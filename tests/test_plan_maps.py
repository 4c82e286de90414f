"""The env's ``waypoint_map`` on the collision benchmark's maps (:mod:`uncertnav_env.survey.prior`,
:class:`uncertnav_env.envs.tasks.CostmapPlan`): the prior map is the benchmark's map bit for bit, its disk cache
is keyed by what makes it, rebuilt when missing or unusable, built once by two processes at once; on the
university floor the plans on the Laplace (H+) map go around the glass that the laser plans run through; the
native vector env plans as single envs do; bad options fail at once.

The university-floor tests read the benchmark's committed maps (``benchmarks/results/collision/maps``) into a
temporary cache instead of building them (a mapping run of about a minute on a busy machine); the slow test
builds them and checks they are those maps."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import shapely

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.baselines import make_baseline
from uncertnav_env.envs import tasks
from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.mapping.rosmap import read_ros_map
from uncertnav_env.models.registry import weights_files
from uncertnav_env.planning.navfn import potential
from uncertnav_env.survey import prior
from uncertnav_env.survey.mapping_run import SurveyConfig
from uncertnav_env.world.fileformat import world_from_dict
from uncertnav_env.world.loader import load_world

ROOT = Path(__file__).resolve().parent.parent
BENCHMARK_MAPS = ROOT / "benchmarks" / "results" / "collision" / "maps"
GUIDED = "UncertNavFloorGuidedTask-v0"


def _room(pane_end: float = 2.0, name: str = "glass_room"):
    """A 6 x 4 m room split by a glass pane from the south wall to ``pane_end`` [m], a goal on each side."""
    wall = {"kind": "wall", "points": [[0, 0], [6, 0], [6, 4], [0, 4], [0, 0]], "thickness": 0.1}
    pane = {"kind": "glass", "points": [[3, 0.05], [3, pane_end]], "mullion_spacing": 0, "thickness": 0.02}
    goals = [{"name": "w", "xy": [1.0, 1.0]}, {"name": "e", "xy": [5.0, 1.0]}]
    data = {"format": "uncertnav-world", "version": 1, "name": name, "start": {"xy": [0.5, 0.5]}}
    return world_from_dict({**data, "obstacles": [wall, pane], "goals": goals})


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A fresh cache folder for the module (``UNCERTNAV_CACHE_DIR``)."""
    folder = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(prior.CACHE_DIR_ENV, str(folder))
        yield folder


@pytest.fixture(scope="module")
def surveys(cache):
    """``prior.survey_world`` counting its calls (``calls``), each survey of a world made once and reused, so
    rebuilding a cached map costs no second mapping run."""
    real, made = prior.survey_world, {}
    calls = []

    def survey(world, config, seed, progress=lambda _: None):
        calls.append(world.name)
        key = (prior.world_digest(world), tuple(m.key for m in config.methods))
        if key not in made:
            made[key] = real(world, config, seed, progress)
        return made[key]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(prior, "survey_world", survey)
        yield calls


@pytest.fixture(scope="module")
def room_maps(surveys):
    """The room's SLAM and oracle maps, built into the module's cache."""
    world = _room()
    return world, prior.prior_maps(world, ["slam", "oracle"])


@pytest.fixture(scope="module")
def university(cache):
    """The university floor with its SLAM and H+ Laplace maps in the cache: the benchmark's maps where a run of
    the main job left them, stored under the keys the env computes (what a build writes, as the slow test
    checks); built where they are missing (a fresh clone)."""
    world = load_world("university_floor")
    if not (BENCHMARK_MAPS / "slam.yaml").is_file():  # a fresh clone (the maps are not committed): build them
        prior.prior_maps(world, ["slam", "laplace+"])
        return world
    slam = read_ros_map(BENCHMARK_MAPS / "slam.yaml")
    for name in ("slam", "laplace+"):
        method = prior.method(name)
        key = prior.cache_key(world, method, SurveyConfig())
        layer = None if method.estimator is None else read_ros_map(BENCHMARK_MAPS / f"{name}.yaml")
        prior._write(
            prior.PriorMap(world.name, method, slam, layer, key, prior.cache_path(world, method, key))
        )
    return world


def _same_maps(a: prior.PriorMap, b) -> bool:
    pairs = [(a.slam, b.slam)] + ([(a.layer, b.layer)] if a.layer is not None else [])
    return all(x.grid == y.grid and x.mode == y.mode and np.array_equal(x.image, y.image) for x, y in pairs)


# ---------------------------------------------------------------------------------------------------------
# The prior maps and their cache


def test_a_prior_map_is_the_benchmarks_map_and_costmap_bit_for_bit(room_maps):
    from uncertnav_env.collision.config import METHODS, BenchmarkConfig
    from uncertnav_env.collision.mapping_run import simulator_scenario

    world, maps = room_maps
    config = BenchmarkConfig(methods=(METHODS["slam"], METHODS["oracle"]))
    scenario = simulator_scenario(world, config, 0, lambda _: None)
    for name in ("slam", "oracle"):
        ours = maps[name]
        assert np.array_equal(ours.slam.image, scenario.maps["slam"].image) and ours.grid == scenario.grid
        if name == "oracle":
            assert np.array_equal(ours.layer.image, scenario.maps["oracle"].image)
        assert np.array_equal(ours.costs(config.costmap), scenario.costs[name])
    assert maps["slam"].layer is None and maps["slam"].path.parent == prior.cache_dir() / prior.FOLDER


def test_the_benchmark_configures_the_survey_with_the_same_fields_and_defaults():
    from uncertnav_env.collision.config import BenchmarkConfig

    ours, theirs = SurveyConfig(), BenchmarkConfig()
    assert all(getattr(theirs, f.name) == getattr(ours, f.name) for f in dataclasses.fields(SurveyConfig))


def test_the_cache_key_covers_the_worlds_content_the_weights_and_the_settings(tmp_path):
    world, config = _room(), SurveyConfig()
    laplace = prior.method("laplace")
    key = prior.cache_key(world, laplace, config)
    assert prior.cache_key(_room(), laplace, config) == key  # another World object of the same content
    renamed = _room(name="same room")
    assert prior.cache_key(renamed, laplace, config) == key  # the name is not content; it names the file
    assert prior.cache_path(renamed, laplace, key).name == f"same_room-laplace-{key[:16]}.npz"
    assert prior.cache_key(_room(pane_end=2.5), laplace, config) != key  # a longer pane
    assert prior.cache_key(world, prior.method("gaussian"), config) != key
    wider = dataclasses.replace(config, costmap=dataclasses.replace(config.costmap, robot_radius=0.2))
    assert prior.cache_key(world, laplace, wider) != key
    shipped = weights_files(["laplace"])[0]
    (tmp_path / "laplace.pt").write_bytes(shipped.read_bytes())
    assert prior.cache_key(world, laplace, dataclasses.replace(config, weights_dir=str(tmp_path))) == key
    (tmp_path / "laplace.pt").write_bytes(shipped.read_bytes() + b"\0")  # other weights, same folder
    assert prior.cache_key(world, laplace, dataclasses.replace(config, weights_dir=str(tmp_path))) != key
    with pytest.raises(FileNotFoundError, match=r"'gaussian\+' map needs the weights file .*gaussian\+\.pt"):
        prior.cache_key(
            world, prior.method("gaussian+"), dataclasses.replace(config, weights_dir=str(tmp_path))
        )


def test_a_cached_map_is_read_and_a_missing_one_rebuilt(room_maps, surveys):
    world, maps = room_maps
    before = len(surveys)
    again = prior.prior_maps(_room(), ["oracle", "slam"])
    assert len(surveys) == before and all(_same_maps(again[k], maps[k]) for k in maps)
    maps["oracle"].path.unlink()
    rebuilt = prior.prior_map(world, "oracle")
    assert len(surveys) == before + 1 and _same_maps(rebuilt, maps["oracle"]) and rebuilt.path.is_file()
    assert not [p for p in rebuilt.path.parent.iterdir() if p.name.endswith(".tmp")]  # atomic writes


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _flip_a_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _other_key(path: Path) -> None:  # a whole file, made for another map
    other = next(p for p in path.parent.iterdir() if p.suffix == ".npz" and p != path)
    path.write_bytes(other.read_bytes())


def _altered_image(path: Path) -> None:  # a readable archive whose image no longer matches its checksum
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["layer"] = arrays["layer"].copy()
    arrays["layer"][0, 0] ^= 1
    np.savez_compressed(path, **arrays)


@pytest.mark.parametrize(
    "damage",
    [_truncate, _flip_a_byte, lambda p: p.write_bytes(b"not a map"), _other_key, _altered_image],
    ids=["truncated", "flipped byte", "garbage", "another key", "altered image"],
)
def test_an_unusable_cache_file_is_rebuilt_never_used(room_maps, surveys, damage):
    world, maps = room_maps
    path = maps["oracle"].path
    damage(path)
    before = len(surveys)
    with pytest.warns(prior.PriorMapCacheWarning, match=f"{path.name}: unusable .*rebuilding it"):
        rebuilt = prior.prior_map(world, "oracle")
    assert len(surveys) == before + 1 and _same_maps(rebuilt, maps["oracle"])
    assert _same_maps(prior.prior_map(world, "oracle"), maps["oracle"]) and len(surveys) == before + 1


_BUILD = """
import hashlib, sys
from uncertnav_env.survey import prior
sys.path.insert(0, {tests!r})
from test_plan_maps import _room
real = prior.survey_world
def counted(*args, **kwargs):
    print("BUILT", flush=True)
    return real(*args, **kwargs)
prior.survey_world = counted
m = prior.prior_map(_room(), "oracle")
print("DIGEST", hashlib.sha256(m.slam.image.tobytes() + m.layer.image.tobytes()).hexdigest(), flush=True)
"""


@pytest.mark.timeout(240)
def test_two_processes_on_a_cold_cache_build_once(tmp_path):
    env = {**os.environ, prior.CACHE_DIR_ENV: str(tmp_path)}
    script = _BUILD.format(tests=str(Path(__file__).parent))
    runs = [
        subprocess.Popen(
            [sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )  # fmt: skip
        for _ in range(2)
    ]
    outs = [r.communicate(timeout=220) for r in runs]
    assert all(r.returncode == 0 for r in runs), [err[-2000:] for _, err in outs]
    lines = [line for out, _ in outs for line in out.splitlines()]
    assert lines.count("BUILT") == 1, outs
    assert len({line for line in lines if line.startswith("DIGEST")}) == 1  # the same map in both
    assert len(list((tmp_path / prior.FOLDER).glob("*.npz"))) == 1


def test_the_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(prior.CACHE_DIR_ENV, str(tmp_path / "mine"))
    assert prior.cache_dir() == tmp_path / "mine"
    monkeypatch.delenv(prior.CACHE_DIR_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert prior.cache_dir() == tmp_path / "xdg" / "uncertnav_env"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative")  # not absolute: ignored, as the XDG spec says
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert prior.cache_dir() == tmp_path / "home" / ".cache" / "uncertnav_env"
    (tmp_path / "file").write_text("a file, not a folder")
    monkeypatch.setenv(prior.CACHE_DIR_ENV, str(tmp_path / "file"))
    with pytest.raises(OSError, match=f"cannot write the cache folder .*file.*set {prior.CACHE_DIR_ENV}"):
        prior.prior_map(_room(pane_end=1.0), "slam")


# ---------------------------------------------------------------------------------------------------------
# The env's waypoints on them


def _glass(world) -> shapely.Geometry:
    return shapely.union_all([shapely.Polygon(s.polygon) for s in world.solids if s.material == "glass"])


def _chain(env: UncertNavEnv, start: np.ndarray) -> np.ndarray:
    """The waypoints from ``start`` to the goal, each the next one's pose."""
    points = [np.asarray(start, dtype=np.float64)]
    for _ in range(3000):
        points.append(env.plan_target(points[-1]))
        if np.array_equal(points[-1], env._goal):
            return np.array(points)
    raise AssertionError("the waypoints never reached the goal")


def test_plans_on_the_laplace_map_go_around_the_glass_the_laser_plans_cross(university):
    """The paper's Fig. 7 on the guided floor preset: the path-following heuristic turns toward the waypoint;
    on the laser's view of the floor (and the SLAM map alone) its plan runs into glass, on the H+ Laplace
    uncertainty map it goes around and reaches the goal."""
    results = {}
    for waypoint_map in ("laser", "slam", "laplace+"):
        env = gym.make(GUIDED, waypoint_map=waypoint_map)
        policy = make_baseline("go_to_goal", env)
        for seed in range(4):
            obs, info = env.reset(seed=seed)
            crosses = shapely.LineString(_chain(env.unwrapped, info["pose"][:2])).intersects(
                _glass(university)
            )
            for _ in range(800):
                obs, _, terminated, truncated, info = env.step(policy(obs))
                if terminated or truncated:
                    break
            results[waypoint_map, seed] = (crosses, info["is_success"], info["collision_material"])
    for seed in range(4):
        assert results["laser", seed] == (True, False, "glass"), results
        assert results["laplace+", seed] == (False, True, ""), results
    assert results["slam", 0] == (True, False, "glass")


def test_the_waypoint_is_the_point_ahead_on_the_navfn_plan(university):
    env = UncertNavEnv("university_floor", task="random", goal_distance=(5.0, 15.0), waypoint=0.5,
                       waypoint_map="laplace+")  # fmt: skip
    plan = env.plan_space
    assert isinstance(plan, tasks.CostmapPlan) and env.plan_space is plan
    assert UncertNavEnv("university_floor", waypoint=1.0, waypoint_map="laplace+").plan_space is plan
    _, info = env.reset(seed=3)
    chain = _chain(env, info["pose"][:2])
    hops = np.hypot(*np.diff(chain, axis=0).T)
    assert env._waypoint_cells == 10 and hops[1:-1].max() <= math.sqrt(2) * 0.5 + 1e-9  # 10 cells of 0.05 m
    field = env._plan_field
    assert (np.diff([field(p) for p in chain[1:]]) < 0).all()  # each waypoint further down navfn's potential
    cells = plan.grid.world_to_cell(chain[1:-1])
    assert not plan._blocked[cells[:, 0], cells[:, 1]].any()  # every waypoint in a cell navfn passes
    g = plan.grid.world_to_cell(env._goal)  # the window's plan is the whole map's
    whole = tasks.GoalField(potential(plan._costs, tuple(g)) * plan._scale, plan.grid.origin, plan.resolution,
                            plan._nearest, env._goal)  # fmt: skip
    assert all(np.array_equal(whole.waypoint(p, 10), env.plan_target(p)) for p in chain[:-1])
    target = env.plan_target(info["pose"])
    assert target.dtype == np.float64 and target.shape == (2,)
    with pytest.raises(RuntimeError, match="reset"):
        UncertNavEnv("teaching_room", waypoint=0.5).plan_target(np.zeros(3))


def test_the_native_vector_env_plans_as_single_envs_do(university):
    n = 3
    venv = gym.make_vec(GUIDED, num_envs=n, vectorization_mode="vector_entry_point", waypoint_map="laplace+")
    singles = [gym.make(GUIDED, waypoint_map="laplace+") for _ in range(n)]
    actions = np.random.default_rng(0).uniform(-1, 1, (25, n, 2)).astype(np.float32)
    obs, _ = venv.reset(seed=11)
    firsts = [env.reset(seed=11 + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs["waypoint"], np.stack([o["waypoint"] for o in firsts]))
    robots = venv.unwrapped.envs
    assert all(r.plan_space is robots[0].plan_space for r in robots)  # one map per world and process
    for a in actions:
        obs, *_ = venv.step(a)
        steps = [env.step(action) for env, action in zip(singles, a, strict=True)]
        np.testing.assert_array_equal(obs["waypoint"], np.stack([o["waypoint"] for o, *_ in steps]))
        if any(terminated or truncated for _, _, terminated, truncated, _ in steps):
            break  # the vector env resets that robot at its next step
    venv.close()


def test_bad_waypoint_maps_fail_at_once_naming_the_option(tmp_path):
    with pytest.raises(
        ValueError, match=r"waypoint_map must be one of 'laser', 'true', 'slam', .*'laplace\+'"
    ):
        UncertNavEnv("teaching_room", waypoint=0.5, waypoint_map="laplace++")
    with pytest.raises(ValueError, match=r"waypoint_map='laplace\+'.*world='procedural'.*'laser' or 'true'"):
        UncertNavEnv("procedural", waypoint=0.5, waypoint_map="laplace+")
    from uncertnav_env.models import WeightsFileError

    with pytest.raises(WeightsFileError, match=r"laplace\+\.pt"):
        UncertNavEnv("teaching_room", waypoint=0.5, waypoint_map="laplace+", weights=tmp_path)
    with pytest.raises(ValueError, match="weights=.*needs a learned uncertainty or waypoint_map"):
        UncertNavEnv("teaching_room", waypoint=0.5, waypoint_map="slam", weights=tmp_path)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_university_floor_maps_built_here_are_the_benchmarks_committed_maps(tmp_path):
    world = load_world("university_floor")
    built = prior.prior_maps(world, ["slam", "laplace+"], folder=tmp_path)
    for name, m in built.items():
        assert np.array_equal(m.slam.image, read_ros_map(BENCHMARK_MAPS / "slam.yaml").image)
        if name != "slam":
            assert np.array_equal(m.layer.image, read_ros_map(BENCHMARK_MAPS / f"{name}.yaml").image)
    assert {p.name.split("-")[1] for p in (tmp_path / prior.FOLDER).glob("*.npz")} == {"slam", "laplace+"}
    with zipfile.ZipFile(built["laplace+"].path) as archive:
        assert sorted(archive.namelist()) == ["layer.npy", "meta.npy", "slam.npy"]
