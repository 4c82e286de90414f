"""benchmarks/reproduce_collision_results.py turns a results.json's recorded config back into the same config."""

import dataclasses
import importlib.util
import json
from pathlib import Path

from uncertnav_env.collision.config import ALL_METHODS, PAPER_METHODS, BenchmarkConfig
from uncertnav_env.survey.viewpoints import ViewpointConfig

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "reproduce_collision_results.py"


def _script():
    spec = importlib.util.spec_from_file_location("reproduce_collision_results", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _recorded(config: BenchmarkConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(config)))  # as results.json records it: lists, not tuples


def test_a_recorded_config_comes_back_equal():
    script = _script()
    for config in (
        BenchmarkConfig(),
        BenchmarkConfig(world="office_floor3", seeds=(1, 2), methods=PAPER_METHODS, drive=False, trips=12),
        BenchmarkConfig(viewpoints=ViewpointConfig(rounds=0), pose_noise_xy=0.05, mc_dropout_passes=8),
    ):
        assert script.config_from_record(_recorded(config)) == (config, [])
    assert BenchmarkConfig().methods == ALL_METHODS


def test_fields_the_code_no_longer_has_are_named():
    record = {**_recorded(BenchmarkConfig(trips=7)), "max_no_plan_pct": 5.0}
    config, dropped = _script().config_from_record(record)
    assert config == BenchmarkConfig(trips=7) and dropped == ["max_no_plan_pct"]


def test_every_committed_collision_result_is_a_config_the_code_can_run():
    """The committed results.json files (the ones the script re-runs) all parse into a valid config."""
    script = _script()
    files = sorted((ROOT / "benchmarks" / "results").glob("collision*/results.json"))
    assert len(files) >= 8
    for path in files:
        config, dropped = script.config_from_record(json.loads(path.read_text())["meta"]["config"])
        assert isinstance(config, BenchmarkConfig) and set(dropped) <= {"max_no_plan_pct"}, path


def test_the_report_follows_the_output_convention(tmp_path, monkeypatch, capsys):
    """A folder given as ``--out`` is refused before any benchmark runs."""
    import pytest

    script = _script()
    monkeypatch.setattr(script, "reproduce", lambda folder: pytest.fail("a benchmark ran"))
    with pytest.raises(SystemExit) as exit_:
        script.main([str(tmp_path), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and f"--out {tmp_path}: is a folder" in err
