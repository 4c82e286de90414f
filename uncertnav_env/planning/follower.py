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

import bisect
import math
from dataclasses import dataclass

import numpy as np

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
        self._arc_list, self._vertices = self._arc.tolist(), self.path.tolist()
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

    def _point_at(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), self.length)
        i = min(bisect.bisect_right(self._arc_list, s) - 1, len(self._seg_len) - 1)
        if i < 0:
            return self.path[0]
        t = (s - self._arc[i]) / self._seg_len[i]
        return self.path[i] + t * (self.path[i + 1] - self.path[i])

    def _update_progress(self, xy: np.ndarray) -> None:
        if len(self.path) < 2:
            return
        window = self._progress + 2.0 * self.config.lookahead + self.config.max_linear_speed
        lo = max(int(np.searchsorted(self._arc, self._progress, side="right")) - 1, 0)
        hi = max(int(np.searchsorted(self._arc, window, side="right")), lo + 1)
        a, b = self.path[lo:hi], self.path[lo + 1 : hi + 1]
        n = min(len(a), len(b))
        a, b = a[:n], b[:n]
        ab = b - a
        seg_len2 = np.maximum(self._seg_len[lo : lo + n] ** 2, 1e-300)
        t = np.clip(np.einsum("ij,ij->i", xy - a, ab) / seg_len2, 0.0, 1.0)
        d = np.hypot(*(a + t[:, None] * ab - xy).T)
        j = int(np.argmin(d))
        self._progress = max(self._progress, float(self._arc[lo + j] + t[j] * self._seg_len[lo + j]))

    def _pursued_point(self, xy: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
        """The point one lookahead along the path and the share of ``lookahead`` used: ``max_shortcut``
        halves it until the arc to the pursued point keeps to the path."""
        cfg = self.config
        share = 1.0
        for _ in range(SHORTCUT_HALVINGS if cfg.max_shortcut is not None else 0):
            s_end = self._progress + share * cfg.lookahead
            target = self._point_at(s_end)
            if self._shortcut(xy, yaw, target, s_end) <= cfg.max_shortcut:
                return target, share
            share *= 0.5
        return self._point_at(self._progress + share * cfg.lookahead), share

    def _shortcut(self, xy: np.ndarray, yaw: float, target: np.ndarray, s_end: float) -> float:
        """How far [m] the pure-pursuit arc from ``xy`` (heading ``yaw``) to ``target`` may stray from the path
        vertices up to arc length ``s_end``: the arc's bulge off its chord, ``(L / 2) tan(alpha / 2)``, plus
        the largest distance from the chord to those vertices (0 when the path runs straight ahead)."""
        dx, dy = float(target[0] - xy[0]), float(target[1] - xy[1])
        chord2 = dx * dx + dy * dy
        alpha = abs(math.remainder(math.atan2(dy, dx) - yaw, math.tau))
        bulge = 0.5 * math.sqrt(chord2) * math.tan(min(alpha, _MAX_BULGE_ANGLE) / 2.0)
        if bulge > self.config.max_shortcut:
            return bulge
        # a few vertices per lookahead: plain Python beats numpy's per-call overhead here
        lo = bisect.bisect_right(self._arc_list, self._progress)
        hi = bisect.bisect_left(self._arc_list, s_end)
        x0, y0, worst, denom = float(xy[0]), float(xy[1]), 0.0, max(chord2, 1e-300)
        for vx, vy in self._vertices[lo:hi]:
            rx, ry = vx - x0, vy - y0
            t = min(max((rx * dx + ry * dy) / denom, 0.0), 1.0)
            worst = max(worst, (rx - t * dx) ** 2 + (ry - t * dy) ** 2)
        return bulge + math.sqrt(worst)

    def command(self, pose: np.ndarray) -> tuple[float, float]:
        """Commands ``(v [m/s], w [rad/s])`` for ``pose = (x [m], y [m], yaw [rad])``; (0, 0) once done."""
        x, y, yaw = (float(v) for v in pose)
        if self.done(pose):
            return 0.0, 0.0
        cfg = self.config
        xy = np.array([x, y])
        self._update_progress(xy)
        target, share = self._pursued_point(xy, yaw)
        dx, dy = target[0] - x, target[1] - y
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
