"""The pooled table of a sweep (:func:`pool_cells`): trips and collisions summed over the cells of each world
and of all worlds, per method, weights and pose noise, with Wilson 95% intervals [%] of the sums and the
trip-weighted SPL; :func:`format_pooled` writes it as Markdown."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from uncertnav_env.stats import wilson_interval
from uncertnav_env.sweep.spec import Cell, Sweep


def pool_cells(sweep: Sweep, cells: Sequence[tuple[Cell, dict]]) -> list[dict]:
    """Rows over the trips of several cells: per world and over all worlds (``world: "all"``), for each
    method, weights and pose noise. Counts add up; proportions and Wilson 95% intervals are of the sums; SPL
    is the trip-weighted mean."""
    groups: dict[tuple, list[dict]] = {}
    for cell, record in cells:
        for row in record["rows"]:
            cond = (row["key"], cell.weights.label, cell.pose_noise)
            groups.setdefault((cell.world.label, *cond), []).append(row)
            if len(sweep.worlds) > 1:
                groups.setdefault(("all", *cond), []).append(row)
    order = {w.label: i for i, w in enumerate(sweep.worlds)} | {"all": len(sweep.worlds)}
    method_order = {m.key: i for i, m in enumerate(sweep.methods)}
    weights_order = {w.label: i for i, w in enumerate(sweep.weights)}
    noise_order = {n: i for i, n in enumerate(sweep.pose_noise)}
    keys = sorted(
        groups, key=lambda k: (order[k[0]], weights_order[k[2]], noise_order[k[3]], method_order[k[1]])
    )
    return [_pool(k, groups[k]) for k in keys]


def _pool(key: tuple, rows: Sequence[dict]) -> dict:
    world, method, weights, noise = key
    trips = sum(r["trips"] for r in rows)
    no_plan = sum(r["no_plan"] for r in rows)
    out: dict[str, Any] = {
        "world": world,
        "key": method,
        "map": rows[0]["map"],
        "model": rows[0]["model"],
        "weights": weights,
        "pose_noise": list(noise),
        "cells": len(rows),
        "trips": trips,
    }

    def prop(name: str, k: int, n: int) -> None:
        lo, hi = wilson_interval(k, n)
        out[name], out[f"{name}_pct"] = k, (100.0 * k / n if n else math.nan)
        out[f"{name}_ci95"] = [100.0 * lo, 100.0 * hi]

    prop("collisions", sum(r["collisions"] for r in rows), trips)
    prop("disc_collisions", sum(r["disc_collisions"] for r in rows), trips)
    if all("driven_collisions" in r for r in rows):
        prop("driven_collisions", sum(r["driven_collisions"] for r in rows), trips - no_plan)
    prop("no_plan", no_plan, trips)
    prop("success", sum(r["trips"] - r["no_plan"] - r["collisions"] for r in rows), trips)
    out["spl"] = sum(r["spl"] * r["trips"] for r in rows) / trips
    return out


def format_pooled(rows: Sequence[dict], failed: Mapping[str, str] | None = None) -> str:
    """Markdown table of the pooled rows, then a line per failed cell."""
    head = (
        "| World | Map | Model | weights | pose noise | cells | trips | collisions | % | 95% CI | disc | driven "
        "| no plan | success | SPL |\n|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    )
    lines = []
    for r in rows:
        ci = r["collisions_ci95"]
        driven = f"{r['driven_collisions_pct']:.2f}%" if "driven_collisions" in r else "n/a"
        world = "**all worlds**" if r["world"] == "all" else r["world"]
        lines.append(
            f"| {world} | {r['map']} | {r['model']} | {r['weights']} | {r['pose_noise'][0]:g} m, "
            f"{r['pose_noise'][1]:g} rad | {r['cells']} | {r['trips']} | {r['collisions']} | "
            f"{r['collisions_pct']:.2f}% | {ci[0]:.1f}-{ci[1]:.1f}% | {r['disc_collisions_pct']:.2f}% | {driven} | "
            f"{r['no_plan']} | {r['success_pct']:.1f}% | {r['spl']:.3f} |"
        )
    tail = "".join(f"\n**Failed cell** {name}: {reason}.\n" for name, reason in (failed or {}).items())
    return head + "\n".join(lines) + "\n" + tail
