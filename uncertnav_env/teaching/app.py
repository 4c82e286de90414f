"""The teaching window (pygame) of ``uncertnav-teach`` (:mod:`uncertnav_env.cli.teach`), and its video recording.

The window shows :meth:`TeachSession.frame` at ``fps`` frames/s and steps the simulation in real time
(``speed`` times faster if asked), 10 steps/s by default; keys and clicks go to the session
(:mod:`uncertnav_env.teaching.keys` lists them all). ``record`` writes one video frame per simulation step.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from uncertnav_env.render.window import import_pygame, to_surface
from uncertnav_env.teaching.keys import COMMAND_OF
from uncertnav_env.teaching.session import TeachSession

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
        driver = "" if self.session.policy is None else f", policy {self.session.policy.name}"
        pg.display.set_caption(f"uncertnav-teach: {self.session.world.name}{driver} (h: help)")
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
        """Save what the window shows now as a PNG: the next ``uncertnav-teach-NNNN.png`` of the screenshot folder
        that does not exist yet (a file already there, an earlier session's or anyone's, is never replaced)."""
        tmp = self.screenshot_dir / f".uncertnav-teach.{os.getpid()}.tmp.png"
        self.pg.image.save(self.screen, str(tmp))
        try:
            while True:
                self.shots += 1
                path = self.screenshot_dir / f"uncertnav-teach-{self.shots:04d}.png"
                try:
                    os.link(tmp, path)  # whole under its name at once, and refused where the name is taken
                    return path
                except FileExistsError:
                    continue
        finally:
            tmp.unlink(missing_ok=True)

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
