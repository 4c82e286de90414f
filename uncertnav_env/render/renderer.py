"""Top-down pictures of a world, the robot, its goal, one scan and optionally a map and plans, as ``(H, W, 3)``
uint8 arrays (numpy + Pillow; the window is :mod:`~uncertnav_env.render.window`).

The renderer only reads state: it never touches the simulation. What one frame shows is a
:class:`FrameState` (the robot's pose, its goal, the scan, optional map and plans) filtered by :class:`Layers`
(which of them to draw). The static layers (floor, solids, legend) are drawn once per renderer.

The colours are :mod:`~uncertnav_env.render.palette`'s. Glass panes are drawn at least 4 px thick (the lidar
sees them only near normal incidence); table tops, bench seats and shelf boards are hatched. The ``y-hat +-
u-hat`` band is half transparent and lies under the outlines of the geometry, so it never hides a pane or a
table. A map layer shows P(occupied) of an occupancy grid, nothing where it is 0.5 (unknown).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.render.palette import (
    BAND_ALPHA,
    BEAM,
    FLOOR,
    GOAL,
    GOAL_POINT,
    HALLUCINATED,
    LASER,
    LEGEND,
    PANE_EDGE,
    PART_COLOURS,
    PATH,
    PLAN,
    RGB,
    ROBOT,
    SLAM_PLAN,
    TEXT,
    TOP_EDGE,
    TRUE,
    UNCERTAINTY,
    map_rgb,
)
from uncertnav_env.world.model import World

_THIN_PARTS = ("pane", "leg", "mullion", "post")
_UNDER_PARTS = ("top", "seat", "board")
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


def font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """Pillow's bundled font at ``size`` [px] (a scalable one where Pillow has FreeType)."""
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


@dataclass(frozen=True)
class Layers:
    """Which parts of a :class:`FrameState` a frame draws (all on by default except the SLAM plan)."""

    ground_truth: bool = True
    """Every solid, the ones the lidar cannot see included."""
    laser: bool = True
    """Beams and laser end points x."""
    true_distance: bool = True
    """True-distance end points y (eq. 1)."""
    hallucinated: bool = True
    """End points y-hat of network H."""
    band: bool = True
    """The y-hat +- u-hat band of network U."""
    map: bool = True
    """The occupancy map (``FrameState.occupancy``)."""
    plan: bool = True
    """The plan on the map (``FrameState.plan``)."""
    slam_plan: bool = False
    """The plan on the SLAM map (``FrameState.slam_plan``), for comparison."""

    def toggled(self, name: str) -> Layers:
        """A copy with layer ``name`` switched."""
        if name not in LAYER_NAMES:
            raise ValueError(f"Layers: unknown layer {name!r} (layers: {', '.join(LAYER_NAMES)})")
        return replace(self, **{name: not getattr(self, name)})


LAYER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(Layers))
DEFAULT_LAYERS = Layers()


@dataclass(frozen=True)
class FrameState:
    """What one frame shows.

    Attributes:
        pose: robot ``(x [m], y [m], yaw [rad])``.
        beam_angles: ``(N,)`` beam angles [rad] relative to the heading.
        goal_xy: goal ``(x, y)`` [m], or None.
        laser, true_distance, hallucinated, uncertainty: ``(N,)`` ranges [m] per beam (x, y, y-hat, u-hat),
            each optional.
        goal_tolerance: radius [m] of the goal circle.
        max_range: ranges at or beyond it [m] (no return) get no end point.
        paths: robot trails, ``(K, 2)`` world points [m] each.
        occupancy: P(occupied) ``(rows, cols)`` on ``map_grid`` (0.5 = unknown, drawn transparent).
        map_log_odds: the same map as log-odds of occupied (0 = unknown), instead of ``occupancy`` (cheaper:
            only the cells drawn are converted).
        map_grid: the grid of ``occupancy``.
        plan, slam_plan: planned paths ``(K, 2)`` [m] on the uncertainty map and on the SLAM map.
    """

    pose: Sequence[float] | np.ndarray
    beam_angles: np.ndarray
    goal_xy: Sequence[float] | np.ndarray | None = None
    laser: np.ndarray | None = None
    true_distance: np.ndarray | None = None
    hallucinated: np.ndarray | None = None
    uncertainty: np.ndarray | None = None
    goal_tolerance: float = 0.0
    max_range: float = math.inf
    paths: Sequence[np.ndarray] = ()
    occupancy: np.ndarray | None = None
    map_log_odds: np.ndarray | None = None
    map_grid: GridSpec | None = None
    plan: np.ndarray | None = None
    slam_plan: np.ndarray | None = None

    @classmethod
    def from_step(cls, env, obs: dict, info: dict, **extra) -> FrameState:
        """The state of an UncertNav ``env`` after a reset or step that returned ``obs`` and ``info``
        (public data only); ``extra`` sets or overrides fields (``paths``, ``occupancy``, ``plan``, ...)."""
        base = env.unwrapped
        values = {
            "pose": info["pose"],
            "beam_angles": base.lidar.beam_angles,
            "goal_xy": info.get("goal_xy"),
            "laser": obs.get("laser"),
            "true_distance": info.get("true_distance"),
            "hallucinated": obs.get("hallucinated"),
            "uncertainty": obs.get("uncertainty"),
            "goal_tolerance": base.goal_tolerance,
            "max_range": base.lidar_config.max_range,
        }
        return cls(**(values | extra))


@dataclass(frozen=True)
class _MapPlace:
    """Where a map grid lands in the picture (computed once per grid)."""

    grid: GridSpec
    box: tuple[int, int, int, int]
    """Pixel box (left, top, right, bottom) of the drawn cells, clipped to the map area."""
    rows: slice
    cols: slice


@dataclass(frozen=True)
class _Sprite:
    """The opaque pixels of an RGBA layer: flat pixel indices and their colours (fast to stamp on a frame)."""

    index: np.ndarray
    colour: np.ndarray

    @classmethod
    def of(cls, layer: Image.Image) -> _Sprite:
        a = np.asarray(layer)
        opaque = np.flatnonzero(a[..., 3].reshape(-1) > 0)
        return cls(opaque, a[..., :3].reshape(-1, 3)[opaque].copy())

    def stamp(self, frame: np.ndarray) -> None:
        frame.reshape(-1, 3)[self.index] = self.colour


class Renderer:
    """Draws frames of ``world``.

    Args:
        world: the world.
        robot_radius: robot disc radius [m].
        size: the longer side of the map area [px] (ignored when ``width`` is given).
        margin: floor margin [m] drawn around the world's bounds.
        width: the whole frame's width [px], legend included (e.g. 1280 or 1920 for a projector).
        legend: whether the frame has a legend column on the right.
    """

    LEGEND_WIDTH = 230
    """Width [px] of the legend column at 800 px; it grows with the font for wide frames."""

    def __init__(
        self,
        world: World,
        robot_radius: float,
        size: int = 800,
        margin: float = 0.5,
        width: int | None = None,
        legend: bool = True,
    ):
        x0, y0, x1, y1 = world.bounds
        w_m, h_m = x1 - x0 + 2 * margin, y1 - y0 + 2 * margin
        self.text_size = 12 if (width or size) < 1200 else 16
        """Font size [px] of the legend."""
        self.row = self.text_size + 7
        legend_w = round(self.LEGEND_WIDTH * self.text_size / 12) if legend else 0
        if width is not None:
            if width < legend_w + 100:
                raise ValueError(f"Renderer: width must be at least {legend_w + 100} px, got {width}")
            self.scale = (width - legend_w) / w_m
        else:
            self.scale = size / max(w_m, h_m)
        """Pixels per metre."""
        self.origin = (x0 - margin, y1 + margin)
        """World ``(x, y)`` [m] of the picture's top-left corner."""
        self.robot_radius = robot_radius
        w = round(w_m * self.scale) if width is None else width - legend_w
        h = round(h_m * self.scale)
        self.map_size = (w, h)
        """``(width, height)`` [px] of the map area (the legend is to its right)."""
        height = max(h, self.row * len(LEGEND) + 12) if legend else h
        floor = Image.new("RGB", (w + legend_w, height), FLOOR)
        if legend:
            self._draw_legend(ImageDraw.Draw(floor), w)
        self._floor = floor
        self._solids, self._edges = self._draw_solids(world, floor.size)
        self.background = floor.copy()
        """The static picture: floor, every solid, the goals and the legend."""
        self.background.paste(self._solids, mask=self._solids)
        self._draw_edges(ImageDraw.Draw(self.background))
        self._goal_marks = [tuple(self.to_pixels(g.xy)) for g in world.goals]
        self._map_cache: _MapPlace | None = None
        self._solid_sprite = _Sprite.of(self._solids)
        self._dot = max(1.5, self.scale / 45.0)
        """Half-size [px] of a beam end point (larger on projector-sized frames)."""
        self._band_width = max(3, round(self.scale / 30.0))
        marks = Image.new("RGBA", floor.size, (0, 0, 0, 0))
        dm = ImageDraw.Draw(marks)
        for gx, gy in self._goal_marks:
            dm.line((gx - 4, gy - 4, gx + 4, gy + 4), fill=(*GOAL_POINT, 255), width=2)
            dm.line((gx - 4, gy + 4, gx + 4, gy - 4), fill=(*GOAL_POINT, 255), width=2)
        self._goal_sprite = _Sprite.of(marks)
        self._floor_array = np.asarray(floor).copy()

    # -- coordinates -----------------------------------------------------------------------------------------

    def to_pixels(self, xy) -> np.ndarray:
        """World points ``(..., 2)`` [m] -> picture ``(..., 2)`` [pixels] (row 0 at the top: y is flipped)."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack(
            ((xy[..., 0] - self.origin[0]) * self.scale, (self.origin[1] - xy[..., 1]) * self.scale), axis=-1
        )

    def to_world(self, px) -> np.ndarray:
        """Picture points ``(..., 2)`` [pixels] -> world ``(..., 2)`` [m] (inverse of :meth:`to_pixels`)."""
        px = np.asarray(px, dtype=np.float64)
        return np.stack(
            (px[..., 0] / self.scale + self.origin[0], self.origin[1] - px[..., 1] / self.scale), axis=-1
        )

    # -- static layers ---------------------------------------------------------------------------------------

    def _draw_solids(self, world: World, size: tuple[int, int]) -> tuple[Image.Image, list]:
        """The solids layer (RGBA: every solid filled, table tops hatched) and the outline drawing ops
        ``(method, args, kwargs)`` drawn again over beams and bands: glass panes, mullions, legs, and the
        outlines of table tops, so that nothing drawn per frame hides them."""
        solids = Image.new("RGBA", size, (0, 0, 0, 0))
        ds = ImageDraw.Draw(solids)
        edges: list[tuple[str, tuple, dict]] = []
        thin = max(4, round(0.04 * self.scale))
        under = [s for s in world.solids if s.part in _UNDER_PARTS]
        if under:  # table tops, seats, boards: filled, then hatched, under everything else
            mask = Image.new("L", size, 0)
            dm = ImageDraw.Draw(mask)
            for solid in under:
                pts = [tuple(p) for p in self.to_pixels(solid.polygon)]
                ds.polygon(pts, fill=(*PART_COLOURS[solid.part], 255))
                dm.polygon(pts, fill=255)
                edges.append(("polygon", (pts,), {"outline": TOP_EDGE, "width": 2}))
            hatch = np.where(self._hatch(size), np.asarray(mask), 0).astype(np.uint8)
            solids.paste(Image.new("RGBA", size, (*TOP_EDGE, 255)), mask=Image.fromarray(hatch))
        for solid in sorted(world.solids, key=lambda s: _DRAW_ORDER.get(s.part, 1)):
            pts = [tuple(p) for p in self.to_pixels(solid.polygon)]
            fill = PART_COLOURS.get(solid.part, PART_COLOURS["block"])
            if solid.part in _UNDER_PARTS:
                continue
            if solid.part == "pane":
                # 2 cm of glass is under a pixel wide: draw it as a thick line along its long axis
                a, b = _long_axis(self.to_pixels(solid.polygon))
                ops = [("line", ((*a, *b),), {"fill": PANE_EDGE, "width": thin + 2}),
                       ("line", ((*a, *b),), {"fill": fill, "width": thin})]  # fmt: skip
            elif solid.part in _THIN_PARTS:
                ops = [("polygon", (pts,), {"fill": fill, "outline": fill, "width": 2})]
            else:
                ds.polygon(pts, fill=(*fill, 255), outline=(*fill, 255))
                continue
            for name, args, kwargs in ops:
                getattr(ds, name)(*args, **{k: (*v, 255) if k in ("fill", "outline") else v
                                            for k, v in kwargs.items()})  # fmt: skip
            edges += ops
        for goal in world.goals:
            gx, gy = self.to_pixels(goal.xy)
            for a, b in (((gx - 4, gy - 4), (gx + 4, gy + 4)), ((gx - 4, gy + 4), (gx + 4, gy - 4))):
                ds.line((*a, *b), fill=(*GOAL_POINT, 255), width=2)
        return solids, edges

    def _draw_edges(self, draw: ImageDraw.ImageDraw) -> None:
        for name, args, kwargs in self._edges:
            getattr(draw, name)(*args, **kwargs)

    @staticmethod
    def _hatch(size: tuple[int, int], spacing: int = 9) -> np.ndarray:
        """Diagonal hatching ``(H, W)`` bool, lines ``spacing`` px apart."""
        yy, xx = np.mgrid[0 : size[1], 0 : size[0]]
        return (xx + yy) % spacing < 2

    def _draw_legend(self, draw: ImageDraw.ImageDraw, left: int) -> None:
        w, h = draw.im.size
        draw.rectangle((left, 0, w - 1, h - 1), fill=(255, 255, 255))
        draw.line((left, 0, left, h), fill=(180, 180, 180))
        self.draw_legend(draw, (left + 8, 6), self.text_size)

    @staticmethod
    def legend_height(text_size: int = 12) -> int:
        """Height [px] of the legend drawn by :meth:`draw_legend` at ``text_size``."""
        return (text_size + 7) * len(LEGEND)

    @staticmethod
    def draw_legend(draw: ImageDraw.ImageDraw, at: tuple[int, int], text_size: int = 12) -> int:
        """Draw the colour legend with its top-left corner at ``at`` [px]; returns its height [px]."""
        f, row = font(text_size), text_size + 7
        s = text_size / 12
        for i, (label, colour, mark) in enumerate(LEGEND):
            cx, cy = at[0] + round(10 * s), at[1] + round(row / 2) + i * row
            r = round(6 * s)
            if mark == "box":
                draw.rectangle((cx - r, cy - r + 1, cx + r, cy + r - 1), fill=colour)
            elif mark == "hatch":
                draw.rectangle(
                    (cx - r, cy - r + 1, cx + r, cy + r - 1), fill=colour, outline=TOP_EDGE, width=2
                )
                draw.line((cx - r + 2, cy + r - 2, cx + r - 2, cy - r + 2), fill=TOP_EDGE, width=2)
            elif mark == "line":
                draw.line((cx - r - 2, cy, cx + r + 2, cy), fill=colour, width=max(3, round(3 * s)))
            elif mark == "dot":
                draw.ellipse((cx - r + 2, cy - r + 2, cx + r - 2, cy + r - 2), fill=colour)
            draw.text((cx + r + 8, cy), label, fill=TEXT, font=f, anchor="lm")
        return row * len(LEGEND)

    # -- dynamic layers --------------------------------------------------------------------------------------

    def _map_place(self, grid: GridSpec) -> _MapPlace:
        if self._map_cache is not None and self._map_cache.grid == grid:
            return self._map_cache
        gx0, gy0, gx1, gy1 = grid.bounds
        left, top = self.to_pixels((gx0, gy1))
        w, h = self.map_size
        # clip the grid to the map area, in whole cells
        res_px = grid.resolution * self.scale
        c0 = max(0, math.floor(-left / res_px))
        c1 = min(grid.shape[1], math.ceil((w - left) / res_px))
        r1 = min(
            grid.shape[0], grid.shape[0] - max(0, math.floor(-top / res_px))
        )  # rows count from the bottom
        r0 = max(0, grid.shape[0] - math.ceil((h - top) / res_px))
        box = (
            round(left + c0 * res_px),
            round(top + (grid.shape[0] - r1) * res_px),
            round(left + c1 * res_px),
            round(top + (grid.shape[0] - r0) * res_px),
        )
        self._map_cache = _MapPlace(grid, box, slice(r0, r1), slice(c0, c1))
        return self._map_cache

    def _paste_map(self, frame: np.ndarray, state: FrameState) -> None:
        grid = state.map_grid
        if grid is None:
            raise ValueError("Renderer: a FrameState map (occupancy or map_log_odds) needs its map_grid")
        values = state.map_log_odds if state.map_log_odds is not None else state.occupancy
        values = np.asarray(values)
        if values.shape != grid.shape:
            raise ValueError(f"Renderer: the map has shape {values.shape}, its grid {grid.shape}")
        place = self._map_place(grid)
        left, top, right, bottom = place.box
        if right <= left or bottom <= top:
            return
        stride = max(1, math.floor(1.0 / (grid.resolution * self.scale)))  # cells per pixel
        cells = values[place.rows, place.cols][::-1][::stride, ::stride]
        if state.map_log_odds is not None:
            rgb = map_rgb(None, cells)
        else:
            rgb = map_rgb(cells, None)
        size = (right - left, bottom - top)
        img = np.asarray(Image.fromarray(rgb, "RGB").resize(size, Image.NEAREST))
        w, h = self.map_size  # whole cells may overhang the map area by a pixel: clip
        x0, y0, x1, y1 = max(left, 0), max(top, 0), min(right, w), min(bottom, h)
        if x1 > x0 and y1 > y0:
            frame[y0:y1, x0:x1] = img[y0 - top : y1 - top, x0 - left : x1 - left]

    def frame(self, state: FrameState, layers: Layers | None = None) -> np.ndarray:
        """One picture ``(H, W, 3)`` uint8 of ``state`` with the chosen ``layers`` (default :class:`Layers`)."""
        return np.asarray(self.image(state, layers), dtype=np.uint8)

    def image(self, state: FrameState, layers: Layers | None = None) -> Image.Image:
        """:meth:`frame` as a Pillow RGB image."""
        layers = DEFAULT_LAYERS if layers is None else layers
        base = self._floor_array.copy()
        if layers.map and (state.occupancy is not None or state.map_log_odds is not None):
            self._paste_map(base, state)
        (self._solid_sprite if layers.ground_truth else self._goal_sprite).stamp(base)
        img = Image.fromarray(base)
        draw = ImageDraw.Draw(img)
        for path in state.paths:
            if len(path) > 1:
                draw.line([tuple(p) for p in self.to_pixels(path)], fill=PATH, width=2)
        x, y, yaw = (float(v) for v in state.pose)
        beam_angles = np.asarray(state.beam_angles, np.float64)
        directions = np.stack((np.cos(yaw + beam_angles), np.sin(yaw + beam_angles)), axis=-1)

        def ends(ranges: np.ndarray) -> np.ndarray:
            return self.to_pixels(np.array([x, y]) + directions * np.asarray(ranges, np.float64)[:, None])

        centre = tuple(self.to_pixels((x, y)))
        if layers.laser and state.laser is not None:
            for e in ends(state.laser):
                draw.line((*centre, *e), fill=BEAM)
        if layers.band and state.hallucinated is not None and state.uncertainty is not None:
            y_hat = np.asarray(state.hallucinated, np.float64)
            lo, hi = ends(np.maximum(y_hat - state.uncertainty, 0.0)), ends(y_hat + state.uncertainty)
            blend = ImageDraw.Draw(img, "RGBA")  # half-transparent: what lies under the band shows
            colour = (*UNCERTAINTY, round(255 * BAND_ALPHA))
            for a, b in zip(lo, hi, strict=True):
                blend.line((*a, *b), fill=colour, width=self._band_width)
        if layers.ground_truth:
            self._draw_edges(draw)
        for plan, on, colour in (
            (state.slam_plan, layers.slam_plan, SLAM_PLAN),
            (state.plan, layers.plan, PLAN),
        ):
            if on and plan is not None and len(plan) > 1:
                _dashed(draw, self.to_pixels(plan), colour, width=4, dash=0 if colour == PLAN else 10)
        for ranges, on, colour in (
            (state.laser, layers.laser, LASER),
            (state.true_distance, layers.true_distance, TRUE),
            (state.hallucinated, layers.hallucinated, HALLUCINATED),
        ):
            if on and ranges is not None:
                ranges = np.asarray(ranges)
                d = self._dot
                for ex, ey in ends(ranges)[ranges < state.max_range]:
                    draw.rectangle((ex - d, ey - d, ex + d, ey + d), fill=colour)
        if state.goal_xy is not None:
            gx, gy = self.to_pixels(state.goal_xy)
            tol = max(state.goal_tolerance * self.scale, 5.0)
            draw.ellipse((gx - tol, gy - tol, gx + tol, gy + tol), outline=GOAL, width=3)
            draw.line((gx - tol, gy, gx + tol, gy), fill=GOAL, width=2)
            draw.line((gx, gy - tol, gx, gy + tol), fill=GOAL, width=2)
        r = max(self.robot_radius * self.scale, 3.0)
        cx, cy = centre
        draw.ellipse((cx - r, cy - r, cx + r, cy + r), fill=ROBOT)
        hx, hy = self.to_pixels(
            (x + math.cos(yaw) * self.robot_radius, y + math.sin(yaw) * self.robot_radius)
        )
        draw.line((cx, cy, hx, hy), fill=(255, 255, 255), width=max(1, round(r / 4)))
        return img


def _long_axis(px: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """The two ends of the centre line of a thin rectangle's pixel polygon ``(k, 2)``."""
    centre = px.mean(axis=0)
    d = px - centre
    u, s, vt = np.linalg.svd(d, full_matrices=False)
    axis = vt[0]
    t = d @ axis
    return tuple(centre + axis * t.min()), tuple(centre + axis * t.max())


def _dashed(draw: ImageDraw.ImageDraw, px: np.ndarray, colour: RGB, width: int, dash: int) -> None:
    """A polyline, dashed with ``dash`` [px] dashes and gaps (solid when 0)."""
    if dash <= 0:
        draw.line([tuple(p) for p in px], fill=colour, width=width, joint="curve")
        return
    seg = np.diff(px, axis=0)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    if arc[-1] <= 0:
        return
    starts = np.arange(0.0, arc[-1], 2 * dash)
    xs, ys = np.interp(starts, arc, px[:, 0]), np.interp(starts, arc, px[:, 1])
    stops = np.minimum(starts + dash, arc[-1])
    xe, ye = np.interp(stops, arc, px[:, 0]), np.interp(stops, arc, px[:, 1])
    for a, b, c, d in zip(xs, ys, xe, ye, strict=True):
        draw.line((a, b, c, d), fill=colour, width=width)
