"""Outputs of the benchmark: the table in the paper's layout, CSV/JSON, figures and map files."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.collision.config import BenchmarkConfig, MapMethod
from uncertnav_env.collision.scenario import Scenario, write_scenario_maps
from uncertnav_env.collision.trips import TripResult


def _row_label(r: dict) -> str:
    seed = ""
    if r.get("n_seeds", 1) > 1:
        seed = " (all seeds)" if r["seed"] == "all" else f" (seed {r['seed']})"
    return f"{r['map']} ({r['model']}){seed}"


def no_plan_warnings(rows: Sequence[dict]) -> list[str]:
    """One line per table row with trips that got no plan: they count as neither a collision nor a success,
    so a map that plans nothing would otherwise show 0 collisions."""
    return [
        f"{r['no_plan']} of {r['trips']} trips ({r['no_plan_pct']:.1f}%) on {_row_label(r)} have no plan; "
        "they count as neither collision nor success"
        for r in rows
        if r["no_plan"] > 0
    ]


def too_many_without_plan(rows: Sequence[dict], config: BenchmarkConfig) -> bool:
    """Whether any row has more than ``config.max_no_plan_pct`` [%] of its trips without a plan."""
    return any(r["no_plan_pct"] > config.max_no_plan_pct for r in rows)


def format_table(rows: Sequence[dict]) -> str:
    """Markdown table in the paper's layout (Map, Model, n. of collision, Percentage) plus the extra columns,
    then a warning line per row with trips that got no plan (:func:`no_plan_warnings`)."""
    head = (
        "| Map | Model | n. of collision | Percentage | 95% CI | disc collisions | driven collisions "
        "| no plan | success | SPL | plan ms/trip | paper |\n"
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    )
    lines = []
    for r in rows:
        ci = r["collisions_ci95"]
        driven = (
            f"{r['driven_collisions']} ({r['driven_collisions_pct']:.2f}%)"
            if "driven_collisions" in r
            else "n/a"
        )
        paper = f"{r['paper_collisions']} ({r['paper_pct']:.2f}%)" if "paper_collisions" in r else "-"
        seed = ""
        if r.get("n_seeds", 1) > 1:
            seed = " (all seeds)" if r["seed"] == "all" else f" (seed {r['seed']})"
        lines.append(
            f"| {r['map']}{seed} | {r['model']} | {r['collisions']} | {r['collisions_pct']:.2f}% | "
            f"{ci[0]:.1f}-{ci[1]:.1f}% | {r['disc_collisions']} ({r['disc_collisions_pct']:.2f}%) | {driven} | "
            f"{r['no_plan']} | {r['success_pct']:.1f}% | {r['spl']:.3f} | {r['plan_ms_per_trip']:.2f} | {paper} |"
        )
    warnings = "".join(f"\n**Warning:** {line}.\n" for line in no_plan_warnings(rows))
    return head + "\n".join(lines) + "\n" + warnings


def rows_to_csv(rows: Sequence[dict]) -> str:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in r.items()})
    return buf.getvalue()


def write_outputs(
    out_dir: Path,
    rows: list[dict],
    meta: dict,
    scenario: Scenario,
    methods: Sequence[MapMethod],
    plans: dict[str, dict[tuple[int, int], np.ndarray]],
    trips: dict[str, list[TripResult]],
    write_maps: bool = True,
) -> dict[str, Path]:
    """Write results.json, results.csv, table.md, the two figures and (``write_maps``) the maps as ROS files;
    returns their paths."""
    from uncertnav_env.collision import figures  # matplotlib only when writing figures

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out_dir / "results.json",
        "csv": out_dir / "results.csv",
        "table": out_dir / "table.md",
        "fig_maps": out_dir / "fig6_maps.png",
        "fig_paths": out_dir / "fig7_paths.png",
    }
    atomic_write_text(paths["json"], json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    atomic_write_text(paths["csv"], rows_to_csv(rows))
    atomic_write_text(paths["table"], format_table(rows))
    atomic_write_bytes(paths["fig_maps"], figures.maps_figure(scenario, methods))
    atomic_write_bytes(paths["fig_paths"], figures.paths_figure(scenario, methods, plans, trips))
    if write_maps:
        paths |= {f"map_{k}": p for k, p in write_scenario_maps(out_dir / "maps", scenario).items()}
    return paths
