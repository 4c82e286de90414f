"""Command-line tools: bad input is one line ``PROG: error: MESSAGE`` with exit 2 (a traceback only with
``--debug``), and the benchmark checks its output folder and the world's goals before the mapping run."""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import yaml

from uncertnav_env.cli.benchmark import main as benchmark_main
from uncertnav_env.cli.demo import main as demo_main
from uncertnav_env.cli.train import main as train_main
from uncertnav_env.world.fileformat import WorldFileError

pytestmark = pytest.mark.timeout(60)


def _world(path: Path, goals: list[dict]) -> Path:
    path.write_text(
        yaml.safe_dump(
            {
                "format": "uncertnav-world",
                "version": 1,
                "name": "one_goal",
                "start": {"xy": [1.0, 1.0]},
                "goals": goals,
                "obstacles": [{"kind": "wall", "points": [[0, 0], [6, 0], [6, 5], [0, 5], [0, 0]]}],
            }
        )
    )
    return path


def _writable(folder: Path) -> bool:
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def _error(capsys, prog: str = "uncertnav-benchmark") -> str:
    err = capsys.readouterr().err
    assert err.startswith(f"{prog}: error: ") and "Traceback" not in err, err
    return err


def test_a_single_goal_world_fails_before_the_mapping_run(tmp_path, capsys):
    world = _world(tmp_path / "w.yaml", [{"name": "a", "xy": [3.0, 2.0]}])
    out = tmp_path / "out"
    assert benchmark_main(["--world", str(world), "--trips", "5", "--out", str(out)]) == 2
    assert "has 1 goal" in _error(capsys) and not out.exists()


def test_a_single_goal_goals_file_fails_in_external_mode(tmp_path, capsys):
    goals = tmp_path / "goals.yaml"
    goals.write_text(
        yaml.safe_dump({"format": "uncertnav-goals", "version": 1, "goals": [{"name": "a", "xy": [1, 1]}]})
    )
    args = [
        "--slam-map",
        "s.yaml",
        "--ground-truth",
        "g.yaml",
        "--goals",
        str(goals),
        "--out",
        str(tmp_path / "o"),
    ]
    assert benchmark_main(args) == 2
    assert f"--goals {goals} has 1 goal" in _error(capsys)


@pytest.mark.parametrize(
    ("make_out", "words"),
    [
        (lambda tmp: (tmp / "file.txt").write_text("x") and tmp / "file.txt", "exists and is not a folder"),
        (lambda tmp: tmp / "missing" / "out", "its parent folder"),
        (lambda tmp: Path("/sys/uncertnav_out"), "cannot write"),
    ],
)
def test_bad_out_folders_fail_before_the_mapping_run(tmp_path, capsys, make_out, words):
    out = make_out(tmp_path)
    if str(out).startswith("/sys") and _writable(Path("/sys")):
        pytest.skip("needs a folder this user cannot write: /sys (Linux) is one even for root")
    assert benchmark_main(["--world", "teaching_room", "--trips", "5", "--out", str(out)]) == 2
    assert f"--out {out}: {words}" in _error(capsys)


def test_user_errors_are_one_line_and_debug_shows_the_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes("name: caf\xe9\n".encode("latin-1"))
    args = ["--world", str(bad), "--out", str(tmp_path / "o")]
    assert benchmark_main(args) == 2
    assert str(bad) in _error(capsys)
    with pytest.raises(WorldFileError, match="not UTF-8"):
        benchmark_main([*args, "--debug"])
    assert benchmark_main(["--world", "no_such_world", "--out", str(tmp_path / "o")]) == 2
    assert "no built-in world" in _error(capsys)


def test_other_commands_report_user_errors_too(tmp_path, capsys):
    assert demo_main(["--world", str(tmp_path / "nowhere.yaml"), "--out", str(tmp_path / "d.png")]) == 2
    assert "nowhere.yaml" in _error(capsys, "uncertnav-demo")
    assert train_main(["laplace", "--data", str(tmp_path / "no_data"), "--out", str(tmp_path / "w.pt")]) == 2
    assert "no_data" in _error(capsys, "uncertnav-train")


def test_a_page_without_results_block_fails_before_the_mapping_run(tmp_path, capsys):
    page = tmp_path / "results.md"
    page.write_text("# no results block\n")
    args = ["--world", "teaching_room", "--out", str(tmp_path / "o"), "--update-results", str(page)]
    assert benchmark_main(args) == 2
    assert "no <!-- results:start -->" in _error(capsys)
    assert benchmark_main([*args[:-1], str(tmp_path / "missing.md")]) == 2
    assert "missing.md" in _error(capsys)


def test_argument_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        benchmark_main(["--trips", "0"])
    assert info.value.code == 2 and "--trips must be at least 1" in capsys.readouterr().err


def test_too_few_mc_dropout_passes_fail_before_the_mapping_run(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["--world", "teaching_room", "--mc-dropout-passes", "1", "--out", str(out)]
    assert benchmark_main(argv) == 2
    assert "--mc-dropout-passes 1: must be 2 to" in _error(capsys) and not out.exists()


@pytest.mark.parametrize("command", ["benchmark", "collect", "demo", "teach", "train", "world"])
def test_every_command_module_runs_with_python_m(command):
    done = subprocess.run([sys.executable, "-m", f"uncertnav_env.cli.{command}", "--help"],
                          capture_output=True, text=True, timeout=60, check=False)  # fmt: skip
    assert done.returncode == 0 and done.stdout.startswith(f"usage: uncertnav-{command}"), done.stderr
