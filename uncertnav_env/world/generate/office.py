"""Seeded procedural office floors (:func:`generate_office`): structure (:mod:`.structure`), furniture
(:mod:`.furniture`), repair of what furniture cuts off (:mod:`.repair`), then goals spread over the reachable
free space (:func:`pick_goals`).

The floor is a world-file mapping (the same format as ``worlds/*.yaml``) passed through
:func:`~uncertnav_env.world.fileformat.world_from_dict`, so generated worlds are validated like files and can be
saved with :func:`~uncertnav_env.world.fileformat.save_world`. The default :class:`OfficeGenConfig` draws exactly
the random numbers it always did, so the floor of a seed stays the same.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely

from uncertnav_env.world.fileformat import world_from_dict
from uncertnav_env.world.generate.config import OfficeGenConfig
from uncertnav_env.world.generate.finish import Finish
from uncertnav_env.world.generate.furniture import Furnisher
from uncertnav_env.world.generate.outline import Outline
from uncertnav_env.world.generate.plan import Plan, rounded
from uncertnav_env.world.generate.repair import connect
from uncertnav_env.world.generate.structure import Structure
from uncertnav_env.world.model import World, solid_footprints
from uncertnav_env.world.reachability import Reachability

_GOAL_CANDIDATES = 40
"""Random reachable cells per goal from which goals are picked by farthest-point selection."""
_GOAL_START_GAP = 1.0
"""Least distance [m] from a goal to the start."""


def pick_goals(
    plan: Plan, cfg: OfficeGenConfig, rng: np.random.Generator, world: World, reach: Reachability
) -> list[dict[str, Any]]:
    """``n_goals`` reachable points with clearance, spread by farthest-point selection, named by region."""
    cells = np.flatnonzero(reach.reached)
    pick = rng.choice(cells, size=min(len(cells), _GOAL_CANDIDATES * cfg.n_goals), replace=False)
    r, c = np.unravel_index(pick, reach.reached.shape)
    xy = np.column_stack(
        [reach.origin[0] + (c + 0.5) * cfg.resolution, reach.origin[1] + (r + 0.5) * cfg.resolution]
    )
    tree = shapely.STRtree(solid_footprints(world.solids))
    hits = tree.query(shapely.points(xy), predicate="dwithin", distance=cfg.goal_clearance)
    xy = np.delete(xy, np.unique(hits[0]), axis=0)
    xy = xy[np.hypot(*(xy - plan.start).T) >= _GOAL_START_GAP]
    if len(xy) < cfg.n_goals:
        raise RuntimeError(f"generate_office: only {len(xy)} goal candidates for {cfg.n_goals} goals")
    chosen = [int(rng.integers(len(xy)))]
    dist = np.hypot(*(xy - xy[chosen[0]]).T)
    for _ in range(cfg.n_goals - 1):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.hypot(*(xy - xy[chosen[-1]]).T))
    goals = []
    for k, i in enumerate(chosen):
        x, y = xy[i]
        region = next((g.name for g in plan.regions if g.contains(x, y)), "floor")
        goals.append({"name": f"g{k:02d}_{region}", "xy": [rounded(x), rounded(y)]})
    return goals


def office_name(rng: np.random.Generator) -> str:
    """The name of the floor :func:`generate_office` makes from ``rng`` (its first draw)."""
    return f"office_{int(rng.integers(2**32)):08x}"


def generate_office(rng: np.random.Generator, config: OfficeGenConfig = OfficeGenConfig()) -> World:
    """A random office floor: facade, one or two corridors, bands of offices with doors (some with glass
    fronts or glass partitions), open areas with pillars, a cross corridor, tables, benches, open shelves,
    pillars, cabinets (and clutter, see :data:`~uncertnav_env.world.generate.config.DIVERSE_OFFICE`), and
    ``n_goals`` goals that a disc robot can reach from the start (checked on a raster with
    :func:`~uncertnav_env.world.reachability.reachability`; furniture that cuts anything off is resampled). Same ``rng`` state -> same world."""
    plan = Plan()
    name = office_name(rng)
    finish = Finish(rng, config, plan)
    Structure(rng, config, plan).build()
    Outline(rng, config, plan).build()
    furnisher = Furnisher(rng, config, plan)
    furnisher.build()
    world, reach = connect(plan, furnisher, name)
    goals = pick_goals(plan, config, rng, world, reach)
    return world_from_dict(finish.mapping(name, goals), source="<generate_office>")
