"""A hyper-parameter search (``uncertnav-rl search``): a grid of hyper-parameter values, or a random sample of its
points, x seeds. Each point is one seed group (:mod:`uncertnav_env.rl.seeds`), and every seed of every point is
trained by the seed groups' own runner (:func:`~uncertnav_env.rl.seeds.run_seeds`): one after the other in this
process, ``jobs`` at a time in worker processes, or as plain Ray tasks (``ray``; the same per-seed results as
serially). The result folder::

    search.json      the search: the shared config, the seeds, the grid, the sample and its points
    config_KK/       point KK's seed group (seeds.json, seed_N/), a RUN of ``uncertnav-rl report``
    report/          ``uncertnav-rl report`` of every point (report.md, report.json, learning_curves.png)
    summary.md       one row per point, best first: its values, the IQM over its seeds with the stratified
                     bootstrap 95% interval of success, collision and SPL, each seed's success; the baselines
    summary.json     the same as data

The folder follows the output-path convention (:mod:`uncertnav_env.outpaths`): a new search needs an empty or new
folder, it holds nothing but the files above (and the locks of its seed groups and report) and is locked while it
runs. ``resume`` goes on where a search stopped: finished seeds are left as they are, interrupted ones resume
from their last checkpoint, and the report and summary are written anew."""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import random
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.outpaths import OutputLock, check_folder
from uncertnav_env.rl.checkpoints import read_json_object
from uncertnav_env.rl.config import HyperparameterError, TrainConfig
from uncertnav_env.rl.report import interval, percent, write_report
from uncertnav_env.rl.seeds import check_runner, check_seeds, check_threads, is_group, open_group, run_seeds
from uncertnav_env.validate import is_int

SEARCH_FILE = "search.json"
SEARCH_FORMAT = "uncertnav-rl-search"
SEARCH_FILES = "uncertnav-rl search files"
MAX_POINTS = 100
"""Most points (seed groups) in one search."""
METRICS = ("success", "collision", "spl")
"""The summary's metrics (the report has them all); points are ranked by success, then SPL."""
OWN = " (the runs' own final evaluations)"


def point_folder(index: int) -> str:
    """The name of point ``index``'s seed group folder in the search folder."""
    return f"config_{index:02d}"


@dataclass(frozen=True)
class SearchSpec:
    """A search: ``base`` (every point's TrainConfig but its seed and the grid's hyper-parameters), ``seeds``,
    ``grid`` (hyper-parameter -> the values to try, in order) and ``sample``: None for every point of the grid,
    else that many of them drawn without replacement by a generator seeded with ``sample_seed`` (a random
    search over the grid). Every point's config is checked when the spec is made: ValueError naming the field."""

    base: TrainConfig
    seeds: tuple[int, ...]
    grid: dict[str, list[Any]] = field(default_factory=dict)
    sample: int | None = None
    sample_seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "seeds", check_seeds(self.seeds, "seeds"))
        if not isinstance(self.grid, dict) or not self.grid:
            raise ValueError("--grid: give at least one hyper-parameter and its values (--grid KEY=[V1, V2])")
        for key, values in self.grid.items():
            if not isinstance(values, list) or not values:
                raise ValueError(
                    f"--grid {key}: expected a list of values like [1.0e-4, 3.0e-4], got {values!r}"
                )
            texts = [json.dumps(v, sort_keys=True) for v in values]
            if len(set(texts)) < len(texts):
                raise ValueError(f"--grid {key}: a value given twice in {values!r}")
            if key in self.base.hyperparameters:
                raise ValueError(f"--grid {key}: also given by --hp (a hyper-parameter is fixed or searched)")
        size = math.prod(len(v) for v in self.grid.values())
        if self.sample is not None and (not is_int(self.sample) or not 1 <= self.sample <= size):
            raise ValueError(
                f"--sample: expected an int from 1 to the grid's {size} points, got {self.sample!r}"
            )
        if not is_int(self.sample_seed) or self.sample_seed < 0:
            raise ValueError(f"--sample-seed: expected an int >= 0, got {self.sample_seed!r}")
        if (self.sample or size) > MAX_POINTS:
            raise ValueError(f"--grid: {size} points, more than {MAX_POINTS} (--sample N draws N of them)")
        object.__setattr__(self, "base", replace(self.base, seed=0))  # a point's seeds are its group's
        for point in self.points():
            try:
                config = self.config(point)
            except HyperparameterError as exc:
                value = point.get(exc.key)
                raise ValueError(f"--grid {exc.key}={json.dumps(value)}: {exc.reason}") from None
        for seed in self.seeds:  # seed + total_steps < 2**32, before anything is written
            replace(config, seed=seed)

    def points(self) -> list[dict[str, Any]]:
        """The hyper-parameter values of each point: the grid's product in order (the first key slowest), or
        the sample's points in that order."""
        keys, values = list(self.grid), list(self.grid.values())
        if self.sample is None:
            return [dict(zip(keys, p, strict=True)) for p in itertools.product(*values)]
        size = math.prod(len(v) for v in values)
        picked = sorted(random.Random(self.sample_seed).sample(range(size), self.sample))
        points = []
        for index in picked:
            point = {}
            for key, options in reversed(list(zip(keys, values, strict=True))):
                index, digit = divmod(index, len(options))
                point[key] = options[digit]
            points.append({k: point[k] for k in keys})
        return points

    def config(self, point: dict[str, Any]) -> TrainConfig:
        """The TrainConfig of ``point`` (its seed: the first of :attr:`seeds`)."""
        hp = {**self.base.hyperparameters, **point}
        return replace(self.base, seed=self.seeds[0], hyperparameters=hp)

    def to_dict(self) -> dict[str, Any]:
        base = {k: v for k, v in self.base.to_dict().items() if k != "seed"}
        return {"format": SEARCH_FORMAT, "version": 1, "base": base, "seeds": list(self.seeds),
                "grid": self.grid, "sample": self.sample, "sample_seed": self.sample_seed,
                "points": [{"folder": point_folder(k), "hyperparameters": p} for k, p in enumerate(self.points())]}  # fmt: skip

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str) -> SearchSpec:
        if data.get("format") != SEARCH_FORMAT or not isinstance(data.get("base"), dict):
            raise ValueError(f"{source}: is not an {SEARCH_FORMAT} file")
        try:
            base = TrainConfig.from_dict({**data["base"], "seed": 0}, f"{source}: base")
            return cls(base, tuple(data["seeds"]), data["grid"], data["sample"], data["sample_seed"])
        except (KeyError, TypeError) as exc:
            raise ValueError(
                f"{source}: is not an {SEARCH_FORMAT} file ({type(exc).__name__}: {exc})"
            ) from None


def read_search(out: str | os.PathLike[str], what: str = "search") -> SearchSpec:
    """The search in the folder ``out`` (its ``search.json``); ValueError starting ``WHAT: PATH``."""
    path = Path(out) / SEARCH_FILE
    return SearchSpec.from_dict(read_json_object(path, what), f"{what}: {path}")


def _entries(spec: SearchSpec) -> set[str]:
    names = [point_folder(k) for k in range(len(spec.points()))]
    return {SEARCH_FILE, "summary.md", "summary.json", "report", ".report.lock", *names,
            *(f".{n}.lock" for n in names)}  # fmt: skip


def run_search(
    spec: SearchSpec | None,
    out_dir: str | os.PathLike[str],
    *,
    resume: bool = False,
    jobs: int = 1,
    ray: str | None = None,
    progress: bool = True,
    time_limit_s: float | None = None,
    reps: int = 50_000,
    baselines: Sequence[str] = ("go_to_goal",),
) -> dict[str, Any]:
    """Run the search ``spec`` into the folder ``out_dir`` (layout: module docstring) and return the content of
    ``summary.json``. ``jobs``, ``ray``, ``progress`` and ``time_limit_s`` [s] as
    :func:`~uncertnav_env.rl.seeds.train_seeds` (every seed of every point in one pool: ``jobs`` worker
    processes or as many Ray tasks at a time as the cluster has CPUs); ``resume`` goes on with the folder's own
    search (``spec`` None, or equal to it); ``reps`` bootstrap resamples, ``baselines`` as
    :func:`~uncertnav_env.rl.report.write_report`. Bad options are ValueErrors before anything is written."""
    check_runner(jobs, ray)
    out = Path(out_dir)
    if resume:
        saved = read_search(out, "--resume")
        if spec is not None and spec != saved:
            raise ValueError(
                f"--resume: the search differs from {out / SEARCH_FILE} (start a new one elsewhere)"
            )
        spec = saved
    elif spec is None:
        raise ValueError("spec: a new search needs a SearchSpec")
    out = check_folder(out, _entries(spec), SEARCH_FILES)
    with OutputLock(out, "uncertnav-rl search"):
        held = sorted(p.name for p in out.iterdir()) if out.is_dir() and not resume else []
        if SEARCH_FILE in held:
            raise ValueError(
                f"--out {out}: already holds a search (go on with --resume, or choose another folder)"
            )
        if held:
            raise ValueError(
                f"--out {out}: holds {', '.join(held)}; a new search needs an empty or new folder"
            )
        check_threads(spec.base, "Ray" if ray is not None else jobs)
        folders = [out / point_folder(k) for k in range(len(spec.points()))]
        out.mkdir(
            exist_ok=True
        )  # nothing fails from here on but the file system: every point's config is checked
        with contextlib.ExitStack() as groups:
            runs = []
            for folder, point in zip(folders, spec.points(), strict=True):
                group = open_group(spec.config(point), folder, spec.seeds, resume=resume and is_group(folder),
                                   jobs="Ray" if ray is not None else jobs)  # fmt: skip
                runs += groups.enter_context(group)[2]  # every group checked and planned before any training
            if not resume:
                atomic_write_text(out / SEARCH_FILE, json.dumps(spec.to_dict(), indent=1) + "\n")
            run_seeds(runs, jobs=jobs, ray=ray, progress=progress, time_limit_s=time_limit_s)
        report = write_report(folders, out / "report", baselines=baselines, reps=reps)
        summary = _summary(spec, report)
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
        atomic_write_text(out / "summary.md", summary_markdown(summary))
    return summary


def _summary(spec: SearchSpec, report: dict[str, Any]) -> dict[str, Any]:
    """``summary.json`` from the report of the search's points (one row group each, in the points' order)."""
    rows = []
    for k, (point, group) in enumerate(zip(spec.points(), report["groups"], strict=True)):
        runs, metrics = group["policy"]["runs"], group["policy"]["metrics"]
        rows.append({
            "folder": point_folder(k),
            "hyperparameters": point,
            "seeds": [r["seed"] for r in runs],
            "steps": [r["steps"] for r in runs],
            **{m: {"iqm": metrics[m]["iqm"], "ci95": metrics[m]["ci95"], "per_seed": metrics[m]["per_run"]}
               for m in METRICS},
        })  # fmt: skip
    rows.sort(key=lambda r: (-r["success"]["iqm"], -r["spl"]["iqm"]))
    first = report["groups"][0]
    return {
        "format": "uncertnav-rl-search-summary",
        "version": 1,
        "search": spec.to_dict(),
        "label": first["label"].split(" (")[0],
        "tasks": first["tasks"],
        "own_evaluation": first["own_evaluation"],
        "bootstrap": report["bootstrap"],
        "points": [{"rank": i, **r} for i, r in enumerate(rows, 1)],
        "baselines": [
            {"name": b["name"], **{m: b["metrics"][m] for m in METRICS}} for b in first["baselines"]
        ],
        "report": "report/report.json",
        "provenance": report["provenance"],
    }


def summary_markdown(summary: dict[str, Any]) -> str:
    """``summary.md``: the table of ``summary`` (the content of ``summary.json``)."""
    search, keys = summary["search"], list(summary["search"]["grid"])
    seeds = ", ".join(map(str, search["seeds"]))
    drawn = (
        ""
        if search["sample"] is None
        else f", {search['sample']} drawn at random (seed {search['sample_seed']})"
    )
    tasks = "; ".join(
        f"{t['episodes']} episodes of {t['env_id']} from seed {t['seed']}" for t in summary["tasks"]
    )
    spl = "{:.3f}".format
    lines = [
        "# Hyper-parameter search",
        "",
        f"{summary['label']}: {len(summary['points'])} points of the grid over {', '.join(keys)}{drawn}, x seeds "
        f"{seeds}, {search['base']['total_steps']:,} env steps each. Tasks: {tasks}"
        f"{OWN if summary['own_evaluation'] else ''}. Per point the IQM over its "
        "seeds with the 95% stratified bootstrap interval, best first (success, then SPL); every row of the "
        "full report (report/report.md) met the same tasks.",
        "",
        "| rank | folder | "
        + "".join(f"{k} | " for k in keys)
        + "success | per-seed success | collision | SPL |",
        "|---:|---|" + "---:|" * len(keys) + "---:|---|---:|---:|",
    ]
    for p in summary["points"]:
        s, c, q = p["success"], p["collision"], p["spl"]
        lines.append(
            f"| {p['rank']} | {p['folder']} | " + "".join(f"{json.dumps(p['hyperparameters'][k])} | " for k in keys)
            + f"{percent(s['iqm'])} {interval(s)} | {', '.join(percent(v) for v in s['per_seed'])} | "
            f"{percent(c['iqm'])} {interval(c)} | {spl(q['iqm'])} {interval(q, spl)} |"
        )  # fmt: skip
    for b in summary["baselines"]:
        s, c, q = b["success"], b["collision"], b["spl"]
        lines.append(
            f"| - | {b['name']} (heuristic) | " + "- | " * len(keys) + f"{percent(s['value'])} {interval(s)} | - | "
            f"{percent(c['value'])} {interval(c)} | {spl(q['value'])} {interval(q, spl)} |"
        )  # fmt: skip
    return "\n".join(lines) + "\n"
