"""``uncertnav-collect``: record the training and validation sets of the networks
(:func:`uncertnav_env.estimator_training.collect.collect_datasets`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uncertnav_env.cli.common import add_debug, reports_user_errors
from uncertnav_env.outpaths import OutputLock, check_folder

PROG = "uncertnav-collect"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Record the training and validation sets.")
    p.add_argument("--out", type=Path, default=Path("data"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--floors", choices=("diverse", "varied"), default="diverse",
                   help="generated training floors: the shipped networks' (diverse), or the same beyond the axes "
                        "(varied: turned, leaning walls, bare and cell glass, cell walls, a quarter converted)")  # fmt: skip
    add_debug(p)
    return p


@reports_user_errors(PROG)
def main(argv: list[str] | None = None) -> int:
    from uncertnav_env.estimator_training import collect as data

    p = parser()
    args = p.parse_args(argv)
    files = {f"{split}.npz" for split in ("train", *data.VALIDATION_FLOORS)}
    check_folder(args.out, files, "datasets", default=args.out == p.get_default("out"))
    with OutputLock(args.out, PROG):
        data.collect_datasets(args.out, seed=args.seed, floors=args.floors)
    return 0


if __name__ == "__main__":
    sys.exit(main())
