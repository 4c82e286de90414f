"""``uncertnav-teach``: the teaching window (pygame), the headless lesson, video recording.

The window shows :meth:`TeachSession.frame` at ``--fps`` frames/s and steps the simulation in real time
(``--speed`` times faster if asked), 10 steps/s by default; keys and clicks go to the session
(:mod:`uncertnav_env.teaching.keys` lists them all). ``--record`` writes one video frame per simulation step.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from contextlib import nullcontext
from pathlib import Path

from uncertnav_env.models.registry import UNCERTAINTY_ESTIMATORS
from uncertnav_env.outpaths import OutputLock, OutputPathError, check_file
from uncertnav_env.render.renderer import import_pygame, to_surface
from uncertnav_env.teaching.keys import COMMAND_OF, help_text
from uncertnav_env.teaching.session import TeachConfig, TeachSession

MAX_STEPS_PER_FRAME = 3
"""Most simulation steps one window frame catches up (a slow frame does not make the robot jump)."""


class App:
    """The pygame window of a :class:`TeachSession` (optionally playing a lesson)."""

    def __init__(
        self,
        session: TeachSession,
        fps: float = 30.0,
        speed: float = 1.0,
        screenshot_dir: str | os.PathLike[str] = ".",
        record: str | os.PathLike[str] | None = None,
        lesson=None,
    ):
        self.session = session
        self.fps, self.speed = float(fps), float(speed)
        self.screenshot_dir = Path(screenshot_dir)
        self.lesson = lesson
        self.recorder = None
        self.recorded = 0
        """Frames of the video once it is written (:meth:`close`)."""
        self.pg = import_pygame("uncertnav-teach", extra="teach")  # before the video's temporary file
        if record is not None:
            from uncertnav_env.render.video import VideoWriter

            self.recorder = VideoWriter(record, fps=min(self.fps, self.speed / session.base.dt))
        self.screen = None
        self.shots = 0
        self._shots_pending = 0
        self.running = False

    def open(self) -> None:
        pg = self.pg
        pg.display.init()
        lay = self.session.layout
        pg.display.set_caption(f"uncertnav-teach: {self.session.world.name} (h: help)")
        self.screen = pg.display.set_mode((lay.width, lay.height))
        pg.key.set_repeat(300, 80)

    def close(self) -> None:
        if self.recorder is not None:
            self.recorded = self.recorder.frames
            self.recorder.close()
            self.recorder = None
        if self.screen is not None:
            self.pg.display.quit()
            self.pg.quit()
            self.screen = None

    def screenshot(self) -> Path:
        """Save what the window shows now as a PNG."""
        self.shots += 1
        self.screenshot_dir.mkdir(parents=True, exist_ok=True)
        path = self.screenshot_dir / f"uncertnav-teach-{self.shots:04d}.png"
        tmp = path.with_name(path.stem + ".tmp.png")
        self.pg.image.save(self.screen, str(tmp))
        os.replace(tmp, path)  # whoever waits for the file sees it whole
        return path

    def handle_events(self) -> None:
        pg = self.pg
        for event in pg.event.get():
            if event.type == pg.QUIT:
                self.running = False
            elif event.type == pg.KEYDOWN:
                command = COMMAND_OF.get(pg.key.name(event.key))
                if command == "quit":
                    self.running = False
                elif command == "screenshot":
                    self._shots_pending += 1  # taken once this frame is drawn: it shows every earlier key
                elif command is not None and (self.lesson is None or command not in _TELEOP):
                    self.session.handle(command)
            elif event.type == pg.MOUSEBUTTONDOWN and self.lesson is None:
                self.session.click(event.pos[0], event.pos[1], event.button)

    def tick(self) -> bool:
        """One simulation step (the lesson's or the session's); False when the lesson is over."""
        if self.lesson is not None:
            return next(self.lesson, None) is not None
        self.session.step()
        return True

    def run(self, max_seconds: float | None = None) -> int:
        """The window loop, until Esc, q, the close button, the end of a lesson or ``max_seconds``."""
        self.open()
        pg, session = self.pg, self.session
        clock = pg.time.Clock()
        dt = session.base.dt / self.speed
        start = last = time.perf_counter()
        debt = 0.0
        self.running = True
        try:
            while self.running:
                self.handle_events()
                now = time.perf_counter()
                debt = min(debt + (now - last), MAX_STEPS_PER_FRAME * dt)
                last = now
                stepped = False
                while not session.paused and debt >= dt and self.running:
                    debt -= dt
                    stepped = True
                    if not self.tick():
                        self.running = False
                if session.paused:
                    debt = 0.0
                frame = session.frame(clock.get_fps())
                self.screen.blit(to_surface(pg, frame), (0, 0))
                pg.display.flip()
                for _ in range(self._shots_pending):
                    session.say(f"screenshot: {self.screenshot()}")
                self._shots_pending = 0
                if stepped and self.recorder is not None:
                    self.recorder.append(frame)
                if max_seconds is not None and now - start > max_seconds:
                    self.running = False
                clock.tick(self.fps)
        finally:
            self.close()
        return 0


_TELEOP = {"forward", "backward", "left", "right", "stop", "next_goal", "reset", "single_step"}
"""Commands a lesson does not take (it drives the robot itself); layers, pause, help and screenshots work."""


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uncertnav-teach",
        description=(
            "Teaching window: drive the robot, watch what a single-height lidar misses (glass, table tops), "
            "what network H hallucinates, how far U trusts it, and how the uncertainty map keeps the planner "
            "away. With --lesson, a scripted, captioned lesson plays instead."
        ),
        epilog=help_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--world", default=None, help="built-in world or world file (default teaching_room)")
    p.add_argument("--uncertainty", choices=UNCERTAINTY_ESTIMATORS, default="laplace",
                   help="network giving y-hat and u-hat (default laplace)")  # fmt: skip
    p.add_argument("--lesson", choices=["glass"], help="play a scripted lesson (teaching_room)")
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
    if args.lesson is not None:
        from uncertnav_env.teaching import lesson

        if args.world not in (None, lesson.WORLD):
            p.error(f"--lesson {args.lesson} plays in {lesson.WORLD}, not {args.world}")
    lock = nullcontext()
    try:  # the video appears whole under its name at the end (a temporary name beside it until then)
        if args.record is not None:
            lock = OutputLock(check_file(args.record, "--record"), "uncertnav-teach", "--record")
        with lock:
            return _play(args)
    except OutputPathError as exc:
        p.error(str(exc))


def _play(args: argparse.Namespace) -> int:
    """The window (or with ``--headless`` the lesson's video) of checked command-line arguments."""
    if args.headless:
        from uncertnav_env.teaching import lesson

        t = time.perf_counter()
        frames = lesson.record_lesson(
            args.record, uncertainty=args.uncertainty, width=args.width, seed=args.seed
        )
        print(f"wrote {args.record}: {frames} frames in {time.perf_counter() - t:.1f} s")
        return 0
    config = TeachConfig(
        world=args.world or "teaching_room", uncertainty=args.uncertainty, width=args.width, seed=args.seed
    )
    session = TeachSession(config)
    script = None
    if args.lesson is not None:
        from uncertnav_env.teaching import lesson

        script = lesson.play(session, lesson.GLASS, fps=10.0 * args.speed)
    app = App(session, args.fps, args.speed, args.screenshot_dir, args.record, script)
    code = app.run(args.max_seconds)
    if args.record is not None:
        print(f"wrote {args.record}: {app.recorded} frames" if app.recorded else "no frames: no video")
    return code


if __name__ == "__main__":
    sys.exit(main())
