"""Small statistics shared by the benchmarks and the policy evaluation: confidence intervals of proportions."""

from __future__ import annotations

import math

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
