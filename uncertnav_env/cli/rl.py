"""``uncertnav-rl train|eval|report`` (or ``python -m uncertnav_env.cli.rl``): a thin parser over
:func:`uncertnav_env.rl.training.train` (a run folder: periodic evaluation, checkpoints, CSV/TensorBoard logs,
``--resume``), :func:`uncertnav_env.rl.rllib.train_rllib` (``--algo rllib-ppo``: RLlib PPO, the same run folder),
:func:`uncertnav_env.rl.seeds.train_seeds` (``--seeds``: a seed group, ``--jobs`` at a time or ``--ray``),
:func:`uncertnav_env.rl.run_evaluation.evaluate_run` (a run, a checkpoint or, with ``--policy``, a baseline;
``--pretrained NAME``: a pretrained policy of :mod:`uncertnav_env.policies`),
:func:`uncertnav_env.policies.package_run` (``package``: a run as a pretrained policy) and
:func:`uncertnav_env.rl.report.write_report` (IQM tables and learning curves beside the baselines) and
:func:`uncertnav_env.rl.search.run_search` (``search``: a hyper-parameter grid x seeds). Bad input
prints ``uncertnav-rl: error: MESSAGE`` and exits 2; Ctrl-C in a training says where its last checkpoints are
and exits 130."""

from __future__ import annotations

import argparse
import sys
from dataclasses import fields, replace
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
from uncertnav_env.policies.package import package_run
from uncertnav_env.policies.store import POLICIES_ENV, available, search_path
from uncertnav_env.policies.store import load as load_pretrained
from uncertnav_env.rl.checkpoints import CheckpointError, checkpoint_dir, checkpoint_state, read_json_object
from uncertnav_env.rl.config import HyperparameterError, TrainConfig
from uncertnav_env.rl.report import write_report
from uncertnav_env.rl.rllib import ALGO as RLLIB_ALGO
from uncertnav_env.rl.rllib import VECTORIZE, is_rllib_run
from uncertnav_env.rl.run_evaluation import evaluate_run
from uncertnav_env.rl.seeds import SeedRunError, is_group, parse_seeds, read_group, seed_folder, train_seeds
from uncertnav_env.rl.training import run_state, train

_TRAIN_OPTIONS = {  # option -> (TrainConfig field, type, help)
    "--algo": (
        "algo",
        str,
        f"ppo, sac, recurrent-ppo (an LSTM policy) or {RLLIB_ALGO} (RLlib PPO; default ppo)",
    ),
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
    "--lagrangian": (
        "cost_budget",
        float,
        "PPO-Lagrangian: the mean cost per episode allowed (contact steps; the collision rate when collisions end "
        "episodes), held by a multiplier adapted by dual ascent (default: plain PPO)",
    ),
    "--lagrangian-lr": ("lagrangian_lr", float, "the multiplier's step per update (default 0.05)"),
}


_RLLIB_OPTIONS = {  # option -> (RLlibConfig field, type, help): --algo rllib-ppo only
    "--env-runners": ("env_runners", int, f"{RLLIB_ALGO}: remote env-runner actors, one CPU each (default 0: sampling here)"),
    "--learners": ("learners", int, f"{RLLIB_ALGO}: remote learner actors, one CPU each (default 0: updates here)"),
    "--vectorize": ("vectorize", str, f"{RLLIB_ALGO}: how an env runner batches its --n-envs robots: vector_entry_point "
                    "(the native vector env, default), sync or async (gymnasium's vectorisers)"),
}  # fmt: skip
_OTHER_FIELDS = {  # option -> the config field it gives (besides _TRAIN_OPTIONS)
    "--env": "env_id", "--world": "world", "--env-kwarg": "env_kwargs", "--hp": "hyperparameters",
    "--no-normalize": "normalize", "--normalize-obs": "normalize_obs", "--no-tensorboard": "tensorboard",
}  # fmt: skip
_NOT_RLLIB = {  # options of `train` for SB3 runs only (besides _TRAIN_OPTIONS without an RLlibConfig field)
    "--seeds": "seeds", "--jobs": "jobs", "--no-normalize": "no_normalize", "--normalize-obs": "normalize_obs",
    "--no-tensorboard": "no_tensorboard",
}  # fmt: skip


def _add_run_options(t: argparse.ArgumentParser, rllib: bool) -> None:
    """The options of a run's configuration and session, shared by ``train`` and ``search`` (``rllib``: with
    those of ``--algo rllib-ppo``)."""
    add_env_arguments(t, env_default=None)
    for option, (_, kind, text) in _TRAIN_OPTIONS.items():
        t.add_argument(option, type=kind, help=text)
    for option, (_, kind, text) in _RLLIB_OPTIONS.items() if rllib else ():
        t.add_argument(option, type=kind, choices=VECTORIZE if option == "--vectorize" else None, help=text)
    t.add_argument("--hp", action="append", default=[], metavar="KEY=VALUE",
                   help="hyper-parameter override, value read as YAML (repeat: --hp n_steps=128); types and ranges "
                   "are checked before anything is written")  # fmt: skip
    t.add_argument("--no-normalize", action="store_true", help="no VecNormalize (reward normalisation)")
    t.add_argument("--normalize-obs", action="store_true", help="running observation normalisation too")
    t.add_argument("--no-tensorboard", action="store_true", help="CSV logs only")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--time-limit", type=float, metavar="MINUTES",
                   help="stop this session after MINUTES of training (final evaluation and checkpoint as usual)")  # fmt: skip


def _add_search_parser(sub) -> None:
    """``uncertnav-rl search``: the grid (or a random sample of it) x seeds, each point a seed group."""
    s = sub.add_parser("search", help="hyper-parameter search: a grid x seeds")
    s.add_argument("--out", type=Path, required=True,
                   help="search folder: config_KK/ (a seed group per point), report/, summary.md, summary.json")  # fmt: skip
    s.add_argument("--resume", action="store_true", help="go on with the search in --out (its own settings)")
    s.add_argument("--grid", action="append", default=[], metavar="KEY=[V1,V2]",
                   help="a hyper-parameter and the values to try, read as YAML (repeat: the grid is the product)")  # fmt: skip
    s.add_argument(
        "--sample", type=int, metavar="N", help="random search: N points of the grid, drawn at random"
    )
    s.add_argument("--sample-seed", type=int, default=0, help="seed of the --sample draw (default 0)")
    s.add_argument("--seeds", metavar="SEEDS", help="the seeds of every point: 0-4, 0,2,5 or 0-2,7")
    s.add_argument("--jobs", type=int, metavar="N",
                   help="seeds trained at a time, each in a worker process on one thread (default 1)")  # fmt: skip
    s.add_argument("--ray", metavar="auto|local|ADDRESS",
                   help="train each seed of each point as a Ray task: local, auto, HOST:PORT or ray://HOST:PORT")  # fmt: skip
    s.add_argument("--reps", type=int, default=50_000, help="bootstrap resamples (default 50000)")
    _add_run_options(s, rllib=False)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uncertnav-rl",
        description="Stable-Baselines3 PPO/SAC on the UncertNav ids: train (periodic evaluation, checkpoints, "
        "CSV/TensorBoard logs, --resume; --seeds: a seed group), eval (a run, a checkpoint or a baseline), report "
        "(IQM over seeds beside the baselines, learning curves) and search (a grid of hyper-parameters x seeds).",
    )
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train (or --resume) a run, or a seed group, into --out")
    t.add_argument(
        "--out", type=Path, required=True, help="run folder (with --seeds: the seed group's folder)"
    )
    t.add_argument("--resume", action="store_true", help="continue the run (or every seed) in --out from its last checkpoint")  # fmt: skip
    t.add_argument("--seeds", metavar="SEEDS",
                   help="train one run per seed into --out/seed_N: 0-4, 0,2,5 or 0-2,7 (instead of --seed)")  # fmt: skip
    t.add_argument("--jobs", type=int, metavar="N",
                   help="with --seeds: seeds trained at a time, each in a worker process on one thread (default 1)")  # fmt: skip
    t.add_argument("--ray", metavar="auto|local|ADDRESS",
                   help=f"with --seeds: train each seed as a Ray task; with --algo {RLLIB_ALGO}: the Ray its env runners "
                   "and learners run on (default local): local (a new local Ray), auto (the running cluster), HOST:PORT "
                   "or ray://HOST:PORT")  # fmt: skip
    _add_run_options(t, rllib=True)
    _add_search_parser(sub)
    e = sub.add_parser("eval", help="evaluate a run, a checkpoint, or a baseline policy")
    src = e.add_mutually_exclusive_group(required=True)
    src.add_argument("run", nargs="?", type=Path, help="run or checkpoint folder")
    src.add_argument("--policy", help="a baseline instead of a trained model (go_to_goal, random)")
    src.add_argument("--pretrained", metavar="NAME",
                     help=f"a pretrained policy (uncertnav_env.policies; folders of ${POLICIES_ENV} first) on its own env "
                     "id and options, unless --env, --world or --env-kwarg (one option each) override them")  # fmt: skip
    add_env_arguments(e, env_default=None)
    add_evaluation_arguments(e, seed_default=None)
    k = sub.add_parser("package", help="package a run as a pretrained policy (uncertnav_env.policies.load)")
    k.add_argument("run", type=Path, metavar="RUN",
                   help="SB3 run folder (or a seed group's seed_N): its latest checkpoint, config.json, eval/final.json")  # fmt: skip
    k.add_argument("--name", required=True, help="the policy's name: letters, digits, _ . + -")
    k.add_argument("--description", default="", help="one line on what the policy is")
    k.add_argument("--into", type=Path, metavar="FOLDER",
                   help=f"policies folder (default: the first folder of ${POLICIES_ENV}, else the package's own)")  # fmt: skip
    r = sub.add_parser(
        "report", help="IQM tables and learning curves of runs and seed groups, beside baselines"
    )
    r.add_argument("runs", nargs="+", type=Path, metavar="RUN", help="run folder or seed group folder")
    r.add_argument(
        "--out", type=Path, required=True, help="report folder: report.md, report.json, learning_curves.png"
    )
    r.add_argument("--world", action="append", metavar="WORLD",
                   help="re-evaluate every final policy on WORLD (repeat: one task per world; default: the runs' own "
                   "final evaluations)")  # fmt: skip
    r.add_argument(
        "--episodes", type=int, help="re-evaluate on this many episodes per task (default: the run's)"
    )
    r.add_argument(
        "--seed", type=int, help="re-evaluate: episode i resets with SEED + i (default: the run's)"
    )
    r.add_argument("--baseline", action="append", metavar="NAME",
                   help="baseline evaluated on the same tasks (repeat; default go_to_goal)")  # fmt: skip
    r.add_argument("--no-baselines", action="store_true", help="no baseline rows")
    r.add_argument("--reps", type=int, default=50_000, help="bootstrap resamples (default 50000)")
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
    commands = {"train": _train, "eval": _evaluate, "package": _package, "report": _report, "search": _search}
    try:
        return commands[args.command](args)
    except (ValueError, TypeError, OSError, SeedRunError) as exc:
        p.error(str(exc))


def _train(args: argparse.Namespace) -> int:
    """``uncertnav-rl train``: 0, or 130 after Ctrl-C."""
    given = _train_config(args)
    if given.get("algo") == RLLIB_ALGO or (args.resume and "algo" not in given and is_rllib_run(args.out)):
        return _train_rllib(args, given)
    rllib_only = [
        o for o, (_, _, _) in _RLLIB_OPTIONS.items() if getattr(args, o[2:].replace("-", "_")) is not None
    ]
    if rllib_only:
        raise ValueError(f"{rllib_only[0]}: applies to --algo {RLLIB_ALGO} only")
    group = args.seeds is not None or (args.resume and is_group(args.out))
    if args.ray is not None and not group:
        raise ValueError(
            f"--ray {args.ray}: runs the seeds of --seeds as Ray tasks (or --algo {RLLIB_ALGO}); give --seeds"
        )
    if args.jobs is not None and not group:
        raise ValueError(
            "--jobs: trains the seeds of --seeds at a time; give --seeds (or --resume a seed group)"
        )
    if group and args.seed is not None:
        raise ValueError(f"--seed {args.seed}: a seed group trains the seeds of --seeds; give one of the two")
    seeds = None if args.seeds is None else parse_seeds(args.seeds)  # checked before anything is written
    try:  # before anything is written: a bad hyper-parameter names its --hp option
        if args.resume:
            saved = read_group(args.out)[0] if group and is_group(args.out) else TrainConfig.from_dict(
                read_json_object(args.out / "config.json", "--resume"))  # fmt: skip
            config = replace(saved, **given)
        else:
            config = TrainConfig(**given)
    except HyperparameterError as exc:
        raise _named_by_hp(exc, args.hp) from None
    limit = None if args.time_limit is None else 60.0 * args.time_limit
    progress = not args.no_progress
    try:
        if group:
            results = train_seeds(config, args.out, seeds, jobs=1 if args.jobs is None else args.jobs, resume=args.resume,
                                  progress=progress, time_limit_s=limit, ray=args.ray)  # fmt: skip
        else:
            results = {
                None: train(config, args.out, resume=args.resume, progress=progress, time_limit_s=limit)
            }
    except KeyboardInterrupt:
        print(
            f"uncertnav-rl: {_interrupted_group(args.out) if group else _interrupted(args.out)}",
            file=sys.stderr,
        )
        return 130
    for seed, result in results.items():
        s = result["final_evaluation"]
        folder = args.out if seed is None else seed_folder(args.out, seed)
        print(
            f"{result['steps']} steps ({result['env_steps_per_s'] or 0:.0f} env-steps/s of training, last session); "
            f"final evaluation: success {s['success']['rate']:.1%}, collision {s['collision']['rate']:.1%}; "
            f"run folder {folder}"
        )
    if group:
        print(
            f"seed group {args.out}: {len(results)} seed(s); report: uncertnav-rl report {args.out} --out REPORT"
        )
    return 0


def _train_rllib(args: argparse.Namespace, given: dict[str, Any]) -> int:
    """``uncertnav-rl train --algo rllib-ppo`` (or ``--resume`` of such a run): 0, or 130 after Ctrl-C."""
    from uncertnav_env.rl.rllib import RLlibConfig, train_rllib

    rllib_fields = {f.name for f in fields(RLlibConfig)}
    unused = [o for o, dest in _NOT_RLLIB.items() if getattr(args, dest) not in (None, False)]
    unused += [o for o, (fld, _, _) in _TRAIN_OPTIONS.items() if fld in given and fld not in rllib_fields]
    if unused:
        raise ValueError(f"{unused[0]}: not an option of --algo {RLLIB_ALGO}")
    given |= {
        fld: v
        for o, (fld, _, _) in _RLLIB_OPTIONS.items()
        if (v := getattr(args, o[2:].replace("-", "_"))) is not None
    }
    try:  # before anything is written: a bad hyper-parameter names its --hp option
        if args.resume:
            saved = RLlibConfig.from_dict(read_json_object(args.out / "config.json", "--resume"))
            config = replace(saved, **given)
        else:
            config = RLlibConfig(**given)
    except HyperparameterError as exc:
        raise _named_by_hp(exc, args.hp) from None
    limit = None if args.time_limit is None else 60.0 * args.time_limit
    try:
        result = train_rllib(config, args.out, resume=args.resume, progress=not args.no_progress, time_limit_s=limit,
                             ray=args.ray or "local")  # fmt: skip
    except KeyboardInterrupt:
        print(f"uncertnav-rl: {_interrupted(args.out)}", file=sys.stderr)
        return 130
    s = result["final_evaluation"]
    print(
        f"{result['steps']} steps ({result['env_steps_per_s'] or 0:.0f} env-steps/s of training, last session); "
        f"final evaluation: success {s['success']['rate']:.1%}, collision {s['collision']['rate']:.1%}; "
        f"run folder {args.out}"
    )
    return 0


def _report(args: argparse.Namespace) -> int:
    """``uncertnav-rl report``: the tables on stdout, and where the files are."""
    baselines = [] if args.no_baselines else (args.baseline or ["go_to_goal"])
    if args.no_baselines and args.baseline:
        raise ValueError("--no-baselines: conflicts with --baseline")
    write_report(args.runs, args.out, worlds=args.world, episodes=args.episodes, seed=args.seed,
                 baselines=baselines, reps=args.reps, progress=sys.stderr.isatty())  # fmt: skip
    print((args.out / "report.md").read_text(), end="")
    for name in ("report.md", "report.json", "learning_curves.png"):
        print(f"wrote {args.out / name}")
    return 0


def _search(args: argparse.Namespace) -> int:
    """``uncertnav-rl search``: the summary table on stdout, and where the files are; 130 after Ctrl-C."""
    from uncertnav_env.rl.search import SearchSpec, run_search

    given = _train_config(args)
    if args.seed is not None:
        raise ValueError(f"--seed {args.seed}: a search trains the seeds of --seeds at every point")
    if args.resume:
        named = [
            o for o, v in (("--grid", args.grid), ("--sample", args.sample), ("--seeds", args.seeds)) if v
        ]
        named += [o for o, (fld, _, _) in _TRAIN_OPTIONS.items() if fld in given]
        named += [o for o, fld in _OTHER_FIELDS.items() if fld in given]
        if named:
            raise ValueError(
                f"--resume: goes on with the search's own settings; {named[0]} cannot change them"
            )
        spec = None
    else:
        if args.seeds is None:
            raise ValueError("--seeds: a search needs the seeds of every point (such as --seeds 0-4)")
        try:  # before anything is written: a bad hyper-parameter names its --hp option
            base = TrainConfig(**given)
        except HyperparameterError as exc:
            raise _named_by_hp(exc, args.hp) from None
        grid = parse_env_kwargs(args.grid, option="--grid")
        spec = SearchSpec(base, parse_seeds(args.seeds), grid, args.sample, args.sample_seed)
    limit = None if args.time_limit is None else 60.0 * args.time_limit
    try:
        run_search(spec, args.out, resume=args.resume, jobs=1 if args.jobs is None else args.jobs, ray=args.ray,
                   progress=not args.no_progress, time_limit_s=limit, reps=args.reps)  # fmt: skip
    except KeyboardInterrupt:
        print(f"uncertnav-rl: interrupted; continue with `uncertnav-rl search --out {args.out} --resume`",
              file=sys.stderr)  # fmt: skip
        return 130
    print((args.out / "summary.md").read_text(), end="")
    for name in ("summary.md", "summary.json", "report/report.md", "report/learning_curves.png"):
        print(f"wrote {args.out / name}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    """``uncertnav-rl eval``: a run or checkpoint folder, a baseline with ``--policy`` or a pretrained policy
    with ``--pretrained``."""
    with evaluation_output(args.out, "uncertnav-rl eval") as out:  # a file prefix: OUT.json, OUT.csv, ...
        kwargs = parse_env_kwargs(args.env_kwarg) if args.env_kwarg else None
        if args.pretrained is not None:
            if kwargs and "world" in kwargs and args.world is not None:
                raise ValueError(f"--world {args.world}: conflicts with --env-kwarg world={kwargs['world']}")
            result = load_pretrained(args.pretrained).evaluate(
                env_id=args.env, world=args.world, env_kwargs=kwargs, episodes=args.episodes, seed=args.seed,
                deterministic=not args.stochastic, progress=sys.stderr.isatty(),
            )  # fmt: skip
        elif args.policy is not None:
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


def _package(args: argparse.Namespace) -> int:
    """``uncertnav-rl package``: the new policy folder and how to use it."""
    folder = package_run(args.run, args.name, description=args.description, into=args.into)
    print(f"packaged {args.run} as policy {args.name!r}: {folder}")
    print(f"  {available(folder.parent)[args.name]}")
    print(f"  uncertnav-rl eval --pretrained {args.name}   |   uncertnav-teach --policy {args.name}")
    if folder.parent.resolve() not in [p.resolve() for p in search_path()]:
        print(f"  (found by name with {POLICIES_ENV}={folder.parent})")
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


def _interrupted_group(out: Path) -> str:
    """What Ctrl-C in the training of a seed group says: where each seed stands, how to go on."""
    if not is_group(out):
        return f"interrupted before the seed group began; nothing written to {out}"
    states = []
    for seed in read_group(out)[1]:
        folder = seed_folder(out, seed)
        state = run_state(folder)
        try:
            where = f"last checkpoint step {checkpoint_state(checkpoint_dir(folder))['step']}"
        except (CheckpointError, KeyError):
            where = "no checkpoint yet"
        states.append(
            f"seed {seed} {'finished' if state == 'finished' else 'not begun' if state == 'new' else where}"
        )
    return f"interrupted; {', '.join(states)}; continue with `uncertnav-rl train --out {out} --resume`"


if __name__ == "__main__":
    raise SystemExit(main())
