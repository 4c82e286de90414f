"""Reinforcement learning on the env with Stable-Baselines3: hyper-parameters, run folders and checkpoints,
the training loop and the evaluation of runs (``uncertnav-rl``). Names load on first use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    core="TrainConfig PPOParams SACParams ALGORITHMS HyperparameterError CheckpointError TrainedPolicy train evaluate_run load_checkpoint load_policy make_training_env make_evaluation_env",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
