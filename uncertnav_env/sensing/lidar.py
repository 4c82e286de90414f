"""Single-height 2D lidar and the true robot-to-obstacle distance (paper section III-A, eq. 1).

For each beam the :class:`Lidar` returns

* ``x``: the range a real 2D lidar mounted at height ``h*`` reports: the first solid with
  ``z_min <= h* <= z_max``; opaque materials return at any incidence, glass only when the beam is within
  ``glass_return_angle`` of the pane's normal (specular reflection: a real scanner sees a window head-on and
  misses it at oblique incidence, docs/design.md section 1). Table tops and bench seats lie above the scan plane, so
  the beam passes under them and returns from the legs or what stands behind;
* ``y``: the true distance of eq. 1, ``min over h in [0, H]`` of the obstacle distance: the first solid
  the robot of height ``H`` can hit (``z_min < H``), glass and table tops included. Hence ``y <= x``
  (before noise).

The defaults are those of a typical indoor robot lidar (e.g. Hokuyo UST-10LX, RPLIDAR S-series): 270 deg field
of view, ~1 deg native resolution (256 native beams), 10 m range, 1 cm range noise. The ``native_beams`` are
min-pooled to the ``n_beams`` bins the networks take, as the paper's data pipeline min-pools its
higher-resolution ground truth down to the beam count (docs/design.md section 2): a bin reports the nearest return
among its native beams, so no thin obstacle disappears by subsampling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uncertnav_env.sensing.raycast import (
    COLLIDABLE,
    OPAQUE,
    SPECULAR,
    GridStack,
    SegmentGrid,
    adaptive_cell_size,
    build_segment_grid,
    cast_scan,
    cast_scan_parallel,
    merge_collinear,
    stack_grids,
)
from uncertnav_env.threads import AUTO, ThreadBudget, set_numba_threads, use_quiet_numba_layer
from uncertnav_env.validate import is_int, is_number
from uncertnav_env.world.model import World

GRID_CELL_SIZE = 1.0
"""Largest cell size [m] of the ray-casting acceleration grid: about the spacing of indoor clutter. Denser
worlds (map-derived ones) get smaller cells (:func:`~uncertnav_env.sensing.raycast.adaptive_cell_size`)."""


@dataclass(frozen=True)
class LidarConfig:
    """A 2D lidar. Beam angles are relative to the robot heading (counter-clockwise positive)."""

    n_beams: int = 128
    """Number of output bins (the networks' N)."""
    native_beams: int = 256
    """Number of beams actually cast over the field of view; a multiple of ``n_beams`` (min-pooled to it)."""
    fov: float = math.radians(270.0)
    """Field of view [rad], centred on the heading, in (0, 2 pi]."""
    max_range: float = 10.0
    """Maximum range [m]; beams with no return report it."""
    height: float = 0.3
    """Height h* of the scan plane above the floor [m]."""
    noise_std: float = 0.01
    """Standard deviation of the Gaussian range noise on ``x`` [m]."""
    glass_return_angle: float = math.radians(10.0)
    """Glass returns only when the beam is within this angle [rad] of the pane's normal, in [0, pi / 2]."""

    def __post_init__(self) -> None:
        for name in ("n_beams", "native_beams"):
            value = getattr(self, name)
            if not is_int(value, numpy=True) or value < 1:
                raise ValueError(f"LidarConfig.{name}: expected an integer >= 1, got {value!r}")
        if self.native_beams % self.n_beams:
            raise ValueError(
                f"LidarConfig.native_beams: must be a multiple of n_beams={self.n_beams} "
                f"(native beams are min-pooled to n_beams bins), got {self.native_beams}"
            )
        checks = (
            ("fov", 0.0 < _real(self.fov) <= 2.0 * math.pi, "in (0, 2 pi] [rad]"),
            ("max_range", _real(self.max_range) > 0.0, "> 0 [m]"),
            ("height", _real(self.height) >= 0.0, ">= 0 [m]"),
            ("noise_std", _real(self.noise_std) >= 0.0, ">= 0 [m]"),
            (
                "glass_return_angle",
                0.0 <= _real(self.glass_return_angle) <= math.pi / 2,
                "in [0, pi / 2] [rad]",
            ),
        )
        for name, ok, expected in checks:
            if not ok:
                raise ValueError(
                    f"LidarConfig.{name}: expected a finite number {expected}, got {getattr(self, name)!r}"
                )

    @property
    def native_angles(self) -> np.ndarray:
        """Native beam angles ``(native_beams,)`` [rad], ascending: centres of equal sectors of the fov."""
        return -self.fov / 2.0 + (np.arange(self.native_beams) + 0.5) * (self.fov / self.native_beams)

    @property
    def beam_angles(self) -> np.ndarray:
        """Bin-centre angles ``(n_beams,)`` [rad], ascending: the mean angle of each bin's native beams."""
        return -self.fov / 2.0 + (np.arange(self.n_beams) + 0.5) * (self.fov / self.n_beams)


def _real(value: object) -> float:
    """``value`` as a float, NaN for non-numbers and non-finite values (so that every range check fails)."""
    if not is_number(value, finite=False, numpy=True):
        return math.nan
    value = float(value)
    return value if math.isfinite(value) else math.nan


def flagged_segments(world: World, lidar_height: float, robot_height: float) -> tuple[np.ndarray, np.ndarray]:
    """All solid edges ``(S, 4)`` rows ``x0, y0, x1, y1`` [m] that matter to a lidar at ``lidar_height`` [m]
    or to a robot of ``robot_height`` [m], with their :mod:`~uncertnav_env.sensing.raycast` flags ``(S,)``."""
    polygons, flags = [], []
    for solid in world.solids:
        seen = solid.visible_at(lidar_height)
        flag = (
            (OPAQUE if seen and not solid.specular else 0)
            | (SPECULAR if seen and solid.specular else 0)
            | (COLLIDABLE if solid.collidable(robot_height) else 0)
        )
        if flag:
            polygons.append(solid.polygon)
            flags.append(flag)
    if not polygons:
        return np.zeros((0, 4)), np.zeros(0, dtype=np.int64)
    sizes = np.array([len(p) for p in polygons], dtype=np.int64)
    start = np.repeat(np.cumsum(sizes) - sizes, sizes)  # first vertex of each vertex's polygon
    index = np.arange(len(start))
    following = np.where(index + 1 - start == np.repeat(sizes, sizes), start, index + 1)  # wraps around
    vertices = np.concatenate(polygons)
    return np.hstack([vertices, vertices[following]]), np.repeat(np.array(flags, dtype=np.int64), sizes)


class Lidar:
    """Simulated 2D lidar over a :class:`~uncertnav_env.world.model.World`, also measuring the true distance ``y``.

    The solid edges and the acceleration grid are built once; each :meth:`scan` is one compiled kernel call
    (:func:`~uncertnav_env.sensing.raycast.cast_scan`) over all poses and beams. Read-only attributes: ``segments``
    ``(S, 4)`` [m] and ``flags`` ``(S,)`` (:func:`flagged_segments`), ``grid``
    (:class:`~uncertnav_env.sensing.raycast.SegmentGrid` of those segments, collinear ones merged, in cells sized by
    their density), ``native_angles`` and ``beam_angles`` [rad].

    Noise model (only when :meth:`scan` gets an ``rng``): independent Gaussian range noise of standard
    deviation ``noise_std`` [m] on each returned ``x`` bin, clipped to ``[0, max_range]``; bins with no return
    stay at ``max_range`` and ``y`` is never noisy (it is the training target).
    """

    def __init__(self, world: World, config: LidarConfig = LidarConfig(), robot_height: float = 1.2):
        if not (_real(robot_height) > config.height):
            raise ValueError(
                f"robot_height: expected a finite number [m] above the scan plane height={config.height} "
                f"(the lidar is mounted on the robot), got {robot_height!r}"
            )
        self.config = config
        self.robot_height = float(robot_height)
        self.segments, self.flags = flagged_segments(world, config.height, self.robot_height)
        merged, merged_flags = merge_collinear(self.segments, self.flags)
        cell = adaptive_cell_size(merged, merged_flags, GRID_CELL_SIZE)
        self.use_grid(build_segment_grid(merged, merged_flags, cell))
        self.native_angles = config.native_angles
        self.beam_angles = config.beam_angles
        for array in (self.segments, self.flags, self.native_angles, self.beam_angles):
            array.setflags(write=False)
        self._directions = np.column_stack([np.cos(self.native_angles), np.sin(self.native_angles)])
        self._pool = config.native_beams // config.n_beams
        self._max_range = float(config.max_range)
        self._cos_glass = math.cos(config.glass_return_angle)
        self._noise_std = float(config.noise_std)
        self._no_noise = np.zeros((0, 0), dtype=np.float32)
        self._no_world = np.zeros(0, dtype=np.int64)

    def use_grid(self, grid: SegmentGrid) -> None:
        """Cast over ``grid`` (built from these segments) from now on: how the benchmarks compare grids."""
        self.grid = grid
        self._stack = _kernel_arrays(stack_grids([grid]))

    def scan(
        self, poses: np.ndarray, rng: np.random.Generator | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Scans ``(x, y)`` float32 [m], shaped ``(n_beams,)`` for a pose ``(3,)`` or ``(R, n_beams)`` for
        poses ``(R, 3)`` (x [m], y [m], yaw [rad]); noisy ``x`` when ``rng`` is given (class docstring)."""
        p = _poses(poses)
        noise = self.draw_noise(rng, p.shape[0])
        x, y = self._cast(p, self._pool, noise, self._no_world, self._stack, cast_scan)
        return (x[0], y[0]) if np.ndim(poses) == 1 else (x, y)

    def scan_with_noise(self, poses: np.ndarray, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`scan` with the standard normal draws ``noise`` (R, n_beams) float32 given (e.g. from
        :func:`~uncertnav_env.sensing.noise.scan_noise`; empty: noise-free)."""
        p = _poses(poses)
        x, y = self._cast(p, self._pool, noise, self._no_world, self._stack, cast_scan)
        return (x[0], y[0]) if np.ndim(poses) == 1 else (x, y)

    def native_scan(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free ``(x, y)`` float32 [m] per native beam: ``(native_beams,)`` or ``(R, native_beams)``."""
        x, y = self._cast(_poses(poses), 1, self._no_noise, self._no_world, self._stack, cast_scan)
        return (x[0], y[0]) if np.ndim(poses) == 1 else (x, y)

    def draw_noise(self, rng: np.random.Generator | None, rows: int = 1) -> np.ndarray:
        """The standard normal draws ``(rows, n_beams)`` float32 that :meth:`scan` takes from ``rng`` (empty
        when ``rng`` is None or the lidar is noise-free): drawing them apart lets a batch of robots, each
        with its own generator, be scanned in one call (:func:`scan_batch`)."""
        if rng is None or self._noise_std <= 0.0:
            return self._no_noise
        return rng.standard_normal((rows, self.config.n_beams), dtype=np.float32)

    def _cast(self, p, pool, noise, world, stack, kernel) -> tuple[np.ndarray, np.ndarray]:
        shape = (p.shape[0], self._directions.shape[0] // pool)
        x = np.empty(shape, dtype=np.float32)
        y = np.empty(shape, dtype=np.float32)
        bad = kernel(p, world, self._directions, pool, self._max_range, self._cos_glass, stack, noise,
                     self._noise_std, x, y)  # fmt: skip
        if bad >= 0:
            raise ValueError(f"poses[{bad}]: expected finite (x, y, yaw), got {p[bad].tolist()}")
        return x, y


PARALLEL_MIN_POSES = 8
"""Batches of at least this many poses are spread over numba's threads when more than one may run."""


class LidarBatch:
    """Scans a batch of robots in one kernel call: robot ``r`` at ``poses[r]`` seen by ``lidars[r]``. The
    lidars may be of different worlds (procedural floors) but share one :class:`LidarConfig`; the stacked
    grids are rebuilt only when the set of lidars changes.

    ``threads``: ``"auto"`` (default: the usable cores) or an integer >= 1, read as *at most* that many: a
    :class:`~uncertnav_env.threads.ThreadBudget` (:attr:`budget`) lowers it to what other processes leave free
    (one thread beside a CPU-bound process on 2 cores), re-measured every few seconds, so no setting is slower
    than one thread on a loaded machine. Batches of at least :data:`PARALLEL_MIN_POSES` poses are spread over
    that many numba threads (on its sleeping ``workqueue`` layer); the scans are the same on any number."""

    def __init__(self, threads: int | str = AUTO) -> None:
        self.budget = ThreadBudget(threads, "LidarBatch: threads")
        if self.budget.limit > 1:
            use_quiet_numba_layer()
        self._unique: list[Lidar] = []  # kept alive, so their ids stay unique
        self._index: dict[int, int] = {}
        self._stack = None

    @property
    def threads(self) -> int:
        """Threads the next batch may use: 1 to ``budget.limit``, as the machine's load allows."""
        return self.budget.now()

    def scan(
        self, lidars: list[Lidar], poses: np.ndarray, noise: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(x, y)`` float32 ``(R, n_beams)`` [m]; ``noise`` is ``(R, n_beams)`` (the rows of
        :meth:`Lidar.draw_noise`) or empty. Row ``r`` equals ``lidars[r].scan(poses[r], rng)`` when
        ``noise[r]`` holds that ``rng``'s draws."""
        first = lidars[0]
        if len(self._index) != len({id(lidar) for lidar in lidars}) or any(
            id(lidar) not in self._index for lidar in lidars
        ):  # a new set of lidars (checked once, not every step)
            if any(lidar.config != first.config for lidar in lidars):
                raise ValueError("LidarBatch.scan: every lidar must have the same LidarConfig")
            self._unique = list({id(lidar): lidar for lidar in lidars}.values())
            self._index = {id(lidar): i for i, lidar in enumerate(self._unique)}
            self._stack = _kernel_arrays(stack_grids([lidar.grid for lidar in self._unique]))
        world = first._no_world
        if len(self._unique) > 1:
            world = np.fromiter((self._index[id(lidar)] for lidar in lidars), np.int64, len(lidars))
        p = _poses(poses)
        threads = self.budget.now()
        if threads == 1 or len(p) < PARALLEL_MIN_POSES:
            return first._cast(p, first._pool, noise, world, self._stack, cast_scan)
        set_numba_threads(threads)
        return first._cast(p, first._pool, noise, world, self._stack, cast_scan_parallel)


def _kernel_arrays(stack: GridStack) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ``stack`` argument of :func:`~uncertnav_env.sensing.raycast.cast_scan` (built once, not per scan)."""
    return stack.geometries, stack.cell_base, stack.cell_start, stack.entries


def _poses(poses: np.ndarray) -> np.ndarray:
    """``poses`` as a contiguous float64 ``(R, 3)`` array (shape checked)."""
    if (
        type(poses) is np.ndarray
        and poses.shape == (3,)
        and poses.dtype == np.float64
        and poses.flags.c_contiguous
    ):
        return poses.reshape(1, 3)
    p = np.asarray(poses, dtype=np.float64)
    if p.shape[-1:] != (3,) or p.ndim > 2:
        raise ValueError(f"poses: expected shape (3,) or (R, 3) rows (x, y, yaw), got {p.shape}")
    return np.ascontiguousarray(p.reshape(-1, 3))
