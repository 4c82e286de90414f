"""``uncertnav-rl train --algo rllib-ppo``: RLlib PPO (new API stack, FlattenObservations connector) on the shared
local Ray of conftest.py. A tiny run writes an SB3-like run folder whose checkpoint evaluates as its final
evaluation did, resumes to the same budget, and refuses bad options before anything is written; env runners over
the native vector env sample what they sample over gymnasium's SyncVectorEnv; a slow test trains on the room
preset and checks that the policy improves. RLlib 2.60 needs gymnasium 1.2.2: .ci/rllib_check runs this file in
a venv of its own (.ci/constraints-rllib.txt); elsewhere only the test that the command names the missing extra
runs."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
from test_rl_seeds import _code

from uncertnav_env.cli.rl import main
from uncertnav_env.evaluation import evaluate
from uncertnav_env.rl.rllib import (
    RLlibConfig,
    algorithm_config,
    load_rllib_policy,
    rllib_available,
    train_rllib,
)

HERE = rllib_available()
needs_rllib = pytest.mark.skipif(not HERE, reason="RLlib is not installed: .ci/rllib_check runs these tests (pip "
                                 'install -c .ci/constraints-rllib.txt -e ".[test,rllib]")')  # fmt: skip
pytestmark = pytest.mark.timeout(300)
TINY = [
    "--algo", "rllib-ppo", "--env", "UncertNavRoomTask-v0", "--steps", "512", "--n-envs", "4",
    "--eval-every", "256", "--checkpoint-every", "256", "--eval-episodes", "2",
    "--env-kwarg", "max_episode_steps=20", "--hp", "train_batch_size=256", "--hp", "minibatch_size=128",
    "--hp", "num_epochs=1", "--hp", "net_arch=[16]", "--no-progress",
]  # fmt: skip


@pytest.mark.skipif(HERE, reason="RLlib is installed here")
def test_without_rllib_the_command_says_how_to_install_it(tmp_path, capsys):
    out = tmp_path / "run"
    assert _code(["train", "--out", str(out), *TINY]) == 2
    hint = 'pip install -c .ci/constraints-rllib.txt -e ".[rllib]"'
    assert (
        f"uncertnav-rl: error: --algo rllib-ppo: RLlib is not installed ({hint})" in capsys.readouterr().err
    )
    assert not out.exists()


@pytest.fixture(scope="module")
def run(ray_local, tmp_path_factory):
    """A tiny run with one remote env runner on the shared Ray."""
    out = tmp_path_factory.mktemp("rllib") / "run"
    assert main(["train", "--out", str(out), "--env-runners", "1", *TINY]) == 0
    return out


def _episodes(path) -> list[dict]:
    return json.loads(path.read_text())["episodes"]


@needs_rllib
def test_run_writes_an_sb3_like_run_folder(run):
    assert sorted(p.name for p in run.iterdir()) == sorted(
        ["config.json", "checkpoints", "logs", "eval", "evaluations.json", "evaluations.csv", "train.json"]
    )
    config = json.loads((run / "config.json").read_text())
    assert (
        config["algo"] == "rllib-ppo"
        and config["env_runners"] == 1
        and config["vectorize"] == "vector_entry_point"
    )
    result = json.loads((run / "train.json").read_text())
    assert result["steps"] >= 512 and result["stopped"] == "total_steps" and result["env_steps_per_s"] > 0
    assert np.isfinite(result["final_evaluation"]["return"]["mean"])
    steps = [e["step"] for e in json.loads((run / "evaluations.json").read_text())]
    assert len(steps) == 2 and 256 <= steps[0] < 512 <= steps[1] == result["steps"]
    latest = json.loads((run / "checkpoints" / "latest.json").read_text())
    assert (
        latest["step"] == result["steps"]
        and (run / "checkpoints" / latest["checkpoint"] / "algorithm").is_dir()
    )
    assert sorted(p.name for p in (run / "checkpoints").iterdir() if p.is_dir()) == [
        f"step_{s:09d}" for s in steps]  # fmt: skip
    rows = (run / "logs" / "part_0" / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,step,episode_return_mean") and len(rows) >= 3


@needs_rllib
def test_the_checkpoint_evaluates_as_the_final_evaluation_through_evaluate(run, tmp_path, capsys):
    """The policy of the last checkpoint, loaded in this process, drives the final evaluation's episodes again,
    through the package's evaluate() and through ``uncertnav-rl eval``."""
    final = _episodes(run / "eval" / "final.json")
    policy, config = load_rllib_policy(run)
    assert policy.name == f"rllib-ppo@{json.loads((run / 'train.json').read_text())['steps']}"
    again = evaluate(policy, config.env_id, env_kwargs=config.env_kwargs, episodes=2, seed=config.eval_seed)
    assert json.loads(json.dumps(again.to_dict()["episodes"])) == final
    assert main(["eval", str(run), "--episodes", "2", "--out", str(tmp_path / "eval")]) == 0
    assert _episodes(tmp_path / "eval.json") == final
    action = policy(policy.observation_space.sample())
    assert action.shape == (2,) and policy.action_space.contains(action)


@needs_rllib
def test_resume_continues_to_the_same_budget(run, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(run, out)
    first, last = sorted(p.name for p in (out / "checkpoints").iterdir() if p.is_dir())
    shutil.rmtree(out / "checkpoints" / last)  # interrupted after its first checkpoint
    step = int(first.removeprefix("step_"))
    (out / "checkpoints" / "latest.json").write_text(json.dumps({"checkpoint": first, "step": step}))
    assert main(["train", "--out", str(out), "--resume", "--no-progress"]) == 0
    result = json.loads((out / "train.json").read_text())
    assert result["steps"] >= 512 and result["steps_this_session"] == result["steps"] - step > 0
    assert (out / "logs" / "part_1" / "progress.csv").is_file()
    assert json.loads((out / "config.json").read_text()) == json.loads((run / "config.json").read_text())
    capsys.readouterr()
    assert _code(["train", "--out", str(out), "--resume"]) == 2
    assert "is a finished run" in capsys.readouterr().err
    assert _code(["train", "--out", str(out), "--resume", "--seed", "3"]) == 2
    assert "--resume: seed differ(s) from the run's" in capsys.readouterr().err


@needs_rllib
@pytest.mark.timeout(60)
def test_bad_options_are_refused_before_anything_is_written(ray_local, tmp_path, capsys):
    out = tmp_path / "run"
    cases = [
        (["--jobs", "2"], "--jobs: not an option of --algo rllib-ppo"),
        (["--processes", "2"], "--processes: not an option of --algo rllib-ppo"),
        (["--no-normalize"], "--no-normalize: not an option of --algo rllib-ppo"),
        (["--hp", "n_steps=64"], "unknown rllib-ppo hyper-parameter"),
        (["--hp", "minibatch_size=512"], "--hp minibatch_size=512: expected at most train_batch_size (256)"),
        (["--env-runners", "-1"], "env_runners: expected an int >= 0, got -1"),
        (["--env-runners", "2", "--learners", "1", "--ray", "local"], "3 actors of one CPU each"),
        (["--env-kwarg", "max_episode_step=20"], "max_episode_step"),
    ]
    for extra, message in cases:
        assert _code(["train", "--out", str(out), *TINY, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert "uncertnav-rl: error: " in err and message in err, (extra, err)
        assert not out.exists() or not any(out.iterdir()), extra
    assert _code(["train", "--out", str(out), "--algo", "ppo", "--env-runners", "1"]) == 2
    assert "--env-runners: applies to --algo rllib-ppo only" in capsys.readouterr().err


@needs_rllib
@pytest.mark.timeout(120)
def test_env_runners_sample_the_native_vector_env_as_gymnasiums_sync_vectoriser(ray_local):
    """The same seeds and weights: the native vector env (vector_entry_point) and gymnasium's SyncVectorEnv over
    single envs give RLlib the same episodes, observation for observation."""
    config = RLlibConfig(env_id="UncertNavRoomTask-v0", env_kwargs={"max_episode_steps": 20}, n_envs=3,
                         hyperparameters={"train_batch_size": 60, "minibatch_size": 60, "net_arch": [8]})  # fmt: skip
    sampled = {}
    for mode in ("vector_entry_point", "sync"):
        algo = algorithm_config(replace(config, vectorize=mode)).build_algo()
        try:
            episodes = algo.env_runner.sample(num_timesteps=60, explore=False)
            sampled[mode] = [(e.get_observations(), e.get_rewards(), e.is_terminated) for e in episodes]
        finally:
            algo.stop()
    native, sync = sampled["vector_entry_point"], sampled["sync"]
    assert len(native) == len(sync) >= 3
    for (obs_a, rew_a, term_a), (obs_b, rew_b, term_b) in zip(native, sync, strict=True):
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(rew_a, rew_b)
        assert term_a == term_b


@needs_rllib
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_ppo_improves_on_the_room_preset(ray_local, tmp_path):
    """32k env steps on UncertNavRoomTask-v0 (16 robots, the default hyper-parameters, the driver sampling and
    updating): the final evaluation's mean return beats the first one's (at about 8k steps), or its success rate
    rises. About 40 s on a busy 2-core machine."""
    config = RLlibConfig(env_id="UncertNavRoomTask-v0", total_steps=32_768, n_envs=16, eval_every=8192,
                         eval_episodes=10, checkpoint_every=0)  # fmt: skip
    result = train_rllib(config, tmp_path / "run", progress=False)
    curve = json.loads((tmp_path / "run" / "evaluations.json").read_text())
    first, last = curve[0], result["final_evaluation"]
    assert curve[-1]["step"] == result["steps"] >= 32_768 and len(curve) >= 4
    assert (
        last["return"]["mean"] > first["return"]["mean"] + 0.5
        or last["success"]["rate"] > first["success"]["rate"]
    ), (first, last)
