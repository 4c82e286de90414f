"""The robot every layer shares: a differential-drive disc (its size and velocity limits).

A ground-floor module (standard library only), so the world's reachability check, the costmap, the generator and
the physics all read one robot radius, :data:`ROBOT_RADIUS`.
"""

from __future__ import annotations

from dataclasses import dataclass

from uncertnav_env.validate import is_number

ROBOT_RADIUS = 0.18
"""Disc radius [m] of the TurtleBot 2 of the paper's experiment (docs/design.md section 5.1: robot_radius 0.18 m):
the default of :class:`RobotConfig`, the costmap's inscribed radius and the generator's reachability check."""


@dataclass(frozen=True)
class RobotConfig:
    """The robot: a disc of ``radius`` [m] and ``height`` H [m] (paper eq. 1) with velocity limits.

    Defaults follow the TurtleBot 2 of the paper's experiment (:data:`ROBOT_RADIUS`).
    """

    radius: float = ROBOT_RADIUS
    """Disc radius [m]."""
    height: float = 1.2
    """Robot height H [m]: solids with ``z_min < height`` are collidable."""
    max_linear_speed: float = 1.0
    """Largest forward/backward speed [m/s]."""
    max_angular_speed: float = 2.0
    """Largest turn rate [rad/s]."""

    def __post_init__(self) -> None:
        for name in ("radius", "height", "max_linear_speed", "max_angular_speed"):
            value = getattr(self, name)
            if not is_number(value) or value <= 0:
                raise ValueError(f"RobotConfig.{name}: expected a positive finite number, got {value!r}")
