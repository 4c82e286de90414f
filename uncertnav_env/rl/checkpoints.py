"""The checkpoints of a run folder: writing one (``checkpoints/step_NNNNNNNNN/``: SB3 ``model.zip``,
``vecnormalize.pkl`` with normalisation, ``state.json``; then ``checkpoints/latest.json`` naming it, written last,
and the oldest beyond ``keep_checkpoints`` removed), finding the newest complete one, and loading it as a model
or as a :class:`TrainedPolicy`. A missing, incomplete or corrupt file is a :class:`CheckpointError` naming it."""

from __future__ import annotations

import io
import json
import os
import pickle
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.evaluation import RecurrentActor, is_recurrent, to_jsonable
from uncertnav_env.rl.config import TrainConfig, sb3_class
from uncertnav_env.safe_io import MAX_BINARY_BYTES, check_archive, read_bytes, read_json_file

CHECKPOINT_NAME = re.compile(r"step_\d{9,}")
"""The name of a checkpoint folder: ``step_`` and the env steps done, nine digits or more."""


class CheckpointError(ValueError):
    """A missing, incomplete or corrupt checkpoint (the message names the file)."""


class TrainedPolicy:
    """A trained SB3 model with its observation normalisation: ``predict(obs)`` as SB3, ``policy(obs)`` an action.

    A recurrent model (RecurrentPPO: :attr:`recurrent`) takes and returns its LSTM state in ``predict``
    (``state=``, ``episode_start=``, as SB3); ``policy(obs)`` carries it from call to call, and :meth:`reset`
    starts a new episode (:func:`~uncertnav_env.evaluation.evaluate_env` keeps a state of its own)."""

    def __init__(self, model, vec_normalize=None, name: str = "model"):
        self.model, self.vec_normalize, self.name = model, vec_normalize, name
        self.observation_space, self.action_space = model.observation_space, model.action_space
        self.recurrent = is_recurrent(model)
        self._actor = RecurrentActor(self) if self.recurrent else None

    def predict(self, obs, deterministic: bool = True, *, state=None, episode_start=None):
        if self.vec_normalize is not None:
            obs = self.vec_normalize.normalize_obs(obs)
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)

    def reset(self) -> None:
        """Start a new episode: a recurrent policy's ``policy(obs)`` forgets its state (others have none)."""
        if self._actor is not None:
            self._actor.reset()

    def __call__(self, obs) -> np.ndarray:
        return self.predict(obs)[0] if self._actor is None else self._actor(obs)


def read_json_object(path: Path, what: str) -> dict[str, Any]:
    """The JSON object in ``path``; :class:`CheckpointError` starting ``WHAT: PATH`` when it is missing, not
    JSON or not an object."""
    if not path.is_file():
        raise CheckpointError(f"{what}: {path} does not exist")
    data = read_json_file(
        path, error=lambda source, _, message: CheckpointError(f"{what}: {source}: {message}")
    )
    if not isinstance(data, dict):
        raise CheckpointError(f"{what}: {path} is not a JSON object")
    return data


def checkpoint_state(folder: Path) -> dict[str, Any]:
    """The ``state.json`` of the checkpoint ``folder``: ``step``, ``config`` and the ``evaluations`` so far."""
    return read_json_object(folder / "state.json", "checkpoint")


def checkpoint_dir(path: str | os.PathLike[str]) -> Path:
    """The checkpoint folder of ``path``: a run folder (its ``checkpoints/latest.json``) or a checkpoint folder."""
    path = Path(path)
    if (path / "state.json").is_file():
        return path
    if not path.exists():
        raise CheckpointError(f"checkpoint: {path} does not exist")
    latest = path / "checkpoints" / "latest.json"
    name = read_json_object(latest, "checkpoint").get("checkpoint")
    if not isinstance(name, str):
        raise CheckpointError(f"checkpoint: {latest} has no 'checkpoint' entry")
    folder = latest.parent / name
    if not CHECKPOINT_NAME.fullmatch(name) or folder.resolve().parent != latest.parent.resolve():
        raise CheckpointError(
            f"checkpoint: {latest} names {name!r}, not a checkpoint folder (step_NNNNNNNNN) inside {latest.parent}"
        )
    return folder


def write_checkpoint(
    out: Path,
    config: TrainConfig,
    step: int,
    model,
    vec_normalize,
    evaluations: list[dict[str, Any]],
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write the checkpoint of ``model`` (and ``vec_normalize``, if any) at ``step`` into the run folder ``out``
    (``extra``: more entries of its ``state.json``, such as the Lagrangian multiplier), point
    ``checkpoints/latest.json`` to it, and keep the newest ``config.keep_checkpoints``; its folder."""
    folder = out / "checkpoints" / f"step_{step:09d}"
    buf = io.BytesIO()
    model.save(buf)
    atomic_write_bytes(folder / "model.zip", buf.getvalue())
    if vec_normalize is not None:
        atomic_write_bytes(folder / "vecnormalize.pkl", pickle.dumps(vec_normalize))
    state = {"step": step, "config": config.to_dict(), "evaluations": evaluations, **(extra or {})}
    atomic_write_text(folder / "state.json", json.dumps(to_jsonable(state), indent=1) + "\n")
    latest = out / "checkpoints" / "latest.json"
    atomic_write_text(latest, json.dumps({"checkpoint": folder.name, "step": step}) + "\n")
    old = sorted(
        p
        for p in latest.parent.iterdir()
        if CHECKPOINT_NAME.fullmatch(p.name) and p.is_dir() and not p.is_symlink() and p != folder
    )
    for stale in old[: max(0, len(old) - (config.keep_checkpoints - 1))]:
        shutil.rmtree(stale, ignore_errors=True)
    return folder


def load_checkpoint(path: str | os.PathLike[str], venv=None, device: str = "cpu"):
    """``(model, vec_normalize or None, state)`` of the checkpoint at ``path`` (run or checkpoint folder);
    with ``venv`` the model and the normalisation are attached to it (to continue training).

    Raises :class:`CheckpointError` naming the file when a file is missing or corrupt."""
    folder = checkpoint_dir(path)
    state = checkpoint_state(folder)
    try:
        config = TrainConfig.from_dict(state["config"], f"{folder / 'state.json'}: config")
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint: {folder / 'state.json'} has no valid config ({exc})") from exc
    return (*load_model_files(folder, config, venv, device), state)


def load_model_files(
    folder: Path,
    config: TrainConfig,
    venv=None,
    device: str = "cpu",
    what: str = "checkpoint",
    error=CheckpointError,
):
    """``(model, vec_normalize or None)`` from ``folder/model.zip`` and, with ``config.normalize``,
    ``folder/vecnormalize.pkl`` (a checkpoint or a packaged policy); ``venv`` as in :func:`load_checkpoint`.
    A missing or corrupt file raises ``error`` (a ValueError) starting ``WHAT: FILE``."""
    model_path = folder / "model.zip"
    if not model_path.is_file():
        raise error(f"{what}: {model_path} does not exist")
    vec_normalize = None
    if config.normalize:
        stats = folder / "vecnormalize.pkl"
        if not stats.is_file():
            raise error(f"{what}: {stats} does not exist")
        raw = read_bytes(stats, limit=MAX_BINARY_BYTES, error=lambda _, __, message: error(
            f"{what}: {stats}: {message}"))  # fmt: skip
        try:
            vec_normalize = pickle.loads(raw)
        except Exception as exc:  # a truncated or foreign pickle raises many kinds of error
            raise error(f"{what}: {stats} is corrupt ({type(exc).__name__}: {exc})") from exc
        if venv is not None:
            vec_normalize.set_venv(venv)
            venv = vec_normalize
        else:
            vec_normalize.training = False
    unreadable = f"{what}: {model_path} is not a readable SB3 {config.algo} model"
    check_archive(model_path, error=lambda _, __, message: error(f"{unreadable} ({message})"))
    algo = sb3_class(config.algo)  # outside the try: a missing stable-baselines3 is no damaged file
    try:
        model = algo.load(model_path, env=venv, device=device)
    except Exception as exc:  # SB3 raises zipfile, pickle, torch and key errors on a damaged file
        raise error(f"{unreadable} ({type(exc).__name__}: {exc})") from exc
    return model, vec_normalize


def load_policy(path: str | os.PathLike[str]) -> TrainedPolicy:
    """The trained policy of a run or checkpoint folder, ready for :func:`uncertnav_env.evaluation.evaluate`."""
    model, vec_normalize, state = load_checkpoint(path)
    return TrainedPolicy(model, vec_normalize, f"{state['config']['algo']}@{state['step']}")
