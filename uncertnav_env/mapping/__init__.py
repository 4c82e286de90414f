"""Occupancy mapping: the world <-> grid convention, uncertainty maps (paper section III-C, Algorithm 1), the
laser-only SLAM-style baseline, and the ROS map_server file format.

The names below load on first use, so that importing :mod:`uncertnav_env.mapping.grid` (the reachability check
of every world load rasterises onto it) does not compile the numba map kernels."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    grid="GridSpec",
    laser_map="LaserOccupancyMap perturb_poses",
    rosmap="RosMap RosMapError read_ros_map write_ros_map",
    uncertainty_map="UncertaintyMap",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
