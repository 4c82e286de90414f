"""The finish of a generated floor, in its final frame: the turn of the whole floor (``rotation_deg``), then walls
and glass built of map cells on the axis grid of that frame (``cell_wall_probability``,
``cell_glass_probability``, ``cell_noise_probability``), jagged wherever they run off its axes, as a ROS map converted into a
world has them (:class:`Finish`). Lengths in metres, angles in degrees in the world file."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.world.fileformat import world_from_dict
from uncertnav_env.world.from_map import rectangles
from uncertnav_env.world.generate.config import OfficeGenConfig
from uncertnav_env.world.generate.plan import CELLS, Draws, Plan, public, rounded
from uncertnav_env.world.model import Solid
from uncertnav_env.world.raster import rasterize_solids

_YAWED = ("table", "bench", "shelf")
"""Obstacle kinds placed by ``center`` and ``yaw_deg``."""
_CELL_PARTS = {"wall": "wall", "glass": "pane"}
"""The part of each kind of obstacle built of cells (glass: the pane alone, no mullions)."""
_PIECE = 1.0
"""Longest piece [m] of a wall rasterised at once (:func:`_pieces`)."""
_AWAY = 900.0
"""Coordinate [m] of the stand-in goal of the mapping that builds the solids to rasterise (far from any floor)."""


class Finish(Draws):
    """Turns the finished floor and builds its cell walls and glass. The turn and the cell size are drawn first
    (before the structure), so that the reachability check of the plan can allow for the cells
    (:attr:`margin`); which walls are built of cells, and their ragged edges, are drawn last."""

    def __init__(self, rng: np.random.Generator, cfg: OfficeGenConfig, plan: Plan):
        super().__init__(rng, cfg, plan)
        self.turn = self.opt(cfg.rotation_deg)
        cells = cfg.cell_wall_probability > 0 or cfg.cell_glass_probability > 0
        self.cell = self.opt(cfg.cell_size) if cells else 0.0
        plan.grow = self.margin

    @property
    def margin(self) -> float:
        """How far [m] cells may reach beyond the wall or glass they replace: a touched cell up to its diagonal,
        a ragged-edge cell beside it up to sqrt(5) cells (0 without cells)."""
        return self.cell * (math.sqrt(5.0) if self.cfg.cell_noise_probability > 0 else math.sqrt(2.0))

    def mapping(self, name: str, goals: list[dict[str, Any]]) -> dict[str, Any]:
        """The world-file mapping of the finished floor with ``goals``."""
        data = self.plan.mapping(name, goals, private=True)
        if self.turn:
            data = turned(data, self.turn, (self.plan.width / 2, self.plan.depth / 2))
        if self.cell:
            data["obstacles"] = self.cells(data["obstacles"])
        data["obstacles"] = [public(o) for o in data["obstacles"]]
        return data

    def cells(self, obstacles: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """``obstacles`` with the cell glass and the walls drawn to be cells replaced by blocks of cells (one
        group per material and height, appended after the rest)."""
        groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
        keep = []
        for entry in obstacles:
            kind = entry["kind"]
            if (kind == "glass" and entry.get(CELLS)) or (
                kind == "wall" and self.chance(self.cfg.cell_wall_probability)
            ):
                groups.setdefault((kind, entry.get("material", "")), []).append(public(entry))
            else:
                keep.append(entry)
        for (kind, _), entries in groups.items():
            keep += self.blocks(kind, entries)
        return keep

    def blocks(self, kind: str, entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """The blocks of cells that the ``entries`` of ``kind`` touch (walls with ragged edges), by height."""
        stand_in = [{"name": "away", "xy": [_AWAY, _AWAY]}]
        world = world_from_dict(
            {
                "format": "uncertnav-world",
                "version": 1,
                "name": "cells",
                "start": {"xy": [_AWAY, _AWAY]},
                "goals": stand_in,
                "obstacles": entries,
            },  # fmt: skip
            source="<generate_office>",
        )
        solids = [piece for s in world.solids if s.part == _CELL_PARTS[kind] for piece in _pieces(s)]
        xy = np.vstack([s.polygon for s in solids])
        cell = self.cell
        lo = np.floor(xy.min(axis=0) / cell) - 2
        shape = (np.ceil(xy.max(axis=0) / cell) + 2 - lo).astype(int)
        grid = GridSpec((float(lo[0] * cell), float(lo[1] * cell)), cell, (int(shape[1]), int(shape[0])))
        out = []
        for height in sorted({s.z_max for s in solids}):
            mask = rasterize_solids([s for s in solids if s.z_max == height], grid)
            if kind == "wall" and self.cfg.cell_noise_probability > 0:
                mask = ragged(mask, self.cfg.cell_noise_probability, self.rng)
            material = solids[0].material
            out += _cell_blocks(mask, grid, material, height)
        return out


def _pieces(solid: Solid) -> list[Solid]:
    """``solid`` (a wall segment or pane: a rectangle) cut across its length into pieces of at most
    :data:`_PIECE` [m], so that each one's bounding box, which the rasteriser tests cell by cell, stays small
    however the wall runs."""
    p = solid.polygon  # corners: start, end along one side, then back along the other
    length = float(np.hypot(*(p[1] - p[0])))
    n = math.ceil(length / _PIECE)
    if len(p) != 4 or n <= 1:
        return [solid]
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    near, far = p[0] + t * (p[1] - p[0]), p[3] + t * (p[2] - p[3])
    return [replace(solid, polygon=np.array([near[k], near[k + 1], far[k + 1], far[k]])) for k in range(n)]


def ragged(mask: np.ndarray, p: float, rng: np.random.Generator) -> np.ndarray:
    """``mask`` with each free cell beside an occupied one (4-neighbours) occupied too with probability ``p``."""
    from scipy import ndimage

    beside = ndimage.binary_dilation(mask) & ~mask
    return mask | (beside & (rng.random(mask.shape) < p))


def _cell_blocks(mask: np.ndarray, grid: GridSpec, material: str, height: float) -> list[dict[str, Any]]:
    """The True cells of ``mask`` merged into rectangles (:func:`~uncertnav_env.world.from_map.rectangles`), as
    ``block`` obstacles from the floor to ``height`` [m]."""
    (ox, oy), res = grid.origin, grid.resolution
    out = []
    for r0, c0, r1, c1 in rectangles(mask):
        x0, y0, x1, y1 = (rounded(v) for v in (ox + c0 * res, oy + r0 * res, ox + c1 * res, oy + r1 * res))
        polygon = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
        out.append({"kind": "block", "polygon": polygon, "height": height, "material": material})
    return out


def turned(data: dict[str, Any], degrees: float, centre: tuple[float, float]) -> dict[str, Any]:
    """The world-file mapping ``data`` turned by ``degrees`` counter-clockwise about ``centre`` [m]: every point,
    polygon, centre, goal and the start moved, every yaw (the start's included) increased."""
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    cx, cy = centre

    def move(p: list[float]) -> list[float]:
        dx, dy = p[0] - cx, p[1] - cy
        return [rounded(cx + c * dx - s * dy), rounded(cy + s * dx + c * dy)]

    def yaw(entry: dict[str, Any]) -> float:
        return rounded((entry.get("yaw_deg", 0.0) + degrees) % 360.0)

    obstacles = []
    for entry in data["obstacles"]:
        entry = dict(entry)
        for key in ("points", "polygon"):
            if key in entry:
                entry[key] = [move(p) for p in entry[key]]
        if entry["kind"] in _YAWED:
            entry["center"], entry["yaw_deg"] = move(entry["center"]), yaw(entry)
        obstacles.append(entry)
    start = {**data["start"], "xy": move(data["start"]["xy"]), "yaw_deg": yaw(data["start"])}
    goals = [{**g, "xy": move(g["xy"])} for g in data["goals"]]
    return {**data, "start": start, "goals": goals, "obstacles": obstacles}
