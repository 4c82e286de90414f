"""The robot's own maps, built scan by scan during an episode, and their layered costmap: what the env's
``waypoint_map="online:<estimator>"`` plans on, for floors without a mapping run.

The maps are the collision benchmark's (:func:`~.mapping_run.build_method_maps`), made incrementally over a
window of the floor instead of from a recorded mapping run: the laser occupancy grid of the robot's laser x
(:class:`~uncertnav_env.mapping.laser_map.LaserOccupancyMap`) and the uncertainty map of Algorithm 1 from the
estimator's y-hat and u-hat (:class:`~uncertnav_env.mapping.uncertainty_map.UncertaintyMap`, the method's spline,
``alpha`` of :class:`~.mapping_run.SurveyConfig`), each scan added by the mapping module's kernels as it comes.
:meth:`OnlineMap.costs` stacks them as the benchmark does (:func:`~.mapping_run.layered_costs`: the trinary SLAM
image, the scale-mode uncertainty image by maximum, inflation).

Two differences from the benchmark's maps: the laser layer reads the observation's ``n_beams`` bins (the
minimum of their native beams, a little nearer at a bin's edge) where the benchmark's SLAM map reads every
native beam; and the maps cover a window that grows on demand (:meth:`OnlineMap.resize`): a beam's cells
outside the window at the time of its scan are not kept.
"""

from __future__ import annotations

import numpy as np

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.laser_map import LaserOccupancyMap
from uncertnav_env.mapping.uncertainty_map import UncertaintyMap
from uncertnav_env.survey.mapping_run import SurveyConfig, layered_costs, slam_encoding, uncertainty_encoding
from uncertnav_env.survey.methods import MapMethod


class OnlineMap:
    """The laser and uncertainty layers of one robot over a window ``grid`` (module docstring).

    Args:
        method: the map method (an estimator that gives u-hat; its spline and ``scale_factor`` are used).
        beam_angles: ``(N,)`` [rad] of the scans' beams, relative to the heading.
        max_range: the lidar's range [m].
        config: the benchmark's settings (``alpha``, the thresholds of both images, the costmap); default
            :class:`~.mapping_run.SurveyConfig`.
    """

    def __init__(
        self, method: MapMethod, beam_angles: np.ndarray, max_range: float, config: SurveyConfig | None = None
    ):
        if method.estimator is None or method.fixed_scale is not None:
            raise ValueError(f"OnlineMap: map method {method.key!r} has no estimator giving u-hat")
        self.method = method
        self.config = SurveyConfig() if config is None else config
        self.beam_angles = np.ascontiguousarray(beam_angles, dtype=np.float64)
        self.max_range = float(max_range)
        self.laser = LaserOccupancyMap(GridSpec(resolution=self.config.resolution))
        """The laser (SLAM-like) occupancy layer."""
        self.uncertainty = self._uncertainty_map(self.laser.grid)
        """The uncertainty layer (Algorithm 1)."""

    @property
    def grid(self) -> GridSpec:
        """The window both layers cover."""
        return self.laser.grid

    def _uncertainty_map(self, grid: GridSpec) -> UncertaintyMap:
        return UncertaintyMap(grid, alpha=self.config.alpha, model=self.method.spline)

    def reset(self, grid: GridSpec) -> None:
        """Forget every scan; both layers unknown over ``grid``."""
        self.laser = LaserOccupancyMap(grid)
        self.uncertainty = self._uncertainty_map(grid)

    def resize(self, grid: GridSpec) -> None:
        """Move both layers onto ``grid`` (the same resolution, cells aligned with the current window's), keeping
        every cell the two windows share; the other cells are unknown."""
        old = self.grid
        if grid.resolution != old.resolution:
            raise ValueError(f"OnlineMap.resize: resolution {grid.resolution} != the map's {old.resolution}")
        shift = np.rint((np.array(old.origin) - np.array(grid.origin)) / old.resolution).astype(int)[::-1]
        lo = np.maximum(shift, 0)
        hi = np.minimum(shift + np.array(old.shape), np.array(grid.shape))
        laser, uncertainty = LaserOccupancyMap(grid), self._uncertainty_map(grid)
        if (hi > lo).all():
            new_cells = (slice(lo[0], hi[0]), slice(lo[1], hi[1]))
            old_cells = (slice(lo[0] - shift[0], hi[0] - shift[0]), slice(lo[1] - shift[1], hi[1] - shift[1]))
            laser.log_odds[new_cells] = self.laser.log_odds[old_cells]
            laser.observations[new_cells] = self.laser.observations[old_cells]
            uncertainty.log_odds[new_cells] = self.uncertainty.log_odds[old_cells]
        self.laser, self.uncertainty = laser, uncertainty

    def integrate(self, pose: np.ndarray, x: np.ndarray, y_hat: np.ndarray, u_hat: np.ndarray) -> None:
        """Add one scan taken at ``pose`` (x [m], y [m], yaw [rad]): the laser ranges ``x`` (N,) [m] to the laser
        layer, the estimator's ``y_hat`` (N,) [m] and ``u_hat`` (N,) [m] (> 0) to the uncertainty layer."""
        self.laser.integrate(pose, self.beam_angles, x, self.max_range)
        u = u_hat * self.method.scale_factor  # as the benchmark's method_map scales it
        self.uncertainty.integrate(pose, self.beam_angles, y_hat, u, self.max_range)

    def costs(self) -> np.ndarray:
        """The layered costmap of the maps as they are now, uint8 ``(rows, cols)`` on :attr:`grid`, as the
        benchmark plans on its maps (:func:`~.mapping_run.layered_costs`). Cells no scan reached are unknown in
        the laser layer and P(occupied) = 0.5 in the uncertainty layer, which the layers' maximum keeps: they
        cost 165 of 254 (passable)."""
        config = self.config
        slam = slam_encoding(self.laser, config)
        return layered_costs(slam, uncertainty_encoding(self.uncertainty, config), config.costmap)
