"""Loading worlds by name or path: the built-in worlds (:data:`WORLDS_DIR`) and world files, parsed by
:mod:`uncertnav_env.world.fileformat` and checked for reachability (:mod:`uncertnav_env.world.reachability`)."""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path

from uncertnav_env.safe_io import read_yaml_file
from uncertnav_env.validate import short_repr as _short
from uncertnav_env.world.fileformat import WorldFileError, world_from_dict
from uncertnav_env.world.model import World
from uncertnav_env.world.reachability import check_reachable as _check_reachable

WORLDS_DIR = importlib.resources.files("uncertnav_env.worlds")
"""The built-in world files: the top-level ``worlds/`` folder, installed as the data package
``uncertnav_env.worlds`` (a wheel carries it; an editable install maps it to the source folder)."""


def available_worlds() -> list[str]:
    """Names of the built-in worlds (``worlds/*.yaml``)."""
    return sorted(p.name.removesuffix(".yaml") for p in WORLDS_DIR.iterdir() if p.name.endswith(".yaml"))


def load_world(name_or_path: str | os.PathLike[str], *, check_reachable: bool = True) -> World:
    """Load a built-in world by name (``"university_floor"``) or a world file by path.

    With ``check_reachable`` (the default), a robot of the default size (:class:`~uncertnav_env.robot.RobotConfig`)
    must reach the start's free space and every goal, else :class:`~uncertnav_env.world.reachability.UnreachableError`
    (a :class:`~uncertnav_env.world.fileformat.WorldFileError`) lists the places.

    Raises :class:`TypeError` for a value that is neither, :class:`FileNotFoundError` for a name that is
    neither a file nor a built-in world, and :class:`~uncertnav_env.world.fileformat.WorldFileError` for a file that cannot be read or is
    malformed (the limits :data:`~uncertnav_env.world.fileformat.MAX_SOLIDS` ...
    :data:`~uncertnav_env.world.fileformat.MAX_COORDINATE` and the reading limits of
    :mod:`uncertnav_env.safe_io` included)."""
    if not isinstance(name_or_path, str | os.PathLike):
        raise TypeError(
            f"world: expected a built-in world name, a world-file path or a World, got "
            f"{type(name_or_path).__name__} {_short(name_or_path)}"
        )
    path = Path(name_or_path)
    if path.exists():
        data = read_yaml_file(path, error=WorldFileError)
        return _reachable(world_from_dict(data, source=str(path)), check_reachable)
    builtin = WORLDS_DIR / f"{path}.yaml"
    if not builtin.is_file():
        raise FileNotFoundError(
            f"no world file {str(name_or_path)!r} and no built-in world of that name "
            f"(built-in: {', '.join(available_worlds())})"
        )
    data = read_yaml_file(builtin, error=WorldFileError)
    return _reachable(world_from_dict(data, source=str(builtin)), check_reachable)


def _reachable(world: World, check: bool) -> World:
    if check:
        _check_reachable(world)
    return world
