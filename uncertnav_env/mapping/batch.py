"""The uncertainty maps of many robots, updated and cropped by one kernel call.

Each robot has its own map (its own grid: procedural floors differ). One call of :meth:`MapBatch.update` adds
each robot's scan to its map (Algorithm 1, :func:`~uncertnav_env.mapping.uncertainty_map.integrate_scan`) and
writes the egocentric crop of that map (:func:`~uncertnav_env.mapping.crop.crop_into`) into one
``(R, 1, S, S)`` uint8 array: robot after robot, so that the crop reads the cells the update has just brought
into the cache, or spread over numba's threads (``threads > 1``; the robots' maps are independent). Either way
every map and crop is the one :meth:`UncertaintyMap.integrate
<uncertnav_env.mapping.uncertainty_map.UncertaintyMap.integrate>` and
:func:`~uncertnav_env.mapping.crop.egocentric_crop` give, to the bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange, types
from numba.typed import List

from uncertnav_env.mapping.crop import check_map_size, crop_into, crop_offsets, encode_tables
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.spline import SplineModel
from uncertnav_env.mapping.traversal import buffer_size
from uncertnav_env.mapping.uncertainty_map import DEFAULT_CLAMP, UncertaintyMap, integrate_scan
from uncertnav_env.validate import is_int


class MapBatch:
    """``n`` robots' :class:`~uncertnav_env.mapping.uncertainty_map.UncertaintyMap` and their ``S x S`` crops.

    Args:
        n: number of robots.
        resolution: map cell size [m] (every robot's grid).
        alpha, model, clamp: the maps' Algorithm 1 settings (:class:`UncertaintyMap`).
        crop_size: crop edge S [cells].
        crop_resolution: crop cell size [m].
        threads: 1 (robot after robot) or more (numba's threads, at most ``numba.config.NUMBA_NUM_THREADS``).
    """

    def __init__(
        self,
        n: int,
        resolution: float,
        alpha: float,
        model: SplineModel,
        crop_size: int,
        crop_resolution: float,
        threads: int = 1,
        clamp: tuple[float, float] = DEFAULT_CLAMP,
    ):
        if not is_int(n, numpy=True) or n < 1:
            raise ValueError(f"MapBatch: n must be an integer >= 1, got {n!r}")
        if not is_int(crop_size, numpy=True) or crop_size < 1:
            raise ValueError(f"MapBatch: crop_size must be an integer >= 1, got {crop_size!r}")
        if not (math.isfinite(crop_resolution) and crop_resolution > 0.0):
            raise ValueError(f"MapBatch: crop_resolution must be finite and > 0 [m], got {crop_resolution!r}")
        if not is_int(threads, numpy=True) or threads < 1:
            raise ValueError(f"MapBatch: threads must be an integer >= 1, got {threads!r}")
        self._settings = (alpha, model, clamp)
        reference = UncertaintyMap(
            GridSpec(resolution=resolution), alpha, model, clamp
        )  # checks the settings
        self._model = reference.beam_model
        self.resolution = float(resolution)
        self.crop_size = int(crop_size)
        self._offsets = crop_offsets(self.crop_size, float(crop_resolution), self.resolution)
        self._encoding = encode_tables()
        self.threads = min(int(threads), numba.config.NUMBA_NUM_THREADS)
        self.maps: list[UncertaintyMap | None] = [None] * int(n)
        """Robot i's map (None until its first :meth:`reset`); :meth:`update` writes into its ``log_odds``."""
        self._origins = np.zeros((int(n), 2))
        self._log_odds = _kernel_list(self.maps)

    def __getstate__(self) -> dict:
        return {key: value for key, value in self.__dict__.items() if key != "_log_odds"}  # a numba list

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._log_odds = _kernel_list(self.maps)

    def reset(self, i: int, grid: GridSpec) -> None:
        """Robot ``i``'s map forgets every scan, on ``grid`` (a new map where the grid changed)."""
        if grid.resolution != self.resolution:
            raise ValueError(
                f"MapBatch.reset: grid resolution {grid.resolution} != the batch's {self.resolution}"
            )
        old = self.maps[i]
        if old is not None and old.grid == grid:
            old.reset()
            return
        check_map_size(grid)
        self.maps[i] = new = UncertaintyMap(grid, *self._settings)
        self._log_odds[i] = new.log_odds
        self._origins[i] = grid.origin

    def update(
        self,
        robots: np.ndarray,
        poses: np.ndarray,
        beam_angles: np.ndarray,
        y_hat: np.ndarray,
        u_hat: np.ndarray | float,
        max_range: float,
    ) -> np.ndarray:
        """Add scan ``r`` (``y_hat[r]`` [m] >= 0 and ``u_hat[r]`` [m] > 0 of shape (B,), or a scalar ``u_hat``)
        taken at ``poses[r]`` ``(x [m], y [m], yaw [rad])`` to the map of robot ``robots[r]`` (each robot once),
        then crop that map around ``poses[r]``; ``beam_angles`` (B,) [rad]. Returns the crops,
        ``(R, 1, S, S)`` uint8 (module docstring of :mod:`uncertnav_env.mapping.crop`)."""
        robots = np.asarray(robots, dtype=np.int64)
        poses = np.ascontiguousarray(poses, dtype=np.float64)
        angles = np.ascontiguousarray(beam_angles, dtype=np.float64)
        y = np.ascontiguousarray(y_hat, dtype=np.float64)
        u = np.asarray(u_hat, dtype=np.float64)
        r = robots.shape[0]
        want = (r, angles.shape[0])
        if (
            robots.ndim != 1
            or poses.shape != (r, 3)
            or angles.ndim != 1
            or y.shape != want
            or u.shape not in ((), want)
        ):
            raise ValueError(
                f"MapBatch.update: expected robots (R,), poses (R, 3), beam_angles (B,), y_hat (R, B), u_hat (R, B) or "
                f"a scalar; got {robots.shape}, {poses.shape}, {angles.shape}, {y.shape}, {u.shape}"
            )
        u = np.ascontiguousarray(np.broadcast_to(u, want))
        if r and (robots.min() < 0 or robots.max() >= len(self.maps)):
            raise ValueError(
                f"MapBatch.update: robots must lie in [0, {len(self.maps)}), got {robots.tolist()}"
            )
        if len(np.unique(robots)) != r:
            raise ValueError(f"MapBatch.update: each robot at most once, got {robots.tolist()}")
        if any(self.maps[i] is None for i in robots.tolist()):
            raise RuntimeError("MapBatch.update: reset() every robot's map first")
        if not (np.isfinite(poses).all() and np.isfinite(angles).all() and math.isfinite(max_range)):
            raise ValueError("MapBatch.update: poses, beam_angles and max_range must be finite")
        if not (np.isfinite(y).all() and (y >= 0.0).all() and np.isfinite(u).all() and (u > 0.0).all()):
            raise ValueError("MapBatch.update: y_hat must be finite and >= 0 [m], u_hat finite and > 0 [m]")
        table, t0, t_end, m_low, m_high = self._model
        longest = float(min(np.max(y + t_end * u), max_range)) if y.size else 0.0
        by_row, by_sample, k = self._offsets
        thresholds, buckets = self._encoding
        out = np.empty((r, 1, self.crop_size, self.crop_size), np.uint8)
        args = (
            self._log_odds, self._origins, robots, poses, angles, y, u, float(max_range), self.resolution, table,
            t0, t_end, m_low, m_high, buffer_size(longest, self.resolution), by_row, by_sample, k, thresholds,
            buckets, out,
        )  # fmt: skip
        if self.threads == 1 or r < 2:
            _update_rows(*args)
        else:
            numba.set_num_threads(min(self.threads, numba.config.NUMBA_NUM_THREADS))
            with numba.parallel_chunksize(
                1
            ):  # one robot at a time: a thread slowed by other work takes fewer
                _update_rows_parallel(*args)
        return out


def _kernel_list(maps: list[UncertaintyMap | None]) -> List:
    """The maps' ``log_odds`` as the numba list the kernel reads (a 1 x 1 placeholder for a robot without one)."""
    out = List.empty_list(types.float64[:, ::1])
    for m in maps:
        out.append(np.zeros((1, 1)) if m is None else m.log_odds)
    return out


def _rows(
    maps, origins, robots, poses, angles, y_hat, u_hat, max_range, res, table, t0, t_end, m_low, m_high, cap,
    by_row, by_sample, k, thresholds, buckets, out,
):  # fmt: skip
    """Row ``r``: scan ``r`` into ``maps[robots[r]]`` (lower-left corner ``origins[robots[r]]``), then its crop
    into ``out[r, 0]`` (:meth:`MapBatch.update`)."""
    for r in prange(robots.shape[0]):
        i = robots[r]
        log_odds = maps[i]
        ox, oy = origins[i, 0], origins[i, 1]
        out_r = np.empty(cap, np.int64)
        out_c = np.empty(cap, np.int64)
        out_d = np.empty(cap)
        integrate_scan(
            log_odds, poses[r], angles, y_hat[r], u_hat[r], max_range, ox, oy, res, table, t0, t_end, m_low,
            m_high, out_r, out_c, out_d,
        )  # fmt: skip
        crop_into(log_odds, ox, oy, res, poses[r], by_row, by_sample, k, thresholds, buckets, out[r, 0])


_update_rows = njit(cache=True)(_rows)
_update_rows_parallel = njit(cache=True, parallel=True)(_rows)
