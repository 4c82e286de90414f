"""What the evaluating commands share (``uncertnav-evaluate``, ``uncertnav-rl``): the env and evaluation
options, ``KEY=VALUE`` option lists read as YAML, and the ``--out PREFIX`` of an evaluation: checked and locked
by the output-path convention (:mod:`uncertnav_env.outpaths`), then written and reported."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from uncertnav_env.evaluation import DEFAULT_ENV_ID, Evaluation
from uncertnav_env.outpaths import OutputLock, check_file
from uncertnav_env.safe_io import parse_yaml
from uncertnav_env.validate import short_repr


def parse_env_kwargs(items: Sequence[str], option: str = "--env-kwarg") -> dict[str, Any]:
    """``["key=value", ...]`` -> dict, values read as YAML (``uncertainty=laplace``, ``goal_distance=[1, 4]``,
    ``curriculum=true``); ValueError naming ``option`` otherwise."""
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{option}: expected KEY=VALUE, got {short_repr(item)}")
        out[key.strip()] = parse_yaml(text, f"{option} {key.strip()}")  # errors: "OPTION KEY: <yaml>: ..."
    return out


def add_env_arguments(parser: argparse.ArgumentParser, env_default: str | None = DEFAULT_ENV_ID) -> None:
    """The ``--env``, ``--world`` and ``--env-kwarg`` options."""
    parser.add_argument("--env", default=env_default, help=f"registered env id (default {env_default})")
    parser.add_argument("--world", help="world name or world file (default: the id's world)")
    parser.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
                        help="env option, value read as YAML (repeat: --env-kwarg uncertainty=laplace)")  # fmt: skip


def add_evaluation_arguments(parser: argparse.ArgumentParser, seed_default: int | None = 0) -> None:
    """The ``--episodes``, ``--seed``, ``--stochastic`` and ``--out`` options."""
    parser.add_argument("--episodes", type=int, default=50, help="episodes (default 50)")
    parser.add_argument("--seed", type=int, default=seed_default,
                        help=f"episode i resets with seed + i (default {seed_default})")  # fmt: skip
    parser.add_argument("--stochastic", action="store_true", help="sample a model's actions (default: mode)")
    parser.add_argument("--out", type=Path, help="write OUT.json, OUT.csv and OUT_episodes.csv")


@contextlib.contextmanager
def evaluation_output(path: Path | None, command: str) -> Iterator[Path | None]:
    """``path``, the ``--out`` file prefix of an evaluation (``OUT.json``, ``OUT.csv``, ...), checked before any
    work (:func:`~uncertnav_env.outpaths.check_file`: not a folder, its parent exists) and locked for
    ``command`` while the body runs (:class:`~uncertnav_env.outpaths.OutputLock`); None: nothing to write."""
    if path is None:
        yield None
        return
    out = check_file(path)
    with OutputLock(out, command):
        yield out


def report(result: Evaluation, out: Path | None) -> None:
    """Print ``result`` and, with ``out``, write its files and say where (the command lines' output)."""
    print(result.format())
    if out is not None:
        for path in result.write(out).values():
            print(f"wrote {path}")
