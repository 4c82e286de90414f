"""Uncertainty maps: occupancy from estimated distances and their uncertainty (paper section III-C,
Algorithm 1).

For every beam of a scan, every cell the beam passes through (exact traversal,
:mod:`uncertnav_env.mapping.traversal`) from the robot up to ``min(y_hat + 8 u_hat, max_range)`` receives
``alpha * log(o / (1 - o))`` with ``o = H((d - y_hat) / u_hat)`` (eq. 7, :mod:`uncertnav_env.mapping.spline`).
Choices the paper leaves open, made here:

* ``d`` (the paper's ``EuclidDist(c, y_hat)``) is the distance from the robot to the cell centre measured
  along the beam (the projection of the centre on the beam), so a cell's ``t`` does not depend on how far off
  the beam axis its centre lies.
* The walk stops at ``t = 8`` (``y_hat + 2 tau``), where ``H`` is back to exactly 0.5 (no information),
  and never goes beyond the sensor's ``max_range``: a beam whose estimate is at or beyond ``max_range``
  ("no obstacle") contributes only its free part. Samples with ``o == 0.5`` are skipped and ``o`` is
  clamped to ``clamp = (0.03, 0.97)`` before the log-odds (as supereight does, docs/design.md section 4).
* ``u_hat`` is used as given (no floor): a ``u_hat`` much smaller than a cell makes the occupied band thinner
  than a cell, exactly as Algorithm 1 prescribes.

The map variants of the benchmark are different inputs to the same :meth:`UncertaintyMap.integrate`:

===============================  ==========  ====================================================
variant                          ``model``   ``y_hat``, ``u_hat``
===============================  ==========  ====================================================
Ours-Laplace / Ours-Gaussian     as trained  network H and U outputs
MC Dropout                       gaussian    mean and std of the stochastic passes
hallucinated, no uncertainty     laplace     network H output, a fixed ``u_hat`` (e.g. one cell)
oracle                           laplace     the true distance ``y``, a fixed ``u_hat`` (one cell)
===============================  ==========  ====================================================

``u_hat`` may be a scalar, broadcast over the beams.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.special import expit

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.spline import SplineModel, spline_for
from uncertnav_env.mapping.traversal import buffer_size, scan_inputs, traverse

DEFAULT_CLAMP = (0.03, 0.97)
"""Bounds of the per-sample occupancy before its log-odds are added (supereight's, docs/design.md section 4)."""
PEAK_OCCUPANCY = 0.75
"""The largest per-beam occupancy of eq. 7, ``H(4) = 0.75`` (t = tau = 4 u-hat behind the estimate)."""


def vote_balance_quantile(clamp: tuple[float, float] = DEFAULT_CLAMP) -> float:
    """The largest share of "miss" beams a cell can take and still gain evidence: a beam stopping at the cell
    adds at most ``log(0.75 / 0.25)``, a beam running past it by 4 u-hat or more subtracts ``log(high / low)``
    (the symmetric clamp: ``high = 1 - low``), so the cell gains only while misses are fewer than
    ``log 3 / (log 3 + log(high / low))`` of its beams (0.240 with the default clamp; docs/design.md section 4).
    """
    hit = math.log(PEAK_OCCUPANCY / (1.0 - PEAK_OCCUPANCY))
    miss = math.log(clamp[1] / clamp[0])
    return hit / (hit + miss)


class UncertaintyMap:
    """Algorithm 1 accumulated over any number of scans.

    Args:
        grid: the map's grid.
        alpha: correlation factor ``0 < alpha <= 1`` scaling each log-odds sample (paper: 0.01).
        model: the error model whose spline ``Q`` is used, ``"laplace"`` or ``"gaussian"``.
        clamp: ``(low, high)`` bounds of the per-sample occupancy, ``0 < low < 0.5 < high < 1``.
    """

    def __init__(
        self,
        grid: GridSpec,
        alpha: float = 0.01,
        model: SplineModel = "laplace",
        clamp: tuple[float, float] = DEFAULT_CLAMP,
    ):
        if not (0.0 < alpha <= 1.0):
            raise ValueError(f"UncertaintyMap: alpha must be in (0, 1], got {alpha!r}")
        low, high = (float(c) for c in clamp)
        if not (0.0 < low < 0.5 < high < 1.0):
            raise ValueError(f"UncertaintyMap: clamp must satisfy 0 < low < 0.5 < high < 1, got {clamp!r}")
        self.grid = grid
        self.alpha = float(alpha)
        self.model = model
        self.spline = spline_for(model)
        self.clamp = (low, high)
        self._table = self.spline.log_odds_table(self.alpha)
        self.log_odds = np.zeros(grid.shape)
        """``M`` of Algorithm 1: accumulated alpha-scaled log-odds of *occupied*, ``(rows, cols)`` float64."""

    def reset(self) -> None:
        """Forget every scan."""
        self.log_odds[:] = 0.0

    def integrate(
        self,
        pose: np.ndarray,
        beam_angles: np.ndarray,
        y_hat: np.ndarray,
        u_hat: np.ndarray | float,
        max_range: float,
    ) -> None:
        """Add one scan (``pose`` (3,), ``y_hat`` (N,)) or several (``pose`` (P, 3), ``y_hat`` (P, N)).

        ``pose`` rows are ``(x [m], y [m], yaw [rad])``; ``beam_angles`` (N,) [rad] relative to the heading;
        ``y_hat`` estimated distances [m] (>= 0); ``u_hat`` their scale [m] (> 0), same shape or a scalar;
        ``max_range`` [m] of the sensor.
        """
        poses, angles, y, u = scan_inputs(
            pose, beam_angles, y_hat, u_hat, max_range, "UncertaintyMap.integrate"
        )
        if not (np.all(np.isfinite(u)) and np.all(u > 0.0)):
            raise ValueError("UncertaintyMap.integrate: u_hat must be finite and > 0 [m]")
        g = self.grid
        longest = float(min(np.max(y + 2.0 * self.spline.support * u), max_range)) if y.size else 0.0
        ox, oy = g.origin
        _integrate_scans(
            self.log_odds, poses, angles, y, u, float(max_range), ox, oy, g.resolution, *self.beam_model,
            buffer_size(longest, g.resolution),
        )  # fmt: skip

    @property
    def beam_model(self) -> tuple[np.ndarray, float, float, float, float]:
        """What the kernels need of one beam's log-odds: ``(table, t0, t_end, m_low, m_high)``, the alpha-scaled
        log-odds of eq. 7 sampled on ``t in [t0, t_end]`` and the clamp of ``o`` in alpha-scaled log-odds."""
        m_low, m_high = (self.alpha * math.log(c / (1.0 - c)) for c in self.clamp)
        return self._table, -self.spline.support, 2.0 * self.spline.support, m_low, m_high

    def beam_log_odds(self, t: np.ndarray) -> np.ndarray:
        """The alpha-scaled log-odds one beam adds to a cell at ``t = (d - y_hat) / u_hat`` (elementwise):
        ``alpha * log(o / (1 - o))`` of the clamped ``o = H(t)``, the free clamp for ``t <= -support``, and 0
        from ``t = 2 support`` on (the walk has stopped). What :meth:`integrate` adds, without the ray walk."""
        t = np.asarray(t, dtype=np.float64)
        low, high = self.clamp
        o = np.clip(self.spline.occupancy(t), low, high)
        return np.where(t >= 2.0 * self.spline.support, 0.0, self.alpha * np.log(o / (1.0 - o)))

    def free_probability(self) -> np.ndarray:
        """``1 / (1 + exp(M))`` as Algorithm 1 returns it: P(free) = ROS map image intensity / 255."""
        return expit(-self.log_odds)

    def occupancy(self) -> np.ndarray:
        """P(occupied) ``= 1 - free_probability()`` in [0, 1], ``(rows, cols)``; 0.5 where unknown."""
        return expit(self.log_odds)


@njit(cache=True)
def _integrate_scans(
    log_odds, poses, angles, y_hat, u_hat, max_range, ox, oy, res, table, t0, t_end, m_low, m_high, cap
):
    """Algorithm 1 for the scans ``y_hat[p], u_hat[p]`` (rows (N,) [m]) taken at ``poses[p]``, in order."""
    out_r = np.empty(cap, np.int64)
    out_c = np.empty(cap, np.int64)
    out_d = np.empty(cap)
    for p in range(poses.shape[0]):
        integrate_scan(
            log_odds, poses[p], angles, y_hat[p], u_hat[p], max_range, ox, oy, res, table, t0, t_end, m_low,
            m_high, out_r, out_c, out_d,
        )  # fmt: skip


@njit(cache=True)
def integrate_scan(
    log_odds, pose, angles, y_hat, u_hat, max_range, ox, oy, res, table, t0, t_end, m_low, m_high, out_r, out_c,
    out_d,
):  # fmt: skip
    """Algorithm 1's loops over the beams of one scan and their traversed cells (see module docstring), adding to
    ``log_odds`` (its grid's lower-left corner at ``(ox, oy)`` [m], cells of ``res`` [m]).

    ``pose`` (3,) ``(x [m], y [m], yaw [rad])``; ``angles``, ``y_hat``, ``u_hat`` (N,) float64 [rad], [m], [m];
    ``table`` holds the alpha-scaled log-odds of eq. 7 sampled uniformly on ``t in [t0, t_end]``; each sample is
    clamped to ``[m_low, m_high]`` (the clamp of ``o``, in alpha-scaled log-odds); ``out_r``, ``out_c``,
    ``out_d`` are the traversal's buffers (:func:`~uncertnav_env.mapping.traversal.buffer_size` of the longest
    beam).
    """
    rows, cols = log_odds.shape
    inv_h = (table.shape[0] - 1) / (t_end - t0)
    last = table.shape[0] - 2
    px, py, yaw = pose[0], pose[1], pose[2]
    for b in range(angles.shape[0]):
        y = y_hat[b]
        u = u_hat[b]
        theta = yaw + angles[b]
        d_free = y + t0 * u  # up to here H = 0: clamped to m_low
        d_end = y + t_end * u  # from here on H = 0.5: no information
        scale = inv_h / u
        n = traverse(
            px, py, math.cos(theta), math.sin(theta), min(d_end, max_range), ox, oy, res, rows, cols,
            out_r, out_c, out_d,
        )  # fmt: skip
        for i in range(n):
            d = out_d[i]
            if d <= d_free:
                m = m_low
            elif d >= d_end:
                continue
            else:
                x = (d - d_free) * scale  # = (t - t0) * inv_h with t = (d - y) / u
                k = min(int(x), last)
                m = min(max(table[k] + (x - k) * (table[k + 1] - table[k]), m_low), m_high)
            log_odds[out_r[i], out_c[i]] += m
