"""Finding, listing and loading pretrained policies.

Policies are looked up by name in the folders of :envvar:`UNCERTNAV_POLICIES` (a list separated by ``:``,
searched first; a name found there shadows a shipped one) and then in the package's own
:data:`SHIPPED_POLICIES_DIR`; a ``folder`` argument searches that folder alone. Each policy is a sub-folder
named after it (:mod:`uncertnav_env.policies.manifest`); hidden names (locks, a packaging in progress) are
skipped.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from uncertnav_env.policies.manifest import (
    CONFIG,
    EVALUATION,
    MANIFEST,
    NAME,
    STATS,
    PolicyError,
    check_name,
    describe,
    read_manifest,
    verify_files,
)
from uncertnav_env.rl.checkpoints import TrainedPolicy, load_model_files, read_json_object
from uncertnav_env.rl.config import TrainConfig
from uncertnav_env.rl.envs import make_evaluation_env, training_env_kwargs

POLICIES_ENV = "UNCERTNAV_POLICIES"
"""Environment variable: folders of policies searched before the shipped one (``os.pathsep``-separated)."""
SHIPPED_POLICIES_DIR = Path(__file__).resolve().parent / "data"
"""The policies that come with the package (``data/README.md`` says how one gets there)."""


def search_path(folder: str | os.PathLike[str] | None = None) -> list[Path]:
    """The folders searched for policies: ``[folder]``, or those of :data:`POLICIES_ENV` then the shipped one."""
    if folder is not None:
        return [Path(folder)]
    extra = [Path(p) for p in os.environ.get(POLICIES_ENV, "").split(os.pathsep) if p]
    return [*extra, SHIPPED_POLICIES_DIR]


def _policy_folders(folder: str | os.PathLike[str] | None) -> dict[str, Path]:
    """``{name: policy folder}`` over the search path (the first folder holding a name wins)."""
    found: dict[str, Path] = {}
    for root in search_path(folder):
        if not root.is_dir():
            continue
        for entry in sorted(root.iterdir()):
            if entry.is_dir() and NAME.fullmatch(entry.name) and entry.name not in found:
                found[entry.name] = entry
    return found


def available(folder: str | os.PathLike[str] | None = None) -> dict[str, str]:
    """``{name: one-line description}`` of every policy found (env id and options, algorithm, training steps,
    seed, evaluation success); a policy whose manifest cannot be read says why instead."""
    lines = {}
    for name, path in _policy_folders(folder).items():
        try:
            lines[name] = describe(name, read_manifest(path, f"policy {name!r}"))
        except PolicyError as exc:
            lines[name] = f"{name}: cannot be read ({exc})"
    return lines


def find(name: str, folder: str | os.PathLike[str] | None = None) -> Path:
    """The folder of the policy ``name``; :class:`PolicyError` listing the available ones when unknown."""
    check_name(name, "policy")
    found = _policy_folders(folder)
    if name in found:
        return found[name]
    where = ", ".join(str(p) for p in search_path(folder))
    names = ", ".join(found) if found else "none yet (`uncertnav-rl package RUN --name NAME` packages a run)"
    raise PolicyError(f"policy {name!r}: unknown; available: {names} (searched {where})")


def load(name: str, folder: str | os.PathLike[str] | None = None, device: str = "cpu") -> PretrainedPolicy:
    """The pretrained policy ``name`` (found by :func:`find`), every file checked against the sha256 of its
    manifest before it is loaded; :class:`PolicyError` naming the file on any problem."""
    path = find(name, folder)
    label = f"policy {name!r}"
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as exc:
        raise ImportError(
            f"{label}: loading a policy needs stable-baselines3: pip install 'uncertnav_env[rl]'"
        ) from exc
    manifest = read_manifest(path, label)
    verify_files(path, manifest, label)  # before any file is parsed or unpickled
    try:
        config = TrainConfig.from_dict(read_json_object(path / CONFIG, label), str(path / CONFIG))
    except (TypeError, ValueError) as exc:  # CheckpointError included
        raise PolicyError(f"{label}: {path / CONFIG} is not a valid run config ({exc})") from None
    if config.normalize != (STATS in manifest["files"]):
        raise PolicyError(
            f"{label}: {path / MANIFEST} {'lists no' if config.normalize else 'lists'} {STATS}, but {path / CONFIG} "
            f"has normalize={config.normalize}"
        )
    if (manifest["env_id"], manifest["env_kwargs"]) != (config.env_id, training_env_kwargs(config)):
        raise PolicyError(
            f"{label}: {path / MANIFEST}: env_id and env_kwargs differ from those of {path / CONFIG}"
        )
    model, vec_normalize = load_model_files(path, config, device=device, what=label, error=PolicyError)
    return PretrainedPolicy(model, vec_normalize, name, path, manifest, config)


class PretrainedPolicy(TrainedPolicy):
    """A packaged policy (:func:`load`): a :class:`~uncertnav_env.rl.checkpoints.TrainedPolicy` that knows the
    env it was trained on.

    Attributes:
        folder: its policy folder; manifest: its manifest; config: the run's TrainConfig.
        env_id, env_kwargs: the id and env options it was trained with (``world`` among them when the run
            named one); ``evaluate(policy, policy.env_id, env_kwargs=policy.env_kwargs)`` works as for any
            policy, :meth:`make_env` builds its evaluation env (no curriculum, its map wrapper).
        description, steps (env steps trained), seed, evaluation (the summary of ``evaluation.json``).
    """

    def __init__(self, model, vec_normalize, name: str, folder: Path, manifest: dict[str, Any], config):
        super().__init__(model, vec_normalize, name)
        self.folder, self.manifest, self.config = folder, manifest, config
        self.env_id, self.env_kwargs = config.env_id, training_env_kwargs(config)
        self.description, self.steps, self.seed = (
            manifest.get("description", ""),
            manifest["steps"],
            config.seed,
        )

    @property
    def evaluation(self) -> dict[str, Any]:
        """The summary of the run's final evaluation (``evaluation.json``)."""
        return read_json_object(self.folder / EVALUATION, f"policy {self.name!r}").get("summary", {})

    def make_env(self, env_id: str | None = None, world: str | None = None, env_kwargs=None):
        """``(env, setup)``: the env the policy is evaluated on (:func:`~uncertnav_env.rl.envs.make_evaluation_env`:
        its id, world and options without curriculum, its map wrapper), with ``env_id``, ``world`` and the
        options of ``env_kwargs`` (each overriding the policy's) given. :class:`PolicyError` when its
        observations or actions do not fit the policy."""
        kwargs = {**self.config.env_kwargs, **(env_kwargs or {})}
        env, setup = make_evaluation_env(self.config, env_id, world, kwargs)
        for what, own, space in (
            ("observation", self.observation_space, env.observation_space),
            ("action", self.action_space, env.action_space),
        ):
            if own != space:
                env.close()
                raise PolicyError(
                    f"policy {self.name!r} was trained on {self.env_id} with {self.env_kwargs}: the {what}s of "
                    f"{setup['env_id']} with {setup['env_kwargs']} differ ({_difference(own, space)}); give an "
                    "env id and options with the same observations and actions (the policy's own by default)"
                )
        return env, {**setup, "pretrained": self.name}

    def evaluate(self, *, env_id=None, world=None, env_kwargs=None, episodes: int = 50, seed: int | None = None,
                 deterministic: bool = True, progress: bool = False):  # fmt: skip
        """:func:`~uncertnav_env.evaluation.evaluate_env` on :meth:`make_env`'s env; episode i resets with
        ``seed + i`` (default: the run's ``eval_seed``, the tasks of ``evaluation.json``)."""
        import torch

        from uncertnav_env.evaluation import evaluate_env
        from uncertnav_env.threads import ThreadBudget

        torch.set_num_threads(ThreadBudget(self.config.torch_threads, "torch_threads").now())
        env, setup = self.make_env(env_id, world, env_kwargs)
        try:
            seed = self.config.eval_seed if seed is None else seed
            return evaluate_env(self, env, episodes=episodes, seed=seed, deterministic=deterministic,
                                progress=progress, setup=setup)  # fmt: skip
        finally:
            env.close()


def _difference(own, space) -> str:
    """What differs between two spaces, in a few words (the keys of Dict spaces)."""
    a, b = getattr(own, "spaces", None), getattr(space, "spaces", None)
    if not (isinstance(a, dict) and isinstance(b, dict)):
        return f"trained on {own}, given {space}"
    parts = (
        ("missing", sorted(set(a) - set(b))),
        ("not trained on", sorted(set(b) - set(a))),
        ("other shape or bounds", sorted(k for k in set(a) & set(b) if a[k] != b[k])),
    )
    return "; ".join(f"{label}: {', '.join(keys)}" for label, keys in parts if keys)
