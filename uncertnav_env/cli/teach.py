"""``uncertnav-teach`` (also ``python -m uncertnav_env.cli.teach``): the teaching window, the scripted lesson,
its video, or (``--policy NAME``) a pretrained policy driving. The window is :class:`uncertnav_env.teaching.app.App`,
the lesson :mod:`uncertnav_env.teaching.lesson`, the policy's mode :mod:`uncertnav_env.teaching.autopilot`.
"""

from __future__ import annotations

import argparse
import sys
import time
from contextlib import nullcontext
from pathlib import Path

from uncertnav_env.models.registry import UNCERTAINTY_ESTIMATORS
from uncertnav_env.outpaths import OutputLock, OutputPathError, check_file
from uncertnav_env.teaching.keys import help_text

PROG = "uncertnav-teach"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description=(
            "Teaching window: drive the robot, watch what a single-height lidar misses (glass, table tops), "
            "what network H hallucinates, how far U trusts it, and how the uncertainty map keeps the planner "
            "away. With --lesson, a scripted, captioned lesson plays instead."
        ),
        epilog=help_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--world", default=None, help="built-in world or world file (default teaching_room)")
    p.add_argument("--uncertainty", choices=UNCERTAINTY_ESTIMATORS,
                   help="network giving y-hat and u-hat (default laplace; with --policy: the policy's)")  # fmt: skip
    p.add_argument("--lesson", choices=["glass"], help="play a scripted lesson (teaching_room)")
    p.add_argument("--policy", metavar="NAME",
                   help="a pretrained policy drives (uncertnav_env.policies; folders of $UNCERTNAV_POLICIES first) "
                   "through seeded tasks of its env, in its world unless --world: task i resets with --seed + i")  # fmt: skip
    p.add_argument("--record", type=Path, metavar="OUT.gif|OUT.mp4",
                   help="write a video (one frame per simulation step)")  # fmt: skip
    p.add_argument("--headless", action="store_true",
                   help="no window: play the lesson as fast as possible into --record")  # fmt: skip
    p.add_argument("--width", type=int, default=1280, help="window width [px] (default 1280; >= 800)")
    p.add_argument("--fps", type=float, default=30.0, help="window frames per second (default 30)")
    p.add_argument("--speed", type=float, default=1.0, help="simulation speed, x real time (default 1)")
    p.add_argument("--screenshot-dir", type=Path, default=Path("."), help="folder of the screenshots (key c)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-seconds", type=float, help="close the window after this many seconds")
    return p


def main(argv: list[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if args.headless and (args.lesson is None or args.record is None):
        p.error("--headless plays a lesson into a video: give --lesson and --record")
    if args.record is not None and args.record.suffix.lower() not in (".gif", ".mp4"):
        p.error(f"--record: the video file must end in .gif or .mp4, got {args.record}")
    if args.width < 800:
        p.error(f"--width must be >= 800, got {args.width}")
    if not (args.fps > 0 and args.speed > 0):
        p.error("--fps and --speed must be > 0")
    if args.policy is not None:
        for option, given in (("--lesson", args.lesson), ("--uncertainty", args.uncertainty)):
            if given is not None:
                p.error(f"{option} {given}: conflicts with --policy {args.policy} (it drives its own env)")
    if args.lesson is not None:
        from uncertnav_env.teaching import lesson

        if args.world not in (None, lesson.WORLD):
            p.error(f"--lesson {args.lesson} plays in {lesson.WORLD}, not {args.world}")
    if not args.screenshot_dir.is_dir():
        p.error(f"--screenshot-dir {args.screenshot_dir}: no such folder")
    lock = nullcontext()
    try:  # the video appears whole under its name at the end (a temporary name beside it until then)
        if args.record is not None:
            lock = OutputLock(check_file(args.record, "--record"), PROG, "--record")
        with lock:
            return _play(args)
    except (OutputPathError, ValueError) as exc:  # ValueError: a policy that cannot be loaded or shown
        p.error(str(exc))


def _play(args: argparse.Namespace) -> int:
    """The window (or with ``--headless`` the lesson's video) of checked command-line arguments."""
    from uncertnav_env.teaching import lesson
    from uncertnav_env.teaching.app import App
    from uncertnav_env.teaching.session import TeachConfig, TeachSession

    uncertainty = args.uncertainty or "laplace"
    if args.headless:
        t = time.perf_counter()
        frames = lesson.record_lesson(args.record, uncertainty=uncertainty, width=args.width, seed=args.seed)
        print(f"wrote {args.record}: {frames} frames in {time.perf_counter() - t:.1f} s")
        return 0
    policy = None
    if args.policy is not None:
        from uncertnav_env.policies import load

        policy = load(args.policy)
    world = args.world if policy is not None else args.world or "teaching_room"
    config = TeachConfig(world=world, uncertainty=uncertainty, width=args.width, seed=args.seed)
    session = TeachSession(config, policy)
    script = None
    if args.lesson is not None:
        script = lesson.play(session, lesson.GLASS, fps=10.0 * args.speed)
    app = App(session, args.fps, args.speed, args.screenshot_dir, args.record, script)
    code = app.run(args.max_seconds)
    if args.record is not None:
        print(f"wrote {args.record}: {app.recorded} frames" if app.recorded else "no frames: no video")
    return code


if __name__ == "__main__":
    sys.exit(main())
