"""Benchmark: integrating 128-beam scans into a 0.05 m map (target: <= 0.2 ms per scan in the room case, docs/design.md section 6).

Seeded synthetic scans of a 12 x 8 m room (ranges = exact distance to the walls, u_hat uniform in
[0.03, 0.3] m), plus the worst case where every beam is a 10 m no-hit. Reports the compiled kernel per scan
(one scan per call, and batched over poses), the laser-only baseline, and a pure-Python Algorithm 1 (a
plain Amanatides-Woo walk and the exact spline per cell) with the largest difference between the two.

The check, and the exit status: 1 when the kernel's log-odds differ from the Python reference by more than
``AGREEMENT_TOL`` in any case, or when the room case misses the time target (``--no-timing-check`` skips
that part, for a loaded machine); the worst case is reported against the target but not checked.

    python benchmarks/map_integration.py [--seed 0] [--scans 2000] [--out result.json] [--no-timing-check]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.mapping import GridSpec, LaserOccupancyMap, UncertaintyMap

ROOM = (0.0, 0.0, 12.0, 8.0)
N_BEAMS, FOV, MAX_RANGE = 128, math.radians(270), 10.0
TARGET_MS_PER_SCAN = 0.2
AGREEMENT_TOL = 1e-6
"""Largest allowed difference of log-odds between the kernel and the Python reference (float rounding only)."""
TIMED_CASE = "room_12x8m"


def room_ranges(poses: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Distances (P, N) [m] from poses inside ROOM to its walls, capped at MAX_RANGE."""
    theta = poses[:, 2:3] + angles[None, :]
    dx, dy = np.cos(theta), np.sin(theta)
    with np.errstate(divide="ignore"):
        tx = np.where(dx > 0, (ROOM[2] - poses[:, :1]) / dx, (ROOM[0] - poses[:, :1]) / dx)
        ty = np.where(dy > 0, (ROOM[3] - poses[:, 1:2]) / dy, (ROOM[1] - poses[:, 1:2]) / dy)
    return np.minimum(np.minimum(np.abs(tx), np.abs(ty)), MAX_RANGE)


def python_algorithm1(m: UncertaintyMap, pose, angles, y_hat, u_hat, max_range) -> None:
    """Algorithm 1 in plain Python: Amanatides-Woo walk, exact H from the spline pieces, per cell."""
    g, s = m.grid, m.spline
    low, high = m.clamp

    def cdf(t: float) -> float:
        if t <= s.lo:
            return 0.0
        k = int((t - s.lo) / s.step)
        if k >= len(s.coeffs):
            return 1.0
        a, b, c, c0 = s.coeffs[k]
        x = t - (s.lo + k * s.step)
        return c0 + x * (a + x * (b / 2 + x * c / 3))

    px, py = (pose[0] - g.origin[0]) / g.resolution, (pose[1] - g.origin[1]) / g.resolution
    rows, cols = g.shape
    for a, y, u in zip(angles, y_hat, u_hat, strict=True):
        dx, dy = math.cos(pose[2] + a), math.sin(pose[2] + a)
        end = min(y + 2 * s.support * u, max_range) / g.resolution
        ix, iy = math.floor(px), math.floor(py)
        sx, sy = (1 if dx > 0 else -1), (1 if dy > 0 else -1)
        tmx = ((ix + 1 - px) / dx if dx > 0 else (px - ix) / -dx) if dx else math.inf
        tmy = ((iy + 1 - py) / dy if dy > 0 else (py - iy) / -dy) if dy else math.inf
        tdx, tdy = (abs(1 / dx) if dx else math.inf), (abs(1 / dy) if dy else math.inf)
        while True:
            if 0 <= ix < cols and 0 <= iy < rows:
                d = ((ix + 0.5 - px) * dx + (iy + 0.5 - py) * dy) * g.resolution
                t = (d - y) / u
                o = cdf(t) - 0.5 * cdf(t - s.support)
                if o != 0.5:
                    o = min(max(o, low), high)
                    m.log_odds[iy, ix] += m.alpha * math.log(o / (1 - o))
            if min(tmx, tmy) >= end:
                break
            if tmx < tmy:
                ix, tmx = ix + sx, tmx + tdx
            elif tmy < tmx:
                iy, tmy = iy + sy, tmy + tdy
            else:
                ix, tmx, iy, tmy = ix + sx, tmx + tdx, iy + sy, tmy + tdy


def timed(fn, repeats: int) -> float:
    """Best-of-3 mean seconds per call of ``fn(i)``, ``i = 0 .. repeats - 1``."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for i in range(repeats):
            fn(i)
        best = min(best, (time.perf_counter() - t0) / repeats)
    return best


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print (and optionally write) its JSON; returns the exit status of the check."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scans", type=int, default=2000, help="scans per timing run")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument(
        "--no-timing-check", action="store_true", help="check agreement only, not the time target"
    )
    args = ap.parse_args(argv)
    with locked_out(ap, args.out):
        result = run(args.seed, args.scans)
        failures = [
            f"{name}: kernel and Python reference differ by {case['max_abs_log_odds_diff_vs_python']:.3g} log-odds "
            f"(> {AGREEMENT_TOL:g})"
            for name, case in result["cases"].items()
            if not case["agrees_with_reference"]
        ]
        timed_case = result["cases"][TIMED_CASE]
        if not args.no_timing_check and not timed_case["meets_target"]:
            failures.append(
                f"{TIMED_CASE}: {timed_case['kernel_ms_per_scan']:.3f} ms per scan, over the "
                f"{TARGET_MS_PER_SCAN} ms target"
            )
        result["check"] = {
            "passed": not failures,
            "failures": failures,
            "timing_checked": not args.no_timing_check,
        }
        text = json.dumps(result, indent=2)
        print(text)
        if args.out:
            atomic_write_text(Path(args.out), text + "\n")
        for line in failures:
            print(f"map_integration: check failed: {line}", file=sys.stderr)
        return 1 if failures else 0


def run(seed: int, scans: int) -> dict:
    """The measurements: per case, kernel, batched kernel, laser map and Python reference timings."""
    rng = np.random.default_rng(seed)
    grid = GridSpec.around(ROOM, resolution=0.05, margin=MAX_RANGE)
    angles = np.linspace(-FOV / 2, FOV / 2, N_BEAMS)
    poses = np.column_stack([rng.uniform(1, 11, scans), rng.uniform(1, 7, scans), rng.uniform(-3, 3, scans)])
    cases = {
        "room_12x8m": room_ranges(poses, angles),
        "all_no_hit_10m": np.full((scans, N_BEAMS), MAX_RANGE),
    }
    u_hat = rng.uniform(0.03, 0.3, (scans, N_BEAMS))
    result: dict = {
        "benchmark": "map_integration",
        "seed": seed,
        "grid_shape": list(grid.shape),
        "resolution_m": grid.resolution,
        "n_beams": N_BEAMS,
        "target_ms_per_scan": TARGET_MS_PER_SCAN,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cases": {},
    }
    for name, ranges in cases.items():
        m = UncertaintyMap(grid)
        m.integrate(poses[0], angles, ranges[0], u_hat[0], MAX_RANGE)  # compile / load the cache

        def one(i, m=m, ranges=ranges):
            m.integrate(poses[i], angles, ranges[i], u_hat[i], MAX_RANGE)

        per_scan = timed(one, scans)
        batched = timed(lambda _, m=m, ranges=ranges: m.integrate(poses, angles, ranges, u_hat, MAX_RANGE), 1)
        laser = LaserOccupancyMap(grid)
        laser.integrate(poses[0], angles, ranges[0], MAX_RANGE)

        def laser_one(i, laser=laser, ranges=ranges):
            laser.integrate(poses[i], angles, ranges[i], MAX_RANGE)

        laser_per_scan = timed(laser_one, scans)
        n_py = min(20, scans)
        fast, slow = UncertaintyMap(grid), UncertaintyMap(grid)
        fast.integrate(poses[:n_py], angles, ranges[:n_py], u_hat[:n_py], MAX_RANGE)
        t0 = time.perf_counter()
        for i in range(n_py):
            python_algorithm1(slow, poses[i], angles, ranges[i], u_hat[i], MAX_RANGE)
        python_per_scan = (time.perf_counter() - t0) / n_py
        diff = float(np.abs(fast.log_odds - slow.log_odds).max())
        result["cases"][name] = {
            "mean_range_m": float(ranges.mean()),
            "kernel_ms_per_scan": per_scan * 1e3,
            "kernel_batched_ms_per_scan": batched / scans * 1e3,
            "laser_map_ms_per_scan": laser_per_scan * 1e3,
            "python_reference_ms_per_scan": python_per_scan * 1e3,
            "speedup_vs_python": python_per_scan / per_scan,
            "max_abs_log_odds_diff_vs_python": diff,
            "agrees_with_reference": diff <= AGREEMENT_TOL,
            "meets_target": per_scan * 1e3 <= TARGET_MS_PER_SCAN,
        }
    return result


if __name__ == "__main__":
    sys.exit(main())
