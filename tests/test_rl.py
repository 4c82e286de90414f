"""uncertnav-rl with tiny budgets: the pipeline runs, is seeded, evaluates, writes its files, resumes, and bad
input gives errors naming the argument or file. Learning itself is shown by the benchmark, not here."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from uncertnav_env.cli.rl import main  # noqa: E402
from uncertnav_env.evaluation import evaluate  # noqa: E402
from uncertnav_env.rl.checkpoints import CheckpointError, TrainedPolicy, load_policy  # noqa: E402
from uncertnav_env.rl.config import TrainConfig  # noqa: E402
from uncertnav_env.rl.envs import make_evaluation_env, make_training_env  # noqa: E402
from uncertnav_env.rl.run_evaluation import evaluate_run  # noqa: E402
from uncertnav_env.rl.training import phase_threads_callback, train  # noqa: E402

TINY_PPO = {"n_steps": 32, "batch_size": 32, "n_epochs": 1, "net_arch": [16]}


def tiny(**overrides) -> TrainConfig:
    base = dict(
        env_kwargs={"max_episode_steps": 20},
        total_steps=128,
        n_envs=2,
        eval_every=64,
        checkpoint_every=64,
        eval_episodes=2,
        hyperparameters=TINY_PPO,
    )
    return TrainConfig(**{**base, **overrides})


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rl") / "run"
    train(tiny(), out, progress=False)
    return out


def test_run_writes_its_files(run):
    assert json.loads((run / "config.json").read_text())["algo"] == "ppo"
    latest = json.loads((run / "checkpoints" / "latest.json").read_text())
    assert latest["step"] == 128
    ckpt = run / "checkpoints" / latest["checkpoint"]
    assert {p.name for p in ckpt.iterdir()} == {"model.zip", "vecnormalize.pkl", "state.json"}
    assert "time/total_timesteps" in (run / "logs" / "part_0" / "progress.csv").read_text().splitlines()[0]
    curve = (run / "evaluations.csv").read_text().splitlines()
    assert curve[0].startswith("step,success_rate") and [r.split(",")[0] for r in curve[1:]] == ["64", "128"]
    for name in ("step_000000064", "final"):
        assert json.loads((run / "eval" / f"{name}.json").read_text())["summary"]["episodes"] == 2
    result = json.loads((run / "train.json").read_text())
    assert result["steps"] == 128 and result["env_steps_per_s"] > 0
    assert result["provenance"]["package"] == "uncertnav_env" and "commit" in result["provenance"]


def test_observation_normalisation_follows_the_config(run, tmp_path):
    assert not load_policy(run).vec_normalize.norm_obs  # default: rewards normalised, observations not
    train(
        tiny(normalize_obs=True, total_steps=64, eval_every=0, checkpoint_every=0),
        tmp_path / "n",
        progress=False,
    )
    normalised = load_policy(tmp_path / "n").vec_normalize
    assert normalised.norm_obs and normalised.norm_obs_keys == ["goal", "laser"]


def test_same_seed_same_evaluation(run, tmp_path):
    train(tiny(), tmp_path / "again", progress=False)
    assert (tmp_path / "again" / "eval" / "final.json").read_bytes() == (
        run / "eval" / "final.json"
    ).read_bytes()


@pytest.mark.timeout(180)
def test_robots_split_over_processes_train_the_same_run(run, tmp_path):
    result = train(tiny(processes=2), tmp_path / "split", progress=False)
    assert result["config"]["processes"] == 2
    assert (tmp_path / "split" / "eval" / "final.json").read_bytes() == (
        run / "eval" / "final.json"
    ).read_bytes()


def test_resume_continues_to_the_same_budget(run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(run, out)
    shutil.rmtree(out / "checkpoints" / "step_000000128")  # as if interrupted after the first checkpoint
    (out / "checkpoints" / "latest.json").write_text('{"checkpoint": "step_000000064", "step": 64}')
    result = train(None, out, resume=True, progress=False)
    assert result["steps"] == 128 and result["steps_this_session"] == 64
    assert (out / "logs" / "part_1" / "progress.csv").is_file()
    assert [e["step"] for e in json.loads((out / "evaluations.json").read_text())] == [64, 128]
    with pytest.raises(ValueError, match="--resume: total_steps differ"):
        train(tiny(total_steps=256), out, resume=True)
    with pytest.raises(ValueError, match="already holds a run"):
        train(tiny(), out)


def test_trained_policy_evaluates(run, tmp_path, capsys):
    policy = load_policy(run)
    result = evaluate(policy, "UncertNavTeaching-v0", episodes=2, env_kwargs={"max_episode_steps": 20})
    assert result.summary()["episodes"] == 2
    assert evaluate_run(run, episodes=2).to_dict()["setup"]["seed"] == TrainConfig().eval_seed
    obs, _ = make_training_env(tiny(env_id="UncertNavTeaching-v0", n_envs=1)).reset(), None
    assert policy.predict({k: v[0] for k, v in obs.items()})[0].shape == (2,)
    assert main(["eval", str(run), "--episodes", "2", "--out", str(tmp_path / "ev")]) == 0
    assert "success" in capsys.readouterr().out and (tmp_path / "ev.json").is_file()
    with pytest.raises(ValueError, match="policy: the model's observation_space"):
        evaluate(policy, "UncertNavTeaching-v0", episodes=1, env_kwargs={"uncertainty": "laplace"})


def test_missing_or_corrupt_checkpoint_names_the_file(run, tmp_path):
    with pytest.raises(CheckpointError, match="nowhere does not exist"):
        load_policy(tmp_path / "nowhere")
    out = tmp_path / "run"
    shutil.copytree(run, out)
    ckpt = out / "checkpoints" / "step_000000128"
    (ckpt / "model.zip").write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match="step_000000128/model.zip is not a readable SB3 ppo model"):
        load_policy(out)
    (out / "checkpoints" / "step_000000064" / "vecnormalize.pkl").write_bytes(b"\x80\x04junk")
    (out / "checkpoints" / "latest.json").write_text('{"checkpoint": "step_000000064", "step": 64}')
    with pytest.raises(CheckpointError, match="vecnormalize.pkl is corrupt"):  # resumable: not finished
        train(None, out, resume=True, progress=False)
    (out / "checkpoints" / "latest.json").write_text("{")
    with pytest.raises(CheckpointError, match="latest.json: not valid JSON"):
        load_policy(out)
    with pytest.raises(CheckpointError, match="config.json does not exist"):
        train(None, tmp_path / "empty", resume=True)


def test_bad_options_name_the_argument(tmp_path):
    with pytest.raises(ValueError, match="hyperparameters: unknown ppo hyper-parameter.*'n_step'"):
        tiny(hyperparameters={"n_step": 8})
    with pytest.raises(ValueError, match="algo"):
        tiny(algo="dqn")
    with pytest.raises(ValueError, match="n_envs"):
        tiny(n_envs=0)
    with pytest.raises(ValueError, match="env_kwargs: unknown option.*'curiculum'"):
        train(tiny(env_kwargs={"curiculum": True}), tmp_path / "a", progress=False)
    with pytest.raises(ValueError, match="env_id: unknown environment id"):
        train(tiny(env_id="UncertNavRoom-v9"), tmp_path / "b", progress=False)
    with pytest.raises(ValueError, match="config: unknown field"):
        TrainConfig.from_dict({"algo": "ppo", "steps": 5})
    with pytest.raises(SystemExit):
        main(["train", "--out", str(tmp_path / "c"), "--hp", "gama=0.9"])


def test_sac_runs(tmp_path):
    """SAC takes one gradient step per transition after ``learning_starts``, which moves its actor away from
    the initialisation (that of a run with no gradient step); the saved policy acts as the trained one did:
    re-evaluating the loaded run repeats the final evaluation (made in memory) exactly."""
    import torch

    def sac_run(name: str, learning_starts: int) -> dict:
        hp = {"buffer_size": 500, "learning_starts": learning_starts, "batch_size": 16, "net_arch": [16]}
        config = tiny(
            algo="sac", total_steps=64, n_envs=1, eval_every=0, checkpoint_every=0, hyperparameters=hp
        )
        return train(config, tmp_path / name, progress=False)

    result = sac_run("sac", 32)
    assert result["steps"] == 64 and np.isfinite(result["final_evaluation"]["return"]["mean"])
    policy = load_policy(tmp_path / "sac")
    assert policy.model.num_timesteps == 64 and policy.model._n_updates == 64 - 32
    final = json.loads((tmp_path / "sac" / "eval" / "final.json").read_text())
    again = evaluate_run(tmp_path / "sac", episodes=2).to_dict()
    assert json.loads(json.dumps(again["episodes"])) == final["episodes"]
    sac_run("untrained", 64)  # the same seed and networks, no gradient step
    untrained = load_policy(tmp_path / "untrained").model
    assert untrained._n_updates == 0
    trained_w = torch.nn.utils.parameters_to_vector(policy.model.actor.parameters())
    untrained_w = torch.nn.utils.parameters_to_vector(untrained.actor.parameters())
    assert trained_w.shape == untrained_w.shape and not torch.equal(trained_w, untrained_w)


def test_command_line_help(monkeypatch):
    """``python -m uncertnav_env.cli.rl [train|eval] --help`` exits 0 and prints the parser's help, which lists
    every subcommand and option of the parser."""
    import argparse

    from uncertnav_env.cli.rl import _parser

    monkeypatch.setenv("COLUMNS", "100")  # the same wrapping here and in the subprocess
    parser = _parser()
    (commands,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(commands.choices) == {"train", "eval", "package", "report", "search"}
    for argv, sub in [([], parser), *(([name], p) for name, p in commands.choices.items())]:
        out = subprocess.run(
            [sys.executable, "-m", "uncertnav_env.cli.rl", *argv, "--help"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert out.returncode == 0 and out.stdout == sub.format_help(), out.stderr
        listed = [s for a in sub._actions for s in a.option_strings]
        listed += [a.dest for a in sub._actions if not a.option_strings and a is not commands]
        listed += [c.help for c in commands._choices_actions] if sub is parser else []
        assert [s for s in listed if s not in out.stdout] == [], argv
    assert "--resume" in commands.choices["train"].format_help()


def test_time_limit_stops_early_and_resumes(tmp_path):
    out = tmp_path / "run"
    first = train(tiny(eval_every=0, checkpoint_every=0), out, progress=False, time_limit_s=0.0)
    assert first["stopped"] == "time_limit" and first["steps"] < 128
    assert train(None, out, resume=True, progress=False)["stopped"] == "total_steps"


def test_map_wrapper_runs_in_training_and_evaluation(tmp_path, monkeypatch):
    """Training and evaluation both feed the robot's own online map: robot i's crop in the training env is the
    one the single-env wrapper of evaluation builds with seed + i; it holds free (< 128) and occupied (> 128)
    cells around the robot, 128 where unseen, and fills in as the robot drives; the policy is evaluated on it."""
    config = tiny(
        env_id="UncertNavRoomTask-v0",
        env_kwargs={"uncertainty": "oracle", "max_episode_steps": 20},
        map_wrapper={"crop_size": 36},
        total_steps=64,
        eval_every=0,
        checkpoint_every=0,
    )

    def known(crop: np.ndarray) -> int:
        return int(np.count_nonzero(crop != 128))

    def alone(seed: int) -> np.ndarray:
        env, _ = make_evaluation_env(config)
        crop = env.reset(seed=seed)[0]["map"]
        env.close()
        return crop

    venv = make_training_env(config)
    first = venv.reset()["map"]
    assert first.shape == (2, 1, 36, 36) and first.dtype == np.uint8
    for i, crop in enumerate(first):
        np.testing.assert_array_equal(crop, alone(config.seed + i))
        assert (crop < 128).any() and (crop > 128).any() and (crop == 128).any()
        rows, cols = np.nonzero(crop[0] != 128)
        assert rows.min() < 18 < rows.max() and cols.min() < 18 < cols.max()  # the robot at the centre
    for _ in range(5):
        obs = venv.step(np.array([[1.0, 0.3], [0.5, -0.5]], np.float32))[0]
    venv.close()
    assert all(known(now) > known(before) for now, before in zip(obs["map"], first, strict=True))

    result = train(config, tmp_path / "run", progress=False)
    assert result["steps"] >= 64
    assert load_policy(tmp_path / "run").model.observation_space["map"].shape == (1, 36, 36)
    seen, predict = [], TrainedPolicy.predict

    def recording(self, obs, deterministic=True):
        seen.append(obs["map"].copy())
        return predict(self, obs, deterministic)

    monkeypatch.setattr(TrainedPolicy, "predict", recording)
    (episode,) = evaluate_run(tmp_path / "run", episodes=1).to_dict()["episodes"]
    assert len(seen) == episode["steps"] > 1
    np.testing.assert_array_equal(seen[0], alone(config.eval_seed))
    assert known(seen[-1]) > known(seen[0])


def test_threads_reach_the_vector_env_and_each_phase(monkeypatch):
    import torch

    from uncertnav_env import threads

    venv = make_training_env(tiny(env_id="UncertNavTeaching-v0", numba_threads=2))
    assert venv.unwrapped.venv.unwrapped._batch.budget.limit == 2
    venv.close()
    calls = []
    monkeypatch.setattr(torch, "set_num_threads", calls.append)
    monkeypatch.setattr(threads, "usable_cores", lambda: 4)
    for busy, update in ((0.0, 3), (3.0, 1)):  # idle: the configured threads; a loaded machine: one
        monkeypatch.setattr(threads, "busy_elsewhere", lambda busy=busy: busy)
        callback = phase_threads_callback(3)
        callback.on_rollout_start()
        callback.on_rollout_end()
        assert calls[-2:] == [1, update]  # rollouts on one thread, the update on at most the configured ones
