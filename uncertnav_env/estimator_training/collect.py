"""Scan datasets for training H and U: a seeded teleop-like collector and the on-disk format.

The collector (:func:`collect_world`) drives the simulated robot (:class:`~uncertnav_env.physics.Physics`)
through a world the way an operator would when recording a dataset (paper section IV-A): trips to the world's
goals and to random places (exploration), following a shortest path on a raster inflated by a clearance,
with a reactive controller that slows down and turns away from anything the robot could hit (it sees the
true distance y, as the operator sees tables and glass), a random wander on the turn rate, random cruise
speeds and occasional look-around turns on the spot. Every ``record_every``-th physics step it records the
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
import scipy.ndimage

from uncertnav_env.atomic import atomic_write_bytes
from uncertnav_env.physics import Physics
from uncertnav_env.robot import RobotConfig
from uncertnav_env.safe_io import check_archive, parse_json
from uncertnav_env.sensing.lidar import Lidar, LidarConfig
from uncertnav_env.world.generate.config import DIVERSE_OFFICE, TRAIN_FLOOR_SEED_BASE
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


WANDER_CORRELATION_S = 2.0
"""Correlation time [s] of the Ornstein-Uhlenbeck wander on the turn rate."""
PROGRESS_STEP = 0.05
"""A trip makes progress when the robot gets this much [m] closer to its target than ever before."""
ARRIVAL_DISTANCE = 0.3
"""Distance [m] to the target at which a trip ends."""
SPIN_RATE_FRACTION = (0.5, 1.0)
"""Range of the look-around turn rate, as fractions of ``max_turn_rate``."""
SPIN_TURNS = (0.3, 1.0)
"""Range of the look-around angle, in full turns."""
BACK_OFF_SPEED = -0.1
"""Speed [m/s] of backing off when something is closer than ``stop_distance``."""


@dataclass(frozen=True)
class DriveConfig:
    """Teleop-like driving of the collector."""

    record_every: int = 3
    """Physics steps between two recorded scans."""
    dt: float = 0.1
    """Physics step [s]."""
    cruise_speed: tuple[float, float] = (0.3, 0.8)
    """Range [m/s] of the cruise speed, drawn per trip."""
    max_turn_rate: float = 1.5
    """[rad/s]"""
    heading_gain: float = 2.0
    """Turn rate per heading error [1/s]."""
    wander_std: float = 0.6
    """Stationary std [rad/s] of the random (Ornstein-Uhlenbeck, 2 s correlation) wander on the turn rate."""
    clearance: float = 0.4
    """Radius [m] the planning raster inflates obstacles by (robot radius plus a margin)."""
    resolution: float = 0.1
    """Planning raster cell [m]."""
    lookahead: float = 0.8
    """Distance [m] along the path to the point the robot steers to."""
    slow_distance: float = 1.0
    """Free distance [m] ahead (true distance, in the robot's swept corridor) below which it slows down."""
    stop_distance: float = 0.12
    """Free distance [m] ahead (from the robot's front) at which it stops, backs off and turns away."""
    corridor_margin: float = 0.07
    """Half-width of the swept corridor beyond the robot radius [m]."""
    explore_probability: float = 0.5
    """Probability that a trip goes to a random reachable place rather than a world goal."""
    look_around_probability: float = 0.3
    """Probability of turning on the spot (up to a full turn) at the end of a trip."""
    trip_timeout: float = 120.0
    """Longest trip [s] before a new target is chosen."""
    stuck_time: float = 6.0
    """A trip also ends when the robot gets no closer to its target for this long [s]."""
    segment_scans: int = 200
    """Scans per trajectory segment (the unit of leak-free hold-out splits)."""

    def __post_init__(self) -> None:
        lo, hi = self.cruise_speed
        if not 0 < lo <= hi:
            raise ValueError(
                f"DriveConfig.cruise_speed: expected 0 < low <= high [m/s], got {self.cruise_speed}"
            )
        check_fields(
            self,
            positive=(
                "dt",
                "max_turn_rate",
                "clearance",
                "resolution",
                "lookahead",
                "trip_timeout",
                "stuck_time",
            ),
            counts=("record_every", "segment_scans"),
        )


def check_fields(config: Any, positive: Iterable[str] = (), counts: Iterable[str] = ()) -> None:
    """Raise a ``ValueError`` naming ``<Class>.<field>`` unless each ``positive`` field is a number > 0 and
    each ``counts`` field an integer >= 1 (the check of the collector's and the trainer's configs)."""
    cls = type(config).__name__
    for name in positive:
        if not getattr(config, name) > 0:
            raise ValueError(f"{cls}.{name}: expected a positive number, got {getattr(config, name)!r}")
    for name in counts:
        value = getattr(config, name)
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{cls}.{name}: expected an integer >= 1, got {value!r}")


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


# ---------------------------------------------------------------------------------------------------------
# Driving


class _Planner:
    """Routes on the world's free raster inflated by ``clearance``: the one ground-truth planner
    (:class:`~uncertnav_env.planning.expert.GroundTruthPlanner`), and the reachable cells trips go to."""

    def __init__(self, world: World, drive: DriveConfig, robot: RobotConfig):
        from uncertnav_env.planning.expert import GroundTruthPlanner

        self.expert = GroundTruthPlanner(world, drive.clearance, robot.height, drive.resolution, max_fields=8)
        reach = self.reach = self.expert.reach
        rows, cols = reach.reached.shape
        ok = reach.reached
        # Nearest reachable cell of every cell: the robot may stand inside the inflated band.
        _, nearest = scipy.ndimage.distance_transform_edt(~ok, return_indices=True)
        self.nearest = nearest[0] * cols + nearest[1]
        self.cells = np.flatnonzero(ok.ravel())
        self.shape = (rows, cols)
        self.goal_cells = [
            int(c) for c, ok_goal in zip(self.flat(world.goal_points), reach.goals, strict=True) if ok_goal
        ]

    def flat(self, xy: np.ndarray) -> np.ndarray:
        rc = self.reach.cell(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        rc = np.clip(rc, 0, np.array(self.shape) - 1)
        return self.nearest[rc[:, 0], rc[:, 1]]

    def centre(self, cell: int) -> np.ndarray:
        r, c = divmod(int(cell), self.shape[1])
        return np.asarray(self.reach.origin) + (np.array([c, r]) + 0.5) * self.reach.resolution


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class _Driver:
    """Trips and the reactive controller; yields ``(v, w)`` commands."""

    def __init__(
        self, world: World, lidar: Lidar, drive: DriveConfig, robot: RobotConfig, rng: np.random.Generator
    ):
        self.planner = _Planner(world, drive, robot)
        self.drive, self.robot, self.rng = drive, robot, rng
        self.angles = lidar.beam_angles
        self.cos, self.sin = np.cos(self.angles), np.abs(np.sin(self.angles))
        self.half_width = robot.radius + drive.corridor_margin
        self.left = (self.angles > math.radians(10)) & (self.angles < math.radians(100))
        self.right = (self.angles < -math.radians(10)) & (self.angles > -math.radians(100))
        self.wander = 0.0
        self.last_goal = -1
        self.new_trip(None)

    def new_trip(self, pose: np.ndarray | None) -> None:
        """Pick the next target (a goal other than the last and the current place, or a random reachable
        cell), plan to it and draw the trip's cruise speed."""
        p, rng, d = self.planner, self.rng, self.drive
        here = None if pose is None else int(p.flat(pose[:2])[0])
        goals = [g for g in p.goal_cells if g != self.last_goal and g != here]
        if goals and rng.random() >= d.explore_probability:
            self.last_goal = self.target = goals[int(rng.integers(len(goals)))]
        else:
            self.target = int(p.cells[int(rng.integers(len(p.cells)))])
        self.speed = float(rng.uniform(*d.cruise_speed))
        self.trip_time = 0.0
        self.best = math.inf
        self.since_best = 0.0
        self.spin_left = 0.0

    def _waypoint(self, pose: np.ndarray) -> np.ndarray:
        """The point ``lookahead`` along the route from the nearest reachable cell to the target."""
        p = self.planner
        target = p.centre(self.target)
        ahead = p.expert.lookahead(p.centre(int(p.flat(pose[:2])[0])), target, self.drive.lookahead)
        return target if ahead is None else ahead

    def free_ahead(self, y: np.ndarray) -> float:
        """Free travel [m] of the robot's front along its heading before the swept corridor meets a hit."""
        in_corridor = (self.cos > 0) & (y * self.sin < self.half_width)
        forward = y[in_corridor] * self.cos[in_corridor]
        lateral = y[in_corridor] * self.sin[in_corridor]
        # Distance the disc can advance before touching the hit point (circle-point clearance).
        reach = forward - np.sqrt(np.maximum(self.robot.radius**2 - lateral**2, 0.0))
        return float(reach.min(initial=self.drive.slow_distance * 10))

    def command(self, pose: np.ndarray, y: np.ndarray) -> tuple[float, float]:
        d, rng = self.drive, self.rng
        a = math.exp(-d.dt / WANDER_CORRELATION_S)  # Ornstein-Uhlenbeck wander
        self.wander = a * self.wander + math.sqrt(1 - a * a) * d.wander_std * float(rng.standard_normal())
        self.trip_time += d.dt
        if self.spin_left > 0:
            self.spin_left -= d.dt
            if self.spin_left <= 0:
                self.new_trip(pose)
            return 0.0, self.spin_rate
        target = self.planner.centre(self.target)
        dist = float(np.hypot(*(target - pose[:2])))
        if dist < self.best - PROGRESS_STEP:
            self.best, self.since_best = dist, 0.0
        else:
            self.since_best += d.dt
        if dist < ARRIVAL_DISTANCE or self.trip_time > d.trip_timeout or self.since_best > d.stuck_time:
            if rng.random() < d.look_around_probability:
                self.spin_rate = float(
                    rng.choice([-1.0, 1.0]) * rng.uniform(*SPIN_RATE_FRACTION) * d.max_turn_rate
                )
                self.spin_left = float(rng.uniform(*SPIN_TURNS)) * 2 * math.pi / abs(self.spin_rate)
            else:
                self.new_trip(pose)
            return 0.0, 0.0
        wp = self._waypoint(pose)
        err = _wrap(math.atan2(wp[1] - pose[1], wp[0] - pose[0]) - pose[2])
        w = d.heading_gain * err + self.wander
        ahead = self.free_ahead(y)
        v = (
            self.speed
            * max(0.0, math.cos(err))
            * min(1.0, max(0.0, (ahead - d.stop_distance) / d.slow_distance))
        )
        if ahead < d.stop_distance:
            # Too close to something the robot could hit: back off a little and turn to the freer side.
            v = BACK_OFF_SPEED
            w = d.max_turn_rate * (1.0 if y[self.left].mean() > y[self.right].mean() else -1.0)
        return v, float(np.clip(w, -d.max_turn_rate, d.max_turn_rate))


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
    driver = _Driver(world, lidar, drive, robot, rng)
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


def training_floor(seed: int, index: int) -> World:
    """Generated training floor ``index`` of dataset ``seed``: :func:`~uncertnav_env.world.generate.generate_office`
    with :data:`~uncertnav_env.world.generate.DIVERSE_OFFICE` on ``default_rng([TRAIN_FLOOR_SEED_BASE + seed,
    index])``, i.e. floor ``index`` of procedural floor seed ``TRAIN_FLOOR_SEED_BASE + seed`` (see
    :data:`~uncertnav_env.world.generate.config.TRAIN_FLOOR_SEED_BASE`)."""
    if not 0 <= seed < TRAIN_FLOOR_SEED_BASE:
        raise ValueError(f"seed: expected 0 <= seed < {TRAIN_FLOOR_SEED_BASE}, got {seed}")
    return generate_office(np.random.default_rng([TRAIN_FLOOR_SEED_BASE + seed, index]), DIVERSE_OFFICE)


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
) -> dict[str, Path]:
    """Collect and write ``train.npz``, ``val2f.npz`` and ``val3f.npz`` into ``out_dir``; returns the paths.

    ``train``: ``generated_share`` of ``n_train`` scans from ``n_generated`` procedural offices
    (:func:`training_floor`), the rest split evenly over :data:`TRAIN_FLOORS`. ``val2f`` / ``val3f``: ``n_val``
    scans each in :data:`VALIDATION_FLOORS`, from seeds independent of the training ones (the same for a
    ``seed`` whatever the other arguments).
    """
    from tqdm import tqdm

    root = np.random.SeedSequence(seed)
    train_seq, val_seq, _ = root.spawn(3)  # the third child seeded the generated floors of format 1 datasets
    n_gen = round(n_train * generated_share) // max(1, n_generated) if n_generated else 0
    n_floor = (n_train - n_gen * n_generated) // len(TRAIN_FLOORS)
    train_worlds = [
        (f"training_floor({seed}, {i})", lambda i=i: training_floor(seed, i), n_gen)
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
