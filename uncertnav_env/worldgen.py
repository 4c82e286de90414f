"""Seeded procedural office floors and the raster reachability check used to validate every world.

:func:`generate_office` builds a world-file mapping (the same format as ``worlds/*.yaml``) and passes it
through :func:`~uncertnav_env.world.world_from_dict`, so generated worlds are validated like files and can be
saved with :func:`~uncertnav_env.world.save_world`. :func:`~uncertnav_env.reachability.reachability` (re-exported
here) answers which goals a disc robot can reach from the start on a raster of the collidable solids.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.ndimage
import shapely

from uncertnav_env.reachability import Reachability, reachability  # noqa: F401 (re-exported)
from uncertnav_env.world import WORLD_FORMAT, WORLD_FORMAT_VERSION, World, world_from_dict


@dataclass(frozen=True)
class OfficeGenConfig:
    """Parameters of :func:`generate_office`. Pairs are ``(low, high)`` ranges sampled uniformly (counts:
    inclusive integer ranges); lengths in metres, probabilities in [0, 1]."""

    width: tuple[float, float] = (30.0, 60.0)
    """Floor extent along the corridors [m]."""
    depth: tuple[float, float] = (16.0, 36.0)
    """Floor extent across the corridors [m]."""
    two_corridor_depth: float = 22.0
    """Floors at least this deep [m] get two corridors, a middle band of rooms and a cross corridor."""
    corridor_width: tuple[float, float] = (2.0, 3.0)
    """[m]"""
    room_width: tuple[float, float] = (3.0, 7.0)
    """Room extent along the corridor [m]."""
    room_depth: tuple[float, float] = (4.0, 7.0)
    """Depth of the office bands along the facades [m]."""
    door_width: tuple[float, float] = (0.9, 1.2)
    """Clear width of a door gap [m]."""
    glass_front_probability: float = 0.25
    """A room's front onto the corridor is a glass partition (with a door) instead of a wall."""
    glass_partition_probability: float = 0.15
    """A wall between two neighbouring rooms (or a room and the cross corridor) is glass."""
    open_room_probability: float = 0.15
    """A room between the two corridors is an open area: no front walls, pillars at its corners."""
    second_door_probability: float = 0.4
    """A room between the two corridors that faces both has a door onto each."""
    tables: tuple[int, int] = (6, 14)
    benches: tuple[int, int] = (3, 8)
    shelves: tuple[int, int] = (1, 4)
    blocks: tuple[int, int] = (2, 6)
    """Pillars (corridors, open areas) and cabinets (against room walls)."""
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
    """[m]"""
    robot_radius: float = 0.18
    """Disc radius [m] used by the reachability check."""
    resolution: float = 0.05
    """Raster cell size [m] of the reachability check."""

    def __post_init__(self):
        for name in (
            "width",
            "depth",
            "corridor_width",
            "room_width",
            "room_depth",
            "door_width",
            "tables",
            "benches",
            "shelves",
            "blocks",
        ):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"OfficeGenConfig.{name}: expected 0 <= low <= high, got {(lo, hi)}")
        for name in (
            "glass_front_probability",
            "glass_partition_probability",
            "open_room_probability",
            "second_door_probability",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"OfficeGenConfig.{name}: expected a probability, got {getattr(self, name)}")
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

_FLUSH = 0.05
"""Gap [m] between a wall and furniture standing against it."""


@dataclass
class _Region:
    """A room, open area or corridor: ``box`` is its free interior ``(x0, y0, x1, y1)`` [m]."""

    name: str
    kind: str
    box: tuple[float, float, float, float]


@dataclass
class _Piece:
    """A placed piece of furniture: its world-file entry and axis-aligned footprint box [m]."""

    kind: str
    entry: dict[str, Any]
    box: tuple[float, float, float, float]


def _box_gap(a, b) -> float:
    dx = max(a[0] - b[2], b[0] - a[2], 0.0)
    dy = max(a[1] - b[3], b[1] - a[3], 0.0)
    return float(np.hypot(dx, dy))


def _r(v: float) -> float:
    return round(float(v), 3)


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[_r(x0), _r(y0)], [_r(x1), _r(y0)], [_r(x1), _r(y1)], [_r(x0), _r(y1)]]


@dataclass
class _Floor:
    """Builds one office floor: structure (facade, corridors, bands of rooms), furniture, goals."""

    rng: np.random.Generator
    cfg: OfficeGenConfig
    obstacles: list[dict[str, Any]] = field(default_factory=list)
    regions: list[_Region] = field(default_factory=list)
    keepouts: list[tuple[float, float, float, float]] = field(default_factory=list)
    anchors: list[tuple[float, float]] = field(default_factory=list)
    pieces: list[_Piece] = field(default_factory=list)
    start: tuple[float, float] = (0.0, 0.0)
    width: float = 0.0
    depth: float = 0.0

    def u(self, pair: tuple[float, float]) -> float:
        return float(self.rng.uniform(*pair))

    # -- structure --------------------------------------------------------------------------------------

    def segment(self, kind: str, a: tuple[float, float], b: tuple[float, float]) -> None:
        if np.hypot(b[0] - a[0], b[1] - a[1]) < 0.05:
            return
        entry: dict[str, Any] = {"kind": kind, "points": [[_r(a[0]), _r(a[1])], [_r(b[0]), _r(b[1])]]}
        if kind == "wall":
            entry["height"] = self.cfg.wall_height
        self.obstacles.append(entry)

    def front(self, x0: float, x1: float, y: float, room_side: float, style: str, door: bool) -> None:
        """The wall of a room facing a corridor at ``y`` (``room_side`` = +1 if the room lies above)."""
        cfg = self.cfg
        if style == "open":
            for x in (x0, x1):
                if cfg.facade_thickness < x < self.width - cfg.facade_thickness:
                    self.obstacles.append(
                        {"kind": "block", "polygon": _rect(x - 0.2, y - 0.2, x + 0.2, y + 0.2), "height": 2.5}
                    )
                    self.keepouts.append(
                        (
                            x - 0.2 - cfg.passage,
                            y - 0.2 - cfg.passage,
                            x + 0.2 + cfg.passage,
                            y + 0.2 + cfg.passage,
                        )
                    )
            self.keepouts.append((x0, min(y, y + room_side * 1.2), x1, max(y, y + room_side * 1.2)))
            self.anchors.append(((x0 + x1) / 2, y + room_side * 0.8))
            return
        kind = "glass" if style == "glass" else "wall"
        if not door:
            self.segment(kind, (x0, y), (x1, y))
            return
        dw = self.u(cfg.door_width) + (0.06 if kind == "glass" else 0.0)  # glass: mullions stand in the gap
        d0 = float(self.rng.uniform(x0 + 0.4, x1 - 0.4 - dw))
        self.segment(kind, (x0, y), (d0, y))
        self.segment(kind, (d0 + dw, y), (x1, y))
        self.keepouts.append((d0 - 0.3, y - 1.3, d0 + dw + 0.3, y + 1.3))
        self.anchors += [(d0 + dw / 2, y + 0.8), (d0 + dw / 2, y - 0.8)]

    def split(self, xa: float, xb: float) -> list[float]:
        lo, hi = self.cfg.room_width
        xs = [xa]
        while xb - xs[-1] > hi:
            w = self.u((lo, hi))
            xs.append(xs[-1] + (w if xb - xs[-1] - w >= lo else (xb - xs[-1]) / 2))
        return xs + [xb]

    def band(
        self, name: str, xs: list[float], y0: float, y1: float, fronts: dict[float, float], middle: bool
    ) -> None:
        """A band of rooms between ``y0`` and ``y1`` split at ``xs``; ``fronts`` maps each corridor-facing
        y to the side (+1/-1) the rooms lie on; ``middle`` bands (between corridors) may hold open areas."""
        cfg, half = self.cfg, self.cfg.facade_thickness / 2
        for i, (x0, x1) in enumerate(zip(xs[:-1], xs[1:], strict=True)):
            if i > 0:
                kind = "glass" if self.rng.random() < cfg.glass_partition_probability else "wall"
                self.segment(kind, (x0, y0), (x0, y1))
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
            self.regions.append(
                _Region(
                    f"{name}{i:02d}",
                    "open" if is_open else "room",
                    (x0 + half, y0 + half, x1 - half, y1 - half),
                )
            )

    def layout(self) -> None:
        cfg, rng = self.cfg, self.rng
        self.width, self.depth = w, d = self.u(cfg.width), self.u(cfg.depth)
        cw, half, wh = self.u(cfg.corridor_width), cfg.facade_thickness / 2, cfg.wall_thickness / 2
        facade = [[0, 0], [_r(w), 0], [_r(w), _r(d)], [0, _r(d)], [0, 0]]
        self.obstacles.append(
            {"kind": "wall", "points": facade, "thickness": cfg.facade_thickness, "height": 3.0}
        )
        lo, hi = cfg.room_depth
        if d >= cfg.two_corridor_depth:
            s = self.u((lo, max(lo, min(hi, (d - 2 * cw - lo) / 2))))
            n = self.u((lo, max(lo, min(hi, d - 2 * cw - s - lo))))
            corridors = [(s, s + cw), (d - n - cw, d - n)]
            (ya, yb), (yc, yd) = corridors
            self.band("south", self.split(0.0, w), 0.0, ya, {ya: -1.0}, False)
            self.band("north", self.split(0.0, w), yd, d, {yd: 1.0}, False)
            xc = self.u((0.3 * w, 0.7 * w - cw))
            for side, (xa, xb) in (("west", (0.0, xc)), ("east", (xc + cw, w))):
                if yc - yb > 1.6 * hi:  # deep middle band: two rows of rooms back to back
                    ym = (yb + yc) / 2 + self.u((-0.5, 0.5))
                    self.segment("wall", (xa, ym), (xb, ym))
                    self.band(f"{side}_a", self.split(xa, xb), yb, ym, {yb: 1.0}, True)
                    self.band(f"{side}_b", self.split(xa, xb), ym, yc, {yc: -1.0}, True)
                else:
                    self.band(side, self.split(xa, xb), yb, yc, {yb: 1.0, yc: -1.0}, True)
            for x in (xc, xc + cw):
                kind = "glass" if rng.random() < cfg.glass_partition_probability else "wall"
                self.segment(kind, (x, yb), (x, yc))
            self.regions.append(_Region("cross_corridor", "corridor", (xc + wh, yb, xc + cw - wh, yc)))
            for y0, y1 in corridors:
                self.keepouts.append((xc - 0.3, y0 - 1.3, xc + cw + 0.3, y1 + 1.3))
            self.anchors.append((xc + cw / 2, (yb + yc) / 2))
        else:
            s = (d - cw) / 2 + self.u((-0.5, 0.5))
            corridors = [(s, s + cw)]
            self.band("south", self.split(0.0, w), 0.0, s, {s: -1.0}, False)
            self.band("north", self.split(0.0, w), s + cw, d, {s + cw: 1.0}, False)
        for k, (y0, y1) in enumerate(corridors):
            self.regions.append(_Region(f"corridor{k}", "corridor", (half, y0 + wh, w - half, y1 - wh)))
            self.anchors += [
                (half + 0.6, (y0 + y1) / 2),
                (w / 2, (y0 + y1) / 2),
                (w - half - 0.6, (y0 + y1) / 2),
            ]
        self.start = (half + 1.0, (corridors[0][0] + corridors[0][1]) / 2)
        sx, sy = self.start
        self.keepouts.append((sx - 1.2, sy - 1.5, sx + 1.2, sy + 1.5))

    # -- furniture --------------------------------------------------------------------------------------

    def fits(self, box: tuple[float, float, float, float], region: _Region) -> bool:
        """Inside the region, flush against a wall or a passage away from it, clear of doors and furniture."""
        rx0, ry0, rx1, ry1 = region.box
        gaps = (box[0] - rx0, box[1] - ry0, rx1 - box[2], ry1 - box[3])
        if any(g < _FLUSH - 1e-9 or 2 * _FLUSH < g < self.cfg.passage for g in gaps):
            return False
        if any(_box_gap(box, k) == 0.0 for k in self.keepouts):
            return False
        return all(_box_gap(box, p.box) >= self.cfg.passage for p in self.pieces)

    def place(self, kind: str) -> _Piece | None:
        """Sample a piece of ``kind`` where it fits; ``None`` after 40 failed tries."""
        rng, cfg = self.rng, self.cfg
        rooms = [r for r in self.regions if r.kind in ("room", "open")]
        corridors = [r for r in self.regions if r.kind == "corridor"]
        for _ in range(40):
            in_corridor = kind == "bench" and rng.random() < 0.6 or kind == "pillar"
            region = (corridors if in_corridor else rooms)[
                int(rng.integers(len(corridors if in_corridor else rooms)))
            ]
            if kind == "table":
                length, width = TABLE_SIZES[int(rng.integers(len(TABLE_SIZES)))]
            elif kind == "bench":
                length, width = self.u((1.2, 2.0)), self.u((0.4, 0.45))
            elif kind == "shelf":
                length, width = self.u((0.8, 2.4)), self.u((0.3, 0.45))
            elif kind == "cabinet":
                length, width = self.u((0.6, 1.2)), self.u((0.4, 0.6))
            else:
                length = width = self.u((0.3, 0.5))
            rx0, ry0, rx1, ry1 = region.box
            along_x = rx1 - rx0 > ry1 - ry0 if region.kind == "corridor" else rng.random() < 0.5
            ex, ey = (length, width) if along_x else (width, length)
            if kind == "table" and rng.random() < 0.5:  # free-standing
                cx = rng.uniform(
                    rx0 + cfg.passage + ex / 2, max(rx0 + cfg.passage + ex / 2, rx1 - cfg.passage - ex / 2)
                )
                cy = rng.uniform(
                    ry0 + cfg.passage + ey / 2, max(ry0 + cfg.passage + ey / 2, ry1 - cfg.passage - ey / 2)
                )
            else:  # against the wall the long side runs along
                side = int(rng.integers(2))
                if along_x:
                    cx = rng.uniform(rx0 + ex / 2, max(rx0 + ex / 2, rx1 - ex / 2))
                    cy = ry0 + _FLUSH + ey / 2 if side == 0 else ry1 - _FLUSH - ey / 2
                else:
                    cy = rng.uniform(ry0 + ey / 2, max(ry0 + ey / 2, ry1 - ey / 2))
                    cx = rx0 + _FLUSH + ex / 2 if side == 0 else rx1 - _FLUSH - ex / 2
            box = (cx - ex / 2, cy - ey / 2, cx + ex / 2, cy + ey / 2)
            if not self.fits(box, region):
                continue
            if kind in ("table", "bench", "shelf"):
                entry = {
                    "kind": kind,
                    "center": [_r(cx), _r(cy)],
                    "size": [_r(length), _r(width)],
                    "yaw_deg": 0.0 if along_x else 90.0,
                }
            else:
                material = "concrete" if kind == "pillar" else ("metal" if rng.random() < 0.5 else "wood")
                height = 2.5 if kind == "pillar" else _r(self.u((1.0, 2.0)))
                entry = {"kind": "block", "polygon": _rect(*box), "height": height, "material": material}
            return _Piece(kind, entry, box)
        return None

    def furnish(self) -> None:
        cfg, rng = self.cfg, self.rng
        kinds = (
            ["table"] * int(rng.integers(cfg.tables[0], cfg.tables[1] + 1))
            + ["bench"] * int(rng.integers(cfg.benches[0], cfg.benches[1] + 1))
            + ["shelf"] * int(rng.integers(cfg.shelves[0], cfg.shelves[1] + 1))
        )
        kinds += [
            "pillar" if rng.random() < 0.4 else "cabinet"
            for _ in range(int(rng.integers(cfg.blocks[0], cfg.blocks[1] + 1)))
        ]
        for kind in kinds:
            piece = self.place(kind)
            if piece is not None:
                self.pieces.append(piece)

    # -- assembly ----------------------------------------------------------------------------------------

    def mapping(self, name: str, goals: list[dict[str, Any]]) -> dict[str, Any]:
        return {
            "format": WORLD_FORMAT,
            "version": WORLD_FORMAT_VERSION,
            "name": name,
            "description": f"generated office floor, {self.width:.1f} x {self.depth:.1f} m",
            "start": {"xy": [_r(self.start[0]), _r(self.start[1])], "yaw_deg": 0.0},
            "goals": goals,
            "obstacles": self.obstacles + [p.entry for p in self.pieces],
        }

    def blocker(self, reach: Reachability, cut: list[tuple[float, float]]) -> int:
        """Index of a piece that borders both the reached region and a cut-off anchor's region (else the
        piece nearest to the first cut-off anchor)."""
        labels, _ = scipy.ndimage.label(reach.free)
        rows, cols = reach.cell(np.asarray(cut)).T
        cut_labels = np.unique(labels[rows, cols])
        grow = self.cfg.robot_radius + 3 * self.cfg.resolution
        for i, p in enumerate(self.pieces):
            (r0, c0), (r1, c1) = reach.cell(
                np.array([[p.box[0] - grow, p.box[1] - grow], [p.box[2] + grow, p.box[3] + grow]])
            )
            window = (slice(max(r0, 0), r1 + 1), slice(max(c0, 0), c1 + 1))
            if reach.reached[window].any() and np.isin(labels[window], cut_labels[cut_labels > 0]).any():
                return i
        centres = np.array([[(p.box[0] + p.box[2]) / 2, (p.box[1] + p.box[3]) / 2] for p in self.pieces])
        return int(np.argmin(np.hypot(*(centres - np.asarray(cut[0])).T)))

    def connected(self, name: str, rounds: int = 6) -> tuple[World, Reachability]:
        """Build the world; while furniture cuts a door, corridor or room off, resample the piece that blocks
        (finally drop it). Returns the world (with the start as provisional goal) and its reachability."""
        start_goal = [{"name": "start", "xy": [_r(self.start[0]), _r(self.start[1])]}]
        for attempt in range(rounds + len(self.pieces) + 1):
            world = world_from_dict(self.mapping(name, start_goal), source="<generate_office>")
            reach = reachability(world, self.cfg.robot_radius, self.cfg.resolution)
            rows, cols = reach.cell(np.asarray(self.anchors)).T
            cut = [a for a, ok in zip(self.anchors, reach.reached[rows, cols], strict=True) if not ok]
            if not cut:
                return world, reach
            if not self.pieces:
                raise RuntimeError(
                    f"generate_office: structure leaves {cut[0]} unreachable (a generator bug)"
                )
            removed = self.pieces.pop(self.blocker(reach, cut))
            replacement = self.place(removed.kind) if attempt < rounds else None
            if replacement is not None:
                self.pieces.append(replacement)
        raise AssertionError("unreachable")

    def goals(self, world: World, reach: Reachability) -> list[dict[str, Any]]:
        """``n_goals`` reachable points with clearance, spread by farthest-point selection."""
        cfg = self.cfg
        cells = np.flatnonzero(reach.reached)
        pick = self.rng.choice(cells, size=min(len(cells), 40 * cfg.n_goals), replace=False)
        r, c = np.unravel_index(pick, reach.reached.shape)
        xy = np.column_stack(
            [reach.origin[0] + (c + 0.5) * cfg.resolution, reach.origin[1] + (r + 0.5) * cfg.resolution]
        )
        tree = shapely.STRtree(shapely.polygons([s.polygon for s in world.solids]))
        hits = tree.query(shapely.points(xy), predicate="dwithin", distance=cfg.goal_clearance)
        xy = np.delete(xy, np.unique(hits[0]), axis=0)
        xy = xy[np.hypot(*(xy - self.start).T) >= 1.0]
        if len(xy) < cfg.n_goals:
            raise RuntimeError(f"generate_office: only {len(xy)} goal candidates for {cfg.n_goals} goals")
        chosen = [int(self.rng.integers(len(xy)))]
        dist = np.hypot(*(xy - xy[chosen[0]]).T)
        for _ in range(cfg.n_goals - 1):
            chosen.append(int(np.argmax(dist)))
            dist = np.minimum(dist, np.hypot(*(xy - xy[chosen[-1]]).T))
        goals = []
        for k, i in enumerate(chosen):
            x, y = xy[i]
            region = next(
                (g.name for g in self.regions if g.box[0] <= x <= g.box[2] and g.box[1] <= y <= g.box[3]),
                "floor",
            )
            goals.append({"name": f"g{k:02d}_{region}", "xy": [_r(x), _r(y)]})
        return goals


def generate_office(rng: np.random.Generator, config: OfficeGenConfig = OfficeGenConfig()) -> World:
    """A random office floor: facade, one or two corridors, bands of offices with doors (some with glass
    fronts or glass partitions), open areas with pillars, a cross corridor, tables, benches, open shelves,
    pillars and cabinets, and ``n_goals`` goals that a disc robot can reach from the start (checked on a
    raster with :func:`reachability`; furniture that cuts anything off is resampled). Same ``rng`` state ->
    same world."""
    floor = _Floor(rng, config)
    name = f"office_{int(rng.integers(2**32)):08x}"
    floor.layout()
    floor.furnish()
    world, reach = floor.connected(name)
    return world_from_dict(floor.mapping(name, floor.goals(world, reach)), source="<generate_office>")
