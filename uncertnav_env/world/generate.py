"""Seeded procedural office floors and the raster reachability check used to validate every world.

:func:`generate_office` builds a world-file mapping (the same format as ``worlds/*.yaml``) and passes it
through :func:`~uncertnav_env.world.model.world_from_dict`, so generated worlds are validated like files and can be
saved with :func:`~uncertnav_env.world.model.save_world`. :func:`~uncertnav_env.world.reachability.reachability` (re-exported
here) answers which goals a disc robot can reach from the start on a raster of the collidable solids.

A floor is built in four steps, each a small class or function over one shared :class:`_Plan`:
:class:`_Structure` (facade, corridors, bands of rooms, doors, glass), :class:`_Furnisher` (tables, benches,
shelves, pillars, cabinets, clutter), :func:`_connect` (resample furniture that cuts a door, corridor or
room off) and :func:`_pick_goals`. :data:`DIVERSE_OFFICE` is the configuration of the training-data collector
(glass with and without mullions, frames and sills, furniture of many sizes and heights, clutter); the
default :class:`OfficeGenConfig` draws exactly the random numbers it always did, so floors from a seed stay the
same.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import scipy.ndimage
import shapely

from uncertnav_env.world.model import (
    SHELF_DEFAULTS,
    WORLD_FORMAT,
    WORLD_FORMAT_VERSION,
    World,
    solid_footprints,
    world_from_dict,
)
from uncertnav_env.world.reachability import Reachability, reachability  # noqa: F401 (re-exported)

Range = tuple[float, float]


_FLUSH = 0.05
"""Least gap [m] between a wall and furniture standing against it."""


@dataclass(frozen=True)
class OfficeGenConfig:
    """Parameters of :func:`generate_office`. Pairs are ``(low, high)`` ranges sampled uniformly (counts:
    inclusive integer ranges; a range with low = high is that value and draws nothing); lengths in metres,
    probabilities in [0, 1] (0 draws nothing)."""

    width: Range = (30.0, 60.0)
    """Floor extent along the corridors [m]."""
    depth: Range = (16.0, 36.0)
    """Floor extent across the corridors [m]."""
    two_corridor_depth: float = 22.0
    """Floors at least this deep [m] get two corridors, a middle band of rooms and a cross corridor."""
    corridor_width: Range = (2.0, 3.0)
    """[m]"""
    room_width: Range = (3.0, 7.0)
    """Room extent along the corridor [m]."""
    room_depth: Range = (4.0, 7.0)
    """Depth of the office bands along the facades [m]."""
    door_width: Range = (0.9, 1.2)
    """Clear width of a door gap [m]."""
    glass_front_probability: float = 0.25
    """A room's front onto the corridor is a glass partition (with a door) instead of a wall."""
    glass_partition_probability: float = 0.15
    """A wall between two neighbouring rooms (or a room and the cross corridor) is glass."""
    open_room_probability: float = 0.15
    """A room between the two corridors is an open area: no front walls, pillars at its corners."""
    second_door_probability: float = 0.4
    """A room between the two corridors that faces both has a door onto each."""
    mullion_spacing: Range = (1.5, 1.5)
    """Spacing [m] of the opaque mullions of a glass partition, drawn per partition."""
    mullion_free_probability: float = 0.0
    """A glass partition has mullions only at its ends (``mullion_spacing`` 0)."""
    glass_frame_probability: float = 0.0
    """A glass partition has opaque frame posts (``frame_width`` wide) at its ends and at its door."""
    frame_width: Range = (0.08, 0.15)
    """[m]"""
    glass_sill_probability: float = 0.0
    """A glass partition stands on an opaque sill (a low wall) ``sill_height`` high: seen by the lidar when
    it reaches the scan plane."""
    sill_height: Range = (0.1, 0.5)
    """[m]"""
    tables: tuple[int, int] = (6, 14)
    benches: tuple[int, int] = (3, 8)
    shelves: tuple[int, int] = (1, 4)
    blocks: tuple[int, int] = (2, 6)
    """Pillars (corridors, open areas) and cabinets (against room walls)."""
    clutter: tuple[int, int] = (0, 0)
    """Small boxes (some below the scan plane) and slabs above the floor (wall-mounted desks, counters)."""
    table_length: Range | None = None
    """Table length range [m]; ``None``: a footprint from :data:`TABLE_SIZES`."""
    table_width: Range = (0.6, 1.3)
    """Table width range [m] (with ``table_length``; capped at the drawn length)."""
    table_height: Range = (0.75, 0.75)
    """Height of a table top [m] (coffee table to bar table)."""
    bench_length: Range = (1.2, 2.0)
    bench_width: Range = (0.4, 0.45)
    bench_height: Range = (0.45, 0.45)
    leg_size: Range = (0.05, 0.05)
    """Square legs of tables and benches [m]."""
    shelf_length: Range = (0.8, 2.4)
    shelf_width: Range = (0.3, 0.45)
    shelf_height: Range = (1.8, 1.8)
    """Height of an open shelf's top board and posts [m]."""
    shelf_lowest_board: Range = (0.4, 0.4)
    """Height of its lowest board [m]: above the scan plane only the posts show in a scan."""
    shelf_boards: tuple[int, int] = (4, 4)
    shelf_post_size: Range = (0.04, 0.04)
    """Side of a shelf's square corner posts [m]."""
    cabinet_length: Range = (0.6, 1.2)
    cabinet_width: Range = (0.4, 0.6)
    cabinet_height: Range = (1.0, 2.0)
    pillar_size: Range = (0.3, 0.5)
    """Side of a square pillar [m]."""
    clutter_size: Range = (0.2, 0.6)
    clutter_height: Range = (0.1, 1.0)
    """Height of a clutter box [m]: below the lidar's scan plane some are invisible to it."""
    slab_probability: float = 0.3
    """A piece of clutter is a slab from ``slab_bottom`` to 3-10 cm above it instead of a box."""
    slab_bottom: Range = (0.35, 1.0)
    """[m] (above the scan plane, below the robot's top)."""
    pillar_probability: float = 0.4
    """A block is a pillar (else a cabinet)."""
    corridor_bench_probability: float = 0.6
    """A bench stands in a corridor (else in a room)."""
    corridor_clutter_probability: float = 0.3
    free_table_probability: float = 0.5
    """A table stands free in its room (else against a wall)."""
    wall_gap: Range = (0.05, 0.05)
    """Gap [m] between a wall and the furniture standing against it (below the robot's diameter: no way
    behind it; beams through a table or shelf end on the wall this far behind it)."""
    free_shelf_probability: float = 0.0
    """An open shelf stands free in its room, a room divider with a passage all round (else against a wall)."""
    crowded_door_probability: float = 0.0
    """A room's door is crowded: a table, bench or open shelf stands along its wall inside the room, partly in
    front of it (a shelf off the wall half-hiding the door: beams through the door pass between its posts),
    as long as the door stays passable (else furniture keeps 0.3 m beside the door and 1.3 m in front)."""
    metal_cabinet_probability: float = 0.5
    """A cabinet or clutter box is metal (else wood)."""
    n_goals: int = 15
    goal_clearance: float = 0.5
    """Minimum distance [m] from a goal to any solid."""
    passage: float = 0.8
    """Minimum gap [m] between two pieces of furniture, and between furniture and a wall unless it stands
    against that wall, so that the robot can pass everywhere between them."""
    wall_thickness: float = 0.15
    """[m]"""
    facade_thickness: float = 0.3
    """[m]"""
    wall_height: float = 2.5
    """[m] (also the height of pillars)."""
    facade_height: float = 3.0
    """[m]"""
    robot_radius: float = 0.18
    """Disc radius [m] used by the reachability check."""
    resolution: float = 0.05
    """Raster cell size [m] of the reachability check."""

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                lo, hi = value
                if not 0 <= lo <= hi:
                    raise ValueError(f"OfficeGenConfig.{f.name}: expected 0 <= low <= high, got {(lo, hi)}")
            elif f.name.endswith("_probability") and not 0.0 <= value <= 1.0:
                raise ValueError(f"OfficeGenConfig.{f.name}: expected a probability, got {value}")
        if self.door_width[0] < 2 * self.robot_radius + 0.1:
            raise ValueError(f"OfficeGenConfig.door_width: {self.door_width} too narrow for the robot")
        if self.corridor_width[0] < 2 * self.robot_radius + 1.0:
            raise ValueError(
                f"OfficeGenConfig.corridor_width: {self.corridor_width} leaves no room for benches"
            )
        if self.room_width[0] < self.door_width[1] + 1.0 or self.room_depth[0] < 3.0:
            raise ValueError(
                "OfficeGenConfig.room_width/room_depth: rooms too small for a door and furniture"
            )
        if min(self.table_width[0], self.bench_width[0], (self.table_length or (1, 1))[0]) <= 2 * (
            self.leg_size[1] + LEG_INSET
        ):
            raise ValueError(f"OfficeGenConfig.leg_size: {self.leg_size} too thick for the narrowest top")
        if self.wall_gap[0] < _FLUSH or self.wall_gap[1] >= 2 * self.robot_radius:
            raise ValueError(
                f"OfficeGenConfig.wall_gap: expected {_FLUSH} <= gap < the robot's diameter "
                f"{2 * self.robot_radius}, got {self.wall_gap}"
            )
        if self.shelf_lowest_board[1] >= self.shelf_height[0] or self.shelf_boards[0] < 1:
            raise ValueError(
                "OfficeGenConfig.shelf_lowest_board/shelf_boards: need lowest board below the shelf height "
                f"and at least one board, got {self.shelf_lowest_board}, {self.shelf_height}, {self.shelf_boards}"
            )
        if (
            self.n_goals < 1
            or self.goal_clearance < self.robot_radius
            or self.passage < 2 * self.robot_radius
        ):
            raise ValueError(
                "OfficeGenConfig: need n_goals >= 1, goal_clearance >= robot_radius and "
                "passage >= robot diameter"
            )


TABLE_SIZES = (
    (0.7, 0.7),
    (0.8, 0.8),
    (1.2, 0.7),
    (1.2, 0.8),
    (1.4, 0.7),
    (1.6, 0.8),
    (1.8, 0.9),
    (2.0, 1.0),
    (2.0, 1.3),
)
"""Table footprints ``(length, width)`` [m]: bistro to meeting table (paper: 0.7 x 0.7 up to 2 x 1.3)."""

LEG_INSET = 0.03
"""How far [m] the world file insets legs from the corners of a top (uncertnav_env.world.model)."""

DIVERSE_OFFICE = OfficeGenConfig(
    glass_front_probability=0.35,
    glass_partition_probability=0.25,
    mullion_spacing=(0.8, 3.0),
    mullion_free_probability=0.3,
    glass_frame_probability=0.4,
    glass_sill_probability=0.3,
    clutter=(4, 14),
    table_length=(0.5, 2.4),
    table_width=(0.45, 1.4),
    table_height=(0.35, 1.1),
    bench_length=(0.8, 2.5),
    bench_width=(0.3, 0.6),
    bench_height=(0.3, 0.55),
    leg_size=(0.03, 0.08),
    tables=(6, 18),
    benches=(3, 10),
    shelves=(2, 6),
    shelf_height=(0.9, 2.2),
    shelf_lowest_board=(0.1, 0.8),
    shelf_boards=(2, 6),
    shelf_post_size=(0.02, 0.06),
    free_shelf_probability=0.4,
    wall_gap=(0.05, 0.35),
)
"""The training-data collector's floors: more and more varied glass (mullion spacing, mullions only at the
ends, opaque frames, sills that may or may not reach the scan plane), tables and benches of many sizes and
heights (coffee tables whose top sits just above the scan plane, bar tables), thinner and thicker legs, and
clutter (low boxes the lidar passes over, slabs above the scan plane), and open shelves of many builds (lowest
board below or above the scan plane, thin and thick posts) against walls and standing free as room dividers, and
furniture that stands up to 0.35 m off the wall it backs onto."""

_MIN_SEGMENT = 0.05
"""Shorter wall or glass pieces [m] are left out."""
_OPEN_PILLAR = 0.2
"""Half side [m] of the pillars at the corners of an open area."""
_OPEN_KEEPOUT = 1.2
"""Depth [m] into an open area kept free of furniture along its open fronts."""
_ANCHOR_OFFSET = 0.8
"""Distance [m] from a door or an open front to the points that must stay reachable (anchors)."""
_DOOR_MARGIN = 0.4
"""Least wall [m] between a door and the room's corner."""
_GLASS_DOOR_EXTRA = 0.06
"""Extra door gap [m] in glass: the end mullions stand in the gap."""
_DOOR_KEEPOUT = (0.3, 1.3)
"""Furniture-free margin [m] beside a door and depth on both sides of it."""
_CROWDING_KINDS = ("shelf", "table", "bench")
_CROWD_COVER = (0.1, 0.6)
"""Share of a crowded door's width that its piece of furniture stands in front of."""
_BACK_TO_BACK = 1.6
"""A middle band deeper than this many times the largest room depth holds two rows of rooms."""
_JITTER = 0.5
"""Half range [m] of the random shift of the middle wall and of a single corridor."""
_CROSS_CORRIDOR_SPAN = (0.3, 0.7)
"""Where the cross corridor may lie, as fractions of the floor width."""
_CORRIDOR_END = 0.6
"""Distance [m] of the corridor-end anchors from the facade."""
_START = (1.0, (1.2, 1.5))
"""Start: distance [m] from the west facade, and the half sizes [m] of the furniture-free box around it."""
_SILL_THICKNESS = 0.05
"""[m]"""
_SLAB_THICKNESS = (0.03, 0.1)
"""Range [m] of the thickness of a clutter slab."""
_PLACE_TRIES = 40
"""Placement attempts per piece of furniture before it is left out."""
_GOAL_CANDIDATES = 40
"""Random reachable cells per goal from which goals are picked by farthest-point selection."""
_GOAL_START_GAP = 1.0
"""Least distance [m] from a goal to the start."""
_REPAIR_ROUNDS = 6
"""Times a piece that cuts the floor apart is resampled before pieces are only dropped."""


@dataclass
class _Region:
    """A room, open area or corridor: ``box`` is its free interior ``(x0, y0, x1, y1)`` [m]."""

    name: str
    kind: str
    box: tuple[float, float, float, float]

    def contains(self, x: float, y: float) -> bool:
        x0, y0, x1, y1 = self.box
        return x0 <= x <= x1 and y0 <= y <= y1


@dataclass
class _Piece:
    """A placed piece of furniture: its world-file entry and axis-aligned footprint box [m]."""

    kind: str
    entry: dict[str, Any]
    box: tuple[float, float, float, float]


@dataclass
class _Plan:
    """The floor under construction: structure obstacles, regions, furniture keep-outs, anchors (points that
    must stay reachable), furniture pieces, the start and the extent [m]."""

    obstacles: list[dict[str, Any]] = field(default_factory=list)
    regions: list[_Region] = field(default_factory=list)
    keepouts: list[tuple[float, float, float, float]] = field(default_factory=list)
    anchors: list[tuple[float, float]] = field(default_factory=list)
    crowded_doors: list[tuple[float, float, float, float]] = field(default_factory=list)
    """``(x0, x1, y, room_side)`` of the doors without a keep-out (``crowded_door_probability``)."""
    pieces: list[_Piece] = field(default_factory=list)
    start: tuple[float, float] = (0.0, 0.0)
    width: float = 0.0
    depth: float = 0.0

    def mapping(self, name: str, goals: list[dict[str, Any]]) -> dict[str, Any]:
        """The world-file mapping of the floor with ``goals``."""
        return {
            "format": WORLD_FORMAT,
            "version": WORLD_FORMAT_VERSION,
            "name": name,
            "description": f"generated office floor, {self.width:.1f} x {self.depth:.1f} m",
            "start": {"xy": [_r(self.start[0]), _r(self.start[1])], "yaw_deg": 0.0},
            "goals": goals,
            "obstacles": self.obstacles + [p.entry for p in self.pieces],
        }


class _Draws:
    """Random draws of a builder. :meth:`u` always draws; :meth:`opt` and :meth:`chance` skip the generator
    for a fixed range or a zero probability, so the optional features, when off, leave the sequence of draws
    (hence the floor of a seed) unchanged."""

    def __init__(self, rng: np.random.Generator, cfg: OfficeGenConfig, plan: _Plan):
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


def _box_gap(a, b) -> float:
    dx = max(a[0] - b[2], b[0] - a[2], 0.0)
    dy = max(a[1] - b[3], b[1] - a[3], 0.0)
    return float(np.hypot(dx, dy))


def _r(v: float) -> float:
    return round(float(v), 3)


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[_r(x0), _r(y0)], [_r(x1), _r(y0)], [_r(x1), _r(y1)], [_r(x0), _r(y1)]]


def _around(box: tuple[float, float, float, float], margin: float) -> tuple[float, float, float, float]:
    return (box[0] - margin, box[1] - margin, box[2] + margin, box[3] + margin)


class _Structure(_Draws):
    """Facade, one or two corridors, bands of rooms with doors, glass, open areas and a cross corridor."""

    def segment(self, kind: str, a: tuple[float, float], b: tuple[float, float], **extra: Any) -> None:
        if np.hypot(b[0] - a[0], b[1] - a[1]) < _MIN_SEGMENT:
            return
        entry: dict[str, Any] = {"kind": kind, "points": [[_r(a[0]), _r(a[1])], [_r(b[0]), _r(b[1])]]}
        if kind == "wall":
            entry["height"] = self.cfg.wall_height
        self.plan.obstacles.append({**entry, **extra})

    def glass_style(self) -> dict[str, Any]:
        """Draw one partition's glass: ``mullion_spacing`` (if not the world default), ``frame`` width [m]
        (0: none) and ``sill`` height [m] (0: none)."""
        cfg = self.cfg
        style: dict[str, Any] = {"frame": 0.0, "sill": 0.0, "entry": {}}
        if self.chance(cfg.mullion_free_probability):
            style["entry"]["mullion_spacing"] = 0.0
        elif cfg.mullion_spacing != (1.5, 1.5):
            style["entry"]["mullion_spacing"] = _r(self.opt(cfg.mullion_spacing))
        if self.chance(cfg.glass_frame_probability):
            style["frame"] = self.opt(cfg.frame_width)
        if self.chance(cfg.glass_sill_probability):
            style["sill"] = _r(self.opt(cfg.sill_height))
        return style

    def partition(self, kind: str, a, b, style: dict[str, Any] | None) -> None:
        """A wall, or a glass pane from ``a`` to ``b`` in ``style`` (frame posts at both ends, a sill)."""
        if kind != "glass" or style is None:
            self.segment(kind, a, b)
            return
        a, b = np.asarray(a, float), np.asarray(b, float)
        length = float(np.hypot(*(b - a)))
        f = style["frame"]
        if f and length > 2 * f + _MIN_SEGMENT:
            step = (b - a) / length * f
            self.segment("wall", a, a + step)
            self.segment("wall", b - step, b)
            a, b = a + step, b - step
        self.segment("glass", a, b, **style["entry"])
        if style["sill"]:
            self.segment("wall", a, b, height=style["sill"], thickness=_SILL_THICKNESS)

    def open_front(self, x0: float, x1: float, y: float, room_side: float) -> None:
        cfg, plan = self.cfg, self.plan
        for x in (x0, x1):
            if cfg.facade_thickness < x < self.plan.width - cfg.facade_thickness:
                box = (x - _OPEN_PILLAR, y - _OPEN_PILLAR, x + _OPEN_PILLAR, y + _OPEN_PILLAR)
                plan.obstacles.append({"kind": "block", "polygon": _rect(*box), "height": cfg.wall_height})
                plan.keepouts.append(_around(box, cfg.passage))
        plan.keepouts.append(
            (x0, min(y, y + room_side * _OPEN_KEEPOUT), x1, max(y, y + room_side * _OPEN_KEEPOUT))
        )
        plan.anchors.append(((x0 + x1) / 2, y + room_side * _ANCHOR_OFFSET))

    def front(self, x0: float, x1: float, y: float, room_side: float, style: str, door: bool) -> None:
        """The wall of a room facing a corridor at ``y`` (``room_side`` = +1 if the room lies above)."""
        if style == "open":
            self.open_front(x0, x1, y, room_side)
            return
        kind = "glass" if style == "glass" else "wall"
        if not door:
            self.partition(kind, (x0, y), (x1, y), self.glass_style() if kind == "glass" else None)
            return
        dw = self.u(self.cfg.door_width) + (_GLASS_DOOR_EXTRA if kind == "glass" else 0.0)
        d0 = float(self.rng.uniform(x0 + _DOOR_MARGIN, x1 - _DOOR_MARGIN - dw))
        glass = self.glass_style() if kind == "glass" else None
        self.partition(kind, (x0, y), (d0, y), glass)
        self.partition(kind, (d0 + dw, y), (x1, y), glass)
        if self.chance(self.cfg.crowded_door_probability):
            self.plan.crowded_doors.append((d0, d0 + dw, y, room_side))
        else:
            side, deep = _DOOR_KEEPOUT
            self.plan.keepouts.append((d0 - side, y - deep, d0 + dw + side, y + deep))
        self.plan.anchors += [(d0 + dw / 2, y + _ANCHOR_OFFSET), (d0 + dw / 2, y - _ANCHOR_OFFSET)]

    def split(self, xa: float, xb: float) -> list[float]:
        lo, hi = self.cfg.room_width
        xs = [xa]
        while xb - xs[-1] > hi:
            w = self.u((lo, hi))
            xs.append(xs[-1] + (w if xb - xs[-1] - w >= lo else (xb - xs[-1]) / 2))
        return xs + [xb]

    def wall_or_glass(self, probability: float, a, b) -> None:
        kind = "glass" if self.rng.random() < probability else "wall"
        self.partition(kind, a, b, self.glass_style() if kind == "glass" else None)

    def band(
        self, name: str, xs: list[float], y0: float, y1: float, fronts: dict[float, float], middle: bool
    ) -> None:
        """A band of rooms between ``y0`` and ``y1`` split at ``xs``; ``fronts`` maps each corridor-facing
        y to the side (+1/-1) the rooms lie on; ``middle`` bands (between corridors) may hold open areas."""
        cfg, half = self.cfg, self.cfg.facade_thickness / 2
        for i, (x0, x1) in enumerate(zip(xs[:-1], xs[1:], strict=True)):
            if i > 0:
                self.wall_or_glass(cfg.glass_partition_probability, (x0, y0), (x0, y1))
            is_open = middle and self.rng.random() < cfg.open_room_probability
            sides = list(fronts)
            door_sides = {sides[int(self.rng.integers(len(sides)))]}
            if len(sides) == 2 and self.rng.random() < cfg.second_door_probability:
                door_sides = set(sides)
            for y, side in fronts.items():
                style = (
                    "open"
                    if is_open
                    else ("glass" if self.rng.random() < cfg.glass_front_probability else "wall")
                )
                self.front(x0, x1, y, side, style, y in door_sides)
            kind = "open" if is_open else "room"
            self.plan.regions.append(
                _Region(f"{name}{i:02d}", kind, (x0 + half, y0 + half, x1 - half, y1 - half))
            )

    def two_corridors(self, cw: float) -> list[tuple[float, float]]:
        """South and north corridors, the middle band between them (one or two rows of rooms) and the
        cross corridor; returns the corridors' ``(y0, y1)``."""
        cfg, w, d = self.cfg, self.plan.width, self.plan.depth
        lo, hi = cfg.room_depth
        s = self.u((lo, max(lo, min(hi, (d - 2 * cw - lo) / 2))))
        n = self.u((lo, max(lo, min(hi, d - 2 * cw - s - lo))))
        corridors = [(s, s + cw), (d - n - cw, d - n)]
        (ya, yb), (yc, yd) = corridors
        self.band("south", self.split(0.0, w), 0.0, ya, {ya: -1.0}, False)
        self.band("north", self.split(0.0, w), yd, d, {yd: 1.0}, False)
        lo_x, hi_x = _CROSS_CORRIDOR_SPAN
        xc = self.u((lo_x * w, hi_x * w - cw))
        for side, (xa, xb) in (("west", (0.0, xc)), ("east", (xc + cw, w))):
            if yc - yb > _BACK_TO_BACK * hi:  # deep middle band: two rows of rooms back to back
                ym = (yb + yc) / 2 + self.u((-_JITTER, _JITTER))
                self.segment("wall", (xa, ym), (xb, ym))
                self.band(f"{side}_a", self.split(xa, xb), yb, ym, {yb: 1.0}, True)
                self.band(f"{side}_b", self.split(xa, xb), ym, yc, {yc: -1.0}, True)
            else:
                self.band(side, self.split(xa, xb), yb, yc, {yb: 1.0, yc: -1.0}, True)
        for x in (xc, xc + cw):
            self.wall_or_glass(cfg.glass_partition_probability, (x, yb), (x, yc))
        wh = cfg.wall_thickness / 2
        self.plan.regions.append(_Region("cross_corridor", "corridor", (xc + wh, yb, xc + cw - wh, yc)))
        side, deep = _DOOR_KEEPOUT
        for y0, y1 in corridors:
            self.plan.keepouts.append((xc - side, y0 - deep, xc + cw + side, y1 + deep))
        self.plan.anchors.append((xc + cw / 2, (yb + yc) / 2))
        return corridors

    def one_corridor(self, cw: float) -> list[tuple[float, float]]:
        """One corridor across the middle between a south and a north band of rooms."""
        w, d = self.plan.width, self.plan.depth
        s = (d - cw) / 2 + self.u((-_JITTER, _JITTER))
        self.band("south", self.split(0.0, w), 0.0, s, {s: -1.0}, False)
        self.band("north", self.split(0.0, w), s + cw, d, {s + cw: 1.0}, False)
        return [(s, s + cw)]

    def build(self) -> None:
        cfg, plan = self.cfg, self.plan
        plan.width, plan.depth = w, d = self.u(cfg.width), self.u(cfg.depth)
        cw, half, wh = self.u(cfg.corridor_width), cfg.facade_thickness / 2, cfg.wall_thickness / 2
        facade = [[0, 0], [_r(w), 0], [_r(w), _r(d)], [0, _r(d)], [0, 0]]
        plan.obstacles.append(
            {"kind": "wall", "points": facade, "thickness": cfg.facade_thickness, "height": cfg.facade_height}
        )
        corridors = self.two_corridors(cw) if d >= cfg.two_corridor_depth else self.one_corridor(cw)
        for k, (y0, y1) in enumerate(corridors):
            plan.regions.append(_Region(f"corridor{k}", "corridor", (half, y0 + wh, w - half, y1 - wh)))
            mid = (y0 + y1) / 2
            plan.anchors += [(half + _CORRIDOR_END, mid), (w / 2, mid), (w - half - _CORRIDOR_END, mid)]
        distance, (kx, ky) = _START
        plan.start = (half + distance, (corridors[0][0] + corridors[0][1]) / 2)
        sx, sy = plan.start
        plan.keepouts.append((sx - kx, sy - ky, sx + kx, sy + ky))


class _Furnisher(_Draws):
    """Tables, benches, open shelves, pillars, cabinets and clutter, each placed where it fits."""

    def fits(self, box: tuple[float, float, float, float], region: _Region) -> bool:
        """Inside the region, against a wall (``_FLUSH`` to ``wall_gap`` off it) or a passage away from it,
        clear of doors and furniture."""
        rx0, ry0, rx1, ry1 = region.box
        gaps = (box[0] - rx0, box[1] - ry0, rx1 - box[2], ry1 - box[3])
        against = max(2 * _FLUSH, self.cfg.wall_gap[1] + 1e-9)
        if any(g < _FLUSH - 1e-9 or against < g < self.cfg.passage for g in gaps):
            return False
        if any(_box_gap(box, k) == 0.0 for k in self.plan.keepouts):
            return False
        return all(_box_gap(box, p.box) >= self.cfg.passage for p in self.plan.pieces)

    def region(self, kind: str) -> _Region:
        cfg, regions = self.cfg, self.plan.regions
        if kind == "bench":
            in_corridor = self.rng.random() < cfg.corridor_bench_probability
        elif kind == "clutter":
            in_corridor = self.chance(cfg.corridor_clutter_probability)
        else:
            in_corridor = kind == "pillar"
        pool = [r for r in regions if (r.kind == "corridor") == in_corridor]
        return pool[int(self.rng.integers(len(pool)))]

    def footprint(self, kind: str) -> tuple[float, float]:
        """``(length, width)`` [m] of a piece of ``kind``."""
        cfg = self.cfg
        if kind == "table":
            if cfg.table_length is None:
                return TABLE_SIZES[int(self.rng.integers(len(TABLE_SIZES)))]
            length = self.u(cfg.table_length)
            return length, min(length, self.u(cfg.table_width))
        ranges = {
            "bench": (cfg.bench_length, cfg.bench_width),
            "shelf": (cfg.shelf_length, cfg.shelf_width),
            "cabinet": (cfg.cabinet_length, cfg.cabinet_width),
            "clutter": (cfg.clutter_size, cfg.clutter_size),
        }
        if kind in ranges:
            return self.u(ranges[kind][0]), self.u(ranges[kind][1])
        side = self.u(cfg.pillar_size)
        return side, side

    def position(
        self, kind: str, region: _Region, ex: float, ey: float, along_x: bool
    ) -> tuple[float, float]:
        """Centre [m] of an ``ex`` x ``ey`` piece: free-standing (tables, clutter and shelves, by chance) with
        a passage all round, else against the wall its long side runs along."""
        rx0, ry0, rx1, ry1 = region.box
        cfg = self.cfg
        rng, margin = self.rng, cfg.passage
        free = {
            "table": cfg.free_table_probability,
            "clutter": cfg.free_table_probability,
            "shelf": cfg.free_shelf_probability,
        }.get(kind, 0.0)
        if free and rng.random() < free:
            cx = rng.uniform(rx0 + margin + ex / 2, max(rx0 + margin + ex / 2, rx1 - margin - ex / 2))
            cy = rng.uniform(ry0 + margin + ey / 2, max(ry0 + margin + ey / 2, ry1 - margin - ey / 2))
            return cx, cy
        side = int(rng.integers(2))
        gap = self.opt(cfg.wall_gap)
        if along_x:
            cx = rng.uniform(rx0 + ex / 2, max(rx0 + ex / 2, rx1 - ex / 2))
            return cx, (ry0 + gap + ey / 2 if side == 0 else ry1 - gap - ey / 2)
        cy = rng.uniform(ry0 + ey / 2, max(ry0 + ey / 2, ry1 - ey / 2))
        return (rx0 + gap + ex / 2 if side == 0 else rx1 - gap - ex / 2), cy

    def entry(self, kind: str, box, centre, size, along_x: bool) -> dict[str, Any]:
        """The world-file entry of a placed piece (heights and materials drawn here)."""
        cfg = self.cfg
        if kind in ("table", "bench", "shelf"):
            entry = {
                "kind": kind,
                "center": [_r(centre[0]), _r(centre[1])],
                "size": [_r(size[0]), _r(size[1])],
                "yaw_deg": 0.0 if along_x else 90.0,
            }
            if kind == "shelf":
                return entry | self.shelf_build()
            height = cfg.table_height if kind == "table" else cfg.bench_height
            if height[0] != height[1]:
                entry["height"] = _r(self.opt(height))
            if cfg.leg_size[0] != cfg.leg_size[1]:
                entry["leg_size"] = _r(self.opt(cfg.leg_size))
            return entry
        if kind == "pillar":
            return {
                "kind": "block",
                "polygon": _rect(*box),
                "height": cfg.wall_height,
                "material": "concrete",
            }
        material = "metal" if self.rng.random() < cfg.metal_cabinet_probability else "wood"
        z: dict[str, float] = {}
        if kind == "clutter" and self.chance(cfg.slab_probability):
            z["z_min"] = bottom = _r(self.u(cfg.slab_bottom))
            z["height"] = _r(bottom + self.u(_SLAB_THICKNESS))
        else:
            z["height"] = _r(self.u(cfg.clutter_height if kind == "clutter" else cfg.cabinet_height))
        return {"kind": "block", "polygon": _rect(*box), **z, "material": material}

    def shelf_build(self) -> dict[str, Any]:
        """The drawn fields of an open shelf's entry (none where its ranges are fixed at the world file's
        defaults)."""
        cfg = self.cfg
        build: dict[str, Any] = {}
        for key, pair in (
            ("height", cfg.shelf_height),
            ("lowest_board", cfg.shelf_lowest_board),
            ("post_size", cfg.shelf_post_size),
        ):
            if pair[0] != pair[1] or pair[0] != SHELF_DEFAULTS[key]:
                build[key] = _r(self.opt(pair))
        low, high = cfg.shelf_boards
        if (low, high) != (SHELF_DEFAULTS["boards"],) * 2:
            build["boards"] = low if low == high else self.count(cfg.shelf_boards)
        return build

    def place(self, kind: str) -> _Piece | None:
        """Sample a piece of ``kind`` where it fits; ``None`` after :data:`_PLACE_TRIES` failed tries."""
        for _ in range(_PLACE_TRIES):
            region = self.region(kind)
            length, width = self.footprint(kind)
            rx0, ry0, rx1, ry1 = region.box
            along_x = rx1 - rx0 > ry1 - ry0 if region.kind == "corridor" else self.rng.random() < 0.5
            ex, ey = (length, width) if along_x else (width, length)
            cx, cy = self.position(kind, region, ex, ey, along_x)
            box = (cx - ex / 2, cy - ey / 2, cx + ex / 2, cy + ey / 2)
            if self.fits(box, region):
                return _Piece(kind, self.entry(kind, box, (cx, cy), (length, width), along_x), box)
        return None

    def crowd(self, door: tuple[float, float, float, float]) -> _Piece | None:
        """A table, bench or open shelf inside the room of a crowded ``door``, along its wall and
        ``wall_gap`` off it, in front of ``_CROWD_COVER`` of the door's width from one side (``None`` where
        it does not fit)."""
        d0, d1, y, room_side = door
        px, py = (d0 + d1) / 2, y + room_side * _ANCHOR_OFFSET
        region = next((r for r in self.plan.regions if r.contains(px, py)), None)
        if region is None or region.kind == "corridor":
            return None
        kind = _CROWDING_KINDS[int(self.rng.integers(len(_CROWDING_KINDS)))]
        length, width = self.footprint(kind)
        cover = self.u(_CROWD_COVER) * (d1 - d0)
        gap = self.opt(self.cfg.wall_gap)
        cy = region.box[1] + gap + width / 2 if room_side > 0 else region.box[3] - gap - width / 2
        x0 = d0 + cover - length if self.rng.random() < 0.5 else d1 - cover
        box = (x0, cy - width / 2, x0 + length, cy + width / 2)
        if not self.fits(box, region):
            return None
        return _Piece(kind, self.entry(kind, box, (x0 + length / 2, cy), (length, width), True), box)

    def build(self) -> None:
        cfg, rng = self.cfg, self.rng
        for door in self.plan.crowded_doors:
            piece = self.crowd(door)
            if piece is not None:
                self.plan.pieces.append(piece)
        kinds = (
            ["table"] * self.count(cfg.tables)
            + ["bench"] * self.count(cfg.benches)
            + ["shelf"] * self.count(cfg.shelves)
        )
        kinds += [
            "pillar" if rng.random() < cfg.pillar_probability else "cabinet"
            for _ in range(self.count(cfg.blocks))
        ]
        if cfg.clutter[1] > 0:
            kinds += ["clutter"] * self.count(cfg.clutter)
        for kind in kinds:
            piece = self.place(kind)
            if piece is not None:
                self.plan.pieces.append(piece)


def _blocker(plan: _Plan, cfg: OfficeGenConfig, reach: Reachability, cut: list[tuple[float, float]]) -> int:
    """Index of a piece that borders both the reached region and a cut-off anchor's region (else the
    piece nearest to the first cut-off anchor)."""
    labels, _ = scipy.ndimage.label(reach.free)
    rows, cols = reach.cell(np.asarray(cut)).T
    cut_labels = np.unique(labels[rows, cols])
    grow = cfg.robot_radius + 3 * cfg.resolution
    for i, p in enumerate(plan.pieces):
        (r0, c0), (r1, c1) = reach.cell(
            np.array([[p.box[0] - grow, p.box[1] - grow], [p.box[2] + grow, p.box[3] + grow]])
        )
        window = (slice(max(r0, 0), r1 + 1), slice(max(c0, 0), c1 + 1))
        if reach.reached[window].any() and np.isin(labels[window], cut_labels[cut_labels > 0]).any():
            return i
    centres = np.array([[(p.box[0] + p.box[2]) / 2, (p.box[1] + p.box[3]) / 2] for p in plan.pieces])
    return int(np.argmin(np.hypot(*(centres - np.asarray(cut[0])).T)))


def _connect(
    plan: _Plan, furnisher: _Furnisher, name: str, rounds: int = _REPAIR_ROUNDS
) -> tuple[World, Reachability]:
    """Build the world; while furniture cuts a door, corridor or room off (an anchor unreachable), resample
    the piece that blocks (after ``rounds`` resamples, drop it). Returns the world (with the start as
    provisional goal) and its reachability."""
    cfg = furnisher.cfg
    start_goal = [{"name": "start", "xy": [_r(plan.start[0]), _r(plan.start[1])]}]
    for attempt in range(rounds + len(plan.pieces) + 1):
        world = world_from_dict(plan.mapping(name, start_goal), source="<generate_office>")
        reach = reachability(world, cfg.robot_radius, cfg.resolution)
        rows, cols = reach.cell(np.asarray(plan.anchors)).T
        cut = [a for a, ok in zip(plan.anchors, reach.reached[rows, cols], strict=True) if not ok]
        if not cut:
            return world, reach
        if not plan.pieces:
            raise RuntimeError(f"generate_office: structure leaves {cut[0]} unreachable (a generator bug)")
        removed = plan.pieces.pop(_blocker(plan, cfg, reach, cut))
        replacement = furnisher.place(removed.kind) if attempt < rounds else None
        if replacement is not None:
            plan.pieces.append(replacement)
    raise AssertionError("unreachable")


def _pick_goals(
    plan: _Plan, cfg: OfficeGenConfig, rng: np.random.Generator, world: World, reach: Reachability
) -> list[dict[str, Any]]:
    """``n_goals`` reachable points with clearance, spread by farthest-point selection, named by region."""
    cells = np.flatnonzero(reach.reached)
    pick = rng.choice(cells, size=min(len(cells), _GOAL_CANDIDATES * cfg.n_goals), replace=False)
    r, c = np.unravel_index(pick, reach.reached.shape)
    xy = np.column_stack(
        [reach.origin[0] + (c + 0.5) * cfg.resolution, reach.origin[1] + (r + 0.5) * cfg.resolution]
    )
    tree = shapely.STRtree(solid_footprints(world.solids))
    hits = tree.query(shapely.points(xy), predicate="dwithin", distance=cfg.goal_clearance)
    xy = np.delete(xy, np.unique(hits[0]), axis=0)
    xy = xy[np.hypot(*(xy - plan.start).T) >= _GOAL_START_GAP]
    if len(xy) < cfg.n_goals:
        raise RuntimeError(f"generate_office: only {len(xy)} goal candidates for {cfg.n_goals} goals")
    chosen = [int(rng.integers(len(xy)))]
    dist = np.hypot(*(xy - xy[chosen[0]]).T)
    for _ in range(cfg.n_goals - 1):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.hypot(*(xy - xy[chosen[-1]]).T))
    goals = []
    for k, i in enumerate(chosen):
        x, y = xy[i]
        region = next((g.name for g in plan.regions if g.contains(x, y)), "floor")
        goals.append({"name": f"g{k:02d}_{region}", "xy": [_r(x), _r(y)]})
    return goals


def generate_office(rng: np.random.Generator, config: OfficeGenConfig = OfficeGenConfig()) -> World:
    """A random office floor: facade, one or two corridors, bands of offices with doors (some with glass
    fronts or glass partitions), open areas with pillars, a cross corridor, tables, benches, open shelves,
    pillars, cabinets (and clutter, see :data:`DIVERSE_OFFICE`), and ``n_goals`` goals that a disc robot can
    reach from the start (checked on a raster with :func:`reachability`; furniture that cuts anything off is
    resampled). Same ``rng`` state -> same world."""
    plan = _Plan()
    name = f"office_{int(rng.integers(2**32)):08x}"
    _Structure(rng, config, plan).build()
    furnisher = _Furnisher(rng, config, plan)
    furnisher.build()
    world, reach = _connect(plan, furnisher, name)
    goals = _pick_goals(plan, config, rng, world, reach)
    return world_from_dict(plan.mapping(name, goals), source="<generate_office>")
