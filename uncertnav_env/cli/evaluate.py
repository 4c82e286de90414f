"""``uncertnav-evaluate`` (or ``python -m uncertnav_env.cli.evaluate``): seeded evaluation of a baseline policy
(:func:`uncertnav_env.evaluation.evaluate`), e.g. ``uncertnav-evaluate --policy go_to_goal --env
UncertNavTeaching-v0 --episodes 50 --out g2g``. Trained models: ``uncertnav-rl eval``."""

from __future__ import annotations

import argparse
import sys

from uncertnav_env.cli.evaluation_options import (
    add_env_arguments,
    add_evaluation_arguments,
    evaluation_output,
    parse_env_kwargs,
    report,
)
from uncertnav_env.evaluation import evaluate


def _parser() -> argparse.ArgumentParser:
    from uncertnav_env.baselines import BASELINES

    p = argparse.ArgumentParser(
        prog="uncertnav-evaluate",
        description="Seeded evaluation of a baseline policy: success, collisions by material/part, SPL, cost, "
        "length, Wilson 95%% intervals (trained models: uncertnav-rl eval).",
    )
    p.add_argument("--policy", default="go_to_goal", choices=sorted(BASELINES), help="baseline policy")
    add_env_arguments(p)
    add_evaluation_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    try:
        with evaluation_output(args.out, "uncertnav-evaluate") as out:
            result = evaluate(
                args.policy,
                args.env,
                world=args.world,
                env_kwargs=parse_env_kwargs(args.env_kwarg),
                episodes=args.episodes,
                seed=args.seed,
                deterministic=not args.stochastic,
                progress=sys.stderr.isatty(),
            )
            report(result, out)
    except (ValueError, OSError) as exc:
        p.error(str(exc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
