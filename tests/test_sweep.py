"""uncertnav-sweep: a tiny sweep (2 worlds x 2 seeds, 5 trips, SLAM and Laplace maps) serially: per-cell JSON,
pooled table, hashed cells skipped on a rerun, a failed cell retried once and reported by name; bad sweep files
and Ray addresses rejected before anything runs. The same sweep on Ray: test_sweep_ray.py."""

from __future__ import annotations

import json
import shutil
import socket
from pathlib import Path

import pytest
import yaml
from filelock import FileLock

from uncertnav_env.cli.sweep import main as sweep_main
from uncertnav_env.stats import wilson_interval
from uncertnav_env.sweep.executors import SerialExecutor, ray_available
from uncertnav_env.sweep.run import run_sweep
from uncertnav_env.sweep.spec import generate_worlds, load_sweep
from uncertnav_env.sweep.worker import RESULT_FILES, outcome
from uncertnav_env.world.loader import WORLDS_DIR

TINY = {
    "worlds": ["teaching_room", "rooms/room_b.yaml"],
    "seeds": [0, 1],
    "methods": ["slam", "laplace"],
    "trips": 5,
    "drive": False,
}
CELLS = [f"{w}-s{s}-shipped-n0_0" for w in ("teaching_room", "room_b") for s in (0, 1)]


def _write_tiny(folder: Path, spec: dict = TINY) -> Path:
    """The tiny sweep file, with a second world: the teaching room with one goal moved (a world file)."""
    (folder / "rooms").mkdir(parents=True, exist_ok=True)
    room = yaml.safe_load((WORLDS_DIR / "teaching_room.yaml").read_text())
    room["name"] = "room_b"
    room["goals"][2]["xy"] = [8.5, 2.0]
    (folder / "rooms" / "room_b.yaml").write_text(yaml.safe_dump(room, sort_keys=False))
    (folder / "tiny.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    return folder / "tiny.yaml"


def _shared(tmp_path_factory, worker_id: str, name: str, make):
    """Run ``make(folder)`` once per test session, whichever xdist worker asks first (the others wait on a file
    lock and reuse its folder)."""
    root = tmp_path_factory.getbasetemp()
    if worker_id != "master":
        root = root.parent
    folder = root / name
    with FileLock(str(root / f"{name}.lock")):
        if not (folder / "done").exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            make(folder)
            (folder / "done").write_text("")
    return folder


def _quiet(line: str) -> None:
    pass


@pytest.fixture(scope="module")
def serial(tmp_path_factory, worker_id):
    """The tiny sweep, run serially in this process; returns its folder (sweep file, ``out/``)."""

    def make(folder: Path) -> None:
        sweep = load_sweep(_write_tiny(folder))
        run_sweep(sweep, folder / "out", SerialExecutor(), log=_quiet)

    return _shared(tmp_path_factory, worker_id, "sweep_serial", make)


def _cells(out: Path) -> dict[str, dict]:
    return {
        d["name"]: d for d in map(json.loads, map(Path.read_text, sorted((out / "cells").glob("*.json"))))
    }


class _NoRun(SerialExecutor):
    def submit(self, cell, attempt, fault=None):
        raise AssertionError(f"cell {cell.name} ran again")


@pytest.mark.timeout(120)
def test_serial_sweep_writes_cells_and_pools_them_with_wilson_intervals(serial):
    out = serial / "out"
    cells = _cells(out)
    assert sorted(cells) == sorted(CELLS)
    for c in cells.values():
        assert [r["key"] for r in c["rows"]] == ["slam", "laplace"]
        assert all(r["trips"] == 5 for r in c["rows"])
        assert (out / c["folder"] / "results.json").is_file() and (out / c["folder"] / "maps").is_dir()
        assert json.loads((out / c["folder"] / "results.json").read_text())["rows"] == c["rows"]
    summary = json.loads((out / "sweep.json").read_text())
    assert [c["status"] for c in summary["cells"]] == ["done"] * 4 and not summary["failed"]
    pooled = {(r["world"], r["key"]): r for r in summary["pooled"]}
    assert sorted(pooled) == sorted(
        (w, k) for w in ("teaching_room", "room_b", "all") for k in ("slam", "laplace")
    )
    for (world, key), row in pooled.items():
        rows = [
            r for c in cells.values() if world in ("all", c["world"]) for r in c["rows"] if r["key"] == key
        ]
        assert row["cells"] == len(rows) == (4 if world == "all" else 2)
        assert row["trips"] == sum(r["trips"] for r in rows)
        k = sum(r["collisions"] for r in rows)
        assert row["collisions"] == k and row["collisions_pct"] == pytest.approx(100 * k / row["trips"])
        assert row["collisions_ci95"] == pytest.approx([100 * v for v in wilson_interval(k, row["trips"])])
        success = sum(r["success_pct"] * r["trips"] / 100 for r in rows)
        assert row["success"] == pytest.approx(success)  # success = planned and no invisible hit
        assert row["spl"] == pytest.approx(sum(r["spl"] * r["trips"] for r in rows) / row["trips"])
    table = (out / "table.md").read_text()
    assert "**all worlds**" in table and table.count("\n| ") == 6  # 6 rows after the header


@pytest.mark.timeout(60)
def test_rerun_skips_hashed_finished_cells_and_a_changed_setting_changes_the_hash(serial, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(serial / "out", out)
    sweep = load_sweep(serial / "tiny.yaml")
    result = run_sweep(sweep, out, _NoRun(), log=_quiet)
    assert sorted(result.skipped) == sorted(CELLS) and not result.failed
    before = json.loads((serial / "out" / "sweep.json").read_text())["pooled"]
    assert result.pooled == before
    hashes = {c.name: c.hash for c in sweep.cells()}
    assert len(set(hashes.values())) == 4
    assert hashes == {c.name: c.hash for c in load_sweep(serial / "tiny.yaml").cells()}  # stable
    changed = {c.name: c.hash for c in load_sweep(serial / "tiny.yaml", trips=6).cells()}
    assert all(changed[n] != hashes[n] for n in hashes)
    room = serial / "rooms" / "room_b.yaml"
    edited = tmp_path / "edited"
    shutil.copytree(serial, edited, ignore=shutil.ignore_patterns("out"))
    data = yaml.safe_load(room.read_text())
    data["goals"][2]["xy"] = [8.5, 2.1]
    (edited / "rooms" / "room_b.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    moved = {c.name: c.hash for c in load_sweep(edited / "tiny.yaml").cells()}
    assert [n for n in hashes if moved[n] != hashes[n]] == CELLS[2:]  # only the edited world's cells


@pytest.mark.timeout(120)
def test_a_failed_cell_is_retried_once_and_reported_by_name_the_others_kept(tmp_path):
    spec = {**TINY, "worlds": ["teaching_room"], "methods": ["slam"], "trips": 2}
    sweep = load_sweep(_write_tiny(tmp_path, spec))
    lines: list[str] = []
    once, twice = "teaching_room-s0-shipped-n0_0", "teaching_room-s1-shipped-n0_0"
    faults = {once: ["raise"], twice: ["raise", "raise"]}
    result = run_sweep(sweep, tmp_path / "out", SerialExecutor(), faults=faults, log=lines.append)
    assert sorted(result.retried) == sorted([once, twice])
    assert list(result.failed) == [twice] and "RuntimeError: injected fault" in result.failed[twice]
    assert list(result.cells) == [once]
    assert any(f"cell {once} failed" in line and "retrying once" in line for line in lines)
    assert any(f"cell {twice} failed again" in line for line in lines)
    summary = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert {c["name"]: c["status"] for c in summary["cells"]} == {once: "done", twice: "failed"}
    assert f"**Failed cell** {twice}" in (tmp_path / "out" / "table.md").read_text()
    again = run_sweep(sweep, tmp_path / "out", SerialExecutor(), log=_quiet)  # runs only the failed one
    assert again.skipped == [once] and sorted(again.cells) == sorted([once, twice]) and not again.failed


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


BAD = [
    ("worlds: [teaching_room\n", "<yaml>", "not valid YAML"),
    ("- a list\n", "<top>", "mapping"),
    ("worlds: [teaching_room]\nseeds: [0]\ntrip: 5\n", "trip", "unknown field"),
    ("seeds: [0]\n", "worlds", "missing required field"),
    ("worlds: [nowhere_floor]\nseeds: [0]\n", "worlds[0]", "unknown world 'nowhere_floor'"),
    ("worlds: [teaching_room, missing.yaml]\nseeds: [0]\n", "worlds[1]", "no world file"),
    ("worlds: ['procedural:x']\nseeds: [0]\n", "worlds[0]", "procedural:N"),
    ("worlds: [teaching_room]\nseeds: [0, zero]\n", "seeds[1]", "integer"),
    ("worlds: [teaching_room]\nseeds: [0, 0]\n", "seeds[1]", "duplicate"),
    ("worlds: [teaching_room]\nseeds: [-1]\n", "seeds[0]", ">= 0"),
    ("worlds: [teaching_room]\nseeds: [0]\nmethods: [slam, ours]\n", "methods[1]", "unknown method 'ours'"),
    ("worlds: [teaching_room]\nseeds: [0]\nweights: [nofolder]\n", "weights[0]", "no weights folder"),
    ("worlds: [teaching_room]\nseeds: [0]\nweights: [empty]\n", "weights[0]", "gaussian.pt: weights file not found"),
    ("worlds: [teaching_room]\nseeds: [0]\npose_noise: [[0.1]]\n", "pose_noise[0]", "xy std"),
    ("worlds: [teaching_room]\nseeds: [0]\ntrips: 0\n", "trips", "at least 1"),
    ("worlds: [teaching_room]\nseeds: [0]\nformat: uncertnav-world\n", "format", "uncertnav-sweep"),
]  # fmt: skip


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("text", "field", "message"), BAD, ids=[b[1] for b in BAD])
def test_a_bad_sweep_file_is_an_error_naming_file_and_field_before_anything_runs(
    tmp_path, capsys, text, field, message
):
    (tmp_path / "empty").mkdir()
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert sweep_main([str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"uncertnav-sweep: error: {path}: {field}: ") and message in err, err
    assert not (tmp_path / "out" / "cells").exists()


@pytest.mark.timeout(60)
def test_an_unreachable_ray_address_is_an_error_before_anything_runs(tmp_path, capsys):
    sweep = _write_tiny(tmp_path)
    address = f"127.0.0.1:{_closed_port()}"
    assert sweep_main([str(sweep), "--ray", address, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"uncertnav-sweep: error: --ray {address}: ")
    assert ("cannot reach" if ray_available() else "Ray is not installed") in err
    assert sweep_main([str(sweep), "--ray", "nowhere", "--out", str(tmp_path / "out")]) == 2
    assert "expected auto, local, HOST:PORT" in capsys.readouterr().err or not ray_available()
    assert not (tmp_path / "out").exists()


@pytest.mark.timeout(60)
def test_procedural_worlds_are_generated_from_the_seed_and_saved(tmp_path):
    (tmp_path / "s.yaml").write_text("worlds: ['procedural:1']\nseeds: [0]\nprocedural_seed: 7\n")
    sweep = load_sweep(tmp_path / "s.yaml", generated_dir=tmp_path / "worlds")
    (world,) = sweep.worlds
    assert world.label == "procedural7_0" and world.builtin is None
    assert (tmp_path / "worlds" / "procedural7_0.yaml").read_text() == world.text
    assert generate_worlds(1, 7)[0].text == world.text
    assert generate_worlds(1, 8)[0].text != world.text
    assert sweep.cells()[0].name == "procedural7_0-s0-shipped-n0_0"


@pytest.mark.timeout(120)
def test_the_command_runs_a_sweep_and_results_only_keeps_just_the_results(tmp_path, capsys):
    spec = {**TINY, "worlds": ["teaching_room"], "seeds": [3], "methods": ["slam"]}
    sweep = _write_tiny(tmp_path, spec)
    assert sweep_main([str(sweep), "--out", str(tmp_path / "out"), "--trips", "2", "--results-only"]) == 0
    printed = capsys.readouterr().out
    assert "| teaching_room | SLAM only |" in printed and "table: " in printed
    (folder,) = [p for p in (tmp_path / "out" / "cells").iterdir() if p.is_dir()]
    assert sorted(p.name for p in folder.iterdir()) == sorted(RESULT_FILES)
    assert json.loads((folder / "results.json").read_text())["rows"][0]["trips"] == 2


@pytest.mark.timeout(120)
def test_a_weights_folder_is_sent_to_the_cell_and_equal_weights_give_equal_results(serial, tmp_path):
    from uncertnav_env.models.estimators import weights_path

    (tmp_path / "mine").mkdir()
    shutil.copy(weights_path("laplace"), tmp_path / "mine" / "laplace.pt")
    spec = {**TINY, "worlds": ["teaching_room"], "seeds": [0], "weights": ["mine"]}
    sweep = load_sweep(_write_tiny(tmp_path, spec))
    (cell,) = sweep.cells()
    assert cell.name == "teaching_room-s0-mine-n0_0" and set(cell.weights.files) == {"laplace.pt"}
    result = run_sweep(sweep, tmp_path / "out", log=_quiet)
    shipped = _cells(serial / "out")["teaching_room-s0-shipped-n0_0"]
    assert outcome(result.cells[cell.name]["rows"]) == outcome(shipped["rows"])
    assert cell.hash == shipped["hash"]  # the same bytes: the same content hash
