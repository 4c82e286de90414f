"""RLlib PPO on the UncertNav ids (``uncertnav-rl train --algo rllib-ppo``), on Ray RLlib's new API stack (RLModule,
Learner, EnvRunner and ConnectorV2): the Dict observations are flattened by RLlib's ``FlattenObservations``
env-to-module connector, and each env runner steps ``n_envs`` robots of the native batched vector env (gymnasium's
``vector_entry_point``; ``vectorize="sync"`` or ``"async"``: gymnasium's vectorisers over single envs, slower:
docs/cluster.md). ``env_runners`` remote env-runner actors sample (0: the driver samples) and ``learners`` remote
learner actors update (0: the driver updates), on a local Ray or a cluster (``ray``: ``local``, ``auto``,
``[ray://]HOST:PORT``; :mod:`uncertnav_env.cluster`).

A run folder is laid out as an SB3 run's (:mod:`uncertnav_env.rl.training`), with RLlib's checkpoint inside::

    config.json                   the RLlibConfig (``"algo": "rllib-ppo"``; resume reads it)
    checkpoints/latest.json       names the newest complete checkpoint (written last)
    checkpoints/step_NNNNNNNNN/   algorithm/ (RLlib's ``Algorithm.save_to_path``: module, optimiser, connector
                                  states), state.json (step, config, evaluations so far)
    logs/part_K/progress.csv      one row per training iteration (K = 0, then one per resume)
    eval/, evaluations.json/.csv  periodic and final evaluations through :func:`uncertnav_env.evaluation.evaluate_env`
    train.json                    steps, wall time, env-steps/s, final evaluation summary

The policy is evaluated as every policy of the package is (:func:`uncertnav_env.evaluation.evaluate`): an
:class:`RLlibPolicy` with ``predict``, the mean action of the RLModule on the flattened observation, scaled to the
action space as RLlib's module-to-env connector does. Requires the ``rllib`` extra; ``ray[rllib]`` 2.60 needs
gymnasium 1.2.2 (``pip install -c .ci/constraints-rllib.txt -e ".[rllib]"``)."""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.evaluation import (
    DEFAULT_ENV_ID,
    Evaluation,
    check_env_options,
    csv_text,
    env_provenance,
    evaluate_env,
    to_jsonable,
)
from uncertnav_env.outpaths import OutputLock, check_entries, check_folder
from uncertnav_env.rl.checkpoints import (
    CHECKPOINT_NAME,
    CheckpointError,
    checkpoint_dir,
    checkpoint_state,
    read_json_object,
)
from uncertnav_env.rl.config import HyperparameterError, PPOParams, SB3Params, build_params
from uncertnav_env.rl.curve import next_multiple, record_evaluation, write_train_record
from uncertnav_env.rl.envs import make_evaluation_env, training_env_kwargs
from uncertnav_env.rl.training import RUN_ENTRIES, RUN_FILES, check_new_run
from uncertnav_env.safe_io import read_json_file
from uncertnav_env.validate import is_int

ALGO = "rllib-ppo"
VECTORIZE = ("vector_entry_point", "sync", "async")
"""How an env runner batches its ``n_envs`` robots: the native vector env, or gymnasium's vectorisers."""
INSTALL = 'pip install -c .ci/constraints-rllib.txt -e ".[rllib]"'
_PPO = PPOParams.CHECKS


def rllib_available() -> bool:
    """Whether RLlib imports here (the ``rllib`` extra, with its gymnasium)."""
    try:
        import ray.rllib.algorithms.ppo  # noqa: F401
    except ImportError:
        return False
    return True


def check_rllib() -> None:
    """ValueError naming ``--algo rllib-ppo`` and the install command where RLlib does not import."""
    if not rllib_available():
        raise ValueError(f"--algo {ALGO}: RLlib is not installed ({INSTALL})")


@dataclass(frozen=True)
class RLlibPPOParams(SB3Params):
    """RLlib PPO hyper-parameters (RLlib's names; defaults those of :class:`PPOParams` for 16 robots: 2,048 env
    steps per update, 5 epochs of minibatches of 512, separate policy and value MLPs, no KL term)."""

    train_batch_size: int = 2048
    """Env steps per update (per learner: RLlib's ``train_batch_size_per_learner``)."""
    minibatch_size: int = 512
    num_epochs: int = 5
    gamma: float = 0.99
    lambda_: float = 0.95
    """GAE lambda."""
    clip_param: float = 0.2
    entropy_coeff: float = 0.0
    vf_loss_coeff: float = 0.5
    grad_clip: float = 0.5
    """Global gradient norm clip."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the policy and of the value MLP (RLlib's ``fcnet_hiddens``, tanh)."""
    CHECKS: ClassVar = {
        **SB3Params.CHECKS,
        "train_batch_size": _PPO["batch_size"],
        "minibatch_size": _PPO["batch_size"],
        "num_epochs": _PPO["n_epochs"],
        "gamma": _PPO["gamma"],
        "lambda_": _PPO["gae_lambda"],
        "clip_param": _PPO["clip_range"],
        "entropy_coeff": _PPO["ent_coef"],
        "vf_loss_coeff": _PPO["vf_coef"],
        "grad_clip": _PPO["max_grad_norm"],
        "net_arch": _PPO["net_arch"],
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.minibatch_size > self.train_batch_size:
            raise HyperparameterError(
                "minibatch_size",
                f"expected at most train_batch_size ({self.train_batch_size}), got {self.minibatch_size}",
            )


@dataclass(frozen=True)
class RLlibConfig:
    """One RLlib training run (the fields :class:`~uncertnav_env.rl.config.TrainConfig` shares keep its meaning).
    A bad value is a ValueError naming the field; unknown keys (:meth:`from_dict`) are errors."""

    algo: str = ALGO
    env_id: str = DEFAULT_ENV_ID
    world: str | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    total_steps: int = 200_000
    """Env steps of the whole run (all robots of all env runners together), resumes included."""
    n_envs: int = 16
    """Robots per env runner."""
    env_runners: int = 0
    """Remote env-runner actors, one CPU each (0: the driver samples)."""
    learners: int = 0
    """Remote learner actors, one CPU each (0: the driver updates)."""
    vectorize: str = "vector_entry_point"
    """:data:`VECTORIZE`: the native vector env, or gymnasium's ``sync``/``async`` vectorisers."""
    seed: int = 0
    eval_every: int = 50_000
    eval_episodes: int = 20
    eval_seed: int = 10_000
    checkpoint_every: int = 50_000
    keep_checkpoints: int = 2
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    """Overrides of :class:`RLlibPPOParams` fields."""
    torch_threads: int = 1
    """torch threads of the driver (its sampling and updates; remote actors run on one thread per CPU)."""
    map_wrapper: ClassVar[None] = None
    """No uncertainty-map image (the evaluation env of :func:`~uncertnav_env.rl.envs.make_evaluation_env`)."""

    def __post_init__(self) -> None:
        if self.algo != ALGO:
            raise ValueError(f"algo: expected {ALGO!r}, got {self.algo!r}")
        for name, low in [("total_steps", 1), ("n_envs", 1), ("env_runners", 0), ("learners", 0), ("seed", 0),
                          ("eval_every", 0), ("eval_episodes", 1), ("eval_seed", 0), ("checkpoint_every", 0),
                          ("keep_checkpoints", 1), ("torch_threads", 1)]:  # fmt: skip
            value = getattr(self, name)
            if not is_int(value) or value < low:
                raise ValueError(f"{name}: expected an int >= {low}, got {value!r}")
        if self.vectorize not in VECTORIZE:
            raise ValueError(f"vectorize: expected one of {', '.join(VECTORIZE)}, got {self.vectorize!r}")
        if not isinstance(self.env_kwargs, dict) or not isinstance(self.hyperparameters, dict):
            raise ValueError("env_kwargs, hyperparameters: expected mappings")
        self.params()

    def params(self) -> RLlibPPOParams:
        """The hyper-parameters with :attr:`hyperparameters` applied (:class:`HyperparameterError` for a bad one)."""
        return build_params(RLlibPPOParams, self.hyperparameters, ALGO)

    def to_dict(self) -> dict[str, Any]:
        return to_jsonable(asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config") -> RLlibConfig:
        unknown = sorted(set(data) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"{source}: unknown field(s) {', '.join(map(repr, unknown))}")
        return cls(**data)


def is_rllib_run(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is an RLlib run folder or one of its checkpoint folders (its config's ``algo``)."""
    path = Path(path)
    for config in (path / "config.json", path / "state.json"):
        if config.is_file():
            try:
                data = read_json_file(config)
            except (OSError, ValueError):
                return False
            data = data.get("config", data) if config.name == "state.json" else data
            return isinstance(data, dict) and data.get("algo") == ALGO
    return False


def _flatten_connector(env, spaces, device):
    """The env-to-module connector of the env runners: RLlib's FlattenObservations (a function, so that Ray can
    send it to remote env runners)."""
    from ray.rllib.connectors.env_to_module import FlattenObservations

    return FlattenObservations()


def algorithm_config(config: RLlibConfig):
    """RLlib's ``PPOConfig`` of ``config`` (new API stack). ValueError naming the option for an unknown id or env
    option."""
    from ray.rllib.algorithms.ppo import PPOConfig

    env_kwargs = training_env_kwargs(config)
    check_env_options(config.env_id, env_kwargs)
    env_id = config.env_id if ":" in config.env_id else f"uncertnav_env:{config.env_id}"  # runners import us
    p = config.params()
    return (
        PPOConfig()
        .environment(env_id, env_config=env_kwargs)
        .env_runners(
            num_env_runners=config.env_runners,
            num_envs_per_env_runner=config.n_envs,
            num_cpus_per_env_runner=1,
            gym_env_vectorize_mode=config.vectorize,
            env_to_module_connector=_flatten_connector,
        )
        .learners(num_learners=config.learners, num_cpus_per_learner=1)
        .training(
            lr=p.learning_rate,
            train_batch_size_per_learner=p.train_batch_size,
            minibatch_size=p.minibatch_size,
            num_epochs=p.num_epochs,
            gamma=p.gamma,
            lambda_=p.lambda_,
            clip_param=p.clip_param,
            entropy_coeff=p.entropy_coeff,
            vf_loss_coeff=p.vf_loss_coeff,
            grad_clip=p.grad_clip,
            use_kl_loss=False,
        )
        .rl_module(
            model_config={
                "fcnet_hiddens": list(p.net_arch),
                "fcnet_activation": "tanh",
                "vf_share_layers": False,
            }
        )  # fmt: skip
        .debugging(seed=config.seed)
    )


# ---------------------------------------------------------------------------------------------------------
# The policy


class RLlibPolicy:
    """A trained RLModule as a policy of :func:`uncertnav_env.evaluation.evaluate`: ``predict(obs)`` flattens the
    observation with the connector the env runners use, runs the module's inference pass and returns the mean
    action (``deterministic``; else a sample) scaled to the action space; ``policy(obs)`` the action."""

    def __init__(self, module, observation_space, action_space, name: str = ALGO):
        from ray.rllib.connectors.env_to_module import FlattenObservations

        self.module, self.name = module, name
        self.observation_space, self.action_space = observation_space, action_space
        self._flatten = FlattenObservations(
            input_observation_space=observation_space, input_action_space=action_space
        )
        self._dist = module.get_inference_action_dist_cls()

    def predict(self, obs, deterministic: bool = True):
        import torch
        from ray.rllib.env.single_agent_episode import SingleAgentEpisode
        from ray.rllib.utils.spaces.space_utils import unsquash_action

        episode = SingleAgentEpisode(
            observations=[obs], observation_space=self.observation_space, action_space=self.action_space
        )
        self._flatten(rl_module=None, batch={}, episodes=[episode], explore=False, shared_data={})
        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.as_tensor(episode.get_observations(-1)[None])})
            dist = self._dist.from_logits(out["action_dist_inputs"])
            action = (dist.to_deterministic() if deterministic else dist).sample()[0].numpy()
        return unsquash_action(action, self.action_space).astype(self.action_space.dtype), None

    def __call__(self, obs) -> np.ndarray:
        return self.predict(obs)[0]


def load_rllib_policy(path: str | os.PathLike[str]) -> tuple[RLlibPolicy, RLlibConfig]:
    """The policy of an RLlib run or checkpoint folder (its newest checkpoint) and the run's config;
    :class:`CheckpointError` naming the file for a missing or unreadable checkpoint."""
    check_rllib()
    from ray.rllib.core.rl_module.rl_module import RLModule

    folder = checkpoint_dir(path)
    state = checkpoint_state(folder)
    try:
        config = RLlibConfig.from_dict(state["config"], f"{folder / 'state.json'}: config")
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint: {folder / 'state.json'} has no valid config ({exc})") from exc
    module_dir = folder / "algorithm" / "learner_group" / "learner" / "rl_module" / "default_policy"
    if not module_dir.is_dir():
        raise CheckpointError(f"checkpoint: {module_dir} does not exist")
    try:
        module = RLModule.from_checkpoint(str(module_dir))
    except Exception as exc:  # RLlib raises pickle, torch and key errors on a damaged checkpoint
        raise CheckpointError(
            f"checkpoint: {module_dir} is not a readable RLModule ({type(exc).__name__}: {exc})"
        ) from exc
    env, _ = make_evaluation_env(config)  # the spaces it was trained on
    try:
        policy = RLlibPolicy(module, env.observation_space, env.action_space, f"{ALGO}@{state['step']}")
    finally:
        env.close()
    return policy, config


def evaluate_rllib_run(
    path: str | os.PathLike[str],
    *,
    env_id: str | None = None,
    world: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    episodes: int = 50,
    seed: int | None = None,
    deterministic: bool = True,
    progress: bool = False,
) -> Evaluation:
    """:func:`uncertnav_env.rl.run_evaluation.evaluate_run` for an RLlib run or checkpoint folder: its policy on
    the run's env (or the id, world and options given), ``seed`` defaulting to the run's ``eval_seed``."""
    import torch

    policy, config = load_rllib_policy(path)
    torch.set_num_threads(config.torch_threads)
    env, setup = make_evaluation_env(config, env_id, world, env_kwargs)
    try:
        return evaluate_env(policy, env, episodes=episodes, seed=config.eval_seed if seed is None else seed,
                            deterministic=deterministic, progress=progress, setup=setup)  # fmt: skip
    finally:
        env.close()


# ---------------------------------------------------------------------------------------------------------
# Training


def _run_config(config: RLlibConfig | None, out: Path, resume: bool) -> tuple[RLlibConfig, Path | None]:
    """The run's config and, for a resume, its newest checkpoint folder (None: none yet, start at step 0)."""
    check_entries(out, RUN_ENTRIES, RUN_FILES)
    if resume:
        path = out / "config.json"
        saved = RLlibConfig.from_dict(read_json_object(path, "--resume"), str(path))
        if config is not None and config != saved:
            diff = [f.name for f in fields(RLlibConfig) if getattr(config, f.name) != getattr(saved, f.name)]
            raise ValueError(
                f"--resume: {', '.join(diff)} differ(s) from the run's {path} (a resume continues the same run; "
                "start a new one in another folder)"
            )
        if not (out / "checkpoints").exists():
            return saved, None
        folder = checkpoint_dir(out)
        step = checkpoint_state(folder).get("step")
        if is_int(step) and step >= saved.total_steps:
            raise ValueError(
                f"--resume: {out} is a finished run ({step} of {saved.total_steps} env steps in {folder.name}); "
                "nothing to resume, nothing changed"
            )
        return saved, folder
    return check_new_run(config, out, "an RLlibConfig"), None


def _check_cpus(config: RLlibConfig, session) -> None:
    """A local Ray must hold the actors (one CPU each), or they would wait for CPUs forever (a cluster may add
    nodes for them)."""
    need = config.env_runners + config.learners
    if session.address == "local" and need > session.cpus:
        raise ValueError(
            f"--env-runners {config.env_runners} --learners {config.learners}: {need} actors of one CPU each, "
            f"but the local Ray has {session.cpus} CPUs"
        )


def write_rllib_checkpoint(out: Path, config: RLlibConfig, step: int, algo, evaluations: list) -> Path:
    """RLlib's checkpoint of ``algo`` at ``step`` as ``checkpoints/step_NNNNNNNNN`` (built in a hidden folder and
    renamed whole), then ``checkpoints/latest.json`` naming it; the oldest beyond ``keep_checkpoints`` removed."""
    root = out / "checkpoints"
    folder, tmp = root / f"step_{step:09d}", root / f".step_{step:09d}.{os.getpid()}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    algo.save_to_path(str(tmp / "algorithm"))
    state = {"step": step, "config": config.to_dict(), "evaluations": evaluations}
    atomic_write_text(tmp / "state.json", json.dumps(to_jsonable(state), indent=1) + "\n")
    if folder.is_dir() and not folder.is_symlink():  # this step's own (a time limit's final checkpoint)
        aside = root / f".{folder.name}.{os.getpid()}.old"
        os.replace(folder, aside)
        os.replace(tmp, folder)
        shutil.rmtree(aside)
    else:
        os.replace(tmp, folder)
    atomic_write_text(root / "latest.json", json.dumps({"checkpoint": folder.name, "step": step}) + "\n")
    old = sorted(p for p in root.iterdir() if CHECKPOINT_NAME.fullmatch(p.name) and p.is_dir()
                 and not p.is_symlink() and p != folder)  # fmt: skip
    for stale in old[: max(0, len(old) - (config.keep_checkpoints - 1))]:
        shutil.rmtree(stale, ignore_errors=True)
    return folder


PROGRESS_COLUMNS = ("iteration", "step", "episode_return_mean", "episode_len_mean", "episodes", "time_s")


def train_rllib(
    config: RLlibConfig | None,
    out_dir: str | os.PathLike[str],
    *,
    resume: bool = False,
    progress: bool = True,
    time_limit_s: float | None = None,
    ray: str = "local",
) -> dict[str, Any]:
    """Train ``config`` with RLlib PPO into the run folder ``out_dir`` (layout: module docstring) on the Ray at
    ``ray`` (:class:`uncertnav_env.cluster.RaySession`: a Ray this process already runs is used as it is);
    returns the content of ``train.json``. ``resume``, ``time_limit_s`` [s] and the folder checks as
    :func:`uncertnav_env.rl.training.train`; a resume restores the whole algorithm (module, optimiser, connector
    states) and continues to the same ``total_steps``."""
    check_rllib()
    out = check_folder(out_dir, RUN_ENTRIES, RUN_FILES)
    with OutputLock(out, "uncertnav-rl train"):
        return _train(config, out, resume, progress, time_limit_s, ray)


def _train(config, out: Path, resume: bool, progress: bool, time_limit_s, ray: str) -> dict[str, Any]:
    import torch

    from uncertnav_env.cluster import RaySession

    config, folder = _run_config(config, out, resume)
    made_by = env_provenance(config.env_id, training_env_kwargs(config))
    algo_config = algorithm_config(config)  # bad env options fail here, before Ray starts
    session = RaySession(ray, env_vars={"TQDM_DISABLE": "1"})
    algo = eval_env = None
    try:
        _check_cpus(config, session)
        torch.set_num_threads(config.torch_threads)
        if folder is None:
            atomic_write_text(out / "config.json", json.dumps(config.to_dict(), indent=1) + "\n")
        algo = algo_config.build_algo()
        evaluations: list[dict[str, Any]] = []
        if folder is not None:
            algo.restore_from_path(str(folder / "algorithm"))
            state = checkpoint_state(folder)
            evaluations = [e for e in state.get("evaluations", []) if e["step"] <= state["step"]]
        eval_env, setup = make_evaluation_env(config)

        def evaluate(step: int, final: bool = False) -> Evaluation:
            policy = RLlibPolicy(algo.get_module(), eval_env.observation_space, eval_env.action_space,
                                 f"{ALGO}@{step}")  # fmt: skip
            result = evaluate_env(policy, eval_env, episodes=config.eval_episodes, seed=config.eval_seed,
                                  setup={**setup, "step": step})  # fmt: skip
            evaluations[:] = record_evaluation(out, evaluations, step, result, final)
            return result

        start = _steps(algo)
        step, wall, learn_s = _loop(algo, config, out, start, evaluate, evaluations, progress, time_limit_s)
        final = evaluate(step, final=True)
        write_rllib_checkpoint(out, config, step, algo, evaluations)
    finally:
        if eval_env is not None:
            eval_env.close()
        if algo is not None:
            algo.stop()
        session.close()
    return write_train_record(out, config.to_dict(), step, start, wall, learn_s, final, made_by)


def _loop(algo, config: RLlibConfig, out: Path, step: int, evaluate, evaluations: list, progress: bool,
          time_limit_s: float | None) -> tuple[int, float, float]:  # fmt: skip
    """RLlib's training iterations from env step ``step`` to ``total_steps`` (or the time limit), one row of
    ``logs/part_K/progress.csv`` each, with the periodic evaluations (``evaluate(step)``) and checkpoints;
    returns the last step, the wall time [s] and the part of it spent training (without evaluations and
    checkpoints)."""
    from tqdm import tqdm

    parts = sorted((out / "logs").glob("part_*")) if (out / "logs").is_dir() else []
    log_path, rows = out / "logs" / f"part_{len(parts)}" / "progress.csv", []
    next_eval, next_ckpt = (
        next_multiple(step, config.eval_every),
        next_multiple(step, config.checkpoint_every),
    )
    t0, overhead = time.perf_counter(), 0.0
    deadline = t0 + (math.inf if time_limit_s is None else time_limit_s)
    with tqdm(total=config.total_steps, initial=step, unit="step", disable=not progress) as bar:
        while step < config.total_steps and time.perf_counter() < deadline:
            result = algo.train()
            step = _steps(algo, result)
            bar.update(step - bar.n)
            runners = result.get("env_runners", {})
            rows.append({"iteration": result.get("training_iteration"), "step": step,
                         "episode_return_mean": runners.get("episode_return_mean", ""),
                         "episode_len_mean": runners.get("episode_len_mean", ""),
                         "episodes": runners.get("num_episodes_lifetime", ""),
                         "time_s": round(time.perf_counter() - t0, 3)})  # fmt: skip
            atomic_write_text(log_path, csv_text(rows, list(PROGRESS_COLUMNS)))
            t1 = time.perf_counter()
            if step >= next_eval and step < config.total_steps:
                s = evaluate(step).summary()
                bar.set_postfix(
                    success=f"{s['success']['rate']:.2f}", collision=f"{s['collision']['rate']:.2f}"
                )
                next_eval = next_multiple(step, config.eval_every)
            if step >= next_ckpt and step < config.total_steps:
                write_rllib_checkpoint(out, config, step, algo, evaluations)
                next_ckpt = next_multiple(step, config.checkpoint_every)
            overhead += time.perf_counter() - t1
    wall = time.perf_counter() - t0
    return step, wall, wall - overhead


def _steps(algo, result: dict | None = None) -> int:
    """Env steps sampled so far (restored with the algorithm)."""
    if result is None:
        from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME

        value = algo.metrics.peek((ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME), default=0)
    else:
        value = result.get("num_env_steps_sampled_lifetime", 0)
    return int(value)
