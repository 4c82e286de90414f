"""The seeds of a seed group as Ray tasks (``uncertnav-rl train --seeds 0-4 --ray auto|local|ADDRESS``): one task
per seed (one CPU each, or an equal share when there are more seeds than CPUs), on a local Ray or any node of a
cluster, each training its seed exactly as :func:`uncertnav_env.rl.training.train` does in this process (on one
thread: same results as serial).

No shared file system is needed: a task gets the seed's run folder (for a resume: its config, checkpoints and
evaluations so far) as bytes, trains in a temporary folder on its node and returns the whole run folder; this
process writes it into ``seed_N/`` (every file atomically, ``checkpoints/latest.json`` and ``train.json`` last) and
removes the checkpoints the training pruned. So a seed's files reach the group folder when its task finishes: a
seed still running when the command is stopped (Ctrl-C) keeps its folder as it was, and a resume starts it again
from there. Plain Ray tasks rather than Ray Tune: the seed group already is the experiment (its folder, resume and
report); Tune would add a second result layout and trial bookkeeping around the same ``train`` call."""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from uncertnav_env.atomic import atomic_write_bytes
from uncertnav_env.cluster import RaySession
from uncertnav_env.rl.checkpoints import CHECKPOINT_NAME
from uncertnav_env.rl.config import TrainConfig

RunFiles = dict[str, bytes]
"""A run folder as ``{relative path: bytes}``."""
LAST = ("checkpoints/latest.json", "train.json")
"""Written after every other file of a returned run folder (a reader sees the old checkpoint or the new one)."""


def folder_files(folder: Path) -> RunFiles:
    """Every file under ``folder`` (none when it does not exist), by its path relative to ``folder``."""
    if not folder.is_dir():
        return {}
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def write_run(folder: Path, files: Mapping[str, bytes]) -> None:
    """Write the run folder ``files`` (returned by a task) into ``folder``: every file atomically, the files of
    :data:`LAST` last, then remove the checkpoint folders the training pruned (only ``checkpoints/step_N``
    folders, which the training wrote)."""
    for rel in sorted(files, key=lambda r: (r in LAST, LAST.index(r) if r in LAST else 0, r)):
        if Path(rel).is_absolute() or ".." in Path(rel).parts:
            raise ValueError(f"seed run: the returned file {rel!r} is not inside the run folder")
        atomic_write_bytes(folder / rel, files[rel])
    kept = {Path(rel).parts[1] for rel in files if rel.startswith("checkpoints/") and rel.count("/") >= 2}
    checkpoints = folder / "checkpoints"
    if checkpoints.is_dir():
        for p in checkpoints.iterdir():
            if CHECKPOINT_NAME.fullmatch(p.name) and p.is_dir() and not p.is_symlink() and p.name not in kept:
                shutil.rmtree(p)


def train_seed_task(
    config: dict[str, Any], resume: bool, files: Mapping[str, bytes], time_limit_s: float | None, name: str
) -> RunFiles:
    """One seed's training in a Ray worker: ``files`` (a resume: the run folder so far) written into a
    temporary folder, :func:`train` there, and the run folder returned. An error is a RuntimeError
    ``TYPE: MESSAGE`` with the temporary folder's path replaced by ``name`` (the seed's folder in the group)."""
    from uncertnav_env.rl.training import train

    with tempfile.TemporaryDirectory(prefix="uncertnav-seed-") as tmp:
        folder = Path(tmp) / "run"
        folder.mkdir()
        for rel, data in files.items():
            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
            (folder / rel).write_bytes(data)
        try:
            train(None if resume else TrainConfig.from_dict(config), folder, resume=resume, progress=False,
                  time_limit_s=time_limit_s)  # fmt: skip
        except Exception as exc:  # sent back by Ray: its message must name the driver's folder, not ours
            raise RuntimeError(f"{type(exc).__name__}: {str(exc).replace(str(folder), name)}") from None
        return folder_files(folder)


def task_cpus(seeds: int, cpus: float) -> float:
    """The CPUs each seed's task asks for: one, or an equal share of the cluster's ``cpus`` when there are more
    seeds than CPUs, so that every seed runs at once and no core idles while a last wave finishes (5 seeds on 2
    CPUs: 0.4 each, the group done in about 5/2 seed-times instead of 3). A seed trains on one thread either way,
    so its results do not depend on the share."""
    if seeds <= cpus or cpus <= 0:
        return 1.0
    return (
        math.floor(cpus / seeds * 10_000) / 10_000
    )  # Ray keeps 4 decimals: round down, or the last one waits


def train_on_ray(
    runs: list, address: str, say, time_limit_s: float | None, env_vars: Mapping[str, str]
) -> list[str]:
    """Train ``runs`` (seed, config, folder, state) as Ray tasks on the Ray at ``address``, each with
    :func:`task_cpus` CPUs; ``say(line)`` reports each start and end. After a failure no new seed starts and the
    running ones finish; returns the failures, ``"seed N (FOLDER): ERROR"`` each. Ctrl-C cancels the tasks."""
    session = RaySession(address)
    ray = session.ray
    cpus = task_cpus(len(runs), session.cpus)
    task = ray.remote(num_cpus=cpus, max_retries=0, runtime_env={"env_vars": dict(env_vars)})(train_seed_task)
    todo, live, errors = list(runs), {}, []
    try:
        while todo or live:
            while todo and not errors and len(live) < max(1, round(session.cpus / cpus)):
                seed, config, folder, state = todo.pop(0)
                resume = state == "unfinished"
                files = folder_files(folder) if resume else {}
                live[task.remote(config.to_dict(), resume, files, time_limit_s, str(folder))] = (seed, folder)
                say(f"seed {seed}: {'resuming' if resume else 'training'} in {folder} (Ray task)")
            if not live:
                break
            (ref,), _ = ray.wait(list(live), num_returns=1)
            seed, folder = live.pop(ref)
            try:
                write_run(folder, ray.get(ref))
            except ray.exceptions.RayTaskError as exc:  # train raised: "TYPE: MESSAGE" (train_seed_task)
                cause = getattr(exc, "cause", None)
                errors.append(f"seed {seed} ({folder}): {cause if cause is not None else exc}")
                continue
            except ray.exceptions.RayError as exc:  # the worker died
                lines = str(exc).strip().splitlines()
                errors.append(
                    f"seed {seed} ({folder}): its Ray worker died ({type(exc).__name__}: {lines[0] if lines else ''})"
                )
                continue
            say(f"seed {seed}: done ({folder})")
    except KeyboardInterrupt:
        for ref in live:
            ray.cancel(ref, force=True)
        raise
    finally:
        session.close()
    return errors
