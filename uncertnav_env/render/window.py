"""The pygame window of ``render_mode="human"``, and the two pygame helpers every window shares.

pygame is imported when a window opens, never at import: without the extra installed, the error names it."""

from __future__ import annotations

import numpy as np


class Window:
    """A pygame window showing frames (``render_mode="human"``) at most ``fps`` frames/s.

    Closing the window (its close button) closes it; the env goes on without a window."""

    def __init__(self, title: str, fps: int):
        self._pygame = import_pygame('render_mode="human"')
        self.title, self.fps = title, fps
        self._screen = None
        self._clock = self._pygame.time.Clock()
        self.closed = False
        """Whether the user closed the window."""

    def show(self, frame: np.ndarray) -> None:
        pg = self._pygame
        if self.closed:
            return
        if self._screen is None:
            pg.display.init()  # the display only: no audio or joystick subsystems
            pg.display.set_caption(self.title)
            self._screen = pg.display.set_mode((frame.shape[1], frame.shape[0]))
        if any(event.type == pg.QUIT for event in pg.event.get()):
            self.close()
            self.closed = True
            return
        self._screen.blit(to_surface(pg, frame), (0, 0))
        pg.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        if self._screen is not None:
            self._pygame.display.quit()
            self._pygame.quit()
            self._screen = None


def import_pygame(what: str, extra: str = "human"):
    """``import pygame``, or an ImportError that names the extra to install."""
    try:
        import pygame
    except ImportError as exc:
        raise ImportError(
            f'{what} needs pygame: install it with `pip install "uncertnav_env[{extra}]"`'
        ) from exc
    return pygame


def to_surface(pygame, frame: np.ndarray):
    """A pygame surface of an ``(H, W, 3)`` uint8 frame (no copy of the pixels beyond one buffer)."""
    frame = np.ascontiguousarray(frame)
    return pygame.image.frombuffer(frame.data, (frame.shape[1], frame.shape[0]), "RGB")
