"""The generator's configuration: :class:`OfficeGenConfig` (ranges, counts and probabilities of every feature of a
floor), :data:`DIVERSE_OFFICE` (the training-data collector's), :data:`TABLE_SIZES` and the seed convention of
generated floors (:data:`TRAIN_FLOOR_SEED_BASE`). Lengths in metres."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from uncertnav_env.robot import ROBOT_RADIUS
from uncertnav_env.world.fileformat import LEG_INSET

Range = tuple[float, float]
"""A ``(low, high)`` range, sampled uniformly."""

FLUSH_GAP = 0.05
"""Least gap [m] between a wall and furniture standing against it."""
SCAN_PLANE = 0.3
"""Height [m] of the lidar's scan plane the glass frames are built around (``LidarConfig().height``): bottom
rails stay below it, transoms above it."""
MIN_CELL_SIZE = 0.02
"""Smallest ``cell_size`` [m] (a finer grid only costs solids)."""
MAX_CELL_SIZE = 0.1
"""Largest ``cell_size`` [m]: a cell wall grows by up to a cell on each side, so door gaps stay passable."""
_ANGLE_LIMITS = {
    "rotation_deg": (0.0, 360.0),
    "partition_slant_deg": (0.0, 30.0),
    "cross_corridor_slant_deg": (0.0, 45.0),
    "glass_door_open_deg": (90.0, 180.0),
}
"""Bounds [deg] of the angle ranges of :class:`OfficeGenConfig`."""


@dataclass(frozen=True)
class OfficeGenConfig:
    """Parameters of :func:`~uncertnav_env.world.generate.office.generate_office`. Pairs are ``(low, high)``
    ranges sampled uniformly (counts: inclusive integer ranges; a range with low = high is that value and draws
    nothing); lengths in metres, probabilities in [0, 1] (0 draws nothing)."""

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
    bare_glass_probability: float = 0.0
    """A glass partition is a bare pane: a ``glass`` block with no mullion, post or sill in the scan plane (the
    lidar sees it only head-on), with rails above or below the scan plane (``glass_rail_probability``)."""
    cell_glass_probability: float = 0.0
    """A glass partition is a run of glass cells, ``cell_size`` squares on the floor's final grid (after the
    rotation), without mullions: glass as a ROS map converted into a world has it."""
    glass_rail_probability: float = 0.0
    """A bare pane or glass door leaf has a metal bottom rail up to ``rail_height``; drawn again, a metal transom
    at ``transom_height``: frames only below or above the scan plane (invisible to the lidar, solid to the
    robot)."""
    rail_height: Range = (0.03, 0.15)
    """Top [m] of a bottom rail (below :data:`SCAN_PLANE`)."""
    transom_height: Range = (0.8, 1.1)
    """Bottom [m] of a transom, 5 cm high (above :data:`SCAN_PLANE`)."""
    glass_door_probability: float = 0.0
    """A door onto a corridor (not a crowded one) has an open glass leaf: a bare pane hinged at one jamb,
    swung into the room."""
    glass_door_open_deg: Range = (90.0, 170.0)
    """Opening angle [deg] of a glass door leaf from its closed position: 90 stands it across the wall's line,
    180 lays it flat against the wall (within [90, 180]: it never narrows the doorway)."""
    partition_slant_deg: Range = (0.0, 0.0)
    """Angle [deg] from the perpendicular of the walls between the rooms of a band, drawn per band with a
    random side (all rooms of a band lean alike: parallelograms); walls and glass meet the fronts at
    90 deg plus or minus it (at most 30)."""
    cross_corridor_slant_deg: Range = (0.0, 0.0)
    """Angle [deg] from the perpendicular of the cross corridor of two-corridor floors, drawn per floor with a
    random side: a diagonal corridor meeting the main ones in T junctions at that angle, the rooms of the middle
    band leaning with it (at most 45; narrowed where the floor is too small for it)."""
    chamfer_probability: float = 0.0
    """A corner of the floor (other than the start's) is cut off by a diagonal facade wall: corridors, rooms
    and glass ending on a wall at an angle."""
    chamfer_leg: Range = (4.0, 10.0)
    """Lengths [m] of the two legs of a cut corner along the facades, drawn per corner (at most a quarter of
    the width and 0.45 of the depth)."""
    rotation_deg: Range = (0.0, 0.0)
    """Angle [deg] the finished floor is turned by, counter-clockwise about its centre, drawn per floor (within
    [0, 360]): walls at that angle to the axes of every map grid."""
    cell_wall_probability: float = 0.0
    """A wall (facade, partition, frame post or sill) is built of ``cell_size`` cells on the floor's final grid
    (after the rotation): jagged where it runs off the axes, as a ROS map converted into a world has it."""
    cell_size: Range = (0.05, 0.05)
    """Side [m] of the cells of cell walls and cell glass, drawn per floor (at most :data:`MAX_CELL_SIZE`)."""
    cell_noise_probability: float = 0.0
    """Probability that a free cell beside a wall of cells is occupied too (the ragged edges of a SLAM map)."""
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
    robot_radius: float = ROBOT_RADIUS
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
        if self.wall_gap[0] < FLUSH_GAP or self.wall_gap[1] >= 2 * self.robot_radius:
            raise ValueError(
                f"OfficeGenConfig.wall_gap: expected {FLUSH_GAP} <= gap < the robot's diameter "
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
        self._check_beyond_the_axes()

    def _check_beyond_the_axes(self) -> None:
        """The ranges of the features beyond axis-aligned floors lie within their bounds."""
        bounds = {
            **_ANGLE_LIMITS,
            "rail_height": (0.0, SCAN_PLANE),
            "transom_height": (SCAN_PLANE, self.wall_height - 0.05),
            "cell_size": (MIN_CELL_SIZE, MAX_CELL_SIZE),
            "chamfer_leg": (1.0, math.inf),
        }
        open_low = {"rail_height", "transom_height"}  # a rail of height 0, a transom in the scan plane
        for name, (low, high) in bounds.items():
            lo, hi = getattr(self, name)
            if not (low < lo if name in open_low else low <= lo) or not hi <= high:
                raise ValueError(
                    f"OfficeGenConfig.{name}: expected {low:g} {'<' if name in open_low else '<='} low <= "
                    f"high <= {high:g}, got {(lo, hi)}"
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


TRAIN_FLOOR_SEED_BASE = 1_000_000
"""The seed convention of generated floors: floor ``i`` of procedural floor seed ``s`` is
``generate_office(default_rng([s, i]))`` (the env's ``floor_seed``). The data collector trains on floor seeds
``TRAIN_FLOOR_SEED_BASE + seed`` (with :data:`DIVERSE_OFFICE`), so floor seeds ``0 <= floor_seed <
TRAIN_FLOOR_SEED_BASE`` (the env's and the generalisation benchmark's) are held out: never trained on."""


BEYOND_THE_AXES = {
    "bare_glass_probability": 0.35,
    "cell_glass_probability": 0.25,
    "glass_rail_probability": 0.5,
    "glass_door_probability": 0.3,
    "partition_slant_deg": (0.0, 25.0),
    "cross_corridor_slant_deg": (0.0, 40.0),
    "chamfer_probability": 0.3,
    "rotation_deg": (0.0, 360.0),
    "cell_wall_probability": 0.5,
    "cell_noise_probability": 0.05,
}
"""The features beyond axis-aligned floors as :func:`beyond_the_axes` turns them on: a third of the glass bare
(rails below or above the scan plane half the time), a quarter runs of cells, open glass door leaves, walls
leaning up to 25 deg between rooms and 40 deg along the cross corridor, cut-off corners, any rotation, and half
the walls built of 5 cm map cells with ragged edges."""


def beyond_the_axes(config: OfficeGenConfig) -> OfficeGenConfig:
    """``config`` with the features of :data:`BEYOND_THE_AXES` on: floors as varied as real buildings."""
    return replace(config, **BEYOND_THE_AXES)


def without_cells(config: OfficeGenConfig) -> OfficeGenConfig:
    """``config`` without walls or glass of cells: the floors a conversion turns into cells
    (:mod:`uncertnav_env.world.generate.convert`)."""
    return replace(config, cell_glass_probability=0.0, cell_wall_probability=0.0, cell_noise_probability=0.0)


VARIED_OFFICE = beyond_the_axes(OfficeGenConfig())
"""The generalisation benchmark's generated floors: the env's default floors (furniture and glass as often)
with the features beyond the axes (:data:`BEYOND_THE_AXES`)."""
DIVERSE_VARIED_OFFICE = beyond_the_axes(DIVERSE_OFFICE)
"""The collector's floors with the features beyond the axes (``uncertnav-collect --floors varied``)."""
GENERALISATION_FLOOR_SEED = 2
"""Procedural floor seed of the generalisation benchmark's generated floors (:data:`VARIED_OFFICE`): held out
(below :data:`TRAIN_FLOOR_SEED_BASE`) and apart from the other held-out sets of generated floors (floor seeds 0
and 1, the default configuration)."""
CONVERTED_FLOOR_SEED = 3
"""Procedural floor seed of the floors behind the generalisation benchmark's converted worlds (held out too)."""
