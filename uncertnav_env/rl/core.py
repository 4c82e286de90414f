"""Reinforcement-learning baselines: Stable-Baselines3 PPO and SAC on the UncertNav ids, with periodic seeded
evaluation (:mod:`uncertnav_env.evaluation`), atomic checkpoints, CSV and TensorBoard logs and resumable runs.
The command ``uncertnav-rl train|eval`` (``--help``) is a thin parser over :func:`train` and :func:`evaluate_run`.

A run folder holds::

    config.json                   the TrainConfig (resume reads it)
    checkpoints/latest.json       points to the newest complete checkpoint (written last)
    checkpoints/step_NNNNNNNNN/   model.zip (SB3), vecnormalize.pkl (with normalisation), state.json
    logs/part_K/                  SB3 logger: progress.csv, TensorBoard events (K = 0, then one per resume)
    eval/step_NNNNNNNNN.json      each periodic evaluation (+ .csv, _episodes.csv); eval/final.json at the end
    evaluations.json, .csv        the learning curve: one summary per evaluation
    train.json                    steps, wall time, env-steps/s, final evaluation summary

Every file is written atomically (:mod:`uncertnav_env.atomic`), and a checkpoint's files before the
``latest.json`` that names it, so an interrupted run resumes from its last complete checkpoint (Ctrl-C says
where it is and exits 130). The folder is locked while a training runs (``.<name>.lock`` beside it,
:mod:`uncertnav_env.outpaths`): a second training into it fails at once. A new run needs an empty or new
folder; a folder holding anything but the files above is refused, as is ``--resume`` of a finished run.

``--resume`` continues a run to the same ``total_steps`` (from step 0 if it stopped before its first
checkpoint); it is seeded (``seed + steps done``) but does not replay the uninterrupted run bit for bit
(the rollout in progress and the random-generator states are not saved). SAC's replay buffer is not
checkpointed (it is large): a resumed SAC run refills it.

Requires stable-baselines3 (``pip install -e ".[rl]"``; TensorBoard logs need the ``tensorboard`` package of
that extra, and are skipped with a warning without it).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import math
import os
import pickle
import re
import shutil
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.evaluation import (
    DEFAULT_ENV_ID,
    Evaluation,
    add_env_arguments,
    add_evaluation_arguments,
    check_env_options,
    csv_text,
    env_provenance,
    evaluate,
    evaluate_env,
    make_env,
    parse_env_kwargs,
    report,
    to_jsonable,
)
from uncertnav_env.outpaths import OutputLock, check_entries, check_file, check_folder
from uncertnav_env.safe_io import read_json_file
from uncertnav_env.validate import is_int

RUN_ENTRIES = frozenset(
    {"config.json", "checkpoints", "logs", "eval", "evaluations.json", "evaluations.csv", "train.json"}
)
"""What a run folder holds (module docstring); a folder with anything else is not trained into."""
RUN_FILES = "uncertnav-rl run files"
_CHECKPOINT_NAME = re.compile(r"step_\d{9,}")

# ---------------------------------------------------------------------------------------------------------
# Hyper-parameters


class HyperparameterError(ValueError):
    """A bad hyper-parameter: ``key`` names it, ``reason`` says what is wrong with its value (the message:
    ``hyperparameters: KEY: REASON`` unless ``message`` is given)."""

    def __init__(self, key: str, reason: str, message: str | None = None):
        self.key, self.reason = key, reason
        super().__init__(message or f"hyperparameters: {key}: {reason}")


_Check = Callable[[Any], str | None]
"""A hyper-parameter's check: None for a good value, else why it is not."""


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _got(value: Any) -> str:
    """``got VALUE``, with a hint for a number that YAML read as text (``1e-3`` needs a dot: ``1.0e-3``)."""
    hint = ""
    if isinstance(value, str):
        with contextlib.suppress(ValueError):
            float(value)
            hint = " (YAML reads it as text: write a number like 1.0e-3)"
    return f"got {value!r}{hint}"


def _integer(low: int, *also: int) -> _Check:
    """An integer >= ``low`` (or one of ``also``)."""
    wanted = f"an integer >= {low}" + "".join(f" or {a}" for a in also)

    def check(value: Any) -> str | None:
        ok = isinstance(value, int) and not isinstance(value, bool) and (value >= low or value in also)
        return None if ok else f"expected {wanted}, {_got(value)}"

    return check


def _number(low: float, high: float = math.inf, *, above: bool = True) -> _Check:
    """A finite number in ``(low, high]`` (``[low, high]`` unless ``above``)."""
    if high == math.inf:
        wanted = f"a finite number {'>' if above else '>='} {low:g}"
    else:
        wanted = f"a number in {'(' if above else '['}{low:g}, {high:g}]"

    def check(value: Any) -> str | None:
        ok = _is_number(value) and (value > low if above else value >= low) and value <= high
        return None if ok else f"expected {wanted}, {_got(value)}"

    return check


def _layers(value: Any) -> str | None:
    ok = isinstance(value, list | tuple) and all(_integer(1)(v) is None for v in value)
    return None if ok else f"expected a list of layer widths (integers >= 1) like [64, 64], {_got(value)}"


def _sac_ent_coef(value: Any) -> str | None:
    """SB3's SAC ``ent_coef``: a number >= 0, ``"auto"`` (learned) or ``"auto_X"`` (learned from X > 0)."""
    if isinstance(value, str) and value.startswith("auto"):
        start = value.removeprefix("auto")
        with contextlib.suppress(ValueError):
            if start == "" or (start.startswith("_") and float(start[1:]) > 0):
                return None
    elif _number(0.0, above=False)(value) is None:
        return None
    return f"expected a number >= 0, 'auto' or 'auto_X' (X > 0: the initial value), {_got(value)}"


@dataclass(frozen=True)
class SB3Params:
    """What the hyper-parameters of every algorithm share; a subclass adds its own fields, ending with
    ``net_arch: tuple[int, ...]`` (the hidden layers of its networks), and the check of each field in
    ``CHECKS`` (types and ranges: a bad value is a :class:`HyperparameterError` before any training)."""

    learning_rate: float = 3e-4
    """Adam step size of every network (SB3's default for PPO and SAC)."""
    CHECKS: ClassVar[dict[str, _Check]] = {"learning_rate": _number(0.0)}

    def __post_init__(self) -> None:
        for f in fields(self):
            reason = self.CHECKS[f.name](getattr(self, f.name))
            if reason is not None:
                raise HyperparameterError(f.name, reason)

    def sb3_kwargs(self) -> dict[str, Any]:
        """The algorithm's keyword arguments: the fields, with ``net_arch`` in ``policy_kwargs``."""
        kwargs = asdict(self)
        kwargs["policy_kwargs"] = {"net_arch": list(kwargs.pop("net_arch"))}
        return kwargs


@dataclass(frozen=True)
class PPOParams(SB3Params):
    """PPO hyper-parameters (Stable-Baselines3 names; defaults chosen for 16 robots of the native vector env on
    a 2-core CPU, the setting of ``benchmarks/rl_baselines.py``).

    One update collects ``n_steps * n_envs`` env steps (2,048 with 16 robots), then ``n_epochs`` passes of
    minibatches of ``batch_size``: short rollouts and few epochs keep the update cost (on one torch thread)
    below the env's."""

    n_steps: int = 128
    """Env steps per env per rollout."""
    batch_size: int = 512
    n_epochs: int = 5
    gamma: float = 0.99
    """Discount per step (0.1 s): a horizon of about 10 s."""
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the policy and value MLPs (separate networks; SB3's default)."""
    CHECKS: ClassVar[dict[str, _Check]] = {
        **SB3Params.CHECKS,
        "n_steps": _integer(1),  # and n_steps * n_envs > 1: TrainConfig checks it
        "batch_size": _integer(2),  # SB3's PPO needs minibatches of 2 or more
        "n_epochs": _integer(1),
        "gamma": _number(0.0, 1.0),
        "gae_lambda": _number(0.0, 1.0),
        "clip_range": _number(0.0),
        "ent_coef": _number(0.0, above=False),
        "vf_coef": _number(0.0, above=False),
        "max_grad_norm": _number(0.0),
        "net_arch": _layers,
    }


@dataclass(frozen=True)
class SACParams(SB3Params):
    """SAC hyper-parameters (Stable-Baselines3 names). With ``n_envs`` envs each ``train_freq`` step collects
    ``n_envs`` transitions, so ``gradient_steps`` = -1 (one per transition) keeps the update ratio of one env."""

    buffer_size: int = 100_000
    """Transitions kept (about 100 MB for laser-only observations)."""
    learning_starts: int = 5_000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = -1
    ent_coef: str | float = "auto"
    net_arch: tuple[int, ...] = (256, 256)
    CHECKS: ClassVar[dict[str, _Check]] = {
        **SB3Params.CHECKS,
        "buffer_size": _integer(1),
        "learning_starts": _integer(0),
        "batch_size": _integer(1),
        "tau": _number(0.0, 1.0),
        "gamma": _number(0.0, 1.0),
        "train_freq": _integer(1),
        "gradient_steps": _integer(1, -1),
        "ent_coef": _sac_ent_coef,
        "net_arch": _layers,
    }


ALGORITHMS: dict[str, type[SB3Params]] = {"ppo": PPOParams, "sac": SACParams}
"""Algorithm name -> its hyper-parameter dataclass."""


def _sb3_class(algo: str):
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


@dataclass(frozen=True)
class TrainConfig:
    """One training run. Unknown keys (:meth:`from_dict`) and unknown hyper-parameters are errors."""

    algo: str = "ppo"
    """``"ppo"`` or ``"sac"``."""
    env_id: str = DEFAULT_ENV_ID
    world: str | None = None
    """World name or file (None: the id's world)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Env options, e.g. ``{"uncertainty": "laplace"}``."""
    total_steps: int = 200_000
    """Env steps of the whole run (all envs together), resumes included."""
    n_envs: int = 16
    seed: int = 0
    """Seeds the networks, the algorithm and the training envs (env i: seed + i)."""
    normalize: bool = True
    """VecNormalize: running reward normalisation for PPO (and observations with ``normalize_obs``)."""
    normalize_obs: bool = False
    """Running observation normalisation too. Off by default: the task presets already scale every channel to
    [0, 1], and standardising lidar beams that sit at max range for thousands of steps turns their first return
    into a +-10 outlier; measured on the room preset (PPO, 16 envs, 200k steps, collisions not ending the
    episode): 2-10% success with it, 90% without."""
    eval_every: int = 50_000
    """Env steps between evaluations (0: only the final one)."""
    eval_episodes: int = 20
    eval_seed: int = 10_000
    """Evaluation episode i resets with eval_seed + i: the same tasks at every evaluation."""
    checkpoint_every: int = 50_000
    """Env steps between checkpoints (0: only the final one)."""
    keep_checkpoints: int = 2
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    """Overrides of :class:`PPOParams` / :class:`SACParams` fields."""
    map_wrapper: dict[str, Any] | None = None
    """Arguments of the uncertainty-map wrapper (:mod:`uncertnav_env.envs.map_wrapper`; ``{}``: its defaults) to add
    the ``"map"`` image to the observations of training and evaluation; None: no map."""
    tensorboard: bool = True
    torch_threads: int = 1
    """torch threads of the policy updates; the rollouts' forwards of a few observations always run on one
    (thread hand-off costs more than it saves there). Two pay off only on an otherwise idle machine
    (``benchmarks/rl_throughput.py``)."""
    processes: int = 1
    """Worker processes the training robots are split over (:class:`uncertnav_env.envs.sb3.SB3ProcessVecEnv`):
    their physics and lidar run on that many cores while the learner waits; results equal one process's. Slower
    than one process on a 2-core machine (``benchmarks/rl_throughput.py``); for machines with cores to spare."""
    numba_threads: int = 1
    """Threads of the training vector env's batched lidar kernel and network forward (its ``threads``). One by
    default: on a busy 2-core machine the parallel kernel ran 8 robots at 735 env-steps/s with two threads
    against 8,000 with one; on an idle one two are faster (``benchmarks/rl_throughput.py``)."""

    def __post_init__(self):
        if self.algo not in ALGORITHMS:
            raise ValueError(f"algo: expected one of {', '.join(ALGORITHMS)}, got {self.algo!r}")
        for name in (
            "total_steps",
            "n_envs",
            "eval_episodes",
            "keep_checkpoints",
            "torch_threads",
            "numba_threads",
            "processes",
        ):
            _int(name, getattr(self, name), 1)
        for name in ("eval_every", "checkpoint_every"):
            _int(name, getattr(self, name), 0)
        _int("seed", self.seed, 0)
        _int("eval_seed", self.eval_seed, 0)
        params = self.params()  # unknown, ill-typed or out-of-range hyper-parameters fail here
        if isinstance(params, PPOParams) and params.n_steps * self.n_envs < 2:
            product = f"{params.n_steps} * {self.n_envs}"
            raise HyperparameterError("n_steps", f"n_steps * n_envs must be > 1 (SB3's PPO), got {product}")

    def params(self) -> SB3Params:
        """The algorithm's hyper-parameters with :attr:`hyperparameters` applied (:class:`HyperparameterError`
        for an unknown or bad one)."""
        cls = ALGORITHMS[self.algo]
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(self.hyperparameters) - names)
        if unknown:
            raise HyperparameterError(
                unknown[0],
                f"unknown {self.algo} hyper-parameter (known: {', '.join(sorted(names))})",
                f"hyperparameters: unknown {self.algo} hyper-parameter(s) {', '.join(map(repr, unknown))} "
                f"(known: {', '.join(sorted(names))})",
            )
        hp = dict(self.hyperparameters)
        if isinstance(hp.get("net_arch"), list):
            hp["net_arch"] = tuple(hp["net_arch"])
        return cls(**hp)

    def to_dict(self) -> dict[str, Any]:
        return to_jsonable(asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config") -> TrainConfig:
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{source}: unknown field(s) {', '.join(map(repr, unknown))}")
        return cls(**data)


def _int(name: str, value: Any, low: int) -> None:
    if not is_int(value) or value < low:
        raise ValueError(f"{name}: expected an int >= {low}, got {value!r}")


# ---------------------------------------------------------------------------------------------------------
# Environments


def make_training_env(config: TrainConfig):
    """SB3 ``VecEnv`` of ``config.n_envs`` robots of ``config.env_id`` with its env options: the native batched
    vector env (:func:`uncertnav_env.envs.sb3.sb3_vec_env`, one lidar call and one network forward for all
    robots of a process, on ``numba_threads`` threads, split over ``processes`` worker processes), with the
    uncertainty-map vector wrapper when ``map_wrapper`` is given, under SB3's ``VecMonitor``; robot i is seeded
    with ``seed + i`` at the first reset. ValueError naming the option for an unknown id or env option."""
    from stable_baselines3.common.vec_env import VecMonitor

    from uncertnav_env.envs.sb3 import sb3_vec_env

    env_kwargs = _env_kwargs(config)
    check_env_options(config.env_id, env_kwargs)
    venv = sb3_vec_env(config.env_id, config.n_envs, config.map_wrapper, config.processes,
                       threads=config.numba_threads, **env_kwargs)  # fmt: skip
    venv = VecMonitor(venv)
    venv.seed(config.seed)
    return venv


def make_evaluation_env(
    config: TrainConfig, env_id: str | None = None, world: str | None = None, env_kwargs=None
):
    """The single env a run is evaluated on: its id, world and options (without curriculum) unless given,
    with its map wrapper."""
    from uncertnav_env.envs.map_wrapper import UncertaintyMapWrapper

    env_id = env_id or config.env_id
    kwargs = dict(config.env_kwargs) if env_kwargs is None else dict(env_kwargs)
    world = world if world is not None else config.world
    if world is not None:
        kwargs["world"] = world
    kwargs = evaluation_env_kwargs(env_id, kwargs)
    env = make_env(env_id, **kwargs)
    if config.map_wrapper is not None:
        env = UncertaintyMapWrapper(env, **config.map_wrapper)
    return env, {"env_id": env_id, "env_kwargs": to_jsonable(kwargs)}


def _env_kwargs(config: TrainConfig) -> dict[str, Any]:
    kwargs = dict(config.env_kwargs)
    if config.world is not None:
        kwargs["world"] = config.world
    return kwargs


def evaluation_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The training env options for evaluation: without a curriculum (the full goal-distance band)."""
    import gymnasium as gym

    from uncertnav_env.evaluation import registered_id

    kwargs = dict(env_kwargs)
    spec_kwargs = gym.spec(registered_id(env_id)).kwargs
    if kwargs.get("curriculum", spec_kwargs.get("curriculum", False)):
        kwargs["curriculum"] = False
    return kwargs


# ---------------------------------------------------------------------------------------------------------
# Checkpoints


class CheckpointError(ValueError):
    """A missing, incomplete or corrupt checkpoint (the message names the file)."""


class TrainedPolicy:
    """A trained SB3 model with its observation normalisation: ``predict(obs)`` as SB3, ``policy(obs)`` an action."""

    def __init__(self, model, vec_normalize=None, name: str = "model"):
        self.model, self.vec_normalize, self.name = model, vec_normalize, name
        self.observation_space, self.action_space = model.observation_space, model.action_space

    def predict(self, obs, deterministic: bool = True):
        if self.vec_normalize is not None:
            obs = self.vec_normalize.normalize_obs(obs)
        return self.model.predict(obs, deterministic=deterministic)

    def __call__(self, obs) -> np.ndarray:
        return self.predict(obs)[0]


def _read_json(path: Path, what: str) -> dict[str, Any]:
    if not path.is_file():
        raise CheckpointError(f"{what}: {path} does not exist")
    data = read_json_file(
        path, error=lambda source, _, message: CheckpointError(f"{what}: {source}: {message}")
    )
    if not isinstance(data, dict):
        raise CheckpointError(f"{what}: {path} is not a JSON object")
    return data


def checkpoint_dir(path: str | os.PathLike[str]) -> Path:
    """The checkpoint folder of ``path``: a run folder (its ``checkpoints/latest.json``) or a checkpoint folder."""
    path = Path(path)
    if (path / "state.json").is_file():
        return path
    if not path.exists():
        raise CheckpointError(f"checkpoint: {path} does not exist")
    latest = path / "checkpoints" / "latest.json"
    name = _read_json(latest, "checkpoint").get("checkpoint")
    if not isinstance(name, str):
        raise CheckpointError(f"checkpoint: {latest} has no 'checkpoint' entry")
    folder = latest.parent / name
    if not _CHECKPOINT_NAME.fullmatch(name) or folder.resolve().parent != latest.parent.resolve():
        raise CheckpointError(
            f"checkpoint: {latest} names {name!r}, not a checkpoint folder (step_NNNNNNNNN) inside {latest.parent}"
        )
    return folder


def load_checkpoint(path: str | os.PathLike[str], venv=None, device: str = "cpu"):
    """``(model, vec_normalize or None, state)`` of the checkpoint at ``path`` (run or checkpoint folder);
    with ``venv`` the model and the normalisation are attached to it (to continue training).

    Raises :class:`CheckpointError` naming the file when a file is missing or corrupt."""
    folder = checkpoint_dir(path)
    state = _read_json(folder / "state.json", "checkpoint")
    try:
        config = TrainConfig.from_dict(state["config"], f"{folder / 'state.json'}: config")
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint: {folder / 'state.json'} has no valid config ({exc})") from exc
    model_path = folder / "model.zip"
    if not model_path.is_file():
        raise CheckpointError(f"checkpoint: {model_path} does not exist")
    vec_normalize = None
    if config.normalize:
        stats = folder / "vecnormalize.pkl"
        if not stats.is_file():
            raise CheckpointError(f"checkpoint: {stats} does not exist")
        try:
            vec_normalize = pickle.loads(stats.read_bytes())
        except Exception as exc:  # a truncated or foreign pickle raises many kinds of error
            raise CheckpointError(f"checkpoint: {stats} is corrupt ({type(exc).__name__}: {exc})") from exc
        if venv is not None:
            vec_normalize.set_venv(venv)
            venv = vec_normalize
        else:
            vec_normalize.training = False
    try:
        model = _sb3_class(config.algo).load(model_path, env=venv, device=device)
    except Exception as exc:  # SB3 raises zipfile, pickle, torch and key errors on a damaged file
        raise CheckpointError(
            f"checkpoint: {model_path} is not a readable SB3 {config.algo} model ({type(exc).__name__}: {exc})"
        ) from exc
    return model, vec_normalize, state


def load_policy(path: str | os.PathLike[str]) -> TrainedPolicy:
    """The trained policy of a run or checkpoint folder, ready for :func:`uncertnav_env.evaluation.evaluate`."""
    model, vec_normalize, state = load_checkpoint(path)
    return TrainedPolicy(model, vec_normalize, f"{state['config']['algo']}@{state['step']}")


# ---------------------------------------------------------------------------------------------------------
# Training


class _Run:
    """The files of one run folder and the periodic work (evaluation, checkpoints) of a training."""

    def __init__(self, out: Path, config: TrainConfig, evaluations: list[dict[str, Any]]):
        self.out, self.config, self.evaluations = out, config, evaluations
        self.overhead_s = 0.0
        """Wall time [s] spent in evaluations and checkpoints."""
        self.eval_env, self.eval_setup = make_evaluation_env(config)

    def evaluate(self, model, vec_normalize, step: int, final: bool = False) -> Evaluation:
        t0 = time.perf_counter()
        policy = TrainedPolicy(model, vec_normalize, f"{self.config.algo}@{step}")  # normalize_obs: no update
        result = evaluate_env(
            policy,
            self.eval_env,
            episodes=self.config.eval_episodes,
            seed=self.config.eval_seed,
            setup={**self.eval_setup, "step": step},
        )
        result.write(self.out / "eval" / ("final" if final else f"step_{step:09d}"))
        summary = result.summary()
        self.evaluations = [e for e in self.evaluations if e["step"] != step] + [{"step": step, **summary}]
        atomic_write_text(
            self.out / "evaluations.json", json.dumps(to_jsonable(self.evaluations), indent=1) + "\n"
        )
        atomic_write_text(self.out / "evaluations.csv", _curve_csv(self.evaluations))
        self.overhead_s += time.perf_counter() - t0
        return result

    def checkpoint(self, model, vec_normalize, step: int) -> Path:
        t0 = time.perf_counter()
        folder = self.out / "checkpoints" / f"step_{step:09d}"
        buf = io.BytesIO()
        model.save(buf)
        atomic_write_bytes(folder / "model.zip", buf.getvalue())
        if vec_normalize is not None:
            atomic_write_bytes(folder / "vecnormalize.pkl", pickle.dumps(vec_normalize))
        state = {"step": step, "config": self.config.to_dict(), "evaluations": self.evaluations}
        atomic_write_text(folder / "state.json", json.dumps(to_jsonable(state), indent=1) + "\n")
        latest = self.out / "checkpoints" / "latest.json"
        atomic_write_text(latest, json.dumps({"checkpoint": folder.name, "step": step}) + "\n")
        old = sorted(
            p
            for p in latest.parent.iterdir()
            if _CHECKPOINT_NAME.fullmatch(p.name) and p.is_dir() and not p.is_symlink() and p != folder
        )
        for stale in old[: max(0, len(old) - (self.config.keep_checkpoints - 1))]:
            shutil.rmtree(stale, ignore_errors=True)
        self.overhead_s += time.perf_counter() - t0
        return folder

    def close(self) -> None:
        self.eval_env.close()


def _curve_csv(evaluations: list[dict[str, Any]]) -> str:
    rows = []
    for e in evaluations:
        row = {"step": e["step"]}
        for key in ("success", "collision", "timeout"):
            row[f"{key}_rate"] = e[key]["rate"]
            row[f"{key}_ci95_low"], row[f"{key}_ci95_high"] = e[key]["ci95"]
        for key in ("spl", "cost", "length", "return"):
            row[f"{key}_mean"] = e[key]["mean"]
        for name, r in e["collision_by_obstacle"].items():
            row[f"collision_rate/{name}"] = r["rate"]
        rows.append(row)
    columns = list(dict.fromkeys(k for row in rows for k in row))
    return csv_text(
        [{k: row.get(k, 0.0 if k.startswith("collision_rate/") else "") for k in columns} for row in rows],
        columns,
    )


def _tensorboard_available() -> bool:
    return importlib.util.find_spec("tensorboard") is not None


def phase_threads_callback(update_threads: int):
    """An SB3 callback that runs the rollouts on one torch thread (forwards of ``n_envs`` observations) and
    the updates on ``update_threads``."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    class PhaseThreads(BaseCallback):
        def _on_rollout_start(self) -> None:
            torch.set_num_threads(1)

        def _on_rollout_end(self) -> None:
            torch.set_num_threads(update_threads)

        def _on_step(self) -> bool:
            return True

    return PhaseThreads()


def _callback(run: _Run, progress: bool, deadline: float):
    from stable_baselines3.common.callbacks import BaseCallback

    config = run.config

    class RunCallback(BaseCallback):
        """Progress bar, periodic evaluation and checkpoints at multiples of their intervals."""

        pbar = None

        def _on_training_start(self) -> None:
            from tqdm import tqdm

            done = self.model.num_timesteps
            self.pbar = tqdm(total=config.total_steps, initial=done, unit="step", disable=not progress)
            self.next_eval = _next_multiple(done, config.eval_every)
            self.next_checkpoint = _next_multiple(done, config.checkpoint_every)

        def _on_step(self) -> bool:
            n = self.num_timesteps
            self.pbar.update(n - self.pbar.n)
            vec_normalize = self.model.get_vec_normalize_env()
            if n >= self.next_eval and n < config.total_steps:
                s = run.evaluate(self.model, vec_normalize, n).summary()
                self.logger.record("eval/success_rate", s["success"]["rate"])
                self.logger.record("eval/collision_rate", s["collision"]["rate"])
                self.logger.record("eval/spl", s["spl"]["mean"])
                self.logger.record("eval/mean_length", s["length"]["mean"])
                for name, r in s["collision_by_material"].items():
                    self.logger.record(f"eval/collision_rate_{name}", r["rate"])
                self.logger.dump(n)
                self.pbar.set_postfix(
                    success=f"{s['success']['rate']:.2f}", collision=f"{s['collision']['rate']:.2f}"
                )
                self.next_eval = _next_multiple(n, config.eval_every)
            if n >= self.next_checkpoint and n < config.total_steps:
                run.checkpoint(self.model, vec_normalize, n)
                self.next_checkpoint = _next_multiple(n, config.checkpoint_every)
            return time.perf_counter() < deadline  # False stops the training (time limit)

        def _on_training_end(self) -> None:
            if self.pbar is not None:
                self.pbar.close()

    return RunCallback()


def _next_multiple(done: int, every: int) -> int | float:
    return math.inf if every == 0 else (done // every + 1) * every


def _run_config(config: TrainConfig | None, out: Path, resume: bool) -> tuple[TrainConfig, Path | None]:
    """The run's config and, for a resume, its checkpoint folder (checked against ``config``; None: the run
    stopped before its first checkpoint and starts again from step 0). A new run needs an empty or new folder
    (one with ``config.json`` or ``checkpoints/`` is a run); a resume, a run short of its ``total_steps``."""
    config_path = out / "config.json"
    check_entries(out, RUN_ENTRIES, RUN_FILES)
    if resume:
        saved = TrainConfig.from_dict(_read_json(config_path, "--resume"), str(config_path))
        if config is not None and config != saved:
            diff = [f.name for f in fields(TrainConfig) if getattr(config, f.name) != getattr(saved, f.name)]
            raise ValueError(
                f"--resume: {', '.join(diff)} differ(s) from the run's {config_path} (a resume continues the same "
                "run; start a new one in another folder)"
            )
        if not (out / "checkpoints").exists():
            return saved, None
        folder = checkpoint_dir(out)
        step = _read_json(folder / "state.json", "checkpoint").get("step")
        if isinstance(step, int) and step >= saved.total_steps:
            raise ValueError(
                f"--resume: {out} is a finished run ({step} of {saved.total_steps} env steps in {folder.name}); "
                "nothing to resume, nothing changed"
            )
        return saved, folder
    if config is None:
        raise ValueError("config: a new run needs a TrainConfig")
    held = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if {"config.json", "checkpoints"} & set(held):
        raise ValueError(
            f"--out {out}: already holds a run (resume it with --resume, or choose another folder)"
        )
    if held:
        raise ValueError(f"--out {out}: holds {', '.join(held)}; a new run needs an empty or new folder")
    return config, None


def _model(config: TrainConfig, venv, out: Path, folder: Path | None):
    """``(model, evaluations so far)``: restored from checkpoint ``folder``, or new (``config.json`` written)
    under reward (and, with ``normalize_obs``, observation) normalisation."""
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    if folder is not None:
        model, _, state = load_checkpoint(folder, venv)
        set_random_seed(config.seed + model.num_timesteps)
        model.get_env().seed(config.seed + model.num_timesteps)
        return model, [e for e in state.get("evaluations", []) if e["step"] <= state["step"]]
    atomic_write_text(out / "config.json", json.dumps(config.to_dict(), indent=1) + "\n")
    if config.normalize:
        keys = [k for k, space in venv.observation_space.spaces.items() if space.dtype != np.uint8]
        venv = VecNormalize(  # images (the map) stay uint8 for the CNN
            venv,
            norm_obs=config.normalize_obs,
            norm_obs_keys=keys,
            norm_reward=config.algo == "ppo",
            gamma=config.params().gamma,
        )
    model = _sb3_class(config.algo)(
        "MultiInputPolicy", venv, seed=config.seed, device="cpu", verbose=0, **config.params().sb3_kwargs()
    )
    return model, []


def _set_logger(model, config: TrainConfig, out: Path) -> None:
    """SB3 logs of this session in ``logs/part_K`` (CSV, and TensorBoard where installed)."""
    from stable_baselines3.common.logger import configure

    formats = ["csv"]
    if config.tensorboard:
        if _tensorboard_available():
            formats.append("tensorboard")
        else:
            warnings.warn(
                "uncertnav-rl: tensorboard is not installed (pip install -e '.[rl]'): CSV logs only",
                stacklevel=4,
            )
    parts = sorted((out / "logs").glob("part_*")) if (out / "logs").is_dir() else []
    model.set_logger(configure(str(out / "logs" / f"part_{len(parts)}"), formats))


def train(
    config: TrainConfig | None,
    out_dir: str | os.PathLike[str],
    *,
    resume: bool = False,
    progress: bool = True,
    time_limit_s: float | None = None,
) -> dict[str, Any]:
    """Train ``config.algo`` on ``config.env_id`` into the run folder ``out_dir`` (layout: module docstring);
    returns the content of ``train.json``.

    With ``resume`` the run continues from its last checkpoint with the run's own ``config.json`` (``config``
    may be None, else must equal it) to the same ``total_steps``. Without it, ``out_dir`` must not hold a run
    already. Raises :class:`CheckpointError` naming the file for a missing or corrupt checkpoint and ValueError
    naming the option for unknown env options or hyper-parameters.

    ``time_limit_s`` [s] stops the training early (then final evaluation and checkpoint as usual; ``train.json``
    says ``"stopped": "time_limit"``, and ``--resume`` continues to ``total_steps``).

    ``out_dir`` is locked for the whole training (:class:`~uncertnav_env.outpaths.OutputLock`: a second one
    raises :class:`~uncertnav_env.outpaths.OutputLocked`); its parent folder must exist, and a folder holding
    anything but run files is refused (:class:`~uncertnav_env.outpaths.OutputPathError`)."""
    out = check_folder(out_dir, RUN_ENTRIES, RUN_FILES)
    with OutputLock(out, "uncertnav-rl train"):
        return _train(config, out, resume, progress, time_limit_s)


def _train(
    config: TrainConfig | None, out: Path, resume: bool, progress: bool, time_limit_s: float | None
) -> dict[str, Any]:
    """:func:`train` in the locked run folder ``out``."""
    import numba
    import torch

    config, folder = _run_config(config, out, resume)
    torch.set_num_threads(config.torch_threads)
    numba.set_num_threads(min(config.numba_threads, numba.config.NUMBA_NUM_THREADS))
    venv = make_training_env(config)
    model, evaluations = _model(config, venv, out, folder)
    _set_logger(model, config, out)
    run = _Run(out, config, evaluations)
    start_step, t0 = model.num_timesteps, time.perf_counter()
    callback = _callback(run, progress, t0 + (math.inf if time_limit_s is None else time_limit_s))
    try:
        remaining = config.total_steps - model.num_timesteps
        if remaining > 0:
            model.learn(
                remaining,
                callback=[callback, phase_threads_callback(config.torch_threads)],
                reset_num_timesteps=folder is None,
                log_interval=1,
            )
        wall, learn_s = time.perf_counter() - t0, time.perf_counter() - t0 - run.overhead_s
        vec_normalize = model.get_vec_normalize_env()
        step = model.num_timesteps
        final = run.evaluate(model, vec_normalize, step, final=True)
        run.checkpoint(model, vec_normalize, step)
    finally:
        callback.on_training_end()  # the progress bar ends before any message, also after Ctrl-C
        run.close()
        model.get_env().close()
    result = {
        "config": config.to_dict(),
        "steps": step,
        "stopped": "total_steps" if step >= config.total_steps else "time_limit",
        "steps_this_session": step - start_step,
        "wall_s_this_session": wall,
        "training_s_this_session": learn_s,
        "env_steps_per_s": (step - start_step) / learn_s if learn_s > 0 else None,
        "final_evaluation": final.summary(),
        "provenance": env_provenance(config.env_id, _env_kwargs(config)),
    }
    atomic_write_text(out / "train.json", json.dumps(to_jsonable(result), indent=1) + "\n")
    return result


def evaluate_run(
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
    """Evaluate the trained policy of a run or checkpoint folder; the env id, world and env options default to
    the run's (without curriculum), ``seed`` to its ``eval_seed``. Sets torch's thread count to the run's
    ``torch_threads`` (1 by default: one-observation forwards are 10x slower with two threads on a busy
    2-core machine)."""
    import torch

    policy = load_policy(path)
    state = _read_json(checkpoint_dir(path) / "state.json", "checkpoint")
    config = TrainConfig.from_dict(state["config"])
    torch.set_num_threads(config.torch_threads)  # one-observation forwards: extra threads only add overhead
    env, setup = make_evaluation_env(config, env_id, world, env_kwargs)
    try:
        return evaluate_env(
            policy,
            env,
            episodes=episodes,
            seed=config.eval_seed if seed is None else seed,
            deterministic=deterministic,
            progress=progress,
            setup=setup,
        )
    finally:
        env.close()


# ---------------------------------------------------------------------------------------------------------
# Command line

_TRAIN_OPTIONS = {  # option -> (TrainConfig field, type, help)
    "--algo": ("algo", str, "ppo or sac (default ppo)"),
    "--steps": ("total_steps", int, "env steps of the run, all envs together (default 200000)"),
    "--n-envs": ("n_envs", int, "parallel envs (default 16)"),
    "--seed": ("seed", int, "training seed (default 0)"),
    "--eval-every": ("eval_every", int, "env steps between evaluations, 0: final only (default 50000)"),
    "--eval-episodes": ("eval_episodes", int, "episodes per evaluation (default 20)"),
    "--eval-seed": ("eval_seed", int, "evaluation episode i resets with EVAL_SEED + i (default 10000)"),
    "--checkpoint-every": (
        "checkpoint_every",
        int,
        "env steps between checkpoints, 0: final only (default 50000)",
    ),
    "--keep-checkpoints": ("keep_checkpoints", int, "checkpoints kept (default 2)"),
    "--torch-threads": ("torch_threads", int, "torch threads (default 1)"),
    "--numba-threads": ("numba_threads", int, "threads of the parallel lidar kernel (default 1)"),
    "--processes": ("processes", int, "worker processes the training robots are split over (default 1)"),
}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uncertnav-rl",
        description="Stable-Baselines3 PPO/SAC on the UncertNav ids: train (periodic evaluation, checkpoints, "
        "CSV/TensorBoard logs, --resume) and eval (a run, a checkpoint or a baseline).",
    )
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train (or --resume) a run into --out")
    t.add_argument("--out", type=Path, required=True, help="run folder")
    t.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    add_env_arguments(t, env_default=None)
    for option, (_, kind, text) in _TRAIN_OPTIONS.items():
        t.add_argument(option, type=kind, help=text)
    t.add_argument("--hp", action="append", default=[], metavar="KEY=VALUE",
                   help="hyper-parameter override, value read as YAML (repeat: --hp n_steps=128); types and ranges "
                   "are checked before anything is written")  # fmt: skip
    t.add_argument("--no-normalize", action="store_true", help="no VecNormalize (reward normalisation)")
    t.add_argument("--normalize-obs", action="store_true", help="running observation normalisation too")
    t.add_argument("--no-tensorboard", action="store_true", help="CSV logs only")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--time-limit", type=float, metavar="MINUTES",
                   help="stop this session after MINUTES of training (final evaluation and checkpoint as usual)")  # fmt: skip
    e = sub.add_parser("eval", help="evaluate a run, a checkpoint, or a baseline policy")
    src = e.add_mutually_exclusive_group(required=True)
    src.add_argument("run", nargs="?", type=Path, help="run or checkpoint folder")
    src.add_argument("--policy", help="a baseline instead of a trained model (go_to_goal, random)")
    add_env_arguments(e, env_default=None)
    add_evaluation_arguments(e, seed_default=None)
    return p


def _train_config(args: argparse.Namespace) -> dict[str, Any]:
    """The TrainConfig fields given on the command line."""
    given = {
        fld: getattr(args, option[2:].replace("-", "_")) for option, (fld, _, _) in _TRAIN_OPTIONS.items()
    }
    given = {k: v for k, v in given.items() if v is not None}
    if args.env is not None:
        given["env_id"] = args.env
    if args.world is not None:
        given["world"] = args.world
    if args.env_kwarg:
        given["env_kwargs"] = parse_env_kwargs(args.env_kwarg)
    if args.hp:
        given["hyperparameters"] = parse_env_kwargs(args.hp, option="--hp")
    if args.no_normalize:
        given["normalize"] = False
    if args.normalize_obs:
        given["normalize_obs"] = True
    if args.no_tensorboard:
        given["tensorboard"] = False
    return given


def _named_by_hp(exc: HyperparameterError, items: list[str]) -> ValueError:
    """``exc`` as ``--hp KEY=VALUE: reason`` when a ``--hp`` item gave the value (the last such item wins)."""
    given = [item for item in items if item.partition("=")[0].strip() == exc.key]
    return ValueError(f"--hp {given[-1]}: {exc.reason}") if given else exc


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    try:
        if args.command == "train":
            given = _train_config(args)
            try:  # before anything is written: a bad hyper-parameter names its --hp option
                if args.resume:
                    saved = TrainConfig.from_dict(_read_json(args.out / "config.json", "--resume"))
                    config = replace(saved, **given)
                else:
                    config = TrainConfig(**given)
            except HyperparameterError as exc:
                raise _named_by_hp(exc, args.hp) from None
            limit = None if args.time_limit is None else 60.0 * args.time_limit
            try:
                result = train(
                    config, args.out, resume=args.resume, progress=not args.no_progress, time_limit_s=limit
                )
            except KeyboardInterrupt:
                print(f"uncertnav-rl: {_interrupted(args.out)}", file=sys.stderr)
                return 130
            s = result["final_evaluation"]
            print(
                f"{result['steps']} steps ({result['env_steps_per_s'] or 0:.0f} env-steps/s of training this session); final "
                f"evaluation: success {s['success']['rate']:.1%}, collision {s['collision']['rate']:.1%}; "
                f"run folder {args.out}"
            )
            return 0
        out = None if args.out is None else check_file(args.out)  # a file prefix: OUT.json, OUT.csv, ...
        with contextlib.nullcontext() if out is None else OutputLock(out, "uncertnav-rl eval"):
            kwargs = parse_env_kwargs(args.env_kwarg) if args.env_kwarg else None
            if args.policy is not None:
                result = evaluate(
                    args.policy,
                    args.env or DEFAULT_ENV_ID,
                    world=args.world,
                    env_kwargs=kwargs,
                    episodes=args.episodes,
                    seed=0 if args.seed is None else args.seed,
                    deterministic=not args.stochastic,
                    progress=sys.stderr.isatty(),
                )
            else:
                result = evaluate_run(
                    args.run,
                    env_id=args.env,
                    world=args.world,
                    env_kwargs=kwargs,
                    episodes=args.episodes,
                    seed=args.seed,
                    deterministic=not args.stochastic,
                    progress=sys.stderr.isatty(),
                )
            report(result, out)
    except (ValueError, TypeError, OSError) as exc:
        p.error(str(exc))
    return 0


def _interrupted(out: Path) -> str:
    """What ``uncertnav-rl train`` says when Ctrl-C stops it: where the last checkpoint is, how to go on."""
    if not (out / "config.json").is_file():
        return f"interrupted before the run began; nothing written to {out}"
    resume = f"`uncertnav-rl train --out {out} --resume`"
    try:
        folder = checkpoint_dir(out)
        step = _read_json(folder / "state.json", "checkpoint")["step"]
    except (CheckpointError, KeyError):
        return f"interrupted before the first checkpoint; {resume} starts the run again from step 0"
    return f"interrupted; last checkpoint {folder} (step {step}); continue with {resume}"


if __name__ == "__main__":
    raise SystemExit(main())
