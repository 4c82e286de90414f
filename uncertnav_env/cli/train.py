"""``uncertnav-train``: train one network (H, U or an H+ version) from scratch on the recorded datasets
(:func:`uncertnav_env.estimator_training.fit.train_model`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uncertnav_env.cli.common import add_debug, reports_user_errors
from uncertnav_env.models.registry import ESTIMATOR_NAMES
from uncertnav_env.outpaths import OutputLock, check_file

PROG = "uncertnav-train"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Train one network from scratch.")
    p.add_argument("model", choices=ESTIMATOR_NAMES)
    p.add_argument("--data", type=Path, default=Path("data"))
    p.add_argument("--out", type=Path, help="weights file (default: weights/MODEL.pt)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--epochs", type=int)
    p.add_argument("--threads", type=int, help="torch threads (default: the model's setting, 2 = both cores)")
    add_debug(p)
    return p


@reports_user_errors(PROG)
def main(argv: list[str] | None = None) -> int:
    from uncertnav_env.estimator_training import fit as training

    args = parser().parse_args(argv)
    out = check_file(args.out or Path("weights") / f"{args.model}.pt", default=args.out is None)
    with OutputLock(out, PROG):
        training.train_model(
            args.model, args.data, out, seed=args.seed, epochs=args.epochs or None, threads=args.threads
        )
    print(f"wrote {out}; use it with `uncertnav-benchmark --weights {out.parent}`")
    return 0


if __name__ == "__main__":
    sys.exit(main())
