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
    assert set(bench.TARGETS) <= set(result["targets"]) and "map_12k_load_s" in result["targets"]
    for judged in result["targets"].values():
        assert isinstance(judged["met"], bool) and judged.get("measured", judged.get("measured_best")) > 0
