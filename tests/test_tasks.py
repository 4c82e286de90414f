"""Task presets: random start/goal over reachable free space, curriculum, observation scaling, reward presets
and their terms."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import shapely

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.baselines import make_baseline
from uncertnav_env.envs.tasks import Curriculum, seen_free_space
from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.world.reachability import reachability


def test_random_tasks_lie_in_reachable_free_space_within_the_distance_band():
    env = gym.make("UncertNavRoomTask-v0")
    base = env.unwrapped
    reach = reachability(base.world)
    lo, hi = base.goal_distance_range
    starts = set()
    for seed in range(30):
        _, info = env.reset(seed=seed)
        start, goal = info["pose"], info["goal_xy"]
        assert lo - 1e-9 <= math.dist(start[:2], goal) <= hi + 1e-9
        assert reach.is_reachable(np.array([start[:2], goal])).all()
        assert base.physics.obstacle_near(start[:2], margin=0.09) is None
        starts.add(tuple(np.round(start, 3)))
    assert len(starts) == 30  # a new start every episode
    _, a = env.reset(seed=4)
    _, b = env.reset(seed=4)
    np.testing.assert_array_equal(a["goal_xy"], b["goal_xy"])  # seeded


def test_unit_observations_lie_in_zero_one():
    env = gym.make("UncertNavRoomTask-v0", uncertainty="laplace")
    obs, _ = env.reset(seed=0)
    for key, space in env.observation_space.spaces.items():
        assert space.contains(obs[key]), key
    for key in ("laser", "hallucinated", "uncertainty"):
        assert 0.0 <= obs[key].min() and obs[key].max() <= 1.0
    assert env.observation_space["laser"].high.max() == 1.0
    base = env.unwrapped
    x, _, y_hat, _ = base.last_scan  # the scan in metres stays available
    np.testing.assert_allclose(obs["laser"], x / 10.0, rtol=1e-6)
    np.testing.assert_allclose(obs["goal"][0], min(base._goal_distance, 32.0) / 32.0, rtol=1e-6)


@pytest.mark.parametrize("reward", ["dense", "sparse"])
def test_reward_terms_sum_to_the_reward(reward):
    env = gym.make("UncertNavTeaching-v0", reward=reward, collision="continue")
    env.reset(seed=0)
    progress_seen = False
    for _ in range(60):
        _, r, terminated, truncated, info = env.step(np.array([1.0, 0.1], np.float32))
        terms = info["reward_terms"]
        assert set(terms) == {"progress", "time", "success", "collision"}
        assert r == pytest.approx(sum(terms.values()))
        progress_seen |= terms["progress"] != 0.0
        if info["collision"]:
            assert terms["collision"] == -10.0
        if terminated or truncated:
            break
    assert progress_seen == (reward == "dense")


def test_curriculum_widens_the_band_with_success():
    c = Curriculum(1.0, 5.0, initial=1.0, increment=0.5, window=4, threshold=0.75)
    assert c.band() == (1.0, 2.0)
    for ok in (True, True, False, True):
        c.record(ok)
    assert c.band() == (1.0, 2.5)
    for _ in range(4):
        c.record(False)
    assert c.band() == (1.0, 2.5)
    for _ in range(40):
        c.record(True)
    assert c.band() == (1.0, 5.0)
    env = UncertNavEnv("teaching_room", task="random", goal_distance=(1.0, 6.0), curriculum=True)
    for seed in range(5):
        _, info = env.reset(seed=seed)
        assert math.dist(info["pose"][:2], info["goal_xy"]) <= 2.0 + 1e-9  # the initial band


def test_bad_preset_options_name_the_argument():
    for kwargs, name in [
        ({"task": "maze"}, "task"),
        ({"observation": "pixels"}, "observation"),
        ({"reward": "shaped"}, "reward"),
        ({"goal_distance": (5.0, 1.0)}, "goal_distance"),
        ({"goal_distance": "far"}, "goal_distance"),
        ({"curriculum": "yes"}, "curriculum"),
        ({"max_goal_distance": 0}, "max_goal_distance"),
        ({"waypoint": 0.05}, "waypoint"),
        ({"waypoint": "far"}, "waypoint"),
        ({"waypoint": 1.0, "waypoint_map": "floor plan"}, "waypoint_map"),
    ]:
        with pytest.raises(ValueError, match=name):
            UncertNavEnv("teaching_room", **kwargs)
    with pytest.raises(TypeError, match="unexpected keyword"):
        gym.make("UncertNavRoomTask-v0", magic=1)


def test_geodesic_goal_distance_goes_around_what_blocks_the_straight_line():
    base = UncertNavEnv("teaching_room", task="random", goal_distance=(1.0, 6.0))
    free = base.free_space
    reach = free._reach
    rng = np.random.default_rng(0)
    around = straight = 0
    for _ in range(60):
        start = free.sample_start(rng)[:2]
        goal = free.sample_goal(rng, start, 1.0, 6.0)
        geodesic, line = free.goal_field(goal, start)(start), math.dist(start, goal)
        assert geodesic >= line - 0.1  # never shorter than the straight line (a cell of slack)
        if reach.clear(shapely.LineString([start, goal]).buffer(0.1)):
            assert geodesic <= 1.08 * line + 0.1  # nothing in the way: about the straight line
            straight += 1
        elif geodesic > 1.3 * line:
            around += 1
    assert straight >= 10 and around >= 3  # both kinds of task occur in the room


def test_geodesic_field_is_finite_everywhere_on_a_floor():
    free = UncertNavEnv("university_floor").free_space
    rng = np.random.default_rng(2)
    start = free.sample_start(rng)[:2]
    field = free.goal_field(free.sample_goal(rng, start, 1.0, 2.0), start)
    assert np.isinf(field.field).mean() > 0.5  # a window around start and goal, not the whole floor
    points = free.points[rng.choice(len(free.points), 200)]
    values = np.array([field(p) for p in points])
    rc = free._reach.cell(points)
    outside = np.isinf(field.field[rc[:, 0], rc[:, 1]])
    assert np.all(np.isfinite(values)) and outside.sum() > 100
    assert values[outside].min() >= field.ceiling  # outside the window: beyond every value inside


def test_geodesic_progress_does_not_reward_driving_into_glass():
    env = UncertNavEnv("teaching_room", task="random", goal_distance=(1.0, 6.0), progress="geodesic")
    free = env.free_space
    rng = np.random.default_rng(1)
    for _ in range(500):  # a task whose straight line crosses glass and whose path goes around it
        start = free.sample_start(rng)[:2]
        goal = free.sample_goal(rng, start, 2.0, 6.0)
        if free.goal_field(goal, start)(start) > 1.5 * math.dist(start, goal):
            break
    yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    env.reset(seed=0, options={"start": (*start, yaw), "goal": tuple(goal)})
    euclidean = geodesic = 0.0
    for _ in range(60):  # drive straight at the goal until something stops the robot
        _, _, terminated, _, info = env.step(np.array([1.0, 0.0], np.float32))
        geodesic += info["reward_terms"]["progress"]
        euclidean = math.dist(start, goal) - info["goal_distance"]
        if terminated:
            break
    assert info["collision"]
    assert euclidean > 0.3 and geodesic < 0.5 * euclidean


def _around_glass_task(env: UncertNavEnv) -> tuple[np.ndarray, np.ndarray]:
    """A seeded start and goal of ``env`` whose straight line crosses only what the lidar misses (glass, a
    table top), so the laser-seen floor plans straight through and the true one goes around."""
    free = env.free_space
    seen = seen_free_space(env.world, env.lidar_config.height, env.robot_config)
    rng = np.random.default_rng(1)
    for _ in range(2000):
        start = free.sample_start(rng)[:2]
        goal = free.sample_goal(rng, start, 2.0, 6.0)
        line = math.dist(start, goal)
        if (
            free.goal_field(goal, start)(start) > 1.5 * line
            and seen.goal_field(goal, start)(start) < 1.1 * line
        ):
            return start, goal
    raise AssertionError("no task with glass across the straight line")


def _waypoint_chain(field, start: np.ndarray, cells: int) -> list[tuple[float, float]]:
    chain = [tuple(start)]
    for _ in range(200):
        chain.append(field.waypoint(np.array(chain[-1]), cells))
        if chain[-1] == field.goal:
            return chain
    raise AssertionError("the waypoints never reached the goal")


@pytest.mark.parametrize("cells", [1, 5, 12])
def test_waypoints_lie_ahead_on_the_free_path_and_lead_to_the_goal(cells):
    env = UncertNavEnv("teaching_room", task="random", waypoint=0.5, waypoint_map="true")
    free = env.free_space
    rng = np.random.default_rng(3)
    for _ in range(10):
        start = free.sample_start(rng)[:2]
        goal = free.sample_goal(rng, start, 1.0, 6.0)
        field = free.goal_field(goal, start)
        chain = np.array(_waypoint_chain(field, start, cells))
        hops = np.hypot(*np.diff(chain, axis=0).T)
        reach = 0.1 * cells
        assert hops[:-1].max() <= math.sqrt(2) * reach + 0.08  # never farther than `cells` diagonals
        drops = -np.diff([field(p) for p in chain[1:]])  # path length of each hop, along the field
        assert 0.9 * reach <= drops[:-1].min() and drops[:-1].max() <= 1.8 * reach
        assert free._reach.is_reachable(chain[1:]).all()  # on the free space, never through a solid
        assert math.dist(chain[-1], goal) == 0.0


def test_a_laser_map_waypoint_runs_through_glass_and_a_true_one_goes_around():
    env = UncertNavEnv("teaching_room", task="random", waypoint=0.5)
    start, goal = _around_glass_task(env)
    laser = np.array(_waypoint_chain(env.plan_space.goal_field(goal, start), start, 5))
    true = np.array(_waypoint_chain(env.free_space.goal_field(goal, start), start, 5))
    reachable = env.free_space._reach.is_reachable
    assert not reachable(laser[1:]).all()  # some laser-plan waypoint lies in glass the robot cannot cross
    assert reachable(true[1:]).all()
    assert np.hypot(*np.diff(true, axis=0).T).sum() > 1.3 * np.hypot(*np.diff(laser, axis=0).T).sum()
    seen = env.world.seen_by_laser(env.robot_config.height, env.lidar_config.height)
    hidden = env.world.invisible_solids(env.robot_config.height, env.lidar_config.height)
    assert len(seen.solids) == len(env.world.solids) - len(hidden) and hidden
    assert not set(map(id, seen.solids)) & set(map(id, hidden))


@pytest.mark.parametrize(("waypoint_map", "succeeds"), [("true", True), ("laser", False)])
def test_the_heuristic_follows_the_waypoint(waypoint_map, succeeds):
    env = gym.make("UncertNavTeaching-v0", task="random", waypoint=0.5, waypoint_map=waypoint_map)
    start, goal = _around_glass_task(env.unwrapped)
    yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    obs, _ = env.reset(seed=0, options={"start": (*start, yaw), "goal": tuple(goal)})
    assert env.observation_space.contains(obs)
    policy = make_baseline("go_to_goal", env)
    for _ in range(300):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    assert info["is_success"] is succeeds
    assert info["collision"] is not succeeds  # the laser plan leads it into what the lidar misses


def test_a_procedural_pool_plans_on_each_floor_as_the_lidar_sees_it_once_per_process():
    a, b = (UncertNavEnv("procedural", procedural_floors=3, floor_seed=5, waypoint=0.5) for _ in range(2))
    for seed in range(6):
        a.reset(seed=seed)
        b.reset(seed=seed)
        assert a.world is b.world and a.plan_space is b.plan_space  # one pool, one laser map per floor
        seen = a.world.seen_by_laser(a.robot_config.height, a.lidar_config.height)
        assert len(a.plan_space._reach.reached) and len(seen.solids) < len(a.world.solids)
        assert a.plan_space.points.shape[0] >= a.free_space.points.shape[0]  # fewer solids, more free cells
