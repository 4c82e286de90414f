"""The floor under construction, shared by the generator's steps: its regions (rooms, open areas, corridors), the
furniture pieces placed so far, keep-outs and anchors (:class:`Plan`), and the random draws of a step
(:class:`Draws`). Lengths in metres; every coordinate written to the world file is rounded to the millimetre."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uncertnav_env.world.fileformat import WORLD_FORMAT, WORLD_FORMAT_VERSION
from uncertnav_env.world.generate.config import OfficeGenConfig, Range

ANCHOR_OFFSET = 0.8
"""Distance [m] from a door or an open front to the points that must stay reachable (anchors)."""


@dataclass
class Region:
    """A room, open area or corridor: ``box`` is its free interior ``(x0, y0, x1, y1)`` [m]."""

    name: str
    kind: str
    box: tuple[float, float, float, float]

    def contains(self, x: float, y: float) -> bool:
        x0, y0, x1, y1 = self.box
        return x0 <= x <= x1 and y0 <= y <= y1


@dataclass
class Piece:
    """A placed piece of furniture: its world-file entry and axis-aligned footprint box [m]."""

    kind: str
    entry: dict[str, Any]
    box: tuple[float, float, float, float]


@dataclass
class Plan:
    """The floor under construction: structure obstacles, regions, furniture keep-outs, anchors (points that
    must stay reachable), furniture pieces, the start and the extent [m]."""

    obstacles: list[dict[str, Any]] = field(default_factory=list)
    regions: list[Region] = field(default_factory=list)
    keepouts: list[tuple[float, float, float, float]] = field(default_factory=list)
    anchors: list[tuple[float, float]] = field(default_factory=list)
    crowded_doors: list[tuple[float, float, float, float]] = field(default_factory=list)
    """``(x0, x1, y, room_side)`` of the doors without a keep-out (``crowded_door_probability``)."""
    pieces: list[Piece] = field(default_factory=list)
    cuts: list[Any] = field(default_factory=list)
    """Shapely polygons furniture keeps out of: the cut-off corners of the floor, grown by the facade's half
    thickness (``chamfer_probability``)."""
    grow: float = 0.0
    """How far [m] the finish's cells may reach beyond the walls they replace: the reachability checks of the
    plan grow the robot's radius by it, so that what they find reachable stays reachable when finished."""
    start: tuple[float, float] = (0.0, 0.0)
    width: float = 0.0
    depth: float = 0.0

    def mapping(self, name: str, goals: list[dict[str, Any]], private: bool = False) -> dict[str, Any]:
        """The world-file mapping of the floor with ``goals``; ``private`` keeps the generator's own keys of the
        obstacles (those starting with ``_``, e.g. :data:`CELLS`), which a world file does not take."""
        obstacles = self.obstacles + [p.entry for p in self.pieces]
        if not private:
            obstacles = [public(o) for o in obstacles]
        return {
            "format": WORLD_FORMAT,
            "version": WORLD_FORMAT_VERSION,
            "name": name,
            "description": f"generated office floor, {self.width:.1f} x {self.depth:.1f} m",
            "start": {"xy": [rounded(self.start[0]), rounded(self.start[1])], "yaw_deg": 0.0},
            "goals": goals,
            "obstacles": obstacles,
        }


CELLS = "_cells"
"""Private key of a glass obstacle to be built of cells by the finish (``cell_glass_probability``)."""


def public(entry: dict[str, Any]) -> dict[str, Any]:
    """``entry`` without the generator's private keys (those starting with ``_``)."""
    if not any(k.startswith("_") for k in entry):
        return entry
    return {k: v for k, v in entry.items() if not k.startswith("_")}


class Draws:
    """Random draws of a builder. :meth:`u` always draws; :meth:`opt` and :meth:`chance` skip the generator
    for a fixed range or a zero probability, so the optional features, when off, leave the sequence of draws
    (hence the floor of a seed) unchanged."""

    def __init__(self, rng: np.random.Generator, cfg: OfficeGenConfig, plan: Plan):
        self.rng, self.cfg, self.plan = rng, cfg, plan

    def u(self, pair: Range) -> float:
        return float(self.rng.uniform(*pair))

    def opt(self, pair: Range) -> float:
        lo, hi = pair
        return float(lo) if lo == hi else float(self.rng.uniform(lo, hi))

    def chance(self, p: float) -> bool:
        return p > 0 and self.rng.random() < p

    def count(self, pair: tuple[int, int]) -> int:
        return int(self.rng.integers(pair[0], pair[1] + 1))


def rounded(v: float) -> float:
    """``v`` [m] rounded to the millimetre, as the generator writes every coordinate and size."""
    return round(float(v), 3)


def box_corners(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    """The corners of an axis-aligned box [m], counter-clockwise, rounded: a block's ``polygon``."""
    return [
        [rounded(x0), rounded(y0)],
        [rounded(x1), rounded(y0)],
        [rounded(x1), rounded(y1)],
        [rounded(x0), rounded(y1)],
    ]
