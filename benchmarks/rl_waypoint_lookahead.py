"""How far ahead should the guided preset's waypoint lie? The go-to-goal heuristic turned toward the waypoint (a
pure path follower of the global plan) on ``UncertNavFloorGuidedTask-v0``, for each lookahead and each map the
plan is made on (``laser``: the floor as the lidar sees it; ``true``: every solid), on the same seeded tasks.

    python benchmarks/rl_waypoint_lookahead.py [--episodes 100] [--out benchmarks/results/rl/waypoint_lookahead.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.evaluation import evaluate

ENV_ID = "UncertNavFloorGuidedTask-v0"
LOOKAHEADS = (0.5, 1.0, 1.5, 2.0)
MAPS = ("laser", "true")
EVAL_SEED = 50_000  # the seed of benchmarks/rl_baselines.py: the same tasks as its evaluations


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/rl/waypoint_lookahead.json"))
    args = parser.parse_args()
    with locked_out(parser, args.out):
        rows = []
        for waypoint_map in MAPS:
            for lookahead in LOOKAHEADS:
                kwargs = {"waypoint": lookahead, "waypoint_map": waypoint_map}
                result = evaluate(
                    "go_to_goal", ENV_ID, env_kwargs=kwargs, episodes=args.episodes, seed=EVAL_SEED
                )
                summary = result.summary()
                rows.append({"waypoint_map": waypoint_map, "waypoint": lookahead, **summary})
                materials = {k: v["count"] for k, v in summary["collision_by_material"].items()}
                print(
                    f"{waypoint_map:5s} {lookahead:.1f} m: success {summary['success']['rate']:.1%}, "
                    f"collisions {materials}"
                )
        record = {
            "env_id": ENV_ID,
            "policy": "go_to_goal",
            "episodes": args.episodes,
            "seed": EVAL_SEED,
            "rows": rows,
        }
        atomic_write_text(args.out, json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
