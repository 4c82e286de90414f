"""The world: its model (:mod:`.model`), the world file (:mod:`.fileformat`), loading worlds by name or path
(:mod:`.loader`), reachability of the robot's disc (:mod:`.reachability`), rasterising solids onto grids
(:mod:`.raster`), worlds from ROS maps (:mod:`.from_map`) and generated office floors (:mod:`.generate`). Names load
on first use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    model="World Solid Goal Material MATERIALS solid_footprints solid_bounds",
    fileformat="WorldFileError load_goals save_world world_from_dict",
    loader="load_world available_worlds WORLDS_DIR",
    reachability="Reachability reachability check_reachable UnreachableError without_unreachable_goals",
    raster="rasterize_solids",
    from_map="from_ros_map synthetic_slam_maps",
    generate="OfficeGenConfig DIVERSE_OFFICE generate_office",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
