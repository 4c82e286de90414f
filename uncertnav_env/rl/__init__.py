"""Reinforcement learning on the env with Stable-Baselines3: hyper-parameters and run configuration (config),
training and evaluation envs (envs), checkpoints (checkpoints), training runs (training), several seeds of one
configuration (seeds; as Ray tasks: seeds_ray), the PPO-Lagrangian callback (lagrangian), the evaluation of
runs (run_evaluation), RLlib PPO runs in the same run folders (rllib), their report (report: IQM over seeds, baselines on the same tasks, learning curves) and a hyper-parameter search over seed groups (search); the command
``uncertnav-rl`` lives in :mod:`uncertnav_env.cli.rl`. Names load on first use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    config="TrainConfig SB3Params PPOParams SACParams RecurrentPPOParams ALGORITHMS HyperparameterError",
    envs="make_training_env make_evaluation_env evaluation_env_kwargs",
    checkpoints="CheckpointError TrainedPolicy checkpoint_dir load_checkpoint load_policy",
    training="train phase_threads_callback",
    run_evaluation="evaluate_run",
    seeds="train_seeds parse_seeds read_group SeedRunError",
    rllib="RLlibConfig RLlibPolicy train_rllib evaluate_rllib_run load_rllib_policy",
    lagrangian="LagrangianCallback",
    report="write_report",
    search="run_search SearchSpec",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
