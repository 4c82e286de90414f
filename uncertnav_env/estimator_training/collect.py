"""Scan datasets for training H and U: a seeded teleop-like collector and the on-disk format.

The collector (:func:`collect_world`) drives the simulated robot (:class:`~uncertnav_env.physics.Physics`)
through a world the way an operator would when recording a dataset (paper section IV-A; the driver is
:mod:`uncertnav_env.estimator_training.driver`). Every ``record_every``-th physics step it records the
pose, the noisy laser ``x`` and the true distance ``y`` of :class:`~uncertnav_env.sensing.lidar.Lidar`.

:func:`collect_datasets` writes the three splits of the paper's setup: ``train`` (procedural offices from
:func:`~uncertnav_env.world.generate.generate_office` plus the built-in floors ``university_floor`` and
``office_floor3``) and the validation sets ``val2f`` (``university_floor``) and ``val3f``
(``office_floor3``), recorded on separate trajectories from independent seeds and never used for training.

Seed ranges: the generated training floors (:func:`training_floor`) use the diverse generator configuration
:data:`~uncertnav_env.world.generate.DIVERSE_OFFICE` on procedural floor seed ``TRAIN_FLOOR_SEED_BASE + seed``
(:data:`~uncertnav_env.world.generate.config.TRAIN_FLOOR_SEED_BASE`; 1,000,000 for the shipped data, dataset seed
0), floor ``i`` from ``default_rng([floor seed, i])`` as the env's ``floor_seed`` numbers them. Floor seeds ``0 <= floor_seed < 1,000,000`` are therefore held out from
training: the env's procedural floors and the generalisation benchmark use them.

Dataset file (``<split>.npz``, numpy ``savez_compressed``, written atomically; format
``"uncertnav-scans"`` version 1), M scans of N beams:

=============  ============  ==========  ========================================================
array          shape         dtype       meaning
=============  ============  ==========  ========================================================
``pose``       (M, 3)        float32     robot pose (x [m], y [m], yaw [rad])
``x``          (M, N)        float32     noisy laser ranges [m] at the scan height; no return = max range
``y``          (M, N)        float32     true robot-to-obstacle distance [m] (paper eq. 1), noise-free
``world``      (M,)          int16       index into ``metadata["worlds"]``
``segment``    (M,)          int32       trajectory segment (consecutive scans of one world); hold-out splits
                                         take whole segments so correlated neighbours never straddle them
``metadata``   ()            str (JSON)  ``format``, ``version``, ``split``, ``seed``, ``worlds`` (name, seed,
                                         scans), ``lidar`` / ``robot`` / ``drive`` configs, ``dt`` [s]
=============  ============  ==========  ========================================================

:func:`load_dataset` validates all of it and names the file (and array) in every error.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uncertnav_env.atomic import atomic_write_bytes
from uncertnav_env.estimator_training.driver import DriveConfig, Driver
from uncertnav_env.physics import Physics
from uncertnav_env.robot import RobotConfig
from uncertnav_env.safe_io import check_archive, parse_json
from uncertnav_env.sensing.lidar import Lidar, LidarConfig
from uncertnav_env.world.generate.config import (
    DIVERSE_OFFICE,
    DIVERSE_VARIED_OFFICE,
    TRAIN_FLOOR_SEED_BASE,
    without_cells,
)
from uncertnav_env.world.generate.office import generate_office
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.model import World

DATASET_FORMAT = "uncertnav-scans"
DATASET_VERSION = 1
TRAIN_FLOORS = ("university_floor", "office_floor3")
VALIDATION_FLOORS = {"val2f": "university_floor", "val3f": "office_floor3"}
"""The paper's Val2F / Val3F: new trajectories in the two training floors."""


class DatasetError(ValueError):
    """A dataset file is missing or malformed; the message names the file and the array or field."""

    def __init__(self, path: os.PathLike[str] | str, message: str):
        self.path = str(path)
        super().__init__(f"{self.path}: {message}")


@dataclass(frozen=True)
class ScanDataset:
    """Arrays of one dataset split (see the module docstring) and its metadata."""

    pose: np.ndarray
    x: np.ndarray
    y: np.ndarray
    world: np.ndarray
    segment: np.ndarray
    metadata: dict

    def __len__(self) -> int:
        return len(self.x)

    @property
    def max_range(self) -> float:
        """Lidar max range [m] the data was recorded with."""
        return float(self.metadata["lidar"]["max_range"])

    def subset(self, index: np.ndarray) -> ScanDataset:
        """The scans at ``index`` (metadata shared)."""
        return ScanDataset(
            self.pose[index],
            self.x[index],
            self.y[index],
            self.world[index],
            self.segment[index],
            self.metadata,
        )


def collect_world(
    world: World,
    n_scans: int,
    rng: np.random.Generator,
    lidar_config: LidarConfig | None = None,
    robot: RobotConfig | None = None,
    drive: DriveConfig | None = None,
    start: str = "random",
) -> dict[str, np.ndarray]:
    """Drive through ``world`` and record ``n_scans`` scans: arrays ``pose``, ``x``, ``y``, ``segment``
    (segments numbered from 0). ``start`` is ``"random"`` (a random reachable place, random heading) or
    ``"world"`` (the world's start pose). Configs default to ``LidarConfig()``, ``RobotConfig()``,
    ``DriveConfig()``. Same ``rng`` state -> same data."""
    lidar_config, robot, drive = lidar_config or LidarConfig(), robot or RobotConfig(), drive or DriveConfig()
    lidar = Lidar(world, lidar_config, robot.height)
    physics = Physics(world, robot, drive.dt)
    driver = Driver(world, lidar, drive, robot, rng)
    if start == "random":
        cell = int(driver.planner.cells[int(rng.integers(len(driver.planner.cells)))])
        physics.reset((*driver.planner.centre(cell), float(rng.uniform(-math.pi, math.pi))))
    elif start != "world":
        raise ValueError(f"start: expected 'random' or 'world', got {start!r}")
    driver.new_trip(physics.pose)
    n = lidar_config.n_beams
    pose = np.empty((n_scans, 3), np.float32)
    xs = np.empty((n_scans, n), np.float32)
    ys = np.empty((n_scans, n), np.float32)
    step = 0
    m = 0
    while m < n_scans:
        p = physics.pose
        x, y = lidar.scan(p, rng)
        if step % drive.record_every == 0:
            pose[m], xs[m], ys[m] = p, x, y
            m += 1
        physics.step(*driver.command(p, y))
        step += 1
    segment = (np.arange(n_scans) // drive.segment_scans).astype(np.int32)
    return {"pose": pose, "x": xs, "y": ys, "segment": segment}


# ---------------------------------------------------------------------------------------------------------
# Datasets


def _config_dict(config: Any) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(config).items()}


def collect_split(
    split: str,
    worlds: Iterable[tuple[str, Callable[[], World], int]],
    seed: int,
    lidar_config: LidarConfig | None = None,
    robot: RobotConfig | None = None,
    drive: DriveConfig | None = None,
    progress: Callable[[int], None] | None = None,
) -> ScanDataset:
    """Collect one split from ``(label, make_world, n_scans)`` entries; each world's trajectory is driven
    with its own generator spawned from ``seed``. ``progress`` is called with the scans of each world."""
    lidar_config, robot, drive = lidar_config or LidarConfig(), robot or RobotConfig(), drive or DriveConfig()
    parts, infos = [], []
    entries = list(worlds)
    children = np.random.SeedSequence(seed).spawn(len(entries))
    segment0 = 0
    for i, ((label, make_world, n_scans), child) in enumerate(zip(entries, children, strict=True)):
        world = make_world()
        data = collect_world(world, n_scans, np.random.default_rng(child), lidar_config, robot, drive)
        data["world"] = np.full(n_scans, i, np.int16)
        data["segment"] = data["segment"] + segment0
        segment0 = int(data["segment"].max()) + 1
        parts.append(data)
        infos.append(
            {"name": world.name, "source": label, "spawn_key": list(child.spawn_key), "scans": n_scans}
        )
        if progress:
            progress(n_scans)
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in ("pose", "x", "y", "world", "segment")}
    metadata = {
        "format": DATASET_FORMAT,
        "version": DATASET_VERSION,
        "split": split,
        "split_seed": seed,
        "worlds": infos,
        "lidar": _config_dict(lidar_config),
        "robot": _config_dict(robot),
        "drive": _config_dict(drive),
        "dt": drive.dt,
    }
    return ScanDataset(**arrays, metadata=metadata)


def save_dataset(dataset: ScanDataset, path: os.PathLike[str] | str) -> None:
    """Write ``dataset`` as ``.npz`` atomically (an interrupted run never leaves a partial file)."""
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        pose=dataset.pose,
        x=dataset.x,
        y=dataset.y,
        world=dataset.world,
        segment=dataset.segment,
        metadata=np.array(json.dumps(dataset.metadata)),
    )
    atomic_write_bytes(Path(path), buf.getvalue())


_ARRAYS = {"pose": np.float32, "x": np.float32, "y": np.float32, "world": np.int16, "segment": np.int32}


def load_dataset(path: os.PathLike[str] | str) -> ScanDataset:
    """Read and validate a dataset file; :class:`DatasetError` names the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(path, "dataset file not found")
    check_archive(
        path, error=lambda _, __, message: DatasetError(path, f"not a readable .npz file ({message})")
    )
    try:
        with np.load(path, allow_pickle=False) as npz:
            raw = {k: npz[k] for k in npz.files}
    except Exception as exc:  # zipfile/numpy raise many types for truncated or garbled files
        raise DatasetError(path, f"not a readable .npz file ({type(exc).__name__}: {exc})") from exc
    missing = sorted((set(_ARRAYS) | {"metadata"}) - set(raw))
    if missing:
        raise DatasetError(path, f"missing array(s) {', '.join(missing)}")
    metadata = parse_json(
        str(raw["metadata"]),
        str(path),
        error=lambda _, __, message: DatasetError(path, f"metadata: {message}"),
    )
    if not isinstance(metadata, dict) or metadata.get("format") != DATASET_FORMAT:
        raise DatasetError(path, f"metadata.format: expected {DATASET_FORMAT!r}")
    if metadata.get("version") != DATASET_VERSION:
        raise DatasetError(
            path, f"metadata.version: unsupported {metadata.get('version')!r} (reads {DATASET_VERSION})"
        )
    for key in ("lidar", "worlds", "split"):
        if key not in metadata:
            raise DatasetError(path, f"metadata.{key}: missing")
    for name, dtype in _ARRAYS.items():
        if raw[name].dtype != dtype:
            raise DatasetError(path, f"{name}: expected dtype {np.dtype(dtype).name}, got {raw[name].dtype}")
    m = len(raw["x"])
    n = int(metadata["lidar"]["n_beams"])
    max_range = float(metadata["lidar"]["max_range"])
    shapes = {"pose": (m, 3), "x": (m, n), "y": (m, n), "world": (m,), "segment": (m,)}
    for name, shape in shapes.items():
        if raw[name].shape != shape:
            raise DatasetError(path, f"{name}: expected shape {shape} (M={m}, N={n}), got {raw[name].shape}")
    for name in ("pose", "x", "y"):
        if not np.all(np.isfinite(raw[name])):
            raise DatasetError(path, f"{name}: contains NaN or inf")
    for name in ("x", "y"):
        if raw[name].min(initial=0.0) < 0 or raw[name].max(initial=0.0) > max_range:
            raise DatasetError(path, f"{name}: values outside [0, max_range={max_range}] m")
    if m and (raw["world"].min() < 0 or raw["world"].max() >= len(metadata["worlds"])):
        raise DatasetError(
            path, f"world: indices outside the {len(metadata['worlds'])} worlds of the metadata"
        )
    return ScanDataset(**{k: raw[k] for k in _ARRAYS}, metadata=metadata)


FLOOR_SETS = ("diverse", "varied")
"""The collector's generated training floors: ``"diverse"`` (:data:`~uncertnav_env.world.generate.DIVERSE_OFFICE`,
the shipped networks' data) or ``"varied"`` (the same floors beyond the axes,
:data:`~uncertnav_env.world.generate.config.DIVERSE_VARIED_OFFICE`, every :data:`CONVERTED_EVERY`-th one converted
the way a real building's maps are)."""
CONVERTED_EVERY = 4
"""With ``floors="varied"``, training floors ``index % CONVERTED_EVERY == CONVERTED_EVERY - 1`` are converted
(:func:`~uncertnav_env.world.generate.convert.converted`)."""


def training_floor(seed: int, index: int, floors: str = "diverse") -> World:
    """Generated training floor ``index`` of dataset ``seed``: :func:`~uncertnav_env.world.generate.generate_office`
    with the configuration of ``floors`` (:data:`FLOOR_SETS`) on ``default_rng([TRAIN_FLOOR_SEED_BASE + seed,
    index])``, i.e. floor ``index`` of procedural floor seed ``TRAIN_FLOOR_SEED_BASE + seed`` (see
    :data:`~uncertnav_env.world.generate.config.TRAIN_FLOOR_SEED_BASE`); with ``"varied"`` every
    :data:`CONVERTED_EVERY`-th floor is generated without cells of its own and converted."""
    if not 0 <= seed < TRAIN_FLOOR_SEED_BASE:
        raise ValueError(f"seed: expected 0 <= seed < {TRAIN_FLOOR_SEED_BASE}, got {seed}")
    if floors not in FLOOR_SETS:
        raise ValueError(f"floors: expected one of {', '.join(FLOOR_SETS)}, got {floors!r}")
    rng = np.random.default_rng([TRAIN_FLOOR_SEED_BASE + seed, index])
    if floors == "diverse":
        return generate_office(rng, DIVERSE_OFFICE)
    if index % CONVERTED_EVERY != CONVERTED_EVERY - 1:
        return generate_office(rng, DIVERSE_VARIED_OFFICE)
    import tempfile

    from uncertnav_env.world.generate.convert import converted

    source = generate_office(rng, without_cells(DIVERSE_VARIED_OFFICE))
    with tempfile.TemporaryDirectory() as folder:
        return converted(source, rng, folder)


def collect_datasets(
    out_dir: os.PathLike[str] | str,
    seed: int = 0,
    n_train: int = 120_000,
    n_val: int = 10_000,
    n_generated: int = 100,
    generated_share: float = 0.7,
    lidar_config: LidarConfig | None = None,
    robot: RobotConfig | None = None,
    drive: DriveConfig | None = None,
    show_progress: bool = True,
    floors: str = "diverse",
) -> dict[str, Path]:
    """Collect and write ``train.npz``, ``val2f.npz`` and ``val3f.npz`` into ``out_dir``; returns the paths.

    ``train``: ``generated_share`` of ``n_train`` scans from ``n_generated`` procedural offices
    (:func:`training_floor` of ``floors``), the rest split evenly over :data:`TRAIN_FLOORS`. ``val2f`` / ``val3f``: ``n_val``
    scans each in :data:`VALIDATION_FLOORS`, from seeds independent of the training ones (the same for a
    ``seed`` whatever the other arguments).
    """
    from tqdm import tqdm

    if floors not in FLOOR_SETS:
        raise ValueError(f"floors: expected one of {', '.join(FLOOR_SETS)}, got {floors!r}")
    root = np.random.SeedSequence(seed)
    train_seq, val_seq, _ = root.spawn(3)  # the third child seeded the generated floors of format 1 datasets
    n_gen = round(n_train * generated_share) // max(1, n_generated) if n_generated else 0
    n_floor = (n_train - n_gen * n_generated) // len(TRAIN_FLOORS)
    label = "training_floor" if floors == "diverse" else f"training_floor_{floors}"
    train_worlds = [
        (f"{label}({seed}, {i})", lambda i=i: training_floor(seed, i, floors), n_gen)
        for i in range(n_generated)
    ]
    train_worlds += [(f, lambda f=f: load_world(f), n_floor) for f in TRAIN_FLOORS]
    splits = {"train": (train_worlds, int(train_seq.generate_state(1)[0]))}
    for (split, floor), child in zip(
        VALIDATION_FLOORS.items(), val_seq.spawn(len(VALIDATION_FLOORS)), strict=True
    ):
        splits[split] = ([(floor, lambda f=floor: load_world(f), n_val)], int(child.generate_state(1)[0]))
    total = sum(n for worlds, _ in splits.values() for *_, n in worlds)
    paths = {}
    with tqdm(total=total, desc="collecting scans", unit="scan", disable=not show_progress) as bar:
        for split, (worlds, split_seed) in splits.items():
            data = collect_split(split, worlds, split_seed, lidar_config, robot, drive, bar.update)
            data.metadata["seed"] = seed
            paths[split] = Path(out_dir) / f"{split}.npz"
            save_dataset(data, paths[split])
    return paths
