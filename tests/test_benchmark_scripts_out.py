"""The benchmark scripts' ``--out`` follows the output-path convention of every command (docs/output-paths.md):
a bad path fails in one line with exit status 2 before any measurement starts, and the output is locked while
the script runs. The measurements themselves are replaced by a function that fails the test if it is reached."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from uncertnav_env.outpaths import OutputLock, OutputLocked

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS = ROOT / "benchmarks"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}_out", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _no_work(*args, **kwargs):
    raise AssertionError("the measurement started before --out was checked")


def _run(monkeypatch, capsys, name: str, work: str, argv: list[str]) -> str:
    """Run script ``name`` with ``argv``, its first piece of work ``work`` replaced by :func:`_no_work`; it
    must exit with status 2. Returns what it printed on stderr."""
    script = _load(name)
    monkeypatch.setattr(script, work, _no_work)
    monkeypatch.setattr(sys, "argv", [f"{name}.py", *argv])
    with pytest.raises(SystemExit) as exit_:
        script.main()
    assert exit_.value.code == 2
    return capsys.readouterr().err


# a script, the first thing it does once its options are read, and options that keep a run short
SCRIPTS = [
    ("throughput", "load_world", ["--poses", "2", "--skip-env", "--big-worlds"]),
    ("vector_soak", "soak", ["--steps", "16", "--robots", "2", "--checkpoints", "2", "--hold", "1"]),
    ("map_integration", "run", ["--scans", "2", "--no-timing-check"]),
    ("planning_speed", "NavfnPlanner", ["--trips", "2", "--csgraph-goals", "1"]),
    ("loglikelihood", "load_estimator", ["--max-scans", "2"]),
]


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("name", "work", "argv"), SCRIPTS, ids=[s[0] for s in SCRIPTS])
def test_a_folder_where_the_json_file_is_meant_is_refused_before_any_work(
    tmp_path, monkeypatch, capsys, name, work, argv
):
    folder = tmp_path / "results"
    folder.mkdir()
    err = _run(monkeypatch, capsys, name, work, [*argv, "--out", str(folder)])
    assert (
        err == f"{name}.py: error: --out {folder}: is a folder; give a file name (such as {folder / 'out'})\n"
    )
    assert list(folder.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["results"]


@pytest.mark.timeout(60)
def test_a_missing_parent_folder_is_refused_and_not_created(tmp_path, monkeypatch, capsys):
    out = tmp_path / "missing" / "soak.json"
    err = _run(monkeypatch, capsys, "vector_soak", "soak", ["--out", str(out)])
    assert err == f"vector_soak.py: error: --out {out}: its parent folder {out.parent} does not exist\n"
    assert not out.parent.exists()


@pytest.mark.timeout(60)
def test_a_merging_script_refuses_an_output_another_run_holds(tmp_path, monkeypatch, capsys):
    """rl_reward_presets reads, merges and rewrites its --out: a second run on the same file fails at once
    instead of one of the two records being lost at the end."""
    out = tmp_path / "reward_presets.json"
    out.write_text('{"runs": {}}\n')
    with OutputLock(out, "rl_reward_presets.py"):
        err = _run(
            monkeypatch, capsys, "rl_reward_presets", "run", ["--variant", "geodesic", "--out", str(out)]
        )
    assert err.startswith(
        f"rl_reward_presets.py: error: --out {out}: another rl_reward_presets.py is writing it"
    )
    assert out.read_text() == '{"runs": {}}\n'


@pytest.mark.timeout(60)
def test_the_rl_baselines_folder_is_required_and_holds_only_its_results(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "room"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine\n")
    err = _run(monkeypatch, capsys, "rl_baselines", "finished_run", ["--out", str(folder)])
    assert err == (
        f"rl_baselines.py: error: --out {folder}: holds files that are not rl_baselines results (notes.txt); "
        "choose an empty or new folder\n"
    )
    assert "the following arguments are required: --out" in _run(
        monkeypatch, capsys, "rl_baselines", "heuristic", []
    )


@pytest.mark.timeout(60)
def test_the_ablation_checks_its_result_folder_before_the_mapping_run(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "ablation"
    folder.mkdir()
    (folder / ".git").mkdir()
    err = _run(monkeypatch, capsys, "measurement_model_ablation", "run_benchmark", ["--out", str(folder)])
    assert err.startswith(
        f"measurement_model_ablation.py: error: --out {folder}: holds files that are not benchmark"
    )
    assert [p.name for p in folder.iterdir()] == [".git"]


@pytest.mark.timeout(120)
def test_the_output_is_locked_while_the_script_runs_and_the_lock_removed_after(tmp_path, monkeypatch):
    script = _load("map_integration")
    out = tmp_path / "map_integration.json"
    measure = script.run

    def run_while_checking_the_lock(*args):
        with pytest.raises(OutputLocked, match="is writing it"):
            OutputLock(out, "test").__enter__()
        return measure(*args)

    monkeypatch.setattr(script, "run", run_while_checking_the_lock)
    monkeypatch.setattr(sys, "argv", ["map_integration.py"])
    assert script.main(["--scans", "4", "--no-timing-check", "--out", str(out)]) == 0
    assert '"benchmark": "map_integration"' in out.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map_integration.json"]


@pytest.mark.timeout(120)
def test_run_as_a_program_a_bad_out_is_one_line_and_exit_status_2(tmp_path):
    """``python benchmarks/NAME.py`` from the repository root finds the sibling helper; no traceback."""
    folder = tmp_path / "soak"
    folder.mkdir()
    result = subprocess.run(
        [sys.executable, "benchmarks/vector_soak.py", "--out", str(folder)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=100,
        check=False,
    )
    assert (result.returncode, result.stdout) == (2, "")
    assert (
        result.stderr
        == f"vector_soak.py: error: --out {folder}: is a folder; give a file name (such as {folder / 'out'})\n"
    )
