"""Policy evaluation: seeded metrics, collision attribution, SPL, output files, bad input; the go-to-goal baseline."""

from __future__ import annotations

import inspect
import json
import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.baselines import GoToGoalPolicy, RandomPolicy
from uncertnav_env.cli.evaluate import main
from uncertnav_env.cli.evaluation_options import parse_env_kwargs
from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.evaluation import evaluate, shortest_path_length

SHORT = {"max_episode_steps": 60}

EMPTY_ROOM = """\
format: uncertnav-world
version: 1
name: empty_room
start: {xy: [1.0, 1.0], yaw_deg: 0}
goals:
  - {name: east, xy: [3.0, 1.0]}
  - {name: north, xy: [1.0, 3.0]}
obstacles:
  - {kind: wall, points: [[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]], thickness: 0.1}
"""


def test_go_to_goal_on_teaching_room_hits_the_glass_and_the_table():
    """Behaviour: from the fixed start the straight line to every goal crosses the glass partition or the table,
    which the heuristic cannot see; the metrics attribute each collision to that part."""
    result = evaluate("go_to_goal", "UncertNavTeaching-v0", episodes=6, seed=0, env_kwargs=SHORT)
    s = result.summary()
    n = s["episodes"]
    assert n == 6
    assert s["success"]["count"] + s["collision"]["count"] + s["timeout"]["count"] == n
    assert s["collision"]["count"] >= 4
    assert set(s["collision_by_obstacle"]) <= {"glass pane", "wood top"}
    assert sum(r["count"] for r in s["collision_by_material"].values()) == s["collision"]["count"]
    lo, hi = s["collision"]["ci95"]
    assert lo <= s["collision"]["rate"] <= hi
    for e in result.episodes:
        assert (e.collision_material == "") == (not e.collision)
        assert (e.collision_obstacle == -1) == (not e.collision)
        assert e.spl == 0.0 and e.cost >= 1.0 * e.collision
        assert e.shortest_path >= math.dist(e.start[:2], e.goal) - 1e-9


def test_same_seed_same_json_and_files(tmp_path):
    kwargs = dict(episodes=3, seed=5, env_kwargs=SHORT)
    a = evaluate("random", "UncertNavTeaching-v0", **kwargs).write(tmp_path / "a.json")
    b = evaluate("random", "UncertNavTeaching-v0", **kwargs).write(tmp_path / "b")
    assert a["json"].read_bytes() == b["json"].read_bytes()
    assert a["csv"].read_text() == b["csv"].read_text()
    data = json.loads(a["json"].read_text())
    assert data["format"] == "uncertnav-evaluation" and len(data["episodes"]) == 3
    assert [e["seed"] for e in data["episodes"]] == [5, 6, 7]
    rows = a["csv"].read_text().splitlines()
    assert rows[0] == "metric,value,ci95_low,ci95_high" and any(r.startswith("success,") for r in rows)
    assert len(a["episodes_csv"].read_text().splitlines()) == 4
    other = evaluate("random", "UncertNavTeaching-v0", episodes=3, seed=6, env_kwargs=SHORT).to_dict()
    assert list(other["episodes"][0]["goal"]) == data["episodes"][1]["goal"]  # episode i resets with seed + i


def test_spl_and_success_in_an_empty_room(tmp_path):
    world = tmp_path / "empty.yaml"
    world.write_text(EMPTY_ROOM)
    result = evaluate("go_to_goal", "UncertNavTeaching-v0", world=str(world), episodes=4, env_kwargs=SHORT)
    s = result.summary()
    assert s["success"]["rate"] == 1.0 and s["collision"]["count"] == 0
    assert s["spl_straight_line_fallbacks"] == 0
    for e in result.episodes:
        assert e.shortest_path == pytest.approx(2.0, abs=0.15)  # straight across the empty room
        assert 0.9 <= e.spl <= 1.0


def test_shortest_path_goes_around_the_glass():
    env = gym.make("UncertNavTeaching-v0")
    env.reset(seed=0)
    length, planned = shortest_path_length(env.unwrapped, np.array([1.5, 1.5]), np.array([8.5, 1.5]))
    assert planned and length > 2 * math.hypot(3.5, 3.5)  # around the end of the partition x = 5, y < 5


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="env_id: unknown environment id 'UncertNavTeach-v0'.*did you mean"):
        evaluate("go_to_goal", "UncertNavTeach-v0")
    with pytest.raises(ValueError, match="env_kwargs: unknown option.*'uncertainy'"):
        evaluate("go_to_goal", "UncertNavTeaching-v0", env_kwargs={"uncertainy": "laplace"})
    with pytest.raises(ValueError, match=r"policy: returned an action of shape \(3,\)"):
        evaluate(lambda obs: np.zeros(3), "UncertNavTeaching-v0", episodes=1, env_kwargs=SHORT)
    with pytest.raises(ValueError, match="policy: unknown baseline"):
        evaluate("straight", "UncertNavTeaching-v0", episodes=1)
    with pytest.raises(ValueError, match="episodes"):
        evaluate("go_to_goal", "UncertNavTeaching-v0", episodes=0)
    with pytest.raises(ValueError, match="--env-kwarg: expected KEY=VALUE"):
        parse_env_kwargs(["uncertainty"])
    assert parse_env_kwargs(["goal_distance=[1, 4]", "curriculum=true"]) == {
        "goal_distance": [1, 4],
        "curriculum": True,
    }


class _Model:
    """An SB3-style model trained on other spaces."""

    observation_space = gym.spaces.Dict({"laser": gym.spaces.Box(0, 1, (4,))})
    action_space = gym.spaces.Box(-1, 1, (2,))

    def predict(self, obs, deterministic=True):
        return np.zeros(2, np.float32), None


def test_model_with_other_spaces_is_refused():
    with pytest.raises(ValueError, match="policy: the model's observation_space"):
        evaluate(_Model(), "UncertNavTeaching-v0", episodes=1)


def test_go_to_goal_undoes_unit_observations():
    if "observation" not in inspect.signature(UncertNavEnv).parameters:
        pytest.skip("the env has no observation option")
    raw, unit = gym.make("UncertNavTeaching-v0"), gym.make("UncertNavTeaching-v0", observation="unit")
    p_raw, p_unit = GoToGoalPolicy.from_env(raw), GoToGoalPolicy.from_env(unit)
    (o_raw, _), (o_unit, _) = raw.reset(seed=3), unit.reset(seed=3)
    for _ in range(5):
        a_raw, a_unit = p_raw(o_raw), p_unit(o_unit)
        np.testing.assert_allclose(a_raw, a_unit, atol=1e-5)
        o_raw = raw.step(a_raw)[0]
        o_unit = unit.step(a_unit)[0]


def test_go_to_goal_actions_in_velocity_units():
    env = gym.make("UncertNavTeaching-v0", action="velocity")
    policy = GoToGoalPolicy.from_env(env)
    a = policy({"goal": np.array([3.0, 0.0], np.float32)})
    np.testing.assert_allclose(a, [env.action_space.high[0], 0.0])
    assert policy({"goal": np.array([3.0, 2.0], np.float32)})[0] == 0.0  # turn in place first
    assert env.action_space.contains(RandomPolicy.from_env(env)(None))


def test_command_line(tmp_path, capsys):
    assert (
        main(["--episodes", "2", "--env-kwarg", "max_episode_steps=30", "--out", str(tmp_path / "ev")]) == 0
    )
    assert "go_to_goal on UncertNavTeaching-v0" in capsys.readouterr().out
    assert (tmp_path / "ev.json").is_file() and (tmp_path / "ev_episodes.csv").is_file()
    with pytest.raises(SystemExit):
        main(["--env-kwarg", "colision=continue"])
    assert "env_kwargs: unknown option" in capsys.readouterr().err


def test_module_runs_standalone(monkeypatch):
    """``python -m uncertnav_env.cli.evaluate --help`` exits 0 and prints the parser's help, which lists every
    option of the parser and every baseline policy."""
    from uncertnav_env.baselines import BASELINES
    from uncertnav_env.cli.evaluate import _parser

    monkeypatch.setenv("COLUMNS", "100")  # the same wrapping here and in the subprocess
    out = subprocess.run(
        [sys.executable, "-m", "uncertnav_env.cli.evaluate", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    parser = _parser()
    assert out.returncode == 0 and out.stdout == parser.format_help(), out.stderr
    listed = [s for a in parser._actions for s in a.option_strings] + sorted(BASELINES)
    assert [s for s in listed if s not in out.stdout] == []
    assert {"--policy", "--env", "--world", "--env-kwarg", "--episodes", "--seed", "--out"} <= set(listed)


def test_the_former_module_command_says_where_it_went():
    """``python -m uncertnav_env.evaluation`` (the command before ``uncertnav-evaluate``) fails and names it."""
    out = subprocess.run(
        [sys.executable, "-m", "uncertnav_env.evaluation", "--policy", "random"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 1 and "uncertnav-evaluate" in out.stderr and out.stdout == ""
