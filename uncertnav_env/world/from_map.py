"""Worlds from ROS occupancy maps: simulate your own building.

:func:`from_ros_map` turns a map_server map (``slam.yaml``, what a laser SLAM saw) and optionally a second map
of the same grid marking the obstacles the laser does not see (``invisible``: glass, table tops; e.g. the
hand-annotated ground truth of the benchmark's external-maps mode) into a :class:`~uncertnav_env.world.model.World`:

* occupied cells of the SLAM map (ROS value 100) become opaque ``block`` obstacles (``concrete``, ``height``);
* unknown cells (-1) become solid too (``unknown="solid"``, the default: the robot cannot leave the mapped
  building), stay free (``unknown="free"``: the robot may drive out of the building through unmapped space), or,
  in between, stay free only near known free space (``unknown="near-free"``: an unknown cell whose centre lies
  within ``unknown_margin`` metres, :data:`UNKNOWN_MARGIN` by default, of the centre of a free cell is free,
  the rest solid): the patches a SLAM run never saw inside corridors and rooms (up to twice the margin wide
  between free cells) open up, while the robot gets no further than the margin into unmapped space;
* occupied cells of ``invisible`` that the SLAM map does not mark become ``invisible_material`` blocks: glass is
  specular over the full height (the lidar sees it only head-on), any other material a 5 cm slab from 0.70 to
  0.75 m, above the scan plane (a table top the beam passes under, which the robot still hits).

Cells are merged into rectangles (runs along each row, stacked while consecutive rows repeat them), so a wall of
one-cell-thick pixels is one block per straight stretch. Goals come from a goals file (``goals``, the
benchmark's format) or are spread over the free space reachable from the first one (farthest-point sampling);
the start is the first goal, heading +x. A goal or start that the world refuses (too close to a solid,
unreachable) but that a mode with less unknown space solid accepts is refused with a message naming that mode.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap, read_ros_map
from uncertnav_env.validate import is_number
from uncertnav_env.world.fileformat import WorldFileError, load_goals, world_from_dict
from uncertnav_env.world.model import MATERIALS, World
from uncertnav_env.world.reachability import check_reachable

TOP_Z = (0.70, 0.75)
"""Height interval [m] of invisible cells of an opaque material: a table top above the 0.3 m scan plane."""
AUTO_GOALS = 8
"""Goals placed when no goals file is given."""
UNKNOWN_MODES = ("solid", "near-free", "free")
"""What ``unknown`` cells become (module docstring), from the most to the least solid."""
UNKNOWN_MARGIN = 0.3
"""Default ``unknown_margin`` [m] of ``unknown="near-free"``: unknown strips up to 0.6 m wide between free cells
open up; the robot (radius 0.18 m) gets at most 0.3 m into unmapped space."""


def rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover the True cells of ``mask`` ``(rows, cols)`` with disjoint rectangles ``(r0, c0, r1, c1)``
    (inclusive-exclusive): maximal runs along each row, merged with the identical runs of the rows below."""
    done: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}  # (c0, c1) -> first row
    padded = np.zeros(mask.shape[1] + 2, dtype=np.int8)
    for r in range(mask.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if r < mask.shape[0]:
            padded[1:-1] = mask[r]
            edges = np.flatnonzero(np.diff(padded))
            runs = set(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))
        for run in list(open_runs):
            if run not in runs:
                done.append((open_runs.pop(run), run[0], r, run[1]))
        for run in runs:
            open_runs.setdefault(run, r)
    return done


def from_ros_map(
    slam: str | os.PathLike[str],
    invisible: str | os.PathLike[str] | None = None,
    *,
    invisible_material: str = "glass",
    unknown: Literal["solid", "near-free", "free"] = "solid",
    unknown_margin: float | None = None,
    goals: str | os.PathLike[str] | None = None,
    height: float = 2.5,
    name: str | None = None,
) -> World:
    """The world of the ROS map ``slam`` (module docstring); errors name the file and the field.
    ``unknown_margin`` [m] applies to ``unknown="near-free"`` only (default :data:`UNKNOWN_MARGIN`)."""
    slam_map = read_ros_map(slam)
    values = slam_map.ros_values()
    grid = slam_map.grid
    if invisible_material not in MATERIALS:
        raise ValueError(
            f"invisible_material: unknown {invisible_material!r} (known: {', '.join(MATERIALS)})"
        )
    margin = _unknown_margin(unknown, unknown_margin)
    seen = np.zeros_like(values, dtype=bool)
    if invisible is not None:
        gt = read_ros_map(invisible)
        if gt.grid != grid:
            raise WorldFileError(
                str(invisible), "grid", f"{gt.grid} differs from the SLAM map's {grid} ({slam})"
            )
        seen = gt.ros_values() == 100
    goal_list = None if goals is None else [{"name": g.name, "xy": list(g.xy)} for g in load_goals(goals)]
    spec: dict[str, Any] = {
        "format": "uncertnav-world",
        "version": 1,
        "name": name or Path(slam).stem,
        "description": f"converted from the ROS map {Path(slam).name}"
        + (f" with the invisible obstacles of {Path(invisible).name}" if invisible else ""),
    }

    def convert(mode: str, margin: float | None) -> World:
        opaque = (values == 100) | unknown_solid(values, grid.resolution, mode, margin)
        hidden = seen & ~opaque
        obstacles = _blocks(opaque, grid, "concrete", 0.0, height) + _blocks(
            hidden, grid, invisible_material, *((0.0, height) if invisible_material == "glass" else TOP_Z)
        )
        if not obstacles:
            raise WorldFileError(str(slam), "image", "no occupied cell: nothing to simulate")
        places = goal_list if goal_list is not None else _spread_goals(opaque | hidden, grid, str(slam))
        world = world_from_dict(
            {
                **spec,
                "start": {"xy": places[0]["xy"], "yaw_deg": 0.0},
                "goals": places,
                "obstacles": obstacles,
            },
            source=str(slam),
        )
        check_reachable(world)  # UnreachableError lists goals the robot cannot reach
        return world

    try:
        return convert(unknown, margin)
    except WorldFileError as exc:
        if unknown != "free" and exc.field_path.startswith(("goals", "start")):
            _hint_unknown_mode(exc, unknown, margin, convert)
        raise


def _unknown_margin(unknown: str, margin: float | None) -> float | None:
    """The margin [m] of ``unknown="near-free"`` (None for the other modes); ValueError naming the value."""
    if unknown not in UNKNOWN_MODES:
        raise ValueError(f"unknown: expected one of {', '.join(map(repr, UNKNOWN_MODES))}, got {unknown!r}")
    if unknown != "near-free":
        if margin is not None:
            raise ValueError(f"unknown_margin: applies to unknown='near-free' only, not unknown={unknown!r}")
        return None
    if margin is None:
        return UNKNOWN_MARGIN
    if not is_number(margin, numpy=True) or margin < 0:
        raise ValueError(f"unknown_margin: expected a number of metres >= 0, got {margin!r}")
    return float(margin)


def unknown_solid(values: np.ndarray, resolution: float, unknown: str, margin: float | None) -> np.ndarray:
    """Bool mask of the unknown cells (ROS value -1) of ``values`` that become solid under ``unknown``: all of
    them (``"solid"``), none (``"free"``), or those whose centre lies farther than ``margin`` [m] (to 1 nm) from
    the centre of every free cell (value 0; ``"near-free"``, the distance measured straight, across walls too)."""
    cells = values < 0
    if unknown == "free":
        return np.zeros_like(cells)
    free = values == 0
    if unknown == "near-free" and free.any():
        from scipy import ndimage

        cells &= ndimage.distance_transform_edt(~free) * resolution > margin + 1e-9  # 6 x 0.05 is 0.3
    return cells


def _hint_unknown_mode(
    exc: WorldFileError, unknown: str, margin: float | None, convert: Callable[[str, float | None], World]
) -> None:
    """Append to ``exc`` (a refused goal or start) the first mode with less unknown space solid than
    ``unknown`` that accepts every goal and the start, if any: unknown cells were then what refused them."""
    tries = ([("near-free", UNKNOWN_MARGIN)] if unknown == "solid" else []) + [("free", None)]
    for mode, mode_margin in tries:
        try:
            convert(mode, mode_margin)
        except WorldFileError:
            continue
        if mode == "near-free":
            option = (
                f"--unknown near-free (unknown='near-free': unknown cells within {UNKNOWN_MARGIN:g} m of known "
                f"free space are free)"
            )
            larger = ""
        else:
            option = "--unknown free (unknown='free': every unknown cell is free)"
            larger = (
                f"; --unknown near-free with an --unknown-margin above {margin or UNKNOWN_MARGIN:g} m may too"
            )
        exc.args = (f"{exc.args[0]}; unknown map cells are in the way: with {option} they pass{larger}",)
        return


def _blocks(mask: np.ndarray, grid: GridSpec, material: str, z_min: float, height: float) -> list[dict]:
    ox, oy, res = grid.origin[0], grid.origin[1], grid.resolution
    out = []
    for r0, c0, r1, c1 in rectangles(mask):
        # rounded to 1 nm: drops float noise such as 22.450000000000003 from the written file
        x0, y0, x1, y1 = (round(v, 9) for v in (ox + c0 * res, oy + r0 * res, ox + c1 * res, oy + r1 * res))
        block = {"kind": "block", "polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]], "height": height}
        block["material"] = material
        if z_min > 0:
            block["z_min"] = z_min
        out.append(block)
    return out


def _spread_goals(blocked: np.ndarray, grid: GridSpec, source: Any) -> list[dict]:
    """:data:`AUTO_GOALS` goals on free cells at least 0.5 m from anything, in the largest such region, by
    farthest-point sampling from its most central cell."""
    from scipy import ndimage

    clearance = ndimage.distance_transform_edt(~blocked) * grid.resolution
    free = clearance >= 0.5
    labels, n = ndimage.label(free)
    if n == 0:
        raise WorldFileError(source, "image", "no free space 0.5 m away from every obstacle to put goals in")
    largest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
    cells = np.argwhere(labels == largest)
    points = grid.cell_center(cells)
    chosen = [int(np.argmax(clearance[labels == largest]))]
    distance = np.hypot(*(points - points[chosen[0]]).T)
    while len(chosen) < min(AUTO_GOALS, len(points)):
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.hypot(*(points - points[chosen[-1]]).T))
    return [
        {"name": f"g{i}", "xy": [round(float(x), 3), round(float(y), 3)]}
        for i, (x, y) in enumerate(points[chosen])
    ]


SYNTHETIC_ROOM = (3.5, 8.5)
"""Range [m] of the spacing between the wall lines of :func:`synthetic_slam_maps` (room sizes)."""
SYNTHETIC_DOOR = (0.9, 1.2)
"""Range [m] of the door width in each wall stretch."""
SYNTHETIC_GLASS = 0.15
"""Probability that an inner wall stretch is glass."""
SYNTHETIC_LEGS = 0.28
"""Furniture legs (1-3 cells square) per square metre."""
SYNTHETIC_EDGE_NOISE = (0.1, 0.05)
"""Probabilities that a free cell beside a wall reads occupied, and that a wall-edge cell reads free."""
SYNTHETIC_SPECKLE = 5e-4
"""Probability that any free cell reads occupied (laser speckle)."""
SYNTHETIC_MARGIN = 2.0
"""Width [m] of the unknown band around the building."""


def synthetic_slam_maps(
    rng: np.random.Generator, shape: tuple[int, int] = (1216, 1760), resolution: float = 0.05
) -> tuple[RosMap, RosMap]:
    """A seeded stand-in for a real SLAM map of an office floor and its invisible obstacles, for tests and
    benchmarks of :func:`from_ros_map` without external files: ``(slam, invisible)`` map_server maps of
    ``shape`` cells (the default, 1,216 x 1,760 cells of 0.05 m, is the size of a real map of about 12k solids).

    A grid of rooms (:data:`SYNTHETIC_ROOM`) behind walls 2-4 cells thick, each wall stretch between two
    crossings with a door; a share :data:`SYNTHETIC_GLASS` of the inner stretches is glass (occupied in
    ``invisible``; ``slam`` shows only its mullions, every 1.5 m); noisy wall edges, furniture legs and speckle
    as a laser SLAM leaves them; unknown space around the building."""
    from scipy import ndimage

    rows, cols = shape

    def cells(metres: float) -> int:
        return max(1, round(metres / resolution))

    margin = cells(SYNTHETIC_MARGIN)
    occupied, glass = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=bool)
    lines = [_room_lines(rng, margin, n - margin - 4, cells) for n in shape]
    for axis in (0, 1):
        for at in lines[axis]:
            inner = lines[axis][0] < at < lines[axis][-1]
            _wall_line(rng, occupied, glass, axis, at, lines[1 - axis], inner, cells)
    beside = ndimage.binary_dilation(occupied) & ~occupied
    edge = occupied & ~ndimage.binary_erosion(occupied)
    add, remove = SYNTHETIC_EDGE_NOISE
    occupied |= beside & (rng.random(shape) < add)
    occupied &= ~(edge & (rng.random(shape) < remove))
    n_legs = rng.poisson(SYNTHETIC_LEGS * (rows - 2 * margin) * (cols - 2 * margin) * resolution**2)
    r, c = rng.integers(margin, rows - margin, n_legs), rng.integers(margin, cols - margin, n_legs)
    for r0, c0, h, w in zip(r, c, rng.integers(1, 4, n_legs), rng.integers(1, 4, n_legs), strict=True):
        occupied[r0 : r0 + h, c0 : c0 + w] = True
    occupied |= rng.random(shape) < SYNTHETIC_SPECKLE
    unknown = np.ones(shape, dtype=bool)
    unknown[margin:-margin, margin:-margin] = False
    grid = GridSpec((0.0, 0.0), resolution, shape)
    slam = np.where(unknown, -1, np.where(occupied, 100, 0)).astype(np.int8)
    invisible = np.where(glass & ~occupied & ~unknown, 100, 0).astype(np.int8)
    return RosMap.from_ros_values(slam, grid), RosMap.from_ros_values(invisible, grid)


def _room_lines(rng: np.random.Generator, lo: int, hi: int, cells: Any) -> list[int]:
    """Wall-line positions (cells) from ``lo`` to ``hi``, spaced by :data:`SYNTHETIC_ROOM`."""
    out = [lo]
    while out[-1] < hi - cells(SYNTHETIC_ROOM[0]):
        out.append(out[-1] + int(rng.integers(cells(SYNTHETIC_ROOM[0]), cells(SYNTHETIC_ROOM[1]) + 1)))
    out[-1] = hi
    return out


def _wall_line(rng, occupied, glass, axis: int, at: int, crossings: list[int], inner: bool, cells) -> None:
    """Draw the wall along row (``axis`` 0) or column ``at``: one stretch between each pair of crossings, with
    a door when it is long enough, glass with probability :data:`SYNTHETIC_GLASS` when ``inner``."""
    width = int(rng.integers(2, 5))
    door_lo, door_hi = cells(SYNTHETIC_DOOR[0]), cells(SYNTHETIC_DOOR[1])
    for a, b in zip(crossings[:-1], crossings[1:], strict=True):
        along = np.arange(a, b + width)
        if inner and b - a > door_hi + 2 * width + 10:
            door = int(rng.integers(a + width + 4, b - door_hi - 4))
            along = along[(along < door) | (along >= door + int(rng.integers(door_lo, door_hi + 1)))]
        is_glass = inner and rng.random() < SYNTHETIC_GLASS
        across = np.arange(at, at + width)
        index = np.ix_(across, along) if axis == 0 else np.ix_(along, across)
        (glass if is_glass else occupied)[index] = True
        if is_glass:  # the laser sees only the mullions
            mullions = along[:: cells(1.5)]
            occupied[np.ix_(across, mullions) if axis == 0 else np.ix_(mullions, across)] = True
