"""The held-out worlds of the generalisation benchmark: floors as varied as real buildings, never trained on and
never used to choose a setting (``benchmarks/heldout_generalisation.py``).

* **Generated floors** (:func:`varied_floor`): floor ``k`` is ``generate_office(default_rng([GENERALISATION_FLOOR_SEED,
  k]), VARIED_OFFICE)``: the env's floors with every feature beyond the axes (turned, leaning walls, cut corners,
  bare panes, glass and walls of map cells, glass door leaves).
* **Converted worlds** (:func:`converted_world`): floor ``k`` of :data:`CONVERTED_FLOOR_SEED`, generated turned off
  the axes (:data:`CONVERTED_SOURCE`), converted the way a real building's maps are
  (:func:`~uncertnav_env.world.generate.convert.converted`: rendered to a SLAM-like map of what the laser sees and a
  map of what it misses, converted back with ``from_ros_map``: walls and glass of map cells, glass without
  mullions where the floor had bare panes).

Both sets draw their floor seeds below :data:`~uncertnav_env.world.generate.config.TRAIN_FLOOR_SEED_BASE` and apart
from the other held-out sets (floor seeds 0 and 1). :func:`obstacle_style` names what an invisible obstacle is
made of, for the per-obstacle diagnostics. Lengths in metres.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np

from uncertnav_env.world.generate.config import (
    CONVERTED_FLOOR_SEED,
    GENERALISATION_FLOOR_SEED,
    SCAN_PLANE,
    VARIED_OFFICE,
    without_cells,
)
from uncertnav_env.world.generate.convert import converted
from uncertnav_env.world.generate.office import generate_office, office_name
from uncertnav_env.world.generate.structure import GLASS_THICKNESS
from uncertnav_env.world.model import World

GENERATED_FLOORS = 12
"""Generated floors of the generalisation benchmark."""
CONVERTED_WORLDS = 6
"""Converted worlds of the generalisation benchmark."""
CONVERTED_SOURCE = replace(
    without_cells(VARIED_OFFICE),
    glass_front_probability=0.35,
    bare_glass_probability=0.5,
    rotation_deg=(10.0, 80.0),
)
"""The floors behind the converted worlds: :data:`VARIED_OFFICE` turned 10-80 deg off the axes, with more glass
fronts onto the corridors, half of the glass bare, and no cells of their own (the conversion makes every wall
cells)."""


def varied_floor(index: int) -> World:
    """Generated floor ``index`` of the generalisation benchmark (module docstring)."""
    return generate_office(np.random.default_rng([GENERALISATION_FLOOR_SEED, index]), VARIED_OFFICE)


@dataclass(frozen=True)
class HeldOutWorld:
    """One world of the generalisation benchmark, named before it is made: ``kind`` ``"generated"`` (floor
    ``index`` of :func:`varied_floor`) or ``"converted"`` (of :func:`converted_world`)."""

    kind: str
    index: int

    @property
    def name(self) -> str:
        seed = GENERALISATION_FLOOR_SEED if self.kind == "generated" else CONVERTED_FLOOR_SEED
        name = office_name(np.random.default_rng([seed, self.index]))
        return name if self.kind == "generated" else f"converted_{name}"

    def make(self, folder: str | os.PathLike[str]) -> World:
        """The world (a converted one writes its maps into ``folder``)."""
        return varied_floor(self.index) if self.kind == "generated" else converted_world(self.index, folder)


def converted_world(index: int, folder: str | os.PathLike[str]) -> World:
    """Converted world ``index`` of the generalisation benchmark (module docstring); its maps and goals file
    are written into ``folder``."""
    source = generate_office(np.random.default_rng([CONVERTED_FLOOR_SEED, index]), CONVERTED_SOURCE)
    return converted(source, np.random.default_rng([CONVERTED_FLOOR_SEED, index, 1]), folder)


def generalisation_worlds(
    generated: int = GENERATED_FLOORS, converted: int = CONVERTED_WORLDS
) -> list[HeldOutWorld]:
    """The first ``generated`` generated floors and ``converted`` converted worlds of the benchmark."""
    return [HeldOutWorld("generated", k) for k in range(generated)] + [
        HeldOutWorld("converted", k) for k in range(converted)
    ]


def obstacle_style(world: World, index: int) -> str:
    """What obstacle ``index`` of ``world`` is made of, by its world-file entry: ``glass with mullions``,
    ``glass, end mullions``, ``bare pane`` (glass door leaves too), ``glass cells``, ``bottom rail``,
    ``transom``, ``table``, ``bench``, ``shelf``, ``slab`` (a block above the floor), ``block``, ``wall``."""
    entry = world.spec["obstacles"][index]
    kind = entry["kind"]
    if kind == "glass":
        return "glass, end mullions" if entry.get("mullion_spacing") == 0 else "glass with mullions"
    if kind != "block":
        return kind
    corners = np.asarray(entry["polygon"], dtype=float)
    thin = (
        min(np.hypot(*(corners[1] - corners[0])), np.hypot(*(corners[2] - corners[1]))) < 2 * GLASS_THICKNESS
    )
    material, z_min = entry.get("material", "concrete"), entry.get("z_min", 0.0)
    if material == "glass":
        return "bare pane" if thin else "glass cells"
    if z_min > SCAN_PLANE:
        return "transom" if material == "metal" else "slab"
    if entry.get("height", 1.0) < SCAN_PLANE:
        return "bottom rail" if material == "metal" else "low block"
    return "block"
