"""The collision benchmark on held-out floors as varied as real buildings: do the learned maps generalise beyond
the generator's axis-aligned floors (beyond the paper)?

    python benchmarks/heldout_generalisation.py [--trips 100] [--generated 12] [--converted 6] [--only NAME ...]
        [--methods slam laplace gaussian laplace+ gaussian+ oracle] [--seed 0] [--no-drive] [--weights DIR]
        [--out benchmarks/results/heldout_generalisation/results.json]

The worlds (:mod:`uncertnav_env.world.generate.heldout`, never trained on, never used to choose a setting):
``--generated`` floors of the generator with every feature beyond the axes (turned, leaning walls, cut
corners, bare panes, glass and walls of map cells, glass door leaves), and ``--converted`` worlds made the way a
real building's maps are converted: a generated floor turned off the axes, rendered to a SLAM-like map of what
the laser sees and a map of what it misses, converted back with ``from_ros_map`` (walls and glass of map cells,
glass without mullions). ``--only`` keeps the named worlds (``office_...`` or ``converted_office_...``; the
list is printed by ``--list``).

Each world runs the whole collision benchmark (``uncertnav_env.collision.run_benchmark``: its own mapping run,
every map, ``--trips`` trips, scored by the paper's point metric, the swept disc and the driven trip). The JSON
report has, per world and pooled (all worlds, the generated ones, the converted ones), per map: collisions with
Wilson 95% intervals, driven collisions, trips without a plan, success and SPL; the coverage of the mapping run
(the share of the invisible faces each map makes lethal); the invisible obstacles each map's plans cross, with
what they are made of; and the targets, met or missed:

* Ours-Laplace H+ pooled: at most 5% collisions and a success of at least 90%; at most 15% on every world;
* the oracle: no collision on any world, by any of the three scores.

CPU-heavy: about a minute per world and method on an idle 2-core machine for 100 trips (the mapping run and
every map are per world); check a short run with ``--only`` and ``--trips 10`` first.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
import time
from pathlib import Path

from _out import locked_out

DEFAULT_METHODS = ("slam", "laplace", "gaussian", "laplace+", "gaussian+", "oracle")
TARGETS = {
    "laplace+": {"pooled_collisions_pct": 5.0, "pooled_success_pct": 90.0, "world_collisions_pct": 15.0}
}
"""The generalisation targets of Ours-Laplace H+ [%]; the oracle's is no collision at all."""
_INDEX = re.compile(r"obstacles\[(\d+)\]")


def pooled(rows: list[dict]) -> dict:
    """One method's rows of several worlds pooled: counts summed, Wilson 95% intervals of the pooled shares
    [%], SPL weighted by trips, the per-world range of collisions [%]."""
    from uncertnav_env.stats import wilson_interval

    n = sum(r["trips"] for r in rows)
    out: dict = {"worlds": len(rows), "trips": n}
    for name in ("collisions", "disc_collisions", "driven_collisions", "no_plan"):
        if all(name in r for r in rows):
            k = sum(r[name] for r in rows)
            lo, hi = wilson_interval(k, n)
            out |= {name: k, f"{name}_pct": 100.0 * k / n, f"{name}_ci95": [100.0 * lo, 100.0 * hi]}
    successes = sum(round(r["success_pct"] * r["trips"] / 100.0) for r in rows)
    lo, hi = wilson_interval(successes, n)
    out |= {
        "success": successes,
        "success_pct": 100.0 * successes / n,
        "success_ci95": [100.0 * lo, 100.0 * hi],
    }
    out["spl"] = sum(r["spl"] * r["trips"] for r in rows) / n
    out["world_collisions_pct"] = [
        min(r["collisions_pct"] for r in rows),
        max(r["collisions_pct"] for r in rows),
    ]
    return out


def judge(per_world: list[dict], pools: dict[str, dict]) -> list[dict]:
    """The targets (module docstring), each with its measured value and ``met``."""
    everything = pools["all"]
    out = []
    if "laplace+" in everything:
        goal, got = TARGETS["laplace+"], everything["laplace+"]
        worst = max(per_world, key=lambda w: w["rows"]["laplace+"]["collisions_pct"])
        worst_pct = worst["rows"]["laplace+"]["collisions_pct"]
        out += [
            {"target": f"Ours-Laplace H+ pooled collisions <= {goal['pooled_collisions_pct']:g}%",
             "measured": got["collisions_pct"], "met": got["collisions_pct"] <= goal["pooled_collisions_pct"]},
            {"target": f"Ours-Laplace H+ pooled success >= {goal['pooled_success_pct']:g}%",
             "measured": got["success_pct"], "met": got["success_pct"] >= goal["pooled_success_pct"]},
            {"target": f"Ours-Laplace H+ collisions <= {goal['world_collisions_pct']:g}% on every world",
             "measured": worst_pct, "worst_world": worst["world"],
             "met": worst_pct <= goal["world_collisions_pct"]},
        ]  # fmt: skip
    if "oracle" in everything:
        scores = [
            s for s in ("collisions", "disc_collisions", "driven_collisions") if s in everything["oracle"]
        ]
        bad = [w["world"] for w in per_world if any(w["rows"]["oracle"].get(s, 0) for s in scores)]
        out.append({"target": f"oracle: no collision on any world ({', '.join(scores)})",
                    "measured": {s: everything["oracle"][s] for s in scores}, "worlds_with_collisions": bad,
                    "met": not bad})  # fmt: skip
    return out


def run_world(world, kind: str, args, staging: Path) -> dict:
    """The collision benchmark on ``world``: its rows by method, mapping-run facts and crossed obstacles."""
    from uncertnav_env.collision import METHODS, BenchmarkConfig, run_benchmark
    from uncertnav_env.robot import RobotConfig
    from uncertnav_env.world.fileformat import save_world
    from uncertnav_env.world.generate.config import SCAN_PLANE
    from uncertnav_env.world.generate.heldout import obstacle_style

    path = staging / f"{world.name}.yaml"
    save_world(world, path)
    config = BenchmarkConfig(world=str(path), trips=args.trips, seeds=(args.seed,), drive=not args.no_drive,
                             methods=tuple(METHODS[m] for m in args.methods), weights_dir=args.weights)  # fmt: skip
    t0 = time.perf_counter()
    rows, files = run_benchmark(config, staging / world.name)
    doc = json.loads(files["json"].read_text())
    crossed = []
    for entry in doc["obstacles"]:
        index = int(_INDEX.match(entry["obstacle"]).group(1))
        trips = {m: entry[f"{m}_trips"] for m in args.methods if entry.get(f"{m}_trips")}
        crossed.append({"obstacle": entry["obstacle"], "style": obstacle_style(world, index), "trips": trips})
    coverage = next(iter(doc["meta"]["coverage"].values()), None)
    return {
        "world": world.name,
        "kind": kind,
        "solids": len(world.solids),
        "invisible_solids": len(world.invisible_solids(RobotConfig().height, SCAN_PLANE)),
        "mapping_scans": doc["meta"]["mapping_scans"],
        "coverage": coverage,
        "stage_seconds": doc["meta"]["stage_seconds"],
        "wall_s": time.perf_counter() - t0,
        "rows": {r["key"]: r for r in rows},
        "crossed": crossed,
    }


def table(per_world: list[dict], pools: dict[str, dict], methods: list[str]) -> str:
    """Per world and pooled: collisions [%] of each map (driven in brackets where they differ)."""
    lines = ["| world | " + " | ".join(methods) + " |", "|---|" + "---:|" * len(methods)]
    for w in per_world:
        cells = []
        for m in methods:
            r = w["rows"][m]
            driven = r.get("driven_collisions")
            extra = f" ({driven} driven)" if driven is not None and driven != r["collisions"] else ""
            cells.append(f"{r['collisions_pct']:.0f}%{extra}")
        lines.append(f"| {w['world']} | " + " | ".join(cells) + " |")
    for name, pool in pools.items():
        cells = [
            f"{p['collisions_pct']:.1f}% ({p['collisions_ci95'][0]:.1f}-{p['collisions_ci95'][1]:.1f}), "
            f"success {p['success_pct']:.0f}%"
            for p in (pool[m] for m in methods)
        ]
        lines.append(f"| pooled: {name} ({pool[methods[0]]['worlds']} worlds) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from uncertnav_env.collision import METHODS
    from uncertnav_env.world.generate.heldout import CONVERTED_WORLDS, GENERATED_FLOORS, generalisation_worlds

    p = argparse.ArgumentParser(prog="heldout_generalisation.py", description=__doc__.splitlines()[0])
    p.add_argument("--trips", type=int, default=100, help="trips per map and world (default %(default)s)")
    p.add_argument(
        "--generated", type=int, default=GENERATED_FLOORS, help="generated floors (default %(default)s)"
    )
    p.add_argument(
        "--converted", type=int, default=CONVERTED_WORLDS, help="converted worlds (default %(default)s)"
    )
    p.add_argument("--only", nargs="+", metavar="NAME", help="run only these worlds (names as --list prints)")
    p.add_argument("--list", action="store_true", help="print the worlds' names and exit")
    p.add_argument(
        "--methods", nargs="+", default=list(DEFAULT_METHODS), choices=sorted(METHODS), metavar="KEY"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the mapping run and the trips")
    p.add_argument("--no-drive", action="store_true", help="skip driving the plans (score c)")
    p.add_argument("--weights", help="weights folder (default: the shipped weights)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/heldout_generalisation/results.json"))
    args = p.parse_args(argv)
    for name, value, low in (("--trips", args.trips, 1), ("--generated", args.generated, 0),
                             ("--converted", args.converted, 0), ("--seed", args.seed, 0)):  # fmt: skip
        if value < low:
            p.error(f"{name} {value}: must be >= {low}")
    if "slam" not in args.methods:
        p.error(f"--methods {' '.join(args.methods)}: must include slam (the map every costmap builds on)")
    worlds = generalisation_worlds(args.generated, args.converted)
    if args.list:
        print("\n".join(w.name for w in worlds))
        return 0
    missing = sorted(set(args.only or ()) - {w.name for w in worlds})
    if missing:
        p.error(f"--only {' '.join(missing)}: no such world among the first --generated/--converted (--list)")
    chosen = [w for w in worlds if not args.only or w.name in args.only]
    with locked_out(p, args.out), tempfile.TemporaryDirectory() as tmp:
        from uncertnav_env.atomic import atomic_write_text
        from uncertnav_env.models.registry import weights_files
        from uncertnav_env.provenance import provenance

        made_by = provenance(weights_files([METHODS[m].estimator for m in args.methods], args.weights))
        t0 = time.perf_counter()
        per_world = [run_world(w.make(tmp), w.kind, args, Path(tmp)) for w in chosen]
        pools = {}
        for name, group in (("all", per_world), *((k, [w for w in per_world if w["kind"] == k])
                                                   for k in ("generated", "converted"))):  # fmt: skip
            if group:
                pools[name] = {m: pooled([w["rows"][m] for w in group]) for m in args.methods}
        targets = judge(per_world, pools)
        report = {"benchmark": "heldout_generalisation", "provenance": made_by,
                  "settings": {"trips": args.trips, "seed": args.seed, "drive": not args.no_drive,
                               "methods": args.methods, "worlds": [w.name for w in chosen]},
                  "worlds": per_world, "pooled": pools, "targets": targets,
                  "wall_s": time.perf_counter() - t0}  # fmt: skip
        atomic_write_text(args.out, json.dumps(_finite(report), indent=1, allow_nan=False) + "\n")
    print(table(per_world, pools, args.methods))
    for t in targets:
        print(f"{'met   ' if t['met'] else 'MISSED'} {t['target']}: {t['measured']}")
    return 0


def _finite(value):
    """``value`` with every NaN or infinity (an SPL without a safe path) replaced by None, for strict JSON."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


if __name__ == "__main__":
    sys.exit(main())
