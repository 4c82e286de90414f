"""Global planning as in the paper's ``move_base`` setup (section IV-B, docs/design.md section 5): a layered costmap
with ROS ``costmap_2d`` semantics, a navfn-like potential-field planner, and a pure-pursuit path follower."""

from uncertnav_env.planning.costmap import CostmapParams, build_costmap
from uncertnav_env.planning.follower import FollowerConfig, PathFollower
from uncertnav_env.planning.navfn import NavfnPlanner, extract_path, plan, potential

__all__ = [
    "CostmapParams",
    "FollowerConfig",
    "NavfnPlanner",
    "PathFollower",
    "build_costmap",
    "extract_path",
    "plan",
    "potential",
]
