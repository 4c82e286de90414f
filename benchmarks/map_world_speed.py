"""Speed of a big world converted from a map whose walls lie at an angle to the map's grid: the seeded synthetic
SLAM and glass maps of ``from_ros_map``'s tests, rotated by ``--angle`` degrees (nearest cell; the corners the
rotation uncovers are unknown space), converted with ``from_ros_map`` (unknown space solid) and saved. Every
wall then is a staircase of map cells, one block per step: the default, 880 x 1280 cells at 20 degrees, makes
about 10.4k solids, as a real building's floor plan drawn at an angle does (the axis-aligned maps of
``throughput.py`` need twice the cells for as many solids, in far fewer, longer walls). ``--pad`` adds unknown
space around the map, as the wide unknown margins of real SLAM maps do.

Measured, after the imports and the lidar kernel's compilation (a warm-up env on a built-in world):

* ``load_s``: ``gymnasium.make("UncertNav-v0", world=path, collision="continue")``: the world file read and
  checked, its reachability raster, the Pymunk shapes, the lidar's segment grid; with the parts timed alone;
* ``env_steps_per_s``: single-env steps per second of that env, laser only, uniform random actions (resets at
  the time limit included); and the scan alone (``us`` per 256-ray scan, one call per pose of the walk).

Targets (:data:`TARGETS`) are judged on the best run of the idle condition; each figure is given as the median
and best over ``--repeats`` runs, in wall-clock and in this process's CPU time. ``--load 1`` runs every
measurement beside one busy process, ``both`` idle and then loaded. Seeded; JSON to ``--out``.

    python benchmarks/map_world_speed.py [--angle 20] [--load both] [--out benchmarks/results/map_world_speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
from _load import cpu_load, load_conditions
from _out import locked_out

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap, write_ros_map
from uncertnav_env.physics import Physics
from uncertnav_env.sensing.lidar import Lidar
from uncertnav_env.world.fileformat import save_world
from uncertnav_env.world.from_map import from_ros_map, synthetic_slam_maps
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.reachability import check_reachable

ENV_ID = "UncertNav-v0"
TARGETS = {"load_s": 2.0, "env_steps_per_s": 12_000.0}
"""Targets: env construction on the world file [s] (at most) and single-env steps/s, laser only (at least)."""
DEFAULT_SHAPE = (880, 1280)
"""Cells (0.05 m) of the synthetic map before rotation: about 10.4k solids at 20 degrees."""


def rotated_maps(seed: int, shape: tuple[int, int], angle: float, pad: int = 0) -> tuple[RosMap, RosMap]:
    """The seeded synthetic ``(slam, invisible)`` maps of ``shape`` cells rotated by ``angle`` degrees
    counter-clockwise (nearest cell, the grid grown to hold the whole map; uncovered cells unknown in ``slam``
    and free in ``invisible``), with ``pad`` more cells of that around them."""
    from scipy import ndimage

    out = []
    for ros_map, outside in zip(
        synthetic_slam_maps(np.random.default_rng(seed), shape), (-1, 0), strict=True
    ):
        values = ndimage.rotate(
            ros_map.ros_values(), angle, order=0, reshape=True, cval=outside, prefilter=False
        )
        values = np.pad(values, pad, constant_values=outside)
        grid = GridSpec((0.0, 0.0), ros_map.grid.resolution, values.shape)
        out.append(RosMap.from_ros_values(values.astype(np.int8), grid))
    return out[0], out[1]


def make_world(
    folder: Path, seed: int, shape: tuple[int, int], angle: float, pad: int = 0
) -> tuple[Path, dict]:
    """Write the rotated maps, convert them and save the world file; its path and a description."""
    slam, invisible = rotated_maps(seed, shape, angle, pad)
    write_ros_map(folder / "slam.yaml", slam)
    write_ros_map(folder / "invisible.yaml", invisible)
    start = time.perf_counter()
    world = from_ros_map(folder / "slam.yaml", folder / "invisible.yaml", name=f"rotated_{angle:g}deg")
    convert_s = time.perf_counter() - start
    path = folder / "world.yaml"
    save_world(world, path)
    return path, {
        "angle_deg": angle,
        "map_cells_before_rotation": list(shape),
        "unknown_pad_cells": pad,
        "map_cells": list(slam.grid.shape),
        "solids": len(world.solids),
        "file_mb": round(path.stat().st_size / 2**20, 2),
        "convert_s": round(convert_s, 3),
    }


def timed(run: Callable[[], object], repeats: int) -> tuple[dict, object]:
    """Seconds of ``run()`` over ``repeats`` calls: median and best, wall-clock and CPU time; and its last result."""
    wall, cpu, result = [], [], None
    for _ in range(repeats):
        start, cpu_start = time.perf_counter(), time.process_time()
        result = run()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - cpu_start)
    return {"median": statistics.median(wall), "best": min(wall), "best_cpu": min(cpu)}, result


def measure_load(path: Path, repeats: int) -> dict:
    """The env's construction on ``path`` (``load_s``) and, timed alone, the parts it is made of."""
    total, _ = timed(lambda: gym.make(ENV_ID, world=str(path), collision="continue"), repeats)
    read, world = timed(lambda: load_world(path, check_reachable=False), repeats)
    parts = {
        "read_and_check_file_s": read,
        "reachability_s": timed(lambda: check_reachable(world), repeats)[0],
        "physics_s": timed(lambda: Physics(world), repeats)[0],
        "lidar_s": timed(lambda: Lidar(world), repeats)[0],
    }
    return {"load_s": total, "parts": parts}


def measure_steps(path: Path, steps: int, repeats: int, seed: int) -> dict:
    """Single-env steps/s on ``path``, laser only, uniform random actions; and the scan alone on the walk's
    poses (us per scan, one call per pose)."""
    env = gym.make(ENV_ID, world=str(path), collision="continue")
    box = env.action_space
    actions = np.random.default_rng(seed).uniform(box.low, box.high, (steps, 2)).astype(np.float32)
    poses: list[np.ndarray] = []
    unwrapped = env.unwrapped

    def walk() -> None:
        poses.clear()
        env.reset(seed=seed)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            poses.append(unwrapped.physics.pose)
            if terminated or truncated:
                env.reset()

    seconds, _ = timed(walk, repeats)
    lidar, rng = unwrapped.lidar, np.random.default_rng(seed)
    scan, _ = timed(lambda: [lidar.scan(p, rng) for p in poses], repeats)
    env.close()
    return {
        "env_steps_per_s": {key: steps / value for key, value in seconds.items()},
        "scan_us": {key: 1e6 * value / steps for key, value in scan.items()},
        "steps": steps,
        "grid_cell_m": float(lidar.grid.geometry[2]),
        "lidar_segments": int(len(lidar.segments)),
        "pymunk_shapes": len(unwrapped.physics.space.shapes),
    }


def judge(row: dict) -> dict:
    """Each target of :data:`TARGETS` against the best run: measured (wall and CPU time), target, met."""
    load, steps = row["load"]["load_s"], row["steps"]["env_steps_per_s"]
    return {
        "load_s": {"measured_best": load["best"], "measured_best_cpu": load["best_cpu"],
                   "target": TARGETS["load_s"], "met": load["best"] <= TARGETS["load_s"]},
        "env_steps_per_s": {"measured_best": steps["best"], "measured_best_cpu": steps["best_cpu"],
                            "target": TARGETS["env_steps_per_s"], "met": steps["best"] >= TARGETS["env_steps_per_s"]},
    }  # fmt: skip


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/map_world_speed.json"))
    p.add_argument("--angle", type=float, nargs="+", default=[20.0], help="rotations of the map [deg]")
    p.add_argument(
        "--shape", type=int, nargs=2, default=list(DEFAULT_SHAPE), help="map cells before rotation"
    )
    p.add_argument("--pad", type=int, default=0, help="cells of unknown space added around the rotated map")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=20_000, help="env steps per timed run")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--load", default="0", help="idle (0), beside one busy process (1) or both")
    args = p.parse_args(argv)
    try:
        conditions = load_conditions(args.load)
    except ValueError as exc:
        p.error(str(exc))
    with locked_out(p, args.out), tempfile.TemporaryDirectory() as tmp:
        gym.make(ENV_ID, world="university_floor", collision="continue").reset(seed=0)  # imports, kernels
        worlds = []
        for k, angle in enumerate(args.angle):
            folder = Path(tmp) / str(k)
            folder.mkdir()
            path, about = make_world(folder, args.seed, tuple(args.shape), angle, args.pad)
            about["runs"] = {}
            for load in conditions:
                with cpu_load(load):
                    row = {"load": measure_load(path, args.repeats),
                           "steps": measure_steps(path, args.steps, args.repeats, args.seed)}  # fmt: skip
                row["targets"] = judge(row)
                about["runs"]["idle" if load == 0 else "load"] = row
                print(f"{angle:g} deg, {about['solids']} solids, {'idle' if load == 0 else 'load'}: load "
                      f"{row['load']['load_s']['best']:.2f} s, {row['steps']['env_steps_per_s']['best']:.0f} "
                      f"steps/s", flush=True)  # fmt: skip
            worlds.append(about)
        result = {
            "benchmark": "map_world_speed",
            "env_id": ENV_ID,
            "seed": args.seed,
            "repeats": args.repeats,
            "machine": {
                "python": platform.python_version(),
                "processor": platform.machine(),
                "cpus": os.cpu_count(),
                "load_average_at_end": _loadavg(),
            },
            "targets": TARGETS,
            "worlds": worlds,
        }
        if args.out is not None:
            atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
            print(f"wrote {args.out}")
        return result


def _loadavg() -> list[float]:
    """The 1, 5 and 15 minute load averages (timings on a shared machine are only as good as these)."""
    return (
        [float(v) for v in Path("/proc/loadavg").read_text().split()[:3]]
        if Path("/proc/loadavg").exists()
        else []
    )


if __name__ == "__main__":
    main()
