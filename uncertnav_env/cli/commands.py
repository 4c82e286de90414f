"""Command-line entry points: ``uncertnav-benchmark`` (the main job), ``uncertnav-demo``, ``uncertnav-collect``,
``uncertnav-train``. Each is a thin argument parser over the library; ``--help`` lists the options.

Bad input (:data:`USER_ERRORS`: the library's errors name the file, the field and the value) prints
``PROG: error: MESSAGE`` and exits 2, like a bad option; ``--debug`` shows the traceback instead."""

from __future__ import annotations

import argparse
import functools
import re
import sys
from collections.abc import Callable
from pathlib import Path

from uncertnav_env.models.registry import ESTIMATOR_NAMES
from uncertnav_env.outpaths import OutputLock, check_file, check_folder
from uncertnav_env.safe_io import read_bytes, read_json_file, read_text

README_START, README_END = "<!-- results:start -->", "<!-- results:end -->"
DEFAULT_BENCHMARK_OUT = Path("benchmarks/results/collision")
USER_ERRORS = (ValueError, OSError)
"""Exceptions a command reports in one line with exit status 2: malformed or missing files (WorldFileError,
RosMapError, DatasetError, WeightsFileError are ValueErrors), bad values, unreadable or unwritable paths."""


def _reports_user_errors(prog: str) -> Callable[[Callable[[list[str] | None], int]], Callable[..., int]]:
    """Wrap an entry point so that :data:`USER_ERRORS` print ``PROG: error: MESSAGE`` and return 2 (unless
    ``--debug`` is among the arguments: then the exception propagates with its traceback)."""

    def wrap(main: Callable[[list[str] | None], int]) -> Callable[..., int]:
        @functools.wraps(main)
        def run(argv: list[str] | None = None) -> int:
            args = sys.argv[1:] if argv is None else list(argv)
            try:
                return main(args)
            except USER_ERRORS as exc:
                if "--debug" in args:
                    raise
                print(f"{prog}: error: {exc}", file=sys.stderr)
                return 2

        return run

    return wrap


def _add_debug(p: argparse.ArgumentParser) -> None:
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")


def _has_results_block(readme: Path) -> bool:
    text = read_bytes(readme).decode("utf-8", errors="replace")  # a missing file: an error naming it
    return README_START in text and README_END in text


def _check_goal_count(n_goals: int, where: str) -> None:
    if n_goals < 2:
        raise ValueError(
            f"{where} has {n_goals} goal; trips run goal to goal, so the benchmark needs at least 2"
        )


_SIMULATOR_OPTIONS = (
    "--world", "--floors", "--floor-seed", "--methods", "--paper-only", "--viewpoint-rounds", "--viewpoint-faces",
    "--pose-noise", "--tour-speed", "--scan-period", "--weights", "--mc-dropout-passes",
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


def _benchmark_parser() -> argparse.ArgumentParser:
    from uncertnav_env.collision.config import MAX_GENERATED_FLOORS, MAX_MC_DROPOUT_PASSES, METHODS

    p = argparse.ArgumentParser(
        prog="uncertnav-benchmark",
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
    p.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_BENCHMARK_OUT,
        help=f"output folder (default {DEFAULT_BENCHMARK_OUT})",
    )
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
    p.add_argument(
        "--update-readme", type=Path, metavar="README", help="rewrite the results block of this README"
    )
    ext = p.add_argument_group("external maps (no simulator)")
    ext.add_argument("--slam-map", type=Path, help="ROS map_server YAML of the SLAM map")
    ext.add_argument("--uncertainty-map", action="append", default=[], metavar="NAME=YAML",
                     help="an uncertainty map (ROS map_server YAML); repeat for several")  # fmt: skip
    ext.add_argument(
        "--ground-truth", type=Path, help="ROS map YAML whose occupied cells are the invisible obstacles"
    )
    ext.add_argument("--goals", type=Path, help="goals file (YAML: format uncertnav-goals)")
    _add_debug(p)
    return p


@_reports_user_errors("uncertnav-benchmark")
def benchmark_main(argv: list[str] | None = None) -> int:
    from uncertnav_env import collision
    from uncertnav_env.collision.outdir import RESULT_ENTRIES, RESULTS
    from uncertnav_env.world.model import load_goals, load_world

    args = _benchmark_parser().parse_args(argv)
    if args.trips < 1:
        _benchmark_parser().error(f"--trips must be at least 1, got {args.trips}")
    # before the mapping run: a bad --out fails in a second, not after a minute
    check_folder(args.out, RESULT_ENTRIES, RESULTS, default=args.out == DEFAULT_BENCHMARK_OUT)
    if args.update_readme and not _has_results_block(args.update_readme):
        raise ValueError(f"--update-readme {args.update_readme}: no {README_START} ... {README_END} block")
    common = dict(trips=args.trips, seeds=tuple(args.seeds), trip_order=args.trip_order,
                  allow_unreachable=args.allow_unreachable)  # fmt: skip
    external = [args.slam_map, args.ground_truth, args.goals]
    if any(v is not None for v in external) or args.uncertainty_map:
        if any(v is None for v in external):
            _benchmark_parser().error("external maps need --slam-map, --ground-truth and --goals")
        unused = _given(args, _SIMULATOR_OPTIONS)
        if unused:
            raise ValueError(
                f"{', '.join(unused)}: simulator-mode option(s), not used by the external-maps mode "
                "(--slam-map, --uncertainty-map, --ground-truth, --goals); leave them out"
            )
        maps = _uncertainty_maps(args.uncertainty_map)
        config = _benchmark_config(args, **common, drive=False)
        _check_goal_count(len(load_goals(args.goals)), f"--goals {args.goals}")
        rows, paths = collision.run_external_benchmark(
            config, args.slam_map, maps, args.ground_truth, args.goals, args.out
        )
    else:
        procedural_only = _given(args, ("--floors", "--floor-seed"))
        if procedural_only and args.world != collision.PROCEDURAL:
            raise ValueError(f"{', '.join(procedural_only)}: only with --world procedural")
        if args.methods is not None and args.paper_only:
            raise ValueError("--methods and --paper-only: give one of them")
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
        rows, paths = collision.run_benchmark(config, args.out)
    doc = read_json_file(paths["json"])
    table = collision.format_report(rows, doc["meta"], doc["obstacles"], _report_methods(rows))
    print(table)
    for kind, path in paths.items():
        print(f"{kind:>9}: {path}")
    if args.update_readme:
        update_readme(args.update_readme, table, paths)
        print(f"   readme: {args.update_readme} (results block rewritten)")
    for line in collision.no_plan_warnings(rows):
        print(f"uncertnav-benchmark: warning: {line}", file=sys.stderr)
    slam = collision.slam_rows_without_plan(rows)
    if slam and not args.allow_no_plan:
        runs = ", ".join(f"{r['no_plan']} of {r['trips']} ({r['run']})" for r in slam)
        print(f"uncertnav-benchmark: error: trips without a plan on the SLAM map itself: {runs}; their start and "
              "goal have no path on the map every costmap builds on, so the maps cannot be compared on them "
              "(exit 3; --allow-no-plan accepts it)", file=sys.stderr)  # fmt: skip
        return 3
    return 0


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


def _report_methods(rows: list[dict]) -> list:
    """The methods of the table rows, in row order (for the coverage and breakdown tables)."""
    from uncertnav_env.collision import MapMethod

    seen = dict.fromkeys(r["key"] for r in rows)
    return [MapMethod(k, k, k, None) for k in seen]


def update_readme(readme: Path, table: str, paths: dict[str, Path]) -> None:
    """Replace the block between the results markers of ``readme`` with the table and the figures."""
    from uncertnav_env.atomic import atomic_write_text

    text = read_text(readme)
    if README_START not in text or README_END not in text:
        raise SystemExit(f"{readme}: no {README_START} ... {README_END} block to rewrite")
    base = readme.resolve().parent
    meta = read_json_file(paths["json"])["meta"]
    rel = {k: Path(p).resolve().relative_to(base).as_posix() for k, p in paths.items()}
    block = (
        f"{README_START}\n"
        f"_Generated by `uncertnav-benchmark --update-readme README.md` on world `{meta.get('world', '?')}` "
        f"in {meta['wall_time_s']:.0f} s; raw numbers in [{rel['json']}]({rel['json']}) and "
        f"[{rel['csv']}]({rel['csv']})._\n\n{table}\n"
        f"![Fig. 6: maps]({rel['fig_maps']})\n\n![Fig. 7: sample plans]({rel['fig_paths']})\n{README_END}"
    )
    pattern = re.compile(re.escape(README_START) + ".*?" + re.escape(README_END), re.S)
    atomic_write_text(readme, pattern.sub(lambda _: block, text))


@_reports_user_errors("uncertnav-demo")
def demo_main(argv: list[str] | None = None) -> int:
    from uncertnav_env.envs.rollout import demo

    p = argparse.ArgumentParser(
        prog="uncertnav-demo", description="Seeded demo rollout with a rendered picture."
    )
    p.add_argument("--world", default="university_floor")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/demo.png"))
    p.add_argument("--controller", choices=["expert", "reactive"], default="expert",
                   help="expert: plans on the true map; reactive: steers by the lidar alone")  # fmt: skip
    _add_debug(p)
    args = p.parse_args(argv)
    with OutputLock(check_file(args.out, default=args.out == p.get_default("out")), "uncertnav-demo"):
        demo(world=args.world, episodes=args.episodes, seed=args.seed, out_png=args.out,
             controller=args.controller)  # fmt: skip
    return 0


@_reports_user_errors("uncertnav-collect")
def collect_main(argv: list[str] | None = None) -> int:
    from uncertnav_env.estimator_training import collect as data

    p = argparse.ArgumentParser(
        prog="uncertnav-collect", description="Record the training and validation sets."
    )
    p.add_argument("--out", type=Path, default=Path("data"))
    p.add_argument("--seed", type=int, default=0)
    _add_debug(p)
    args = p.parse_args(argv)
    files = {f"{split}.npz" for split in ("train", *data.VALIDATION_FLOORS)}
    check_folder(args.out, files, "datasets", default=args.out == p.get_default("out"))
    with OutputLock(args.out, "uncertnav-collect"):
        data.collect_datasets(args.out, seed=args.seed)
    return 0


@_reports_user_errors("uncertnav-train")
def train_main(argv: list[str] | None = None) -> int:
    from uncertnav_env.estimator_training import fit as training

    p = argparse.ArgumentParser(prog="uncertnav-train", description="Train one network from scratch.")
    p.add_argument("model", choices=ESTIMATOR_NAMES)
    p.add_argument("--data", type=Path, default=Path("data"))
    p.add_argument("--out", type=Path, help="weights file (default: weights/MODEL.pt)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--epochs", type=int)
    p.add_argument("--threads", type=int, help="torch threads (default: the model's setting, 2 = both cores)")
    _add_debug(p)
    args = p.parse_args(argv)
    out = check_file(args.out or Path("weights") / f"{args.model}.pt", default=args.out is None)
    with OutputLock(out, "uncertnav-train"):
        training.train_model(
            args.model, args.data, out, seed=args.seed, epochs=args.epochs or None, threads=args.threads
        )
    print(f"wrote {out}; use it with `uncertnav-benchmark --weights {out.parent}`")
    return 0


@_reports_user_errors("uncertnav-world")
def world_main(argv: list[str] | None = None) -> int:
    from uncertnav_env.world.from_map import from_ros_map
    from uncertnav_env.world.model import save_world

    p = argparse.ArgumentParser(prog="uncertnav-world", description="World files from other sources.")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("from-ros-map", help="a world from a ROS map_server map (simulate your own building)")
    c.add_argument("slam", type=Path, help="map_server YAML of the map the laser sees")
    c.add_argument("--invisible", type=Path, help="map YAML (same grid) of the obstacles the laser misses")
    c.add_argument("--invisible-material", default="glass",
                   help="glass (specular, full height) or an opaque material (a slab at 0.70-0.75 m)")  # fmt: skip
    c.add_argument(
        "--unknown", choices=["solid", "free"], default="solid", help="unknown cells (default solid)"
    )
    c.add_argument("--goals", type=Path, help="goals file (uncertnav-goals YAML); default 8 spread goals")
    c.add_argument("--name", help="world name (default: the map's file name)")
    c.add_argument("--out", type=Path, required=True, help="world file to write (YAML)")
    _add_debug(c)
    args = p.parse_args(argv)
    with OutputLock(check_file(args.out), "uncertnav-world"):
        world = from_ros_map(args.slam, args.invisible, invisible_material=args.invisible_material,
                             unknown=args.unknown, goals=args.goals, name=args.name)  # fmt: skip
        save_world(world, args.out)
    print(f"wrote {args.out}: {len(world.solids)} solids, {len(world.goals)} goals; "
          f"gym.make('UncertNav-v0', world={str(args.out)!r})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(benchmark_main())
