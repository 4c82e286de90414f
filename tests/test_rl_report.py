"""``uncertnav-rl report`` over tiny real runs: per-seed values, IQM and stratified bootstrap intervals per row group
(one configuration each), the baselines evaluated on the very tasks of the policies, the learning-curve figure;
refusals that name the run. And the safe-RL baseline: PPO-Lagrangian's dual ascent, on a toy env where every
number is known, and in a run (logged, checkpointed, resumed)."""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from PIL import Image  # noqa: E402

from uncertnav_env.cli.rl import main  # noqa: E402
from uncertnav_env.evaluation import evaluate  # noqa: E402
from uncertnav_env.rl.config import TrainConfig  # noqa: E402
from uncertnav_env.rl.lagrangian import LagrangianCallback  # noqa: E402
from uncertnav_env.rl.run_evaluation import evaluate_run  # noqa: E402
from uncertnav_env.rl.seeds import train_seeds  # noqa: E402
from uncertnav_env.rl.training import train  # noqa: E402
from uncertnav_env.stats import iqm, stratified_bootstrap_ci  # noqa: E402

pytestmark = pytest.mark.timeout(240)
ENV_ID = "UncertNavRoomTask-v0"


def tiny(**overrides) -> TrainConfig:
    base = dict(
        env_id=ENV_ID,
        env_kwargs={"max_episode_steps": 20},
        total_steps=128,
        n_envs=2,
        eval_every=64,
        checkpoint_every=64,
        eval_episodes=3,
        hyperparameters={"n_steps": 32, "batch_size": 32, "n_epochs": 1, "net_arch": [16]},
        tensorboard=False,
    )
    return TrainConfig(**{**base, **overrides})


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A seed group of plain PPO (seeds 0 and 1) and a single PPO-Lagrangian run: two row groups."""
    root = tmp_path_factory.mktemp("report")
    train_seeds(tiny(), root / "ppo", (0, 1), progress=False)
    train(tiny(cost_budget=0.0, lagrangian_lr=1.0), root / "lagrangian", progress=False)
    return root


def _report(runs, tmp_path, *args: str) -> dict:
    out = tmp_path / "rep"
    assert main(["report", *args, "--out", str(out), "--reps", "2000"]) == 0
    return json.loads((out / "report.json").read_text())


def _code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def test_report_of_two_configurations(runs, tmp_path, capsys):
    report = _report(runs, tmp_path, str(runs / "ppo"), str(runs / "lagrangian"))
    out = tmp_path / "rep"
    assert sorted(p.name for p in out.iterdir()) == ["learning_curves.png", "report.json", "report.md"]
    plain, safe = report["groups"]
    assert plain["label"].startswith(f"ppo on {ENV_ID} (") and "cost_budget" not in plain["label"]
    assert "cost_budget 0.0" in safe["label"]
    assert (plain["policy"]["name"], safe["policy"]["name"]) == ("PPO", "PPO-Lagrangian (cost budget 0)")
    assert [r["seed"] for r in plain["policy"]["runs"]] == [0, 1] and safe["own_evaluation"]
    assert plain["tasks"] == [{"env_id": ENV_ID, "world": "teaching_room", "episodes": 3, "seed": 10_000}]
    for group in (plain, safe):
        metrics = group["policy"]["metrics"]
        finals = [
            json.loads((Path(r["path"]) / "train.json").read_text())["final_evaluation"]
            for r in group["policy"]["runs"]
        ]
        for name in ("success", "collision", "timeout"):
            assert metrics[name]["per_run"] == [f[name]["rate"] for f in finals]
        assert metrics["spl"]["per_run"] == [f["spl"]["mean"] for f in finals]
        for name, m in metrics.items():
            scores = np.array(m["scores"])
            assert m["iqm"] == pytest.approx(iqm(scores)) and m["mean"] == pytest.approx(scores.mean())
            assert m["ci95"] == list(stratified_bootstrap_ci(scores, reps=2000, seed=0)), name
        (baseline,) = group["baselines"]
        direct = evaluate("go_to_goal", ENV_ID, env_kwargs={"max_episode_steps": 20}, episodes=3, seed=10_000)
        assert baseline["name"] == "go_to_goal" and baseline["per_task"] == [
            json.loads(json.dumps(direct.summary()))
        ]
        assert baseline["metrics"]["success"]["value"] == direct.summary()["success"]["rate"]
    text = (out / "report.md").read_text()
    assert text == capsys.readouterr().out.split("wrote ")[0]
    assert "## 1. ppo on" in text and "## 2. ppo on" in text and text.count("| go_to_goal (heuristic) |") == 2
    assert (
        "| PPO (IQM of 2) | 0, 1 | 128 |" in text
        and "| PPO-Lagrangian (cost budget 0) (IQM of 1) | 0 |" in text
    )
    image = Image.open(io.BytesIO((out / "learning_curves.png").read_bytes()))
    assert image.format == "PNG" and image.size[0] > 1000


def test_report_reevaluates_on_worlds(runs, tmp_path):
    """``--world`` (one task each), ``--episodes`` and ``--seed`` evaluate every final policy and baseline anew:
    the scores form a (seeds, worlds) matrix, each cell the run's own evaluation on that world."""
    worlds = ["teaching_room", "office_floor3"]
    args = [str(runs / "ppo"), "--episodes", "2", "--seed", "77", "--no-baselines"]
    report = _report(runs, tmp_path, *args, *(a for w in worlds for a in ("--world", w)))
    (group,) = report["groups"]
    assert [t["world"] for t in group["tasks"]] == worlds and not group["own_evaluation"]
    assert group["baselines"] == []
    success = group["policy"]["metrics"]["success"]
    for seed, row in zip((0, 1), success["scores"], strict=True):
        expected = [
            evaluate_run(runs / "ppo" / f"seed_{seed}", world=w, episodes=2, seed=77).summary()["success"][
                "rate"
            ]
            for w in worlds
        ]
        assert row == expected
    assert success["per_run"] == [float(np.mean(row)) for row in success["scores"]]


def test_bad_runs_are_refused_and_nothing_is_written(runs, tmp_path, capsys):
    twin = tmp_path / "twin"
    shutil.copytree(runs / "lagrangian", twin)
    unfinished = tmp_path / "unfinished"
    shutil.copytree(runs / "lagrangian", unfinished)
    (unfinished / "train.json").unlink()
    moved = tmp_path / "moved"  # its final evaluation met other tasks than its configuration's
    shutil.copytree(runs / "lagrangian", moved)
    final = json.loads((moved / "eval" / "final.json").read_text())
    final["episodes"][0]["start"][0] += 0.5
    (moved / "eval" / "final.json").write_text(json.dumps(final))
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.md").write_text("mine")
    out = tmp_path / "rep"
    cases = [
        ([str(tmp_path)], "neither a run folder (config.json) nor a seed group (seeds.json)"),
        ([str(runs / "ppo"), str(runs / "ppo" / "seed_1")], "seed_1: given twice"),
        ([str(unfinished)], "has no train.json"),
        ([str(runs / "lagrangian"), str(twin)], "the same configuration and seed (0) as"),
        ([str(moved)], "go_to_goal: met other starts and goals than"),
        ([str(runs / "lagrangian"), "--baseline", "straight"], "--baseline straight: unknown baseline"),
        ([str(runs / "lagrangian"), "--baseline", "random", "--no-baselines"], "conflicts with --baseline"),
        (
            [str(runs / "lagrangian"), "--world", "teaching_room", "--world", "teaching_room"],
            "each at most once",
        ),
        ([str(runs / "lagrangian"), "--episodes", "0"], "--episodes: expected an int >= 1, got 0"),
    ]
    for args, message in cases:
        assert _code(["report", *args, "--out", str(out)]) == 2, args
        assert message in capsys.readouterr().err, args
        assert not out.exists()
    assert _code(["report", str(runs / "lagrangian"), "--out", str(foreign)]) == 2
    assert "holds files that are not uncertnav-rl report files (notes.md)" in capsys.readouterr().err
    assert [p.name for p in foreign.iterdir()] == ["notes.md"]


# ---------------------------------------------------------------------------------------------------------
# PPO-Lagrangian


class CostlyEnv(gym.Env):
    """Reward 1 and cost 1 every step; episodes of 4 steps."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.zeros(1, np.float32), 1.0, self.t >= 4, False, {"cost": 1.0}


def test_dual_ascent_on_a_toy_env():
    """Each rollout (8 steps of 2 envs) ends 4 episodes of cost 4: with budget 1 and step 0.5 the multiplier goes
    0 -> 1.5 -> 3.0, and the second rollout stores reward 1 - 1.5 * 1 for every step."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    model = PPO(
        "MlpPolicy", DummyVecEnv([CostlyEnv, CostlyEnv]), n_steps=8, batch_size=16, n_epochs=1, seed=0
    )
    callback = LagrangianCallback(budget=1.0, lr=0.5)
    model.learn(32, callback=callback)
    assert callback.multiplier == 3.0
    np.testing.assert_array_equal(model.rollout_buffer.rewards, np.full((8, 2), -0.5, np.float32))
    normalised = VecNormalize(DummyVecEnv([CostlyEnv, CostlyEnv]), norm_obs=False)
    model = PPO("MlpPolicy", normalised, n_steps=8, batch_size=16, n_epochs=1, seed=0)
    callback = LagrangianCallback(budget=1.0, lr=0.5)
    model.learn(
        16, callback=callback
    )  # the penalty in the env's reward units: divided by VecNormalize's scale
    assert callback._reward_scale() * normalised.normalize_reward(np.array([1.0]))[0] == pytest.approx(1.0)
    for bad in ({"budget": -1.0}, {"budget": 0.1, "lr": 0.0}, {"budget": float("nan")}):
        with pytest.raises(ValueError, match="lagrangian"):
            LagrangianCallback(**bad)


def _multipliers(path) -> list[tuple[float, float]]:
    rows = list(csv.DictReader(path.open()))
    return [(float(r["lagrangian/episode_cost"] or "nan"), float(r["lagrangian/multiplier"])) for r in rows
            if r.get("lagrangian/multiplier")]  # fmt: skip


def test_lagrangian_run_logs_checkpoints_and_resumes(runs, tmp_path):
    """The run's multiplier follows max(0, m + lr * (episode cost - budget)) update by update (logged), is in
    train.json and each checkpoint, and a resume goes on from the checkpoint's."""
    run = runs / "lagrangian"
    logged = _multipliers(run / "logs" / "part_0" / "progress.csv")
    assert any(cost > 0 for cost, _ in logged)  # the untrained policy collides: the multiplier has moved
    multiplier = 0.0
    for cost, after in logged:
        multiplier = multiplier if np.isnan(cost) else max(0.0, multiplier + 1.0 * (cost - 0.0))
        assert after == pytest.approx(multiplier)
    assert json.loads((run / "train.json").read_text())["lagrangian"] == {
        "budget": 0.0,
        "lr": 1.0,
        "multiplier": pytest.approx(multiplier),
    }
    out = tmp_path / "run"
    shutil.copytree(run, out)
    shutil.rmtree(out / "checkpoints" / "step_000000128")
    (out / "checkpoints" / "latest.json").write_text('{"checkpoint": "step_000000064", "step": 64}')
    saved = json.loads((out / "checkpoints" / "step_000000064" / "state.json").read_text())["lagrangian"]
    train(None, out, resume=True, progress=False)
    multiplier = saved["multiplier"]
    for cost, after in _multipliers(out / "logs" / "part_1" / "progress.csv"):
        multiplier = multiplier if np.isnan(cost) else max(0.0, multiplier + cost)
        assert after == pytest.approx(multiplier)
    for bad, message in [
        ({"algo": "sac", "hyperparameters": {}}, "cost_budget: PPO-Lagrangian needs algo 'ppo'"),
        ({"cost_budget": -0.1}, "cost_budget: expected a finite number >= 0"),
        ({"cost_budget": 0.1, "lagrangian_lr": 0}, "lagrangian_lr: expected a finite number > 0"),
    ]:
        with pytest.raises(ValueError, match=message):
            tiny(**{"cost_budget": 0.1, **bad})


def test_the_curves_caption_promises_baselines_only_where_they_are_drawn():
    from uncertnav_env.rl.report import curves_caption

    assert "dashed: baselines" in curves_caption(True)
    assert "dashed" not in curves_caption(False) and curves_caption(False).endswith("each seed)")
