"""World model: obstacles with a material and a height interval, goals and a start pose.

A world is a set of :class:`Solid` prisms (a polygon footprint in metres extruded over a height interval
``[z_min, z_max]`` in metres), built from the higher-level obstacles of a world file
(:mod:`uncertnav_env.world.fileformat`: walls, glass walls, tables, benches, open shelves, blocks). Whether the
single-height 2D lidar sees a solid, and whether the robot can hit it, follows from its material and height
interval alone (paper eq. 1, docs/design.md section 1):

* the lidar at height ``h*`` sees a solid when ``z_min <= h* <= z_max``; glass (``specular``) returns only
  near normal incidence;
* the robot of height ``H`` can hit a solid when ``z_min < H``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import shapely


@dataclass(frozen=True)
class Material:
    """How a material reacts to a 2D lidar beam.

    ``opaque`` returns at any incidence; ``specular`` (glass) returns only when the beam is within the
    lidar's specular angle of the surface normal (docs/design.md section 1).
    """

    name: str
    lidar: Literal["opaque", "specular"]


MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        Material("concrete", "opaque"),
        Material("wood", "opaque"),
        Material("metal", "opaque"),
        Material("fabric", "opaque"),
        Material("glass", "specular"),
    )
}


@dataclass(frozen=True, eq=False)
class Solid:
    """A vertical prism: CCW polygon footprint ``(k, 2)`` [m] extruded over ``[z_min, z_max]`` [m]."""

    polygon: np.ndarray
    material: str
    z_min: float
    z_max: float
    obstacle: int
    """Index of the world-file obstacle this solid was built from."""
    part: str
    """Which part of the obstacle: wall, pane, mullion, top, leg, seat, board, post, block."""

    def edges(self) -> np.ndarray:
        """Polygon edges as ``(k, 4)`` rows ``x0, y0, x1, y1`` [m]."""
        p = self.polygon
        return np.hstack([p, np.roll(p, -1, axis=0)])

    def visible_at(self, height: float) -> bool:
        """Whether a horizontal beam at ``height`` [m] meets this solid (ignoring glass specularity)."""
        return self.z_min <= height <= self.z_max

    def collidable(self, robot_height: float) -> bool:
        """Whether a robot of ``robot_height`` [m] standing on the floor can hit this solid."""
        return self.z_min < robot_height and self.z_max > 0.0

    @property
    def specular(self) -> bool:
        return MATERIALS[self.material].lidar == "specular"


@dataclass(frozen=True)
class Goal:
    name: str
    xy: tuple[float, float]
    """Position [m]."""


@dataclass(frozen=True, eq=False)
class World:
    """An indoor floor: solids, named goals and a start pose ``(x [m], y [m], yaw [rad])``."""

    name: str
    solids: tuple[Solid, ...]
    goals: tuple[Goal, ...]
    start: tuple[float, float, float]
    description: str = ""
    spec: Mapping[str, Any] = field(default_factory=dict, repr=False)
    """The validated world-file mapping this world was built from (used by :func:`save_world`)."""
    source: str = "<memory>"

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounds ``(x_min, y_min, x_max, y_max)`` [m] of all solids, goals and the start."""
        pts = [s.polygon for s in self.solids] + [np.array([g.xy for g in self.goals] + [self.start[:2]])]
        allp = np.vstack(pts)
        return (*allp.min(axis=0).tolist(), *allp.max(axis=0).tolist())

    @property
    def goal_points(self) -> np.ndarray:
        """Goal positions ``(G, 2)`` [m] in file order."""
        return np.array([g.xy for g in self.goals], dtype=np.float64).reshape(-1, 2)

    def collidable_solids(self, robot_height: float) -> list[Solid]:
        return [s for s in self.solids if s.collidable(robot_height)]

    def invisible_solids(self, robot_height: float, lidar_height: float) -> list[Solid]:
        """Solids the robot can hit but the lidar does not reliably see: glass, table tops, bench seats,
        shelf boards. These are the hand-annotated obstacles the paper's Table II scores against."""
        return [
            s
            for s in self.solids
            if s.collidable(robot_height) and (s.specular or not s.visible_at(lidar_height))
        ]

    def seen_by_laser(self, robot_height: float, lidar_height: float) -> World:
        """This world without its :meth:`invisible_solids`: what a perfect map built from the lidar's scans
        holds (a SLAM map that missed every glass pane and table top); named goals and start unchanged."""
        hidden = {id(s) for s in self.invisible_solids(robot_height, lidar_height)}
        solids = tuple(s for s in self.solids if id(s) not in hidden)
        return replace(self, name=f"{self.name} (laser map)", solids=solids, spec={})


def rectangle(center: Iterable[float], size: Iterable[float], yaw: float = 0.0) -> np.ndarray:
    """CCW corners ``(4, 2)`` [m] of a ``size = (length along yaw, width)`` rectangle rotated by ``yaw`` [rad]."""
    cx, cy = center
    hl, hw = np.asarray(size, dtype=np.float64) / 2.0
    local = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def solid_bounds(solids: Iterable[Solid]) -> np.ndarray:
    """Axis-aligned bounds ``(S, 4)`` rows ``x_min, y_min, x_max, y_max`` [m] of ``solids`` (one numpy pass over
    all vertices, grouped by polygon size: fast for worlds of many solids)."""
    polygons = [s.polygon for s in solids]
    out = np.zeros((len(polygons), 4))
    sizes = np.array([len(p) for p in polygons], dtype=np.int64)
    for k in np.unique(sizes).tolist():
        rows = np.flatnonzero(sizes == k)
        pts = np.stack([polygons[i] for i in rows.tolist()])
        out[rows] = np.hstack([pts.min(axis=1), pts.max(axis=1)])
    return out


def solid_footprints(solids: Iterable[Solid]) -> np.ndarray:
    """The footprints of ``solids`` as an ``(S,)`` array of shapely polygons [m], whatever their vertex counts
    (blocks may be triangles or L shapes beside the rectangles)."""
    polygons = [s.polygon for s in solids]
    if not polygons:
        return np.empty(0, dtype=object)
    sizes = [len(p) for p in polygons]
    rings = shapely.linearrings(np.concatenate(polygons), indices=np.repeat(np.arange(len(polygons)), sizes))
    return shapely.polygons(rings)
