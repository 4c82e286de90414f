"""Top-down pictures of a world, the robot, its goal and one scan (numpy + Pillow; pygame only for windows).

The renderer only reads state: it never touches the simulation. The static layer (solids and the colour
legend) is drawn once per world; a frame adds the beams, the robot and the goal. Solids are coloured by what
the lidar makes of them: opaque walls and blocks, glass panes (seen only near normal incidence), the metal
mullions and posts and the table/bench legs that the scan plane does see, and the table tops, bench seats and
shelf boards that it passes under (paper Fig. 1). ``x`` (laser) and ``y`` (true distance, eq. 1) end points
are drawn per beam; so are ``y-hat`` and the ``y-hat +- u-hat`` band when the env has uncertainty channels.
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw

from uncertnav_env.world import World

RGB = tuple[int, int, int]

FLOOR: RGB = (250, 250, 247)
PART_COLOURS: dict[str, RGB] = {
    "wall": (70, 70, 70),
    "block": (120, 120, 120),
    "pane": (110, 185, 235),
    "mullion": (40, 70, 120),
    "post": (40, 70, 120),
    "leg": (120, 72, 30),
    "top": (232, 200, 150),
    "seat": (232, 200, 150),
    "board": (232, 200, 150),
}
"""Fill colour of each solid part."""
LASER: RGB = (220, 30, 30)
BEAM: RGB = (250, 190, 190)
TRUE: RGB = (0, 150, 60)
HALLUCINATED: RGB = (150, 40, 200)
UNCERTAINTY: RGB = (215, 170, 240)
ROBOT: RGB = (30, 90, 220)
GOAL: RGB = (240, 0, 160)
GOAL_POINT: RGB = (200, 120, 180)
PATH: RGB = (120, 160, 240)
TEXT: RGB = (20, 20, 20)

_LEGEND: tuple[tuple[str, RGB, str], ...] = (
    ("wall / block", PART_COLOURS["wall"], "box"),
    ("glass pane", PART_COLOURS["pane"], "box"),
    ("mullion / post", PART_COLOURS["mullion"], "box"),
    ("table top / seat / board", PART_COLOURS["top"], "box"),
    ("leg", PART_COLOURS["leg"], "box"),
    ("lidar beam", BEAM, "line"),
    ("laser return x", LASER, "dot"),
    ("true distance y", TRUE, "dot"),
    ("hallucinated y-hat", HALLUCINATED, "dot"),
    ("y-hat +- u-hat", UNCERTAINTY, "line"),
    ("robot", ROBOT, "dot"),
    ("robot path", PATH, "line"),
    ("goal", GOAL, "dot"),
    ("other goals", GOAL_POINT, "dot"),
)
_LEGEND_WIDTH = 190
_ROW = 18
# Draw order: large invisible slabs first, then what stands on or through them.
_DRAW_ORDER = {
    "top": 0,
    "seat": 0,
    "board": 0,
    "block": 1,
    "wall": 1,
    "pane": 2,
    "leg": 3,
    "mullion": 3,
    "post": 3,
}


class Renderer:
    """Draws frames of ``world`` at ``scale`` [pixels/m] (default: the longer side fits ``size`` pixels)."""

    def __init__(self, world: World, robot_radius: float, size: int = 800, margin: float = 0.5):
        x0, y0, x1, y1 = world.bounds
        self.origin = (x0 - margin, y1 + margin)
        """World ``(x, y)`` [m] of the picture's top-left corner."""
        self.scale = size / max(x1 - x0 + 2 * margin, y1 - y0 + 2 * margin)
        self.robot_radius = robot_radius
        w = round((x1 - x0 + 2 * margin) * self.scale)
        h = round((y1 - y0 + 2 * margin) * self.scale)
        self.map_size = (w, h)
        self.background = Image.new("RGB", (w + _LEGEND_WIDTH, max(h, _ROW * (len(_LEGEND) + 1) + 8)), FLOOR)
        draw = ImageDraw.Draw(self.background)
        for solid in sorted(world.solids, key=lambda s: _DRAW_ORDER.get(s.part, 1)):
            fill = PART_COLOURS.get(solid.part, PART_COLOURS["block"])
            outline = tuple(int(c * 0.7) for c in fill) if solid.part in ("top", "seat", "board") else fill
            # thin parts (2 cm glass, 5 cm legs) get an outline of at least 2 px so they stay visible
            width = 2 if solid.part in ("pane", "leg", "mullion", "post") else 1
            draw.polygon(
                [tuple(p) for p in self.to_pixels(solid.polygon)], fill=fill, outline=outline, width=width
            )
        for goal in world.goals:
            gx, gy = self.to_pixels(goal.xy)
            draw.line((gx - 3, gy - 3, gx + 3, gy + 3), fill=GOAL_POINT, width=1)
            draw.line((gx - 3, gy + 3, gx + 3, gy - 3), fill=GOAL_POINT, width=1)
        self._draw_legend(draw, w)

    def to_pixels(self, xy) -> np.ndarray:
        """World points ``(..., 2)`` [m] -> picture ``(..., 2)`` [pixels] (row 0 at the top: y is flipped)."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack(
            ((xy[..., 0] - self.origin[0]) * self.scale, (self.origin[1] - xy[..., 1]) * self.scale), axis=-1
        )

    def _draw_legend(self, draw: ImageDraw.ImageDraw, left: int) -> None:
        draw.rectangle((left, 0, self.background.width - 1, self.background.height - 1), fill=(255, 255, 255))
        draw.line((left, 0, left, self.background.height), fill=(180, 180, 180))
        for i, (label, colour, mark) in enumerate(_LEGEND):
            cx, cy = left + 16, 12 + i * _ROW
            if mark == "box":
                draw.rectangle((cx - 6, cy - 5, cx + 6, cy + 5), fill=colour)
            elif mark == "line":
                draw.line((cx - 8, cy, cx + 8, cy), fill=colour, width=3)
            else:
                draw.ellipse((cx - 4, cy - 4, cx + 4, cy + 4), fill=colour)
            draw.text((cx + 14, cy - 6), label, fill=TEXT)

    def frame(
        self,
        pose,
        goal_xy,
        beam_angles: np.ndarray,
        laser: np.ndarray | None = None,
        true_distance: np.ndarray | None = None,
        hallucinated: np.ndarray | None = None,
        uncertainty: np.ndarray | None = None,
        goal_tolerance: float = 0.0,
        paths=(),
        max_range: float = math.inf,
    ) -> np.ndarray:
        """One picture ``(H, W, 3)`` uint8 of the robot at ``pose`` (x, y [m], yaw [rad]) with its goal and
        scan (ranges [m] per beam at ``beam_angles`` [rad] relative to the heading) and earlier ``paths``
        (``(K, 2)`` world points [m] each). Ranges at ``max_range`` [m] (no return) get no end point."""
        img = self.background.copy()
        draw = ImageDraw.Draw(img)
        for path in paths:
            if len(path) > 1:
                draw.line([tuple(p) for p in self.to_pixels(path)], fill=PATH, width=2)
        x, y, yaw = (float(v) for v in pose)
        directions = np.stack((np.cos(yaw + beam_angles), np.sin(yaw + beam_angles)), axis=-1)

        def ends(ranges: np.ndarray) -> np.ndarray:
            return self.to_pixels(np.array([x, y]) + directions * np.asarray(ranges, np.float64)[:, None])

        centre = self.to_pixels((x, y))
        if laser is not None:
            for e in ends(laser):
                draw.line((*centre, *e), fill=BEAM)
        if hallucinated is not None and uncertainty is not None:
            lo = ends(np.maximum(np.asarray(hallucinated) - uncertainty, 0.0))
            hi = ends(np.asarray(hallucinated) + uncertainty)
            for a, b in zip(lo, hi, strict=True):
                draw.line((*a, *b), fill=UNCERTAINTY, width=3)
        for ranges, colour in ((laser, LASER), (true_distance, TRUE), (hallucinated, HALLUCINATED)):
            if ranges is not None:
                ranges = np.asarray(ranges)
                for ex, ey in ends(ranges)[ranges < max_range]:
                    draw.rectangle((ex - 1, ey - 1, ex + 1, ey + 1), fill=colour)
        gx, gy = self.to_pixels(goal_xy)
        tol = max(goal_tolerance * self.scale, 4.0)
        draw.ellipse((gx - tol, gy - tol, gx + tol, gy + tol), outline=GOAL, width=2)
        draw.line((gx - tol, gy, gx + tol, gy), fill=GOAL, width=2)
        draw.line((gx, gy - tol, gx, gy + tol), fill=GOAL, width=2)
        r = max(self.robot_radius * self.scale, 3.0)
        cx, cy = centre
        draw.ellipse((cx - r, cy - r, cx + r, cy + r), fill=ROBOT)
        hx, hy = self.to_pixels(
            (x + math.cos(yaw) * self.robot_radius, y + math.sin(yaw) * self.robot_radius)
        )
        draw.line((cx, cy, hx, hy), fill=(255, 255, 255), width=max(1, round(r / 4)))
        return np.asarray(img, dtype=np.uint8)


class Window:
    """A pygame window showing frames (``render_mode="human"``); pygame is imported here, not at import."""

    def __init__(self, title: str, fps: int):
        try:
            import pygame
        except ImportError as exc:
            raise ImportError(
                'render_mode="human" needs pygame: install it with `pip install "uncertnav_env[human]"`'
            ) from exc
        self._pygame = pygame
        self.title, self.fps = title, fps
        self._screen = None
        self._clock = pygame.time.Clock()

    def show(self, frame: np.ndarray) -> None:
        pg = self._pygame
        if self._screen is None:
            pg.display.init()  # the display only: no audio or joystick subsystems
            pg.display.set_caption(self.title)
            self._screen = pg.display.set_mode((frame.shape[1], frame.shape[0]))
        pg.event.pump()
        self._screen.blit(pg.surfarray.make_surface(np.ascontiguousarray(frame.transpose(1, 0, 2))), (0, 0))
        pg.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        if self._screen is not None:
            self._pygame.display.quit()
            self._pygame.quit()
            self._screen = None
