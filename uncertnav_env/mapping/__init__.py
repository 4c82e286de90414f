"""Occupancy mapping: the world <-> grid convention, uncertainty maps (paper section III-C, Algorithm 1), the
laser-only SLAM-style baseline, and the ROS map_server file format."""

from uncertnav_env.mapping.grid import GridSpec

__all__ = ["GridSpec"]
