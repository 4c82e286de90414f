"""Cut-off corners of a generated floor (``chamfer_probability``): a diagonal facade wall across a corner of the
rectangle, the structure clipped to it, so that corridors, rooms and glass end on a wall at an angle
(:class:`Outline`). Lengths in metres."""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely

from uncertnav_env.world.fileformat import world_from_dict
from uncertnav_env.world.generate.config import FLUSH_GAP
from uncertnav_env.world.generate.plan import Draws, rounded
from uncertnav_env.world.reachability import reachability

CORNERS = ((0, 0), (1, 0), (1, 1), (0, 1))
"""The floor's corners in drawing order (south-west, south-east, north-east, north-west), as fractions of its
width and depth."""
_START_CLEAR = 3.0
"""Least distance [m] from a cut to the start: the corner nearest to it is never cut."""
_WIDTH_SHARE, _DEPTH_SHARE = 0.25, 0.45
"""Largest legs of a cut corner, as shares of the floor's width and depth (two cuts never meet)."""
_ANCHOR_CLEAR = 0.1
"""Anchors closer than the robot radius plus this [m] to the new facade are dropped."""
_MIN_PIECE = 0.05
"""Shorter pieces [m] of a clipped wall are left out."""


class Outline(Draws):
    """Cuts corners off the floor after its structure is built (before the furniture)."""

    def cut_corners(self) -> list[shapely.Polygon]:
        """The triangles cut off the corners (drawn per corner; none near the start)."""
        cfg, plan = self.cfg, self.plan
        cuts = []
        for fx, fy in CORNERS:
            if not self.chance(cfg.chamfer_probability):
                continue
            a = min(self.opt(cfg.chamfer_leg), _WIDTH_SHARE * plan.width)
            b = min(self.opt(cfg.chamfer_leg), _DEPTH_SHARE * plan.depth)
            cx, cy = fx * plan.width, fy * plan.depth
            triangle = shapely.Polygon([(cx, cy), (cx + (-a if fx else a), cy), (cx, cy + (-b if fy else b))])
            if triangle.distance(shapely.Point(plan.start)) >= _START_CLEAR:
                cuts.append(triangle)
        return cuts

    def build(self) -> None:
        """Cut the drawn corners: the facade follows the cuts, walls and glass are clipped at them, blocks that
        reach into them are left out, anchors they cut off are dropped, and furniture keeps out of them."""
        if self.cfg.chamfer_probability == 0:
            return
        cuts = self.cut_corners()
        if not cuts:
            return
        plan, half = self.plan, self.cfg.facade_thickness / 2
        cut = shapely.union_all(cuts)
        floor = shapely.box(0.0, 0.0, plan.width, plan.depth).difference(cut)
        facade, *rest = plan.obstacles
        ring = [[rounded(x), rounded(y)] for x, y in shapely.get_coordinates(floor.exterior)]
        plan.obstacles = [{**facade, "points": ring}]
        grown = cut.buffer(half)
        for entry in rest:
            plan.obstacles += _clipped(entry, cut, grown)
        plan.cuts = [grown.buffer(FLUSH_GAP)]
        plan.regions = [r for r in plan.regions if not cut.contains(shapely.box(*r.box))]
        self.drop_cut_anchors(cut.buffer(half + self.cfg.robot_radius + plan.grow + _ANCHOR_CLEAR))

    def drop_cut_anchors(self, near: shapely.Geometry) -> None:
        """Drop the anchors in ``near`` (the cuts grown) and those the cuts close off (a room whose door was
        cut away), on the reachability raster of the structure alone."""
        plan, cfg = self.plan, self.cfg
        plan.anchors = [a for a in plan.anchors if not near.contains(shapely.Point(a))]
        start = [{"name": "start", "xy": [rounded(plan.start[0]), rounded(plan.start[1])]}]
        world = world_from_dict(plan.mapping("outline", start), source="<generate_office>")
        reach = reachability(world, cfg.robot_radius + plan.grow, cfg.resolution)
        rows, cols = reach.cell(np.asarray(plan.anchors)).T
        plan.anchors = [
            a for a, ok in zip(plan.anchors, reach.reached[rows, cols].tolist(), strict=True) if ok
        ]


def _clipped(entry: dict[str, Any], cut: shapely.Geometry, grown: shapely.Geometry) -> list[dict[str, Any]]:
    """``entry`` outside ``cut``: a wall or glass segment clipped at it (in pieces), a block left out where it
    reaches into ``grown``."""
    if entry["kind"] == "block":
        return [] if shapely.Polygon(entry["polygon"]).intersects(grown) else [entry]
    line = shapely.LineString(entry["points"])
    if not line.intersects(cut):
        return [entry]
    pieces = shapely.get_parts(shapely.line_merge(line.difference(cut)))
    return [
        {**entry, "points": [[rounded(x), rounded(y)] for x, y in shapely.get_coordinates(p)]}
        for p in pieces
        if isinstance(p, shapely.LineString) and p.length >= _MIN_PIECE
    ]
