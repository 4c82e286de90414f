"""Packaging a training run as a pretrained policy (``uncertnav-rl package RUN --name NAME``).

The run's latest checkpoint (model and normalisation), its ``config.json`` and its final evaluation
(``eval/final.json``, of that same step) are copied into a staging folder beside the new policy folder, the
manifest with every file's sha256 is written last, and the staging folder is renamed to ``NAME`` at once. The
policy folder is locked while it is written (``.NAME.lock``, :class:`~uncertnav_env.outpaths.OutputLock`); an
existing policy folder is never replaced, and a staging folder left by a killed packaging is removed by the next.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import warnings
from pathlib import Path
from typing import Any

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.evaluation import Evaluation
from uncertnav_env.outpaths import OutputLock
from uncertnav_env.policies.manifest import (
    CONFIG,
    EVALUATION,
    MANIFEST,
    MODEL,
    STATS,
    PolicyError,
    check_description,
    check_name,
    file_entries,
    manifest_text,
)
from uncertnav_env.policies.store import POLICIES_ENV, search_path
from uncertnav_env.rl.checkpoints import checkpoint_dir, checkpoint_state, load_checkpoint, read_json_object
from uncertnav_env.rl.config import TrainConfig
from uncertnav_env.rl.envs import training_env_kwargs
from uncertnav_env.safe_io import read_bytes

MAX_MODEL_BYTES = 8 * 2**20
"""Largest ``model.zip`` packaged [bytes]: a shipped policy goes into the wheel."""
WARN_MODEL_BYTES = 2 * 2**20
"""Size [bytes] of ``model.zip`` beyond which packaging warns."""
STAGING = ".staging-"
"""Infix of the staging folder's name: ``.NAME.staging-XXXXXXXX``."""


def package_run(
    run: str | os.PathLike[str],
    name: str,
    *,
    description: str = "",
    into: str | os.PathLike[str] | None = None,
) -> Path:
    """Package the SB3 run folder ``run`` (a seed group's ``seed_N`` too) as the policy ``name`` in the
    policies folder ``into`` (default: the first folder of :envvar:`UNCERTNAV_POLICIES`, else the package's
    shipped folder); the new policy folder. :class:`PolicyError` naming the file or option when the run is not
    a finished, readable SB3 run, its model is larger than :data:`MAX_MODEL_BYTES`, or ``name`` is taken."""
    check_name(name, "--name")
    check_description(description, "--description")
    run = Path(run)
    folder, step, config, evaluation = _run_parts(run)
    size = (folder / MODEL).stat().st_size
    if size > MAX_MODEL_BYTES:
        raise PolicyError(
            f"RUN {run}: {folder / MODEL} is {size / 2**20:.1f} MiB, more than the {MAX_MODEL_BYTES / 2**20:.0f} "
            "MiB a packaged policy may have (a shipped policy goes into the wheel): train a smaller network"
        )
    if size > WARN_MODEL_BYTES:
        warnings.warn(f"{folder / MODEL} is {size / 2**20:.1f} MiB: the wheel grows by it", stacklevel=2)
    root = Path(into) if into is not None else search_path()[0]
    option = (
        "--into"
        if into is not None
        else (POLICIES_ENV if os.environ.get(POLICIES_ENV) else "policies folder")
    )
    if not root.is_dir():
        raise PolicyError(f"{option} {root}: no such folder")
    entries = {
        "name": name,
        "description": description,
        "algo": config.algo,
        "env_id": config.env_id,
        "env_kwargs": training_env_kwargs(config),
        "steps": step,
        "seed": config.seed,
        "checkpoint": folder.name,
        "evaluation": _evaluation_entry(evaluation),
    }
    return _write(root / name, folder, config, run / "eval" / "final.json", entries, option)


def _run_parts(run: Path) -> tuple[Path, int, TrainConfig, Evaluation]:
    """``(latest checkpoint folder, its step, config, final evaluation)`` of the run ``run``, all checked."""
    from uncertnav_env.rl.rllib import is_rllib_run
    from uncertnav_env.rl.seeds import is_group

    if is_group(run):
        raise PolicyError(f"RUN {run}: a seed group; package one of its seed folders ({run / 'seed_0'}, ...)")
    if (run / "state.json").is_file():
        raise PolicyError(f"RUN {run}: a checkpoint folder; give its run folder ({run.parent.parent})")
    if is_rllib_run(run):
        raise PolicyError(f"RUN {run}: an RLlib run; policies are packaged from SB3 runs (ppo, sac)")
    config = TrainConfig.from_dict(
        read_json_object(run / "config.json", f"RUN {run}"), str(run / "config.json")
    )
    folder = checkpoint_dir(run)
    step = checkpoint_state(folder).get("step")
    final = run / "eval" / "final.json"
    try:
        evaluation = Evaluation.from_dict(read_json_object(final, f"RUN {run}"))
    except (KeyError, TypeError) as exc:
        raise PolicyError(
            f"RUN {run}: {final} is not an evaluation file ({type(exc).__name__}: {exc})"
        ) from None
    if evaluation.setup.get("step") != step:
        raise PolicyError(
            f"RUN {run}: {final} evaluates step {evaluation.setup.get('step')}, its latest checkpoint "
            f"{folder.name} is step {step}: finish the run (uncertnav-rl train --out {run} --resume)"
        )
    load_checkpoint(folder)  # a corrupt checkpoint is refused here, not when the policy is loaded
    return folder, step, config, evaluation


def _evaluation_entry(evaluation: Evaluation) -> dict[str, Any]:
    """The manifest's summary of the final evaluation: episodes, seed, success, collision and time-out rates,
    mean SPL."""
    s = evaluation.summary()
    return {
        "episodes": s["episodes"],
        "seed": evaluation.setup.get("seed"),
        "success": s["success"]["rate"],
        "collision": s["collision"]["rate"],
        "timeout": s["timeout"]["rate"],
        "spl": s["spl"]["mean"],
    }


def _write(
    out: Path, checkpoint: Path, config: TrainConfig, final: Path, entries: dict[str, Any], option: str
) -> Path:
    """Write the policy folder ``out`` through a staging folder, under its lock (module docstring)."""
    taken = (
        f"--name {out.name}: policy folder {out} exists ({option} {out.parent}); a packaged policy is never "
        "replaced: choose another --name, or remove that folder yourself"
    )
    if out.exists():
        raise PolicyError(taken)
    with OutputLock(out, "uncertnav-rl package", "--name") as lock:
        for stale in lock.stale:  # the staging folder of a packaging killed while holding this lock
            if stale.startswith(f".{out.name}{STAGING}") and Path(stale).name == stale:
                shutil.rmtree(out.parent / stale, ignore_errors=True)
        if out.exists():
            raise PolicyError(taken)
        staging = out.with_name(f".{out.name}{STAGING}{secrets.token_hex(4)}")
        lock.record(staging.name)  # before it exists: a kill from here on leaves it named in the lock
        try:
            os.mkdir(staging)
            names = [MODEL, *([STATS] if config.normalize else []), CONFIG, EVALUATION]
            sources = {MODEL: checkpoint / MODEL, STATS: checkpoint / STATS, EVALUATION: final}
            for n in names:
                if n == CONFIG:
                    atomic_write_text(staging / CONFIG, json.dumps(config.to_dict(), indent=1) + "\n")
                else:
                    atomic_write_bytes(staging / n, read_bytes(sources[n], limit=MAX_MODEL_BYTES + 1))
            manifest = manifest_text({**entries, "files": file_entries(staging, names)})
            atomic_write_text(staging / MANIFEST, manifest)
            os.rename(staging, out)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    return out
