"""Why the RL baselines fail where they fail: success on held-out tasks whose shortest path is about the
straight line ("direct") against tasks that need a detour (through a door, around a wall), from the per-episode
files ``benchmarks/rl_baselines.py`` writes (shortest path: the ground-truth planner's, straight line: start to
goal).

    python benchmarks/rl_detours.py [--runs benchmarks/results/rl/runs] [--ratio 1.3]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections import defaultdict
from pathlib import Path

from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.stats import wilson_interval


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=Path, default=Path("benchmarks/results/rl/runs"))
    p.add_argument(
        "--ratio", type=float, default=1.3, help="shortest path / straight line above which: detour"
    )
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/rl/detours.json"))
    args = p.parse_args()
    with locked_out(p, args.out):
        counts: dict[str, dict[str, list[int]]] = defaultdict(lambda: {"direct": [0, 0], "detour": [0, 0]})
        for run in sorted(args.runs.iterdir()):
            config = run.name.rsplit("_seed", 1)[0]
            for path in sorted((run / "held_out").glob("*_episodes.csv")):
                for row in csv.DictReader(path.open()):
                    start = [float(v) for v in row["start"].split()[:2]]
                    goal = [float(v) for v in row["goal"].split()]
                    straight = math.dist(start, goal)
                    kind = "detour" if float(row["shortest_path"]) > args.ratio * straight else "direct"
                    counts[config][kind][0] += row["success"] == "True"
                    counts[config][kind][1] += 1
        out = {}
        for config, by_kind in counts.items():
            out[config] = {}
            for kind, (k, n) in by_kind.items():
                out[config][kind] = {"episodes": n, "success": k / n if n else None,
                                     "ci95": list(wilson_interval(k, n)) if n else None}  # fmt: skip
                print(f"{config:>12} {kind:>6}: {k:>4}/{n:<4} success {k / max(n, 1):.1%}")
        atomic_write_text(args.out, json.dumps({"ratio": args.ratio, "configs": out}, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
