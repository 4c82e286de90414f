"""Outputs of the benchmark: the table in the paper's layout, CSV/JSON, figures and map files, and the results
block of a Markdown page (:func:`rewrite_results_block`)."""

from __future__ import annotations

import csv
import io
import json
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.collision.config import MapMethod
from uncertnav_env.collision.scenario import Scenario, write_scenario_maps
from uncertnav_env.collision.trips import TripResult
from uncertnav_env.safe_io import read_bytes, read_json_file, read_text

RESULTS_START, RESULTS_END = "<!-- results:start -->", "<!-- results:end -->"
"""The markers of the results block in a Markdown page; :func:`rewrite_results_block` replaces what lies between."""


def _run_label(r: dict) -> str:
    """`` (seed 3)``, `` (office_x seed 0)``, `` (all seeds)`` or `` (all runs)`` when the benchmark made several
    runs (seeds or worlds), else ``""``."""
    if r.get("n_seeds", 1) <= 1:
        return ""
    if r["seed"] == "all":
        return " (all runs)" if r.get("n_worlds", 1) > 1 else " (all seeds)"
    return f" ({r.get('run', 'seed ' + str(r['seed']))})"


def _row_label(r: dict) -> str:
    return f"{r['map']} ({r['model']}){_run_label(r)}"


def no_plan_warnings(rows: Sequence[dict]) -> list[str]:
    """One line per table row with trips that got no plan: they count as neither a collision nor a success,
    so a map that plans nothing would otherwise show 0 collisions."""
    return [
        f"{r['no_plan']} of {r['trips']} trips ({r['no_plan_pct']:.1f}%) on {_row_label(r)} have no plan; "
        "they count as neither collision nor success"
        for r in rows
        if r["no_plan"] > 0
    ]


def slam_rows_without_plan(rows: Sequence[dict]) -> list[dict]:
    """The SLAM-only rows with trips that got no plan: a start and goal without a path on the SLAM map itself,
    which no method's result can explain (the other maps' trips without a plan are their result: failures)."""
    return [r for r in rows if r["key"] == "slam" and r["no_plan"] > 0]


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
        lines.append(
            f"| {r['map']}{_run_label(r)} | {r['model']} | {r['collisions']} | {r['collisions_pct']:.2f}% | "
            f"{ci[0]:.1f}-{ci[1]:.1f}% | {r['disc_collisions']} ({r['disc_collisions_pct']:.2f}%) | {driven} | "
            f"{r['no_plan']} | {r['success_pct']:.1f}% | {r['spl']:.3f} | {r['plan_ms_per_trip']:.2f} | {paper} |"
        )
    warnings = "".join(f"\n**Warning:** {line}.\n" for line in no_plan_warnings(rows))
    return head + "\n".join(lines) + "\n" + warnings


def format_coverage(coverage: dict[str, dict | None], methods: Sequence[MapMethod]) -> str:
    """Markdown table of each run's mapping coverage (:func:`~uncertnav_env.survey.viewpoints.face_coverage`):
    scans, viewpoints, and the % of exposed face points (all / invisible solids) viewable, viewed from
    near-normal, viewed by enough beams, passing the occupied threshold in the oracle map, and lethal in each
    method's costmap."""
    runs = {k: c for k, c in coverage.items() if c}
    if not runs:
        return ""
    keys = [m.key for m in methods]
    head = ("| run | scans | viewpoints | face points | viewable | viewed | enough beams | oracle passes 0.75 | "
            + " | ".join(f"lethal: {k}" for k in keys) + " |\n|---|" + "---:|" * (7 + len(keys)) + "\n")  # fmt: skip

    def two(d: dict) -> str:
        return f"{d['all']:.1f} / {d['invisible']:.1f}%"

    lines = []
    for label, c in runs.items():
        cells = [str(c["mapping_scans"]), str(c["viewpoints"]),
                 f"{c['face_points']['all']} / {c['face_points']['invisible']}"]  # fmt: skip
        cells += [two(c[f"{n}_pct"]) for n in ("viewable", "viewed", "enough", "passing")]
        cells += [two(c["lethal_pct"][k]) if k in c["lethal_pct"] else "-" for k in keys]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return (
        "Mapping coverage (% of exposed face points: all / of invisible solids; 'enough': at least "
        f"{next(iter(runs.values()))['required_beams_per_cell']} near-normal beams per cell):\n\n"
        + head
        + "\n".join(lines)
        + "\n"
    )


def format_breakdown(breakdown: Sequence[dict], methods: Sequence[MapMethod], most: int | None = None) -> str:
    """Markdown table of the invisible obstacles the plans enter (:func:`~uncertnav_env.collision.trips.obstacle_breakdown`):
    per method, trips (distinct plans); the ``most`` obstacles with the most trips, or all."""
    if not breakdown:
        return "No plan of any method enters an invisible obstacle.\n"
    keys = [m.key for m in methods]
    head = "| run | obstacle | " + " | ".join(keys) + " |\n|---|---|" + "---:|" * len(keys) + "\n"
    rows = sorted(breakdown, key=lambda r: -sum(r[f"{k}_trips"] for k in keys))[:most]
    lines = [
        f"| {r['run']} | {r['obstacle']} | "
        + " | ".join(f"{r[f'{k}_trips']} ({r[f'{k}_plans']})" for k in keys)
        + " |"
        for r in rows
    ]
    left = f"\n({len(breakdown) - len(rows)} more in obstacles.csv)\n" if len(rows) < len(breakdown) else ""
    return ("Invisible obstacles the plans enter (trips of the sequence, distinct plans in brackets):\n\n"
            + head + "\n".join(lines) + "\n" + left)  # fmt: skip


def format_report(
    rows: Sequence[dict], meta: dict, breakdown: Sequence[dict], methods: Sequence[MapMethod]
) -> str:
    """The whole printed report: the table, the mapping coverage and the per-obstacle breakdown (top 15)."""
    parts = [
        format_table(rows),
        format_coverage(meta.get("coverage", {}), methods),
        format_breakdown(breakdown, methods, 15),
    ]
    return "\n".join(p for p in parts if p)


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
    breakdown: Sequence[dict] = (),
    write_maps: bool = True,
    figures: Mapping[str, bytes] | None = None,
) -> dict[str, Path]:
    """Write results.json (rows, meta, per-obstacle breakdown), results.csv, obstacles.csv, table.md
    (:func:`format_report`), the two figures (drawn here unless ``figures`` holds their PNG bytes as
    ``"fig_maps"`` and ``"fig_paths"``) and (``write_maps``) the maps as ROS files; returns their paths."""
    if figures is None:
        from uncertnav_env.collision import figures as draw  # matplotlib only when drawing figures

        figures = {"fig_maps": draw.maps_figure(scenario, methods),
                   "fig_paths": draw.paths_figure(scenario, methods, plans, trips)}  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out_dir / "results.json",
        "csv": out_dir / "results.csv",
        "table": out_dir / "table.md",
        "obstacles": out_dir / "obstacles.csv",
        "fig_maps": out_dir / "fig6_maps.png",
        "fig_paths": out_dir / "fig7_paths.png",
    }
    doc = {"meta": meta, "rows": rows, "obstacles": list(breakdown)}
    atomic_write_text(paths["json"], json.dumps(doc, indent=2) + "\n")
    atomic_write_text(paths["csv"], rows_to_csv(rows))
    atomic_write_text(paths["obstacles"], rows_to_csv(breakdown) if breakdown else "run,obstacle\n")
    atomic_write_text(paths["table"], format_report(rows, meta, breakdown, methods))
    atomic_write_bytes(paths["fig_maps"], figures["fig_maps"])
    atomic_write_bytes(paths["fig_paths"], figures["fig_paths"])
    if write_maps:
        paths |= {f"map_{k}": p for k, p in write_scenario_maps(out_dir / "maps", scenario).items()}
    return paths


def report_methods(rows: Sequence[dict]) -> list[MapMethod]:
    """The methods of the table rows, in row order (for :func:`format_report`'s coverage and breakdown)."""
    return [MapMethod(k, k, k, None) for k in dict.fromkeys(r["key"] for r in rows)]


def has_results_block(page: Path) -> bool:
    """Whether the Markdown file ``page`` holds the results markers (a missing file: an error naming it)."""
    text = read_bytes(page).decode("utf-8", errors="replace")
    return RESULTS_START in text and RESULTS_END in text


def rewrite_results_block(page: Path, table: str, paths: Mapping[str, Path], command: str) -> None:
    """Replace the block between the results markers of the Markdown file ``page`` with ``table``, links to the
    run's ``results.json``/``.csv`` and its two figures (``paths`` of :func:`write_outputs`, linked relative to
    ``page``'s folder, wherever they lie, and named as given) and a line saying that ``command`` generated it."""
    text = read_text(page)
    if RESULTS_START not in text or RESULTS_END not in text:
        raise ValueError(f"{page}: no {RESULTS_START} ... {RESULTS_END} block to rewrite")
    base = page.resolve().parent
    meta = read_json_file(paths["json"])["meta"]
    rel = {k: Path(os.path.relpath(Path(p).resolve(), base)).as_posix() for k, p in paths.items()}
    block = (
        f"{RESULTS_START}\n"
        f"_Generated by `{command}` on world `{meta.get('world', '?')}` "
        f"in {meta['wall_time_s']:.0f} s; raw numbers in [{Path(paths['json']).as_posix()}]({rel['json']}) and "
        f"[{Path(paths['csv']).as_posix()}]({rel['csv']})._\n\n{table}\n"
        f"![Fig. 6: maps]({rel['fig_maps']})\n\n![Fig. 7: sample plans]({rel['fig_paths']})\n{RESULTS_END}"
    )
    pattern = re.compile(re.escape(RESULTS_START) + ".*?" + re.escape(RESULTS_END), re.S)
    atomic_write_text(page, pattern.sub(lambda _: block, text))
