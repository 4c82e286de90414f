"""Several seeds of one training configuration (``uncertnav-rl train --seeds 0-4``): a seed group folder with one
run folder per seed, trained one after the other in this process or ``jobs`` at a time in worker processes::

    seeds.json    the group: its seeds and the TrainConfig they share (all but ``seed``)
    seed_N/       the run of seed N: a run folder of :mod:`uncertnav_env.rl.training` (its config, provenance,
                  evaluations and checkpoints, as a single run's)

The group folder follows the output-path convention (:mod:`uncertnav_env.outpaths`): its parent must exist, it
holds nothing but the files above (and each run's lock ``.seed_N.lock`` left by a killed worker), and it is locked
while it trains. A new group needs an empty or new folder. ``resume`` goes on seed by seed: a finished run is
left as it is, an interrupted one resumes from its last checkpoint, one not begun starts; seeds not in the group
yet join it (the same configuration). A worker process runs one seed on one thread (torch, numba and the BLAS
libraries limited to 1); so does a Ray task (``ray``: :mod:`uncertnav_env.rl.seeds_ray`, on a local Ray or a
cluster). :func:`open_group` and :func:`run_seeds`, the two halves of :func:`train_seeds`, let a hyper-parameter
search (:mod:`uncertnav_env.rl.search`) train the seeds of many groups in one pool."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.outpaths import OutputLock, check_entries, check_folder
from uncertnav_env.rl.checkpoints import read_json_object
from uncertnav_env.rl.config import TrainConfig, sb3_class
from uncertnav_env.rl.training import run_state, train
from uncertnav_env.safe_io import parse_json
from uncertnav_env.validate import is_int

GROUP_FILE = "seeds.json"
GROUP_FORMAT = "uncertnav-rl-seeds"
GROUP_FILES = "uncertnav-rl seed group files"
MAX_SEEDS = 100
"""Most seeds in one group."""
ONE_THREAD = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")
"""Environment variables set to 1 in a worker process: torch's, numpy's BLAS and numba's thread pools."""
_SPEC = re.compile(r"(\d+)(?:-(\d+))?")


class SeedRunError(RuntimeError):
    """A seed's training failed in its worker process (the message names the seed, its folder and the error)."""


def parse_seeds(text: str, option: str = "--seeds") -> tuple[int, ...]:
    """``"0-4"``, ``"0,2,5"`` or ``"0-2,7"`` -> the seeds in the order given (ranges inclusive); ValueError
    naming ``option`` for anything else, a range that runs backwards, a seed given twice or more than
    :data:`MAX_SEEDS` seeds (checked before a range is expanded)."""
    seeds: list[int] = []
    for part in text.split(","):
        match = _SPEC.fullmatch(part.strip())
        if match is None:
            raise ValueError(
                f"{option} {text}: expected seeds like 0-4 or 0,2,5 (integers >= 0), got {part!r}"
            )
        low = int(match[1])
        high = low if match[2] is None else int(match[2])
        if high < low:
            raise ValueError(f"{option} {text}: the range {part.strip()} runs backwards (write {high}-{low})")
        if len(seeds) + high - low + 1 > MAX_SEEDS:
            raise ValueError(f"{option} {text}: more than {MAX_SEEDS} seeds")
        seeds.extend(range(low, high + 1))
    return check_seeds(seeds, f"{option} {text}")


def check_seeds(seeds: Sequence[int], what: str = "seeds") -> tuple[int, ...]:
    """``seeds`` as a tuple: 1 to :data:`MAX_SEEDS` integers >= 0, none twice (ValueError starting ``what``)."""
    seeds = tuple(seeds)
    if not 1 <= len(seeds) <= MAX_SEEDS:
        raise ValueError(f"{what}: expected 1 to {MAX_SEEDS} seeds, got {len(seeds)}")
    bad = [s for s in seeds if not is_int(s) or s < 0]
    if bad:
        raise ValueError(f"{what}: seeds are integers >= 0, got {bad[0]!r}")
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise ValueError(f"{what}: seed(s) {', '.join(map(str, twice))} given more than once")
    return tuple(int(s) for s in seeds)


def seed_folder(out: str | os.PathLike[str], seed: int) -> Path:
    """The run folder of ``seed`` in the group folder ``out``."""
    return Path(out) / f"seed_{seed}"


def is_group(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a seed group folder (holds ``seeds.json``)."""
    return (Path(path) / GROUP_FILE).is_file()


def read_group(out: str | os.PathLike[str]) -> tuple[TrainConfig, tuple[int, ...]]:
    """``(config, seeds)`` of the seed group ``out``: its shared TrainConfig (``seed`` = the first seed) and
    seeds; :class:`~uncertnav_env.rl.checkpoints.CheckpointError` (a ValueError) naming the file when it is
    missing or malformed."""
    path = Path(out) / GROUP_FILE
    data = read_json_object(path, "seed group")
    if data.get("format") != GROUP_FORMAT or not isinstance(data.get("config"), dict):
        raise ValueError(f"seed group: {path} is not an {GROUP_FORMAT} file")
    seeds = check_seeds(data.get("seeds") or (), f"seed group: {path}: seeds")
    config = TrainConfig.from_dict({**data["config"], "seed": seeds[0]}, f"seed group: {path}: config")
    return config, seeds


def _write_group(out: Path, config: TrainConfig, seeds: Sequence[int]) -> None:
    shared = {k: v for k, v in config.to_dict().items() if k != "seed"}
    data = {"format": GROUP_FORMAT, "version": 1, "seeds": list(seeds), "config": shared}
    atomic_write_text(out / GROUP_FILE, json.dumps(data, indent=1) + "\n")


def _entries(seeds: Sequence[int]) -> set[str]:
    names = {seed_folder(".", s).name for s in seeds}
    return {GROUP_FILE, *names, *(f".{n}.lock" for n in names)}


def _same_run(a: TrainConfig, b: TrainConfig) -> list[str]:
    """The fields (``seed`` aside) in which ``a`` and ``b`` differ."""
    return [
        f.name for f in fields(TrainConfig) if f.name != "seed" and getattr(a, f.name) != getattr(b, f.name)
    ]


def train_seeds(
    config: TrainConfig | None,
    out_dir: str | os.PathLike[str],
    seeds: Sequence[int] | None = None,
    *,
    jobs: int = 1,
    resume: bool = False,
    progress: bool = True,
    time_limit_s: float | None = None,
    ray: str | None = None,
) -> dict[int, dict[str, Any]]:
    """Train ``config`` once per seed into the seed group folder ``out_dir`` (layout: module docstring), seed
    N's run in ``seed_N/`` with ``config.seed = N``; returns each seed's ``train.json`` content (a finished run's
    read back).

    ``jobs`` > 1 runs that many seeds at a time, each in a worker process on one thread (then ``config``'s
    ``torch_threads`` and ``numba_threads`` must be 1); ``ray`` (``auto``, ``local``, ``[ray://]HOST:PORT``) runs
    each seed as a Ray task on one thread instead (:mod:`uncertnav_env.rl.seeds_ray`; the same per-seed results).
    ``progress`` shows one bar per seed in this process, one line per seed with workers or Ray tasks. With ``resume`` (``config`` may be None: the group's own) the group goes on seed
    by seed, and ``seeds`` (default: the group's) may add seeds. ``time_limit_s`` [s] limits each seed's session.
    Raises ValueError naming the option before anything is written, :class:`SeedRunError` when a worker fails
    (the other seeds running then finish; no new one starts) and whatever :func:`train` raises for a seed run
    here; KeyboardInterrupt stops every seed at its last checkpoint."""
    if seeds is not None:
        seeds = check_seeds(seeds)
    check_runner(jobs, ray)
    kind = "Ray" if ray is not None else jobs
    with open_group(config, out_dir, seeds, resume=resume, jobs=kind) as (config, seeds, runs):
        run_seeds(runs, jobs=jobs, ray=ray, progress=progress, time_limit_s=time_limit_s)
        return {s: read_json_object(seed_folder(out_dir, s) / "train.json", f"seed {s}") for s in seeds}


def check_runner(jobs: int, ray: str | None) -> None:
    """``jobs`` worker processes (1 to the CPU cores here) or the Ray at ``ray`` (with ``jobs`` 1: Ray runs as
    many seeds at a time as its cluster has CPUs): ValueError naming the option otherwise, an unreachable Ray
    included (:func:`uncertnav_env.cluster.check_ray`), before anything is written."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    if not is_int(jobs) or not 1 <= jobs <= cores:
        raise ValueError(f"jobs: expected an int from 1 to the {cores} CPU cores here, got {jobs!r}")
    if ray is not None:
        from uncertnav_env.cluster import check_ray

        if jobs != 1:
            raise ValueError(
                f"jobs {jobs}: Ray runs as many seeds at a time as its cluster has CPUs; give one of the two"
            )
        check_ray(ray)


SeedRun = tuple[int, TrainConfig, Path, str]
"""One seed to train: its seed, config, run folder and the folder's state (:func:`run_state`)."""


@contextlib.contextmanager
def open_group(
    config: TrainConfig | None,
    out_dir: str | os.PathLike[str],
    seeds: Sequence[int] | None,
    *,
    resume: bool,
    jobs: int | str,
) -> Iterator[tuple[TrainConfig, tuple[int, ...], list[SeedRun]]]:
    """The seed group folder ``out_dir`` checked and locked for the body of the ``with``, its group file
    written: yields ``(config, seeds, runs)``, the group's config and seeds and the seeds still to train, for
    :func:`run_seeds`. ``resume``, ``seeds`` and the errors as :func:`train_seeds`; ``jobs``: the worker
    processes, or ``"Ray"`` (each seed on one thread: ``config``'s thread counts must then be 1)."""
    if seeds is not None:
        seeds = check_seeds(seeds)
    out = Path(out_dir)
    known = read_group(out)[1] if resume and is_group(out) else ()
    out = check_folder(out, _entries((*known, *(seeds or ()))), GROUP_FILES)
    with OutputLock(out, "uncertnav-rl train"):
        config, seeds, todo = _plan(config, out, seeds, resume, jobs)
        yield config, seeds, [(s, replace(config, seed=s), seed_folder(out, s), state) for s, state in todo]


def run_seeds(
    runs: Sequence[SeedRun],
    *,
    jobs: int = 1,
    ray: str | None = None,
    progress: bool = True,
    time_limit_s: float | None = None,
) -> None:
    """Train ``runs`` (of one seed group or of several, as :func:`open_group` yields them, their folders
    locked): one after the other in this process, ``jobs`` at a time in worker processes, or as Ray tasks on
    the Ray at ``ray`` (options checked by :func:`check_runner`). :class:`SeedRunError` names every seed that
    failed in a worker or a Ray task."""
    if ray is not None:
        from uncertnav_env.rl.seeds_ray import train_on_ray

        errors = train_on_ray(list(runs), ray, lambda line: _say(progress, line), time_limit_s,
                              env_vars={**dict.fromkeys(ONE_THREAD, "1"), "TQDM_DISABLE": "1"})  # fmt: skip
        if errors:
            raise SeedRunError("; ".join(errors))
    elif jobs == 1:
        for seed, cfg, folder, state in runs:
            _say(progress, f"seed {seed}: {'resuming' if state == 'unfinished' else 'training'} in {folder}")
            train(None if state == "unfinished" else cfg, folder, resume=state == "unfinished",
                  progress=progress, time_limit_s=time_limit_s)  # fmt: skip
    else:
        _in_workers(list(runs), jobs, progress, time_limit_s)


def _plan(
    config: TrainConfig | None, out: Path, seeds: tuple[int, ...] | None, resume: bool, jobs: int | str
) -> tuple[TrainConfig, tuple[int, ...], list[tuple[int, str]]]:
    """The group's config and seeds, and the seeds to train with their run's state (:func:`run_state`), once
    everything is checked and the group file says so (written here). ``jobs``: the worker processes, or
    ``"Ray"`` (Ray tasks: one thread each, as worker processes)."""
    if resume:
        if not is_group(out):
            raise ValueError(f"--resume: {out} is not a seed group (it has no {GROUP_FILE})")
        saved, known = read_group(out)
        if config is not None and _same_run(config, saved):
            raise ValueError(
                f"--resume: {', '.join(_same_run(config, saved))} differ(s) from the group's {out / GROUP_FILE} "
                "(a resume continues the same runs; start a new group in another folder)"
            )
        config, seeds = saved, seeds or known
        check_entries(out, _entries((*known, *seeds)), GROUP_FILES)
        group = (*known, *(s for s in seeds if s not in known))
        check_seeds(group, f"seed group {out}")
    else:
        if config is None or seeds is None:
            raise ValueError("config: a new seed group needs a TrainConfig and its seeds")
        held = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
        if GROUP_FILE in held:
            raise ValueError(
                f"--out {out}: already holds a seed group (resume it with --resume, or choose another folder)"
            )
        if held:
            raise ValueError(
                f"--out {out}: holds {', '.join(held)}; a new seed group needs an empty or new folder"
            )
        for s in seeds:
            replace(config, seed=s)  # each seed's config is checked before anything is written
        group = seeds
    check_threads(config, jobs)
    sb3_class(config.algo)  # its package is installed: checked before the group file is written
    states = [(s, run_state(seed_folder(out, s))) for s in seeds]
    _write_group(out, config, group)
    return config, seeds, [(s, state) for s, state in states if state != "finished"]


def check_threads(config: TrainConfig, jobs: int | str) -> None:
    """A seed in a worker process (``jobs`` > 1) or a Ray task (``jobs`` ``"Ray"``) runs on one thread:
    ValueError naming the option where ``config``'s ``torch_threads`` or ``numba_threads`` is not 1."""
    if jobs == "Ray" or jobs > 1:
        many = {k: v for k in ("torch_threads", "numba_threads") if (v := getattr(config, k)) != 1}
        if many:
            name, value = next(iter(many.items()))
            where = (
                "--ray: each seed's Ray task" if jobs == "Ray" else f"jobs {jobs}: each seed's worker process"
            )
            raise ValueError(
                f"{where} runs on one thread, but {name} is {value} (--{name.replace('_', '-')} 1, or jobs 1)"
            )


def _say(progress: bool, line: str) -> None:
    if progress:
        print(f"uncertnav-rl: {line}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------------------
# Worker processes

_WORKER = "import sys; from uncertnav_env.rl.seeds import run_worker; sys.exit(run_worker(sys.argv[1]))"


def run_worker(job: str) -> int:
    """A worker process's training of one seed (``job``: JSON of ``config``, ``out``, ``resume`` and
    ``time_limit_s``): 0 when done, 2 with the message of a ValueError or OSError on stderr, 130 after Ctrl-C."""
    spec = parse_json(job, "the seed worker's job")
    config = None if spec["resume"] else TrainConfig.from_dict(spec["config"])
    try:
        train(config, spec["out"], resume=spec["resume"], progress=False, time_limit_s=spec["time_limit_s"])
    except KeyboardInterrupt:
        return 130
    except (ValueError, OSError) as exc:
        print(exc, file=sys.stderr)
        return 2
    return 0


def _in_workers(runs: list, jobs: int, progress: bool, time_limit_s: float | None) -> None:
    """Train ``runs`` (seed, config, folder, state) in worker processes, ``jobs`` at a time."""
    import uncertnav_env

    env = {**os.environ, **dict.fromkeys(ONE_THREAD, "1")}
    root = str(Path(uncertnav_env.__file__).resolve().parent.parent)  # the workers run this same code
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    live: dict[int, subprocess.Popen] = {}
    lock, stopping = threading.Lock(), threading.Event()

    def one(seed: int, config: TrainConfig, folder: Path, state: str) -> None:
        job = {"config": config.to_dict(), "out": str(folder), "resume": state == "unfinished",
               "time_limit_s": time_limit_s}  # fmt: skip
        with lock:
            if stopping.is_set():
                return
            _say(
                progress,
                f"seed {seed}: {'resuming' if job['resume'] else 'training'} in {folder} (worker process)",
            )
            proc = live[seed] = subprocess.Popen(
                [sys.executable, "-c", _WORKER, json.dumps(job)],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        _, err = proc.communicate()
        with lock:
            live.pop(seed, None)
        if proc.returncode == 130 or stopping.is_set():
            return
        if proc.returncode != 0:
            stopping.set()
            tail = "\n".join(err.strip().splitlines()[-15:]) or f"exit status {proc.returncode}"
            raise SeedRunError(f"seed {seed} ({folder}): {tail}")
        _say(progress, f"seed {seed}: done ({folder})")

    pool = ThreadPoolExecutor(jobs)
    futures: list[Future] = [pool.submit(one, *run) for run in runs]
    try:
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            if any(f.exception() for f in done):
                stopping.set()
    except KeyboardInterrupt:
        stopping.set()
        with lock:  # a Ctrl-C in the terminal has reached the workers too; a SIGINT to this process alone not
            for proc in live.values():
                proc.send_signal(signal.SIGINT)
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    errors = [str(f.exception()) for f in futures if f.exception() is not None]
    if errors:
        raise SeedRunError("; ".join(errors))
