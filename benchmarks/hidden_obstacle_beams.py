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

Each obstacle also says what it is made of (``style``: glass with mullions, a bare pane, glass cells, a bottom
rail, a table top, ...; :func:`uncertnav_env.world.generate.heldout.obstacle_style`) and how often the laser
itself returns from it (``laser_sees``: of its hidden beams and of the beams whose laser return lies within the
tolerance of a true end on it, e.g. glass seen head-on, the share of the latter): an obstacle the laser never
sees and that has no opaque part in the scan plane (a bare pane, glass cells) leaves the network no cue but the
geometry around it. Per set, ``styles`` pools the obstacles of each style (beam-weighted).

Three kinds of scans: the validation recordings (Val2F, Val3F), the benchmark's seed-0 mapping run of each
built-in floor (the scans its maps are built from, ``uncertnav-benchmark --world W``), and with ``--heldout``
the seed-0 mapping runs of the generalisation benchmark's held-out worlds
(``benchmarks/heldout_generalisation.py``: all of them, or those named; ``--heldout-only`` leaves the first
two kinds out).

    python benchmarks/hidden_obstacle_beams.py --out benchmarks/results/hidden_obstacle_beams.json
    python benchmarks/hidden_obstacle_beams.py --heldout --heldout-only \\
        --out benchmarks/results/heldout_generalisation/hidden_obstacle_beams.json

Needs ``uncertnav-collect`` first (``data/val2f.npz``, ``data/val3f.npz``) unless ``--heldout-only``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
from _out import locked_out
from loglikelihood import surface_votes  # the sibling benchmark (run from the repository root)

ESTIMATORS = ("laplace", "laplace+")
SETS = {"val2f": "university_floor", "val3f": "office_floor3"}
MAPPING_RUNS = ("university_floor", "office_floor3")


def beam_ends(pose: np.ndarray, distance: np.ndarray, angles: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """End points ``(K, 2)`` [m] of the masked beams at ``distance`` ``(M, N)`` [m] from their poses."""
    scan, beam = np.nonzero(mask)
    heading = pose[scan, 2] + angles[beam]
    return pose[scan, :2] + distance[scan, beam, None] * np.column_stack([np.cos(heading), np.sin(heading)])


def laser_returns(world, scans, tolerance: float) -> dict[int, int]:
    """Per invisible obstacle, the beams whose laser return lies within ``tolerance`` [m] of their true end on
    it (the laser sees it there: glass head-on, an opaque part in the scan plane)."""
    import shapely

    pose, x, y, lidar, robot = scans
    hidden = world.invisible_solids(robot.height, lidar.height)
    if not hidden:
        return {}
    tree = shapely.STRtree([shapely.Polygon(s.polygon) for s in hidden])
    ends = beam_ends(pose, y, lidar.beam_angles, (np.abs(x - y) <= tolerance) & (y < lidar.max_range))
    (_, nearest), dist = tree.query_nearest(shapely.points(ends), return_distance=True, all_matches=False)
    return dict(Counter(hidden[k].obstacle for k in nearest[dist <= 0.05].tolist()))


def beam_obstacles(
    world, pose: np.ndarray, y: np.ndarray, angles: np.ndarray, mask: np.ndarray, robot_height
):
    """Obstacle index and part of the solid nearest to each masked beam's true end point, and that distance [m]."""
    import shapely

    solids = [s for s in world.solids if s.collidable(robot_height)]
    tree = shapely.STRtree([shapely.Polygon(s.polygon) for s in solids])
    ends = beam_ends(pose, y, angles, mask)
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


def touching(world, robot_height: float, lidar_height: float) -> dict[int, list[int]]:
    """The invisible obstacles of ``world`` in groups that touch, transitively (a glass wall of map cells, a
    bare pane and its rails): the lowest obstacle index of each group -> its obstacles."""
    import shapely
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    hidden = world.invisible_solids(robot_height, lidar_height)
    if not hidden:
        return {}
    polygons = [shapely.Polygon(s.polygon) for s in hidden]
    a, b = shapely.STRtree(polygons).query(polygons, predicate="dwithin", distance=1e-6)
    ids = sorted({s.obstacle for s in hidden})
    node = {k: i for i, k in enumerate(ids)}
    edges = [
        (node[hidden[i].obstacle], node[hidden[j].obstacle])
        for i, j in zip(a.tolist(), b.tolist(), strict=True)
    ]
    rows, cols = np.array(edges, dtype=np.int64).reshape(-1, 2).T
    _, label = connected_components(coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(ids),) * 2))
    groups: dict[int, list[int]] = {}
    for k, g in zip(ids, label.tolist(), strict=True):
        groups.setdefault(g, []).append(k)
    return {members[0]: members for members in groups.values()}


GLASS_FIRST = ("bare pane", "glass cells", "glass with mullions", "glass, end mullions")
"""A group of touching obstacles takes the first of these styles among its members (a pane, not its rail), else
its first member's."""


def per_obstacle(
    world, scans, estimators: dict, gap: float, tolerance: float, min_beams: int, group: bool = False
) -> dict:
    """The per-obstacle table of ``scans`` ``(pose (M, 3), x (M, N), y (M, N), lidar, robot)`` in ``world``
    for ``estimators`` (name -> loaded estimator), and its obstacles pooled by style; with ``group``, one row per
    group of touching invisible obstacles (:func:`touching`; ``obstacle`` its lowest index, ``members`` its
    size)."""
    from uncertnav_env.world.generate.heldout import obstacle_style

    pose, x, y, lidar, robot = scans
    hidden = (x - y) > gap
    obstacle, part, dist = beam_obstacles(world, pose, y, lidar.beam_angles, hidden, robot.height)
    returns = Counter(laser_returns(world, scans, tolerance))
    members = {k: [k] for k in np.unique(obstacle).tolist()}
    if group:
        groups = touching(world, robot.height, lidar.height)
        lead = {k: first for first, group_ in groups.items() for k in group_}
        obstacle = np.array([lead.get(k, k) for k in obstacle.tolist()], dtype=np.int64)
        members = {k: groups.get(k, [k]) for k in np.unique(obstacle).tolist()}
        grouped: Counter = Counter()
        for k, n in returns.items():
            grouped[lead.get(k, k)] += n
        returns = grouped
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
        seen = returns.get(int(k), 0)
        styles = [obstacle_style(world, m) for m in members[int(k)]]
        style = next((s for s in GLASS_FIRST if s in styles), styles[0])
        row = {"obstacle": int(k), "members": len(styles), "part": str(parts[np.argmax(counts)]), "style": style,
               "beams": int(sel.sum()), "laser_sees": seen / (seen + int(sel.sum()))}  # fmt: skip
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
        "styles": by_style(rows, list(estimators)),
    }


def by_style(rows: list[dict], names: list[str]) -> dict:
    """The obstacle rows pooled by ``style``: obstacles, beams, and the beam-weighted ``laser_sees``,
    ``<estimator>_pulled_in``, ``_missed`` and ``_vote_mean``."""
    keys = ["laser_sees"] + [f"{n}_{w}" for n in names for w in ("pulled_in", "missed", "vote_mean")]
    out = {}
    for style in sorted({r["style"] for r in rows}):
        group = [r for r in rows if r["style"] == style]
        beams = sum(r["beams"] for r in group)
        out[style] = {"obstacles": len(group), "beams": beams,
                      **{key: sum(r[key] * r["beams"] for r in group) / beams for key in keys}}  # fmt: skip
    return out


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
    from uncertnav_env.world.loader import load_world

    return world_mapping_run(load_world(world_name))


def heldout_mapping_run(name: str, folder: Path):
    """World and scans of the seed-0 mapping run on the generalisation benchmark's held-out world ``name``
    (a converted world's maps are written into ``folder``)."""
    from uncertnav_env.world.generate.heldout import generalisation_worlds

    return world_mapping_run(next(w for w in generalisation_worlds() if w.name == name).make(folder))


def world_mapping_run(world):
    """World and scans of the collision benchmark's seed-0 mapping run on ``world``."""
    from uncertnav_env.collision import BenchmarkConfig
    from uncertnav_env.collision.mapping_run import record_mapping_run
    from uncertnav_env.mapping import GridSpec
    from uncertnav_env.robot import RobotConfig
    from uncertnav_env.sensing.lidar import Lidar, LidarConfig

    config = BenchmarkConfig()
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
    p.add_argument("--heldout", nargs="*", metavar="NAME",
                   help="also the mapping runs of the generalisation benchmark's held-out worlds (all, or those named)")  # fmt: skip
    p.add_argument("--heldout-only", action="store_true", help="only the held-out worlds (no data needed)")
    p.add_argument("--group-touching", action="store_true",
                   help="one row per group of touching invisible obstacles (a wall of glass cells, a pane and its rails)")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/hidden_obstacle_beams.json"))
    args = p.parse_args()
    from uncertnav_env.world.generate.heldout import generalisation_worlds

    heldout = [w.name for w in generalisation_worlds()] if args.heldout == [] else (args.heldout or [])
    unknown = sorted(set(heldout) - {w.name for w in generalisation_worlds()})
    if unknown:
        p.error(f"--heldout {' '.join(unknown)}: no such held-out world (heldout_generalisation.py --list)")
    if args.heldout_only and not heldout:
        p.error("--heldout-only: needs --heldout")
    with locked_out(p, args.out), tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        sources = {} if args.heldout_only else {s: (recording, s, args.data_dir) for s in SETS}
        if not args.heldout_only:
            sources |= {f"mapping_run_{w}": (mapping_run, w) for w in MAPPING_RUNS}
        sources |= {f"mapping_run_{w}": (heldout_mapping_run, w, Path(tmp)) for w in heldout}
        from uncertnav_env.models import load_estimator

        estimators = {name: load_estimator(name, threads=2) for name in ESTIMATORS}
        sets = {}
        for key, (load, *where) in sources.items():
            world, scans = load(*where)
            sets[key] = per_obstacle(
                world, scans, estimators, args.gap, args.tolerance, args.min_beams, args.group_touching
            )
        from uncertnav_env.atomic import atomic_write_text
        from uncertnav_env.models.registry import weights_files
        from uncertnav_env.provenance import provenance

        out = {"benchmark": "hidden_obstacle_beams", "provenance": provenance(weights_files(list(ESTIMATORS))),
               "gap_m": args.gap, "tolerance_m": args.tolerance, "estimators": list(ESTIMATORS),
               "grouped": args.group_touching, "sets": sets,
               "wall_s": time.perf_counter() - t0}  # fmt: skip
        atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    for s, r in sets.items():
        print(f"{s} ({r['world']}): {r['hidden_beams']} hidden beams, {r['matched_within_5cm']:.1%} matched")
        for row in r["obstacles"]:
            print(f"  obstacles[{row['obstacle']}] {row['style']:<20} {row['beams']:>6} beams, laser sees "
                  f"{row['laser_sees']:.0%}  " + _shares(row))  # fmt: skip
        for style, g in r["styles"].items():
            print(f"  all {style:<20} {g['obstacles']:>4} obstacles {g['beams']:>7} beams, laser sees "
                  f"{g['laser_sees']:.0%}  " + _shares(g))  # fmt: skip


def _shares(row: dict) -> str:
    """Each estimator's pulled-in and missed shares and mean vote in ``row``, for the printout."""
    return "  ".join(
        f"{n}: pulled {row[f'{n}_pulled_in']:.0%}, missed {row[f'{n}_missed']:.0%}, vote {row[f'{n}_vote_mean']:+.2f}"
        for n in ESTIMATORS
    )


if __name__ == "__main__":
    main()
