"""``uncertnav-rl train --seeds``: a seed group with tiny budgets. Each seed trains as a single run would (its
own folder, config, provenance and evaluation), one after the other or in worker processes on one thread, the
group folder follows the output-path convention, resume goes on seed by seed, and bad seed lists and options
are refused before anything is written."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from uncertnav_env.cli.rl import _interrupted_group, main  # noqa: E402
from uncertnav_env.outpaths import OutputLock, OutputLocked  # noqa: E402
from uncertnav_env.rl import seeds as seeds_module  # noqa: E402
from uncertnav_env.rl.seeds import MAX_SEEDS, parse_seeds, read_group, train_seeds  # noqa: E402

pytestmark = pytest.mark.timeout(240)
TINY = [
    "--env", "UncertNavRoomTask-v0", "--steps", "128", "--n-envs", "2", "--eval-every", "64",
    "--checkpoint-every", "64", "--eval-episodes", "2", "--env-kwarg", "max_episode_steps=20",
    "--hp", "n_steps=32", "--hp", "batch_size=32", "--hp", "n_epochs=1", "--hp", "net_arch=[16]",
    "--no-tensorboard", "--no-progress",
]  # fmt: skip


def _code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def _files(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def _episodes(run: Path) -> list[dict]:
    return json.loads((run / "eval" / "final.json").read_text())["episodes"]


@pytest.fixture(scope="module")
def group(tmp_path_factory):
    out = tmp_path_factory.mktemp("seeds") / "group"
    assert main(["train", "--out", str(out), "--seeds", "0,1", *TINY]) == 0
    return out


def test_parse_seeds():
    assert parse_seeds("0-4") == (0, 1, 2, 3, 4)
    assert parse_seeds("0,2,5") == (0, 2, 5)
    assert parse_seeds(" 7, 0-2 ") == (7, 0, 1, 2)
    for text, message in [
        ("5-2", "the range 5-2 runs backwards"),
        ("0,2,0", r"seed\(s\) 0 given more than once"),
        ("0-3,2", r"seed\(s\) 2 given more than once"),
        ("-1", "expected seeds like 0-4"),
        ("a", "expected seeds like 0-4"),
        ("1,,2", "expected seeds like 0-4"),
        ("0-99999999999", f"more than {MAX_SEEDS} seeds"),  # refused before the range is expanded
    ]:
        with pytest.raises(ValueError, match=f"--seeds {text}: {message}" if text != "-1" else message):
            parse_seeds(text)


def test_each_seed_is_a_run_of_its_own(group, tmp_path):
    """Seed N's folder holds what ``train --seed N`` writes (config, provenance, evaluations), and its
    evaluation equals that single run's."""
    config, seeds = read_group(group)
    assert seeds == (0, 1) and config.env_id == "UncertNavRoomTask-v0"
    assert sorted(p.name for p in group.iterdir()) == ["seed_0", "seed_1", "seeds.json"]
    assert "seed" not in json.loads((group / "seeds.json").read_text())["config"]
    for seed in seeds:
        run = group / f"seed_{seed}"
        assert json.loads((run / "config.json").read_text())["seed"] == seed
        result = json.loads((run / "train.json").read_text())
        assert result["steps"] == 128 and result["provenance"]["package"] == "uncertnav_env"
        assert [e["step"] for e in json.loads((run / "evaluations.json").read_text())] == [64, 128]
    assert _episodes(group / "seed_0") != _episodes(group / "seed_1")
    assert main(["train", "--out", str(tmp_path / "one"), "--seed", "1", *TINY]) == 0
    assert _episodes(tmp_path / "one") == _episodes(group / "seed_1")


def test_resume_goes_on_seed_by_seed(group, tmp_path, capsys):
    out = tmp_path / "group"
    shutil.copytree(group, out)
    before = _files(out / "seed_0")
    seed_1 = out / "seed_1"
    shutil.rmtree(seed_1 / "checkpoints" / "step_000000128")  # seed 1 interrupted after its first checkpoint
    (seed_1 / "checkpoints" / "latest.json").write_text('{"checkpoint": "step_000000064", "step": 64}')
    assert "seed 0 finished, seed 1 last checkpoint step 64" in _interrupted_group(out)
    assert main(["train", "--out", str(out), "--resume", "--seeds", "0-2", "--no-progress"]) == 0
    assert _files(out / "seed_0") == before  # finished: left as it was
    assert json.loads((seed_1 / "train.json").read_text())["steps_this_session"] == 64
    assert (seed_1 / "logs" / "part_1" / "progress.csv").is_file()
    assert read_group(out)[1] == (0, 1, 2)  # seed 2 joined with the group's configuration
    assert json.loads((out / "seed_2" / "config.json").read_text()) == {
        **json.loads((seed_1 / "config.json").read_text()),
        "seed": 2,
    }
    assert "run folder" in capsys.readouterr().out
    everything = _files(out)
    assert (
        main(["train", "--out", str(out), "--resume", "--no-progress"]) == 0
    )  # all finished: nothing changes
    assert _files(out) == everything


def test_bad_groups_and_options_are_refused_before_anything_is_written(group, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(group, copy)
    (copy / "notes.txt").write_text("mine")
    new = tmp_path / "new"
    cases = [
        (["--out", str(group), "--seeds", "0,1"], "already holds a seed group"),
        (
            ["--out", str(copy), "--resume"],
            "holds files that are not uncertnav-rl seed group files notes.txt",
        ),
        (["--out", str(new), "--seeds", "0,1", "--seed", "3"], "--seed 3: a seed group trains the seeds"),
        (["--out", str(new), "--jobs", "2"], "--jobs: trains the seeds of --seeds"),
        (["--out", str(new), "--seeds", "0,1", "--jobs", "0"], "jobs: expected an int from 1"),
        (["--out", str(new), "--seeds", "0,1", "--jobs", "2", "--torch-threads", "2"], "torch_threads is 2"),
        (["--out", str(new), "--seeds", "1-0"], "--seeds 1-0: the range 1-0 runs backwards"),
        (["--out", str(new), "--seeds", "0", "--hp", "gama=0.9"], "unknown ppo hyper-parameter"),
        (["--out", str(tmp_path / "missing" / "g"), "--seeds", "0"], "its parent folder"),
        (["--out", str(group), "--resume", "--steps", "256"], "total_steps differ"),
    ]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(seeds_module.os, "sched_getaffinity", lambda _: {0, 1}, raising=False)
        for argv, message in cases:
            assert _code(["train", *argv, *TINY[:2]]) == 2, argv
            assert message in capsys.readouterr().err.replace("(", "").replace(")", ""), argv
    assert not new.exists() and not (tmp_path / "missing").exists()
    (copy / "notes.txt").unlink()
    held = _files(copy)
    with (
        OutputLock(copy, "uncertnav-rl train"),
        pytest.raises(OutputLocked, match="another uncertnav-rl train"),
    ):
        train_seeds(None, copy, resume=True)
    assert _files(copy) == held


def test_seeds_in_worker_processes(group, tmp_path, monkeypatch):
    """``--jobs 2`` trains two seeds at a time in worker processes whose thread pools are limited to one thread;
    each run equals the one trained in this process."""
    if len(seeds_module.os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two CPU cores")
    started, popen = [], subprocess.Popen

    def recording(*args, **kwargs):
        started.append(kwargs["env"])
        return popen(*args, **kwargs)

    monkeypatch.setattr(seeds_module.subprocess, "Popen", recording)
    out = tmp_path / "parallel"
    assert main(["train", "--out", str(out), "--seeds", "0,1", "--jobs", "2", *TINY]) == 0
    assert len(started) == 2
    assert all(env[name] == "1" for env in started for name in seeds_module.ONE_THREAD)
    for seed in (0, 1):
        assert _episodes(out / f"seed_{seed}") == _episodes(group / f"seed_{seed}")


def test_a_failing_worker_names_its_seed(group, tmp_path, capsys):
    out = tmp_path / "group"
    shutil.copytree(group, out)
    shutil.rmtree(out / "seed_1")
    (out / "seed_1").mkdir()
    (out / "seed_1" / "stray.txt").write_text("not a run file")  # the worker's own check refuses the folder
    assert _code(["train", "--out", str(out), "--resume", "--jobs", "1", "--no-progress"]) == 2
    assert "seed_1: holds files that are not uncertnav-rl run files (stray.txt)" in capsys.readouterr().err
    if len(seeds_module.os.sched_getaffinity(0)) >= 2:
        assert _code(["train", "--out", str(out), "--resume", "--jobs", "2", "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert f"seed 1 ({out / 'seed_1'}):" in err and "stray.txt" in err
    assert (out / "seed_1" / "stray.txt").read_text() == "not a run file"
