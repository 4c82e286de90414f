"""Policy or channels? Evaluate trained PPO runs with the uncertainty channels of other weights (beyond the paper).

Each run in ``--runs`` is evaluated on the same seeded tasks once per weights folder in ``--weights`` (``shipped``:
the package's weights), its env otherwise as trained. A policy that keeps its success with another estimator's
channels did not owe it to its own; a policy that stays low with the channels another policy succeeds with was
held back by its training, not by what the channels show. Writes one JSON file: success, collision and SPL per
run and weights folder.

The archived result (benchmarks/results/archive/5578c85/rl/channel_swap_hplus_q0.240_first_second.json) was
made with ``shipped`` the second 0.240-quantile H+, since replaced, and with the runs' checkpoints, which are
not committed (retrain the runs first). With both earlier H+ restored from git:

    A=benchmarks/results/archive; mkdir -p /tmp/second_hplus /tmp/quantile_hplus
    git show a202afa:uncertnav_env/models/weights/laplace+.pt > /tmp/second_hplus/laplace+.pt
    git show 4fa706a:uncertnav_env/models/weights/laplace+.pt > /tmp/quantile_hplus/laplace+.pt
    python benchmarks/rl_channel_swap.py --weights /tmp/second_hplus /tmp/quantile_hplus --runs \\
        $A/5578c85/rl/room_15min_hplus_q0.240_first/runs/laplace_plus_seed0 \\
        $A/aca2c45/rl/room_15min_hplus_q0.240_second/runs/laplace_plus_seed0 \\
        --out /tmp/channel_swap.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from _out import locked_out

SHIPPED = "shipped"


def evaluate_with(run: Path, weights: str, world: str, episodes: int, seed: int) -> dict:
    """The run's policy on ``episodes`` tasks of ``world`` with the channels of ``weights``."""
    from uncertnav_env.rl.config import TrainConfig
    from uncertnav_env.rl.run_evaluation import evaluate_run

    config = TrainConfig.from_dict(json.loads((run / "config.json").read_text()))
    kwargs = dict(config.env_kwargs)
    if "uncertainty" not in kwargs:
        raise SystemExit(f"{run}: trained without uncertainty channels, nothing to swap")
    if weights != SHIPPED:
        kwargs["weights"] = weights
    summary = evaluate_run(run, world=world, env_kwargs=kwargs, episodes=episodes, seed=seed).summary()
    return {
        "success": summary["success"],
        "collision": summary["collision"],
        "spl_mean": summary["spl"]["mean"],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--runs", type=Path, nargs="+", required=True, help="run folders of uncertnav-rl / rl_baselines"
    )
    p.add_argument(
        "--weights", nargs="+", default=[SHIPPED], help=f"weights folders ('{SHIPPED}': the package's)"
    )
    p.add_argument("--world", default="teaching_room")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=50_000, help="evaluation seed (rl_baselines' held-out seed)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/rl/channel_swap.json"))
    args = p.parse_args()
    for w in args.weights:
        if w != SHIPPED and not Path(w).is_dir():
            p.error(f"--weights: {w!r} is not a folder")
    with locked_out(p, args.out):
        t0 = time.perf_counter()
        rows = []
        for run in args.runs:
            for w in args.weights:
                r = evaluate_with(run, w, args.world, args.episodes, args.seed)
                rows.append({"run": str(run), "weights": w, **r})
                print(
                    f"{run}  weights {w}: success {r['success']['rate']:.1%}, collision {r['collision']['rate']:.1%}"
                )
        from uncertnav_env.atomic import atomic_write_text

        out = {
            "benchmark": "rl_channel_swap",
            "world": args.world,
            "episodes": args.episodes,
            "seed": args.seed,
            "rows": rows,
            "wall_s": time.perf_counter() - t0,
        }
        atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
