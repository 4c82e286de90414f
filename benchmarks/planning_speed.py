"""Benchmark: navfn-like planning on a 1,200 x 1,800-cell costmap (target, docs/design.md section 6: <= 10 ms per plan,
amortised over 400 trips among 15 goals, one potential field per goal).

A seeded synthetic floor of 90 x 60 m at 0.05 m (corridors, rooms with doors, furniture, unexplored patches,
unknown space outside the building) goes through ``build_costmap``; 15 goals are drawn in free space of one
connected region; 400 trips follow the paper's protocol (each trip starts at the previous goal, never the same
goal twice in a row). Reports the amortised time per plan, the potential time per goal, the extraction time
per path, and, for reference, ``scipy.sparse.csgraph.dijkstra`` (8-connected, the same navfn cell costs) on
the same costmap: its time per goal field and how its path costs compare with the navfn potential.
Optionally the same on a built-in world rasterised (``--world``).

    python benchmarks/planning_speed.py [--seed 0] [--trips 400] [--world university_floor] [--out r.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from _out import locked_out
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.planning.costmap import build_costmap
from uncertnav_env.planning.navfn import COST_OBS, NavfnPlanner, traversal_costs

SHAPE = (1200, 1800)
RESOLUTION = 0.05
N_GOALS = 15


def synthetic_floor(rng: np.random.Generator) -> np.ndarray:
    """ROS map values (int8, ``SHAPE``) of a seeded office floor as a SLAM map shows it: 0.15 m walls, 2.4 m
    corridors, 4-8 m offices with 0.9 m doors, furniture, a few unexplored patches, unknown outside."""
    rows, cols = SHAPE
    m = np.full(SHAPE, -1, np.int8)
    top, left, bottom, right = 20, 20, rows - 20, cols - 20  # the building, 1 m inside the map
    m[top:bottom, left:right] = 0
    wall, corridor, door = 3, 48, 18

    def hwall(r: int, c0: int, c1: int) -> None:
        m[r : r + wall, c0:c1] = 100

    def vwall(c: int, r0: int, r1: int) -> None:
        m[r0:r1, c : c + wall] = 100

    hwall(top, left, right)
    hwall(bottom - wall, left, right)
    vwall(left, top, bottom)
    vwall(right - wall, top, bottom)
    h_corr, v_corr = [300, 600, 900], [600, 1200]
    x_spans = [(left + wall, v_corr[0] - wall), (v_corr[0] + corridor + wall, v_corr[1] - wall)]
    x_spans.append((v_corr[1] + corridor + wall, right - wall))
    y_edges = [top + wall, *[e for y in h_corr for e in (y, y + corridor)], bottom - wall]
    for lo, hi in zip(y_edges[::2], y_edges[1::2], strict=True):  # a band of offices between corridors
        mid = (lo + hi) // 2
        hwall(mid, left, right)
        below, above = lo != top + wall, hi != bottom - wall  # whether a corridor runs along that side
        if below:
            hwall(lo, left, right)
        if above:
            hwall(hi - wall, left, right)
        for v in v_corr:
            vwall(v - wall, lo, hi)
            vwall(v + corridor, lo, hi)
        for x0, x1 in x_spans:
            for r0, r1, door_row in (
                (lo, mid, lo if below else mid),
                (mid + wall, hi, hi - wall if above else mid),
            ):
                x = x0
                while x1 - x >= 80:
                    x_end = min(x + int(rng.integers(80, 160)), x1)
                    if x1 - x_end < 80:
                        x_end = x1
                    else:
                        vwall(x_end, r0, r1)
                    d = int(rng.integers(x + 8, x_end - door - 8))
                    m[door_row : door_row + wall, d : d + door] = 0
                    for _ in range(int(rng.integers(1, 4))):  # furniture the lidar sees
                        fh, fw = int(rng.integers(14, 26)), int(rng.integers(14, 40))
                        fr = int(rng.integers(r0 + 25, r1 - 25 - fh))
                        fc = int(rng.integers(x + 15, x_end - 15 - fw))
                        m[fr : fr + fh, fc : fc + fw] = 100
                    if rng.random() < 0.15:  # a patch the mapping run never saw
                        ur = int(rng.integers(r0 + 5, r1 - 30))
                        m[ur : ur + 25, x + 5 : x + 35] = -1
                    x = x_end + wall
    for y in h_corr:
        m[y : y + corridor, left + wall : right - wall] = 0
    for v in v_corr:
        m[top + wall : bottom - wall, v : v + corridor] = 0
    return m


def draw_goals(planner: NavfnPlanner, costs: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` goal cells in zero-cost space, all in the region connected to the first one."""
    free = np.argwhere(costs == 0)
    first = free[rng.integers(len(free))]
    reach = np.isfinite(planner.potential_to(tuple(first)))
    candidates = free[reach[free[:, 0], free[:, 1]]]
    return np.vstack([first, candidates[rng.choice(len(candidates), n - 1, replace=False)]])


def trip_sequence(rng: np.random.Generator, n_goals: int, trips: int) -> list[tuple[int, int]]:
    """The paper's protocol: each trip starts at the previous goal, never the same goal twice in a row."""
    seq, at = [], int(rng.integers(n_goals))
    for _ in range(trips):
        nxt = int(rng.integers(n_goals - 1))
        nxt += nxt >= at
        seq.append((at, nxt))
        at = nxt
    return seq


def run_trips(costs: np.ndarray, grid: GridSpec, goals: np.ndarray, trips: list[tuple[int, int]]) -> dict:
    t0 = time.perf_counter()
    planner = NavfnPlanner(costs, grid)
    setup = time.perf_counter() - t0
    goal_xy = grid.cell_center(goals)
    field_s, extract_s, lengths, failures, seen = [], [], [], 0, set()
    t_all = time.perf_counter()
    for a, b in trips:
        key = (int(goals[b, 0]), int(goals[b, 1]))
        if key not in seen:  # time the field apart from the extraction that follows
            seen.add(key)
            t = time.perf_counter()
            planner.potential_to(key)
            field_s.append(time.perf_counter() - t)
        t = time.perf_counter()
        path = planner.plan(goal_xy[a], goal_xy[b])
        extract_s.append(time.perf_counter() - t)
        if path is None:
            failures += 1
        else:
            lengths.append(float(np.hypot(*np.diff(path, axis=0).T).sum()))
    total = time.perf_counter() - t_all + setup
    reachable = float(np.isfinite(planner.potential_to(next(iter(seen)))).mean())
    return {
        "trips": len(trips),
        "failures": failures,
        "ms_per_plan_amortised": 1e3 * total / len(trips),
        "total_s": total,
        "planner_setup_ms": 1e3 * setup,
        "potential_ms_per_goal": {
            "mean": 1e3 * float(np.mean(field_s)),
            "min": 1e3 * float(np.min(field_s)),
            "max": 1e3 * float(np.max(field_s)),
            "n_fields": len(field_s),
        },
        "extraction_ms_per_path": {
            "mean": 1e3 * float(np.mean(extract_s)),
            "median": 1e3 * float(np.median(extract_s)),
            "max": 1e3 * float(np.max(extract_s)),
        },
        "reachable_cell_fraction": reachable,
        "mean_path_length_m": float(np.mean(lengths)) if lengths else None,
        "planner": planner,
    }


def csgraph_reference(costs: np.ndarray, goals: np.ndarray, trips, planner: NavfnPlanner, n_sources: int):
    """Plain 8-connected Dijkstra on the navfn cell costs (edge = step length x mean of the two cell costs;
    diagonal steps between two blocked cells allowed, as in a textbook grid graph)."""
    t0 = time.perf_counter()
    h = traversal_costs(costs).astype(np.float64)
    rows, cols = h.shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    passable = h < COST_OBS
    src, dst, w = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):  # each undirected edge once
        c0, c1 = max(0, -dc), cols - max(0, dc)
        a = idx[: rows - dr, c0:c1].ravel()
        b = idx[dr:, c0 + dc : c1 + dc].ravel()
        ok = passable.ravel()[a] & passable.ravel()[b]
        src.append(a[ok])
        dst.append(b[ok])
        w.append(math.hypot(dr, dc) * 0.5 * (h.ravel()[a[ok]] + h.ravel()[b[ok]]))
    src, dst, w = np.concatenate(src), np.concatenate(dst), np.concatenate(w)
    graph = coo_matrix((w, (src, dst)), shape=(rows * cols,) * 2).tocsr()
    build = time.perf_counter() - t0
    times, ratios = [], []
    for gi in range(n_sources):
        g = goals[gi]
        t = time.perf_counter()
        dist = dijkstra(graph, directed=False, indices=int(idx[g[0], g[1]]))
        times.append(time.perf_counter() - t)
        pot = planner.potential_to((int(g[0]), int(g[1])))
        for a, b in trips:
            if b == gi:
                s = goals[a]
                ratios.append(float(pot[s[0], s[1]]) / float(dist[idx[s[0], s[1]]]))
    return {
        "graph_build_ms": 1e3 * build,
        "edges": int(graph.nnz),
        "dijkstra_ms_per_goal": 1e3 * float(np.mean(times)),
        "goals_timed": n_sources,
        "navfn_potential_over_8connected_cost": {
            "mean": float(np.mean(ratios)) if ratios else None,
            "min": float(np.min(ratios)) if ratios else None,
            "max": float(np.max(ratios)) if ratios else None,
            "n_trips": len(ratios),
        },
    }


def world_case(name: str, seed: int, trips: int) -> dict:
    """The same protocol on a built-in world: every solid the robot can hit rasterised as lethal."""
    from uncertnav_env.world.loader import WORLDS_DIR, load_world
    from uncertnav_env.world.raster import rasterize_solids

    world = load_world(WORLDS_DIR / f"{name}.yaml")
    grid = GridSpec.around(world.bounds, RESOLUTION, margin=1.0)
    static = np.where(rasterize_solids(world.collidable_solids(1.2), grid), 100, 0).astype(np.int8)
    t = time.perf_counter()
    costs = build_costmap(static, [], grid)
    costmap_ms = 1e3 * (time.perf_counter() - t)
    goals = grid.world_to_cell(world.goal_points)
    out = run_trips(costs, grid, goals, trip_sequence(np.random.default_rng(seed), len(goals), trips))
    out.pop("planner")
    return {"world": name, "shape": list(grid.shape), "build_costmap_ms": costmap_ms, **out}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trips", type=int, default=400)
    ap.add_argument("--csgraph-goals", type=int, default=2, help="goal fields to time with csgraph")
    ap.add_argument("--world", default=None, help="also run on this built-in world (e.g. university_floor)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    with locked_out(ap, args.out):
        rng = np.random.default_rng(args.seed)

        warm = NavfnPlanner(np.zeros((8, 8), np.uint8), GridSpec((0.0, 0.0), RESOLUTION, (8, 8)))
        warm.plan(np.array([0.05, 0.05]), np.array([0.3, 0.3]))  # load or compile the numba kernels

        grid = GridSpec((0.0, 0.0), RESOLUTION, SHAPE)
        static = synthetic_floor(rng)
        t = time.perf_counter()
        costs = build_costmap(static, [], grid)
        costmap_ms = 1e3 * (time.perf_counter() - t)
        goals = draw_goals(
            NavfnPlanner(costs, grid), costs, rng, N_GOALS
        )  # its own planner: no fields reused
        trips = trip_sequence(rng, N_GOALS, args.trips)
        synthetic = run_trips(costs, grid, goals, trips)
        planner = synthetic.pop("planner")
        reference = csgraph_reference(costs, goals, trips, planner, min(args.csgraph_goals, N_GOALS))
        result = {
            "benchmark": "planning_speed",
            "seed": args.seed,
            "machine": {
                "cpus": os.cpu_count(),
                "python": sys.version.split()[0],
                "platform": platform.platform(),
            },
            "target_ms_per_plan": 10.0,
            "synthetic_floor": {
                "shape": list(SHAPE),
                "resolution_m": RESOLUTION,
                "build_costmap_ms": costmap_ms,
                "costmap_cells": {
                    "free": int((costs == 0).sum()),
                    "inflated": int(((costs > 0) & (costs < 253)).sum()),
                    "blocked": int((costs >= 253).sum()),
                },
                **synthetic,
                "csgraph_8connected": reference,
            },
        }
        if args.world:
            result["world"] = world_case(args.world, args.seed, args.trips)
        text = json.dumps(result, indent=2)
        print(text)
        if args.out:
            atomic_write_text(args.out, text + "\n")
        return result


if __name__ == "__main__":
    main()
