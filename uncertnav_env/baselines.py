"""Hand-written baseline policies for :mod:`uncertnav_env.evaluation`: a go-to-goal heuristic and a random policy.

Both are callables ``obs -> action`` in the env's action space, built from an env with ``from_env`` so they
follow its action mode (``"normalized"`` or ``"velocity"``) and undo observation scaling.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np


def _goal_bearing_decoder(env: gym.Env) -> tuple[float, float]:
    """``(scale, offset)`` with bearing [rad] = scale * obs["goal"][1] + offset for the observations of ``env``.

    Raw observations carry the bearing in [-pi, pi]; an env whose goal channel is scaled to [0, 1] (the unit
    observation option) maps [-pi, pi] to [0, 1], which this undoes from the env's raw goal bounds."""
    base = env.unwrapped
    goal_space = env.observation_space["goal"]
    lo, hi = float(goal_space.low[1]), float(goal_space.high[1])
    raw = getattr(base, "raw_observation_space", None)  # the unscaled space, where the env keeps one
    if raw is not None:
        raw_lo, raw_hi = float(raw["goal"].low[1]), float(raw["goal"].high[1])
    else:
        raw_lo, raw_hi = -math.pi, math.pi
    if math.isclose(lo, raw_lo) and math.isclose(hi, raw_hi):
        return 1.0, 0.0
    scale = (raw_hi - raw_lo) / (hi - lo)
    return scale, raw_lo - scale * lo


@dataclass(frozen=True)
class GoToGoalPolicy:
    """Turn toward the goal, drive straight at full speed when facing it: it uses ``obs["goal"]`` only, so it
    runs into every obstacle between the robot and the goal (a floor for learned policies to beat). With a
    ``waypoint`` channel (the guided presets) it turns toward the waypoint instead: a pure path follower of
    the global plan, blind to whatever the plan's clearance does not keep it off.

    Action (normalised): ``w = clip(turn_gain * bearing, -1, 1)``, ``v = 1`` when ``|bearing| <
    facing_tolerance`` else 0 (turn in place); multiplied by ``action_scale`` for a velocity action space.
    """

    facing_tolerance: float = 0.3
    """Largest bearing [rad] at which it drives forward."""
    turn_gain: float = 2.0
    """Normalised turn rate per radian of bearing."""
    bearing_scale: float = 1.0
    """bearing [rad] = bearing_scale * obs["goal"][1] + bearing_offset (undoes observation scaling)."""
    bearing_offset: float = 0.0
    action_scale: tuple[float, float] = (1.0, 1.0)
    """Full linear and turn command in action-space units (1 for a normalised action space)."""

    @classmethod
    def from_env(cls, env: gym.Env, **kwargs) -> GoToGoalPolicy:
        """The policy for ``env``'s observation scaling and action space (other fields from ``kwargs``)."""
        scale, offset = _goal_bearing_decoder(env)
        high = np.asarray(env.action_space.high, dtype=np.float64)
        return cls(bearing_scale=scale, bearing_offset=offset, action_scale=(high[0], high[1]), **kwargs)

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        target = obs["waypoint"] if "waypoint" in obs else obs["goal"]
        bearing = self.bearing_scale * float(target[1]) + self.bearing_offset
        turn = min(max(self.turn_gain * bearing, -1.0), 1.0)
        drive = 1.0 if abs(bearing) < self.facing_tolerance else 0.0
        return np.array([drive * self.action_scale[0], turn * self.action_scale[1]], dtype=np.float32)


class RandomPolicy:
    """Uniform random actions from a copy of the env's action space, seeded (``seed``)."""

    def __init__(self, action_space: gym.spaces.Space, seed: int = 0):
        self.space = action_space
        self.space.seed(seed)

    @classmethod
    def from_env(cls, env: gym.Env, seed: int = 0) -> RandomPolicy:
        from copy import deepcopy

        return cls(deepcopy(env.action_space), seed)

    def __call__(self, obs) -> np.ndarray:
        return self.space.sample()


BASELINES: dict[str, Callable[..., Callable]] = {
    "go_to_goal": GoToGoalPolicy.from_env,
    "random": RandomPolicy.from_env,
}
"""Baseline name -> ``factory(env) -> policy``."""


def make_baseline(name: str, env: gym.Env) -> Callable:
    """The baseline policy ``name`` (a key of :data:`BASELINES`) for ``env``."""
    if name not in BASELINES:
        raise ValueError(f"policy: unknown baseline {name!r} (baselines: {', '.join(BASELINES)})")
    return BASELINES[name](env)
