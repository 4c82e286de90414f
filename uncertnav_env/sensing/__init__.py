"""What the robot senses: 2D ray casting against the world's segments (:mod:`.raycast`, numba kernels) and the
single-height lidar built on it (:mod:`.lidar`). Names load on first use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    lidar="Lidar LidarBatch LidarConfig",
    raycast="cast_scan build_segment_grid",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
