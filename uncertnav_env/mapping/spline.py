"""The measurement model of the uncertainty map (paper section III-C, eq. 7; docs/design.md section 4).

``Q`` approximates the density of ``t = (y - y_hat) / u_hat`` by a quadratic B-spline with finite support
``[-4, 4]`` and unit integral. As the paper says, it is derived numerically: a non-negative least-squares
fit of uniform quadratic B-splines (knot spacing 0.5, every basis function inside ``[-4, 4]``, so ``Q`` is
C1 on the whole real line and ``Q = Q' = 0`` at ``+-4``) to the standard density, renormalised to unit
integral.

* ``"laplace"``: fitted to the Laplace(0, 1) pdf (the paper's model; ~98% of its mass lies in ``[-4, 4]``).
* ``"gaussian"``: fitted to the N(0, 1) pdf the same way, on the same support. We do not use supereight's
  uniform quadratic B-spline (knots -3, -1, 1, 3): its support ``[-3, 3]`` would need the thickness
  ``tau = 3 u_hat`` instead of eq. 7's ``tau = 4 u_hat``; sharing support and ``tau`` keeps the two models
  comparable and eq. 7 unchanged.

With ``tau`` = half the support, the per-ray occupancy is ``H(t) = Qcdf(t) - 0.5 Qcdf(t - 4)`` (eq. 7):
0 for ``t <= -4`` (in front of the hit), 0.5 at the surface, 0.75 at ``t = 4`` and 0.5 again for ``t >= 8``.

The spline is held as piecewise polynomials on uniform pieces so that numba kernels evaluate it in O(1):
see :func:`q_pdf`, :func:`q_cdf`, :func:`q_occupancy` (scalar, for use inside kernels).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba import njit
from scipy.optimize import nnls

SplineModel = Literal["laplace", "gaussian"]
SUPPORT = 4.0
"""Half the support of ``Q``; also the occupied thickness ``tau = SUPPORT * u_hat`` behind the hit (eq. 7)."""
KNOT_SPACING = 0.5
"""Knot spacing of the fitted B-spline, in units of ``u_hat``."""
LOG_ODDS_TABLE_PER_UNIT = 1024
"""Samples per unit of ``t`` of :meth:`QuadraticSpline.log_odds_table`: interpolation error < 1e-6 alpha
where ``H`` lies in [0.03, 0.97]."""


@dataclass(frozen=True, eq=False)
class QuadraticSpline:
    """``Q`` as ``K`` quadratic pieces on ``[lo + k step, lo + (k + 1) step)``, ``k = 0..K-1``.

    Row ``k`` of ``coeffs`` is ``(a, b, c, cdf0)``: on piece ``k``, with ``s = t - (lo + k step)``,
    ``Q(t) = a + b s + c s^2`` and ``Qcdf(t) = cdf0 + a s + b s^2 / 2 + c s^3 / 3``. ``Q = 0`` outside
    ``[lo, lo + K step]``. ``t`` is dimensionless (error in units of ``u_hat``).
    """

    name: str
    lo: float
    step: float
    coeffs: np.ndarray

    @property
    def support(self) -> float:
        """Half the support (the support is ``[-support, support]``)."""
        return -self.lo

    def pdf(self, t: np.ndarray) -> np.ndarray:
        """``Q(t)``, elementwise."""
        return _vectorised(0, np.asarray(t, dtype=np.float64), self.lo, self.step, self.coeffs)

    def cdf(self, t: np.ndarray) -> np.ndarray:
        """``Qcdf(t)``, elementwise."""
        return _vectorised(1, np.asarray(t, dtype=np.float64), self.lo, self.step, self.coeffs)

    def occupancy(self, t: np.ndarray) -> np.ndarray:
        """``H(t) = Qcdf(t) - 0.5 Qcdf(t - support)`` (eq. 7), elementwise."""
        return _vectorised(2, np.asarray(t, dtype=np.float64), self.lo, self.step, self.coeffs)

    def log_odds_table(self, alpha: float, per_unit: int = LOG_ODDS_TABLE_PER_UNIT) -> np.ndarray:
        """``alpha * log(H / (1 - H))`` sampled on ``t = -support .. 2 support``, ``per_unit`` per unit of t.

        Map kernels interpolate it linearly and clamp the result (clamping the log-odds is clamping ``H``):
        one table lookup instead of two spline pieces and a logarithm. ``H`` is floored at 1e-300 where 0.
        """
        t = np.linspace(-self.support, 2.0 * self.support, round(3.0 * self.support * per_unit) + 1)
        h = np.clip(self.occupancy(t), 1e-300, 1.0)
        table = alpha * (np.log(h) - np.log1p(-h))
        table.setflags(write=False)
        return table


def _basis(t: np.ndarray, lo: float, step: float, n_pieces: int) -> np.ndarray:
    """Uniform quadratic B-splines ``B_j`` on knots ``lo + j step``; ``B_j`` covers pieces ``j, j+1, j+2``."""
    u = (t - lo) / step
    out = np.zeros((t.size, n_pieces - 2))
    for j in range(n_pieces - 2):
        s = u - j
        out[:, j] = np.where(
            (s >= 0) & (s < 1),
            0.5 * s**2,
            np.where(
                (s >= 1) & (s < 2),
                0.5 * (-2 * s**2 + 6 * s - 3),
                np.where((s >= 2) & (s < 3), 0.5 * (3 - s) ** 2, 0),
            ),
        )
    return out


def fit_spline(name: str, pdf, support: float = SUPPORT, step: float = KNOT_SPACING) -> QuadraticSpline:
    """Fit ``Q`` to a density ``pdf`` (vectorised callable) on ``[-support, support]`` (module docstring)."""
    n_pieces = round(2 * support / step)
    if n_pieces < 3 or not math.isclose(n_pieces * step, 2 * support):
        raise ValueError(f"fit_spline: knot spacing {step} must divide the support [-{support}, {support}]")
    lo = -support
    t = np.linspace(lo, support, 200 * n_pieces + 1)
    w, _ = nnls(_basis(t, lo, step, n_pieces), pdf(t))
    w /= w.sum() * step  # every basis function integrates to ``step``: unit integral
    wp = np.concatenate([[0.0, 0.0], w, [0.0, 0.0]])  # wp[k + 2] = w_k; w_{-2}, w_{-1}, w_{K-2}, w_{K-1} = 0
    coeffs = np.zeros((n_pieces, 4))
    for k in range(n_pieces):
        first, second, third = wp[k + 2], wp[k + 1], wp[k]  # B_k, B_{k-1}, B_{k-2} on piece k
        # In the unit variable s in [0, 1): 0.5 first s^2 + 0.5 second (1 + 2s - 2s^2) + 0.5 third (1-s)^2.
        a = 0.5 * (second + third)
        b = (second - third) / step
        c = (0.5 * first - second + 0.5 * third) / step**2
        coeffs[k, :3] = a, b, c
    pieces = coeffs[:, 0] * step + coeffs[:, 1] * step**2 / 2 + coeffs[:, 2] * step**3 / 3
    coeffs[1:, 3] = np.cumsum(pieces)[:-1]
    coeffs.setflags(write=False)
    return QuadraticSpline(name, lo, step, coeffs)


def _laplace_pdf(t: np.ndarray) -> np.ndarray:
    return 0.5 * np.exp(-np.abs(t))


def _gaussian_pdf(t: np.ndarray) -> np.ndarray:
    return np.exp(-0.5 * t**2) / math.sqrt(2 * math.pi)


_DENSITIES = {"laplace": _laplace_pdf, "gaussian": _gaussian_pdf}


@functools.cache
def spline_for(model: SplineModel) -> QuadraticSpline:
    """The fitted ``Q`` of an uncertainty model, ``"laplace"`` or ``"gaussian"`` (fitted once, cached)."""
    if model not in _DENSITIES:
        raise ValueError(f"unknown uncertainty model {model!r}; expected one of {sorted(_DENSITIES)}")
    return fit_spline(model, _DENSITIES[model])


@njit(cache=True)
def q_pdf(t: float, lo: float, step: float, coeffs: np.ndarray) -> float:
    """``Q(t)`` of the spline ``(lo, step, coeffs)`` (see :class:`QuadraticSpline`)."""
    if t < lo:
        return 0.0
    k = int((t - lo) / step)
    if k >= coeffs.shape[0]:
        return 0.0
    s = t - (lo + k * step)
    return coeffs[k, 0] + s * (coeffs[k, 1] + s * coeffs[k, 2])


@njit(cache=True)
def q_cdf(t: float, lo: float, step: float, coeffs: np.ndarray) -> float:
    """``Qcdf(t)`` of the spline ``(lo, step, coeffs)`` (see :class:`QuadraticSpline`)."""
    if t <= lo:
        return 0.0
    k = int((t - lo) / step)
    if k >= coeffs.shape[0]:
        return 1.0
    s = t - (lo + k * step)
    return coeffs[k, 3] + s * (coeffs[k, 0] + s * (0.5 * coeffs[k, 1] + s * coeffs[k, 2] / 3.0))


@njit(cache=True)
def q_occupancy(t: float, lo: float, step: float, coeffs: np.ndarray) -> float:
    """``H(t) = Qcdf(t) - 0.5 Qcdf(t - tau)``, ``tau = -lo`` = half the support (eq. 7)."""
    return q_cdf(t, lo, step, coeffs) - 0.5 * q_cdf(t + lo, lo, step, coeffs)


@njit(cache=True)
def _vectorised(which: int, t: np.ndarray, lo: float, step: float, coeffs: np.ndarray) -> np.ndarray:
    flat = t.ravel()
    out = np.empty(flat.size)
    for i in range(flat.size):
        if which == 0:
            out[i] = q_pdf(flat[i], lo, step, coeffs)
        elif which == 1:
            out[i] = q_cdf(flat[i], lo, step, coeffs)
        else:
            out[i] = q_occupancy(flat[i], lo, step, coeffs)
    return out.reshape(t.shape)
