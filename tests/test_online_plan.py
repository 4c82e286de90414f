"""The env's ``waypoint_map="online:<estimator>"``: the waypoint planned on the robot's own maps, built from its
scans during the episode (:class:`uncertnav_env.envs.tasks.OnlinePlan`,
:class:`uncertnav_env.survey.online.OnlineMap`). Its costmap is the benchmark's costmap of the same scans; the
plan goes around the glass pane of ``teaching_room`` that the laser plan runs into; the map grows with the
scans; the plan is rebuilt every K steps and its window grows when the goal is out of its reach; the native
vector env, deep copies, pickles and spawned workers give the single env's waypoints; bad options fail at
once, naming the option."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
import shapely

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.baselines import make_baseline
from uncertnav_env.envs.tasks import OnlinePlan
from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.models import load_estimator
from uncertnav_env.sensing.lidar import Lidar
from uncertnav_env.survey.mapping_run import SurveyConfig, layered_costs, method_map, slam_map
from uncertnav_env.survey.methods import METHODS
from uncertnav_env.survey.online import OnlineMap
from uncertnav_env.world.fileformat import world_from_dict

ROOM = "UncertNavRoomTask-v0"
ONLINE = {"waypoint": 0.5, "waypoint_map": "online:laplace+"}


def _walled():
    """A 16 x 8 m floor split at y = 4 by a wall from the west wall to x = 13 m."""
    outer = {"kind": "wall", "points": [[0, 0], [16, 0], [16, 8], [0, 8], [0, 0]], "thickness": 0.1}
    split = {"kind": "wall", "points": [[0.05, 4], [13, 4]], "thickness": 0.1}
    goals = [{"name": "south", "xy": [2.0, 2.0]}, {"name": "north", "xy": [2.0, 6.0]}]
    data = {"format": "uncertnav-world", "version": 1, "name": "walled", "start": {"xy": [2.0, 2.0]}}
    return world_from_dict({**data, "obstacles": [outer, split], "goals": goals})


def _still(env, steps: int):
    """``steps`` steps standing still; the last info."""
    for _ in range(steps):
        *_, info = env.step(np.zeros(2, np.float32))
    return info


def test_the_online_costmap_is_the_benchmarks_costmap_of_the_same_scans():
    """Scan by scan, the layered costmap is the one the benchmark builds from the same scans (its SLAM map on
    these beams, its Algorithm-1 map, :func:`layered_costs`), bit for bit."""
    env = UncertNavEnv("teaching_room")
    lidar = Lidar(env.world, env.lidar_config, env.robot_config.height)
    poses = np.array([[2.0 + 0.3 * k, 2.0 + 0.1 * k, 0.4 * k] for k in range(8)])
    x, y = lidar.scan(poses, np.random.default_rng(0))
    y_hat, u_hat = load_estimator("laplace+", backend="torch").predict(x)
    config = SurveyConfig()
    grid = GridSpec((-1.0, -1.0), 0.05, (180, 220))
    online = OnlineMap(METHODS["laplace+"], lidar.beam_angles, 10.0, config)
    online.reset(grid)
    for k in range(len(poses)):
        online.integrate(poses[k], x[k], y_hat[k], u_hat[k])
    slam = slam_map(poses, lidar.beam_angles, x, 10.0, grid, config)
    layer = method_map(METHODS["laplace+"], poses, lidar.beam_angles, x, y, 10.0, grid, config)
    np.testing.assert_array_equal(online.costs(), layered_costs(slam, layer, config.costmap))


def test_a_resized_map_keeps_the_cells_both_windows_share():
    online = OnlineMap(METHODS["laplace+"], np.linspace(-2, 2, 8), 10.0)
    online.reset(GridSpec((0.0, 0.0), 0.05, (40, 60)))
    online.laser.log_odds[:] = np.arange(40 * 60).reshape(40, 60)
    online.uncertainty.log_odds[:] = -online.laser.log_odds
    online.resize(GridSpec((-0.5, 1.0), 0.05, (40, 100)))  # 10 columns to the west, 20 rows to the north
    assert online.grid.shape == (40, 100)
    np.testing.assert_array_equal(
        online.laser.log_odds[:20, 10:70], np.arange(20 * 60, 40 * 60).reshape(20, 60)
    )
    assert not online.laser.log_odds[20:].any() and not online.laser.log_odds[:, :10].any()
    np.testing.assert_array_equal(online.uncertainty.log_odds, -online.laser.log_odds)
    with pytest.raises(ValueError, match="resolution 0.1"):
        online.resize(GridSpec((0.0, 0.0), 0.1, (10, 10)))
    with pytest.raises(ValueError, match="'slam' has no estimator"):
        OnlineMap(METHODS["slam"], np.zeros(3), 10.0)


def test_the_online_plan_goes_around_the_glass_the_laser_plan_runs_into():
    """In ``teaching_room`` the go-to-goal heuristic follows the waypoint from west of the glass pane to the
    east. The laser plan runs through the pane, and so does the robot's first plan on its H+ Laplace map (one
    scan); as the scans come in, that plan goes around the pane's north end, and the robot reaches the goal."""
    pane = shapely.LineString([(5.0, 0.1), (5.0, 5.0)])
    results = {}
    for waypoint_map in ("laser", "online:laplace+"):
        env = UncertNavEnv("teaching_room", waypoint=0.5, waypoint_map=waypoint_map, uncertainty="laplace+")
        policy = make_baseline("go_to_goal", env)
        obs, info = env.reset(seed=0, options={"start": (1.0, 2.0, 0.0), "goal": (8.5, 1.5)})
        first = shapely.LineString(_chain(env, (1.0, 2.0))).intersects(pane)
        path = [info["pose"][:2]]
        for _ in range(300):
            obs, _, terminated, _, info = env.step(policy(obs))
            path.append(info["pose"][:2])
            if terminated:
                break
        around = max(p[1] for p in path) > 5.0
        results[waypoint_map] = (first, info["is_success"], info["collision_material"], around)
    assert results == {"laser": (True, False, "glass", False), "online:laplace+": (True, True, "", True)}


def test_the_map_grows_with_the_scans():
    """Turning on the spot, the robot's laser layer sees more cells and Algorithm 1 touches more, scan by scan;
    the window holds more cells than it has seen."""
    env = UncertNavEnv("teaching_room", **ONLINE)
    env.reset(seed=0, options={"start": (2.5, 2.0, 0.0), "goal": (7.5, 2.0)})
    plan = env.plan_space
    assert isinstance(plan, OnlinePlan) and plan.scans == 1 and plan.replans == 1
    seen, touched = [], []
    for _ in range(3):
        seen.append(int((plan.map.laser.observations > 0).sum()))
        touched.append(int((plan.map.uncertainty.log_odds != 0).sum()))
        for _ in range(5):
            env.step(np.array([0.0, 1.0], np.float32))
    assert np.diff(seen).min() > 0 and np.diff(touched).min() > 0, (seen, touched)
    assert 0 < seen[-1] < plan.map.laser.observations.size


def _chain(env, start) -> np.ndarray:
    """The waypoints from ``start`` [m] to the goal, each read from the previous one."""
    points = [np.asarray(start, dtype=np.float64)]
    for _ in range(3000):
        points.append(env.plan_target(points[-1]))
        if np.array_equal(points[-1], env._goal):
            return np.array(points)
    raise AssertionError("the waypoints never reached the goal")


def test_the_plan_is_rebuilt_every_k_steps_and_read_between():
    env = UncertNavEnv("teaching_room", online_replan_every=4, **ONLINE)
    with pytest.raises(RuntimeError, match="reset"):
        env.plan_target(np.zeros(3))
    env.reset(seed=1, options={"start": (2.0, 2.0, 0.0), "goal": (3.5, 6.5)})
    plan = env.plan_space
    fields = [plan.field]
    for step in range(1, 13):
        env.step(np.array([0.3, 0.2], np.float32))
        assert plan.scans == step + 1 and plan.replans == step // 4 + 1
        fields.append(plan.field)
    changed = [a is not b for a, b in zip(fields, fields[1:], strict=False)]
    assert changed == [k % 4 == 3 for k in range(12)]  # new plans at scans 4, 8, 12
    pose = env.physics.pose
    assert np.array_equal(env.plan_target(pose), np.array(plan.field.waypoint(pose, 10)))
    env.reset(seed=1)  # a new episode: empty maps, planned from its first scan
    assert plan.scans == 1 and plan.replans == 1 and plan.field is not fields[-1]


def test_the_window_grows_until_the_goal_is_in_reach():
    """Start and goal 2 m on either side of a wall, which the laser layer holds whole within the window around
    them (3 m of margin): no way there, so the replan grows the window (to 6 m of margin), keeping the wall,
    until the plan reaches the robot, through the unseen space beyond the wall's known part."""
    env = UncertNavEnv(_walled(), **ONLINE)
    env.reset(seed=0, options={"start": (6.0, 2.0, np.pi / 2), "goal": (6.0, 6.0)})
    plan = env.plan_space
    first = plan.map.grid
    wall = slice(*first.world_to_cell(np.array([[0.0, 3.9], [0.0, 4.1]]))[:, 0])
    plan.map.laser.log_odds[wall] = 5.0  # the wall seen, end to end of the window
    plan.map.laser.observations[wall] = 1
    plan._replan(np.array([6.0, 2.0]))
    grid = plan.map.grid
    assert grid.bounds[0] < first.bounds[0] and grid.bounds[2] > first.bounds[2]
    shift = np.array(first.origin) - np.array(grid.origin)
    c0, r0 = np.rint(shift / 0.05).astype(int)
    assert (plan.map.laser.log_odds[r0 + wall.start : r0 + wall.stop, c0 : c0 + first.shape[1]] == 5.0).all()
    field = plan.field.field
    assert not np.isfinite(field[r0 + wall.start : r0 + wall.stop, c0 : c0 + first.shape[1]]).any()
    robot = grid.world_to_cell(np.array([6.0, 2.0]))
    assert np.isfinite(field[robot[0], robot[1]])  # reached beyond the known wall
    _chain(env, (6.0, 2.0))  # the waypoints lead to the goal


def test_the_native_vector_env_equals_sync_vector_env():
    """The waypoint channel, with the plan's own estimator and with the channels' (the same estimator), over
    resets (next-step autoreset) and replans every 3 steps."""
    n = 3
    actions = np.random.default_rng(0).uniform([0.5, -1], [1, 1], (40, n, 2)).astype(np.float32)
    for uncertainty in (None, "laplace+"):
        kwargs = {**ONLINE, "uncertainty": uncertainty, "online_replan_every": 3}
        native = gym.make_vec(ROOM, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
        sync = gym.make_vec(ROOM, num_envs=n, vectorization_mode="sync", **kwargs)
        a, _ = native.reset(seed=7)
        b, _ = sync.reset(seed=7)
        np.testing.assert_array_equal(a["waypoint"], b["waypoint"])
        ends = 0
        for act in actions:
            a, _, terminated, truncated, _ = native.step(act)
            b, *_ = sync.step(act)
            np.testing.assert_array_equal(a["waypoint"], b["waypoint"])
            ends += int((terminated | truncated).sum())
        assert ends > 0  # a robot was reset on the way
        native.close()
        sync.close()


def test_a_deep_copy_and_a_pickle_continue_the_plan():
    env = gym.make(ROOM, **ONLINE)
    env.reset(seed=3)
    _still(env, 7)
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    rng = np.random.default_rng(1)
    for _ in range(15):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        obs = env.step(action)[0]
        for other in copies:
            np.testing.assert_array_equal(other.step(action)[0]["waypoint"], obs["waypoint"])


@pytest.mark.timeout(300)
def test_spawned_workers_plan_as_the_single_env():
    kwargs = {**ONLINE, "online_replan_every": 2}
    workers = gym.make_vec(
        f"uncertnav_env:{ROOM}", num_envs=2, vectorization_mode="async", vector_kwargs={"context": "spawn"},
        **kwargs,
    )  # fmt: skip
    singles = [gym.make(ROOM, **kwargs) for _ in range(2)]
    obs, _ = workers.reset(seed=4)
    expected = [env.reset(seed=4 + i)[0]["waypoint"] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs["waypoint"], np.stack(expected))
    for act in np.random.default_rng(2).uniform(-1, 1, (6, 2, 2)).astype(np.float32):
        obs, *_ = workers.step(act)
        expected = [env.step(a)[0]["waypoint"] for env, a in zip(singles, act, strict=True)]
        np.testing.assert_array_equal(obs["waypoint"], np.stack(expected))
    workers.close()


def test_procedural_floors_take_online_plans():
    env = gym.make("UncertNavProceduralRoomTask-v0", **ONLINE)
    obs, _ = env.reset(seed=0)
    for _ in range(12):
        obs, *_ = env.step(np.array([0.5, 0.3], np.float32))
    assert env.observation_space.contains(obs) and env.unwrapped.plan_space.replans == 2


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"waypoint_map": "online:slam"}, r"waypoint_map='online:slam': unknown estimator 'slam' after 'online:' \(choices: 'online:mc_dropout', 'online:gaussian', 'online:laplace', 'online:gaussian\+', 'online:laplace\+'\)"),
        ({"waypoint_map": "online:"}, r"unknown estimator '' after 'online:'"),
        ({"waypoint_map": "online:oracle"}, r"unknown estimator 'oracle'"),
        ({"waypoint_map": "online:hallucinated"}, r"unknown estimator 'hallucinated'"),
        ({"waypoint_map": "onlin:laplace+"}, r"waypoint_map must be one of 'laser', 'true', .*'online:laplace\+', got 'onlin:laplace\+'"),
        ({"waypoint_map": 3}, r"waypoint_map must be one of .* got 3"),
        ({"online_replan_every": 0}, r"online_replan_every must be an integer >= 1 \(steps\), got 0"),
        ({"online_replan_every": 2.5}, r"online_replan_every must be an integer >= 1 \(steps\), got 2.5"),
        ({"online_replan_every": True}, r"online_replan_every must be an integer >= 1 \(steps\), got True"),
        ({"online_alpha": 0.0}, r"online_alpha must be a number in \(0, 1\], got 0.0"),
        ({"online_alpha": 1.5}, r"online_alpha must be a number in \(0, 1\], got 1.5"),
        ({"online_alpha": "0.1"}, r"online_alpha must be a number in \(0, 1\], got '0.1'"),
    ],
)  # fmt: skip
def test_bad_online_options_fail_at_once_naming_the_option(kwargs, message):
    with pytest.raises(ValueError, match=message):
        UncertNavEnv("teaching_room", **{**ONLINE, **kwargs})


def test_bad_online_weights_fail_at_once(tmp_path):
    from uncertnav_env.models import WeightsFileError

    with pytest.raises(WeightsFileError, match=r"laplace\+\.pt"):
        UncertNavEnv("teaching_room", weights=tmp_path, **ONLINE)
