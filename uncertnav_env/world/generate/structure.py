"""The structure of a generated floor: facade, one or two corridors, bands of rooms with doors, glass partitions
(mullions, frames, sills; bare panes with rails; runs of glass cells), open glass door leaves, open areas with
pillars and a cross corridor, with walls across a band leaning off the perpendicular (:class:`Structure`). Lengths
in metres."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from uncertnav_env.world.generate.config import FLUSH_GAP, Range
from uncertnav_env.world.generate.plan import ANCHOR_OFFSET, CELLS, Draws, Region, box_corners, rounded
from uncertnav_env.world.model import rectangle

_MIN_SEGMENT = 0.05
"""Shorter wall or glass pieces [m] are left out."""
_OPEN_PILLAR = 0.2
"""Half side [m] of the pillars at the corners of an open area."""
_OPEN_KEEPOUT = 1.2
"""Depth [m] into an open area kept free of furniture along its open fronts."""
_DOOR_MARGIN = 0.4
"""Least wall [m] between a door and the room's corner."""
_GLASS_DOOR_EXTRA = 0.06
"""Extra door gap [m] in glass: the end mullions stand in the gap."""
_DOOR_KEEPOUT = (0.3, 1.3)
"""Furniture-free margin [m] beside a door and depth on both sides of it."""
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
GLASS_THICKNESS = 0.02
"""Thickness [m] of a bare pane and of a glass door leaf (that of the world file's ``glass``)."""
_RAIL_THICKNESS = 0.05
"""Thickness [m] of the rails and transoms of bare panes, and their height [m] for a transom."""
_LEAF_GAP = 0.02
"""Gap [m] between a glass door leaf and its jamb, and between the leaf and the wall's face."""
_NARROW_ROOM = 1.0
"""Least width [m] of a room at either end where its walls lean: inner walls closer to a band's end are left out."""
_ROOM_EDGE = 0.2
"""Least distance [m] from a glass door leaf to the walls on either side of its room."""
_CROSS_CORRIDOR_CLEAR = 3.0
"""Least distance [m] from the facade of a leaning cross corridor, at either end."""


@dataclass(frozen=True)
class Line:
    """A wall line across a band: at ``x`` [m] where ``y = y_ref`` [m], leaning by ``slope`` (dx/dy)."""

    x: float
    slope: float = 0.0
    y_ref: float = 0.0

    def at(self, y: float) -> float:
        """x [m] of the line at ``y`` [m]."""
        return self.x + (y - self.y_ref) * self.slope


def _lean_in(a: Line, b: Line, y: float, room_side: float) -> tuple[float, float]:
    """How far [m] the lines ``a`` (west) and ``b`` (east) of a room lean into it between its front at ``y`` and
    the door's anchor :data:`ANCHOR_OFFSET` into the room (``room_side``): the door keeps that much further from
    them, so that its anchor stays clear of a leaning wall (0, 0 for upright walls)."""
    inside = y + room_side * ANCHOR_OFFSET
    return max(0.0, a.at(inside) - a.at(y)), max(0.0, b.at(y) - b.at(inside))


def _around(box: tuple[float, float, float, float], margin: float) -> tuple[float, float, float, float]:
    return (box[0] - margin, box[1] - margin, box[2] + margin, box[3] + margin)


class Structure(Draws):
    """Facade, one or two corridors, bands of rooms with doors, glass, open areas and a cross corridor."""

    def segment(self, kind: str, a: tuple[float, float], b: tuple[float, float], **extra: Any) -> None:
        if np.hypot(b[0] - a[0], b[1] - a[1]) < _MIN_SEGMENT:
            return
        entry: dict[str, Any] = {
            "kind": kind,
            "points": [[rounded(a[0]), rounded(a[1])], [rounded(b[0]), rounded(b[1])]],
        }
        if kind == "wall":
            entry["height"] = self.cfg.wall_height
        self.plan.obstacles.append({**entry, **extra})

    def glass_style(self) -> dict[str, Any]:
        """Draw one partition's glass: ``mullion_spacing`` (if not the world default), ``frame`` width [m]
        (0: none) and ``sill`` height [m] (0: none); or ``bare``: a pane without mullions, with its rails
        (:meth:`rails`); or ``cells``: glass built of cells."""
        cfg = self.cfg
        style: dict[str, Any] = {"frame": 0.0, "sill": 0.0, "entry": {}}
        if self.chance(cfg.mullion_free_probability):
            style["entry"]["mullion_spacing"] = 0.0
        elif cfg.mullion_spacing != (1.5, 1.5):
            style["entry"]["mullion_spacing"] = rounded(self.opt(cfg.mullion_spacing))
        if self.chance(cfg.glass_frame_probability):
            style["frame"] = self.opt(cfg.frame_width)
        if self.chance(cfg.glass_sill_probability):
            style["sill"] = rounded(self.opt(cfg.sill_height))
        if self.chance(cfg.bare_glass_probability):
            style["bare"] = self.rails()
        elif self.chance(cfg.cell_glass_probability):
            style["entry"][CELLS] = True
        return style

    def rails(self) -> tuple[float, float]:
        """The frame of a bare pane: top [m] of its bottom rail and bottom [m] of its transom (0: none)."""
        cfg = self.cfg
        rail = rounded(self.opt(cfg.rail_height)) if self.chance(cfg.glass_rail_probability) else 0.0
        transom = rounded(self.opt(cfg.transom_height)) if self.chance(cfg.glass_rail_probability) else 0.0
        return rail, transom

    def slab(self, a, b, thickness: float, **fields: Any) -> None:
        """A ``block`` ``thickness`` [m] thick along the segment from ``a`` to ``b`` (``fields``: height,
        material, z_min)."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        length = float(np.hypot(*(b - a)))
        if length < _MIN_SEGMENT:
            return
        corners = rectangle((a + b) / 2, (length, thickness), math.atan2(b[1] - a[1], b[0] - a[0]))
        self.plan.obstacles.append({"kind": "block", "polygon": [[rounded(x), rounded(y)] for x, y in corners],
                                    **fields})  # fmt: skip

    def bare_pane(self, a, b, rail: float, transom: float) -> None:
        """A pane of glass from ``a`` to ``b`` with nothing in the scan plane but the glass, a metal bottom
        rail ``rail`` [m] high and a metal transom from ``transom`` [m] (0: none)."""
        self.slab(a, b, GLASS_THICKNESS, height=self.cfg.wall_height, material="glass")
        if rail:
            self.slab(a, b, _RAIL_THICKNESS, height=rail, material="metal")
        if transom:
            self.slab(a, b, _RAIL_THICKNESS, z_min=transom, height=rounded(transom + _RAIL_THICKNESS),
                      material="metal")  # fmt: skip

    def partition(self, kind: str, a, b, style: dict[str, Any] | None) -> None:
        """A wall, or a glass pane from ``a`` to ``b`` in ``style`` (frame posts at both ends, a sill; or a
        bare pane)."""
        if kind != "glass" or style is None:
            self.segment(kind, a, b)
            return
        if "bare" in style:
            self.bare_pane(a, b, *style["bare"])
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
                plan.obstacles.append(
                    {"kind": "block", "polygon": box_corners(*box), "height": cfg.wall_height}
                )
                plan.keepouts.append(_around(box, cfg.passage))
        plan.keepouts.append(
            (x0, min(y, y + room_side * _OPEN_KEEPOUT), x1, max(y, y + room_side * _OPEN_KEEPOUT))
        )
        plan.anchors.append(((x0 + x1) / 2, y + room_side * ANCHOR_OFFSET))

    def front(self, a: Line, b: Line, y: float, room_side: float, style: str, door: bool) -> None:
        """The wall of the room between the lines ``a`` and ``b`` facing a corridor at ``y`` (``room_side`` = +1
        if the room lies above)."""
        x0, x1 = a.at(y), b.at(y)
        if style == "open":
            self.open_front(x0, x1, y, room_side)
            return
        kind = "glass" if style == "glass" else "wall"
        if not door:
            self.partition(kind, (x0, y), (x1, y), self.glass_style() if kind == "glass" else None)
            return
        dw = self.u(self.cfg.door_width) + (_GLASS_DOOR_EXTRA if kind == "glass" else 0.0)
        la, lb = _lean_in(a, b, y, room_side)
        lo, hi = x0 + _DOOR_MARGIN + la, x1 - _DOOR_MARGIN - dw - lb
        if hi < lo:  # a room narrowed by leaning walls: no door on this front
            self.partition(kind, (x0, y), (x1, y), self.glass_style() if kind == "glass" else None)
            return
        d0 = float(self.rng.uniform(lo, hi))
        glass = self.glass_style() if kind == "glass" else None
        self.partition(kind, (x0, y), (d0, y), glass)
        self.partition(kind, (d0 + dw, y), (x1, y), glass)
        crowded = self.chance(self.cfg.crowded_door_probability)
        if crowded:
            self.plan.crowded_doors.append((d0, d0 + dw, y, room_side))
        else:
            side, deep = _DOOR_KEEPOUT
            self.plan.keepouts.append((d0 - side, y - deep, d0 + dw + side, y + deep))
        self.plan.anchors += [(d0 + dw / 2, y + ANCHOR_OFFSET), (d0 + dw / 2, y - ANCHOR_OFFSET)]
        if not crowded and self.chance(self.cfg.glass_door_probability):
            self.door_leaf(a, b, (d0, d0 + dw), y, room_side)

    def door_leaf(self, a: Line, b: Line, door: tuple[float, float], y: float, room_side: float) -> None:
        """An open glass leaf in the ``door`` ``(x0, x1)`` of the wall at ``y``, hinged at a jamb drawn at
        random and swung into the room by ``glass_door_open_deg``: turned back to 90 deg, or hinged at the
        other jamb, where it would reach a wall of the room (left out where neither fits); furniture keeps
        off it."""
        cfg = self.cfg
        first = self.rng.random() < 0.5
        opening = math.radians(self.opt(cfg.glass_door_open_deg))
        rail, transom = self.rails()
        length = door[1] - door[0] - _LEAF_GAP
        off = cfg.wall_thickness / 2 + _LEAF_GAP
        margin = cfg.facade_thickness / 2 + _ROOM_EDGE
        for at_start, angle in itertools.product((first, not first), (opening, math.pi / 2)):
            closed = 1.0 if at_start else -1.0  # towards the other jamb
            hinge = np.array([door[0] + _LEAF_GAP / 2 if at_start else door[1] - _LEAF_GAP / 2,
                              y + room_side * off])  # fmt: skip
            tip = hinge + length * np.array([closed * math.cos(angle), room_side * math.sin(angle)])
            if a.at(tip[1]) + margin <= tip[0] <= b.at(tip[1]) - margin:
                self.bare_pane(hinge, tip, rail, transom)
                lo, hi = np.minimum(hinge, tip) - FLUSH_GAP, np.maximum(hinge, tip) + FLUSH_GAP
                self.plan.keepouts.append((*lo.tolist(), *hi.tolist()))
                return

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

    def lean(self, degrees: Range) -> float:
        """The slope (dx/dy) of a wall leaning an angle drawn from ``degrees`` to a side drawn at random (0,
        drawing nothing, for a range of 0)."""
        angle = self.opt(degrees)
        if angle == 0:
            return 0.0
        return math.tan(math.radians(angle)) * (1.0 if self.rng.random() < 0.5 else -1.0)

    def lines(
        self, xs: list[float], ends: tuple[Line, Line], slope: float, y_ref: float, ys: Range,
        fronts: dict[float, float],
    ) -> list[Line]:  # fmt: skip
        """The wall lines of a band between its ``ends``: one at each inner split ``xs[1:-1]`` [m] (where
        ``y = y_ref``), leaning by ``slope``. Where walls lean, an inner line is left out while a room is
        narrower than :data:`_NARROW_ROOM` at either end of the band (``ys``) or has no front (``fronts``: y ->
        room side) wide enough for a door."""
        first, last = ends
        lines = [first] + [Line(x, slope, y_ref) for x in xs[1:-1]] + [last]
        if slope == 0 and first.slope == 0 and last.slope == 0:
            return lines

        def narrow(k: int) -> bool:
            a, b = lines[k], lines[k + 1]
            return min(b.at(y) - a.at(y) for y in ys) < _NARROW_ROOM or not self.door_fronts(a, b, fronts)

        while (
            len(lines) > 2 and (k := next((k for k in range(len(lines) - 1) if narrow(k)), None)) is not None
        ):
            del lines[k + 1 if k + 1 < len(lines) - 1 else k]
        return lines

    def door_fronts(self, a: Line, b: Line, fronts: dict[float, float]) -> set[float]:
        """The ``fronts`` (y -> room side) of the room between the lines ``a`` and ``b`` wide enough for a door
        (where walls lean, a room may be too narrow at one end)."""
        need = self.cfg.door_width[1] + _GLASS_DOOR_EXTRA + 2 * _DOOR_MARGIN
        return {y for y, side in fronts.items() if b.at(y) - a.at(y) - sum(_lean_in(a, b, y, side)) >= need}

    def band(
        self, name: str, lines: list[Line], y0: float, y1: float, fronts: dict[float, float], middle: bool
    ) -> None:
        """A band of rooms between ``y0`` and ``y1`` separated by the wall ``lines`` (the first and last: the
        band's ends); ``fronts`` maps each corridor-facing y to the side (+1/-1) the rooms lie on; ``middle``
        bands (between corridors) may hold open areas. A room's region is the largest box between its lines."""
        cfg, half = self.cfg, self.cfg.facade_thickness / 2
        for i, (a, b) in enumerate(itertools.pairwise(lines)):
            if i > 0:
                self.wall_or_glass(cfg.glass_partition_probability, (a.at(y0), y0), (a.at(y1), y1))
            is_open = middle and self.rng.random() < cfg.open_room_probability
            sides = list(fronts)
            door_sides = {sides[int(self.rng.integers(len(sides)))]}
            if len(sides) == 2 and self.rng.random() < cfg.second_door_probability:
                door_sides = set(sides)
            # where walls lean, a door goes on a front wide enough for it (the drawn ones first)
            door_sides = (door_sides & (wide := self.door_fronts(a, b, fronts))) or wide or door_sides
            for y, side in fronts.items():
                style = (
                    "open"
                    if is_open
                    else ("glass" if self.rng.random() < cfg.glass_front_probability else "wall")
                )
                self.front(a, b, y, side, style, y in door_sides)
            kind = "open" if is_open else "room"
            box = (max(a.at(y0), a.at(y1)) + half, y0 + half, min(b.at(y0), b.at(y1)) - half, y1 - half)
            if box[2] - box[0] >= _NARROW_ROOM / 2:
                self.plan.regions.append(Region(f"{name}{i:02d}", kind, box))

    def cross_slope(self, xc: float, cw: float, depth: float) -> float:
        """The slope of the cross corridor (``cross_corridor_slant_deg``), narrowed so that both its ends keep
        :data:`_CROSS_CORRIDOR_CLEAR` from the facades (``xc``: its west wall where the middle band is halfway
        across, ``depth``: the band's)."""
        slope = self.lean(self.cfg.cross_corridor_slant_deg)
        if slope == 0:
            return 0.0
        room = min(xc, self.plan.width - xc - cw) - self.cfg.facade_thickness / 2 - _CROSS_CORRIDOR_CLEAR
        return math.copysign(min(abs(slope), max(0.0, room) / (depth / 2)), slope)

    def two_corridors(self, cw: float) -> list[tuple[float, float]]:
        """South and north corridors, the middle band between them (one or two rows of rooms) and the
        cross corridor; returns the corridors' ``(y0, y1)``."""
        cfg, w, d = self.cfg, self.plan.width, self.plan.depth
        lo, hi = cfg.room_depth
        s = self.u((lo, max(lo, min(hi, (d - 2 * cw - lo) / 2))))
        n = self.u((lo, max(lo, min(hi, d - 2 * cw - s - lo))))
        corridors = [(s, s + cw), (d - n - cw, d - n)]
        (ya, yb), (yc, yd) = corridors
        self.facade_band("south", 0.0, ya, ya, -1.0)
        self.facade_band("north", yd, d, yd, 1.0)
        west, east = Line(0.0), Line(w)
        lo_x, hi_x = _CROSS_CORRIDOR_SPAN
        xc = self.u((lo_x * w, hi_x * w - cw))
        y_mid = (yb + yc) / 2
        lean = self.cross_slope(xc, cw, yc - yb)
        cross = (Line(xc, lean, y_mid), Line(xc + cw, lean, y_mid))
        for side, (first, last) in (("west", (west, cross[0])), ("east", (cross[1], east))):
            xa, xb = first.at(y_mid), last.at(y_mid)
            slope = lean if lean else self.lean(cfg.partition_slant_deg)
            if yc - yb > _BACK_TO_BACK * hi:  # deep middle band: two rows of rooms back to back
                ym = (yb + yc) / 2 + self.u((-_JITTER, _JITTER))
                self.segment("wall", (first.at(ym), ym), (last.at(ym), ym))
                rows = (("a", yb, ym, {yb: 1.0}), ("b", ym, yc, {yc: -1.0}))
                for row, y0, y1, fronts in rows:
                    lines = self.lines(self.split(xa, xb), (first, last), slope, y_mid, (y0, y1), fronts)
                    self.band(f"{side}_{row}", lines, y0, y1, fronts, True)
            else:
                fronts = {yb: 1.0, yc: -1.0}
                lines = self.lines(self.split(xa, xb), (first, last), slope, y_mid, (yb, yc), fronts)
                self.band(side, lines, yb, yc, fronts, True)
        for line in cross:
            self.wall_or_glass(cfg.glass_partition_probability, (line.at(yb), yb), (line.at(yc), yc))
        wh = cfg.wall_thickness / 2
        slices = max(1, math.ceil(abs(lean) * (yc - yb) / (cw / 2)))
        ys = np.linspace(yb, yc, slices + 1).tolist() if slices > 1 else [yb, yc]
        for y0, y1 in itertools.pairwise(ys):
            x0 = max(cross[0].at(y0), cross[0].at(y1)) + wh
            x1 = min(cross[1].at(y0), cross[1].at(y1)) - wh
            self.plan.regions.append(Region("cross_corridor", "corridor", (x0, y0, x1, y1)))
        side, deep = _DOOR_KEEPOUT
        for y0, y1 in corridors:
            x0 = min(cross[0].at(y) for y in (y0 - deep, y1 + deep))
            x1 = max(cross[1].at(y) for y in (y0 - deep, y1 + deep))
            self.plan.keepouts.append((x0 - side, y0 - deep, x1 + side, y1 + deep))
        self.plan.anchors.append((xc + cw / 2, y_mid))
        return corridors

    def one_corridor(self, cw: float) -> list[tuple[float, float]]:
        """One corridor across the middle between a south and a north band of rooms."""
        d = self.plan.depth
        s = (d - cw) / 2 + self.u((-_JITTER, _JITTER))
        self.facade_band("south", 0.0, s, s, -1.0)
        self.facade_band("north", s + cw, d, s + cw, 1.0)
        return [(s, s + cw)]

    def facade_band(self, name: str, y0: float, y1: float, front: float, room_side: float) -> None:
        """A band of rooms between ``y0`` and ``y1`` along a facade, across the floor, facing the corridor at
        ``front`` (the rooms on ``room_side``), its inner walls leaning by ``partition_slant_deg`` about the
        front (where every room has its drawn width)."""
        fronts, w = {front: room_side}, self.plan.width
        slope = self.lean(self.cfg.partition_slant_deg)  # drawn before the rooms' widths
        lines = self.lines(self.split(0.0, w), (Line(0.0), Line(w)), slope, front, (y0, y1), fronts)
        self.band(name, lines, y0, y1, fronts, False)

    def build(self) -> None:
        cfg, plan = self.cfg, self.plan
        plan.width, plan.depth = w, d = self.u(cfg.width), self.u(cfg.depth)
        cw, half, wh = self.u(cfg.corridor_width), cfg.facade_thickness / 2, cfg.wall_thickness / 2
        facade = [[0, 0], [rounded(w), 0], [rounded(w), rounded(d)], [0, rounded(d)], [0, 0]]
        plan.obstacles.append(
            {"kind": "wall", "points": facade, "thickness": cfg.facade_thickness, "height": cfg.facade_height}
        )
        corridors = self.two_corridors(cw) if d >= cfg.two_corridor_depth else self.one_corridor(cw)
        for k, (y0, y1) in enumerate(corridors):
            plan.regions.append(Region(f"corridor{k}", "corridor", (half, y0 + wh, w - half, y1 - wh)))
            mid = (y0 + y1) / 2
            plan.anchors += [(half + _CORRIDOR_END, mid), (w / 2, mid), (w - half - _CORRIDOR_END, mid)]
        distance, (kx, ky) = _START
        plan.start = (half + distance, (corridors[0][0] + corridors[0][1]) / 2)
        sx, sy = plan.start
        plan.keepouts.append((sx - kx, sy - ky, sx + kx, sy + ky))
