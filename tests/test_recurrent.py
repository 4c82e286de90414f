"""The memory baseline, sb3-contrib's RecurrentPPO (``--algo recurrent-ppo``), over a tiny real seed group
trained through the command line: its hyper-parameters, checkpoints and ``--resume``, evaluations that carry the
LSTM state through an episode and reset it at every episode start (during training too), the report of the
group, packaging as a pretrained policy, and the error without sb3-contrib."""

from __future__ import annotations

import json
import re
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from uncertnav_env import policies  # noqa: E402
from uncertnav_env.cli.rl import main  # noqa: E402
from uncertnav_env.evaluation import evaluate_env, is_recurrent, to_jsonable  # noqa: E402
from uncertnav_env.rl.checkpoints import TrainedPolicy, load_policy  # noqa: E402
from uncertnav_env.rl.config import PPOParams, RecurrentPPOParams, TrainConfig  # noqa: E402
from uncertnav_env.rl.envs import make_evaluation_env  # noqa: E402
from uncertnav_env.rl.run_evaluation import evaluate_run  # noqa: E402
from uncertnav_env.rl.training import train  # noqa: E402

pytestmark = pytest.mark.timeout(240)
TRAIN = [
    "train", "--algo", "recurrent-ppo", "--steps", "128", "--n-envs", "2", "--eval-every", "64",
    "--checkpoint-every", "64", "--eval-episodes", "3", "--env-kwarg", "max_episode_steps=20", "--no-tensorboard",
    "--no-progress", "--hp", "n_steps=32", "--hp", "batch_size=32", "--hp", "n_epochs=1", "--hp", "net_arch=[16]",
    "--hp", "lstm_hidden_size=16",
]  # fmt: skip
"""A tiny RecurrentPPO run on the teaching preset (128 env steps, an LSTM of 16 units)."""


@pytest.fixture(scope="module")
def group(tmp_path_factory) -> Path:
    """A seed group of two tiny RecurrentPPO runs (seeds 0 and 1), trained by ``uncertnav-rl train --seeds``."""
    out = tmp_path_factory.mktemp("recurrent") / "group"
    assert main([*TRAIN, "--seeds", "0-1", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def run(group) -> Path:
    return group / "seed_0"


def _code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def _episode(policy, env, seed: int, *, carry: bool = True, state=None) -> tuple[int, float, list, tuple]:
    """``(steps, return, actions, last state)`` of the episode of ``seed`` stepped by hand: each ``predict``'s
    state goes into the next (``carry``; else every step starts from zero), ``episode_start`` on the first step
    only; ``state``: the state the episode starts from (None: zero)."""
    obs, _ = env.reset(seed=seed)
    start, steps, ret, actions, done = np.array([state is None]), 0, 0.0, [], False
    while not done:
        action, state = policy.predict(
            obs, state=state if carry else None, episode_start=start, deterministic=True
        )
        start = np.array([not carry])
        obs, reward, terminated, truncated, _ = env.step(action)
        steps, ret, done = steps + 1, ret + float(reward), terminated or truncated
        actions.append(action)
    return steps, ret, actions, state


def test_the_command_line_trains_a_recurrent_seed_group(group, run):
    config = TrainConfig.from_dict(json.loads((run / "config.json").read_text()))
    assert config.algo == "recurrent-ppo" and config.seed == 0
    assert isinstance(config.params(), RecurrentPPOParams) and config.params().lstm_hidden_size == 16
    policy = load_policy(run)
    assert type(policy.model).__name__ == "RecurrentPPO" and policy.recurrent
    lstm = policy.model.policy.lstm_actor
    assert (lstm.hidden_size, lstm.num_layers) == (16, 1)
    assert policy.vec_normalize.norm_reward  # on-policy: rewards normalised as PPO's
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
        "latest.json",
        "step_000000064",
        "step_000000128",
    ]
    for seed in (0, 1):
        result = json.loads((group / f"seed_{seed}" / "train.json").read_text())
        assert result["steps"] == 128 and result["config"]["seed"] == seed and result["env_steps_per_s"] > 0
    # PPO's keyword arguments stay what they were; the LSTM's go to the policy
    assert PPOParams().sb3_kwargs()["policy_kwargs"] == {"net_arch": [64, 64]}
    kwargs = RecurrentPPOParams().sb3_kwargs()
    assert kwargs["policy_kwargs"] == {"net_arch": [64, 64], "lstm_hidden_size": 64, "n_lstm_layers": 1}
    assert "lstm_hidden_size" not in kwargs and kwargs["n_steps"] == PPOParams().n_steps


def test_bad_recurrent_hyperparameters_name_the_option(tmp_path, capsys):
    assert _code([*TRAIN, "--hp", "n_lstm_layers=0", "--out", str(tmp_path / "a")]) == 2
    assert (
        "uncertnav-rl: error: --hp n_lstm_layers=0: expected an integer >= 1, got 0"
        in capsys.readouterr().err
    )
    with pytest.raises(ValueError, match="unknown ppo hyper-parameter.*'lstm_hidden_size'"):
        TrainConfig(hyperparameters={"lstm_hidden_size": 8})
    assert not (tmp_path / "a").exists()


def test_evaluation_carries_the_state_through_each_episode(run):
    policy = load_policy(run)
    config = TrainConfig.from_dict(json.loads((run / "config.json").read_text()))
    env, _ = make_evaluation_env(config)
    result = evaluate_env(policy, env, episodes=3, seed=500)
    # the bare RecurrentPPO (no observation normalisation in this run) evaluates the same
    raw = evaluate_env(policy.model, env, episodes=3, seed=500)
    for i, record in enumerate(result.episodes):
        steps, ret, _, _ = _episode(policy, env, 500 + i)
        assert (record.steps, record.episode_return) == (steps, ret)
        assert raw.episodes[i] == record
    stateless = [_episode(policy, env, 500 + i, carry=False)[1] for i in range(3)]
    assert stateless != [r.episode_return for r in result.episodes]  # the state matters to this policy
    # the policy as a callable carries its state too, until reset()
    _, _, actions, _ = _episode(policy, env, 500)
    obs, _ = env.reset(seed=500)
    for _ in range(2):
        policy.reset()
        assert np.array_equal(policy(obs), actions[0])
    env.close()


def test_each_episode_starts_from_a_fresh_state(run):
    policy = load_policy(run)
    config = TrainConfig.from_dict(json.loads((run / "config.json").read_text()))
    env, _ = make_evaluation_env(config)
    together = evaluate_env(policy, env, episodes=3, seed=700)
    for k in range(3):
        (alone,) = evaluate_env(policy, env, episodes=1, seed=700 + k).episodes
        assert alone == replace(together.episodes[k], episode=0)
    # what a missing reset would do: episode 1 started from episode 0's last state runs otherwise
    last = _episode(policy, env, 700)[3]
    assert _episode(policy, env, 701, state=last)[1] != together.episodes[1].episode_return
    from stable_baselines3 import PPO

    plain = PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, device="cpu")
    assert not is_recurrent(plain) and not TrainedPolicy(plain).recurrent and not is_recurrent(print)
    env.close()


def test_training_evaluations_equal_those_of_the_checkpoints(run):
    for name, checkpoint in (("step_000000064", "step_000000064"), ("final", "step_000000128")):
        saved = json.loads((run / "eval" / f"{name}.json").read_text())["episodes"]
        again = evaluate_run(run / "checkpoints" / checkpoint, episodes=3)
        assert to_jsonable(again.to_dict()["episodes"]) == saved, name


def test_resume_continues_a_recurrent_run(run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(run, out)
    shutil.rmtree(out / "checkpoints" / "step_000000128")  # as if interrupted after the first checkpoint
    (out / "checkpoints" / "latest.json").write_text('{"checkpoint": "step_000000064", "step": 64}')
    assert main(["train", "--resume", "--out", str(out), "--no-progress"]) == 0
    result = json.loads((out / "train.json").read_text())
    assert result["steps"] == 128 and result["steps_this_session"] == 64
    assert type(load_policy(out).model).__name__ == "RecurrentPPO"
    assert [e["step"] for e in json.loads((out / "evaluations.json").read_text())] == [64, 128]


def test_report_reads_a_recurrent_seed_group(group, tmp_path):
    rep = tmp_path / "rep"
    args = ["report", str(group), "--out", str(rep), "--reps", "2000", "--episodes", "3", "--seed", "10000"]
    assert main([*args, "--no-baselines"]) == 0  # re-evaluated: the runs' final tasks once more
    (entry,) = json.loads((rep / "report.json").read_text())["groups"]
    assert entry["label"].startswith("recurrent-ppo on UncertNavTeaching-v0")
    assert [r["seed"] for r in entry["policy"]["runs"]] == [0, 1]
    finals = [
        json.loads((group / f"seed_{s}" / "train.json").read_text())["final_evaluation"] for s in (0, 1)
    ]
    assert entry["policy"]["metrics"]["spl"]["per_run"] == [f["spl"]["mean"] for f in finals]


def test_a_recurrent_run_packages_as_a_pretrained_policy(run, tmp_path):
    policies.package_run(run, "memory", description="a tiny RecurrentPPO run", into=tmp_path)
    policy = policies.load("memory", tmp_path)
    assert policy.recurrent and type(policy.model).__name__ == "RecurrentPPO"
    again = policy.evaluate(episodes=3)  # the run's eval_seed: the tasks of its final evaluation
    assert (
        to_jsonable(again.to_dict()["episodes"])
        == json.loads((run / "eval" / "final.json").read_text())["episodes"]
    )


def test_without_sb3_contrib_the_error_says_what_to_install(run, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "sb3_contrib", None)  # import sb3_contrib now fails
    message = "algo 'recurrent-ppo': needs sb3-contrib, which is not installed (pip install -e \".[rl]\")"
    assert _code([*TRAIN, "--out", str(tmp_path / "new")]) == 2
    assert f"uncertnav-rl: error: {message}" in capsys.readouterr().err
    assert not (tmp_path / "new").exists() or not any((tmp_path / "new").iterdir())
    with pytest.raises(ValueError, match=re.escape(message)):
        train(TrainConfig(algo="recurrent-ppo"), tmp_path / "api", progress=False)
    assert not (tmp_path / "api").exists() or not any((tmp_path / "api").iterdir())
    assert _code(["eval", str(run), "--episodes", "1"]) == 2  # loading it: no "damaged file"
    err = capsys.readouterr().err
    assert message in err and "not a readable" not in err


def test_a_seed_group_without_sb3_contrib_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "sb3_contrib", None)
    argv = ["train", "--algo", "recurrent-ppo", "--env", "UncertNavRoomTask-v0", "--seeds", "0-1"]
    assert _code([*argv, "--out", str(tmp_path / "group")]) == 2
    assert "needs sb3-contrib" in capsys.readouterr().err
    assert not (tmp_path / "group").exists() or not any((tmp_path / "group").iterdir())
