"""The world file: reading a world or goals document into the model, and writing one.

World file format (YAML, ``format: uncertnav-world``, ``version: 1``) is documented in ``worlds/README.md``; a
file may also be the same mapping as a JSON document (JSON is YAML too), which :func:`save_world` writes for big,
map-derived worlds because it parses much faster. Each obstacle kind of the file (:data:`OBSTACLE_KINDS`) builds
the :class:`~uncertnav_env.world.model.Solid` prisms it is made of. Every error names the file, the field and the
value (:class:`WorldFileError`). Loading a file by name or path, with the reachability check, is
:func:`uncertnav_env.world.loader.load_world`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import yaml

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.safe_io import read_yaml_file
from uncertnav_env.validate import is_int, is_number
from uncertnav_env.validate import short_repr as _short
from uncertnav_env.world.model import MATERIALS, Goal, Solid, World, rectangle, solid_bounds

WORLD_FORMAT = "uncertnav-world"
WORLD_FORMAT_VERSION = 1
GOAL_CLEARANCE = 0.2
"""Minimum distance [m] from a goal or the start to any solid (a robot of radius 0.18 m must fit there)."""

# Limits that keep a hostile or mistaken file from hanging the loader or exhausting memory; each one raises a
# WorldFileError that names the file and the field. The file's size and YAML alias expansion are limited by the
# reader (uncertnav_env.safe_io).
MAX_SOLIDS = 500_000
"""Most solids in one world."""
MAX_PIECES = 10_000
"""Most solids one obstacle may build (wall segments, glass panes and mullions, shelf boards)."""
MAX_GOALS = 10_000
"""Most goals in one world or goals file."""
MAX_COORDINATE = 1_000.0
"""Largest coordinate magnitude [m] of any point or built solid (an indoor floor fits in +-1 km)."""


class WorldFileError(ValueError):
    """A world file (or mapping) is malformed; the message names the file, the field and the value."""

    def __init__(self, source: str, field_path: str, message: str):
        self.source, self.field_path = source, field_path
        super().__init__(f"{source}: {field_path}: {message}")


# ---------------------------------------------------------------------------------------------------------
# Field reading with precise error locations


class _Fields:
    """Reads typed fields from one mapping; unknown keys are an error."""

    def __init__(self, data: Any, source: str, where: str):
        if not isinstance(data, Mapping):
            raise WorldFileError(source, where or "<top>", f"expected a mapping, got {_short(data)}")
        self.data, self.source, self.where, self.used = data, source, where, set()

    def error(self, key: str, message: str) -> WorldFileError:
        return WorldFileError(self.source, f"{self.where}.{key}" if self.where else key, message)

    def get(
        self, key: str, default: Any = ..., kind: Callable[[_Fields, str, Any], Any] | None = None
    ) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise self.error(key, "missing required field")
            return default
        value = self.data[key]
        return kind(self, key, value) if kind else value

    def finish(self) -> None:
        unknown = sorted(set(map(str, self.data)) - self.used)
        if unknown:
            raise self.error(unknown[0], f"unknown field (allowed: {', '.join(sorted(self.used))})")


def _number(f: _Fields, key: str, v: Any) -> float:
    if not is_number(v):
        raise f.error(key, f"expected a finite number, got {_short(v)}")
    return float(v)


def _positive(f: _Fields, key: str, v: Any) -> float:
    x = _number(f, key, v)
    if x <= 0:
        raise f.error(key, f"expected a positive number, got {v!r}")
    return x


def _count(f: _Fields, key: str, v: Any) -> int:
    if not is_int(v) or v < 1:
        raise f.error(key, f"expected a whole number >= 1, got {_short(v)}")
    return v


def _description(f: _Fields, key: str, v: Any) -> str:
    if not isinstance(v, str):
        raise f.error(key, f"expected a string, got {type(v).__name__}")
    return v


def _text(f: _Fields, key: str, v: Any) -> str:
    if not isinstance(v, str) or not v.strip():
        raise f.error(key, f"expected a non-empty string, got {_short(v)}")
    return v


_PLAIN_NUMBERS = (float, int)


def _plain_pairs(v: Any) -> bool:
    """Whether ``v`` is a list of two-element lists of plain floats and ints (the fast path of
    :func:`_points`; anything else, numpy scalars included, takes the full check)."""
    if type(v) is not list:
        return False
    for p in v:
        if type(p) is not list or len(p) != 2 or type(p[0]) not in _PLAIN_NUMBERS:
            return False
        if type(p[1]) not in _PLAIN_NUMBERS:
            return False
    return True


def _points(f: _Fields, key: str, v: Any, n: int | None = None, min_n: int = 1) -> np.ndarray:
    if isinstance(v, list) and len(v) > MAX_PIECES + 1:
        raise f.error(key, f"{len(v)} points, more than the limit of {MAX_PIECES + 1}")
    if _plain_pairs(v) and (n is None or len(v) == n) and len(v) >= min_n:
        try:
            arr = np.array(v, dtype=np.float64).reshape(-1, 2)
        except OverflowError:  # an int beyond the float range: the full check names it
            arr = np.full((1, 2), np.inf)
        if np.isfinite(arr).all() and np.abs(arr).max() <= MAX_COORDINATE:
            return arr
    if not isinstance(v, list) or any(
        not isinstance(p, list | tuple) or len(p) != 2 or not all(is_number(c) for c in p) for p in v
    ):
        raise f.error(key, f"expected a list of [x, y] number pairs, got {_short(v)}")
    far = next((c for p in v for c in p if abs(c) > MAX_COORDINATE), None)
    if far is not None:
        raise f.error(key, f"coordinate {far!r} is beyond +-{MAX_COORDINATE:g} m")
    if n is not None and len(v) != n:
        raise f.error(key, f"expected {n} point(s), got {len(v)}")
    if len(v) < min_n:
        raise f.error(key, f"expected at least {min_n} points, got {len(v)}")
    return np.asarray(v, dtype=np.float64).reshape(-1, 2)


def _point(f: _Fields, key: str, v: Any) -> np.ndarray:
    return _points(f, key, [v] if isinstance(v, list) and len(v) == 2 else v, n=1)[0]


def _pair(f: _Fields, key: str, v: Any) -> np.ndarray:
    p = _point(f, key, v)
    if np.any(p <= 0):
        raise f.error(key, f"expected two positive sizes, got {v!r}")
    return p


def _material(f: _Fields, key: str, v: Any) -> str:
    if v not in MATERIALS:
        raise f.error(key, f"unknown material {v!r} (known: {', '.join(MATERIALS)})")
    return str(v)


# ---------------------------------------------------------------------------------------------------------
# Geometry helpers


def _ccw(polygon: np.ndarray) -> np.ndarray:
    x, y = polygon[:, 0], polygon[:, 1]
    area2 = np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)
    return polygon if area2 > 0 else polygon[::-1].copy()


def _thick_segment(a: np.ndarray, b: np.ndarray, thickness: float) -> np.ndarray:
    d = b - a
    length = float(np.hypot(*d))
    return rectangle((a + b) / 2.0, (length, thickness), math.atan2(d[1], d[0]))


# ---------------------------------------------------------------------------------------------------------
# Obstacle kinds: each builder reads its fields and returns the solids it is made of


def _polyline(f: _Fields) -> np.ndarray:
    pts = f.get("points", kind=lambda ff, k, v: _points(ff, k, v, min_n=2))
    if np.any(np.hypot(*np.diff(pts, axis=0).T) < 1e-6):
        raise f.error("points", "consecutive points must differ")
    return pts


def _build_wall(f: _Fields, idx: int) -> list[Solid]:
    """Opaque wall along a polyline (``points``), ``thickness`` [m], ``height`` [m]."""
    pts = _polyline(f)
    thickness = f.get("thickness", 0.15, _positive)
    height = f.get("height", 2.5, _positive)
    material = f.get("material", "concrete", _material)
    return [
        Solid(_thick_segment(a, b, thickness), material, 0.0, height, idx, "wall")
        for a, b in zip(pts[:-1], pts[1:], strict=True)
    ]


def _build_glass(f: _Fields, idx: int) -> list[Solid]:
    """Glass wall along a polyline: panes (specular) with opaque metal mullions every ``mullion_spacing`` [m]
    and at every vertex, as in real glazed partitions; the mullions are what a lidar sees of them."""
    pts = _polyline(f)
    thickness = f.get("thickness", 0.02, _positive)
    height = f.get("height", 2.5, _positive)
    spacing = f.get("mullion_spacing", 1.5, _number)
    msize = f.get("mullion_size", 0.06, _positive)
    if spacing < 0:
        raise f.error("mullion_spacing", f"expected >= 0 (0 = mullions only at vertices), got {spacing}")
    lengths = np.hypot(*np.diff(pts, axis=0).T)
    with np.errstate(over="ignore", divide="ignore"):
        counts = np.maximum(1, np.round(lengths / spacing)) if spacing > 0 else np.ones(len(lengths))
    if (pieces := float(counts.sum()) + 1 + len(lengths)) > MAX_PIECES:
        raise f.error(
            "mullion_spacing",
            f"{spacing!r} m gives {pieces:.3g} panes and mullions, more than the limit of {MAX_PIECES}",
        )
    solids = []
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        solids.append(Solid(_thick_segment(a, b, thickness), "glass", 0.0, height, idx, "pane"))
    mullions = [pts[0]]
    for a, b, n in zip(pts[:-1], pts[1:], counts.astype(int).tolist(), strict=True):
        mullions += [a + (b - a) * k / n for k in range(1, n + 1)]
    for m in mullions:
        solids.append(Solid(rectangle(m, (msize, msize)), "metal", 0.0, height, idx, "mullion"))
    return solids


LEG_INSET = 0.03
"""How far [m] the legs of a table or bench stand in from the corners of its top (between leg and edge)."""


def _build_legged(f: _Fields, idx: int, height: float, top: float, part: str, material: str) -> list[Solid]:
    """A top/seat slab of ``top_thickness`` at ``height`` [m] on four legs :data:`LEG_INSET` in from the corners."""
    center = f.get("center", kind=_point)
    size = f.get("size", kind=_pair)
    yaw = math.radians(f.get("yaw_deg", 0.0, _number))
    height = f.get("height", height, _positive)
    top = f.get("top_thickness", top, _positive)
    leg = f.get("leg_size", 0.05, _positive)
    material = f.get("material", material, _material)
    if top >= height:
        raise f.error("top_thickness", f"must be below height {height}, got {top}")
    if np.any(size <= 2 * leg):
        raise f.error("size", f"too small for legs of {leg} m: {size.tolist()}")
    solids = [Solid(rectangle(center, size, yaw), material, height - top, height, idx, part)]
    c, s = math.cos(yaw), math.sin(yaw)
    half = size / 2.0 - leg / 2.0 - LEG_INSET
    for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        lx, ly = sx * half[0], sy * half[1]
        pos = (center[0] + c * lx - s * ly, center[1] + s * lx + c * ly)
        solids.append(Solid(rectangle(pos, (leg, leg), yaw), material, 0.0, height - top, idx, "leg"))
    return solids


def _build_table(f: _Fields, idx: int) -> list[Solid]:
    """Table: ``center``, ``size`` (length, width) [m], ``yaw_deg``; top at 0.75 m on four legs."""
    return _build_legged(f, idx, 0.75, 0.04, "top", "wood")


def _build_bench(f: _Fields, idx: int) -> list[Solid]:
    """Bench: like a table with a seat at 0.45 m."""
    return _build_legged(f, idx, 0.45, 0.05, "seat", "wood")


SHELF_DEFAULTS = {"height": 1.8, "lowest_board": 0.4, "post_size": 0.04, "boards": 4}
"""An open shelf's optional fields and their defaults: top [m], lowest board [m], post side [m], boards."""


def _build_shelf(f: _Fields, idx: int) -> list[Solid]:
    """Open shelving unit: four corner posts (visible) and ``boards`` boards from ``lowest_board`` [m] up to
    ``height`` [m]; with the lowest board above the lidar plane, only the posts show in a scan."""
    center = f.get("center", kind=_point)
    size = f.get("size", kind=_pair)
    yaw = math.radians(f.get("yaw_deg", 0.0, _number))
    height = f.get("height", SHELF_DEFAULTS["height"], _positive)
    lowest = f.get("lowest_board", SHELF_DEFAULTS["lowest_board"], _positive)
    boards = f.get("boards", SHELF_DEFAULTS["boards"], _count)
    if boards > MAX_PIECES:
        raise f.error("boards", f"{boards} boards, more than the limit of {MAX_PIECES}")
    post = f.get("post_size", SHELF_DEFAULTS["post_size"], _positive)
    if lowest >= height:
        raise f.error("lowest_board", f"must be below height {height}, got {lowest}")
    rect = rectangle(center, size, yaw)
    solids = []
    for k in range(boards):
        z = lowest + (height - 0.02 - lowest) * (k / max(1, boards - 1))
        solids.append(Solid(rect, "wood", z, z + 0.02, idx, "board"))
    for corner in rect:
        inward = (np.asarray(center) - corner) / np.linalg.norm(np.asarray(center) - corner)
        solids.append(
            Solid(
                rectangle(corner + inward * post * 0.71, (post, post), yaw), "metal", 0.0, height, idx, "post"
            )
        )
    return solids


def _build_block(f: _Fields, idx: int) -> list[Solid]:
    """A solid ``polygon`` (pillar, cabinet, counter) from ``z_min`` to ``height`` [m]."""
    poly = f.get("polygon", kind=lambda ff, k, v: _points(ff, k, v, min_n=3))
    turn = _convex_turn(f.data["polygon"])
    if turn == 0:  # not strictly convex: let GEOS decide
        geom = shapely.Polygon(poly)
        if not geom.is_valid or geom.area <= 0:
            reason = shapely.is_valid_reason(geom)
            raise f.error("polygon", f"not a simple polygon ({reason}): {_short(poly.tolist())}")
        poly = _ccw(poly)
    elif turn < 0:
        poly = poly[::-1].copy()
    height = f.get("height", 1.0, _positive)
    z_min = f.get("z_min", 0.0, _number)
    material = f.get("material", "concrete", _material)
    if not 0 <= z_min < height:
        raise f.error("z_min", f"must be in [0, height={height}), got {z_min}")
    return [Solid(poly, material, z_min, height, idx, "block")]


def _convex_turn(points: list) -> int:
    """+1 (-1) when the polygon ``points`` (a list of ``[x, y]``) is strictly convex and counter-clockwise
    (clockwise), else 0: every turn strictly to one side and the edge directions winding exactly once (a star
    turns one way too, but winds twice). A strictly convex polygon is simple, so GEOS need not be asked; the
    fast path of map-derived worlds, whose blocks are rectangles (pure Python: faster than numpy for 4 points).
    """
    k = len(points)
    sign, winding = 0.0, 0.0
    for i in range(k):
        (ax, ay), (bx, by), (cx, cy) = points[i - 2], points[i - 1], points[i]
        ux, uy, vx, vy = bx - ax, by - ay, cx - bx, cy - by
        cross = ux * vy - uy * vx
        if cross == 0.0 or cross * sign < 0.0:
            return 0
        sign = cross
        winding += math.atan2(cross, ux * vx + uy * vy)
    return (1 if sign > 0 else -1) if abs(abs(winding) - 2.0 * math.pi) < 1e-6 else 0


OBSTACLE_KINDS: dict[str, Callable[[_Fields, int], list[Solid]]] = {
    "wall": _build_wall,
    "glass": _build_glass,
    "table": _build_table,
    "bench": _build_bench,
    "shelf": _build_shelf,
    "block": _build_block,
}
"""Obstacle kinds of the world file, each mapped to the builder of its solids."""


# ---------------------------------------------------------------------------------------------------------
# Loading, validation and saving


def _goals(top: _Fields) -> list[Goal]:
    """The ``goals`` list of named points: non-empty, unique names."""
    raw_goals = top.get("goals")
    if not isinstance(raw_goals, list) or not raw_goals:
        raise top.error("goals", f"expected a non-empty list, got {_short(raw_goals)}")
    if len(raw_goals) > MAX_GOALS:
        raise top.error("goals", f"{len(raw_goals)} goals, more than the limit of {MAX_GOALS}")
    goals = []
    for i, raw in enumerate(raw_goals):
        g = _Fields(raw, top.source, f"goals[{i}]")
        goals.append(Goal(g.get("name", kind=_text), tuple(g.get("xy", kind=_point).tolist())))
        g.finish()
    names = [g.name for g in goals]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise top.error(f"goals[{names.index(dup, names.index(dup) + 1)}].name", f"duplicate {dup!r}")
    return goals


def load_goals(path: str | os.PathLike[str]) -> tuple[Goal, ...]:
    """Read a goals file: YAML ``{format: uncertnav-goals, version: 1, goals: [{name, xy: [x, y]}, ...]}``
    (positions in the map frame [m]); for benchmarks on external maps."""
    path = Path(path)
    top = _Fields(read_yaml_file(path, error=WorldFileError), str(path), "")
    if (fmt := top.get("format")) != "uncertnav-goals":
        raise top.error("format", f"expected 'uncertnav-goals', got {_short(fmt)}")
    if not is_int(version := top.get("version")) or version != 1:
        raise top.error("version", f"unsupported version {_short(version)} (this package reads 1)")
    goals = _goals(top)
    top.finish()
    return tuple(goals)


def world_from_dict(data: Any, source: str = "<memory>") -> World:
    """Validate a world-file mapping and build the :class:`World`; raises :class:`WorldFileError`."""
    top = _Fields(data, source, "")
    fmt = top.get("format")
    if fmt != WORLD_FORMAT:
        raise top.error("format", f"expected {WORLD_FORMAT!r}, got {_short(fmt)}")
    version = top.get("version")
    if not is_int(version) or version != WORLD_FORMAT_VERSION:
        raise top.error(
            "version", f"unsupported version {_short(version)} (this package reads {WORLD_FORMAT_VERSION})"
        )
    name = top.get("name", kind=_text)
    description = top.get("description", "", _description)
    raw_obstacles = top.get("obstacles")
    if not isinstance(raw_obstacles, list) or not raw_obstacles:
        raise top.error("obstacles", f"expected a non-empty list, got {raw_obstacles!r}")
    solids: list[Solid] = []
    for i, raw in enumerate(raw_obstacles):
        block = _map_block(raw, i)
        solids += [block] if block is not None else _obstacle_solids(raw, source, i)
        if len(solids) > MAX_SOLIDS:
            raise WorldFileError(
                source, f"obstacles[{i}]", f"the world exceeds the limit of {MAX_SOLIDS} solids here"
            )
    start_f = _Fields(top.get("start"), source, "start")
    start_xy = start_f.get("xy", kind=_point)
    start_yaw = math.radians(start_f.get("yaw_deg", 0.0, _number))
    start_f.finish()
    goals = _goals(top)
    top.finish()
    checks = [(f"goals[{i}].xy", g.xy) for i, g in enumerate(goals)] + [("start.xy", tuple(start_xy))]
    _check_clearance(solids, checks, source)
    return World(
        name=name,
        solids=tuple(solids),
        goals=tuple(goals),
        start=(float(start_xy[0]), float(start_xy[1]), start_yaw),
        description=str(description),
        spec=dict(data),
        source=source,
    )


def _obstacle_solids(raw: Any, source: str, idx: int) -> list[Solid]:
    """The solids obstacle ``raw`` (``obstacles[idx]``) builds, its fields read and checked one by one."""
    f = _Fields(raw, source, f"obstacles[{idx}]")
    kind = f.get("kind")
    if kind not in OBSTACLE_KINDS:
        raise f.error("kind", f"unknown kind {kind!r} (known: {', '.join(OBSTACLE_KINDS)})")
    built = OBSTACLE_KINDS[kind](f, idx)
    f.finish()
    if kind != "block":  # a block is its polygon, whose points _points has checked
        _check_extent(built, source, f"obstacles[{idx}]")
    return built


_MAP_BLOCK_FIELDS = frozenset({"kind", "polygon", "height", "z_min", "material"})


def _map_block(raw: Any, idx: int) -> Solid | None:
    """The solid of obstacle ``raw`` when it is a block such as a map-derived world is made of (tens of
    thousands): plain values, an axis-aligned rectangle within :data:`MAX_COORDINATE`, a valid height, z_min and
    material; built as :func:`_build_block` builds it, without its field-by-field reading. None for anything
    else: the general path reads it and names what is wrong."""
    if type(raw) is not dict or raw.get("kind") != "block" or not raw.keys() <= _MAP_BLOCK_FIELDS:
        return None
    polygon = raw.get("polygon")
    if type(polygon) is not list or len(polygon) != 4 or not _plain_pairs(polygon):
        return None
    (ax, ay), (bx, by), (cx, cy), (dx, dy) = polygon
    flat_first = ay == by and bx == cx and cy == dy and dx == ax and ax != bx and by != cy
    if not (flat_first or (ax == bx and by == cy and cx == dx and dy == ay and ay != by and bx != cx)):
        return None  # not an axis-aligned rectangle: _convex_turn or GEOS decides
    if not all(abs(v) <= MAX_COORDINATE for v in (ax, ay, cx, cy)):  # NaN and inf fail too
        return None
    height, z_min = raw.get("height", 1.0), raw.get("z_min", 0.0)
    material = raw.get("material", "concrete")
    if not (is_number(height) and is_number(z_min) and 0 <= z_min < height) or type(material) is not str:
        return None
    if material not in MATERIALS:
        return None
    points = np.array(polygon, dtype=np.float64)
    if (bx - ax) * (cy - by) - (by - ay) * (cx - bx) < 0:  # clockwise (as _convex_turn finds)
        points = points[::-1].copy()
    return Solid(points, material, float(z_min), float(height), idx, "block")


def _check_clearance(solids: list[Solid], checks: list[tuple[str, tuple]], source: str) -> None:
    """Each ``(field, xy)`` of ``checks`` keeps :data:`GOAL_CLEARANCE` [m] from every solid. Only solids whose
    bounding box comes that close are made shapely polygons (a map-derived world has tens of thousands)."""
    boxes = solid_bounds(solids)
    for where, xy in checks:
        x, y = xy
        gap = np.maximum(
            np.maximum(boxes[:, 0] - x, x - boxes[:, 2]), np.maximum(boxes[:, 1] - y, y - boxes[:, 3])
        )
        for k in np.flatnonzero(gap <= GOAL_CLEARANCE).tolist():
            footprint, pt = shapely.Polygon(solids[k].polygon), shapely.Point(xy)
            if shapely.dwithin(footprint, pt, GOAL_CLEARANCE):
                inside = footprint.contains(pt)
                raise WorldFileError(
                    source,
                    where,
                    f"{list(xy)} is {'inside' if inside else f'within {GOAL_CLEARANCE} m of'} "
                    f"obstacles[{solids[k].obstacle}] ({solids[k].part})",
                )


def _check_extent(solids: list[Solid], source: str, where: str) -> None:
    """Every built solid lies within :data:`MAX_COORDINATE` (sizes and thicknesses can push it out)."""
    for s in solids:
        if (far := float(np.abs(s.polygon).max())) > MAX_COORDINATE:
            raise WorldFileError(
                source, where, f"its {s.part} reaches coordinate {far:.6g}, beyond +-{MAX_COORDINATE:g} m"
            )


JSON_SAVE_OBSTACLES = 1_000
""":func:`save_world` writes worlds of more obstacles than this as JSON (still YAML), one obstacle a line."""


class _NoAliasDumper(yaml.SafeDumper):
    """Writes a value shared by two fields (the start and the first goal) twice instead of as an alias: a file
    with aliases pays the alias-expansion check on every load."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def save_world(world: World, path: str | os.PathLike[str]) -> None:
    """Write ``world``'s validated mapping as a world file, atomically (a crash never leaves a partial file):
    YAML, or for more than :data:`JSON_SAVE_OBSTACLES` obstacles (map-derived worlds) a JSON document with one
    obstacle a line, which :func:`read_yaml_file` parses 50 times faster."""
    spec = dict(world.spec)
    if len(spec.get("obstacles", ())) <= JSON_SAVE_OBSTACLES:
        text = yaml.dump(spec, Dumper=_NoAliasDumper, sort_keys=False, default_flow_style=None)
    else:
        head = [
            f"{json.dumps(k)}: {json.dumps(v, default=_plain)}," for k, v in spec.items() if k != "obstacles"
        ]
        body = ",\n".join(json.dumps(o, default=_plain) for o in spec["obstacles"])
        text = "{\n" + "\n".join(head) + '\n"obstacles": [\n' + body + "\n]\n}\n"
    atomic_write_text(Path(path), text)


def _plain(value: Any) -> Any:
    """JSON stand-in for numpy scalars and arrays in a world mapping built in code."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    raise TypeError(f"save_world: cannot write {type(value).__name__} {_short(value)}")
