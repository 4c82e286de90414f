"""Which invisible obstacles a distance network pulls the laser in front of, obstacle by obstacle (beyond the paper).

For every beam of the validation recordings whose true distance y lies more than ``--gap`` in front of the laser
return x (the laser passes what stops the robot: a pane, a table top, a shelf board), the beam's true end point
``pose + y (cos, sin)`` is matched to the nearest collidable solid of the recorded world. Per obstacle it then
reports how many such beams there are and, for each estimator, the share it pulls in at all (``x - y_hat > gap``)
and the share it misses: ``y_hat > y + tolerance``, the beam's estimate runs through the obstacle and votes
for free space there, and the mean of Algorithm 1's vote on the cell half a map cell behind the true surface
(log-odds per beam before alpha, ``loglikelihood.invisible_evidence``, with the estimator's u-hat): an obstacle
whose mean vote is negative is one the map is unlikely to make lethal (docs/design.md section 4). The vote
is broken down by what the estimate does on the beam: it stops ``short`` of the surface (more than the
tolerance in front), ``hit`` (within the tolerance), a ``miss`` the scale covers (beyond the tolerance, the
cell less than 4 u-hat in front of it) and a ``far_miss`` (the free clamp); per class its share of the beams
and its mean vote.

Two kinds of scans: the validation recordings (Val2F, Val3F), and the benchmark's seed-0 mapping run of each
built-in floor (the scans its maps are built from, ``uncertnav-benchmark --world W``).

    python benchmarks/hidden_obstacle_beams.py --out benchmarks/results/hidden_obstacle_beams.json

Needs ``uncertnav-collect`` first (``data/val2f.npz``, ``data/val3f.npz``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from _out import locked_out
from loglikelihood import surface_votes  # the sibling benchmark (run from the repository root)

ESTIMATORS = ("laplace", "laplace+")
SETS = {"val2f": "university_floor", "val3f": "office_floor3"}
MAPPING_RUNS = ("university_floor", "office_floor3")


def beam_obstacles(
    world, pose: np.ndarray, y: np.ndarray, angles: np.ndarray, mask: np.ndarray, robot_height
):
    """Obstacle index and part of the solid nearest to each masked beam's true end point, and that distance [m]."""
    import shapely

    solids = [s for s in world.solids if s.collidable(robot_height)]
    tree = shapely.STRtree([shapely.Polygon(s.polygon) for s in solids])
    scan, beam = np.nonzero(mask)
    heading = pose[scan, 2] + angles[beam]
    ends = pose[scan, :2] + y[scan, beam, None] * np.column_stack([np.cos(heading), np.sin(heading)])
    (_, nearest), dist = tree.query_nearest(shapely.points(ends), return_distance=True, all_matches=False)
    obstacle = np.array([solids[k].obstacle for k in nearest])
    part = np.array([f"{solids[k].material} {solids[k].part}" for k in nearest])
    return obstacle, part, dist


def vote_breakdown(
    spline: str, y_hat: np.ndarray, u_hat: np.ndarray, y: np.ndarray, tolerance: float
) -> dict:
    """Mean surface vote (:func:`loglikelihood.surface_votes`) and, per outcome (``short``, ``hit``, ``miss``,
    ``far_miss``), ``[share of the beams, mean vote]``."""
    t, vote, support = surface_votes(spline, y_hat, u_hat, y)
    err = y_hat - y
    classes = {
        "short": err < -tolerance,
        "hit": np.abs(err) <= tolerance,
        "miss": (err > tolerance) & (t > -support),
        "far_miss": (err > tolerance) & (t <= -support),
    }
    out = {"vote_mean": float(vote.mean())}
    for name, sel in classes.items():
        out[name] = [float(sel.mean()), float(vote[sel].mean()) if sel.any() else None]
    return out


def per_obstacle(world, scans, estimators: dict, gap: float, tolerance: float, min_beams: int) -> dict:
    """The per-obstacle table of ``scans`` ``(pose (M, 3), x (M, N), y (M, N), lidar, robot)`` in ``world``
    for ``estimators`` (name -> loaded estimator)."""
    pose, x, y, lidar, robot = scans
    hidden = (x - y) > gap
    obstacle, part, dist = beam_obstacles(world, pose, y, lidar.beam_angles, hidden, robot.height)
    y_hidden, x_hidden = y[hidden], x[hidden]
    shares = {}
    for name, est in estimators.items():
        y_hat, u_hat = (a[hidden] for a in est.predict(x))
        shares[name] = (
            (x_hidden - y_hat) > gap,
            y_hat > y_hidden + tolerance,
            (y_hat, u_hat, est.distribution),
        )
    rows = []
    for k in np.unique(obstacle):
        sel = obstacle == k
        if sel.sum() < min_beams:
            continue
        parts, counts = np.unique(part[sel], return_counts=True)
        row = {"obstacle": int(k), "part": str(parts[np.argmax(counts)]), "beams": int(sel.sum())}
        for name, (pulled, missed, (y_hat, u_hat, spline)) in shares.items():
            row[f"{name}_pulled_in"] = float(pulled[sel].mean())
            row[f"{name}_missed"] = float(missed[sel].mean())
            votes = vote_breakdown(spline, y_hat[sel], u_hat[sel], y_hidden[sel], tolerance)
            row[f"{name}_vote_mean"] = votes.pop("vote_mean")
            row[f"{name}_votes"] = votes
        rows.append(row)
    rows.sort(key=lambda r: r["laplace+_vote_mean"])
    return {
        "world": world.name,
        "scans": len(pose),
        "hidden_beams": int(hidden.sum()),
        "matched_within_5cm": float((dist <= 0.05).mean()),
        "obstacles": rows,
    }


def recording(set_name: str, data_dir: Path):
    """World and scans of a validation recording."""
    from uncertnav_env.estimator_training.collect import load_dataset
    from uncertnav_env.robot import RobotConfig
    from uncertnav_env.sensing.lidar import LidarConfig
    from uncertnav_env.world.loader import load_world

    data = load_dataset(data_dir / f"{set_name}.npz")
    meta = data.metadata
    scans = (data.pose, data.x, data.y, LidarConfig(**meta["lidar"]), RobotConfig(**meta["robot"]))
    return load_world(SETS[set_name]), scans


def mapping_run(world_name: str):
    """World and scans of the collision benchmark's seed-0 mapping run on a built-in floor."""
    from uncertnav_env.collision import BenchmarkConfig
    from uncertnav_env.collision.mapping_run import record_mapping_run
    from uncertnav_env.mapping import GridSpec
    from uncertnav_env.robot import RobotConfig
    from uncertnav_env.sensing.lidar import Lidar, LidarConfig
    from uncertnav_env.world.loader import load_world

    config, world = BenchmarkConfig(), load_world(world_name)
    robot = RobotConfig(radius=config.costmap.robot_radius)
    lidar = Lidar(world, LidarConfig(), robot_height=robot.height)
    grid = GridSpec.around(world.bounds, config.resolution, margin=1.0)
    run = record_mapping_run(world, lidar, robot, grid, config, np.random.default_rng(0))
    return world, (run.poses, run.x, run.y, lidar.config, robot)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data-dir", type=Path, default=Path("data"))
    p.add_argument("--gap", type=float, default=0.3, help="x - y [m] above which a beam passes an obstacle")
    p.add_argument("--tolerance", type=float, default=0.1, help="y_hat - y [m] above which a beam misses")
    p.add_argument("--min-beams", type=int, default=50, help="obstacles with fewer hidden beams are left out")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/hidden_obstacle_beams.json"))
    args = p.parse_args()
    with locked_out(p, args.out):
        t0 = time.perf_counter()
        sources = {s: (recording, s, args.data_dir) for s in SETS}
        sources |= {f"mapping_run_{w}": (mapping_run, w) for w in MAPPING_RUNS}
        from uncertnav_env.models import load_estimator

        estimators = {name: load_estimator(name, threads=2) for name in ESTIMATORS}
        sets = {}
        for key, (load, *where) in sources.items():
            world, scans = load(*where)
            sets[key] = per_obstacle(world, scans, estimators, args.gap, args.tolerance, args.min_beams)
        from uncertnav_env.atomic import atomic_write_text

        out = {"benchmark": "hidden_obstacle_beams", "gap_m": args.gap, "tolerance_m": args.tolerance,
               "estimators": list(ESTIMATORS), "sets": sets, "wall_s": time.perf_counter() - t0}  # fmt: skip
        atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
        for s, r in sets.items():
            print(
                f"{s} ({r['world']}): {r['hidden_beams']} hidden beams, {r['matched_within_5cm']:.1%} matched"
            )
            for row in r["obstacles"]:
                print(f"  obstacles[{row['obstacle']}] {row['part']:<14} {row['beams']:>6} beams  "
                      + "  ".join(f"{n}: pulled {row[f'{n}_pulled_in']:.0%}, missed {row[f'{n}_missed']:.0%}, vote {row[f'{n}_vote_mean']:+.2f}"
                                  for n in ESTIMATORS))  # fmt: skip


if __name__ == "__main__":
    main()
