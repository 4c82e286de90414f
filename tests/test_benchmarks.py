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
