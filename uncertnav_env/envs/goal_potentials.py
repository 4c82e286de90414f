"""The geodesic potentials of many robots in one compiled call: :class:`~.tasks.GoalField` evaluated for a batch.

The native vector env keeps one :class:`GoalFieldBatch` slot per robot, filled at each reset with the robot's
field, and reads every robot's potential (the ``progress="geodesic"`` reward shaping of every task preset) with
one kernel call per step instead of N Python calls (~3-10 us each). :func:`_potential` is
:meth:`GoalField.__call__ <uncertnav_env.envs.tasks.GoalField.__call__>` operation for operation, so the values
are the same to the bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, typed

from uncertnav_env.envs.tasks import GoalField


class GoalFieldBatch:
    """Slots for ``n`` robots' :class:`~.tasks.GoalField` and their batched evaluation."""

    def __init__(self, n: int) -> None:
        empty_field = np.full((1, 1), np.inf, np.float32)
        empty_nearest = np.zeros((2, 1, 1), np.int32)
        self._fields = typed.List([empty_field] * n)
        self._nearest = typed.List([empty_nearest] * n)
        self._params = np.zeros((n, 6))
        """Per robot: origin x, origin y [m], resolution [m], ceiling [m], goal x, goal y [m]."""

    def __getstate__(self) -> dict:  # numba's typed lists do not pickle: keep plain lists
        return {"fields": list(self._fields), "nearest": list(self._nearest), "params": self._params}

    def __setstate__(self, state: dict) -> None:
        self._fields, self._nearest = typed.List(state["fields"]), typed.List(state["nearest"])
        self._params = state["params"]

    def set(self, i: int, field: GoalField) -> None:
        """Robot ``i`` reads ``field`` from now on."""
        self._fields[i] = np.ascontiguousarray(field.field, np.float32)
        self._nearest[i] = np.ascontiguousarray(field._nearest, np.int32)
        self._params[i] = (*field.origin, field.resolution, field.ceiling, *field.goal)

    def __call__(self, poses: np.ndarray, rows: np.ndarray, out: np.ndarray) -> None:
        """``out[i]`` = robot i's potential [m] at ``poses[i]`` (x, y, ...) where ``rows[i]``."""
        _potentials(self._fields, self._nearest, self._params, poses, rows, out)


@njit(cache=True)
def _potentials(fields, nearest, params, poses, rows, out) -> None:
    for i in range(poses.shape[0]):
        if rows[i]:
            out[i] = _potential(fields[i], nearest[i], params[i], poses[i, 0], poses[i, 1])


@njit(cache=True)
def _potential(f, nearest, p, x, y) -> float:
    ox, oy, res, ceiling, gx, gy = p[0], p[1], p[2], p[3], p[4], p[5]
    rows, cols = f.shape
    u = (x - ox) / res - 0.5
    v = (y - oy) / res - 0.5
    c0, r0 = math.floor(u), math.floor(v)
    total = weight = 0.0
    for k in range(4):
        r = r0 + (k >> 1)
        c = c0 + (k & 1)
        wr = (v - r0) if k >> 1 else (1 - (v - r0))
        wc = (u - c0) if k & 1 else (1 - (u - c0))
        w = wr * wc
        if 0 <= r < rows and 0 <= c < cols and w > 0.0 and math.isfinite(f[r, c]):
            total += w * float(f[r, c])
            weight += w
    if weight > 0.0:
        return total / weight
    r = min(max(round(v), 0), rows - 1)
    c = min(max(round(u), 0), cols - 1)
    nr, nc = nearest[0, r, c], nearest[1, r, c]
    if not math.isfinite(f[nr, nc]):
        dx, dy = x - gx, y - gy
        return ceiling + math.sqrt(dx * dx + dy * dy)
    dx, dy = x - (ox + (nc + 0.5) * res), y - (oy + (nr + 0.5) * res)
    return float(f[nr, nc]) + math.sqrt(dx * dx + dy * dy)
