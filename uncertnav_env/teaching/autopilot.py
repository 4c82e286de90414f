"""The policy-driven mode of a teaching session (``uncertnav-teach --policy NAME``): a pretrained policy
(:mod:`uncertnav_env.policies`) drives the robot through seeded tasks of the env it was trained on, and the
window shows the task's goal, the env's plan (its waypoint and the path of waypoints to the goal, where that env
has a ``waypoint`` channel) and the robot's own maps. Task ``i`` resets with ``seed + i``; its outcome stays on
screen for :data:`HOLD_STEPS` steps, then the next task begins. Nothing here draws or changes the env's state
beyond stepping it: :class:`~uncertnav_env.teaching.session.TeachSession` calls these helpers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

HOLD_STEPS = 15
"""Steps (1.5 s at the env's 0.1 s) a task's outcome stays on screen before the next task."""
MAX_PLAN_POINTS = 400
"""Most waypoints chained into the drawn plan (400 lookaheads: 200 m at the presets' 0.5 m)."""
TELEOP = frozenset({"forward", "backward", "left", "right", "stop"})
"""Key commands that drive the robot by hand: the policy drives instead."""


def policy_env(policy: Any, world: Any = None):
    """The env ``policy`` (a :class:`~uncertnav_env.policies.store.PretrainedPolicy`) drives in the window: its
    evaluation env (its id and options, no curriculum), in ``world`` when given. ValueError where the window
    cannot show it: a map-wrapper policy, an env without uncertainty channels, or generated floors."""
    label = f"--policy {policy.name}"
    if policy.config.map_wrapper is not None:
        raise ValueError(
            f"{label}: trained with the uncertainty-map wrapper; the window drives policies without it"
        )
    env, setup = policy.make_env(world=world)
    base = env.unwrapped
    problem = None
    if getattr(base, "uncertainty", None) is None:
        problem = (
            "its env has no uncertainty channels (uncertainty=None); the window's map needs y-hat and u-hat"
        )
    elif getattr(base, "procedural", False):
        problem = "it was trained on generated floors (one per task); give --world to watch it in one world"
    if problem is not None:
        env.close()
        raise ValueError(f"{label}: {problem} ({setup['env_id']} with {setup['env_kwargs']})")
    return env


def policy_input(policy: Any, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The observation keys ``policy`` was trained on (the window's map wrapper adds its own)."""
    return {k: obs[k] for k in policy.observation_space.spaces}


def display_obs(base: Any, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``obs`` with the scan in metres (the env's last scan), whatever its ``observation`` scaling."""
    x, _, y_hat, u_hat = base.last_scan
    shown = {**obs, "laser": x}
    if y_hat is not None:
        shown["hallucinated"], shown["uncertainty"] = y_hat, u_hat
    return shown


def command_of(base: Any, action: np.ndarray) -> tuple[float, float]:
    """The command ``(v [m/s], w [rad/s])`` the env drives for ``action`` (clipped to the action space)."""
    space = base.action_space
    a = np.clip(np.asarray(action, np.float64), space.low, space.high)
    if getattr(base, "action_mode", "normalized") != "velocity":
        a = a * (base.robot_config.max_linear_speed, base.robot_config.max_angular_speed)
    return float(a[0]), float(a[1])


def plan_path(base: Any, pose: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(waypoint, path)`` of the env's plan from ``pose`` (x [m], y [m], yaw [rad]) to ``goal`` [m]: the
    ``waypoint`` channel's point ``(2,)`` and the chain of waypoints from the robot to the goal ``(K, 2)``
    [m], each one lookahead beyond the last; ``(None, None)`` where the env has no waypoint channel."""
    if getattr(base, "waypoint", None) is None:
        return None, None
    point = np.asarray(base.plan_target(pose), np.float64)
    path = [np.asarray(pose[:2], np.float64), point]
    while len(path) < MAX_PLAN_POINTS and math.dist(path[-1], goal) > 1e-6:
        nxt = np.asarray(base.plan_target(np.array([*path[-1], 0.0])), np.float64)
        if math.dist(nxt, path[-1]) < 1e-9:  # the plan does not lead on from here
            break
        path.append(nxt)
    return point, np.asarray(path)


def outcome(info: dict[str, Any], terminated: bool) -> str:
    """What ended a task: success, the first contact's material and part, or the time limit."""
    if info.get("is_success"):
        return "SUCCESS"
    if terminated and info.get("collision"):
        return f"COLLISION: {info['collision_material']} {info['collision_part']}"
    return "time out" if not terminated else "ended"
