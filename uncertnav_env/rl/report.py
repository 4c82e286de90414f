"""The report of training runs (``uncertnav-rl report RUN... --out DIR``): per-seed values, the interquartile
mean (IQM) over seeds and its stratified bootstrap 95% interval (:mod:`uncertnav_env.stats`, rliable's
definitions) of success, collisions (overall and by material), time-outs, SPL and cost, beside the baseline
heuristics evaluated on the same tasks, and the learning curves of the seeds. Writes::

    report.md             one table per row group (runs of one configuration: all TrainConfig fields but the
                          seed, threads, processes, logging and checkpoint intervals)
    report.json           the same with every per-seed and per-task value, the tasks, each run's provenance and
                          learning curve (its ``evaluations.json``)
    learning_curves.png   success, collision and SPL against env steps: the IQM over seeds with its 95% band,
                          each seed thin, the baselines dashed

A RUN is a run folder of ``uncertnav-rl train`` (an SB3 run, or an RLlib PPO run of ``--algo rllib-ppo``) or a
seed group (``--seeds``: every seed of it). The tasks are
by default each run's final evaluation (``eval/final.json``: ``eval_episodes`` episodes from ``eval_seed`` on the
training preset without curriculum), which the baselines are then run on; ``worlds``, ``episodes`` or ``seed``
re-evaluate every run's final policy instead, one task per world (runs are resampled within each task). Either
way the report checks that every policy of a row group met the same starts and goals."""

from __future__ import annotations

import io
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from textwrap import shorten
from typing import Any

import numpy as np

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.evaluation import Evaluation, evaluate_env, to_jsonable
from uncertnav_env.outpaths import OutputLock, check_folder
from uncertnav_env.provenance import provenance
from uncertnav_env.rl.checkpoints import read_json_object
from uncertnav_env.rl.config import TrainConfig
from uncertnav_env.rl.envs import make_evaluation_env
from uncertnav_env.rl.rllib import ALGO as RLLIB_ALGO
from uncertnav_env.rl.rllib import RLlibConfig
from uncertnav_env.rl.run_evaluation import evaluate_run
from uncertnav_env.rl.seeds import is_group, read_group, seed_folder
from uncertnav_env.safe_io import read_json_file
from uncertnav_env.stats import iqm, stratified_bootstrap_ci, wilson_interval
from uncertnav_env.validate import is_int

REPORT_ENTRIES = ("report.md", "report.json", "learning_curves.png")
REPORT_FILES = "uncertnav-rl report files"
NOT_THE_RUN = frozenset(
    {
        "seed",
        "torch_threads",
        "numba_threads",
        "processes",
        "tensorboard",
        "keep_checkpoints",
        "checkpoint_every",
        "eval_every",
        "vectorize",
    }  # fmt: skip
)
"""TrainConfig (and RLlibConfig) fields that do not make two runs different configurations (a row group ignores
them): an RLlib env runner's ``vectorize`` mode samples the same episodes in every mode."""
RATES = ("success", "collision", "timeout")
MEANS = ("spl", "cost")
CURVE_METRICS = (("success", "success rate"), ("collision", "collision rate"), ("spl", "SPL"))


@dataclass(frozen=True)
class Run:
    """One finished (or time-limited) training run read from its folder."""

    path: Path
    config: TrainConfig | RLlibConfig
    train: dict[str, Any]
    """Its ``train.json``."""
    curve: list[dict[str, Any]]
    """Its ``evaluations.json``: one summary per evaluation, with ``step``."""


def read_runs(paths: Sequence[str | os.PathLike[str]]) -> list[Run]:
    """The runs of ``paths`` (run folders, or seed groups: each of their seeds); ValueError naming the path for
    one that is neither, a run without ``train.json`` and a run given twice."""
    folders: list[Path] = []
    for given in map(Path, paths):
        if is_group(given):
            folders += [seed_folder(given, s) for s in read_group(given)[1]]
        elif (given / "config.json").is_file():
            folders.append(given)
        else:
            raise ValueError(f"RUN {given}: neither a run folder (config.json) nor a seed group (seeds.json)")
    runs, seen = [], {}
    for folder in folders:
        if folder.resolve() in seen:
            raise ValueError(f"RUN {folder}: given twice (also as {seen[folder.resolve()]})")
        seen[folder.resolve()] = folder
        if not (folder / "train.json").is_file():
            raise ValueError(
                f"RUN {folder}: has no train.json (still training, or interrupted: --resume it first)"
            )
        data = read_json_object(folder / "config.json", f"RUN {folder}")
        config = (RLlibConfig if data.get("algo") == RLLIB_ALGO else TrainConfig).from_dict(data, str(folder))
        train = read_json_object(folder / "train.json", f"RUN {folder}")
        curve = read_json_file(folder / "evaluations.json", error=lambda source, _, message, run=folder: ValueError(
            f"RUN {run}: {source}: {message}"))  # fmt: skip
        if not isinstance(curve, list) or not all(isinstance(e, dict) and "step" in e for e in curve):
            raise ValueError(f"RUN {folder}: {folder / 'evaluations.json'} is not a list of evaluations")
        runs.append(Run(folder, config, train, curve))
    return runs


def _key(config: TrainConfig | RLlibConfig) -> str:
    return json.dumps({k: v for k, v in config.to_dict().items() if k not in NOT_THE_RUN}, sort_keys=True)


def group_runs(runs: Sequence[Run]) -> list[list[Run]]:
    """``runs`` in row groups of one configuration (first appearance order); ValueError for two runs of one
    configuration and seed."""
    groups: dict[str, list[Run]] = {}
    for run in runs:
        mine = groups.setdefault(_key(run.config), [])
        twin = next((r for r in mine if r.config.seed == run.config.seed), None)
        if twin is not None:
            raise ValueError(
                f"RUN {run.path}: the same configuration and seed ({run.config.seed}) as {twin.path}"
            )
        mine.append(run)
    return list(groups.values())


def group_label(config: TrainConfig | RLlibConfig) -> str:
    """``ALGO on ENV_ID`` and the fields that differ from the defaults of the config's class (the seed and others
    that do not make a configuration aside)."""
    default = type(config)(env_id=config.env_id, algo=config.algo).to_dict()
    mine = config.to_dict()
    parts = []
    for f in fields(config):
        name, value = f.name, mine[f.name]
        if name in NOT_THE_RUN or name in ("algo", "env_id") or value == default[name]:
            continue
        if isinstance(value, dict) and value:
            value = ", ".join(f"{k}={json.dumps(v)}" for k, v in value.items())
        parts.append(f"{name} {value}")
    return f"{config.algo} on {config.env_id}" + (f" ({'; '.join(parts)})" if parts else "")


def policy_name(config: TrainConfig | RLlibConfig) -> str:
    budget = getattr(config, "cost_budget", None)  # RLlib runs: plain PPO
    lagrangian = f"-Lagrangian (cost budget {budget:g})" if budget is not None else ""
    return f"{config.algo.upper()}{lagrangian}"


# ---------------------------------------------------------------------------------------------------------
# Evaluations on the tasks of a row group


def _tasks(config: TrainConfig | RLlibConfig, worlds, episodes, seed) -> list[dict[str, Any]] | None:
    """The tasks of a row group: None for the runs' own final evaluations, else one per world."""
    if worlds is None and episodes is None and seed is None:
        return None
    return [
        {
            "world": w,
            "episodes": episodes or config.eval_episodes,
            "seed": config.eval_seed if seed is None else seed,
        }
        for w in (worlds or [config.world])
    ]


def _own_final(run: Run) -> Evaluation:
    """The run's final evaluation, read back from ``eval/final.json``."""
    path = run.path / "eval" / "final.json"
    try:
        return Evaluation.from_dict(read_json_object(path, f"RUN {run.path}"))
    except (KeyError, TypeError) as exc:
        raise ValueError(
            f"RUN {run.path}: {path} is not an evaluation file ({type(exc).__name__}: {exc})"
        ) from None


def _task_of(result: Evaluation) -> list[tuple]:
    """The seeds, starts and goals an evaluation met (JSON gives Python's floats back exactly)."""
    return [(e.seed, *e.start, *e.goal) for e in result.episodes]


def _evaluate_group(group: list[Run], tasks, baselines: Sequence[str], progress: bool):
    """``(policy evaluations [run][task], {baseline: [task evaluations]}, task descriptions)``."""
    config = group[0].config
    if tasks is None:
        policy = [[_own_final(run)] for run in group]
        setup = policy[0][0].setup
        tasks_done = [{"world": setup.get("world"), "episodes": setup["episodes"], "seed": setup["seed"]}]
        plan = [(config.world, config.eval_episodes, config.eval_seed)]
    else:
        policy = [[evaluate_run(run.path, world=t["world"], episodes=t["episodes"], seed=t["seed"], progress=progress)
                   for t in tasks] for run in group]  # fmt: skip
        tasks_done = [{**t, "world": p.setup.get("world")} for t, p in zip(tasks, policy[0], strict=True)]
        plan = [(t["world"], t["episodes"], t["seed"]) for t in tasks]
    base = {}
    for name in baselines:
        base[name] = []
        for world, episodes, seed in plan:
            env, setup = make_evaluation_env(config, world=world)
            try:
                base[name].append(evaluate_env(name, env, episodes=episodes, seed=seed, setup=setup))
            finally:
                env.close()
    for t, task in enumerate(tasks_done):
        met = _task_of(policy[0][t])
        others = [(str(run.path), p[t]) for run, p in zip(group, policy, strict=True)]
        others += [(name, results[t]) for name, results in base.items()]
        for who, result in others:
            if _task_of(result) != met:
                raise ValueError(
                    f"{who}: met other starts and goals than {group[0].path} on task {task} (the runs of one "
                    "configuration must share their evaluation tasks)"
                )
    return policy, base, tasks_done


# ---------------------------------------------------------------------------------------------------------
# Scores and their aggregates


def _scores(summary: dict[str, Any], materials: Sequence[str]) -> dict[str, float]:
    out = {k: summary[k]["rate"] for k in RATES} | {k: summary[k]["mean"] for k in MEANS}
    by = summary["collision_by_material"]
    return out | {f"collision/{m}": by[m]["rate"] if m in by else 0.0 for m in materials}


def _metrics(results: list[list[Evaluation]], materials, reps: int, seed: int) -> dict[str, Any]:
    """Per metric: the (runs, tasks) scores, per-run means over tasks, IQM, mean and the stratified bootstrap
    95% interval of the IQM."""
    table = [[_scores(r.summary(), materials) for r in row] for row in results]
    out = {}
    for metric in table[0][0]:
        scores = np.array([[cell[metric] for cell in row] for row in table])
        out[metric] = {
            "scores": scores.tolist(),
            "per_run": scores.mean(axis=1).tolist(),
            "iqm": float(iqm(scores)),
            "mean": float(scores.mean()),
            "ci95": list(stratified_bootstrap_ci(scores, reps=reps, seed=seed)),
        }
    return out


def _baseline_metrics(results: list[Evaluation], materials) -> dict[str, Any]:
    """Per metric: the value (mean over tasks) and the 95% interval over its pooled episodes (Wilson for rates,
    normal for means, within the metric's range): a baseline has no seeds to resample."""
    pooled = Evaluation({}, tuple(e for r in results for e in r.episodes)).summary()
    per_task = [_scores(r.summary(), materials) for r in results]
    out = {}
    for metric in per_task[0]:
        if metric.startswith("collision/"):
            material = pooled["collision_by_material"].get(metric.removeprefix("collision/"))
            low, high = material["ci95"] if material else wilson_interval(0, pooled["episodes"])
        else:
            low, high = pooled[metric]["ci95"]
        value = float(np.mean([t[metric] for t in per_task]))
        ci95 = [max(low, 0.0), high if metric == "cost" else min(high, 1.0)]
        out[metric] = {"per_task": [t[metric] for t in per_task], "value": value, "ci95": ci95}
    return out


def _materials(evaluations) -> list[str]:
    return sorted({m for r in evaluations for m in r.summary()["collision_by_material"]})


# ---------------------------------------------------------------------------------------------------------
# The report


def write_report(
    paths: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    worlds: Sequence[str] | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    baselines: Sequence[str] = ("go_to_goal",),
    reps: int = 50_000,
    bootstrap_seed: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """Write the report of the runs ``paths`` into the folder ``out_dir`` (module docstring; its parent must
    exist, it holds nothing but report files and is locked while written); returns ``report.json``'s content.
    ``baselines``: names of :data:`uncertnav_env.baselines.BASELINES`; ``reps`` bootstrap resamples."""
    out = check_folder(out_dir, REPORT_ENTRIES, REPORT_FILES)
    from uncertnav_env.baselines import BASELINES

    unknown = [b for b in baselines if b not in BASELINES]
    if unknown:
        raise ValueError(f"--baseline {unknown[0]}: unknown baseline (baselines: {', '.join(BASELINES)})")
    if len(set(baselines)) < len(baselines) or (worlds is not None and len(set(worlds)) < len(worlds)):
        raise ValueError(f"--baseline, --world: each at most once, got {list(baselines)} and {worlds}")
    for option, value, low in (("--episodes", episodes, 1), ("--seed", seed, 0), ("--reps", reps, 1)):
        if value is not None and (not is_int(value) or value < low):
            raise ValueError(f"{option}: expected an int >= {low}, got {value!r}")
    groups = group_runs(read_runs(paths))
    with OutputLock(out, "uncertnav-rl report"):
        made_by = provenance()
        report = {
            "format": "uncertnav-rl-report",
            "version": 1,
            "bootstrap": {
                "reps": reps,
                "confidence": 0.95,
                "seed": bootstrap_seed,
                "method": "percentile; the runs resampled with replacement within each task (rliable's "
                "StratifiedBootstrap); IQM: the mean of the middle runs after dropping floor(n/4) at each end",
            },  # fmt: skip
            "groups": [],
            "provenance": made_by,
        }
        for group in groups:
            config = group[0].config
            tasks = _tasks(config, worlds, episodes, seed)
            policy, base, tasks_done = _evaluate_group(group, tasks, baselines, progress)
            materials = _materials(
                [r for row in policy for r in row] + [r for rs in base.values() for r in rs]
            )
            shared = {k: v for k, v in config.to_dict().items() if k not in NOT_THE_RUN}
            report["groups"].append({
                "label": group_label(config),
                "config": shared,
                "tasks": [{"env_id": config.env_id, **t} for t in tasks_done],
                "own_evaluation": tasks is None,
                "materials": materials,
                "policy": {
                    "name": policy_name(config),
                    "runs": [
                        {"path": str(run.path), "seed": run.config.seed, "steps": run.train["steps"],
                         "stopped": run.train.get("stopped"), "lagrangian": run.train.get("lagrangian"),
                         "provenance": run.train.get("provenance"), "per_task": [r.summary() for r in row]}
                        for run, row in zip(group, policy, strict=True)
                    ],  # fmt: skip
                    "metrics": _metrics(policy, materials, reps, bootstrap_seed),
                },
                "baselines": [
                    {"name": name, "per_task": [r.summary() for r in rs], "metrics": _baseline_metrics(rs, materials)}
                    for name, rs in base.items()
                ],
                "curves": [run.curve for run in group],
            })  # fmt: skip
        data = to_jsonable(report)
        atomic_write_text(out / "report.json", json.dumps(data, indent=1) + "\n")
        atomic_write_text(out / "report.md", markdown(data))
        atomic_write_bytes(out / "learning_curves.png", learning_curves_png(data, reps=min(reps, 2_000)))
    return data


def percent(x: float) -> str:
    """A rate as ``12.3%``."""
    return f"{100 * x:.1f}%"


def interval(entry: dict[str, Any], fmt=percent) -> str:
    """``entry["ci95"]`` as ``[low, high]`` (each through ``fmt``)."""
    low, high = entry["ci95"]
    return f"[{fmt(low)}, {fmt(high)}]"


def markdown(report: dict[str, Any]) -> str:
    """The tables of ``report`` (the content of ``report.json``)."""
    lines = [
        "# Training runs",
        "",
        "Per row group (one configuration): the policy's interquartile mean (IQM) over its seeds with a 95% "
        "stratified bootstrap interval, and each seed's value; a baseline's value with the 95% interval over its "
        "episodes (Wilson for rates, normal for SPL). Every row of a group met the same tasks.",
    ]
    for number, g in enumerate(report["groups"], 1):
        tasks = "; ".join(
            f"{t['episodes']} episodes of {t['env_id']}{' on ' + t['world'] if t['world'] else ''} from seed "
            f"{t['seed']}"
            for t in g["tasks"]
        )
        own = " (the runs' own final evaluation)" if g["own_evaluation"] else ""
        mats = g["materials"]
        lines += ["", f"## {number}. {g['label']}", "", f"Tasks: {tasks}{own}.", ""]
        lines.append("| policy | seeds | env steps | success | per-seed success | collision | "
                     + "".join(f"{m} | " for m in mats) + "time-out | SPL |")  # fmt: skip
        lines.append("|---|---|---:|---:|---:|---:|" + "---:|" * len(mats) + "---:|---:|")
        p, m = g["policy"], g["policy"]["metrics"]
        seeds = ", ".join(str(r["seed"]) for r in p["runs"])
        steps = sorted({r["steps"] for r in p["runs"]})
        steps_text = f"{steps[0]:,}" if len(steps) == 1 else f"{steps[0]:,}-{steps[-1]:,}"
        per_seed = ", ".join(percent(v) for v in m["success"]["per_run"])
        lines.append(
            f"| {p['name']} (IQM of {len(p['runs'])}) | {seeds} | {steps_text} | {percent(m['success']['iqm'])} "
            f"{interval(m['success'])} | {per_seed} | {percent(m['collision']['iqm'])} {interval(m['collision'])} | "
            + "".join(f"{percent(m['collision/' + mat]['iqm'])} | " for mat in mats)
            + f"{percent(m['timeout']['iqm'])} | {m['spl']['iqm']:.3f} {interval(m['spl'], '{:.3f}'.format)} |"
        )
        for b in g["baselines"]:
            bm = b["metrics"]
            lines.append(
                f"| {b['name']} (heuristic) | - | - | {percent(bm['success']['value'])} {interval(bm['success'])} | - | "
                f"{percent(bm['collision']['value'])} {interval(bm['collision'])} | "
                + "".join(f"{percent(bm['collision/' + mat]['value'])} | " for mat in mats)
                + f"{percent(bm['timeout']['value'])} | {bm['spl']['value']:.3f} {interval(bm['spl'], '{:.3f}'.format)} |"
            )
    return "\n".join(lines) + "\n"


def curves_caption(baselines: bool) -> str:
    """The learning-curve figure's title: what its lines are (``baselines``: whether dashed baseline lines are
    drawn, which they are only where the table's tasks are the runs' own evaluations)."""
    dashed = "; dashed: baselines on the same tasks" if baselines else ""
    return f"Evaluations during training (line: IQM over seeds, band: 95% stratified bootstrap, thin: each seed{dashed})"


def learning_curves_png(report: dict[str, Any], reps: int = 2_000) -> bytes:
    """The learning curves of every row group (PNG bytes): per evaluation step shared by all its seeds, the IQM
    over seeds and its 95% stratified bootstrap band; each seed thin; baselines dashed where the table's tasks
    are the runs' own evaluations (the tasks of every point of the curves)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(CURVE_METRICS), figsize=(5.2 * len(CURVE_METRICS), 4.4))
    big = max((e["step"] for g in report["groups"] for c in g["curves"] for e in c), default=0) >= 100_000
    scale, unit = (1e6, "env steps [millions]") if big else (1.0, "env steps")
    for number, g in enumerate(report["groups"], 1):
        colour = f"C{(number - 1) % 10}"
        curves = [{e["step"]: e for e in c} for c in g["curves"]]
        common = sorted(set.intersection(*(set(c) for c in curves)))
        for ax, (metric, _) in zip(axes, CURVE_METRICS, strict=True):
            for c in curves:
                steps = sorted(c)
                ax.plot([s / scale for s in steps], [_curve_value(c[s], metric) for s in steps], color=colour,
                        alpha=0.3, lw=0.8)  # fmt: skip
            if common:
                values = np.array([[_curve_value(c[s], metric) for c in curves] for s in common])
                x = [s / scale for s in common]
                ax.plot(x, iqm(values, axis=1), color=colour, lw=2, marker="o", ms=3,
                        label=f"{number}. {g['policy']['name']}, IQM of {len(curves)} seeds")  # fmt: skip
                if len(curves) > 1:
                    band = np.array([stratified_bootstrap_ci(v, reps=reps) for v in values])
                    ax.fill_between(x, band[:, 0], band[:, 1], color=colour, alpha=0.2, lw=0)
    lines: dict[tuple, list[int]] = {}  # a baseline on the same tasks in several groups: one line
    for number, g in enumerate(report["groups"], 1):
        for b in g["baselines"] if g["own_evaluation"] else ():
            key = (b["name"], *(b["metrics"][metric]["value"] for metric, _ in CURVE_METRICS))
            lines.setdefault(key, []).append(number)
    for (name, *values), numbers in lines.items():
        colour = f"C{(numbers[0] - 1) % 10}" if len(numbers) == 1 else "0.3"
        style = ("--", ":", "-.")[sorted({k[0] for k in lines}).index(name) % 3]
        for ax, value in zip(axes, values, strict=True):
            ax.axhline(value, color=colour, ls=style, lw=1.2, label=f"{', '.join(map(str, numbers))}. {name}")
    for ax, (_, title) in zip(axes, CURVE_METRICS, strict=True):
        ax.set_xlabel(unit)
        ax.set_title(title)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    labels = "\n".join(
        shorten(f"{n}. {g['label']}", 180, placeholder=" ...") for n, g in enumerate(report["groups"], 1)
    )
    fig.suptitle(curves_caption(bool(lines)), fontsize=9)
    fig.text(0.01, 0.01, labels, fontsize=7, va="bottom", family="monospace")
    fig.tight_layout(rect=(0, 0.04 + 0.03 * len(report["groups"]), 1, 0.95))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _curve_value(entry: dict[str, Any], metric: str) -> float:
    value = entry[metric]
    return float(value["rate"] if "rate" in value else value["mean"])
