"""Seeded procedural office floors: :func:`generate_office` (:mod:`.office`) builds a floor in four steps, each
over one shared plan (:mod:`.plan`): the structure (:mod:`.structure`: facade, corridors, bands of rooms, doors,
glass), the furniture (:mod:`.furniture`: tables, benches, shelves, pillars, cabinets, clutter), the repair of
what furniture cuts off (:mod:`.repair`) and the goals. :data:`DIVERSE_OFFICE` is the configuration of the
training-data collector; configurations and the floor-seed convention live in :mod:`.config`. Names load on
first use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    config="OfficeGenConfig DIVERSE_OFFICE TABLE_SIZES TRAIN_FLOOR_SEED_BASE",
    office="generate_office",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
