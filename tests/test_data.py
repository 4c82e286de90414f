"""Scan collector and dataset format (uncertnav_env.estimator_training.collect)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from uncertnav_env.estimator_training import collect as data_mod
from uncertnav_env.estimator_training.collect import (
    DatasetError,
    collect_split,
    collect_world,
    load_dataset,
    save_dataset,
)
from uncertnav_env.estimator_training.driver import DriveConfig
from uncertnav_env.sensing.lidar import Lidar
from uncertnav_env.world.loader import load_world

N_SCANS = 150


@pytest.fixture(scope="module")
def room():
    return load_world("teaching_room")


@pytest.fixture(scope="module")
def tiny(room):
    return collect_split(
        "train", [("teaching_room", lambda: room, N_SCANS)], seed=5, drive=DriveConfig(segment_scans=50)
    )


def test_collector_is_deterministic(room):
    a = collect_world(room, N_SCANS, np.random.default_rng(1))
    b = collect_world(room, N_SCANS, np.random.default_rng(1))
    c = collect_world(room, N_SCANS, np.random.default_rng(2))
    for k in ("pose", "x", "y", "segment"):
        np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(a["pose"], c["pose"])


def test_collector_records_real_scans(room, tiny):
    """Each record is the lidar's (x, y) at the recorded pose: y is noise-free, x carries the noise."""
    lidar = Lidar(room)
    _, y_ref = lidar.scan(tiny.pose.astype(np.float64))
    np.testing.assert_allclose(tiny.y, y_ref, atol=1e-4)  # poses are stored as float32
    x_clean, _ = lidar.scan(tiny.pose.astype(np.float64))
    returned = x_clean < lidar.config.max_range
    noise = (tiny.x - x_clean)[returned]
    assert 0.005 < noise.std() < 0.02  # noise_std = 0.01 m
    assert np.all(tiny.y <= x_clean + 1e-4)  # eq. 1: y <= x before noise


def test_collector_drives_around(room, tiny):
    """The robot moves (trips, not standing still), stays clear of obstacles and sees invisible ones."""
    step = np.hypot(*np.diff(tiny.pose[:, :2].astype(np.float64), axis=0).T)
    assert step.mean() > 0.03  # record_every 3 steps of 0.1 s at >= 0.3 m/s cruise, minus turns
    spread = tiny.pose[:, :2].max(axis=0) - tiny.pose[:, :2].min(axis=0)
    assert np.all(spread > 1.5)
    assert tiny.y.min() > 0.15  # the robot (radius 0.18 m) never sits inside something
    assert np.mean(tiny.x > tiny.y + 0.05) > 0.01  # glass / table tops in view
    np.testing.assert_array_equal(tiny.segment, np.arange(N_SCANS) // 50)


def test_drive_config_validation():
    with pytest.raises(ValueError, match="cruise_speed"):
        DriveConfig(cruise_speed=(0.5, 0.1))
    with pytest.raises(ValueError, match="record_every"):
        DriveConfig(record_every=0)


def test_collect_world_bad_start(room):
    with pytest.raises(ValueError, match="start"):
        collect_world(room, 2, np.random.default_rng(0), start="nowhere")


def test_save_load_round_trip(tmp_path, tiny):
    path = tmp_path / "train.npz"
    save_dataset(tiny, path)
    back = load_dataset(path)
    for k in ("pose", "x", "y", "world", "segment"):
        np.testing.assert_array_equal(getattr(back, k), getattr(tiny, k))
        assert getattr(back, k).dtype == getattr(tiny, k).dtype
    assert back.metadata == json.loads(json.dumps(tiny.metadata))
    assert back.metadata["format"] == "uncertnav-scans" and back.metadata["version"] == 1
    assert back.metadata["worlds"][0]["name"] == "teaching_room"
    assert back.metadata["lidar"]["n_beams"] == 128
    assert math.isclose(back.max_range, 10.0)
    assert len(back) == N_SCANS
    sub = back.subset(np.arange(10))
    assert len(sub) == 10 and sub.metadata is back.metadata


def _write(path, arrays):
    np.savez(path, **arrays)


def test_load_validation_names_file_and_array(tmp_path, tiny):
    path = tmp_path / "d.npz"
    save_dataset(tiny, path)
    good = dict(np.load(path))

    with pytest.raises(DatasetError, match=r"missing\.npz: dataset file not found"):
        load_dataset(tmp_path / "missing.npz")
    (tmp_path / "garbage.npz").write_bytes(b"\x00" * 100)
    with pytest.raises(DatasetError, match=r"garbage\.npz: not a readable \.npz"):
        load_dataset(tmp_path / "garbage.npz")

    cases = {
        "x: expected dtype float32": {**good, "x": good["x"].astype(np.float64)},
        r"y: expected shape \(150, 128\)": {**good, "y": good["y"][:, :64]},
        "missing array": {k: v for k, v in good.items() if k != "pose"},
        "pose: contains NaN": {**good, "pose": np.full_like(good["pose"], np.nan)},
        r"x: values outside \[0, max_range": {**good, "x": good["x"] + 20},
        "metadata.version": {**good, "metadata": np.array(json.dumps({**tiny.metadata, "version": 9}))},
        "metadata: not valid JSON": {**good, "metadata": np.array("{oops")},
        "world: indices outside": {**good, "world": good["world"] + 3},
    }
    for i, (message, arrays) in enumerate(cases.items()):
        bad = tmp_path / f"bad{i}.npz"
        _write(bad, arrays)
        with pytest.raises(DatasetError, match=rf"bad{i}\.npz: .*{message}"):
            load_dataset(bad)


def test_save_is_atomic(tmp_path, tiny, monkeypatch):
    """An interrupted write leaves the previous file intact and no temporary file behind."""
    path = tmp_path / "train.npz"
    save_dataset(tiny, path)
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(
        data_mod.np, "savez_compressed", lambda buf, **arrays: (buf.write(b"partial"), boom())
    )
    with pytest.raises(KeyboardInterrupt):
        save_dataset(tiny.subset(np.arange(5)), path)
    assert path.read_bytes() == before
    monkeypatch.undo()

    import uncertnav_env.atomic as atomic

    real_replace = atomic.os.replace

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        save_dataset(tiny.subset(np.arange(5)), path)
    monkeypatch.setattr(atomic.os, "replace", real_replace)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["train.npz"]
    assert len(load_dataset(path)) == N_SCANS


def test_collect_datasets_writes_three_splits(tmp_path):
    """The full pipeline on a toy budget, on the real floors (nothing mocked): independent seeds per split, a
    procedural office plus the two built-in floors for training, the validation floors as specified, and every
    recorded true distance is the lidar's on the floor the metadata names."""
    paths = data_mod.collect_datasets(
        tmp_path, seed=3, n_train=60, n_val=20, n_generated=1, show_progress=False
    )
    assert sorted(paths) == ["train", "val2f", "val3f"]
    train, v2, v3 = (load_dataset(paths[k]) for k in ("train", "val2f", "val3f"))
    assert len(train) == 60 and len(v2) == 20 and len(v3) == 20
    assert [w["source"] for w in train.metadata["worlds"]] == ["training_floor(3, 0)", *data_mod.TRAIN_FLOORS]
    assert train.metadata["worlds"][0]["name"].startswith("office_")
    assert v2.metadata["worlds"][0]["source"] == "university_floor"
    assert v3.metadata["worlds"][0]["source"] == "office_floor3"
    for split in (train, v2, v3):
        for index, info in enumerate(split.metadata["worlds"]):
            if info["source"].startswith("training_floor"):
                floor = data_mod.training_floor(3, 0)
            else:
                floor = load_world(info["source"])
            assert info["name"] == floor.name
            rows = split.world == index
            assert rows.sum() == info["scans"] > 0
            _, y = Lidar(floor).scan(split.pose[rows].astype(np.float64))
            np.testing.assert_allclose(split.y[rows], y, atol=1e-4)  # poses are stored as float32
    assert train.metadata["seed"] == v2.metadata["seed"] == 3
    assert len({train.metadata["split_seed"], v2.metadata["split_seed"], v3.metadata["split_seed"]}) == 3


def test_training_floors_are_diverse_and_disjoint_from_held_out_floor_seeds():
    """The collector's floors are floor seed TRAIN_FLOOR_SEED_BASE + seed of the env's numbering, built with
    the diverse configuration; floor seeds below the base (the env's, the generalisation benchmark's) give
    other floors."""
    from uncertnav_env.world.generate.config import DIVERSE_OFFICE, TRAIN_FLOOR_SEED_BASE
    from uncertnav_env.world.generate.office import generate_office

    base = TRAIN_FLOOR_SEED_BASE
    floor = data_mod.training_floor(0, 1)
    expected = generate_office(np.random.default_rng([base, 1]), DIVERSE_OFFICE)
    assert floor.spec == expected.spec
    held_out = {generate_office(np.random.default_rng([s, 1]), DIVERSE_OFFICE).name for s in (0, 1, base - 1)}
    assert floor.name not in held_out
    with pytest.raises(ValueError, match="seed"):
        data_mod.training_floor(base, 0)
    with pytest.raises(ValueError, match="seed"):
        data_mod.training_floor(-1, 0)
