"""Output paths of every command that writes (docs/output-paths.md): a missing parent folder, a folder where a
file is meant, a folder holding other files (hidden ones too) and a locked output are refused in one line
before anything is written; user paths are literal; files appear whole under their final names. Plus the
run folder of ``uncertnav-rl train``: an old run is never taken over, a finished one is not resumed, checkpoint
names stay inside the run, and Ctrl-C says where the checkpoint is.

A running command is simulated by holding the output's lock (``flock`` on ``.<name>.lock`` beside it) here; the
heavy library calls under the commands (data collection, network training, the demo) are replaced by stubs that
write what the real ones would, through the same atomic writes."""

from __future__ import annotations

import contextlib
import fcntl
import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from uncertnav_env.atomic import atomic_write_bytes
from uncertnav_env.cli.benchmark import main as benchmark_main
from uncertnav_env.cli.collect import main as collect_main
from uncertnav_env.cli.demo import main as demo_main
from uncertnav_env.cli.sweep import main as sweep_main
from uncertnav_env.cli.train import main as train_main
from uncertnav_env.cli.world import main as world_main
from uncertnav_env.collision import ResultFolder
from uncertnav_env.rl.checkpoints import CheckpointError, load_policy
from uncertnav_env.rl.config import TrainConfig
from uncertnav_env.rl.training import train

pytest.importorskip("stable_baselines3")
pytestmark = pytest.mark.timeout(120)
ROOT = Path(__file__).resolve().parent.parent


@contextlib.contextmanager
def _held(out: Path):
    """Hold ``out``'s lock as a running command does: an exclusive ``flock`` on ``.<name>.lock`` beside it."""
    with open(out.with_name(f".{out.name}.lock"), "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        yield


def _code(main, argv: list[str]) -> int:
    """The exit status of a command's ``main`` (those that report errors through argparse raise SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def _files(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones and lock files too) with its bytes."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


# ---------------------------------------------------------------------------------------------------------
# Every writing command, with the heavy library call it makes replaced by a stub that writes the same way

TINY_RL = [
    "--steps", "64", "--n-envs", "2", "--eval-every", "0", "--checkpoint-every", "0", "--eval-episodes", "1",
    "--env-kwarg", "max_episode_steps=20", "--hp", "n_steps=32", "--hp", "batch_size=32", "--hp", "n_epochs=1",
    "--hp", "net_arch=[16]", "--no-tensorboard", "--no-progress",
]  # fmt: skip


def _stub_heavy_calls(monkeypatch) -> None:
    from uncertnav_env.envs import rollout
    from uncertnav_env.estimator_training import collect as data
    from uncertnav_env.estimator_training import fit as training
    from uncertnav_env.render.video import write_video
    from uncertnav_env.teaching import lesson
    from uncertnav_env.world.loader import load_world

    def collect(out_dir, seed=0, floors="diverse"):
        atomic_write_bytes(Path(out_dir) / "train.npz", b"scans")

    frame = np.zeros((8, 8, 3), np.uint8)
    monkeypatch.setattr(data, "collect_datasets", collect)
    monkeypatch.setattr(
        training, "train_model", lambda name, d, out, **_: atomic_write_bytes(Path(out), b"w")
    )
    monkeypatch.setattr(rollout, "demo", lambda out_png, **_: atomic_write_bytes(Path(out_png), b"png"))
    monkeypatch.setattr(lesson, "record_lesson", lambda path, **_: write_video(path, [frame, frame]))
    monkeypatch.setattr(
        "uncertnav_env.world.from_map.from_ros_map", lambda *a, **k: load_world("teaching_room")
    )


def _sweep_file(folder: Path) -> Path:
    path = folder / "tiny_sweep.yaml"
    spec = {"worlds": ["teaching_room"], "seeds": [0], "methods": ["slam"], "trips": 1, "drive": False}
    path.write_text(yaml.safe_dump(spec))
    return path


def _teach_main(argv):
    from uncertnav_env.cli.teach import main

    return main(argv)


def _rl_main(argv):
    from uncertnav_env.cli.rl import main

    return main(argv)


def _evaluate_main(argv):
    from uncertnav_env.cli.evaluate import main

    return main(argv)


BENCHMARK = ["--world", "teaching_room", "--trips", "2", "--methods", "slam", "--no-drive",
             "--viewpoint-rounds", "0"]  # fmt: skip
COMMANDS = {  # name -> (main, argv before "--out"-like option, the option, what it writes)
    "uncertnav-benchmark": (benchmark_main, BENCHMARK, "--out", "folder"),
    "uncertnav-sweep": (sweep_main, ["SWEEP"], "--out", "folder"),
    "uncertnav-rl train": (_rl_main, ["train", *TINY_RL], "--out", "folder"),
    "uncertnav-collect": (collect_main, [], "--out", "folder"),
    "uncertnav-rl eval": (
        _rl_main,
        ["eval", "--policy", "go_to_goal", "--episodes", "1", "--env-kwarg", "max_episode_steps=5"],
        "--out",
        "prefix",
    ),  # fmt: skip
    "uncertnav-evaluate": (
        _evaluate_main,
        ["--episodes", "1", "--env-kwarg", "max_episode_steps=5"],
        "--out",
        "prefix",
    ),
    "uncertnav-world": (world_main, ["from-ros-map", "map.yaml"], "--out", "file"),
    "uncertnav-train": (train_main, ["laplace"], "--out", "file"),
    "uncertnav-demo": (demo_main, [], "--out", "file"),
    "uncertnav-teach --record": (_teach_main, ["--lesson", "glass", "--headless"], "--record", "file"),
}
SUFFIX = {"uncertnav-world": ".yaml", "uncertnav-train": ".pt", "uncertnav-demo": ".png",
          "uncertnav-teach --record": ".gif"}  # fmt: skip


def _run(name: str, out: Path, tmp_path: Path) -> int:
    main, argv, option, _ = COMMANDS[name]
    argv = [str(_sweep_file(tmp_path)) if a == "SWEEP" else a for a in argv]
    return _code(main, [*argv, option, str(out)])


@pytest.mark.parametrize("name", COMMANDS)
def test_a_missing_parent_folder_is_refused_and_not_created(name, tmp_path, monkeypatch, capsys):
    _stub_heavy_calls(monkeypatch)
    out = tmp_path / "missing" / f"x{SUFFIX.get(name, '')}"
    assert _run(name, out, tmp_path) == 2
    assert f"{out}: its parent folder {out.parent} does not exist" in capsys.readouterr().err
    assert not out.parent.exists()


@pytest.mark.parametrize("name", [n for n, c in COMMANDS.items() if c[3] != "folder"])
def test_a_folder_where_a_file_is_meant_is_refused(name, tmp_path, monkeypatch, capsys):
    _stub_heavy_calls(monkeypatch)
    runs = tmp_path / f"runs{SUFFIX.get(name, '')}"
    runs.mkdir()
    (runs / "notes.txt").write_text("mine")
    assert _run(name, runs, tmp_path) == 2
    err = capsys.readouterr().err
    assert f"{runs}: is a folder; give a file name" in err and "Errno" not in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [runs.name]
    assert _files(runs) == {"notes.txt": b"mine"}


@pytest.mark.parametrize("name", [n for n, c in COMMANDS.items() if c[3] == "folder"])
def test_a_folder_holding_other_files_hidden_ones_too_is_refused(name, tmp_path, monkeypatch, capsys):
    _stub_heavy_calls(monkeypatch)
    out = tmp_path / "d"
    (out / ".git").mkdir(parents=True)
    (out / ".git" / "config").write_text("x")
    (out / ".env").write_text("k")
    assert _run(name, out, tmp_path) == 2
    assert f"{out}: holds files that are not " in capsys.readouterr().err
    assert _files(out) == {".env": b"k", ".git/config": b"x"}  # nothing deleted, nothing added


@pytest.mark.parametrize("name", COMMANDS)
def test_a_locked_output_fails_at_once_and_nothing_is_written(name, tmp_path, monkeypatch, capsys):
    _stub_heavy_calls(monkeypatch)
    out = tmp_path / f"out{SUFFIX.get(name, '')}"
    with _held(out):
        assert _run(name, out, tmp_path) == 2
    assert f"{out}: another {name.split(' --')[0]} " in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob("out*"))


@pytest.mark.parametrize(
    "name", ["uncertnav-benchmark", "uncertnav-rl eval", "uncertnav-evaluate", "uncertnav-world"]
)
def test_the_root_folder_gets_a_clear_message(name, tmp_path, monkeypatch, capsys):
    _stub_heavy_calls(monkeypatch)
    assert _run(name, Path("/"), tmp_path) == 2
    err = capsys.readouterr().err
    assert "--out /: names no file or folder of its own" in err and "empty name" not in err


def test_each_command_writes_its_output_and_releases_its_lock(tmp_path, monkeypatch):
    _stub_heavy_calls(monkeypatch)
    for name in ("uncertnav-world", "uncertnav-train", "uncertnav-demo", "uncertnav-teach --record"):
        out = tmp_path / f"{name.split()[0]}{SUFFIX[name]}"
        assert _run(name, out, tmp_path) == 0, name
        assert out.stat().st_size > 0
    assert _run("uncertnav-collect", tmp_path / "data", tmp_path) == 0
    assert not list(tmp_path.glob(".*"))  # no lock and no temporary file left beside the outputs
    assert _run("uncertnav-collect", tmp_path / "data", tmp_path) == 0  # its own files: written again


# ---------------------------------------------------------------------------------------------------------
# The benchmark's result folder


def test_the_benchmark_keeps_hidden_entries_of_its_out_folder(tmp_path, capsys):
    out = tmp_path / "d"
    (out / ".git").mkdir(parents=True)
    (out / ".git" / "config").write_text("x")
    (out / ".env").write_text("k")
    assert benchmark_main([*BENCHMARK, "--out", str(out)]) == 2
    assert "holds files that are not benchmark results (.env, .git)" in capsys.readouterr().err
    with pytest.raises(OSError, match=r"\(\.env, \.git\)"):
        ResultFolder(out).__enter__()
    assert _files(out) == {".env": b"k", ".git/config": b"x"}


def test_stale_folders_are_found_by_the_literal_name_and_only_when_provably_ours(tmp_path):
    g = tmp_path / "g"
    for name in (".r1.staging-abc", ".r1.old-xyz"):  # could be another run's live staging folder
        (g / name).mkdir(parents=True)
        (g / name / "f").write_text("live")
    for out in (g / "r*", g / "r1"):  # a glob pattern, then the very name: neither was left by a run of ours
        with ResultFolder(out) as folder:
            (folder.staging / "results.json").write_text("new")
            folder.commit()
        assert (out / "results.json").read_text() == "new"
    assert _files(g) == {".r1.old-xyz/f": b"live", ".r1.staging-abc/f": b"live",
                         "r*/results.json": b"new", "r1/results.json": b"new"}  # fmt: skip


# ---------------------------------------------------------------------------------------------------------
# uncertnav-rl train: the run folder


def _tiny(**overrides) -> TrainConfig:
    base = dict(
        env_kwargs={"max_episode_steps": 20}, total_steps=64, n_envs=2, eval_every=0, checkpoint_every=0,
        eval_episodes=1, hyperparameters={"n_steps": 32, "batch_size": 32, "n_epochs": 1, "net_arch": [16]},
        tensorboard=False,
    )  # fmt: skip
    return TrainConfig(**{**base, **overrides})


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished tiny run (64 env steps, one checkpoint)."""
    out = tmp_path_factory.mktemp("rl") / "run"
    train(_tiny(), out, progress=False)
    return out


def test_a_second_training_into_the_same_folder_fails_at_once(tmp_path):
    out = tmp_path / "run"
    with _held(out), pytest.raises(OSError, match="another uncertnav-rl train is writing it"):
        train(_tiny(seed=1), out, progress=False)
    assert not out.exists()


@pytest.mark.parametrize("entry", ["config.json", "checkpoints"])
def test_a_folder_with_a_config_or_checkpoints_is_a_run_a_new_run_does_not_take_over(
    entry, finished, tmp_path
):
    out = tmp_path / "old"
    shutil.copytree(finished, out)
    if entry == "config.json":
        shutil.rmtree(out / "checkpoints")  # as if its latest.json were lost: still a run
    else:
        (out / "config.json").unlink()
    before = _files(out)
    with pytest.raises(ValueError, match="already holds a run"):
        train(_tiny(seed=1), out, progress=False)
    assert _files(out) == before


def test_resuming_a_finished_run_says_so_and_changes_nothing(finished, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    before = _files(out)
    with pytest.raises(ValueError, match=r"is a finished run \(64 of 64 env steps"):
        train(None, out, resume=True, progress=False)
    assert _files(out) == before  # no new train.json, no empty logs/part_1


def test_a_run_folder_holding_other_files_is_not_resumed(finished, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    (out / ".env").write_text("k")
    with pytest.raises(OSError, match=r"holds files that are not uncertnav-rl run files \(\.env\)"):
        train(None, out, resume=True, progress=False)


def test_checkpoint_names_stay_inside_the_run_folder(finished, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    shutil.copytree(out / "checkpoints" / latest["checkpoint"], tmp_path / "elsewhere")  # a loadable one
    (out / "checkpoints" / "step_000000999").symlink_to(tmp_path / "elsewhere")
    for name in ("../../elsewhere", "../../../../etc", "step_000000999"):
        (out / "checkpoints" / "latest.json").write_text(json.dumps({"checkpoint": name, "step": 64}))
        with pytest.raises(CheckpointError, match=f"names '{name}', not a checkpoint folder"):
            load_policy(out)


def test_eval_refuses_a_folder_as_its_file_prefix(finished, tmp_path, capsys):
    from uncertnav_env.cli.rl import main

    runs = tmp_path / "runs"
    runs.mkdir()
    assert _code(main, ["eval", str(finished), "--episodes", "1", "--out", str(runs)]) == 2
    assert f"--out {runs}: is a folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]  # no runs.json, runs.csv, runs_episodes.csv


def test_ctrl_c_says_where_the_checkpoint_is_and_leaves_it_valid(tmp_path, monkeypatch, capsys):
    from uncertnav_env.cli.rl import main
    from uncertnav_env.rl import training

    checkpoint = training._Run.checkpoint

    def interrupted_after_the_first(self, model, vec_normalize, step):
        checkpoint(self, model, vec_normalize, step)
        raise KeyboardInterrupt

    monkeypatch.setattr(training._Run, "checkpoint", interrupted_after_the_first)
    out = tmp_path / "run"
    args = ["train", *TINY_RL, "--steps", "128", "--checkpoint-every", "64", "--out", str(out)]
    try:
        code = main(args)
    except KeyboardInterrupt:  # let the rest of the session run
        pytest.fail("Ctrl-C ended uncertnav-rl train with a KeyboardInterrupt traceback")
    assert code == 130
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    assert f"last checkpoint {out / 'checkpoints' / 'step_000000064'}" in err
    assert f"uncertnav-rl train --out {out} --resume" in err
    assert load_policy(out).name == "ppo@64"
    assert not (tmp_path / ".run.lock").exists()  # the lock is released


# ---------------------------------------------------------------------------------------------------------
# uncertnav-teach --record: the video appears whole under its name

KILLED_RECORDING = """
import os, signal, sys
import numpy as np
from PIL import Image
from uncertnav_env.render.video import VideoWriter

def killed(*args, **kwargs):  # the process dies while the GIF is encoded
    os.kill(os.getpid(), signal.SIGKILL)

Image.Image.save = killed
writer = VideoWriter(sys.argv[1], 10)
for _ in range(3):
    writer.append(np.zeros((8, 8, 3), np.uint8))
writer.close()
"""


def test_a_killed_recording_leaves_no_file_under_the_final_name(tmp_path):
    new, old = tmp_path / "new.gif", tmp_path / "old.gif"
    old.write_bytes(b"the previous video")
    for out in (new, old):
        proc = subprocess.run([sys.executable, "-c", KILLED_RECORDING, str(out)], cwd=ROOT, timeout=60)
        assert proc.returncode == -signal.SIGKILL
    assert not new.exists() and old.read_bytes() == b"the previous video"
    assert all(
        p.name.startswith(".") for p in tmp_path.iterdir() if p not in (old,)
    )  # only hidden temporaries
