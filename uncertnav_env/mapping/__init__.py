"""Occupancy mapping: the world <-> grid convention, uncertainty maps (paper section III-C, Algorithm 1), the
laser-only SLAM-style baseline, and the ROS map_server file format."""

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.laser_map import LaserOccupancyMap, perturb_poses
from uncertnav_env.mapping.rosmap import RosMap, RosMapError, read_ros_map, write_ros_map
from uncertnav_env.mapping.uncertainty_map import UncertaintyMap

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
