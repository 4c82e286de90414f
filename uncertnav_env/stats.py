"""Small statistics shared by the benchmarks, the policy evaluation and the RL report: confidence intervals of
proportions (Wilson), and the aggregate of several training runs that rliable recommends (Agarwal et al.,
"Deep Reinforcement Learning at the Edge of the Statistical Precipice", NeurIPS 2021): the interquartile mean
with a stratified bootstrap confidence interval."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

Z_95 = 1.959964
"""Standard-normal quantile of a two-sided 95% interval."""


def wilson_interval(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score 95% interval of a proportion k/n, as fractions ((0, 1) when n = 0)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def iqm(values, axis: int | None = None) -> np.ndarray | float:
    """Interquartile mean: the mean of ``values`` (all of them, or along ``axis``) after dropping the
    ``floor(n / 4)`` smallest and the ``floor(n / 4)`` largest of their ``n``. This is rliable's
    ``aggregate_iqm``, i.e. ``scipy.stats.trim_mean(values, 0.25, axis=None)``: where ``n / 4`` is not a whole
    number it trims less (5 runs: the mean of the middle 3), never a fraction of a value."""
    x = np.asarray(values, dtype=np.float64)
    if axis is None:
        x, axis = x.reshape(-1), 0
    x = np.moveaxis(x, axis, -1)
    n = x.shape[-1]
    if n == 0:
        raise ValueError("iqm: no values")
    cut = n // 4
    return np.sort(x, axis=-1)[..., cut : n - cut].mean(axis=-1)


def stratified_bootstrap_ci(
    scores,
    statistic: Callable[..., np.ndarray] = iqm,
    *,
    reps: int = 50_000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic`` over a (runs, tasks) score matrix, resampling the runs
    within each task (rliable's ``StratifiedBootstrap``: every cell of a resample draws its run, with
    replacement, from the same task's column; its ``get_interval_estimates`` with ``method="percentile"``).
    ``statistic(x, axis=1)`` maps the (reps, runs * tasks) resamples to one value each (:func:`iqm`,
    ``np.mean``). A 1-D ``scores`` is one task. Seeded (``seed``): the same scores give the same interval."""
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.size == 0:
        raise ValueError(f"scores: expected a non-empty (runs, tasks) matrix, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("scores: every score must be finite")
    if not (isinstance(reps, int) and reps >= 1) or not 0.0 < confidence < 1.0:
        raise ValueError(f"expected reps >= 1 and 0 < confidence < 1, got {reps!r} and {confidence!r}")
    runs, tasks = x.shape
    rng = np.random.default_rng(seed)
    column = np.arange(tasks)
    values = []
    chunk = max(1, 2_000_000 // x.size)  # resamples per block: a few tens of MB at most
    for start in range(0, reps, chunk):
        n = min(chunk, reps - start)
        picked = x[rng.integers(0, runs, size=(n, runs, tasks)), column]
        values.append(np.asarray(statistic(picked.reshape(n, -1), axis=1), dtype=np.float64))
    alpha = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(np.concatenate(values), [alpha, 100.0 - alpha])
    return float(low), float(high)
