"""Seeded evaluation of a navigation policy over K episodes: success, collisions by material and part, SPL,
cost, episode length, with Wilson 95% intervals; JSON and CSV output.

A policy is a callable ``obs -> action``, a Stable-Baselines3 model (anything with ``.predict(obs,
deterministic=...)``), or a baseline name of :data:`uncertnav_env.baselines.BASELINES` (``"go_to_goal"``,
``"random"``). Episode ``i`` starts with ``env.reset(seed=seed + i)``, so every policy evaluated with the same
``seed`` meets the same start, goal (and procedural floor) in episode ``i``. A recurrent model (sb3-contrib's
RecurrentPPO, :func:`is_recurrent`) has its state carried from step to step and reset at every episode start, so
an episode's result does not depend on the episodes before it.

Metrics (over the K episodes):

* **success**: the episode ended at the goal (``info["is_success"]``).
* **collision**: the episode had a contact; ``by_material`` / ``by_part`` / ``by_obstacle`` attribute each such
  episode to the material, part and material + part (``"glass pane"``, ``"wood top"``, ``"concrete wall"``) of
  its first contact (``info["collision_material"]``, ``info["collision_part"]``).
* **timeout**: neither (the time limit truncated it). With ``collision="terminate"`` (the default) the three
  add up to K; with ``"continue"`` an episode can collide and still succeed.
* **SPL** (success weighted by path length, Anderson et al. 2018): ``S * l / max(p, l)`` per episode, with
  ``p`` the length the robot drove and ``l`` the shortest path from the start to the goal on the ground truth:
  the path of :func:`uncertnav_env.planning.expert.ground_truth_planner` (navfn on every solid, lethal at the
  robot radius; one planner per world, cached), which keeps some clearance and so is a little longer than the
  geometric shortest path. Where it finds no path (a start or goal within a grid cell of an obstacle), ``l`` is
  the straight-line distance, and the count of such episodes is reported.
* **cost**: the sum of ``info["cost"]`` per episode (contact steps); **length**: steps per episode.

The command ``uncertnav-evaluate --policy go_to_goal --env UncertNavTeaching-v0 --episodes 50``
(:mod:`uncertnav_env.cli.evaluate`) runs a baseline alone.
"""

from __future__ import annotations

import csv
import difflib
import importlib
import inspect
import io
import json
import math
import os
import weakref
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.models.registry import weights_files
from uncertnav_env.provenance import provenance
from uncertnav_env.stats import Z_95, wilson_interval
from uncertnav_env.survey.methods import METHODS
from uncertnav_env.validate import is_int, short_repr

DEFAULT_ENV_ID = "UncertNavTeaching-v0"
_MAKE_KWARGS = frozenset({"max_episode_steps", "disable_env_checker"})
"""Keyword arguments ``gymnasium.make`` takes itself, on top of the env's own."""


# ---------------------------------------------------------------------------------------------------------
# Environments


def registered_id(env_id: str) -> str:
    """``env_id`` without its ``"module:"`` prefix (the module imported), or ValueError naming ``env_id``."""
    if not isinstance(env_id, str):
        raise ValueError(f"env_id: expected a registered environment id (str), got {env_id!r}")
    module, _, name = env_id.rpartition(":")
    if module:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ValueError(f"env_id: cannot import module {module!r} of {env_id!r} ({exc})") from exc
    if name not in gym.registry:
        ours = sorted(k for k in gym.registry if k.startswith("UncertNav"))
        near = difflib.get_close_matches(name, list(gym.registry), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ValueError(f"env_id: unknown environment id {env_id!r}{hint}; UncertNav ids: {', '.join(ours)}")
    return name


def check_env_options(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """ValueError naming the option when ``env_kwargs`` has a key that the env of ``env_id`` does not take, or
    when ``env_id`` is not registered."""
    spec = gym.spec(registered_id(env_id))
    entry = spec.entry_point
    creator = gym.envs.registration.load_env_creator(entry) if isinstance(entry, str) else entry
    params = inspect.signature(creator).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return  # the env takes any keyword: nothing to check here
    allowed = {n for n, p in params.items() if p.kind is not inspect.Parameter.VAR_POSITIONAL} - {"self"}
    unknown = sorted(set(env_kwargs) - allowed - _MAKE_KWARGS)
    if unknown:
        raise ValueError(
            f"env_kwargs: unknown option(s) {', '.join(map(repr, unknown))} for {env_id} "
            f"(options: {', '.join(sorted(allowed | _MAKE_KWARGS))})"
        )


def env_provenance(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """:func:`uncertnav_env.provenance.provenance` of ``gym.make(env_id, **env_kwargs)``: the weights of its
    uncertainty channels and of its waypoint map's estimator (the registered options, overridden by
    ``env_kwargs``)."""
    kwargs = {**gym.spec(registered_id(env_id)).kwargs, **env_kwargs}
    return provenance(weights_files(_estimators(kwargs), kwargs.get("weights")))


def _estimators(options: Any) -> list[str | None]:
    """The estimator names an env with these options runs (a dict of options or the env): its uncertainty
    channels and its waypoint map's estimator (``online:<name>`` or a collision-benchmark map's)."""
    get = options.get if isinstance(options, dict) else lambda key: getattr(options, key, None)
    plan = str(get("waypoint_map") or "")
    method = METHODS.get(plan)
    return [get("uncertainty"), plan.removeprefix("online:") if method is None else method.estimator]


def make_env(env_id: str = DEFAULT_ENV_ID, world: Any = None, **env_kwargs) -> gym.Env:
    """``gymnasium.make(env_id, **env_kwargs)`` (with ``world`` when given), after :func:`check_env_options`."""
    kwargs = dict(env_kwargs)
    if world is not None:
        kwargs["world"] = world
    check_env_options(env_id, kwargs)
    return gym.make(env_id, **kwargs)


# ---------------------------------------------------------------------------------------------------------
# Policies


def is_recurrent(policy: Any) -> bool:
    """Whether ``policy.predict`` takes and returns a recurrent state (SB3's ``predict(obs, state=...,
    episode_start=..., deterministic=...)``): its ``recurrent`` attribute where it has one
    (:class:`~uncertnav_env.rl.checkpoints.TrainedPolicy`), else whether it is an SB3 model whose policy network
    keeps an LSTM state (sb3-contrib's RecurrentPPO)."""
    flag = getattr(policy, "recurrent", None)
    if isinstance(flag, bool):
        return flag
    return hasattr(getattr(policy, "policy", None), "lstm_hidden_state_shape")


class RecurrentActor:
    """``obs -> action`` of a recurrent model (:func:`is_recurrent`) on one env: the state that its last
    ``predict`` returned goes into the next; :meth:`reset` starts an episode (zero state, ``episode_start``)."""

    def __init__(self, model: Any, deterministic: bool = True):
        self.model, self.deterministic = model, deterministic
        self.reset()

    def reset(self) -> None:
        self.state, self.episode_start = None, np.ones(1, dtype=bool)

    def __call__(self, obs: Any) -> np.ndarray:
        action, self.state = self.model.predict(
            obs, state=self.state, episode_start=self.episode_start, deterministic=self.deterministic
        )
        self.episode_start = np.zeros(1, dtype=bool)
        return action


def as_action_function(policy: Any, env: gym.Env, deterministic: bool = True) -> Callable[[Any], np.ndarray]:
    """``obs -> action`` for ``policy`` (callable, SB3-style model or baseline name) on ``env``; a recurrent
    model's is a :class:`RecurrentActor` (:func:`evaluate_env` resets it at every episode start).

    Raises ValueError naming ``policy`` when a model's observation or action space differs from the env's."""
    if isinstance(policy, str):
        from uncertnav_env.baselines import make_baseline

        return make_baseline(policy, env)
    if hasattr(policy, "predict"):
        for attr, space in (("observation_space", env.observation_space), ("action_space", env.action_space)):
            own = getattr(policy, attr, None)
            if own is not None and own != space:
                raise ValueError(
                    f"policy: the model's {attr} {own} does not fit the env's {space} "
                    "(evaluate with the env options it was trained with)"
                )
        if is_recurrent(policy):
            return RecurrentActor(policy, deterministic)

        def act(obs):
            return policy.predict(obs, deterministic=deterministic)[0]

        return act
    if callable(policy):
        return policy
    raise TypeError(
        f"policy: expected a callable obs -> action, a model with .predict or a baseline name, got {policy!r}"
    )


def _checked_action(action: Any, space: gym.spaces.Space) -> np.ndarray:
    a = np.asarray(action)
    if a.shape != space.shape:
        raise ValueError(
            f"policy: returned an action of shape {a.shape}, the env's action space {space} takes shape "
            f"{space.shape}"
        )
    return a


# ---------------------------------------------------------------------------------------------------------
# Shortest paths

_PLANNERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""World -> ground-truth planner (the world files' World objects are compared by identity)."""


def shortest_path_length(base_env: gym.Env, start_xy: np.ndarray, goal_xy: np.ndarray) -> tuple[float, bool]:
    """Shortest path length [m] from ``start_xy`` to ``goal_xy`` on the true map of the (unwrapped) env's current
    world, and whether the ground-truth planner found it (False: the straight-line distance)."""
    from uncertnav_env.planning.expert import ground_truth_planner

    world, robot = base_env.world, base_env.robot_config
    planner = _PLANNERS.get(world)
    if planner is None:
        planner = _PLANNERS[world] = ground_truth_planner(world, robot.radius, robot.height, margin=0.0)
    path = planner.plan(start_xy, goal_xy)
    if path is None:
        return float(math.dist(start_xy, goal_xy)), False
    return float(np.hypot(*np.diff(path, axis=0).T).sum()), True


# ---------------------------------------------------------------------------------------------------------
# Evaluation


@dataclass(frozen=True)
class EpisodeRecord:
    """One evaluated episode (lengths [m], poses (x [m], y [m], yaw [rad]))."""

    episode: int
    seed: int
    success: bool
    collision: bool
    timeout: bool
    collision_material: str
    """Material of the first contact ("" when none)."""
    collision_part: str
    """Part of the first contact ("" when none)."""
    collision_obstacle: int
    """World-file obstacle index of the first contact (-1 when none)."""
    collision_steps: int
    steps: int
    cost: float
    """Sum of ``info["cost"]``."""
    episode_return: float
    path_length: float
    shortest_path: float
    planned_shortest_path: bool
    """Whether ``shortest_path`` is the ground-truth planner's (else the straight-line distance)."""
    spl: float
    start: tuple[float, float, float]
    goal: tuple[float, float]


def _rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(k, n)
    return {"count": k, "rate": k / n if n else math.nan, "ci95": [lo, hi]}


def _mean(values: Sequence[float]) -> dict[str, float]:
    """Mean with a normal-approximation 95% interval of the mean."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return {"mean": math.nan, "std": math.nan, "ci95": [math.nan, math.nan]}
    m, s = float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0
    half = Z_95 * s / math.sqrt(v.size)
    return {"mean": m, "std": s, "ci95": [m - half, m + half]}


@dataclass(frozen=True)
class Evaluation:
    """The episodes of one evaluation and what they were run with (``setup``: env id, world, env options,
    policy, seed, episodes)."""

    setup: dict[str, Any]
    episodes: tuple[EpisodeRecord, ...]

    def summary(self) -> dict[str, Any]:
        """Rates with Wilson 95% intervals, means with normal 95% intervals (see the module docstring)."""
        eps, n = self.episodes, len(self.episodes)
        hits = [e for e in eps if e.collision]

        def by(key: Callable[[EpisodeRecord], str]) -> dict[str, Any]:
            counts = Counter(key(e) for e in hits)
            return {name: _rate(k, n) for name, k in sorted(counts.items())}

        return {
            "episodes": n,
            "success": _rate(sum(e.success for e in eps), n),
            "collision": _rate(len(hits), n),
            "timeout": _rate(sum(e.timeout for e in eps), n),
            "collision_by_material": by(lambda e: e.collision_material),
            "collision_by_part": by(lambda e: e.collision_part),
            "collision_by_obstacle": by(lambda e: f"{e.collision_material} {e.collision_part}"),
            "spl": _mean([e.spl for e in eps]),
            "spl_straight_line_fallbacks": sum(not e.planned_shortest_path for e in eps),
            "cost": _mean([e.cost for e in eps]),
            "length": _mean([e.steps for e in eps]),
            "return": _mean([e.episode_return for e in eps]),
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "uncertnav-evaluation",
            "version": 1,
            "setup": self.setup,
            "summary": self.summary(),
            "episodes": [asdict(e) for e in self.episodes],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Evaluation:
        """The evaluation of :meth:`to_dict` (a ``PATH.json`` that :meth:`write` wrote, read back); KeyError or
        TypeError for anything else."""
        return cls(
            data["setup"],
            tuple(
                EpisodeRecord(**{**e, "start": tuple(e["start"]), "goal": tuple(e["goal"])})
                for e in data["episodes"]
            ),
        )

    def summary_rows(self) -> list[dict[str, Any]]:
        """The summary as flat ``metric, value, ci95_low, ci95_high`` rows (the CSV file)."""
        rows = []
        for key, value in self.summary().items():
            if isinstance(value, int):
                rows.append({"metric": key, "value": value, "ci95_low": "", "ci95_high": ""})
            elif "count" in value or "mean" in value:
                rows.append(_row(key, value))
            else:  # by material / part / obstacle
                rows.extend(_row(f"{key}/{name}", v) for name, v in value.items())
        return rows

    def write(self, path: str | os.PathLike[str]) -> dict[str, Path]:
        """Write ``PATH.json`` (setup, summary, episodes), ``PATH.csv`` (summary rows) and
        ``PATH_episodes.csv`` (one row per episode), atomically. ``path`` may end in ``.json``."""
        path = Path(path)
        stem = path.with_suffix("") if path.suffix == ".json" else path
        out = {
            "json": stem.with_name(stem.name + ".json"),
            "csv": stem.with_name(stem.name + ".csv"),
            "episodes_csv": stem.with_name(stem.name + "_episodes.csv"),
        }
        atomic_write_text(out["json"], json.dumps(to_jsonable(self.to_dict()), indent=1) + "\n")
        atomic_write_text(
            out["csv"], csv_text(self.summary_rows(), ["metric", "value", "ci95_low", "ci95_high"])
        )
        names = [f.name for f in fields(EpisodeRecord)]
        atomic_write_text(out["episodes_csv"], csv_text([_flat(asdict(e)) for e in self.episodes], names))
        return out

    def format(self) -> str:
        """A few human-readable lines."""
        s = self.summary()

        def pct(r):
            return f"{100 * r['rate']:.1f}% [{100 * r['ci95'][0]:.1f}-{100 * r['ci95'][1]:.1f}]"

        lines = [
            f"{self.setup['policy']} on {self.setup['env_id']} ({s['episodes']} episodes, seed {self.setup['seed']})",
            f"  success {pct(s['success'])}  collision {pct(s['collision'])}  timeout {pct(s['timeout'])}",
            f"  SPL {s['spl']['mean']:.3f}  cost/episode {s['cost']['mean']:.2f}  "
            f"length {s['length']['mean']:.1f} steps  return {s['return']['mean']:.2f}",
        ]
        for name, r in s["collision_by_obstacle"].items():
            lines.append(f"  collisions with {name}: {r['count']} ({pct(r)})")
        return "\n".join(lines)


def _row(metric: str, value: dict[str, Any]) -> dict[str, Any]:
    v = value.get("rate", value.get("mean"))
    return {"metric": metric, "value": v, "ci95_low": value["ci95"][0], "ci95_high": value["ci95"][1]}


def _flat(record: dict[str, Any]) -> dict[str, Any]:
    return {
        k: " ".join(f"{x:.6g}" for x in v) if isinstance(v, tuple | list) else v for k, v in record.items()
    }


def csv_text(rows: list[dict[str, Any]], columns: list[str]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def to_jsonable(value: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, tuples to lists, NaN to None, other objects to repr."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [to_jsonable(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def _policy_name(policy: Any) -> str:
    if isinstance(policy, str):
        return policy
    return getattr(policy, "name", None) or type(policy).__name__


def evaluate_env(
    policy: Any,
    env: gym.Env,
    *,
    episodes: int = 20,
    seed: int = 0,
    deterministic: bool = True,
    progress: bool = False,
    setup: dict[str, Any] | None = None,
) -> Evaluation:
    """Evaluate ``policy`` on an existing ``env`` (the registered env, possibly wrapped) for ``episodes``
    episodes; episode ``i`` resets with ``seed + i`` (and a recurrent model's state with it). ``setup`` adds
    entries to the recorded setup."""
    if not is_int(episodes) or episodes < 1:
        raise ValueError(f"episodes: expected an int >= 1, got {short_repr(episodes)}")
    if not is_int(seed, numpy=True):
        raise ValueError(f"seed: expected an int, got {short_repr(seed)}")
    act = as_action_function(policy, env, deterministic)
    base = env.unwrapped
    made_by = provenance(weights_files(_estimators(base), getattr(base, "weights", None)))
    records = []
    iterator = range(episodes)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="evaluation", unit="episode")
    for i in iterator:
        records.append(_run_episode(act, env, base, i, int(seed) + i))
    env_id = env.spec.id if env.spec is not None else type(base).__name__
    info = {
        "env_id": env_id,
        "world": getattr(getattr(base, "world", None), "name", None),
        "policy": _policy_name(policy),
        "seed": int(seed),
        "episodes": episodes,
        "deterministic": bool(deterministic),
        "provenance": made_by,
    }
    return Evaluation({**info, **(setup or {})}, tuple(records))


def _run_episode(act: Callable, env: gym.Env, base: gym.Env, index: int, seed: int) -> EpisodeRecord:
    obs, info = env.reset(seed=seed)
    if isinstance(act, RecurrentActor):
        act.reset()
    start, goal = np.array(info["pose"], dtype=np.float64), np.array(info["goal_xy"], dtype=np.float64)
    shortest, planned = shortest_path_length(base, start[:2], goal)
    prev, driven = start[:2], 0.0
    steps, cost, ret, contacts, first = 0, 0.0, 0.0, 0, None
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(_checked_action(act(obs), env.action_space))
        steps, ret, cost = steps + 1, ret + float(reward), cost + float(info.get("cost", 0.0))
        pose = np.asarray(info["pose"], dtype=np.float64)
        driven += math.dist(prev, pose[:2])
        prev = pose[:2]
        if info["collision"]:
            contacts += 1
            if first is None:
                first = (info["collision_material"] or "", info["collision_part"] or "")
                obstacle = info["collision_obstacle"]
                first += (-1 if obstacle is None else int(obstacle),)
    success = bool(info["is_success"])
    material, part, obstacle = first if first is not None else ("", "", -1)
    spl = shortest / max(driven, shortest) if success and shortest > 0 else float(success)
    return EpisodeRecord(
        episode=index,
        seed=seed,
        success=success,
        collision=first is not None,
        timeout=not success and first is None,
        collision_material=material,
        collision_part=part,
        collision_obstacle=obstacle,
        collision_steps=contacts,
        steps=steps,
        cost=cost,
        episode_return=ret,
        path_length=driven,
        shortest_path=shortest,
        planned_shortest_path=planned,
        spl=spl,
        start=tuple(float(v) for v in start),
        goal=tuple(float(v) for v in goal),
    )


def evaluate(
    policy: Any,
    env_id: str = DEFAULT_ENV_ID,
    *,
    world: Any = None,
    env_kwargs: dict[str, Any] | None = None,
    episodes: int = 20,
    seed: int = 0,
    deterministic: bool = True,
    progress: bool = False,
) -> Evaluation:
    """Evaluate ``policy`` (callable ``obs -> action``, SB3 model, or baseline name) on
    ``gym.make(env_id, world=world, **env_kwargs)`` over ``episodes`` seeded episodes (see the module docstring).

    ``deterministic`` is passed to a model's ``predict``. Raises ValueError naming the argument for an unknown
    ``env_id``, an unknown option in ``env_kwargs``, or a ``policy`` whose actions or spaces do not fit."""
    env_kwargs = dict(env_kwargs or {})
    env = make_env(env_id, world, **env_kwargs)
    setup = {"env_id": env_id, "env_kwargs": env_kwargs}
    if world is not None:
        setup["world_argument"] = world if isinstance(world, str | os.PathLike) else repr(world)
    try:
        return evaluate_env(
            policy,
            env,
            episodes=episodes,
            seed=seed,
            deterministic=deterministic,
            progress=progress,
            setup=setup,
        )
    finally:
        env.close()


if __name__ == "__main__":  # the command moved to the command-line layer; say where instead of doing nothing
    raise SystemExit(
        "python -m uncertnav_env.evaluation: the command is now uncertnav-evaluate "
        "(python -m uncertnav_env.cli.evaluate)"
    )
