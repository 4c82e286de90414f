"""``uncertnav-rl train|eval`` (or ``python -m uncertnav_env.cli.rl``): a thin parser over
:func:`uncertnav_env.rl.training.train` (a run folder: periodic evaluation, checkpoints, CSV/TensorBoard logs,
``--resume``) and :func:`uncertnav_env.rl.run_evaluation.evaluate_run` (a run, a checkpoint or, with
``--policy``, a baseline). Bad input prints ``uncertnav-rl: error: MESSAGE`` and exits 2; Ctrl-C in a training
says where its last checkpoint is and exits 130."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from uncertnav_env.cli.evaluation_options import (
    add_env_arguments,
    add_evaluation_arguments,
    evaluation_output,
    parse_env_kwargs,
    report,
)
from uncertnav_env.evaluation import DEFAULT_ENV_ID, evaluate
from uncertnav_env.rl.checkpoints import CheckpointError, checkpoint_dir, checkpoint_state, read_json_object
from uncertnav_env.rl.config import HyperparameterError, TrainConfig
from uncertnav_env.rl.run_evaluation import evaluate_run
from uncertnav_env.rl.training import train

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
        return _train(args) if args.command == "train" else _evaluate(args)
    except (ValueError, TypeError, OSError) as exc:
        p.error(str(exc))


def _train(args: argparse.Namespace) -> int:
    """``uncertnav-rl train``: 0, or 130 after Ctrl-C."""
    given = _train_config(args)
    try:  # before anything is written: a bad hyper-parameter names its --hp option
        if args.resume:
            saved = TrainConfig.from_dict(read_json_object(args.out / "config.json", "--resume"))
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


def _evaluate(args: argparse.Namespace) -> int:
    """``uncertnav-rl eval``: a run or checkpoint folder, or a baseline with ``--policy``."""
    with evaluation_output(args.out, "uncertnav-rl eval") as out:  # a file prefix: OUT.json, OUT.csv, ...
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
    return 0


def _interrupted(out: Path) -> str:
    """What ``uncertnav-rl train`` says when Ctrl-C stops it: where the last checkpoint is, how to go on."""
    if not (out / "config.json").is_file():
        return f"interrupted before the run began; nothing written to {out}"
    resume = f"`uncertnav-rl train --out {out} --resume`"
    try:
        folder = checkpoint_dir(out)
        step = checkpoint_state(folder)["step"]
    except (CheckpointError, KeyError):
        return f"interrupted before the first checkpoint; {resume} starts the run again from step 0"
    return f"interrupted; last checkpoint {folder} (step {step}); continue with {resume}"


if __name__ == "__main__":
    raise SystemExit(main())
