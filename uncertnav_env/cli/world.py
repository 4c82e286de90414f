"""``uncertnav-world``: world files from other sources; ``from-ros-map`` converts ROS map_server maps
(:func:`uncertnav_env.world.from_map.from_ros_map`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from uncertnav_env.cli.common import add_debug, reports_user_errors
from uncertnav_env.outpaths import OutputLock, check_file

PROG = "uncertnav-world"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="World files from other sources.")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("from-ros-map", help="a world from a ROS map_server map (simulate your own building)")
    c.add_argument("slam", type=Path, help="map_server YAML of the map the laser sees")
    c.add_argument("--invisible", type=Path, help="map YAML (same grid) of the obstacles the laser misses")
    c.add_argument("--invisible-material", default="glass",
                   help="glass (specular, full height) or an opaque material (a slab at 0.70-0.75 m)")  # fmt: skip
    c.add_argument("--unknown", choices=["solid", "near-free", "free"], default="solid",
                   help="unknown cells: solid (default), free, or near-free: free within --unknown-margin of "
                        "known free space, solid beyond")  # fmt: skip
    c.add_argument("--unknown-margin", type=_metres, metavar="METRES",
                   help="for --unknown near-free: how far [m] from known free space unknown cells are free "
                        "(default 0.3)")  # fmt: skip
    c.add_argument("--goals", type=Path, help="goals file (uncertnav-goals YAML); default 8 spread goals")
    c.add_argument("--name", help="world name (default: the map's file name)")
    c.add_argument("--out", type=Path, required=True, help="world file to write (YAML)")
    add_debug(c)
    return p


def _metres(text: str) -> float:
    """A distance [m] >= 0 (the ``--unknown-margin`` value)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a number of metres >= 0, got {text!r}")
    return value


@reports_user_errors(PROG)
def main(argv: list[str] | None = None) -> int:
    from uncertnav_env.world.fileformat import save_world
    from uncertnav_env.world.from_map import from_ros_map

    args = parser().parse_args(argv)
    if args.unknown_margin is not None and args.unknown != "near-free":
        raise ValueError(
            f"--unknown-margin applies to --unknown near-free only, not --unknown {args.unknown}"
        )
    with OutputLock(check_file(args.out), PROG):
        world = from_ros_map(args.slam, args.invisible, invisible_material=args.invisible_material,
                             unknown=args.unknown, unknown_margin=args.unknown_margin, goals=args.goals,
                             name=args.name)  # fmt: skip
        save_world(world, args.out)
    print(f"wrote {args.out}: {len(world.solids)} solids, {len(world.goals)} goals; "
          f"gym.make('UncertNav-v0', world={str(args.out)!r})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
