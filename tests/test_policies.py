"""Pretrained policies (uncertnav_env.policies): a tiny real PPO run packaged, listed, loaded (sha256 checked),
evaluated like the run's own checkpoint, through ``uncertnav-rl package`` and ``eval --pretrained``, and driving
the teaching window (``uncertnav-teach --policy``) headless. Every test uses its own policies folder: nothing
is written into the package."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from uncertnav_env import policies  # noqa: E402
from uncertnav_env.evaluation import Evaluation, evaluate, make_env  # noqa: E402
from uncertnav_env.outpaths import OutputLock, OutputLocked  # noqa: E402
from uncertnav_env.policies.manifest import MANIFEST, PolicyError  # noqa: E402
from uncertnav_env.rl import TrainConfig, TrainedPolicy, load_policy, train  # noqa: E402

ENV_KWARGS = {"uncertainty": "laplace", "waypoint": 0.5}
"""The tiny run's env options: the uncertainty channels the window's map needs, and a plan to draw."""


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    """A real PPO run of 2,048 env steps on the room preset (about 10 s)."""
    out = tmp_path_factory.mktemp("runs") / "tiny"
    config = TrainConfig(
        env_id="UncertNavRoomTask-v0", env_kwargs=ENV_KWARGS, total_steps=2048, n_envs=4, eval_every=0,
        eval_episodes=2, checkpoint_every=0, tensorboard=False,
        hyperparameters={"n_steps": 64, "batch_size": 64, "n_epochs": 1},
    )  # fmt: skip
    train(config, out, progress=False)
    return out


@pytest.fixture(scope="module")
def shelf(run, tmp_path_factory) -> Path:
    """A policies folder holding the run packaged as ``tiny``."""
    folder = tmp_path_factory.mktemp("policies")
    policies.package_run(run, "tiny", description="a tiny test run", into=folder)
    return folder


@pytest.fixture
def own_shelf(shelf, tmp_path) -> Path:
    """A copy of :func:`shelf` a test may change."""
    folder = tmp_path / "policies"
    shutil.copytree(shelf, folder)
    return folder


# -- packaging, listing, loading -------------------------------------------------------------------------------


def test_a_packaged_policy_acts_and_evaluates_as_its_checkpoint(run, shelf):
    policy = policies.load("tiny", shelf)
    assert isinstance(policy, TrainedPolicy) and isinstance(policy, policies.PretrainedPolicy)
    assert (policy.env_id, policy.env_kwargs, policy.steps, policy.seed) == (
        "UncertNavRoomTask-v0",
        ENV_KWARGS,
        2048,
        0,
    )
    direct = load_policy(run)
    env = make_env(policy.env_id, **policy.env_kwargs)
    obs, _ = env.reset(seed=3)
    for _ in range(40):  # the same actions on the same observations
        action = policy(obs)
        np.testing.assert_array_equal(action, direct(obs))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    ours = evaluate(policy, policy.env_id, env_kwargs=policy.env_kwargs, episodes=2, seed=500)
    theirs = evaluate(direct, policy.env_id, env_kwargs=policy.env_kwargs, episodes=2, seed=500)
    assert ours.episodes == theirs.episodes
    # its own evaluation env and seed replay the run's final evaluation, shipped in evaluation.json
    shipped = json.loads((shelf / "tiny" / "evaluation.json").read_text())
    again = policy.evaluate(episodes=2)
    assert again.setup["pretrained"] == "tiny" and again.setup["seed"] == shipped["setup"]["seed"] == 10_000
    assert again.episodes == Evaluation.from_dict(shipped).episodes
    assert policy.evaluation == shipped["summary"]


def test_the_folder_holds_the_files_and_their_sha256(run, shelf):
    folder = shelf / "tiny"
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["model.zip", "vecnormalize.pkl", "config.json", "evaluation.json", MANIFEST]
    )
    manifest = json.loads((folder / MANIFEST).read_text())
    assert manifest["env_id"] == "UncertNavRoomTask-v0" and manifest["env_kwargs"] == ENV_KWARGS
    assert (manifest["steps"], manifest["seed"], manifest["algo"]) == (2048, 0, "ppo")
    checkpoint = run / "checkpoints" / "step_000002048"
    assert (folder / "model.zip").read_bytes() == (checkpoint / "model.zip").read_bytes()
    assert (folder / "evaluation.json").read_bytes() == (run / "eval" / "final.json").read_bytes()
    assert json.loads((folder / "config.json").read_text()) == json.loads((run / "config.json").read_text())
    for name, entry in manifest["files"].items():
        assert entry["bytes"] == (folder / name).stat().st_size and len(entry["sha256"]) == 64
    assert not [p for p in shelf.iterdir() if p.name.startswith(".")]  # no lock or staging folder left


def test_available_lists_each_policy_in_one_line(shelf, tmp_path, monkeypatch):
    listed = policies.available(shelf)
    assert list(listed) == ["tiny"]
    line = listed["tiny"]
    assert "\n" not in line and line.startswith(
        "tiny: UncertNavRoomTask-v0 (uncertainty=laplace, waypoint=0.5)"
    )
    assert "PPO 2,048 steps, seed 0, success" in line and "over 2 episodes (seed 10000)" in line
    assert line.endswith("; a tiny test run")
    assert policies.available(tmp_path) == {}  # an empty folder
    shipped = policies.available(policies.SHIPPED_POLICIES_DIR)  # the package's own: none, or the lead's
    assert all(isinstance(v, str) for v in shipped.values())
    monkeypatch.setenv(policies.POLICIES_ENV, str(shelf))
    assert policies.search_path() == [shelf, policies.SHIPPED_POLICIES_DIR]
    assert "tiny" in policies.available() and policies.load("tiny").folder == shelf / "tiny"


def test_every_shipped_policy_loads_and_is_what_its_manifest_says():
    for name in policies.available(policies.SHIPPED_POLICIES_DIR):
        policy = policies.load(name, policies.SHIPPED_POLICIES_DIR)
        assert (policy.env_id, policy.env_kwargs) == (
            policy.manifest["env_id"],
            policy.manifest["env_kwargs"],
        )


def test_unknown_names_list_the_available_ones(shelf, tmp_path):
    with pytest.raises(PolicyError, match=r"policy 'nope': unknown; available: tiny \(searched .*policies"):
        policies.load("nope", shelf)
    with pytest.raises(PolicyError, match="available: none yet"):
        policies.load("tiny", tmp_path)
    with pytest.raises(PolicyError, match="a policy name is"):
        policies.load("../tiny", shelf)


@pytest.mark.parametrize("name", ["model.zip", "vecnormalize.pkl", "config.json", "evaluation.json"])
def test_a_changed_file_is_a_sha256_error_naming_it(own_shelf, name):
    path = own_shelf / "tiny" / name
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(PolicyError, match=rf"policy 'tiny': {path}: sha256 [0-9a-f]{{64}} differs from the"):
        policies.load("tiny", own_shelf)


def test_missing_or_unlisted_files_are_errors_naming_them(own_shelf):
    folder = own_shelf / "tiny"
    (folder / "vecnormalize.pkl").unlink()
    with pytest.raises(PolicyError, match=rf"{folder / 'vecnormalize.pkl'} is missing \(listed in"):
        policies.load("tiny", own_shelf)
    manifest = json.loads((folder / MANIFEST).read_text())
    del manifest["files"]["vecnormalize.pkl"]
    (folder / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(PolicyError, match="lists no vecnormalize.pkl, but .*config.json has normalize=True"):
        policies.load("tiny", own_shelf)
    del manifest["files"]["model.zip"]
    (folder / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(PolicyError, match="lists no 'model.zip'"):
        policies.load("tiny", own_shelf)
    (folder / MANIFEST).write_text("{")
    with pytest.raises(PolicyError, match=rf"policy .tiny.: {folder / MANIFEST}: not valid JSON"):
        policies.load("tiny", own_shelf)
    assert "cannot be read" in policies.available(own_shelf)["tiny"]


def test_packaging_never_replaces_a_policy_and_locks_it(run, own_shelf):
    before = (own_shelf / "tiny" / MANIFEST).read_bytes()
    with pytest.raises(PolicyError, match="--name tiny: policy folder .* exists .* never replaced"):
        policies.package_run(run, "tiny", into=own_shelf)
    assert (own_shelf / "tiny" / MANIFEST).read_bytes() == before
    with OutputLock(own_shelf / "other", "a test"):
        with pytest.raises(OutputLocked, match="--name .*other: another uncertnav-rl package is writing it"):
            policies.package_run(run, "other", into=own_shelf)
    assert not (own_shelf / "other").exists()
    stale = own_shelf / ".other.staging-dead0001"  # left by a packaging killed while it held the lock
    stale.mkdir()
    (own_shelf / ".other.lock").write_text(f"12345\n{stale.name}\n")
    policies.package_run(run, "other", into=own_shelf)
    assert not stale.exists() and sorted(p.name for p in own_shelf.iterdir()) == ["other", "tiny"]
    assert policies.load("other", own_shelf).steps == 2048


def test_packaging_refuses_what_is_not_a_finished_run(run, tmp_path, monkeypatch):
    from uncertnav_env.policies import package

    shelf = tmp_path / "shelf"
    shelf.mkdir()
    for source, message in (
        (run / "checkpoints" / "step_000002048", "a checkpoint folder; give its run folder"),
        (tmp_path / "nothing", "config.json does not exist"),
    ):
        with pytest.raises(ValueError, match=message):
            policies.package_run(source, "x", into=shelf)
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    (copy / "eval" / "final.json").unlink()
    with pytest.raises(ValueError, match="final.json does not exist"):
        policies.package_run(copy, "x", into=shelf)
    (copy / "seeds.json").write_text("{}")
    with pytest.raises(PolicyError, match="a seed group; package one of its seed folders"):
        policies.package_run(copy, "x", into=shelf)
    with pytest.raises(PolicyError, match="--description: expected one line"):
        policies.package_run(run, "x", description="two\nlines", into=shelf)
    with pytest.raises(PolicyError, match="--into .*nowhere: no such folder"):
        policies.package_run(run, "x", into=tmp_path / "nowhere")
    monkeypatch.setattr(package, "MAX_MODEL_BYTES", 1000)
    with pytest.raises(
        PolicyError, match=r"model.zip is 0.\d MiB, more than the 0 MiB a packaged policy may have"
    ):
        policies.package_run(run, "x", into=shelf)
    assert list(shelf.iterdir()) == []


# -- the command line ------------------------------------------------------------------------------------------


def test_uncertnav_rl_package_and_eval_pretrained(run, tmp_path, monkeypatch, capsys):
    from uncertnav_env.cli.rl import main

    shelf = tmp_path / "shelf"
    shelf.mkdir()
    assert (
        main(["package", str(run), "--name", "cli-tiny", "--into", str(shelf), "--description", "cli"]) == 0
    )
    out = capsys.readouterr().out
    assert f"packaged {run} as policy 'cli-tiny': {shelf / 'cli-tiny'}" in out
    assert f"UNCERTNAV_POLICIES={shelf}" in out  # how to find it by name
    monkeypatch.setenv(policies.POLICIES_ENV, str(shelf))
    prefix = tmp_path / "ev"
    assert main(["eval", "--pretrained", "cli-tiny", "--episodes", "2", "--out", str(prefix)]) == 0
    assert "cli-tiny on UncertNavRoomTask-v0 (2 episodes, seed 10000)" in capsys.readouterr().out
    setup = json.loads(prefix.with_suffix(".json").read_text())["setup"]
    assert (setup["pretrained"], setup["env_id"], setup["seed"]) == (
        "cli-tiny",
        "UncertNavRoomTask-v0",
        10_000,
    )
    assert setup["env_kwargs"] == ENV_KWARGS


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--pretrained", "nope"], "policy 'nope': unknown; available: tiny"),
        (["--pretrained", "tiny", "--policy", "go_to_goal"], "not allowed with argument"),
        (
            ["--pretrained", "tiny", "--env-kwarg", "uncertainty=null"],
            "differ (missing: hallucinated, uncertainty)",
        ),
        (["--pretrained", "tiny", "--world", "a", "--env-kwarg", "world=b"], "--world a: conflicts with"),
    ],
)
def test_eval_pretrained_errors_name_the_option(shelf, monkeypatch, capsys, argv, message):
    from uncertnav_env.cli.rl import main

    monkeypatch.setenv(policies.POLICIES_ENV, str(shelf))
    with pytest.raises(SystemExit) as exit_:
        main(["eval", *argv, "--episodes", "1"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and message in err and "Traceback" not in err


# -- the teaching window ---------------------------------------------------------------------------------------


@pytest.mark.timeout(120)
def test_the_policy_drives_the_teaching_session(shelf):
    from uncertnav_env.render.palette import PLAN
    from uncertnav_env.teaching import TeachConfig, TeachSession
    from uncertnav_env.teaching.autopilot import HOLD_STEPS

    policy = policies.load("tiny", shelf)
    session = TeachSession(TeachConfig(world=None, width=800, seed=10_000), policy)
    assert session.world.name == "teaching_room" and session.base.observation_mode == "unit"
    start, goal = session.pose.copy(), session.goal.copy()
    assert session.waypoint is not None and session.plan is not None and len(session.plan) >= 2
    np.testing.assert_allclose(session.plan[-1], goal)  # the plan leads to the task's goal
    session.handle("forward")  # teleop keys do nothing: the policy drives
    assert session.command == (0.0, 0.0)
    for _ in range(5):
        session.step()
    assert session.steps == 5 and not np.allclose(session.pose, start)
    assert session.obs["laser"].max() > 1.5  # the picture's scan in metres, the policy's in [0, 1]
    assert session.policy_obs["laser"].max() <= 1.0
    frame = session.frame()
    left, top, w, h = session.layout.view
    assert np.all(frame[top : top + h, left : left + w] == np.asarray(PLAN, np.uint8), axis=-1).sum() > 50
    # the task ends (success, collision or the preset's 200 steps), its outcome shows, then the next task
    for _ in range(250):
        session.step()
        if session.outcome is not None:
            break
    assert session.outcome is not None and not session.driving
    for _ in range(HOLD_STEPS):
        session.step()
    assert session.task == 1 and session.outcome is None and session.steps == 0
    session.handle("next_goal")
    assert session.task == 2


@pytest.mark.timeout(120)
def test_uncertnav_teach_policy_runs_headless(shelf, tmp_path, monkeypatch, capsys):
    pytest.importorskip("pygame")
    from uncertnav_env.cli.teach import main

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv(policies.POLICIES_ENV, str(shelf))
    video = tmp_path / "policy.gif"
    argv = [
        "--policy",
        "tiny",
        "--width",
        "800",
        "--speed",
        "4",
        "--max-seconds",
        "3",
        "--record",
        str(video),
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert f"wrote {video}:" in out and int(out.split(": ")[1].split()[0]) > 3  # frames of simulation steps
    for argv, message in (
        (["--policy", "tiny", "--lesson", "glass"], "--lesson glass: conflicts with --policy tiny"),
        (
            ["--policy", "tiny", "--uncertainty", "gaussian"],
            "--uncertainty gaussian: conflicts with --policy",
        ),
        (["--policy", "nope"], "policy 'nope': unknown; available: tiny"),
    ):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_the_window_refuses_policies_it_cannot_show():
    from uncertnav_env.teaching.autopilot import policy_env

    wrapped = SimpleNamespace(name="mapped", config=SimpleNamespace(map_wrapper={}))
    with pytest.raises(ValueError, match="--policy mapped: trained with the uncertainty-map wrapper"):
        policy_env(wrapped)
    laser = SimpleNamespace(name="laser", config=SimpleNamespace(map_wrapper=None))
    laser.make_env = lambda world=None: (make_env("UncertNavRoomTask-v0"), {"env_id": "R", "env_kwargs": {}})
    with pytest.raises(ValueError, match="--policy laser: its env has no uncertainty channels"):
        policy_env(laser)
    generated = SimpleNamespace(name="gen", config=SimpleNamespace(map_wrapper=None))
    floors = SimpleNamespace(
        unwrapped=SimpleNamespace(uncertainty="laplace", procedural=True), close=lambda: None
    )
    generated.make_env = lambda world=None: (floors, {"env_id": "P", "env_kwargs": {}})
    with pytest.raises(ValueError, match="--policy gen: it was trained on generated floors"):
        policy_env(generated)
