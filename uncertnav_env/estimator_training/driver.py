"""The data collector's driver: teleop-like trips through a world (paper section IV-A: the operator who
recorded the datasets). Trips go to the world's goals and to random reachable places along a shortest path on a
raster inflated by a clearance; a reactive controller slows down and turns away from anything the robot could hit
(it sees the true distance y, as the operator sees tables and glass); a random wander on the turn rate, random
cruise speeds and occasional look-around turns on the spot make the trajectories varied."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.ndimage

from uncertnav_env.robot import RobotConfig
from uncertnav_env.sensing.lidar import Lidar
from uncertnav_env.validate import check_fields
from uncertnav_env.world.model import World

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


class TripPlanner:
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


class Driver:
    """Trips and the reactive controller; yields ``(v, w)`` commands."""

    def __init__(
        self, world: World, lidar: Lidar, drive: DriveConfig, robot: RobotConfig, rng: np.random.Generator
    ):
        self.planner = TripPlanner(world, drive, robot)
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
