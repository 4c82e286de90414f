"""Do uncertainty maps help learned local planners as they help navfn? The table plan x policy on one task preset:
each row is the global plan the policy is given (``none``: no waypoint; otherwise the ``waypoint_map`` the waypoint
is planned on), each column a policy. The path follower (the go-to-goal heuristic turned toward the waypoint) is
evaluated here on every plan; the PPO columns come from ``uncertnav-rl report`` files (5 seeds each: the IQM and its
stratified-bootstrap 95% interval; a single run: its value), placed in the row of the plan their runs were trained with. Every cell is
evaluated on the same seeded tasks.

    python benchmarks/rl_plan_table.py --env UncertNavRoomTask-v0 --report reports/room_plan/report.json \\
        [--plans none laser slam laplace+] [--episodes 200] [--seed 50000] [--out benchmarks/results/rl/plan_table/room]

writes ``OUT/table.json`` and ``OUT/table.md``: success, collisions (all and by material) and SPL per cell.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.evaluation import evaluate
from uncertnav_env.provenance import provenance

PLANS = ("none", "laser", "slam", "laplace+")
"""Default rows: no plan, the laser's view, the SLAM map and the Ours-Laplace H+ map of the benchmark's survey."""
LOOKAHEAD = 0.5
"""Waypoint lookahead [m] of the path follower's plan (the guided floor preset's)."""
FILES = ("table.json", "table.md")
ALGOS = {"ppo": "PPO", "rllib-ppo": "RLlib PPO", "recurrent-ppo": "RecurrentPPO", "sac": "SAC"}
"""Column names of the trainers' algorithms."""


def plan_of(env_kwargs: dict[str, Any]) -> str:
    """The row of a policy trained with these env options: ``none`` without a waypoint channel."""
    return "none" if env_kwargs.get("waypoint") is None else str(env_kwargs.get("waypoint_map", "laser"))


def follower_cell(env_id: str, plan: str, episodes: int, seed: int) -> dict[str, Any]:
    """The path follower on ``plan``: rates over the tasks, with Wilson intervals."""
    kwargs = {} if plan == "none" else {"waypoint": LOOKAHEAD, "waypoint_map": plan}
    summary = evaluate("go_to_goal", env_id, env_kwargs=kwargs, episodes=episodes, seed=seed).summary()
    return {
        "policy": "path follower",
        "plan": plan,
        "seeds": None,
        "success": [summary["success"]["rate"], *summary["success"]["ci95"]],
        "collision": [summary["collision"]["rate"], *summary["collision"]["ci95"]],
        "collision_by_material": {m: v["rate"] for m, v in summary["collision_by_material"].items()},
        "spl": [summary["spl"]["mean"], *summary["spl"]["ci95"]],
    }


def report_cells(path: Path, env_id: str, episodes: int, seed: int) -> list[dict[str, Any]]:
    """The PPO cells of one ``uncertnav-rl report`` file: each group's IQM over its seeds. A group evaluated on
    other tasks than the table's is a ValueError naming the file."""
    data = json.loads(path.read_text())
    cells = []
    for group in data["groups"]:
        tasks = group["tasks"]
        if [(t["env_id"], t["episodes"], t["seed"]) for t in tasks] != [(env_id, episodes, seed)]:
            raise ValueError(
                f"{path}: group {group['label']!r} was evaluated on {tasks}, not on {episodes} tasks of "
                f"{env_id} from seed {seed} (rerun uncertnav-rl report with --episodes {episodes} --seed {seed})"
            )
        metrics = group["policy"]["metrics"]
        kwargs = group["config"].get("env_kwargs") or {}
        cells.append({
            "policy": f"{ALGOS.get(group['config'].get('algo'), 'PPO')} {kwargs.get('uncertainty') or 'laser'}",
            "plan": plan_of(kwargs),
            "label": group["label"],
            "seeds": [run["seed"] for run in group["policy"]["runs"]],
            "per_seed_success": metrics["success"]["per_run"],
            "success": [metrics["success"]["iqm"], *metrics["success"]["ci95"]],
            "collision": [metrics["collision"]["iqm"], *metrics["collision"]["ci95"]],
            "collision_by_material": {
                k.removeprefix("collision/"): v["iqm"] for k, v in metrics.items() if k.startswith("collision/")
            },
            "spl": [metrics["spl"]["iqm"], *metrics["spl"]["ci95"]],
            "report": str(path),
        })  # fmt: skip
    return cells


def markdown(record: dict[str, Any]) -> str:
    """The table: one row per plan, one column per policy, ``success / collisions / SPL`` in each cell."""
    policies = list(dict.fromkeys(c["policy"] for c in record["cells"]))
    by = {(c["plan"], c["policy"]): c for c in record["cells"]}
    lines = [
        f"Plan x policy on {record['env_id']}: {record['episodes']} tasks from seed {record['seed']}. Cells: "
        "success [95% CI], collisions, SPL; PPO cells: the IQM over the seeds listed, with stratified-bootstrap "
        "intervals; path follower: one deterministic run, Wilson intervals.",
        "",
        "| plan | " + " | ".join(policies) + " |",
        "|---|" + "---:|" * len(policies),
    ]
    for plan in record["plans"]:
        row = []
        for policy in policies:
            c = by.get((plan, policy))
            if c is None:
                row.append("-")
                continue
            s, lo, hi = c["success"]
            materials = ", ".join(f"{m} {v:.1%}" for m, v in sorted(c["collision_by_material"].items()) if v)
            n = len(c["seeds"] or ())
            seeds = f" ({n} seed{'s' if n > 1 else ''})" if n else ""
            row.append(
                f"{s:.1%} [{lo:.1%}-{hi:.1%}] / {c['collision'][0]:.1%}"
                f"{' (' + materials + ')' if materials else ''} / {c['spl'][0]:.3f}{seeds}"
            )
        lines.append(f"| {plan} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--env", default="UncertNavRoomTask-v0", help="registered task preset")
    parser.add_argument("--plans", nargs="+", default=list(PLANS), help="rows: none or a waypoint_map value")
    parser.add_argument("--report", type=Path, action="append", default=[], help="uncertnav-rl report.json")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=50_000)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/rl/plan_table/room"))
    args = parser.parse_args()
    with locked_out(parser, args.out, FILES, "plan table files"):
        cells = []
        for path in args.report:
            try:
                cells += report_cells(path, args.env, args.episodes, args.seed)
            except (OSError, ValueError, KeyError) as exc:
                parser.error(f"--report {path}: {exc}")
        plans = list(dict.fromkeys([*args.plans, *(c["plan"] for c in cells)]))
        for plan in plans:
            cells.append(follower_cell(args.env, plan, args.episodes, args.seed))
            print(f"path follower on {plan}: success {cells[-1]['success'][0]:.1%}")
        record = {
            "env_id": args.env,
            "episodes": args.episodes,
            "seed": args.seed,
            "lookahead": LOOKAHEAD,
            "plans": plans,
            "cells": cells,
            "provenance": provenance(),
        }
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out / "table.json", json.dumps(record, indent=1) + "\n")
        atomic_write_text(args.out / "table.md", markdown(record))
        print(markdown(record))


if __name__ == "__main__":
    main()
