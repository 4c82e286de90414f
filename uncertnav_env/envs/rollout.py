"""A seeded demo rollout on one world, with statistics and a picture.

Two controllers: ``"expert"`` plans on the true map (every obstacle known, :mod:`uncertnav_env.planning.expert`)
and follows the plan with pure pursuit, so it reaches its goals; ``"reactive"`` steers by the lidar alone and so
runs into exactly what the lidar cannot see (glass, table tops), the problem the paper addresses."""

from __future__ import annotations

import io
import math
import os
from pathlib import Path

import numpy as np
from gymnasium.wrappers import TimeLimit
from PIL import Image

from uncertnav_env.atomic import atomic_write_bytes
from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.planning.expert import ground_truth_planner
from uncertnav_env.planning.follower import FollowerConfig, PathFollower


def goal_seeking_action(
    obs: dict[str, np.ndarray], beam_angles: np.ndarray, clearance: float = 0.6
) -> np.ndarray:
    """Normalised ``(v, w)``: turn toward the goal bearing, drive when roughly facing it, and veer away from
    laser returns closer than ``clearance`` [m] ahead (it sees only what the lidar sees: glass and table tops
    are exactly what it runs into)."""
    distance, bearing = float(obs["goal"][0]), float(obs["goal"][1])
    laser = obs["laser"]
    ahead = np.abs(beam_angles) < math.radians(35)
    near = float(laser[ahead].min())
    turn = bearing
    if near < clearance:
        left = float(laser[beam_angles > 0].mean())
        right = float(laser[beam_angles < 0].mean())
        turn = math.copysign(math.pi / 2, left - right)
    v = max(0.0, math.cos(bearing)) * min(1.0, distance) * min(1.0, near / (2.0 * clearance))
    return np.array([v, np.clip(1.5 * turn, -1.0, 1.0)], dtype=np.float32)


def demo(
    world: str = "university_floor",
    episodes: int = 3,
    seed: int = 0,
    out_png: str | os.PathLike[str] | None = "uncertnav_demo.png",
    max_steps: int = 600,
    collision: str = "continue",
    controller: str = "expert",
) -> list[dict]:
    """Run ``episodes`` seeded episodes on ``world`` with ``controller`` (``"expert"`` or ``"reactive"``, see the
    module docstring), print one line of statistics per episode and write a picture of the last step with every
    episode's path to ``out_png``. Returns the statistics."""
    if controller not in ("expert", "reactive"):
        raise ValueError(f"controller must be 'expert' or 'reactive', got {controller!r}")
    env = TimeLimit(UncertNavEnv(world, collision=collision, render_mode="rgb_array"), max_steps)
    base = env.unwrapped
    angles = base.lidar.beam_angles
    robot = base.robot_config
    limits = np.array([robot.max_linear_speed, robot.max_angular_speed])
    planner = ground_truth_planner(base.world, robot.radius, robot.height) if controller == "expert" else None
    stats, paths = [], []
    obs, info = env.reset(seed=seed)
    for episode in range(episodes):
        if episode:
            obs, info = env.reset()
        path, ret, steps, collisions, materials = [info["pose"][:2]], 0.0, 0, 0, set()
        plan = None if planner is None else planner.plan(info["pose"][:2], info["goal_xy"])
        follower = None if plan is None else PathFollower(plan, FollowerConfig(max_linear_speed=0.8))
        done = False
        while not done:
            if follower is not None:
                action = (np.array(follower.command(info["pose"])) / limits).astype(np.float32)
            else:
                action = goal_seeking_action(obs, angles)
            obs, reward, terminated, truncated, info = env.step(action)
            ret, steps, done = ret + float(reward), steps + 1, terminated or truncated
            path.append(info["pose"][:2])
            if info["collision"]:
                collisions += 1
                materials.add(f"{info['collision_material']} {info['collision_part']}")
        paths.append(np.array(path))
        row = {
            "episode": episode,
            "goal": info["goal_xy"].round(2).tolist(),
            "steps": steps,
            "return": round(ret, 3),
            "success": bool(info["is_success"]),
            "collision_steps": collisions,
            "hit": sorted(materials),
        }
        stats.append(row)
        print(
            f"episode {episode}: goal {row['goal']} steps {steps} return {ret:.2f} success {row['success']} "
            f"collision steps {collisions} {', '.join(row['hit'])}".rstrip()
        )
    if out_png is not None:
        atomic_write_bytes(Path(out_png), _png_bytes(base.render_frame(paths)))
        print(f"picture: {out_png}")
    env.close()
    return stats


def _png_bytes(frame: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(frame).save(out, format="PNG")
    return out.getvalue()
