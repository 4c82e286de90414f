"""PPO-Lagrangian, a safe-RL baseline, as a Stable-Baselines3 callback: PPO maximises the reward less a multiplier
times the cost, and the multiplier follows the constraint "expected cost per episode <= budget" by dual ascent.

The env reports ``info["cost"]`` each step (the UncertNav envs: 1.0 on a contact step, else 0; with collisions
ending the episode an episode's cost is 1 or 0, so the budget is the collision rate allowed). Each step the
callback subtracts ``multiplier * cost`` from the rewards SB3 is about to store; after each rollout it sets
``multiplier = max(0, multiplier + lr * (J_c - budget))``, with ``J_c`` the mean cost of the episodes that ended
in the rollout (no update when none ended). One critic learns the penalised return: this is the reward-shaping
form of PPO-Lagrangian (Ray, Achiam and Amodei, "Benchmarking Safe Exploration in Deep Reinforcement Learning",
2019, use a separate cost critic; with a single one the multiplier acts as an adaptive collision weight).

Under ``VecNormalize`` reward normalisation the penalty is divided by the current reward scale, so the multiplier
is in the env's reward units (a multiplier of 2 adds 2 to the collision penalty of 1 of the task presets).

    model.learn(1_000_000, callback=LagrangianCallback(budget=0.05))
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from uncertnav_env.validate import is_number


class LagrangianCallback(BaseCallback):
    """Dual ascent of the cost multiplier (module docstring). ``budget``: the allowed mean cost per episode
    (>= 0); ``lr``: the multiplier's step per rollout and per unit of cost above the budget (> 0);
    ``multiplier``: its start (>= 0; a resumed run passes its last). :attr:`multiplier` is the current value;
    the SB3 logger gets ``lagrangian/multiplier`` and ``lagrangian/episode_cost``."""

    def __init__(self, budget: float, lr: float = 0.05, multiplier: float = 0.0, verbose: int = 0):
        super().__init__(verbose)
        for name, value, positive in (
            ("budget", budget, False),
            ("lr", lr, True),
            ("multiplier", multiplier, False),
        ):
            if not is_number(value) or value < 0 or (positive and value == 0):
                raise ValueError(
                    f"lagrangian {name}: expected a finite number {'>' if positive else '>='} 0, got {value!r}"
                )
        self.budget, self.lr, self.multiplier = float(budget), float(lr), float(multiplier)
        self.episode_costs: list[float] = []
        """Costs of the episodes ended in the current rollout."""
        self._running: np.ndarray | None = None

    def _on_training_start(self) -> None:
        self._running = np.zeros(self.training_env.num_envs, dtype=np.float64)
        self.episode_costs = []

    def _on_step(self) -> bool:
        costs = np.array([float(info.get("cost", 0.0)) for info in self.locals["infos"]])
        rewards = self.locals["rewards"]  # the array SB3 stores next: changed in place
        rewards -= (self.multiplier * costs / self._reward_scale()).astype(rewards.dtype)
        self._running += costs
        for i in np.flatnonzero(self.locals["dones"]):
            self.episode_costs.append(float(self._running[i]))
            self._running[i] = 0.0
        return True

    def _reward_scale(self) -> float:
        """The factor VecNormalize divides the rewards by (1 without reward normalisation)."""
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is None or not vec_normalize.norm_reward:
            return 1.0
        return float(np.sqrt(vec_normalize.ret_rms.var + vec_normalize.epsilon))

    def _on_rollout_end(self) -> None:
        if self.episode_costs:
            cost = float(np.mean(self.episode_costs))
            self.multiplier = max(0.0, self.multiplier + self.lr * (cost - self.budget))
            self.logger.record("lagrangian/episode_cost", cost)
            self.episode_costs = []
        self.logger.record("lagrangian/multiplier", self.multiplier)
