"""Benchmark programs that carry a check exit non-zero when it fails."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.timeout(120)
def test_map_integration_exits_non_zero_when_the_kernel_disagrees(monkeypatch, capsys):
    bench = _load("map_integration")
    assert bench.main(["--scans", "4", "--no-timing-check"]) == 0
    capsys.readouterr()
    monkeypatch.setattr(bench, "python_algorithm1", lambda *args: None)  # the reference map stays empty
    assert bench.main(["--scans", "4", "--no-timing-check"]) == 1
    assert "check failed: room_12x8m: kernel and Python reference differ" in capsys.readouterr().err
    monkeypatch.setattr(bench, "TARGET_MS_PER_SCAN", 0.0)
    monkeypatch.setattr(bench, "AGREEMENT_TOL", float("inf"))
    assert bench.main(["--scans", "4"]) == 1
    assert "over the 0.0 ms target" in capsys.readouterr().err


@pytest.mark.timeout(300)
def test_throughput_runs_end_to_end_and_judges_every_target(tmp_path, capsys):
    """The throughput benchmark on a small world and the 12k-solid map world, with tiny counts: every part
    runs, the JSON written to --out is the one printed, and each target is judged against a measured rate."""
    import json

    bench = _load("throughput")
    out = tmp_path / "throughput.json"
    args = ["--world", "teaching_room", "--poses", "8", "--naive-poses", "2", "--tiles", "1", "2"]
    args += ["--env-steps", "40", "--variant-steps", "20", "--resets", "2", "--repeats", "1"]
    args += ["--big-worlds", "map_12k", "--load-repeats", "1", "--out", str(out)]
    result = bench.main(args)
    assert (
        json.loads(out.read_text()) == json.loads(capsys.readouterr().out) == json.loads(json.dumps(result))
    )
    assert {"lidar", "scaling", "big_worlds", "env", "step_variants", "targets"} <= set(result)
    assert [row["world"] for row in result["big_worlds"]] == ["map_12k"]
    lidar, env, big = result["lidar"], result["env"], result["big_worlds"][0]
    expected = {  # target -> (the figure it judges, from its own section of the JSON; the documented target)
        "lidar_rays_per_s": (lidar["ours_native_rays_per_s_per_pose_calls"]["median"], 2e6),
        "speedup_vs_naive_pymunk": (lidar["speedup_per_pose_calls"], 5.0),
        "env_steps_per_s": (env["steps_per_s"]["median"], 1e4),
        "reset_ms": (env["reset_ms"]["median"], 20.0),
        "map_12k_load_s": (big["load_world_s"]["best"], 2.0),
        "map_12k_scan_us": (big["scan_us_per_pose"]["best"], 60.0),
        "map_12k_env_steps_per_s": (big["env"]["steps_per_s"]["best"], 12000.0),
    }
    at_most = {"reset_ms", "map_12k_load_s", "map_12k_scan_us"}  # times; the rest are rates
    on_cpu = {  # the best run over CPU time, reported beside each big-world figure
        "map_12k_load_s": big["load_world_s"]["best_cpu"],
        "map_12k_scan_us": big["scan_us_per_pose"]["best_cpu"],
        "map_12k_env_steps_per_s": big["env"]["steps_per_s"]["best_cpu"],
    }
    assert set(result["targets"]) == set(expected)
    for name, (value, target) in expected.items():
        judged = result["targets"][name]
        assert judged.get("measured", judged.get("measured_best")) == value > 0, name
        assert judged["target"] == target, name
        assert judged["met"] is (value <= target if name in at_most else value >= target), name
        assert judged.get("measured_best_cpu_time") == on_cpu.get(name), name
