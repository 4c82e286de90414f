"""Pure-pursuit path following: (v, w) unicycle commands that drive the robot along a planned path.

The paper drives a TurtleBot with ``move_base`` (DWA local planner) along the navfn plan; the benchmark only
needs the robot to track the plan faithfully, so this is the classic pure pursuit (Coulter, CMU-RI-TR-92-01):
steer along the circular arc through the point one lookahead distance further along the path, turning in place
first when that point is far off the heading. Pure pursuit cuts inside a bend and swings wide after it; with
``max_shortcut`` the lookahead and the speed shrink where the arc to the pursued point would stray from the
path by more than that, so a plan that hugs a door jamb at the robot's inscribed radius is tracked without
swinging the robot into the jamb. It reads poses only (no physics), so any simulator can drive it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from uncertnav_env.validate import is_number


@dataclass(frozen=True)
class FollowerConfig:
    """Pure-pursuit parameters.

    Attributes:
        lookahead: arc length [m] along the path from the robot's closest point to the pursued point.
        max_linear_speed: forward speed limit [m/s].
        max_angular_speed: turn-rate limit [rad/s].
        turn_in_place_angle: heading error [rad] to the pursued point above which the robot stops and turns.
        heading_gain: turn rate per heading error [1/s] while turning in place.
        goal_tolerance: distance [m] to the path's last point at which the path is done.
        slow_down_distance: distance [m] to the last point below which the speed limit falls linearly to 0.
        max_shortcut: largest distance [m] the arc to the pursued point may stray from the path (its bulge off
            the chord plus the chord's distance to the path vertices it spans); the lookahead is halved, at
            most ``SHORTCUT_HALVINGS`` times, until it holds, and the speed limit with it, so the robot can
            turn where the path bends (None: the classic fixed lookahead and speed).
    """

    lookahead: float = 0.3
    max_linear_speed: float = 0.5
    max_angular_speed: float = 2.0
    turn_in_place_angle: float = math.radians(60.0)
    heading_gain: float = 3.0
    goal_tolerance: float = 0.1
    slow_down_distance: float = 0.4
    max_shortcut: float | None = None

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if v is None and name == "max_shortcut":
                continue
            if not is_number(v) or v <= 0:
                raise ValueError(f"FollowerConfig.{name} must be a finite number > 0, got {v!r}")


SHORTCUT_HALVINGS = 3
"""How often ``max_shortcut`` may halve the lookahead (to an eighth of it: 5 cm for 0.4 m)."""
_MAX_BULGE_ANGLE = math.radians(89.0)


class PathFollower:
    """Pure pursuit along a world path ``(K, 2)`` [m].

    The follower keeps its progress along the path (the arc length of the closest point, searched only a short
    window ahead so the robot never skips to a later, nearby part of a path that doubles back); start a new
    path with a new follower or :meth:`reset`.
    """

    def __init__(self, path: np.ndarray, config: FollowerConfig = FollowerConfig()):
        p = np.asarray(path, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1 or not np.isfinite(p).all():
            raise ValueError(f"PathFollower: path must be a finite (K >= 1, 2) array [m], got {p.shape}")
        keep = np.ones(len(p), dtype=bool)
        keep[1:] = np.any(np.diff(p, axis=0) != 0.0, axis=1)
        self.path = p[keep]
        self.config = config
        seg = np.diff(self.path, axis=0)
        self._seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self._arc = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self._progress = 0.0

    @property
    def length(self) -> float:
        """Path length [m]."""
        return float(self._arc[-1])

    @property
    def progress(self) -> float:
        """Arc length [m] of the closest path point reached so far."""
        return self._progress

    def reset(self) -> None:
        self._progress = 0.0

    def done(self, pose: np.ndarray) -> bool:
        """Whether ``pose = (x, y, yaw)`` is within the goal tolerance of the path's last point."""
        return math.dist(pose[:2], self.path[-1]) <= self.config.goal_tolerance

    def command(self, pose: np.ndarray) -> tuple[float, float]:
        """Commands ``(v [m/s], w [rad/s])`` for ``pose = (x [m], y [m], yaw [rad])``; (0, 0) once done."""
        x, y, yaw = (float(v) for v in pose)
        if self.done(pose):
            return 0.0, 0.0
        cfg = self.config
        shortcut = -1.0 if cfg.max_shortcut is None else cfg.max_shortcut
        self._progress, tx, ty, share = _track(
            self.path, self._seg_len, self._arc, self._progress, x, y, yaw, cfg.lookahead,
            cfg.max_linear_speed, shortcut, 2.0,
        )  # fmt: skip
        dx, dy = tx - x, ty - y
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        alpha = math.atan2(ly, lx)
        if abs(alpha) > cfg.turn_in_place_angle:
            w = cfg.heading_gain * alpha
            return 0.0, max(-cfg.max_angular_speed, min(cfg.max_angular_speed, w))
        to_goal = math.dist((x, y), self.path[-1])
        v = cfg.max_linear_speed * min(1.0, to_goal / cfg.slow_down_distance) * share
        curvature = 2.0 * ly / max(lx * lx + ly * ly, 1e-12)
        w = v * curvature
        if abs(w) > cfg.max_angular_speed:
            v *= cfg.max_angular_speed / abs(w)
            w = math.copysign(cfg.max_angular_speed, w)
        return v, w


# ---------------------------------------------------------------------------------------------------------
# The tracking kernel (the closest point, the pursued point and the bounded shortcut) in numba: 0.5 us instead
# of ~60 us of numpy and Python per command. It keeps the arithmetic of the plain Python and numpy version it
# replaced operation for operation (max/min with their tie rules, a float's ``v ** 2`` as libm's ``pow``,
# ``math.remainder`` exactly, no fused multiply-adds), so the commands are the same to the bit.


@njit(cache=True, inline="always")
def _pymax(a, b):
    return b if b > a else a  # Python's max(a, b): the first of equal values


@njit(cache=True, inline="always")
def _pymin(a, b):
    return b if b < a else a


@njit(cache=True, inline="always")
def _remainder(x, y):
    """``math.remainder(x, y)`` for finite ``x`` and ``y > 0`` (CPython's algorithm; the result is exact)."""
    absx, absy = abs(x), abs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


@njit(cache=True)
def _point_at(path, seg_len, arc, s):
    """The point at arc length ``s`` [m] (clamped to the path)."""
    s = _pymin(_pymax(s, 0.0), arc[-1])
    i = min(np.searchsorted(arc, s, side="right") - 1, seg_len.shape[0] - 1)
    if i < 0:
        return path[0, 0], path[0, 1]
    t = (s - arc[i]) / seg_len[i]
    return path[i, 0] + t * (path[i + 1, 0] - path[i, 0]), path[i, 1] + t * (path[i + 1, 1] - path[i, 1])


@njit(cache=True)
def _shortcut(path, arc, progress, x, y, yaw, tx, ty, s_end, max_shortcut, two):
    """How far [m] the pure-pursuit arc from ``(x, y)`` (heading ``yaw``) to ``(tx, ty)`` may stray from the
    path vertices up to arc length ``s_end``: the arc's bulge off its chord, ``(L / 2) tan(alpha / 2)``, plus
    the largest distance from the chord to those vertices (0 when the path runs straight ahead). ``two`` is
    2.0, passed in so that ``pow(v, two)`` stays libm's ``pow`` (Python's ``v ** 2``)."""
    dx, dy = tx - x, ty - y
    chord2 = dx * dx + dy * dy
    alpha = abs(_remainder(math.atan2(dy, dx) - yaw, 2.0 * math.pi))
    bulge = 0.5 * math.sqrt(chord2) * math.tan(_pymin(alpha, _MAX_BULGE_ANGLE) / 2.0)
    if bulge > max_shortcut:
        return bulge
    lo = np.searchsorted(arc, progress, side="right")
    hi = min(np.searchsorted(arc, s_end, side="left"), path.shape[0])
    worst, denom = 0.0, _pymax(chord2, 1e-300)
    for k in range(lo, hi):
        rx, ry = path[k, 0] - x, path[k, 1] - y
        t = _pymin(_pymax((rx * dx + ry * dy) / denom, 0.0), 1.0)
        worst = _pymax(worst, math.pow(rx - t * dx, two) + math.pow(ry - t * dy, two))
    return bulge + math.sqrt(worst)


@njit(cache=True)
def _track(path, seg_len, arc, progress, x, y, yaw, lookahead, max_speed, max_shortcut, two):
    """One command's tracking: the new progress (the arc length of the closest point of the path within a
    window ahead, never less than before) and the pursued point one lookahead beyond it, with the share of the
    lookahead used (``max_shortcut < 0``: no shortcut bound). Returns ``(progress, tx, ty, share)``."""
    n_pts = path.shape[0]
    if n_pts >= 2:
        window = progress + 2.0 * lookahead + max_speed
        lo = max(np.searchsorted(arc, progress, side="right") - 1, 0)
        hi = max(np.searchsorted(arc, window, side="right"), lo + 1)
        n = min(max(0, min(hi, n_pts) - lo), max(0, min(hi + 1, n_pts) - lo - 1))
        if n == 0:
            raise ValueError("attempt to get argmin of an empty sequence")
        best, best_t, j = np.inf, 0.0, 0
        for i in range(n):
            k = lo + i
            ax, ay = path[k, 0], path[k, 1]
            abx, aby = path[k + 1, 0] - ax, path[k + 1, 1] - ay
            t = ((x - ax) * abx + (y - ay) * aby) / max(seg_len[k] * seg_len[k], 1e-300)
            t = t if t > 0.0 else 0.0  # np.clip(t, 0, 1)
            t = t if t < 1.0 else 1.0
            d = math.hypot(ax + t * abx - x, ay + t * aby - y)
            if d < best:
                best, best_t, j = d, t, i
        progress = _pymax(progress, arc[lo + j] + best_t * seg_len[lo + j])
    share = 1.0
    if max_shortcut >= 0.0:
        for _ in range(SHORTCUT_HALVINGS):
            s_end = progress + share * lookahead
            tx, ty = _point_at(path, seg_len, arc, s_end)
            if _shortcut(path, arc, progress, x, y, yaw, tx, ty, s_end, max_shortcut, two) <= max_shortcut:
                return progress, tx, ty, share
            share *= 0.5
    tx, ty = _point_at(path, seg_len, arc, progress + share * lookahead)
    return progress, tx, ty, share
