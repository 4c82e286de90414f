"""The configuration of a training run: the Stable-Baselines3 hyper-parameters of PPO, SAC and sb3-contrib's
RecurrentPPO (:class:`PPOParams`, :class:`SACParams`, :class:`RecurrentPPOParams`, each field checked for type and
range before any training; :data:`ALGORITHMS` names them) and
:class:`TrainConfig`, the run's env, budget [env steps], seeds, evaluation and checkpoint intervals [env steps]
and threads. A bad value is a ValueError naming the field (:class:`HyperparameterError` for a hyper-parameter)."""

from __future__ import annotations

import contextlib
import importlib
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from typing import Any, ClassVar

from uncertnav_env.evaluation import DEFAULT_ENV_ID, to_jsonable
from uncertnav_env.validate import is_int, is_number


class HyperparameterError(ValueError):
    """A bad hyper-parameter: ``key`` names it, ``reason`` says what is wrong with its value (the message:
    ``hyperparameters: KEY: REASON`` unless ``message`` is given)."""

    def __init__(self, key: str, reason: str, message: str | None = None):
        self.key, self.reason = key, reason
        super().__init__(message or f"hyperparameters: {key}: {reason}")


_Check = Callable[[Any], str | None]
"""A hyper-parameter's check: None for a good value, else why it is not."""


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
        ok = is_int(value) and (value >= low or value in also)
        return None if ok else f"expected {wanted}, {_got(value)}"

    return check


def _number(low: float, high: float = math.inf, *, above: bool = True) -> _Check:
    """A finite number in ``(low, high]`` (``[low, high]`` unless ``above``)."""
    if high == math.inf:
        wanted = f"a finite number {'>' if above else '>='} {low:g}"
    else:
        wanted = f"a number in {'(' if above else '['}{low:g}, {high:g}]"

    def check(value: Any) -> str | None:
        ok = is_number(value) and (value > low if above else value >= low) and value <= high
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
    """What the hyper-parameters of every algorithm share; a subclass adds its own fields, among them
    ``net_arch: tuple[int, ...]`` (the hidden layers of its networks), and the check of each field in
    ``CHECKS`` (types and ranges: a bad value is a :class:`HyperparameterError` before any training). An SB3
    algorithm's subclass names its class in ``SB3_CLASS`` (module, name) and its policy in ``POLICY``."""

    learning_rate: float = 3e-4
    """Adam step size of every network (SB3's default for PPO and SAC)."""
    CHECKS: ClassVar[dict[str, _Check]] = {"learning_rate": _number(0.0)}
    SB3_CLASS: ClassVar[tuple[str, str] | None] = None
    """``(module, class name)`` of the algorithm (None: not an SB3 algorithm)."""
    POLICY: ClassVar[str] = "MultiInputPolicy"
    """The SB3 policy of the Dict observations."""
    POLICY_KWARGS: ClassVar[tuple[str, ...]] = ("net_arch",)
    """The fields passed in ``policy_kwargs`` rather than to the algorithm."""

    def __post_init__(self) -> None:
        for f in fields(self):
            reason = self.CHECKS[f.name](getattr(self, f.name))
            if reason is not None:
                raise HyperparameterError(f.name, reason)

    def sb3_kwargs(self) -> dict[str, Any]:
        """The algorithm's keyword arguments: the fields, those of ``POLICY_KWARGS`` in ``policy_kwargs``
        (``net_arch`` as a list)."""
        kwargs = asdict(self)
        policy = {name: kwargs.pop(name) for name in self.POLICY_KWARGS}
        kwargs["policy_kwargs"] = {**policy, "net_arch": list(policy["net_arch"])}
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
    SB3_CLASS: ClassVar[tuple[str, str] | None] = ("stable_baselines3", "PPO")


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
    SB3_CLASS: ClassVar[tuple[str, str] | None] = ("stable_baselines3", "SAC")


@dataclass(frozen=True)
class RecurrentPPOParams(PPOParams):
    """sb3-contrib's RecurrentPPO (``MultiInputLstmPolicy``): PPO's hyper-parameters and defaults, with an LSTM
    between the observation features and the policy and value MLPs (``net_arch``; a separate LSTM for each).
    The LSTM state is carried through each env's episode and reset at its start; minibatches of ``batch_size``
    steps are cut into whole per-env sequences of the rollout."""

    lstm_hidden_size: int = 64
    """Units of each LSTM layer. sb3-contrib's default, 256, halves the throughput: 343 against 692 env-steps/s
    with 64 (floor preset, 16 robots, one torch thread, a busy 2-core machine)."""
    n_lstm_layers: int = 1
    CHECKS: ClassVar[dict[str, _Check]] = {
        **PPOParams.CHECKS,
        "lstm_hidden_size": _integer(1),
        "n_lstm_layers": _integer(1),
    }
    SB3_CLASS: ClassVar[tuple[str, str] | None] = ("sb3_contrib", "RecurrentPPO")
    POLICY: ClassVar[str] = "MultiInputLstmPolicy"
    POLICY_KWARGS: ClassVar[tuple[str, ...]] = ("net_arch", "lstm_hidden_size", "n_lstm_layers")


ALGORITHMS: dict[str, type[SB3Params]] = {
    "ppo": PPOParams,
    "sac": SACParams,
    "recurrent-ppo": RecurrentPPOParams,
}
"""Algorithm name -> its hyper-parameter dataclass (whose ``SB3_CLASS`` and ``POLICY`` say what trains it)."""
INSTALL_RL = 'pip install -e ".[rl]"'
"""The install command of the SB3 algorithms' packages."""


def sb3_class(algo: str):
    """The Stable-Baselines3 (or sb3-contrib) class of ``algo`` (a key of :data:`ALGORITHMS`); ValueError naming
    ``algo``, the missing package and :data:`INSTALL_RL` where its package does not import."""
    module, name = ALGORITHMS[algo].SB3_CLASS
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError as exc:
        package = module.replace("_", "-")
        raise ValueError(f"algo {algo!r}: needs {package}, which is not installed ({INSTALL_RL})") from exc


def build_params(cls: type, hyperparameters: dict[str, Any], algo: str) -> Any:
    """``cls`` (a hyper-parameter dataclass of ``algo``) with ``hyperparameters`` applied; an unknown name is a
    :class:`HyperparameterError` listing the known ones (the one check of the SB3 and RLlib configs)."""
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(hyperparameters) - names)
    if unknown:
        raise HyperparameterError(
            unknown[0],
            f"unknown {algo} hyper-parameter (known: {', '.join(sorted(names))})",
            f"hyperparameters: unknown {algo} hyper-parameter(s) {', '.join(map(repr, unknown))} "
            f"(known: {', '.join(sorted(names))})",
        )
    hp = dict(hyperparameters)
    if isinstance(hp.get("net_arch"), list):
        hp["net_arch"] = tuple(hp["net_arch"])
    return cls(**hp)


@dataclass(frozen=True)
class TrainConfig:
    """One training run. Unknown keys (:meth:`from_dict`) and unknown hyper-parameters are errors."""

    algo: str = "ppo"
    """``"ppo"``, ``"sac"`` or ``"recurrent-ppo"`` (:data:`ALGORITHMS`)."""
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
    """VecNormalize: running reward normalisation for PPO and RecurrentPPO (and observations with
    ``normalize_obs``)."""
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
    """Overrides of the fields of the algorithm's :data:`ALGORITHMS` dataclass (:class:`PPOParams`, ...)."""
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
    cost_budget: float | None = None
    """PPO-Lagrangian (:class:`uncertnav_env.rl.lagrangian.LagrangianCallback`): the allowed mean cost per
    episode (the sum of ``info["cost"]``, contact steps; with collisions ending the episode, the collision rate),
    held by a cost multiplier that adapts by dual ascent; None: plain PPO."""
    lagrangian_lr: float = 0.05
    """The multiplier's step per update and per unit of episode cost above ``cost_budget``."""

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
        if self.seed + self.total_steps >= 2**32:  # numpy seeds: a resume seeds with seed + steps done
            raise ValueError(
                f"seed: expected seed + total_steps < 2**32, got {self.seed} + {self.total_steps}"
            )
        _int("eval_seed", self.eval_seed, 0)
        if self.cost_budget is not None:
            if self.algo != "ppo":
                raise ValueError(f"cost_budget: PPO-Lagrangian needs algo 'ppo', got {self.algo!r}")
            if not is_number(self.cost_budget) or self.cost_budget < 0:
                raise ValueError(
                    f"cost_budget: expected a finite number >= 0 or None, got {self.cost_budget!r}"
                )
        if not is_number(self.lagrangian_lr) or self.lagrangian_lr <= 0:
            raise ValueError(f"lagrangian_lr: expected a finite number > 0, got {self.lagrangian_lr!r}")
        params = self.params()  # unknown, ill-typed or out-of-range hyper-parameters fail here
        if isinstance(params, PPOParams) and params.n_steps * self.n_envs < 2:
            product = f"{params.n_steps} * {self.n_envs}"
            raise HyperparameterError("n_steps", f"n_steps * n_envs must be > 1 (SB3's PPO), got {product}")

    def params(self) -> SB3Params:
        """The algorithm's hyper-parameters with :attr:`hyperparameters` applied (:class:`HyperparameterError`
        for an unknown or bad one)."""
        return build_params(ALGORITHMS[self.algo], self.hyperparameters, self.algo)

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
