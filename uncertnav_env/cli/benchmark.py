"""``uncertnav-benchmark``: the paper's collision benchmark (the main job), in the simulator or on external ROS
maps; the work is :mod:`uncertnav_env.collision`'s. Bad input exits 2 (:mod:`uncertnav_env.cli.common`), trips
without a plan on the SLAM map itself exit 3."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uncertnav_env.cli.common import add_debug, reports_user_errors
from uncertnav_env.outpaths import check_folder
from uncertnav_env.safe_io import read_json_file

PROG = "uncertnav-benchmark"
DEFAULT_OUT = Path("benchmarks/results/collision")

_SIMULATOR_OPTIONS = (
    "--world", "--floors", "--floor-seed", "--methods", "--paper-only", "--viewpoint-rounds", "--viewpoint-faces",
    "--pose-noise", "--tour-speed", "--scan-period", "--weights", "--mc-dropout-passes", "--jobs",
)  # fmt: skip
"""The benchmark's simulator-mode options: an error in the external-maps mode, which has no use for them.
Their argparse default is None (False for ``--paper-only``), so only the options given count; the defaults
are :class:`~uncertnav_env.collision.BenchmarkConfig`'s."""
_CONFIG_OPTIONS = {
    "world": "--world", "floors": "--floors", "floor_seed": "--floor-seed", "trips": "--trips", "seeds": "--seeds",
    "scan_period": "--scan-period", "tour_speed": "--tour-speed", "pose_noise_xy": "--pose-noise",
    "pose_noise_yaw": "--pose-noise", "weights_dir": "--weights", "mc_dropout_passes": "--mc-dropout-passes",
    "trip_order": "--trip-order", "methods": "--methods",
}  # fmt: skip
"""BenchmarkConfig field -> the option that sets it (a bad value is reported as ``OPTION VALUE: reason``)."""


def parser() -> argparse.ArgumentParser:
    from uncertnav_env.collision.config import MAX_GENERATED_FLOORS, MAX_MC_DROPOUT_PASSES, METHODS

    p = argparse.ArgumentParser(
        prog=PROG,
        description="The paper's collision benchmark (Table II): mapping run, every map type, 400 goal-to-goal "
        "trips on each, scored three ways; writes results.json/.csv, table.md and Figs. 6-7. Exit status: 0 "
        "when the run finished (trips without a plan on a map are that map's result, shown in the table), "
        "2 on bad input, 3 when trips have no plan on the SLAM map itself (see --allow-no-plan).",
    )
    p.add_argument("--world",
                   help="built-in world name, world file, or 'procedural' (--floors generated floors; simulator "
                   "mode; default university_floor)")  # fmt: skip
    p.add_argument("--floors", type=int,
                   help=f"with --world procedural: how many floors (default 10, at most {MAX_GENERATED_FLOORS})")  # fmt: skip
    p.add_argument("--floor-seed", type=int,
                   help="with --world procedural: floor k is generate_office(default_rng([SEED, k])) (default 0)")  # fmt: skip
    methods = "; ".join(f"{key}: {m.description}" for key, m in METHODS.items())
    p.add_argument("--methods", nargs="+", metavar="KEY",
                   help=f"the maps to compare, by key (default: every built-in one whose weights ship; 'slam' is "
                   f"always included): {methods}")  # fmt: skip
    p.add_argument("--viewpoint-rounds", type=int,
                   help="mapping run: rounds of viewpoints planned after the goal tour (default 2; 0: goal tour only)")  # fmt: skip
    p.add_argument("--viewpoint-faces", choices=["invisible", "all"],
                   help="mapping run: plan viewpoints for the faces of the invisible solids (default) or of all")  # fmt: skip
    p.add_argument("--trips", type=int, default=400, help="trips per map (default 400)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0],
                   help="one full run per seed, pooled as independent runs: no seed twice, nor 0 and 1 with "
                   "--trip-order paper (one sequence) (default 0)")  # fmt: skip
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--no-drive", action="store_true", help="skip driving the plans in Pymunk (score c)")
    p.add_argument("--paper-only", action="store_true", help="only the paper's four maps")
    p.add_argument("--pose-noise", type=float, nargs=2, metavar=("XY_M", "YAW_RAD"),
                   help="std of pose noise on the mapping poses [m] [rad], finite and >= 0 (default: known poses)")  # fmt: skip
    p.add_argument("--tour-speed", type=float, help="mapping-run speed [m/s] (default 0.4)")
    p.add_argument("--scan-period", type=float, help="mapping-run scan period [s] (default 0.1)")
    p.add_argument("--trip-order", choices=["uniform", "paper"], default="uniform",
                   help="goal sequence: uniform (default) or paper (the authors' glibc srand(seed) sequence)")  # fmt: skip
    p.add_argument("--allow-unreachable", action="store_true",
                   help="exclude goals the robot cannot reach (with a warning) instead of failing")  # fmt: skip
    p.add_argument("--allow-no-plan", action="store_true",
                   help="exit 0 even when trips have no plan on the SLAM map itself (default: exit 3; trips "
                   "without a plan on the other maps are their result and never change the exit status)")  # fmt: skip
    p.add_argument(
        "--weights", type=Path, help="folder of retrained weights files (default: the shipped ones)"
    )
    p.add_argument("--mc-dropout-passes", type=int, metavar="N",
                   help=f"stochastic passes per scan of the MC Dropout map (default 50, the paper's; 2 to "
                   f"{MAX_MC_DROPOUT_PASSES})")  # fmt: skip
    p.add_argument("--jobs", metavar="N",
                   help="worker processes for the maps, plans and scores: an integer >= 1 (1: all in one "
                   "process) or 'auto', one per available core (default auto); the results are the same "
                   "for every N")  # fmt: skip
    p.add_argument("--update-results", type=Path, metavar="PATH",
                   help="also rewrite the results block (<!-- results:start --> ... <!-- results:end -->) of "
                   "this Markdown file, e.g. docs/results.md (default: none)")  # fmt: skip
    ext = p.add_argument_group("external maps (no simulator)")
    ext.add_argument("--slam-map", type=Path, help="ROS map_server YAML of the SLAM map")
    ext.add_argument("--uncertainty-map", action="append", default=[], metavar="NAME=YAML",
                     help="an uncertainty map (ROS map_server YAML); repeat for several")  # fmt: skip
    ext.add_argument(
        "--ground-truth", type=Path, help="ROS map YAML whose occupied cells are the invisible obstacles"
    )
    ext.add_argument("--goals", type=Path, help="goals file (YAML: format uncertnav-goals)")
    add_debug(p)
    return p


@reports_user_errors(PROG)
def main(argv: list[str] | None = None) -> int:
    from uncertnav_env.collision.pool import WorkerError, keep_freed_memory

    args = parser().parse_args(argv)
    keep_freed_memory()  # this process builds the maps with --jobs 1
    try:
        return _main(args)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted (a run that did not finish leaves {args.out} as it was)", file=sys.stderr)
        return 130
    except WorkerError as exc:  # a worker process died: not bad input (exit 2), a failure
        if args.debug:
            raise
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1


def _main(args: argparse.Namespace) -> int:
    from uncertnav_env import collision
    from uncertnav_env.collision.outdir import RESULT_ENTRIES, RESULTS
    from uncertnav_env.collision.report import (
        RESULTS_END,
        RESULTS_START,
        has_results_block,
        report_methods,
        rewrite_results_block,
    )

    if args.trips < 1:
        parser().error(f"--trips must be at least 1, got {args.trips}")
    # before the mapping run: a bad --out or --update-results fails in a second, not after a minute
    check_folder(args.out, RESULT_ENTRIES, RESULTS, default=args.out == DEFAULT_OUT)
    if args.update_results and not has_results_block(args.update_results):
        raise ValueError(
            f"--update-results {args.update_results}: no {RESULTS_START} ... {RESULTS_END} block"
        )
    common = dict(trips=args.trips, seeds=tuple(args.seeds), trip_order=args.trip_order,
                  allow_unreachable=args.allow_unreachable)  # fmt: skip
    if any(v is not None for v in (args.slam_map, args.ground_truth, args.goals)) or args.uncertainty_map:
        rows, paths = _external_run(args, common)
    else:
        rows, paths = _simulator_run(args, common)
    doc = read_json_file(paths["json"])
    table = collision.format_report(rows, doc["meta"], doc["obstacles"], report_methods(rows))
    print(table)
    for kind, path in paths.items():
        print(f"{kind:>9}: {path}")
    if args.update_results:
        command = f"{PROG} --update-results {args.update_results}"
        rewrite_results_block(args.update_results, table, paths, command)
        print(f" markdown: {args.update_results} (results block rewritten)")
    for line in collision.no_plan_warnings(rows):
        print(f"{PROG}: warning: {line}", file=sys.stderr)
    slam = collision.slam_rows_without_plan(rows)
    if slam and not args.allow_no_plan:
        runs = ", ".join(f"{r['no_plan']} of {r['trips']} ({r['run']})" for r in slam)
        print(f"{PROG}: error: trips without a plan on the SLAM map itself: {runs}; their start and "
              "goal have no path on the map every costmap builds on, so the maps cannot be compared on them "
              "(exit 3; --allow-no-plan accepts it)", file=sys.stderr)  # fmt: skip
        return 3
    return 0


def _external_run(args: argparse.Namespace, common: dict) -> tuple[list[dict], dict[str, Path]]:
    """The external-maps mode (``--slam-map``, ``--uncertainty-map``, ``--ground-truth``, ``--goals``)."""
    from uncertnav_env import collision
    from uncertnav_env.world.fileformat import load_goals

    if any(v is None for v in (args.slam_map, args.ground_truth, args.goals)):
        parser().error("external maps need --slam-map, --ground-truth and --goals")
    unused = _given(args, _SIMULATOR_OPTIONS)
    if unused:
        raise ValueError(
            f"{', '.join(unused)}: simulator-mode option(s), not used by the external-maps mode "
            "(--slam-map, --uncertainty-map, --ground-truth, --goals); leave them out"
        )
    maps = _uncertainty_maps(args.uncertainty_map)
    config = _benchmark_config(args, **common, drive=False)
    _check_goal_count(len(load_goals(args.goals)), f"--goals {args.goals}")
    return collision.run_external_benchmark(
        config, args.slam_map, maps, args.ground_truth, args.goals, args.out
    )


def _simulator_run(args: argparse.Namespace, common: dict) -> tuple[list[dict], dict[str, Path]]:
    """The simulator mode: a mapping run in ``--world`` (or ``--floors`` generated floors), then the trips."""
    from uncertnav_env import collision
    from uncertnav_env.collision.pool import parse_jobs
    from uncertnav_env.threads import AUTO
    from uncertnav_env.world.loader import load_world

    procedural_only = _given(args, ("--floors", "--floor-seed"))
    if procedural_only and args.world != collision.PROCEDURAL:
        raise ValueError(f"{', '.join(procedural_only)}: only with --world procedural")
    if args.methods is not None and args.paper_only:
        raise ValueError("--methods and --paper-only: give one of them")
    if args.viewpoint_rounds is not None and args.viewpoint_rounds < 0:
        raise ValueError(f"--viewpoint-rounds {args.viewpoint_rounds}: must be an integer >= 0")
    try:
        jobs = parse_jobs(AUTO if args.jobs is None else args.jobs)
    except ValueError:
        raise ValueError(f"--jobs {args.jobs}: must be an integer >= 1 or {AUTO!r}") from None
    viewpoints = {"rounds": args.viewpoint_rounds, "faces": args.viewpoint_faces}
    noise = args.pose_noise or (None, None)
    config = _benchmark_config(
        args,
        **common,
        world=args.world,
        floors=args.floors,
        floor_seed=args.floor_seed,
        drive=not args.no_drive,
        methods=_methods(args.methods, args.paper_only),
        viewpoints=collision.ViewpointConfig(**{k: v for k, v in viewpoints.items() if v is not None}),
        pose_noise_xy=noise[0],
        pose_noise_yaw=noise[1],
        tour_speed=args.tour_speed,
        scan_period=args.scan_period,
        weights_dir=None if args.weights is None else str(args.weights),
        mc_dropout_passes=args.mc_dropout_passes,
    )
    if config.world != collision.PROCEDURAL:  # the benchmark checks reachability itself
        world = load_world(config.world, check_reachable=False)
        _check_goal_count(len(world.goals), f"--world {config.world} ({world.source})")
    return collision.run_benchmark(config, args.out, jobs)


def _check_goal_count(n_goals: int, where: str) -> None:
    if n_goals < 2:
        raise ValueError(
            f"{where} has {n_goals} goal; trips run goal to goal, so the benchmark needs at least 2"
        )


def _dest(option: str) -> str:
    return option.removeprefix("--").replace("-", "_")


def _given(args: argparse.Namespace, options: tuple[str, ...]) -> list[str]:
    """The ``options`` the command line gave (those whose value is not the None / False default)."""
    return [o for o in options if getattr(args, _dest(o)) not in (None, False)]


def _shown(value) -> str:
    """An option's value as typed: ``nan 0`` for ``--pose-noise nan 0``."""
    if isinstance(value, list | tuple):
        return " ".join(map(_shown, value))
    return f"{value:g}" if isinstance(value, float) else str(value)


def _benchmark_config(args: argparse.Namespace, **fields):
    """``BenchmarkConfig(**fields)`` (None values left to its defaults) with its weights checked; a bad value
    is a ValueError ``OPTION VALUE: reason`` naming the option that gave it."""
    from uncertnav_env import collision

    try:
        config = collision.BenchmarkConfig(**{k: v for k, v in fields.items() if v is not None})
        collision.check_weights(config.methods, config.weights_dir)
    except collision.BenchmarkConfigError as exc:
        option = _CONFIG_OPTIONS.get(exc.field.partition("[")[0])
        if option is None or getattr(args, _dest(option), None) is None:
            raise
        raise ValueError(f"{option} {_shown(getattr(args, _dest(option)))}: {exc.reason}") from None
    return config


def _uncertainty_maps(items: list[str]) -> dict[str, Path]:
    """``--uncertainty-map NAME=YAML ...`` -> {NAME: YAML}; a malformed item or a name given twice is an error."""
    maps: dict[str, Path] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise ValueError(f"--uncertainty-map {item}: expected NAME=YAML")
        if name in maps:
            raise ValueError(f"--uncertainty-map {item}: {name!r} given twice (first {name}={maps[name]})")
        maps[name] = Path(path)
    return maps


def _methods(keys: list[str] | None, paper_only: bool) -> tuple:
    """The map methods of ``--methods KEY ...`` (keys of the registry :data:`~uncertnav_env.collision.METHODS`;
    by default every built-in one whose weights ship, the paper's with ``--paper-only``); 'slam' is always
    included, first. An unknown key is an error that lists the known ones."""
    from uncertnav_env import collision

    known = collision.METHODS
    if keys is None:
        return collision.PAPER_METHODS if paper_only else collision.ALL_METHODS
    bad = [k for k in keys if k not in known]
    if bad:
        raise ValueError(f"--methods: unknown {', '.join(map(repr, bad))}; known: {', '.join(known)}")
    return tuple(known[k] for k in dict.fromkeys(["slam", *keys]))


if __name__ == "__main__":
    sys.exit(main())
