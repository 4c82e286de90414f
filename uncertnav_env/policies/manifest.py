"""The folder of one pretrained policy and its manifest: what the files are, their sha256, and the one-line
description that :func:`uncertnav_env.policies.available` lists.

A policy folder ``NAME/`` holds::

    model.zip          the SB3 model of the run's latest checkpoint
    vecnormalize.pkl   its VecNormalize statistics (runs with normalisation only)
    config.json        the run's TrainConfig: env id, world, env options, algorithm, seed, hyper-parameters
    evaluation.json    the run's final evaluation (eval/final.json): every episode, its summary, provenance
    manifest.json      written last: format, name, description, env id and options, steps, seed, the
                       evaluation's success, and the sha256 and size of every file above

Every file the manifest lists is checked against its sha256 before anything is unpickled or loaded; a missing,
changed or unlisted required file is a :class:`PolicyError` naming it.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from uncertnav_env.rl.checkpoints import CheckpointError, read_json_object

MANIFEST = "manifest.json"
FORMAT = "uncertnav-policy"
VERSION = 1
MODEL, STATS, CONFIG, EVALUATION = "model.zip", "vecnormalize.pkl", "config.json", "evaluation.json"
FILES = (MODEL, STATS, CONFIG, EVALUATION)
"""The files a policy folder may hold besides the manifest (:data:`STATS` only with normalisation)."""
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")
"""A policy name: letters, digits, ``_ . + -``, at most 64 characters, not starting with ``.``, ``-`` or ``+``."""
MAX_DESCRIPTION = 200
"""Longest description [characters]."""


class PolicyError(ValueError):
    """A policy that cannot be found, packaged or loaded (the message names the policy and the file)."""


def check_name(name: Any, option: str = "name") -> str:
    """``name`` if it is a valid policy name (:data:`NAME`), else :class:`PolicyError` naming ``option``."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise PolicyError(
            f"{option} {name!r}: a policy name is 1-64 letters, digits and _ . + - (not first: . + -), "
            "such as room-laplace+"
        )
    return name


def check_description(text: Any, option: str = "description") -> str:
    """``text`` if it is one printable line of at most :data:`MAX_DESCRIPTION` characters."""
    if not isinstance(text, str) or len(text) > MAX_DESCRIPTION or not text.isprintable():
        raise PolicyError(
            f"{option}: expected one line of at most {MAX_DESCRIPTION} printable characters, got {text!r:.80}"
        )
    return text


def sha256(path: Path) -> str:
    """The sha256 (hex) of the file ``path``, read now (never a cached value)."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def file_entries(folder: Path, names: list[str]) -> dict[str, dict[str, Any]]:
    """``{name: {"sha256", "bytes"}}`` of the files ``names`` in ``folder``."""
    return {n: {"sha256": sha256(folder / n), "bytes": (folder / n).stat().st_size} for n in names}


def manifest_text(entries: dict[str, Any]) -> str:
    """The manifest's JSON text of ``entries`` (with :data:`FORMAT` and :data:`VERSION`)."""
    return json.dumps({"format": FORMAT, "version": VERSION, **entries}, indent=1) + "\n"


def read_manifest(folder: Path, label: str) -> dict[str, Any]:
    """The manifest of the policy folder ``folder``, its format checked; :class:`PolicyError` starting with
    ``label`` (``policy 'NAME'``) and naming the file otherwise."""
    path = folder / MANIFEST
    try:
        data = read_json_object(path, label)
    except CheckpointError as exc:
        raise PolicyError(str(exc)) from None
    if data.get("format") != FORMAT or data.get("version") != VERSION:
        raise PolicyError(
            f"{label}: {path} is not an {FORMAT} manifest of version {VERSION} "
            f"(format {data.get('format')!r}, version {data.get('version')!r})"
        )
    for key, kind in (("env_id", str), ("env_kwargs", dict), ("files", dict), ("steps", int)):
        if not isinstance(data.get(key), kind):
            raise PolicyError(
                f"{label}: {path}: {key}: expected a {kind.__name__}, got {data.get(key)!r:.80}"
            )
    return data


def verify_files(folder: Path, manifest: dict[str, Any], label: str) -> None:
    """Check that the manifest lists the files of a policy folder (:data:`FILES`; :data:`STATS` may be absent),
    that each exists and that its sha256 is the listed one; :class:`PolicyError` naming the first that is not."""
    listed, path = manifest["files"], folder / MANIFEST
    unknown = sorted(set(listed) - set(FILES))
    if unknown:
        raise PolicyError(
            f"{label}: {path} lists {unknown[0]!r}, not a file of a policy folder ({', '.join(FILES)})"
        )
    for name in FILES:
        if name not in listed:
            if name == STATS:
                continue
            raise PolicyError(f"{label}: {path} lists no {name!r} (package the policy again)")
        file, entry = folder / name, listed[name]
        if not file.is_file():
            raise PolicyError(f"{label}: {file} is missing (listed in {path})")
        want = entry.get("sha256") if isinstance(entry, dict) else None
        got = sha256(file)
        if got != want:
            raise PolicyError(
                f"{label}: {file}: sha256 {got} differs from the {want!r} of {path} (the file was changed or "
                "damaged after packaging; restore it or package the policy again)"
            )


def describe(name: str, manifest: dict[str, Any]) -> str:
    """One line: the policy's env id and options, algorithm, steps, seed and evaluation success."""
    options = ", ".join(f"{k}={v}" for k, v in manifest["env_kwargs"].items())
    ev = manifest.get("evaluation") or {}
    success = ev.get("success")
    result = (
        f"success {success:.1%} over {ev.get('episodes')} episodes (seed {ev.get('seed')})"
        if isinstance(success, int | float)
        else "no evaluation"
    )
    text = (
        f"{name}: {manifest['env_id']}{f' ({options})' if options else ''}, {str(manifest.get('algo', '?')).upper()} "
        f"{manifest['steps']:,} steps, seed {manifest.get('seed')}, {result}"
    )
    return f"{text}; {manifest['description']}" if manifest.get("description") else text
