"""Ablation: is it the uncertainty network U or the measurement model Q that decides the collision counts?

Runs the collision benchmark (paper metric, no driving) with the Gaussian and Laplace U networks each combined
with its own spline Q and with the other one, the scale converted so that the standard deviation is kept
(Laplace b = sigma / sqrt 2), plus the Laplace map with u-hat widened by 1.5. Same mapping run, same trips.

    python benchmarks/measurement_model_ablation.py [--world university_floor] [--seed 0] [--trips 400]
        [--out benchmarks/results/ablation]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from _out import check_out

from uncertnav_env.collision import PAPER_METHODS, BenchmarkConfig, MapMethod, run_benchmark
from uncertnav_env.collision.outdir import RESULT_ENTRIES, RESULTS

SQRT2 = math.sqrt(2.0)
METHODS = (
    PAPER_METHODS[0],
    MapMethod("gaussian", "U Gaussian", "Q Gaussian", "gaussian", spline="gaussian"),
    MapMethod("laplace", "U Laplace", "Q Laplace", "laplace", spline="laplace"),
    MapMethod(
        "laplace_u_gaussian_q",
        "U Laplace",
        "Q Gaussian, sigma = sqrt2 b",
        "laplace",
        "gaussian",
        scale_factor=SQRT2,
    ),  # fmt: skip
    MapMethod(
        "gaussian_u_laplace_q",
        "U Gaussian",
        "Q Laplace, b = sigma / sqrt2",
        "gaussian",
        "laplace",
        scale_factor=1 / SQRT2,
    ),  # fmt: skip
    MapMethod("laplace_wide", "U Laplace", "Q Laplace, u-hat x 1.5", "laplace", "laplace", scale_factor=1.5),
)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--world", default="university_floor")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trips", type=int, default=400)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/ablation"))
    args = p.parse_args()
    check_out(p, args.out, RESULT_ENTRIES, RESULTS)  # now, not after the mapping run; run_benchmark locks it
    config = BenchmarkConfig(
        world=args.world, trips=args.trips, seeds=(args.seed,), drive=False, methods=METHODS
    )
    rows, _ = run_benchmark(config, args.out)
    summary = {r["key"]: {"u": r["map"], "q": r["model"], "collisions": r["collisions"]} for r in rows}
    print(
        json.dumps(
            {"benchmark": "measurement_model_ablation", "world": args.world, "rows": summary}, indent=2
        )
    )


if __name__ == "__main__":
    main()
