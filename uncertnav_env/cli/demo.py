"""``uncertnav-demo``: a seeded demo rollout with a rendered picture (:func:`uncertnav_env.envs.rollout.demo`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uncertnav_env.cli.common import add_debug, reports_user_errors
from uncertnav_env.outpaths import OutputLock, check_file

PROG = "uncertnav-demo"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Seeded demo rollout with a rendered picture.")
    p.add_argument("--world", default="university_floor")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/demo.png"))
    p.add_argument("--controller", choices=["expert", "reactive"], default="expert",
                   help="expert: plans on the true map; reactive: steers by the lidar alone")  # fmt: skip
    add_debug(p)
    return p


@reports_user_errors(PROG)
def main(argv: list[str] | None = None) -> int:
    from uncertnav_env.envs.rollout import demo

    p = parser()
    args = p.parse_args(argv)
    with OutputLock(check_file(args.out, default=args.out == p.get_default("out")), PROG):
        demo(world=args.world, episodes=args.episodes, seed=args.seed, out_png=args.out,
             controller=args.controller)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
