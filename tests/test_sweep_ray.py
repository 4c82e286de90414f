"""Ray in the test run: one local Ray with 2 CPUs (the session fixture ``ray_local`` of conftest.py, started once
and shared by every test here). The tiny sweep of test_sweep.py on Ray gives the serial results bit for bit; an
exception and a killed worker are retried and a twice-failed cell is reported while the others are kept. A seed
group trained as Ray tasks gives each seed the results it gets serially, resumes seed by seed through Ray, and
names a seed whose task failed; unreachable addresses are refused before anything is written."""

from __future__ import annotations

import json
import shutil

import pytest
from test_rl_seeds import TINY as SEED_TINY
from test_rl_seeds import _code, _episodes, _files
from test_sweep import CELLS, _cells, _closed_port, serial  # noqa: F401  (serial: a fixture)

from uncertnav_env.cli.rl import main as rl_main
from uncertnav_env.cluster import ray_available
from uncertnav_env.sweep.executors import RayExecutor
from uncertnav_env.sweep.run import run_sweep
from uncertnav_env.sweep.spec import load_sweep
from uncertnav_env.sweep.worker import outcome

RAY_FAULTS = {CELLS[0]: ["raise"], CELLS[1]: ["kill"], CELLS[2]: ["raise", "kill"]}


@pytest.fixture(scope="module")
def on_ray(ray_local, serial, tmp_path_factory):  # noqa: F811
    """The tiny sweep on the shared Ray: a first run with faults (cell 0 raises once, cell 1's worker is killed
    once, cell 2 raises and then is killed), then a rerun; returns the folder, both results and the log lines."""
    folder = tmp_path_factory.mktemp("sweep_ray")
    sweep = load_sweep(serial / "tiny.yaml")
    lines: list[str] = []
    first = run_sweep(sweep, folder / "out", RayExecutor("local"), faults=RAY_FAULTS, log=lines.append)
    second = run_sweep(sweep, folder / "out", RayExecutor("local"), log=lines.append)
    assert ray_local.is_initialized()  # the executor used the shared Ray and left it running
    return folder, first, second, lines


@pytest.mark.timeout(300)
def test_ray_gives_the_serial_results_bit_for_bit(serial, on_ray):  # noqa: F811
    folder = on_ray[0]
    ray_cells, serial_cells = _cells(folder / "out"), _cells(serial / "out")
    assert sorted(ray_cells) == sorted(serial_cells) == sorted(CELLS)
    for name in CELLS:
        assert outcome(ray_cells[name]["rows"]) == outcome(serial_cells[name]["rows"]), name
        assert ray_cells[name]["hash"] == serial_cells[name]["hash"]
    ray_pooled = json.loads((folder / "out" / "sweep.json").read_text())["pooled"]
    assert ray_pooled == json.loads((serial / "out" / "sweep.json").read_text())["pooled"]


@pytest.mark.timeout(300)
def test_ray_retries_an_exception_and_a_killed_worker_and_reports_a_twice_failed_cell(on_ray):
    _, first, second, lines = on_ray
    assert sorted(first.retried) == sorted(CELLS[:3])
    assert "RuntimeError: injected fault" in first.retried[CELLS[0]]
    assert "worker died" in first.retried[CELLS[1]]
    assert list(first.failed) == [CELLS[2]] and "worker died" in first.failed[CELLS[2]]
    assert sorted(first.cells) == sorted([CELLS[0], CELLS[1], CELLS[3]])  # the others are kept
    assert any(f"cell {CELLS[2]} failed again" in line for line in lines)
    # the rerun skips the three finished cells and runs the failed one
    assert sorted(second.skipped) == sorted([CELLS[0], CELLS[1], CELLS[3]]) and not second.failed


# ---------------------------------------------------------------------------------------------------------
# Seed groups on Ray


@pytest.fixture(scope="module")
def seed_groups(ray_local, tmp_path_factory):
    """Seeds 0 and 1 of the tiny configuration of test_rl_seeds.py, as Ray tasks and serially."""
    root = tmp_path_factory.mktemp("seeds_ray")
    assert rl_main(["train", "--out", str(root / "ray"), "--seeds", "0,1", "--ray", "local", *SEED_TINY]) == 0
    assert rl_main(["train", "--out", str(root / "serial"), "--seeds", "0,1", *SEED_TINY]) == 0
    return root / "ray", root / "serial"


@pytest.mark.timeout(300)
def test_seeds_as_ray_tasks_give_the_serial_results(seed_groups):
    on_ray, serially = seed_groups
    assert sorted(p.name for p in on_ray.iterdir()) == ["seed_0", "seed_1", "seeds.json"]
    assert (on_ray / "seeds.json").read_text() == (serially / "seeds.json").read_text()
    for seed in (0, 1):
        a, b = on_ray / f"seed_{seed}", serially / f"seed_{seed}"
        assert sorted(_files(a)) == sorted(_files(b))  # the same run folder, file by file
        assert _episodes(a) == _episodes(b)
        for name in ("config.json", "evaluations.json"):
            assert (a / name).read_text() == (b / name).read_text(), (seed, name)
        steps = [json.loads((x / "train.json").read_text())["final_evaluation"] for x in (a, b)]
        assert steps[0] == steps[1]
    assert _episodes(on_ray / "seed_0") != _episodes(on_ray / "seed_1")


@pytest.mark.timeout(300)
def test_a_seed_group_resumes_through_ray_and_a_failed_seed_is_named(seed_groups, tmp_path, capsys):
    out = tmp_path / "group"
    shutil.copytree(seed_groups[0], out)
    before = _files(out / "seed_0")
    seed_1 = out / "seed_1"
    shutil.rmtree(seed_1 / "checkpoints" / "step_000000128")  # seed 1 interrupted after its first checkpoint
    (seed_1 / "checkpoints" / "latest.json").write_text('{"checkpoint": "step_000000064", "step": 64}')
    assert rl_main(["train", "--out", str(out), "--resume", "--ray", "local", "--no-progress"]) == 0
    assert _files(out / "seed_0") == before  # finished: left as it was, not sent to Ray
    result = json.loads((seed_1 / "train.json").read_text())
    assert result["steps"] == 128 and result["steps_this_session"] == 64
    assert (seed_1 / "logs" / "part_1" / "progress.csv").is_file()
    assert sorted(p.name for p in (seed_1 / "checkpoints").iterdir()) == [
        "latest.json", "step_000000064", "step_000000128"]  # fmt: skip
    capsys.readouterr()
    # seed 2 joins with a corrupt model: its task fails and the error names seed 2's own folder
    seed_2 = out / "seed_2"
    shutil.copytree(seed_1 / "checkpoints" / "step_000000064", seed_2 / "checkpoints" / "step_000000064")
    config = json.loads((seed_1 / "config.json").read_text()) | {"seed": 2}
    (seed_2 / "config.json").write_text(json.dumps(config))
    state_path = seed_2 / "checkpoints" / "step_000000064" / "state.json"
    state_path.write_text(json.dumps(json.loads(state_path.read_text()) | {"config": config}))
    model = seed_2 / "checkpoints" / "step_000000064" / "model.zip"
    model.write_bytes(b"not a zip")
    (seed_2 / "checkpoints" / "latest.json").write_text('{"checkpoint": "step_000000064", "step": 64}')
    assert _code(["train", "--out", str(out), "--resume", "--seeds", "0-2", "--ray", "local"]) == 2
    err = capsys.readouterr().err
    assert f"seed 2 ({seed_2}): CheckpointError: checkpoint: {model} is not a readable SB3" in err, err
    assert model.read_bytes() == b"not a zip"  # nothing of seed 2 overwritten


@pytest.mark.timeout(60)
def test_bad_ray_options_are_refused_before_anything_is_written(tmp_path, capsys):
    address = f"127.0.0.1:{_closed_port()}"
    out = tmp_path / "group"
    group = ["train", "--out", str(out), "--seeds", "0,1", *SEED_TINY]
    assert _code([*group, "--ray", address]) == 2
    err = capsys.readouterr().err
    assert f"uncertnav-rl: error: --ray {address}: " in err
    assert ("cannot reach a Ray cluster" if ray_available() else "Ray is not installed") in err
    assert _code([*group, "--ray", "local", "--jobs", "2"]) == 2
    assert "Ray runs as many seeds at a time as its cluster has CPUs" in capsys.readouterr().err
    assert _code(["train", "--out", str(out), "--ray", "local", *SEED_TINY]) == 2
    assert "runs the seeds of --seeds as Ray tasks" in capsys.readouterr().err
    assert _code([*group, "--ray", "local", "--torch-threads", "2"]) == 2
    assert "--ray: each seed's Ray task runs on one thread, but torch_threads is 2" in capsys.readouterr().err
    assert not out.exists()
