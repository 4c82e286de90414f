"""Command-line options are checked before any work: a bad value, a repeated seed, a conflicting or unused
option is one line ``PROG: error: OPTION VALUE: reason`` with exit 2 and no output folder (uncertnav-benchmark,
uncertnav-sweep, uncertnav-rl train); one registry of map methods serves the benchmark, the sweep and --help;
trips without a plan on a map are that map's result (exit 0), on the SLAM map itself an error (exit 3)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import yaml

from uncertnav_env import collision
from uncertnav_env.cli import rl as rl_cli
from uncertnav_env.cli.benchmark import main as benchmark_main
from uncertnav_env.cli.sweep import main as sweep_main
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap, write_ros_map
from uncertnav_env.rl import config as rl_config
from uncertnav_env.sweep import spec as sweep_spec

pytestmark = pytest.mark.timeout(60)


def _run(main, argv: list[str], capsys) -> tuple[int, str]:
    """Exit status and stderr of ``main(argv)`` (an argparse error exits through SystemExit)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def _refused(main, argv, capsys, prog: str, start: str, out) -> str:
    """Assert ``main(argv)`` exits 2 with one error line starting ``PROG: error: START`` and writes no ``out``."""
    code, err = _run(main, argv, capsys)
    assert code == 2 and f"{prog}: error: {start}" in err and "Traceback" not in err, err
    assert not out.exists()
    return err


@pytest.fixture(scope="module")
def external_maps(tmp_path_factory):
    """A 5 m x 3 m walled room as external maps: SLAM map, ground truth (no invisible obstacle), three goals,
    and an uncertainty map that is occupied everywhere (no trip on it has a plan)."""
    folder = tmp_path_factory.mktemp("maps")
    grid = GridSpec((0.0, 0.0), 0.05, (60, 100))
    walls = np.zeros(grid.shape, np.int8)
    walls[[0, -1], :] = walls[:, [0, -1]] = 100
    write_ros_map(folder / "slam.yaml", RosMap.from_ros_values(walls, grid))
    write_ros_map(folder / "gt.yaml", RosMap.from_ros_values(np.zeros(grid.shape, np.int8), grid))
    write_ros_map(folder / "wall.yaml", RosMap.from_ros_values(np.full(grid.shape, 100, np.int8), grid))
    goals = [{"name": n, "xy": xy} for n, xy in (("a", [1.0, 1.5]), ("b", [4.0, 1.5]), ("c", [2.5, 1.0]))]
    (folder / "goals.yaml").write_text(
        yaml.safe_dump({"format": "uncertnav-goals", "version": 1, "goals": goals})
    )
    return folder


def _external(maps, *more) -> list:
    return ["--slam-map", maps / "slam.yaml", "--ground-truth", maps / "gt.yaml", "--goals", maps / "goals.yaml",
            "--trips", 6, *more]  # fmt: skip


# ---------------------------------------------------------------------------------------------------------
# uncertnav-benchmark: values


@pytest.mark.parametrize("noise", [["nan", "0"], ["-1", "0"], ["0", "inf"]])
def test_pose_noise_must_be_finite_and_not_negative_in_the_benchmark_as_in_the_sweep(tmp_path, capsys, noise):
    out = tmp_path / "out"
    argv = ["--world", "teaching_room", "--pose-noise", *noise, "--out", out]
    err = _refused(
        benchmark_main, argv, capsys, "uncertnav-benchmark", f"--pose-noise {' '.join(noise)}: ", out
    )
    reason = (
        "std [m] must be a finite number >= 0"
        if noise[1] == "0"
        else "std [rad] must be a finite number >= 0"
    )
    assert reason in err
    sweep_file = tmp_path / "sweep.yaml"
    yaml_noise = [{"nan": ".nan", "inf": ".inf"}.get(v, v) for v in noise]
    sweep_file.write_text(f"worlds: [teaching_room]\nseeds: [0]\npose_noise: [[{', '.join(yaml_noise)}]]\n")
    err = _refused(
        sweep_main,
        [sweep_file, "--out", out],
        capsys,
        "uncertnav-sweep",
        f"{sweep_file}: pose_noise[0]: ",
        out,
    )
    assert reason in err  # one check serves both


@pytest.mark.parametrize(
    ("argv", "start", "words"),
    [
        (["--seeds", "3", "3"], "--seeds 3 3: ", "duplicate seed 3"),
        (["--seeds", "0", "1", "--trip-order", "paper"], "--seeds 0 1: ", "same trip order 'paper'"),
        (["--seeds", "-1"], "--seeds -1: ", "integer >= 0"),
        (["--tour-speed", "inf"], "--tour-speed inf: ", "finite number > 0"),
        (["--scan-period", "nan"], "--scan-period nan: ", "finite number > 0"),
        (["--scan-period", "2"], "--scan-period 2: ", "must lie in [0.001, 1] s"),
        (["--viewpoint-rounds", "-1"], "--viewpoint-rounds -1: ", "integer >= 0"),
        (["--mc-dropout-passes", "100000"], "--mc-dropout-passes 100000: ", f"2 to {collision.MAX_MC_DROPOUT_PASSES}"),
        (["--world", "procedural", "--floors", "1000000"], "--floors 1000000: ", f"1 to {collision.MAX_GENERATED_FLOORS}"),
        (["--floors", "3"], "--floors: ", "only with --world procedural"),
        (["--methods", "laplace", "--paper-only"], "--methods and --paper-only", "give one"),
    ],
)  # fmt: skip
def test_bad_benchmark_options_fail_before_the_mapping_run_naming_option_and_value(
    tmp_path, capsys, argv, start, words
):
    out = tmp_path / "out"
    world = [] if "--world" in argv else ["--world", "teaching_room"]
    err = _refused(benchmark_main, [*world, *argv, "--out", out], capsys, "uncertnav-benchmark", start, out)
    assert words in err


def test_a_weights_folder_without_the_methods_files_fails_before_the_mapping_run(tmp_path, capsys):
    out, weights = tmp_path / "out", tmp_path / "weights"
    weights.mkdir()
    (weights / "laplace.pt").write_bytes(b"")  # present (read later); gaussian.pt is missing
    argv = [
        "--world",
        "teaching_room",
        "--methods",
        "laplace",
        "gaussian",
        "--weights",
        weights,
        "--out",
        out,
    ]
    err = _refused(benchmark_main, argv, capsys, "uncertnav-benchmark", f"--weights {weights}: ", out)
    assert "no gaussian.pt (method 'gaussian')" in err and "laplace.pt" not in err
    argv[argv.index(weights)] = tmp_path / "nowhere"
    assert "no folder" in _refused(benchmark_main, argv, capsys, "uncertnav-benchmark", "--weights ", out)


def test_several_seeds_are_distinct_runs():
    """Seeds that give different runs are accepted: with the paper's order only 0 and 1 share a sequence."""
    config = collision.BenchmarkConfig(seeds=(0, 2, 3), trip_order="paper")
    assert config.seeds == (0, 2, 3) and collision.BenchmarkConfig(seeds=(0, 1)).seeds == (0, 1)
    assert [collision.trips.paper_trip_sequence(15, 5, s).tolist() for s in (0, 1)] == [
        collision.trips.paper_trip_sequence(15, 5, 1).tolist()
    ] * 2


# ---------------------------------------------------------------------------------------------------------
# uncertnav-benchmark: conflicting options in the external-maps mode


def test_an_uncertainty_map_name_given_twice_is_an_error(external_maps, tmp_path, capsys):
    out, wall = tmp_path / "out", external_maps / "wall.yaml"
    argv = _external(
        external_maps, "--uncertainty-map", f"a={wall}", "--uncertainty-map", "a=other.yaml", "--out", out
    )
    err = _refused(
        benchmark_main, argv, capsys, "uncertnav-benchmark", "--uncertainty-map a=other.yaml: ", out
    )
    assert f"'a' given twice (first a={wall})" in err


@pytest.mark.parametrize(
    "given",
    [["--world", "office_floor3"], ["--methods", "laplace"], ["--pose-noise", "0.1", "0"],
     ["--weights", "w", "--mc-dropout-passes", "8"]],
)  # fmt: skip
def test_simulator_options_are_an_error_in_the_external_maps_mode(external_maps, tmp_path, capsys, given):
    out = tmp_path / "out"
    argv = _external(external_maps, *given, "--out", out)
    named = ", ".join(a for a in given if a.startswith("--"))
    err = _refused(
        benchmark_main, argv, capsys, "uncertnav-benchmark", f"{named}: simulator-mode option", out
    )
    assert "external-maps mode" in err


# ---------------------------------------------------------------------------------------------------------
# uncertnav-benchmark: exit status


def test_trips_without_a_plan_on_a_method_map_are_its_result_and_exit_0(external_maps, tmp_path, capsys):
    """Like office_floor3's H+ Gaussian map, which closes doors: its trips without a plan are failures in its
    row, shown with a warning, and the run succeeds."""
    out = tmp_path / "out"
    code, err = _run(benchmark_main, _external(external_maps, "--uncertainty-map",
                                               f"wall={external_maps / 'wall.yaml'}", "--out", out), capsys)  # fmt: skip
    assert code == 0, err
    assert "warning: 6 of 6 trips (100.0%) on wall (external map) have no plan" in err and "error" not in err
    rows = {r["key"]: r for r in json.loads((out / "results.json").read_text())["rows"]}
    assert (
        rows["wall"]["no_plan"] == 6 and rows["wall"]["success_pct"] == 0.0 and rows["slam"]["no_plan"] == 0
    )


def test_trips_without_a_plan_on_the_slam_map_exit_3(external_maps, tmp_path, capsys, monkeypatch):
    """The SLAM map's trips always have a plan on maps that pass the goal checks; a run whose SLAM row has
    none (here made so) cannot be right, and exits 3 with a message unless --allow-no-plan."""
    real = collision.run_external_benchmark

    def slam_without_plan(*args):
        rows, paths = real(*args)
        return [{**r, "no_plan": 2} if r["key"] == "slam" else r for r in rows], paths

    monkeypatch.setattr(collision, "run_external_benchmark", slam_without_plan)
    code, err = _run(benchmark_main, _external(external_maps, "--out", tmp_path / "a"), capsys)
    assert code == 3 and "error: trips without a plan on the SLAM map itself: 2 of 6 (seed 0)" in err, err
    assert (
        _run(benchmark_main, _external(external_maps, "--out", tmp_path / "b", "--allow-no-plan"), capsys)[0]
        == 0
    )
    assert (
        collision.slam_rows_without_plan([{"key": "laplace", "no_plan": 5}, {"key": "slam", "no_plan": 0}])
        == []
    )


# ---------------------------------------------------------------------------------------------------------
# One registry of map methods


def test_one_method_registry_serves_the_benchmark_the_sweep_and_the_help(tmp_path, capsys):
    assert sweep_spec.METHODS is collision.METHODS and {"laplace+", "gaussian+"} <= set(collision.METHODS)
    assert set(collision.ALL_METHODS) <= set(collision.METHODS.values())
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text("worlds: [teaching_room]\nseeds: [0]\nmethods: [laplace+, gaussian+]\n")
    assert [m.key for m in sweep_spec.load_sweep(sweep_file).methods] == ["slam", "laplace+", "gaussian+"]
    with pytest.raises(SystemExit) as info:
        benchmark_main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert info.value.code == 0
    for key, method in collision.METHODS.items():
        assert f"{key}: {method.description}" in text


# ---------------------------------------------------------------------------------------------------------
# uncertnav-sweep: generated worlds


@pytest.mark.parametrize(
    "entry", ["procedural:\u00b2", "procedural:\u0663", "procedural:1000000", "procedural:0"]
)
def test_a_bad_procedural_world_count_is_a_sweep_file_error(tmp_path, capsys, entry):
    out, sweep_file = tmp_path / "out", tmp_path / "sweep.yaml"
    sweep_file.write_text(f"worlds: ['{entry}']\nseeds: [0]\n", encoding="utf-8")
    err = _refused(
        sweep_main, [sweep_file, "--out", out], capsys, "uncertnav-sweep", f"{sweep_file}: worlds[0]: ", out
    )
    assert f"'procedural:N' with N from 1 to {collision.MAX_GENERATED_FLOORS} floors, got '{entry}'" in err


def test_generating_floors_shows_progress(capsys):
    worlds = sweep_spec.generate_worlds(2, seed=0)
    assert [w.label for w in worlds] == ["procedural0_0", "procedural0_1"]
    assert "generating floors" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------------------
# uncertnav-rl train --hp

TINY = ["--steps", "64", "--n-envs", "2", "--eval-every", "0", "--checkpoint-every", "0", "--eval-episodes", "1",
        "--env-kwarg", "max_episode_steps=20", "--no-progress", "--no-tensorboard",
        "--hp", "n_steps=32", "--hp", "batch_size=32", "--hp", "n_epochs=1", "--hp", "net_arch=[16]"]  # fmt: skip
"""A run of a few seconds, should a bad value get through."""


@pytest.mark.parametrize(
    ("hp", "words"),
    [
        ("n_steps=0", "integer >= 1, got 0"),
        ("n_steps=abc", "integer >= 1, got 'abc'"),
        ("batch_size=1.5", "integer >= 2, got 1.5"),
        ("net_arch=foo", "list of layer widths"),
        ("net_arch=[64, 0]", "list of layer widths"),
        ("gamma=2", "number in (0, 1], got 2"),
        ("gae_lambda=0", "number in (0, 1], got 0"),
        ("learning_rate=-1", "finite number > 0"),
        ("learning_rate=1e-3", "write a number like 1.0e-3"),
        ("clip_range=0", "finite number > 0"),
        ("ent_coef=-0.1", "finite number >= 0"),
        ("n_step=8", "unknown ppo hyper-parameter"),
    ],
)
def test_a_bad_hyperparameter_names_its_option_before_any_folder(tmp_path, capsys, hp, words):
    out = tmp_path / "run"
    err = _refused(
        rl_cli.main, ["train", "--out", out, *TINY, "--hp", hp], capsys, "uncertnav-rl", f"--hp {hp}: ", out
    )
    assert words in err


def test_ppo_needs_more_than_one_step_per_rollout(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--out", out, *TINY, "--n-envs", "1", "--hp", "n_steps=1"]
    err = _refused(rl_cli.main, argv, capsys, "uncertnav-rl", "--hp n_steps=1: ", out)
    assert "n_steps * n_envs must be > 1" in err


@pytest.mark.parametrize("params", [rl_config.PPOParams, rl_config.SACParams])
def test_every_hyperparameter_is_checked_and_the_defaults_pass(params):
    assert set(params.CHECKS) == {f.name for f in dataclasses.fields(params)}
    params()  # the defaults pass their checks
    with pytest.raises(rl_config.HyperparameterError, match="hyperparameters: gamma: expected a number in"):
        params(gamma=2)


def test_sac_entropy_coefficient_takes_sb3s_forms():
    for good in ("auto", "auto_0.1", 0.0, 0.2):
        rl_config.SACParams(ent_coef=good)
    for bad in ("autox", "auto_0", -1.0, True):
        with pytest.raises(rl_config.HyperparameterError, match="ent_coef"):
            rl_config.SACParams(ent_coef=bad)
    assert rl_config.SACParams(gradient_steps=-1).gradient_steps == -1
    with pytest.raises(rl_config.HyperparameterError, match="gradient_steps: expected an integer >= 1 or -1"):
        rl_config.SACParams(gradient_steps=0)
