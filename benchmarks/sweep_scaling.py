"""Sweep scaling: the same sweep serially in this process and on a local Ray with 2 CPUs.

Default sweep: 3 worlds (teaching_room, office_floor3, university_floor) x 4 seeds, 400 trips per map and cell,
every method, plans driven in Pymunk. Measures, against the targets:

* speed-up = serial wall time / Ray wall time (Ray start-up included; target >= 1.8 on 2 CPUs);
* identical results: every cell's rows, less the timing fields, equal serially and on Ray;
* Ray overhead per cell, two ways: *dispatch* (per cell, the time its CPU slot sat idle before it started
  while it was ready, plus the time from its end to the driver receiving its result) and *all-in*
  ((CPUs x Ray wall time - sum of the cells' run times) / cells: Ray start-up, worker start-up, imports, idle
  tail, transfer), each as a share of the mean cell run time (target <= 5%);
* how much slower a cell runs on Ray than serially (two workers share the 2 cores, with whatever else runs);
* where the time goes inside each cell, serially and on Ray (``breakdown``, seconds): the mapping run, the maps
  and their costmaps, the trips (of which planning: ``plan_ms_per_trip`` x trips), the figures, the world load
  and set-up (the benchmark's wall time outside its stages), the time outside the benchmark (imports, which the
  first cell of a process pays: the process start, the temporary files, the outputs) and on Ray the dispatch;
  summed over the cells per part, with the ratio Ray / serial, which shows the parts that a speed-up under
  1.8x lost.

Writes JSON (``--out``) and a PNG beside it: wall times and a timeline of the cells on each worker. ``--load 1``
runs both halves beside one busy process (default out ``scaling_load1.json``).

    python benchmarks/sweep_scaling.py                       # the full sweep: about 10-15 minutes
    python benchmarks/sweep_scaling.py --load 1              # the same beside one busy process
    python benchmarks/sweep_scaling.py --quick               # 4 cells (2 worlds x 2 seeds): a few minutes
    python benchmarks/sweep_scaling.py --worlds teaching_room --seeds 2 --trips 50   # a quick look
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _load import cpu_load
from _out import locked_out

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.sweep.executors import RayExecutor, SerialExecutor, ray_available
from uncertnav_env.sweep.run import run_sweep
from uncertnav_env.sweep.spec import load_sweep
from uncertnav_env.sweep.worker import outcome

DEFAULT_OUT = Path("benchmarks/results/sweep_scaling/scaling.json")
LOADED_OUT = DEFAULT_OUT.with_name("scaling_load1.json")
WORLDS, SEEDS = ["teaching_room", "office_floor3", "university_floor"], 4
QUICK_WORLDS, QUICK_SEEDS = ["teaching_room", "office_floor3"], 2
"""``--quick``: the small and the middle world, 2 seeds each (4 cells, two of each size: the 2 CPUs stay busy)."""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--worlds", nargs="+", help=f"default {' '.join(WORLDS)} (--quick: {' '.join(QUICK_WORLDS)})"
    )
    p.add_argument(
        "--seeds", type=int, help=f"seeds 0 .. N-1 per world (default {SEEDS}; --quick: {QUICK_SEEDS})"
    )
    p.add_argument(
        "--quick", action="store_true", help="the --quick worlds and seeds (4 cells); out *_quick.json"
    )
    p.add_argument("--trips", type=int, default=400)
    p.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray")
    p.add_argument(
        "--load", type=int, choices=(0, 1), default=0, help="busy processes beside the measurement"
    )
    p.add_argument("--out", type=Path, help=f"default {DEFAULT_OUT} (--load 1: {LOADED_OUT})")
    args = p.parse_args(argv)
    args.worlds = args.worlds or (QUICK_WORLDS if args.quick else WORLDS)
    args.seeds = args.seeds or (QUICK_SEEDS if args.quick else SEEDS)
    if args.out is None:  # the script's own default path (its parent folders are created)
        args.out = LOADED_OUT if args.load else DEFAULT_OUT
        if args.quick:
            args.out = args.out.with_name(f"{args.out.stem.replace('scaling', 'scaling_quick')}.json")
        p.set_defaults(out=args.out)
    if not ray_available():
        print('sweep_scaling: Ray is not installed (pip install -e ".[ray]")', file=sys.stderr)
        return 2
    with locked_out(p, args.out):
        with tempfile.TemporaryDirectory(prefix="sweep-scaling-") as tmp:
            root = Path(tmp)
            spec = {"worlds": args.worlds, "seeds": list(range(args.seeds)), "trips": args.trips}
            (root / "sweep.yaml").write_text(yaml.safe_dump(spec), encoding="utf-8")
            sweep = load_sweep(root / "sweep.yaml")
            with cpu_load(args.load):
                load_before = os.getloadavg()
                serial = run_sweep(sweep, root / "serial", SerialExecutor(), log=_log)
                t0 = time.perf_counter()
                executor = RayExecutor("local", num_cpus=args.cpus)
                ray_res = run_sweep(sweep, root / "ray", executor, log=_log)
                ray_wall = time.perf_counter() - t0
                load_after = os.getloadavg()
        failed = {**serial.failed, **ray_res.failed}
        if failed:  # nothing to compare for a cell that failed twice
            print(f"sweep_scaling: cell(s) failed twice: {failed}", file=sys.stderr)
            return 1
        result = _measure(sweep, serial, ray_res, ray_wall, args.cpus)
        result |= {
            "sweep": spec,
            "cpus": args.cpus,
            "load": args.load,
            "machine": {"cores": os.cpu_count(), "loadavg_before": load_before, "loadavg_after": load_after},
            "targets": {"speedup_min": 1.8, "overhead_per_cell_max_pct": 5.0},
        }
        atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
        png = args.out.with_suffix(".png")
        atomic_write_bytes(png, _figure(result))
        s = result["summary"]
        print(
            f"serial {s['serial_wall_s']:.1f} s, Ray ({args.cpus} CPUs) {s['ray_wall_s']:.1f} s "
            f"(start-up {s['ray_startup_s']:.1f} s): speed-up {s['speedup']:.2f} (target >= 1.8), "
            f"{s['speedup_without_startup']:.2f} without start-up; identical: {s['identical']}; overhead per cell: "
            f"dispatch {s['dispatch_overhead_pct']:.2f}%, all-in {s['allin_overhead_pct']:.1f}% of the mean cell "
            f"(target <= 5%); a cell runs {s['cell_slowdown_on_ray']:.2f}x as long on Ray as serially; "
            f"load average {load_before[0]:.1f} -> {load_after[0]:.1f}\n{args.out}\n{png}"
        )
        b = result["breakdown"]
        print("where the time went, summed over the cells (serial -> Ray [s]): " + ", ".join(
            f"{part.removesuffix('_s')} {b['serial_s'][part]:.1f} -> {b['ray_s'][part]:.1f}" for part in PARTS))  # fmt: skip
        return 0 if s["identical"] else 1


def _log(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _measure(sweep, serial, ray_res, ray_wall: float, cpus: int) -> dict:
    names = [c.name for c in sweep.cells()]
    identical = all(outcome(serial.cells[n]["rows"]) == outcome(ray_res.cells[n]["rows"]) for n in names)
    cells = []
    for n in names:
        st, rt = serial.cells[n]["timing"], ray_res.cells[n]["timing"]
        cells.append(
            {
                "name": n,
                "serial_cell_s": st["cell_s"],
                "ray_cell_s": rt["cell_s"],
                "ray_worker": rt["pid"],
                "ray_started": rt["started"],
                "ray_ended": rt["ended"],
                "ray_submitted": rt["submitted"],
                "ray_received": rt["received"],
                "serial_started": st["started"],
                "serial_ended": st["ended"],
            }
        )
    # dispatch: idle time of the cell's worker between becoming free (or the cell's submission, if later)
    # and the cell's start, plus the hand-back from the cell's end to the driver's receipt.
    by_worker: dict[int, list[dict]] = {}
    for c in cells:
        by_worker.setdefault(c["ray_worker"], []).append(c)
    for tasks in by_worker.values():
        tasks.sort(key=lambda c: c["ray_started"])
        free = None
        for c in tasks:
            ready = c["ray_submitted"] if free is None else max(free, c["ray_submitted"])
            c["dispatch_s"] = max(0.0, c["ray_started"] - ready) + max(
                0.0, c["ray_received"] - c["ray_ended"]
            )
            free = c["ray_ended"]
    mean_cell = sum(c["ray_cell_s"] for c in cells) / len(cells)
    busy = sum(c["ray_cell_s"] for c in cells)
    dispatch = sum(c["dispatch_s"] for c in cells) / len(cells)
    allin = (cpus * ray_wall - busy) / len(cells)
    serial_busy = sum(c["serial_cell_s"] for c in cells)
    summary = {
        "cells": len(cells),
        "serial_wall_s": serial.wall_s,
        "ray_wall_s": ray_wall,
        "ray_startup_s": ray_res.startup_s,
        "speedup": serial.wall_s / ray_wall,
        "speedup_without_startup": serial.wall_s / (ray_wall - ray_res.startup_s),
        "identical": identical,
        "mean_ray_cell_s": mean_cell,
        "mean_serial_cell_s": serial_busy / len(cells),
        "dispatch_overhead_s": dispatch,
        "dispatch_overhead_pct": 100.0 * dispatch / mean_cell,
        "allin_overhead_s": allin,
        "allin_overhead_pct": 100.0 * allin / mean_cell,
        "cell_slowdown_on_ray": busy / serial_busy,
        "ray_workers": len(by_worker),
    }
    return {"summary": summary, "cells": cells, "breakdown": _time_split(names, serial, ray_res, cells)}


PARTS = ("mapping_run_s", "maps_s", "trips_s", "planning_s", "figures_s", "world_and_setup_s", "process_start_s",
         "outside_benchmark_s", "ray_dispatch_s")  # fmt: skip
"""The parts of a cell's time (:func:`breakdown`); ``planning_s`` is a part of ``trips_s``."""


def breakdown(cell: dict, first: bool) -> dict[str, float]:
    """Where the time of one cell went [s], from its sweep record (rows, the benchmark's meta, timing): the
    benchmark's stages (the mapping run; the maps and costmaps; the trips: planning, scoring, driving; the
    figures), of the trips the planning (``plan_ms_per_trip`` x trips), the benchmark's wall time outside its
    stages (world load, reachability, set-up) and the cell's time outside the benchmark: for the ``first`` cell
    of a process its imports (``process_start_s``), for the others the temporary files and the outputs."""
    stages, benchmark_s = cell["meta"]["stage_seconds"], cell["meta"]["wall_time_s"]
    outside = cell["timing"]["cell_s"] - benchmark_s
    return {
        "mapping_run_s": stages.get("mapping run", 0.0),
        "maps_s": sum(v for k, v in stages.items() if k.endswith(" map") or k == "costmaps"),
        "trips_s": stages.get("trips", 0.0),
        "planning_s": sum(r["plan_ms_per_trip"] * r["trips"] for r in cell["rows"] if r.get("run") != "all")
        / 1e3,
        "figures_s": stages.get("figures", 0.0),
        "world_and_setup_s": benchmark_s - sum(stages.values()),
        "process_start_s": outside if first else 0.0,
        "outside_benchmark_s": 0.0 if first else outside,
    }


def _time_split(names: list[str], serial, ray_res, cells: list[dict]) -> dict:
    """Each cell's :func:`breakdown` serially and on Ray (with its dispatch), and per part the sums over the
    cells and their ratio Ray / serial."""
    first_ray = {min((c for c in cells if c["ray_worker"] == w), key=lambda c: c["ray_started"])["name"]
                 for w in {c["ray_worker"] for c in cells}}  # fmt: skip
    first_serial = min(cells, key=lambda c: c["serial_started"])["name"]
    for name, c in zip(names, cells, strict=True):
        c["serial_breakdown"] = breakdown(serial.cells[name], name == first_serial) | {"ray_dispatch_s": 0.0}
        c["ray_breakdown"] = breakdown(ray_res.cells[name], name in first_ray) | {
            "ray_dispatch_s": c["dispatch_s"]
        }
    sums = {
        way: {part: sum(c[f"{way}_breakdown"][part] for c in cells) for part in PARTS}
        for way in ("serial", "ray")
    }
    ratio = {part: sums["ray"][part] / sums["serial"][part] for part in PARTS if sums["serial"][part] > 0}
    return {"serial_s": sums["serial"], "ray_s": sums["ray"], "ray_over_serial": ratio}


def _figure(result: dict) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, cells = result["summary"], result["cells"]
    fig, (ax_bar, ax_gantt) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1, 2.4]})
    cpus = result["cpus"]
    ax_bar.bar(["serial\n(1 process)"], [s["serial_wall_s"]], color="#777777")
    ax_bar.bar(
        [f"Ray\n({cpus} CPUs)"], [s["ray_wall_s"] - s["ray_startup_s"]], color="#1f77b4", label="cells"
    )
    ax_bar.bar(
        [f"Ray\n({cpus} CPUs)"],
        [s["ray_startup_s"]],
        bottom=[s["ray_wall_s"] - s["ray_startup_s"]],
        color="#aec7e8",
        label="Ray start-up",
    )
    ax_bar.axhline(s["serial_wall_s"] / cpus, color="k", ls="--", lw=1, label=f"ideal (serial / {cpus})")
    ax_bar.set_ylabel("wall time [s]")
    ax_bar.set_title(f"speed-up {s['speedup']:.2f}x (target 1.8x)")
    ax_bar.legend(fontsize=8, loc="upper right")
    t0s = min(c["serial_started"] for c in cells)
    t0r = min(c["ray_submitted"] for c in cells) - s["ray_startup_s"]
    workers = sorted({c["ray_worker"] for c in cells})
    colours = plt.get_cmap("tab10")
    worlds = sorted({c["name"].split("-s")[0] for c in cells})
    for c in cells:
        colour = colours(worlds.index(c["name"].split("-s")[0]) % 10)
        ax_gantt.barh(0, c["serial_ended"] - c["serial_started"], left=c["serial_started"] - t0s,
                      color=colour, edgecolor="k", lw=0.5)  # fmt: skip
        lane = 1 + workers.index(c["ray_worker"])
        ax_gantt.barh(lane, c["ray_ended"] - c["ray_started"], left=c["ray_started"] - t0r,
                      color=colour, edgecolor="k", lw=0.5)  # fmt: skip
    ax_gantt.barh(
        range(1, len(workers) + 1), [s["ray_startup_s"]] * len(workers), color="#dddddd", hatch="//", lw=0
    )
    for i, w in enumerate(worlds):
        ax_gantt.barh(0, 0, color=colours(i % 10), label=w)
    ax_gantt.barh(0, 0, color="#dddddd", hatch="//", label="Ray start-up")
    ax_gantt.set_yticks(
        range(len(workers) + 1), ["serial"] + [f"Ray worker {i + 1}" for i in range(len(workers))]
    )
    ax_gantt.invert_yaxis()
    ax_gantt.set_xlabel("time since start [s]")
    ax_gantt.set_title(
        f"{s['cells']} cells; overhead per cell: dispatch {s['dispatch_overhead_pct']:.2f}%, all-in "
        f"{s['allin_overhead_pct']:.1f}% of a cell; identical results: {s['identical']}",
        fontsize=10,
    )
    ax_gantt.legend(fontsize=8, loc="lower right", ncol=2)
    before, after = result["machine"]["loadavg_before"][0], result["machine"]["loadavg_after"][0]
    fig.suptitle(
        f"Sweep scaling on this machine ({result['machine']['cores']} cores, "
        f"{'beside one busy process, ' if result.get('load') else ''}load "
        f"average {before:.1f} at the start, {after:.1f} at the end)",
        fontsize=11,
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


if __name__ == "__main__":
    sys.exit(main())
