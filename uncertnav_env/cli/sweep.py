"""``uncertnav-sweep``: the collision benchmark over the cells of a sweep file, serially or one Ray task per cell
(``--ray``). The argument parser and ``main``; the work is in :mod:`uncertnav_env.sweep`.

Bad input (a malformed sweep file, a bad option value, an unreachable ``--ray`` address, an unusable ``--out``)
prints ``uncertnav-sweep: error: MESSAGE`` and exits 2 before any cell runs; ``--debug`` shows the traceback."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uncertnav_env.cluster import check_ray
from uncertnav_env.outpaths import OutputLock, check_folder
from uncertnav_env.sweep.executors import RayExecutor, SerialExecutor
from uncertnav_env.sweep.pool import format_pooled
from uncertnav_env.sweep.run import SWEEP_ENTRIES, SWEEP_FILES, run_locked
from uncertnav_env.sweep.spec import load_sweep
from uncertnav_env.sweep.worker import RESULT_FILES

DEFAULT_OUT = Path("benchmarks/results/sweep")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uncertnav-sweep",
        description="The collision benchmark over worlds x seeds x weights x pose noise (a sweep file), serially "
        "in this process or one Ray task per cell; pooled table with Wilson 95%% intervals, per-cell JSON, "
        "finished cells skipped on a rerun.",
    )
    p.add_argument("sweep", type=Path, help="sweep file (YAML; format in uncertnav_env/sweep/spec.py)")
    p.add_argument(
        "--ray",
        metavar="auto|local|ADDRESS",
        help="run each cell as a Ray task: local (start a local Ray), auto (the running cluster), HOST:PORT or "
        "ray://HOST:PORT; without it the cells run serially in this process",
    )
    p.add_argument("--num-cpus", type=int, help="CPUs of a --ray local instance (default: all)")
    p.add_argument("--out", type=Path, help=f"result folder (default: {DEFAULT_OUT}/<sweep file stem>)")
    p.add_argument("--trips", type=int, help="trips per map and cell (overrides the sweep file)")
    p.add_argument(
        "--results-only",
        action="store_true",
        help=f"keep only each cell's {', '.join(RESULT_FILES)} (no figures, no maps): kilobytes per cell "
        "through the driver instead of megabytes",
    )
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    return p


def main(argv: list[str] | None = None) -> int:
    """``uncertnav-sweep``: exit 0 when every cell finished, 1 when some failed twice, 2 on bad input."""
    args_list = sys.argv[1:] if argv is None else list(argv)
    args = _parser().parse_args(args_list)
    try:
        return _main(args)
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"uncertnav-sweep: error: {exc}", file=sys.stderr)
        return 2


def _main(args: argparse.Namespace) -> int:
    if args.trips is not None and args.trips < 1:
        raise ValueError(f"--trips must be at least 1, got {args.trips}")
    if args.num_cpus is not None and args.num_cpus < 1:
        raise ValueError(f"--num-cpus must be at least 1, got {args.num_cpus}")
    if args.num_cpus is not None and args.ray != "local":
        raise ValueError("--num-cpus applies to --ray local only")
    out = args.out or DEFAULT_OUT / args.sweep.stem
    check_folder(out, SWEEP_ENTRIES, SWEEP_FILES, default=args.out is None)
    if args.ray is not None:
        check_ray(args.ray)
    with OutputLock(out, "uncertnav-sweep"):  # before load_sweep writes the generated worlds into OUT/worlds
        sweep = load_sweep(args.sweep, generated_dir=out / "worlds", trips=args.trips)
        if args.ray is not None:
            executor = RayExecutor(args.ray, args.num_cpus, results_only=args.results_only)
        else:
            executor = SerialExecutor(results_only=args.results_only)
        result = run_locked(sweep, out, executor)
    print(format_pooled(result.pooled, result.failed))
    for kind, path in result.paths.items():
        print(f"{kind:>6}: {path}")
    print(f" cells: {out / 'cells'}")
    if result.failed:
        print(
            f"uncertnav-sweep: {len(result.failed)} cell(s) failed twice: {', '.join(result.failed)}",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
