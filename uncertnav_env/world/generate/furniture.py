"""The furniture of a generated floor: tables, benches, open shelves, pillars, cabinets and clutter, each placed
where it fits, against a wall or free-standing, and furniture that crowds a door (:class:`Furnisher`). Lengths in
metres."""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely

from uncertnav_env.world.fileformat import SHELF_DEFAULTS
from uncertnav_env.world.generate.config import FLUSH_GAP, TABLE_SIZES
from uncertnav_env.world.generate.plan import ANCHOR_OFFSET, Draws, Piece, Region, box_corners, rounded

_CROWDING_KINDS = ("shelf", "table", "bench")
_CROWD_COVER = (0.1, 0.6)
"""Share of a crowded door's width that its piece of furniture stands in front of."""
_SLAB_THICKNESS = (0.03, 0.1)
"""Range [m] of the thickness of a clutter slab."""
_PLACE_TRIES = 40
"""Placement attempts per piece of furniture before it is left out."""


def _box_gap(a, b) -> float:
    dx = max(a[0] - b[2], b[0] - a[2], 0.0)
    dy = max(a[1] - b[3], b[1] - a[3], 0.0)
    return float(np.hypot(dx, dy))


class Furnisher(Draws):
    """Tables, benches, open shelves, pillars, cabinets and clutter, each placed where it fits."""

    def fits(self, box: tuple[float, float, float, float], region: Region) -> bool:
        """Inside the region, against a wall (``FLUSH_GAP`` to ``wall_gap`` off it) or a passage away from it,
        clear of doors, furniture and cut-off corners."""
        rx0, ry0, rx1, ry1 = region.box
        gaps = (box[0] - rx0, box[1] - ry0, rx1 - box[2], ry1 - box[3])
        against = max(2 * FLUSH_GAP, self.cfg.wall_gap[1] + 1e-9)
        if any(g < FLUSH_GAP - 1e-9 or against < g < self.cfg.passage for g in gaps):
            return False
        if any(_box_gap(box, k) == 0.0 for k in self.plan.keepouts):
            return False
        if self.plan.cuts and any(cut.intersects(shapely.box(*box)) for cut in self.plan.cuts):
            return False
        return all(_box_gap(box, p.box) >= self.cfg.passage for p in self.plan.pieces)

    def region(self, kind: str) -> Region:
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

    def position(self, kind: str, region: Region, ex: float, ey: float, along_x: bool) -> tuple[float, float]:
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
                "center": [rounded(centre[0]), rounded(centre[1])],
                "size": [rounded(size[0]), rounded(size[1])],
                "yaw_deg": 0.0 if along_x else 90.0,
            }
            if kind == "shelf":
                return entry | self.shelf_build()
            height = cfg.table_height if kind == "table" else cfg.bench_height
            if height[0] != height[1]:
                entry["height"] = rounded(self.opt(height))
            if cfg.leg_size[0] != cfg.leg_size[1]:
                entry["leg_size"] = rounded(self.opt(cfg.leg_size))
            return entry
        if kind == "pillar":
            return {
                "kind": "block",
                "polygon": box_corners(*box),
                "height": cfg.wall_height,
                "material": "concrete",
            }
        material = "metal" if self.rng.random() < cfg.metal_cabinet_probability else "wood"
        z: dict[str, float] = {}
        if kind == "clutter" and self.chance(cfg.slab_probability):
            z["z_min"] = bottom = rounded(self.u(cfg.slab_bottom))
            z["height"] = rounded(bottom + self.u(_SLAB_THICKNESS))
        else:
            z["height"] = rounded(self.u(cfg.clutter_height if kind == "clutter" else cfg.cabinet_height))
        return {"kind": "block", "polygon": box_corners(*box), **z, "material": material}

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
                build[key] = rounded(self.opt(pair))
        low, high = cfg.shelf_boards
        if (low, high) != (SHELF_DEFAULTS["boards"],) * 2:
            build["boards"] = low if low == high else self.count(cfg.shelf_boards)
        return build

    def place(self, kind: str) -> Piece | None:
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
                return Piece(kind, self.entry(kind, box, (cx, cy), (length, width), along_x), box)
        return None

    def crowd(self, door: tuple[float, float, float, float]) -> Piece | None:
        """A table, bench or open shelf inside the room of a crowded ``door``, along its wall and
        ``wall_gap`` off it, in front of ``_CROWD_COVER`` of the door's width from one side (``None`` where
        it does not fit)."""
        d0, d1, y, room_side = door
        px, py = (d0 + d1) / 2, y + room_side * ANCHOR_OFFSET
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
        return Piece(kind, self.entry(kind, box, (x0 + length / 2, cy), (length, width), True), box)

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
