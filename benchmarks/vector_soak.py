"""Soak test of the native vector env: a million robot-steps of laser-only robots that keep colliding, checked for
flat memory, finite observations and rewards, and robots that never sink into a solid.

Robots drive forward-biased random commands, each held for ``--hold`` steps, with ``collision="continue"`` in the
teaching room (by default): they press against walls, glass panes and table legs for many steps at a time and
slide along them; episodes end at the goal or the time limit and the robot is reset (gymnasium's next-step
autoreset). At ``--checkpoints`` points over the run it records the resident memory (RSS), and for the steps
since the previous checkpoint the deepest penetration of any robot's disc into any solid it can hit (measured
on the world's polygons with shapely: the robot radius minus the centre's distance to the footprint, plus that
distance when the centre is inside), the count of non-finite observation and reward values, and the fraction of
robot-steps in contact, with the step, robot, pose and solid of the deepest penetration. Checks (exit status 1 and ``check failed: ...`` on stderr when one fails): RSS after the
warm-up stays within ``MEMORY_BAND_MB`` of its first sample after the warm-up, no penetration beyond
``MAX_PENETRATION_M``, no non-finite value. Seeded; writes JSON (``--out``, atomically) with the machine's load
average at the start and the end (the wall times depend on what else runs).

    nice python benchmarks/vector_soak.py [--steps 1e6] [--robots 64] [--out benchmarks/results/vector_soak.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import shapely
from _out import locked_out

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.provenance import provenance
from uncertnav_env.world.model import World, solid_footprints

ENV_ID = "UncertNavTeaching-v0"
MEMORY_BAND_MB = 10.0
"""Allowed RSS change [MB] after the warm-up, either way, from the first sample after it."""
MAX_PENETRATION_M = 0.005
"""Deepest allowed overlap [m] of a robot's disc with a solid (the physics rests at 1 mm)."""


def rss_mb() -> float:
    """This process's resident memory [MB] (Linux ``/proc/self/statm``; elsewhere psutil)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        import psutil

        return psutil.Process().memory_info().rss / 2**20


class Penetration:
    """Depth [m] by which robot discs of ``radius`` [m] overlap the solids of ``world`` a robot of ``height`` [m]
    can hit: per robot, the largest ``radius - d`` over the solids within ``radius`` of its centre, where ``d`` is
    the centre's distance to the solid's outline, negated when the centre lies inside the solid (0: touches
    nothing)."""

    def __init__(self, world: World, radius: float, height: float):
        self.radius = radius
        self.solids = world.collidable_solids(height)
        self.footprints = solid_footprints(self.solids)
        self.outlines = shapely.boundary(self.footprints)
        self.tree = shapely.STRtree(self.footprints)

    def __call__(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Overlap depths ``(N,)`` [m] of robots centred at ``xy`` ``(N, 2)`` [m], and the index into
        :attr:`solids` of each one's deepest overlap ``(N,)`` (-1: none)."""
        points = shapely.points(xy)
        robot, solid = self.tree.query(points, predicate="dwithin", distance=self.radius)
        d = shapely.distance(points[robot], self.outlines[solid])
        inside = shapely.contains(self.footprints[solid], points[robot])
        pair_depth = self.radius - np.where(inside, -d, d)
        depth, deepest = np.zeros(len(xy)), np.full(len(xy), -1)
        order = np.argsort(pair_depth, kind="stable")  # deepest last: it wins the assignment
        depth[robot[order]], deepest[robot[order]] = pair_depth[order], solid[order]
        return np.maximum(depth, 0.0), deepest

    def describe(self, k: int) -> str:
        """``"obstacles[i] (part)"`` of solid ``k``."""
        return f"obstacles[{self.solids[k].obstacle}] ({self.solids[k].part})"


def soak(args: argparse.Namespace) -> dict:
    """Run the soak (module docstring); the JSON-ready record."""
    n = args.robots
    venv = gym.make_vec(args.env_id, n, vectorization_mode="vector_entry_point", collision="continue")
    first = venv.unwrapped.envs[0]
    penetration = Penetration(first.world, first.robot_config.radius, first.robot_config.height)
    rng = np.random.default_rng(args.seed)
    load_start = os.getloadavg()
    t0 = time.perf_counter()
    obs, infos = venv.reset(seed=args.seed)
    steps_per_checkpoint = -(-args.steps // (n * args.checkpoints))  # at least --steps robot-steps in all
    total = steps_per_checkpoint * args.checkpoints
    warmup = round(args.checkpoints * args.warmup)
    checkpoints = []
    window = _new_window()
    actions = np.zeros((n, 2), np.float32)
    for step in range(1, total + 1):
        if step % args.hold == 1 or args.hold == 1:
            actions[:, 0] = rng.uniform(0.2, 1.0, n)  # forward-biased: the robots run into things
            actions[:, 1] = rng.uniform(-1.0, 1.0, n)
        obs, rewards, terminated, truncated, infos = venv.step(actions)
        window["nan"] += sum(int(np.count_nonzero(~np.isfinite(v))) for v in obs.values())
        window["nan"] += int(np.count_nonzero(~np.isfinite(rewards)))
        depth, deepest = penetration(infos["pose"][:, :2])
        i = int(np.argmax(depth))
        if depth[i] > window["penetration"]:
            window["penetration"] = float(depth[i])
            window["deepest"] = {"step": step, "robot": i, "pose": [round(v, 4) for v in infos["pose"][i].tolist()],
                                 "solid": penetration.describe(int(deepest[i]))}  # fmt: skip
        window["contacts"] += int(np.count_nonzero(infos["collision"]))
        window["episodes"] += int(np.count_nonzero(terminated | truncated))
        if step % steps_per_checkpoint == 0:
            checkpoints.append({
                "robot_steps": step * n,
                "wall_s": round(time.perf_counter() - t0, 2),
                "rss_mb": round(rss_mb(), 2),
                "max_penetration_mm": round(1e3 * window["penetration"], 3),
                "deepest": window["deepest"],
                "nan_count": window["nan"],
                "contact_fraction": round(window["contacts"] / (steps_per_checkpoint * n), 4),
                "episodes_ended": window["episodes"],
            })  # fmt: skip
            window = _new_window()
            if args.verbose:
                print(json.dumps(checkpoints[-1]), flush=True)
    venv.close()
    wall = time.perf_counter() - t0
    after = [c["rss_mb"] for c in checkpoints[warmup:]] or [checkpoints[-1]["rss_mb"]]
    drift = max(abs(r - after[0]) for r in after)
    summary = {
        "robot_steps": total * n,
        "wall_s": round(wall, 1),
        "robot_steps_per_s": round(total * n / wall, 1),
        "rss_after_warmup_mb": {"first": after[0], "min": min(after), "max": max(after), "largest_change": round(drift, 2)},
        "max_penetration_mm": max(c["max_penetration_mm"] for c in checkpoints),
        "deepest": max(checkpoints, key=lambda c: c["max_penetration_mm"])["deepest"],
        "nan_count": sum(c["nan_count"] for c in checkpoints),
        "contact_fraction": round(sum(c["contact_fraction"] for c in checkpoints) / len(checkpoints), 4),
        "episodes_ended": sum(c["episodes_ended"] for c in checkpoints),
    }  # fmt: skip
    checks = {
        "memory_flat": drift <= MEMORY_BAND_MB,
        "no_penetration_beyond_limit": summary["max_penetration_mm"] <= 1e3 * MAX_PENETRATION_M,
        "no_nan": summary["nan_count"] == 0,
    }
    return {
        "benchmark": "vector_soak",
        "env_id": args.env_id,
        "env_kwargs": {"collision": "continue", "uncertainty": None},
        "robots": n,
        "seed": args.seed,
        "hold_steps": args.hold,
        "warmup_checkpoints": warmup,
        "limits": {"memory_band_mb": MEMORY_BAND_MB, "max_penetration_mm": 1e3 * MAX_PENETRATION_M},
        "machine": {
            "python": platform.python_version(),
            "processor": platform.machine(),
            "cpus": os.cpu_count(),
            "load_average_start": [round(x, 2) for x in load_start],
            "load_average_end": [round(x, 2) for x in os.getloadavg()],
        },
        "provenance": provenance(),
        "summary": summary,
        "checks": checks,
        "checkpoints": checkpoints,
    }


def _new_window() -> dict:
    """The per-checkpoint tallies: deepest penetration [m] (and where), non-finite values, contacts, episodes."""
    return {"penetration": 0.0, "deepest": None, "nan": 0, "contacts": 0, "episodes": 0}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--steps", type=lambda s: int(float(s)), default=1_000_000, help="robot-steps (default 1e6)"
    )
    p.add_argument("--robots", type=int, default=64, help="robots of the vector env (default 64)")
    p.add_argument("--env-id", default=ENV_ID, help=f"registered id (default {ENV_ID})")
    p.add_argument("--hold", type=int, default=10, help="steps each random command is held (default 10)")
    p.add_argument("--checkpoints", type=int, default=50, help="RSS and penetration samples (default 50)")
    p.add_argument("--warmup", type=float, default=0.1, help="fraction of the checkpoints before RSS counts")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/vector_soak.json"))
    p.add_argument("--verbose", action="store_true", help="print every checkpoint")
    args = p.parse_args(argv)
    for name in ("steps", "robots", "hold", "checkpoints"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if not 0.0 <= args.warmup < 1.0:
        p.error(f"--warmup must be in [0, 1), got {args.warmup}")
    if args.steps < args.robots * args.checkpoints:
        p.error(
            f"--steps {args.steps} must be at least --robots x --checkpoints = {args.robots * args.checkpoints}"
        )
    with locked_out(p, args.out):
        result = soak(args)
        atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
        print(json.dumps({"summary": result["summary"], "checks": result["checks"]}, indent=2))
        print(f"wrote {args.out}")
        failed = [name for name, ok in result["checks"].items() if not ok]
        for name in failed:
            print(f"check failed: {name} (summary: {json.dumps(result['summary'])})", file=sys.stderr)
        return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
