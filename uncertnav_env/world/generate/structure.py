"""The structure of a generated floor: facade, one or two corridors, bands of rooms with doors, glass partitions
(mullions, frames, sills), open areas with pillars and a cross corridor (:class:`Structure`). Lengths in metres."""

from __future__ import annotations

from typing import Any

import numpy as np

from uncertnav_env.world.generate.plan import ANCHOR_OFFSET, Draws, Region, box_corners, rounded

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
        (0: none) and ``sill`` height [m] (0: none)."""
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
                plan.obstacles.append(
                    {"kind": "block", "polygon": box_corners(*box), "height": cfg.wall_height}
                )
                plan.keepouts.append(_around(box, cfg.passage))
        plan.keepouts.append(
            (x0, min(y, y + room_side * _OPEN_KEEPOUT), x1, max(y, y + room_side * _OPEN_KEEPOUT))
        )
        plan.anchors.append(((x0 + x1) / 2, y + room_side * ANCHOR_OFFSET))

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
        self.plan.anchors += [(d0 + dw / 2, y + ANCHOR_OFFSET), (d0 + dw / 2, y - ANCHOR_OFFSET)]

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
                Region(f"{name}{i:02d}", kind, (x0 + half, y0 + half, x1 - half, y1 - half))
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
        self.plan.regions.append(Region("cross_corridor", "corridor", (xc + wh, yb, xc + cw - wh, yc)))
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
