"""Scale-out with tiny budgets: ``uncertnav-rl search`` (a grid of hyper-parameters x seeds, one seed group per point,
serially and as Ray tasks on the shared local Ray of conftest.py, with the same per-seed results; resumed; bad
options refused before anything is written; a random sample of the grid), the learning-curve helpers' one public
home, the report of RLlib runs (RLlib 2.60 needs gymnasium 1.2.2: .ci/rllib_check runs that test in its own venv;
here it skips), and the two scaling benchmarks: benchmarks/seed_scaling.py in a tiny version (serial, Ray and
--jobs 2 give every seed the same results) and benchmarks/sweep_scaling.py's time breakdown and --quick cells."""

from __future__ import annotations

import ast
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from test_rl_seeds import TINY, _code, _episodes, _files  # noqa: E402
from test_rllib import TINY as RLLIB_TINY  # noqa: E402
from test_rllib import needs_rllib  # noqa: E402

from uncertnav_env.cli.rl import main  # noqa: E402
from uncertnav_env.evaluation import evaluate  # noqa: E402
from uncertnav_env.rl.config import TrainConfig  # noqa: E402
from uncertnav_env.rl.curve import next_multiple, record_evaluation  # noqa: E402
from uncertnav_env.rl.run_evaluation import evaluate_run  # noqa: E402
from uncertnav_env.rl.search import SearchSpec  # noqa: E402
from uncertnav_env.rl.seeds import read_group  # noqa: E402
from uncertnav_env.stats import iqm, stratified_bootstrap_ci  # noqa: E402

pytestmark = pytest.mark.timeout(300)
ROOT = Path(__file__).resolve().parent.parent
GRID = ["--grid", "learning_rate=[1.0e-4, 1.0e-3]", "--seeds", "0,1", "--reps", "2000"]
SEARCH_ENTRIES = ["config_00", "config_01", "report", "search.json", "summary.json", "summary.md"]


def _search(out: Path, *extra: str) -> int:
    return main(["search", "--out", str(out), *GRID, *TINY, *extra])


@pytest.fixture(scope="module")
def searched(tmp_path_factory):
    """The tiny search serially in this process: 2 learning rates x seeds 0 and 1."""
    out = tmp_path_factory.mktemp("search") / "search"
    assert _search(out) == 0
    return out


def test_the_learning_curve_helpers_have_one_public_home(tmp_path):
    """The SB3 and RLlib trainers import no private name of another module; the curve helpers they share write
    one evaluation's files and replace an earlier evaluation at the same step."""
    for name in ("rllib.py", "training.py", "search.py", "report.py"):
        tree = ast.parse((ROOT / "uncertnav_env" / "rl" / name).read_text())
        private = [(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                   for a in n.names if a.name.startswith("_") and (n.module or "").startswith("uncertnav_env")]  # fmt: skip
        assert private == [], (name, private)
    assert (next_multiple(0, 64), next_multiple(64, 64), next_multiple(65, 64)) == (64, 128, 128)
    assert next_multiple(10, 0) == math.inf
    result = evaluate("go_to_goal", "UncertNavRoomTask-v0", env_kwargs={"max_episode_steps": 20}, episodes=1)
    curve = record_evaluation(tmp_path, [{"step": 64, "old": True}], 64, result)
    curve = record_evaluation(tmp_path, curve, 128, result, final=True)
    assert [e["step"] for e in curve] == [64, 128] and "old" not in curve[0]
    assert json.loads((tmp_path / "evaluations.json").read_text()) == json.loads(json.dumps(curve))
    assert sorted(p.name for p in (tmp_path / "eval").iterdir() if p.suffix == ".json") == [
        "final.json", "step_000000064.json"]  # fmt: skip
    assert (tmp_path / "evaluations.csv").read_text().splitlines()[0].startswith("step,success_rate")


def test_a_search_is_one_seed_group_per_point_with_a_summary(searched, tmp_path, capsys):
    assert sorted(p.name for p in searched.iterdir()) == SEARCH_ENTRIES
    spec = json.loads((searched / "search.json").read_text())
    assert spec["points"] == [{"folder": "config_00", "hyperparameters": {"learning_rate": 1e-4}},
                              {"folder": "config_01", "hyperparameters": {"learning_rate": 1e-3}}]  # fmt: skip
    for k, rate in enumerate((1e-4, 1e-3)):
        config, seeds = read_group(searched / f"config_0{k}")
        assert seeds == (0, 1) and config.hyperparameters["learning_rate"] == rate
        assert config.hyperparameters["n_steps"] == 32  # the --hp options of every point
    # a point's seed is the run `uncertnav-rl train --seed N` gives with the point's value
    single = tmp_path / "single"
    assert main(["train", "--out", str(single), "--seed", "1", "--hp", "learning_rate=1.0e-3", *TINY]) == 0
    point_run = searched / "config_01" / "seed_1"
    assert _episodes(single) == _episodes(point_run)
    assert (single / "evaluations.json").read_text() == (point_run / "evaluations.json").read_text()
    summary = json.loads((searched / "summary.json").read_text())
    assert [p["rank"] for p in summary["points"]] == [1, 2]
    assert sorted(p["folder"] for p in summary["points"]) == ["config_00", "config_01"]
    for point in summary["points"]:
        finals = [json.loads((searched / point["folder"] / f"seed_{s}" / "train.json").read_text())["final_evaluation"]
                  for s in (0, 1)]  # fmt: skip
        success = np.array([[f["success"]["rate"]] for f in finals])
        assert point["seeds"] == [0, 1] and point["success"]["per_seed"] == success[:, 0].tolist()
        assert point["success"]["iqm"] == pytest.approx(iqm(success))
        assert point["success"]["ci95"] == list(stratified_bootstrap_ci(success, reps=2000, seed=0))
        assert point["spl"]["per_seed"] == [f["spl"]["mean"] for f in finals]
    keys = [(-p["success"]["iqm"], -p["spl"]["iqm"]) for p in summary["points"]]
    assert keys == sorted(keys)  # best first
    assert [b["name"] for b in summary["baselines"]] == ["go_to_goal"]
    text = (searched / "summary.md").read_text()
    assert "| rank | folder | learning_rate | success |" in text and "| go_to_goal (heuristic) |" in text
    assert "| config_00 | 0.0001 |" in text and "| config_01 | 0.001 |" in text
    report = json.loads((searched / "report" / "report.json").read_text())
    assert [len(g["policy"]["runs"]) for g in report["groups"]] == [2, 2]
    assert "learning_rate=0.0001" in report["groups"][0]["label"]


@pytest.mark.timeout(300)
def test_a_search_on_ray_gives_the_serial_results(ray_local, searched, tmp_path):
    out = tmp_path / "search"
    assert _search(out, "--ray", "local") == 0
    assert sorted(p.name for p in out.iterdir()) == SEARCH_ENTRIES
    assert (out / "search.json").read_text() == (searched / "search.json").read_text()
    for point in ("config_00", "config_01"):
        for seed in (0, 1):
            a, b = out / point / f"seed_{seed}", searched / point / f"seed_{seed}"
            assert sorted(_files(a)) == sorted(_files(b)) and _episodes(a) == _episodes(b), (point, seed)
            for name in ("config.json", "evaluations.json"):
                assert (a / name).read_text() == (b / name).read_text(), (point, seed, name)
    ray_summary, serial_summary = (json.loads((x / "summary.json").read_text()) for x in (out, searched))
    assert ray_summary["points"] == serial_summary["points"]


def test_a_search_resumes_seed_by_seed_and_its_settings_stay(searched, tmp_path, capsys):
    out = tmp_path / "search"
    shutil.copytree(searched, out)
    before = _files(out / "config_00")
    seed = out / "config_01" / "seed_1"
    shutil.rmtree(seed / "checkpoints" / "step_000000128")  # interrupted after its first checkpoint
    (seed / "checkpoints" / "latest.json").write_text('{"checkpoint": "step_000000064", "step": 64}')
    (seed / "train.json").unlink()
    assert main(["search", "--out", str(out), "--resume", "--no-progress", "--reps", "2000"]) == 0
    assert _files(out / "config_00") == before  # finished: left as it was
    result = json.loads((seed / "train.json").read_text())
    assert result["steps"] == 128 and result["steps_this_session"] == 64
    spec = json.loads((searched / "search.json").read_text())
    assert json.loads((out / "summary.json").read_text())["search"] == spec
    capsys.readouterr()
    for extra, message in [
        (["--grid", "learning_rate=[0.1, 0.2]"], "--resume: goes on with the search's own settings; --grid"),
        (["--steps", "256"], "--steps cannot change them"),
        (["--hp", "n_epochs=2"], "--hp cannot change them"),
    ]:
        assert _code(["search", "--out", str(out), "--resume", *extra]) == 2
        assert message in capsys.readouterr().err, extra


@pytest.mark.timeout(60)
def test_bad_search_options_are_refused_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "search"
    base = ["search", "--out", str(out), "--seeds", "0,1", *TINY]
    cases = [
        ([], "--grid: give at least one hyper-parameter"),
        (["--grid", "learning_rate=0.001"], "--grid learning_rate: expected a list of values"),
        (["--grid", "learning_rate=[0.001, 0.001]"], "--grid learning_rate: a value given twice"),
        (["--grid", "lr=[1, 2]"], "--grid lr=1: unknown ppo hyper-parameter"),
        (["--grid", "learning_rate=[-1.0, 0.001]"], "--grid learning_rate=-1.0: expected a finite number > 0"),
        (["--grid", "n_steps=[32, 64]"], "--grid n_steps: also given by --hp"),
        (["--grid", "learning_rate=[0.1, 0.2]", "--sample", "3"], "--sample: expected an int from 1 to the grid's 2"),
        (["--grid", "learning_rate=[0.1, 0.2]", "--seed", "3"], "--seed 3: a search trains the seeds of --seeds"),
        (["--grid", "learning_rate=[0.1, 0.2]", "--jobs", "2", "--ray", "local"], "jobs 2: Ray runs as many seeds"),
        (["--grid", "learning_rate=[0.1, 0.2]", "--jobs", "2", "--torch-threads", "2"],
         "jobs 2: each seed's worker process runs on one thread, but torch_threads is 2"),
        (["--grid", "learning_rate=[0.1, 0.2]", "--resume"], "--resume: goes on with the search's own settings"),
    ]  # fmt: skip
    for extra, message in cases:
        assert _code([*base, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert "uncertnav-rl: error: " in err and message in err, (extra, err)
        assert not out.exists(), extra
    assert _code(["search", "--out", str(out), "--resume"]) == 2
    assert f"--resume: {out / 'search.json'} does not exist" in capsys.readouterr().err
    assert _code(["search", "--out", str(out), "--grid", "learning_rate=[0.1]", *TINY]) == 2
    assert "--seeds: a search needs the seeds of every point" in capsys.readouterr().err
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert _code([*base, "--grid", "learning_rate=[0.1, 0.2]"]) == 2
    assert "notes.txt" in capsys.readouterr().err and sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_a_random_search_draws_points_of_the_grid():
    base = TrainConfig(env_id="UncertNavRoomTask-v0", hyperparameters={"n_epochs": 1})
    grid = {"learning_rate": [1e-4, 3e-4, 1e-3], "n_steps": [32, 64, 128], "gae_lambda": [0.9, 0.95]}
    full = SearchSpec(base, (0, 1), grid).points()
    assert len(full) == 18 and full[0] == {"learning_rate": 1e-4, "n_steps": 32, "gae_lambda": 0.9}
    assert full[1] == {"learning_rate": 1e-4, "n_steps": 32, "gae_lambda": 0.95}  # the last key fastest
    drawn = SearchSpec(base, (0, 1), grid, sample=5, sample_seed=3)
    points = drawn.points()
    assert len(points) == 5 and all(p in full for p in points)
    assert [full.index(p) for p in points] == sorted(full.index(p) for p in points)  # in the grid's order
    assert points == SearchSpec(base, (0, 1), grid, sample=5, sample_seed=3).points()
    assert points != SearchSpec(base, (0, 1), grid, sample=5, sample_seed=4).points()
    assert SearchSpec.from_dict(json.loads(json.dumps(drawn.to_dict())), "search.json") == drawn
    config = drawn.config(points[0])
    assert config.hyperparameters == {"n_epochs": 1, **points[0]} and config.seed == 0
    with pytest.raises(ValueError, match="--grid: 1000 points, more than 100"):
        SearchSpec(base, (0,), {"learning_rate": [i + 1.0 for i in range(10)], "n_steps": list(range(1, 11)),
                                "gae_lambda": [0.05 * (i + 1) for i in range(10)]})  # fmt: skip


# ---------------------------------------------------------------------------------------------------------
# RLlib runs in the report (.ci/rllib_check runs this test in .venv-rllib)


@needs_rllib
@pytest.mark.timeout(300)
def test_the_report_reads_rllib_runs_as_sb3_runs(ray_local, tmp_path, capsys):
    """Two tiny RLlib PPO runs (seeds 0 and 1) are one row group of the report: per-seed values from their own
    final evaluations, the IQM and its interval, the baseline on the same tasks; re-evaluated (``--episodes``,
    ``--seed``) through ``evaluate_run``, the helper of every run."""
    from uncertnav_env.rl.rllib import evaluate_rllib_run

    runs = [tmp_path / f"rllib_{s}" for s in (0, 1)]
    for seed, run in enumerate(runs):
        assert main(["train", "--out", str(run), "--seed", str(seed), *RLLIB_TINY]) == 0
    out = tmp_path / "report"
    assert main(["report", *map(str, runs), "--out", str(out), "--reps", "2000"]) == 0
    (group,) = json.loads((out / "report.json").read_text())["groups"]
    assert group["label"].startswith("rllib-ppo on UncertNavRoomTask-v0 (") and group["own_evaluation"]
    assert group["policy"]["name"] == "RLLIB-PPO" and [r["seed"] for r in group["policy"]["runs"]] == [0, 1]
    finals = [json.loads((run / "train.json").read_text())["final_evaluation"] for run in runs]
    success = group["policy"]["metrics"]["success"]
    assert success["per_run"] == [f["success"]["rate"] for f in finals]
    assert success["ci95"] == list(stratified_bootstrap_ci(np.array(success["scores"]), reps=2000, seed=0))
    (baseline,) = group["baselines"]
    direct = evaluate("go_to_goal", "UncertNavRoomTask-v0", env_kwargs={"max_episode_steps": 20}, episodes=2,
                      seed=10_000)  # fmt: skip
    assert baseline["per_task"] == [json.loads(json.dumps(direct.summary()))]
    assert "| RLLIB-PPO (IQM of 2) | 0, 1 |" in (out / "report.md").read_text()
    again = tmp_path / "again"
    assert main(["report", *map(str, runs), "--out", str(again), "--episodes", "2", "--seed", "77", "--reps", "2000",
                 "--no-baselines"]) == 0  # fmt: skip
    (group,) = json.loads((again / "report.json").read_text())["groups"]
    for run, row in zip(runs, group["policy"]["metrics"]["success"]["scores"], strict=True):
        mine = evaluate_run(run, episodes=2, seed=77)
        direct = evaluate_rllib_run(run, episodes=2, seed=77)
        assert mine.to_dict()["episodes"] == direct.to_dict()["episodes"]
        assert row == [mine.summary()["success"]["rate"]]


# ---------------------------------------------------------------------------------------------------------
# The scaling benchmarks


@pytest.mark.timeout(300)
def test_seed_scaling_measures_the_three_ways_with_the_same_results(ray_local, tmp_path, capsys):
    import seed_scaling

    out = tmp_path / "seed_scaling.json"
    argv = ["--seeds", "2", "--steps", "128", "--n-envs", "2", "--eval-episodes", "2", "--hp", "n_steps=32",
            "--hp", "batch_size=32", "--hp", "n_epochs=1", "--hp", "net_arch=[16]", "--load", "0", "--out", str(out)]  # fmt: skip
    assert seed_scaling.main(argv) == 0
    result = json.loads(out.read_text())
    assert [(c["load"], c["mode"]) for c in result["cells"]] == [(0, "serial"), (0, "ray"), (0, "jobs2")]
    summary = result["summary"]["0"]
    assert summary["identical"] and summary["ideal_speedup"] == 2.0
    assert summary["target_met"] == (summary["serial_s"] / summary["ray_s"] >= 1.8)
    hashes = {c["mode"]: [c["per_seed"][s]["params_sha256"] for s in ("0", "1")] for c in result["cells"]}
    assert hashes["serial"] == hashes["ray"] == hashes["jobs2"] and hashes["serial"][0] != hashes["serial"][1]
    assert result["config"]["total_steps"] == 128 and result["targets"] == {"serial_over_ray_min": 1.8}
    assert "identical to serial: True" in capsys.readouterr().out


def test_sweep_scaling_breaks_a_cell_down_and_has_quick_cells(tmp_path, monkeypatch):
    import sweep_scaling

    cell = {"meta": {"stage_seconds": {"mapping run": 2.0, "SLAM map": 1.0, "laplace map": 3.0, "costmaps": 0.5,
                                       "trips": 4.0, "figures": 1.5}, "wall_time_s": 13.0},
            "timing": {"cell_s": 15.0}, "rows": [{"plan_ms_per_trip": 2.5, "trips": 400, "run": "seed 0"}] * 2}  # fmt: skip
    first = sweep_scaling.breakdown(cell, first=True)
    assert first == {"mapping_run_s": 2.0, "maps_s": 4.5, "trips_s": 4.0, "planning_s": 2.0, "figures_s": 1.5,
                     "world_and_setup_s": 1.0, "process_start_s": 2.0, "outside_benchmark_s": 0.0}  # fmt: skip
    later = sweep_scaling.breakdown(cell, first=False)
    assert later["process_start_s"] == 0.0 and later["outside_benchmark_s"] == 2.0
    seen = []

    def stop(sweep, *args, **kwargs):
        seen.extend(c.name for c in sweep.cells())
        raise SystemExit(7)

    monkeypatch.setattr(sweep_scaling, "run_sweep", stop)
    with pytest.raises(SystemExit, match="7"):
        sweep_scaling.main(["--quick", "--out", str(tmp_path / "quick.json")])
    assert [n.split("-shipped")[0] for n in seen] == [
        "teaching_room-s0", "teaching_room-s1", "office_floor3-s0", "office_floor3-s1"]  # fmt: skip


def test_more_seeds_than_cpus_share_the_cpus_so_all_run_at_once():
    from uncertnav_env.rl.seeds_ray import task_cpus

    assert task_cpus(2, 2) == task_cpus(1, 64) == task_cpus(5, 64) == 1.0
    assert task_cpus(5, 2) == 0.4 and 5 * task_cpus(5, 2) <= 2
    assert 3 * task_cpus(3, 2) <= 2 < 3 * task_cpus(3, 2) + 0.001  # Ray's 4 decimals: all three fit
