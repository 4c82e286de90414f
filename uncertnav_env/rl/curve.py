"""The learning curve of a run folder and the schedule of a run's periodic work, one home for the SB3 trainer
(:mod:`uncertnav_env.rl.training`) and the RLlib one (:mod:`uncertnav_env.rl.rllib`): an evaluation written as
``eval/step_NNNNNNNNN`` (or ``eval/final``) and added to ``evaluations.json`` and ``evaluations.csv``, and the next
multiple of an interval [env steps] at which an evaluation or a checkpoint falls due, and the run's ``train.json``."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.evaluation import Evaluation, csv_text, to_jsonable


def record_evaluation(
    out: Path, evaluations: list[dict[str, Any]], step: int, result: Evaluation, final: bool = False
) -> list[dict[str, Any]]:
    """Write ``result`` (the evaluation at env step ``step``) into the run folder ``out`` and return the learning
    curve ``evaluations`` with its summary in place of any earlier one at ``step``; ``evaluations.json`` and
    ``.csv`` hold the new curve (every file atomically)."""
    result.write(out / "eval" / ("final" if final else f"step_{step:09d}"))
    curve = [e for e in evaluations if e["step"] != step] + [{"step": step, **result.summary()}]
    atomic_write_text(out / "evaluations.json", json.dumps(to_jsonable(curve), indent=1) + "\n")
    atomic_write_text(out / "evaluations.csv", curve_csv(curve))
    return curve


def curve_csv(evaluations: list[dict[str, Any]]) -> str:
    """``evaluations.csv``: per evaluation its step, rates with their 95% intervals, means and the collision
    rate per obstacle (0 where an evaluation had none of that obstacle's collisions)."""
    rows = []
    for e in evaluations:
        row = {"step": e["step"]}
        for key in ("success", "collision", "timeout"):
            row[f"{key}_rate"] = e[key]["rate"]
            row[f"{key}_ci95_low"], row[f"{key}_ci95_high"] = e[key]["ci95"]
        for key in ("spl", "cost", "length", "return"):
            row[f"{key}_mean"] = e[key]["mean"]
        for name, r in e["collision_by_obstacle"].items():
            row[f"collision_rate/{name}"] = r["rate"]
        rows.append(row)
    columns = list(dict.fromkeys(k for row in rows for k in row))
    return csv_text(
        [{k: row.get(k, 0.0 if k.startswith("collision_rate/") else "") for k in columns} for row in rows],
        columns,
    )


def next_multiple(done: int, every: int) -> int | float:
    """The first multiple of ``every`` [env steps] after ``done`` (infinity for ``every`` 0: never)."""
    return math.inf if every == 0 else (done // every + 1) * every


def write_train_record(
    out: Path,
    config: dict[str, Any],
    step: int,
    start: int,
    wall_s: float,
    learn_s: float,
    final: Evaluation,
    made_by: dict[str, Any],
    **extra: Any,
) -> dict[str, Any]:
    """Write and return ``out/train.json``: the run's ``config`` (a dict), its ``step`` [env steps] and why it
    stopped, this session's steps from ``start``, wall and training seconds and rate, the final evaluation's
    summary, ``extra`` entries and the provenance ``made_by``."""  # fmt: skip
    record = {
        "config": config,
        "steps": step,
        "stopped": "total_steps" if step >= config["total_steps"] else "time_limit",
        "steps_this_session": step - start,
        "wall_s_this_session": wall_s,
        "training_s_this_session": learn_s,
        "env_steps_per_s": (step - start) / learn_s if learn_s > 0 else None,
        "final_evaluation": final.summary(),
        **extra,
        "provenance": made_by,
    }
    atomic_write_text(out / "train.json", json.dumps(to_jsonable(record), indent=1) + "\n")
    return record
