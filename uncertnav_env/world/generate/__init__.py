"""Seeded procedural office floors: :func:`generate_office` (:mod:`.office`) builds a floor in steps over one
shared plan (:mod:`.plan`): the structure (:mod:`.structure`: facade, corridors, bands of rooms, doors, glass,
leaning walls), cut-off corners (:mod:`.outline`), the furniture (:mod:`.furniture`: tables, benches, shelves,
pillars, cabinets, clutter), the repair of what furniture cuts off (:mod:`.repair`), the goals, and the finish
(:mod:`.finish`: the turn of the whole floor, walls and glass of map cells). :data:`DIVERSE_OFFICE` is the
configuration of the training-data collector, :func:`beyond_the_axes` turns on the features of floors as varied
as real buildings (:data:`VARIED_OFFICE`); configurations and the floor-seed convention live in :mod:`.config`.
:mod:`.convert` converts a floor the way a real building's ROS maps are, :mod:`.heldout` holds the held-out worlds
of the generalisation benchmark. Names load on first use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    config="OfficeGenConfig DIVERSE_OFFICE TABLE_SIZES TRAIN_FLOOR_SEED_BASE VARIED_OFFICE DIVERSE_VARIED_OFFICE "
    "beyond_the_axes",
    office="generate_office",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
