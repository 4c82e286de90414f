"""Occupancy mapping: the world <-> grid convention, the world rasteriser, uncertainty maps (paper section
III-C, Algorithm 1), the laser-only SLAM-style baseline, and the ROS map_server file format.

The names below load on first use, so that importing :mod:`uncertnav_env.mapping.grid` or
:mod:`uncertnav_env.mapping.ground_truth` (the reachability check of every world load) does not compile the
numba map kernels."""

from __future__ import annotations

import importlib
from typing import Any

_HOMES = {
    "GridSpec": "grid",
    "LaserOccupancyMap": "laser_map",
    "perturb_poses": "laser_map",
    "RosMap": "rosmap",
    "RosMapError": "rosmap",
    "read_ros_map": "rosmap",
    "write_ros_map": "rosmap",
    "UncertaintyMap": "uncertainty_map",
}

__all__ = [
    "GridSpec",
    "LaserOccupancyMap",
    "RosMap",
    "RosMapError",
    "UncertaintyMap",
    "perturb_poses",
    "read_ros_map",
    "write_ros_map",
]


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'uncertnav_env.mapping' has no attribute {name!r}")
    return getattr(importlib.import_module(f"uncertnav_env.mapping.{_HOMES[name]}"), name)
