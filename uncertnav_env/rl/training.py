"""Training runs: Stable-Baselines3 PPO and SAC (and sb3-contrib's RecurrentPPO, ``algo="recurrent-ppo"``: an
LSTM policy, the memory baseline) on the UncertNav ids into a run folder, with periodic seeded
evaluation (:mod:`uncertnav_env.evaluation`), atomic checkpoints (:mod:`uncertnav_env.rl.checkpoints`), CSV and
TensorBoard logs and resumable runs; ``uncertnav-rl train`` (:mod:`uncertnav_env.cli.rl`) is a thin parser over
:func:`train`.

A run folder holds::

    config.json                   the TrainConfig (resume reads it)
    checkpoints/latest.json       points to the newest complete checkpoint (written last)
    checkpoints/step_NNNNNNNNN/   model.zip (SB3), vecnormalize.pkl (with normalisation), state.json (with
                                  PPO-Lagrangian, the cost multiplier a resume goes on from)
    logs/part_K/                  SB3 logger: progress.csv, TensorBoard events (K = 0, then one per resume)
    eval/step_NNNNNNNNN.json      each periodic evaluation (+ .csv, _episodes.csv); eval/final.json at the end
    evaluations.json, .csv        the learning curve: one summary per evaluation
    train.json                    steps, wall time, env-steps/s, final evaluation summary (and multiplier)

Every file is written atomically (:mod:`uncertnav_env.atomic`), and a checkpoint's files before the
``latest.json`` that names it, so an interrupted run resumes from its last complete checkpoint (Ctrl-C says
where it is and exits 130). The folder is locked while a training runs (``.<name>.lock`` beside it,
:mod:`uncertnav_env.outpaths`): a second training into it fails at once. A new run needs an empty or new
folder; a folder holding anything but the files above is refused, as is ``--resume`` of a finished run.

``--resume`` continues a run to the same ``total_steps`` (from step 0 if it stopped before its first
checkpoint); it is seeded (``seed + steps done``) but does not replay the uninterrupted run bit for bit
(the rollout in progress and the random-generator states are not saved). SAC's replay buffer is not
checkpointed (it is large): a resumed SAC run refills it.

Requires stable-baselines3 (and sb3-contrib for RecurrentPPO: ``pip install -e ".[rl]"``; TensorBoard logs need
the ``tensorboard`` package of that extra, and are skipped with a warning without it).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import time
import warnings
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.evaluation import Evaluation, env_provenance, evaluate_env
from uncertnav_env.outpaths import OutputLock, check_entries, check_folder
from uncertnav_env.rl.checkpoints import (
    TrainedPolicy,
    checkpoint_dir,
    checkpoint_state,
    load_checkpoint,
    read_json_object,
    write_checkpoint,
)
from uncertnav_env.rl.config import PPOParams, TrainConfig, sb3_class
from uncertnav_env.rl.curve import next_multiple, record_evaluation, write_train_record
from uncertnav_env.rl.envs import make_evaluation_env, make_training_env, training_env_kwargs
from uncertnav_env.threads import ThreadBudget, set_numba_threads

RUN_ENTRIES = frozenset(
    {"config.json", "checkpoints", "logs", "eval", "evaluations.json", "evaluations.csv", "train.json"}
)
"""What a run folder holds (module docstring); a folder with anything else is not trained into."""
RUN_FILES = "uncertnav-rl run files"


class _Run:
    """The files of one run folder and the periodic work (evaluation, checkpoints) of a training."""

    def __init__(self, out: Path, config: TrainConfig, evaluations: list[dict[str, Any]], lagrangian=None):
        self.out, self.config, self.evaluations, self.lagrangian = out, config, evaluations, lagrangian
        """``lagrangian``: the run's :class:`~uncertnav_env.rl.lagrangian.LagrangianCallback` (None: plain)."""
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
        self.evaluations = record_evaluation(self.out, self.evaluations, step, result, final)
        self.overhead_s += time.perf_counter() - t0
        return result

    def checkpoint(self, model, vec_normalize, step: int) -> Path:
        t0 = time.perf_counter()
        folder = write_checkpoint(
            self.out, self.config, step, model, vec_normalize, self.evaluations, self.lagrangian_state()
        )
        self.overhead_s += time.perf_counter() - t0
        return folder

    def lagrangian_state(self) -> dict[str, Any]:
        """``{"lagrangian": {budget, lr, multiplier}}`` of a PPO-Lagrangian run (checkpoints, train.json), else {}."""
        if self.lagrangian is None:
            return {}
        cb = self.lagrangian
        return {"lagrangian": {"budget": cb.budget, "lr": cb.lr, "multiplier": cb.multiplier}}

    def close(self) -> None:
        self.eval_env.close()


def _tensorboard_available() -> bool:
    return importlib.util.find_spec("tensorboard") is not None


def phase_threads_callback(update_threads: int):
    """An SB3 callback that runs the rollouts on one torch thread (forwards of ``n_envs`` observations) and
    the updates on at most ``update_threads``: as many as other processes leave free when the update starts
    (:class:`~uncertnav_env.threads.ThreadBudget`)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    budget = ThreadBudget(update_threads, "torch_threads")

    class PhaseThreads(BaseCallback):
        def _on_rollout_start(self) -> None:
            torch.set_num_threads(1)

        def _on_rollout_end(self) -> None:
            torch.set_num_threads(budget.now())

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
            self.next_eval = next_multiple(done, config.eval_every)
            self.next_checkpoint = next_multiple(done, config.checkpoint_every)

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
                self.next_eval = next_multiple(n, config.eval_every)
            if n >= self.next_checkpoint and n < config.total_steps:
                run.checkpoint(self.model, vec_normalize, n)
                self.next_checkpoint = next_multiple(n, config.checkpoint_every)
            return time.perf_counter() < deadline  # False stops the training (time limit)

        def _on_training_end(self) -> None:
            if self.pbar is not None:
                self.pbar.close()

    return RunCallback()


def _run_config(config: TrainConfig | None, out: Path, resume: bool) -> tuple[TrainConfig, Path | None]:
    """The run's config and, for a resume, its checkpoint folder (checked against ``config``; None: the run
    stopped before its first checkpoint and starts again from step 0). A new run needs an empty or new folder
    (one with ``config.json`` or ``checkpoints/`` is a run); a resume, a run short of its ``total_steps``."""
    config_path = out / "config.json"
    check_entries(out, RUN_ENTRIES, RUN_FILES)
    if resume:
        saved = TrainConfig.from_dict(read_json_object(config_path, "--resume"), str(config_path))
        if config is not None and config != saved:
            diff = [f.name for f in fields(TrainConfig) if getattr(config, f.name) != getattr(saved, f.name)]
            raise ValueError(
                f"--resume: {', '.join(diff)} differ(s) from the run's {config_path} (a resume continues the same "
                "run; start a new one in another folder)"
            )
        folder, step = _last_checkpoint(out)
        if step is not None and step >= saved.total_steps:
            raise ValueError(
                f"--resume: {out} is a finished run ({step} of {saved.total_steps} env steps in {folder.name}); "
                "nothing to resume, nothing changed"
            )
        return saved, folder
    return check_new_run(config, out, "a TrainConfig"), None


def check_new_run(config: Any, out: Path, kind: str) -> Any:
    """``config`` for a new run into ``out`` (a ``kind`` config; ``ValueError`` for None), which must be new or
    empty: a folder holding a run, or anything else, is refused (the one check of the SB3 and RLlib trainers)."""
    if config is None:
        raise ValueError(f"config: a new run needs {kind}")
    held = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if {"config.json", "checkpoints"} & set(held):
        raise ValueError(
            f"--out {out}: already holds a run (resume it with --resume, or choose another folder)"
        )
    if held:
        raise ValueError(f"--out {out}: holds {', '.join(held)}; a new run needs an empty or new folder")
    return config


def _last_checkpoint(out: Path) -> tuple[Path | None, int | None]:
    """The newest complete checkpoint folder of the run ``out`` and its step (None, None before the first one);
    :class:`CheckpointError` naming the file for a broken ``latest.json``."""
    if not (out / "checkpoints").exists():
        return None, None
    folder = checkpoint_dir(out)
    step = checkpoint_state(folder).get("step")
    return folder, step if isinstance(step, int) else None


def run_state(out: str | os.PathLike[str]) -> str:
    """What the folder ``out`` holds: ``"new"`` (nothing, or no folder yet), ``"finished"`` (its last checkpoint
    reached the run's ``total_steps``) or ``"unfinished"`` (anything else: :func:`train` with ``resume``
    continues it, or names what is wrong)."""
    out = Path(out)
    if not out.is_dir() or not any(out.iterdir()):
        return "new"
    try:
        saved = TrainConfig.from_dict(read_json_object(out / "config.json", "run"))
        step = _last_checkpoint(out)[1]
    except (ValueError, TypeError):  # a broken run: the resume says what is wrong with it
        return "unfinished"
    return "finished" if step is not None and step >= saved.total_steps else "unfinished"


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
    params = config.params()
    if config.normalize:
        keys = [k for k, space in venv.observation_space.spaces.items() if space.dtype != np.uint8]
        venv = VecNormalize(  # images (the map) stay uint8 for the CNN
            venv,
            norm_obs=config.normalize_obs,
            norm_obs_keys=keys,
            norm_reward=isinstance(params, PPOParams),  # on-policy: PPO and RecurrentPPO
            gamma=params.gamma,
        )
    model = sb3_class(config.algo)(
        params.POLICY, venv, seed=config.seed, device="cpu", verbose=0, **params.sb3_kwargs()
    )
    return model, []


def _lagrangian(config: TrainConfig, folder: Path | None):
    """The PPO-Lagrangian callback of a run with a ``cost_budget`` (its multiplier restored from checkpoint
    ``folder`` on a resume), else None."""
    if config.cost_budget is None:
        return None
    from uncertnav_env.rl.lagrangian import LagrangianCallback

    saved = checkpoint_state(folder).get("lagrangian", {}) if folder is not None else {}
    return LagrangianCallback(config.cost_budget, config.lagrangian_lr, saved.get("multiplier", 0.0))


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
    import torch

    config, folder = _run_config(config, out, resume)
    sb3_class(config.algo)  # a missing package (sb3-contrib) says so before anything is written
    made_by = env_provenance(config.env_id, training_env_kwargs(config))  # the code and weights at the start
    torch.set_num_threads(ThreadBudget(config.torch_threads, "torch_threads").now())
    set_numba_threads(ThreadBudget(config.numba_threads, "numba_threads").now())
    venv = make_training_env(config)
    model, evaluations = _model(config, venv, out, folder)
    _set_logger(model, config, out)
    run = _Run(out, config, evaluations, _lagrangian(config, folder))
    start_step, t0 = model.num_timesteps, time.perf_counter()
    callback = _callback(run, progress, t0 + (math.inf if time_limit_s is None else time_limit_s))
    callbacks = [callback, phase_threads_callback(config.torch_threads)]
    if run.lagrangian is not None:
        callbacks.append(run.lagrangian)
    try:
        remaining = config.total_steps - model.num_timesteps
        if remaining > 0:
            model.learn(
                remaining,
                callback=callbacks,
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
    return write_train_record(
        out, config.to_dict(), step, start_step, wall, learn_s, final, made_by, **run.lagrangian_state()
    )
