"""Re-run committed collision results from the configuration they record and check that every count reproduces.

Each FOLDER holds a benchmark's ``results.json``; its ``meta.config`` is turned back into a
:class:`~uncertnav_env.collision.config.BenchmarkConfig` and the benchmark runs again into that folder (replaced
whole, as every benchmark run replaces its folder), so the new ``results.json`` also records the provenance
(package version, commit, weights sha256) of the code that reproduced it. The report (JSON, ``--out``) lists per
folder whether every count of every row (collisions by the three scores, no-plan trips, trips) is the same as
before, the rows and fields that differ, and the configuration fields of the old file that the current code no
longer has (they are dropped; a field that changed behaviour would show as a count that differs).

    python benchmarks/reproduce_collision_results.py benchmarks/results/collision --out reproduction.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.collision.config import BenchmarkConfig, MapMethod
from uncertnav_env.collision.run import run_benchmark
from uncertnav_env.planning.costmap import CostmapParams
from uncertnav_env.provenance import provenance
from uncertnav_env.safe_io import read_json_file
from uncertnav_env.survey.viewpoints import ViewpointConfig

COUNTS = ("trips", "collisions", "disc_collisions", "driven_collisions", "no_plan")
"""The row fields that must reproduce exactly."""
_NESTED = {"costmap": CostmapParams, "viewpoints": ViewpointConfig}


def _tuples(value):
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def config_from_record(record: dict) -> tuple[BenchmarkConfig, list[str]]:
    """The :class:`BenchmarkConfig` of a ``results.json``'s ``meta.config``, and the names of the recorded fields
    that the current config no longer has."""
    known = {f.name for f in dataclasses.fields(BenchmarkConfig)}
    kwargs, dropped = {}, sorted(set(record) - known)
    for name, value in record.items():
        if name not in known:
            continue
        if name in _NESTED:
            value = _NESTED[name](**{k: _tuples(v) for k, v in value.items()})
        elif name == "methods":
            value = tuple(MapMethod(**m) for m in value)
        else:
            value = _tuples(value)
        kwargs[name] = value
    return BenchmarkConfig(**kwargs), dropped


def _counts(rows: list[dict]) -> dict[tuple[str, str, str], dict]:
    return {(r["world"], r["run"], r["key"]): {k: r.get(k) for k in COUNTS} for r in rows}


def reproduce(folder: Path) -> dict:
    """Re-run ``folder``'s benchmark into it; what reproduced and what did not."""
    old = read_json_file(folder / "results.json")
    config, dropped = config_from_record(old["meta"]["config"])
    t0 = time.perf_counter()
    rows, _ = run_benchmark(config, folder)
    before, after = _counts(old["rows"]), _counts(rows)
    differing = {
        " / ".join(key): {"before": before.get(key), "after": after.get(key)}
        for key in sorted(set(before) | set(after))
        if before.get(key) != after.get(key)
    }
    return {
        "folder": str(folder),
        "reproduced": not differing,
        "rows": len(after),
        "differing_rows": differing,
        "dropped_config_fields": dropped,
        "wall_s": time.perf_counter() - t0,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="result folders holding a results.json")
    parser.add_argument("--out", type=Path, required=True, help="write the JSON report here")
    args = parser.parse_args(argv)
    with locked_out(parser, args.out):
        made_by = provenance()
        results = [reproduce(folder) for folder in args.folders]
        atomic_write_text(args.out, json.dumps({"provenance": made_by, "results": results}, indent=1) + "\n")
    for r in results:
        print(
            f"{r['folder']}: {'reproduced' if r['reproduced'] else 'DIFFERS'} ({r['rows']} rows, {r['wall_s']:.0f} s)"
        )
    return 0 if all(r["reproduced"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
