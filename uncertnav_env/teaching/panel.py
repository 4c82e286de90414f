"""The parts of the teaching window around the map view: the layout, the scan plot of the side panel, the HUD
bar, the caption bar and the help overlay (Pillow drawing on numpy frames; no pygame here)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw

from uncertnav_env.render import palette
from uncertnav_env.render.renderer import Layers, Renderer, font
from uncertnav_env.teaching.keys import help_lines

HUD_HEIGHT = 48
"""Height [px] of the HUD bar (two text rows) above the map view."""
CAPTION_HEIGHT = 64
"""Height [px] of the caption bar below the map view (lesson captions, messages)."""
PANEL_WIDTH = 380
"""Width [px] of the side panel at a 1280 px window."""
PLOT_HEIGHT = 300
"""Height [px] of the scan plot at the top of the side panel."""
MISSED = 0.25
"""A beam whose laser range exceeds the true distance by more than this [m] is shaded as missed."""
BAR: palette.RGB = (32, 36, 44)
BAR_TEXT: palette.RGB = (235, 235, 235)
ON: palette.RGB = (120, 220, 120)
OFF: palette.RGB = (120, 120, 120)


@dataclass(frozen=True)
class Layout:
    """Where each part of the window lies, in pixels (x right, y down).

    Attributes:
        width, height: the window.
        view: ``(left, top, width, height)`` of the map view.
        plot: ``(left, top, width, height)`` of the scan plot.
        legend_top: y of the legend, below the plot.
        caption_top: y of the caption bar.
    """

    width: int
    height: int
    view: tuple[int, int, int, int]
    plot: tuple[int, int, int, int]
    legend_top: int
    caption_top: int


def layout(renderer: Renderer, width: int, panel_width: int) -> Layout:
    """The window layout around ``renderer``'s map area (made with ``width - panel_width`` px)."""
    mw, mh = renderer.map_size
    legend_h = Renderer.legend_height(renderer.text_size) + 12
    body = max(mh, PLOT_HEIGHT + legend_h)
    return Layout(
        width=width,
        height=HUD_HEIGHT + body + CAPTION_HEIGHT,
        view=(0, HUD_HEIGHT, mw, mh),
        plot=(mw, HUD_HEIGHT, panel_width, PLOT_HEIGHT),
        legend_top=HUD_HEIGHT + PLOT_HEIGHT,
        caption_top=HUD_HEIGHT + body,
    )


class ScanPlot:
    """Range [m] against beam angle [deg] of one scan: x (laser), y (true), y-hat and the y-hat +- u-hat band;
    beams the laser misses (x beyond y) are shaded."""

    def __init__(self, size: tuple[int, int], beam_angles: np.ndarray, max_range: float, text_size: int = 12):
        self.size = size
        self.angles = np.degrees(np.asarray(beam_angles, np.float64))
        self.max_range = float(max_range)
        self.font = font(text_size)
        w, h = size
        self.box = (46, 26, w - 12, h - 34)  # plot area (left, top, right, bottom)
        self._background = self._draw_axes()

    def _x(self, deg: np.ndarray) -> np.ndarray:
        left, _, right, _ = self.box
        lo, hi = self.angles[0], self.angles[-1]
        # the heading (0 deg) points up in the map; here angles grow to the left like the beams: left is +
        return right - (np.asarray(deg) - lo) / (hi - lo) * (right - left)

    def _y(self, r: np.ndarray) -> np.ndarray:
        _, top, _, bottom = self.box
        return bottom - np.clip(np.asarray(r, np.float64), 0.0, self.max_range) / self.max_range * (
            bottom - top
        )

    def _draw_axes(self) -> Image.Image:
        img = Image.new("RGB", self.size, (255, 255, 255))
        d = ImageDraw.Draw(img)
        left, top, right, bottom = self.box
        d.text(
            (self.size[0] / 2, 4), "scan: range [m] per beam", fill=palette.TEXT, font=self.font, anchor="mt"
        )
        for r in range(0, int(self.max_range) + 1, 2):
            y = float(self._y(r))
            d.line((left, y, right, y), fill=(232, 232, 232))
            d.text((left - 6, y), str(r), fill=palette.TEXT, font=self.font, anchor="rm")
        lo, hi = self.angles[0], self.angles[-1]
        for a in range(int(math.ceil(lo / 45) * 45), int(hi) + 1, 45):
            x = float(self._x(a))
            d.line((x, top, x, bottom), fill=(232, 232, 232))
            d.text((x, bottom + 4), f"{a:+d}" if a else "0", fill=palette.TEXT, font=self.font, anchor="mt")
        d.text(
            ((left + right) / 2, self.size[1] - 2), "beam angle [deg], + = left",
            fill=palette.TEXT, font=self.font, anchor="mb",
        )  # fmt: skip
        d.rectangle((left, top, right, bottom), outline=(150, 150, 150))
        return img

    def draw(self, laser, true_distance, hallucinated, uncertainty, layers: Layers) -> Image.Image:
        """The plot of one scan (any range may be None) with the chosen ``layers``."""
        img = self._background.copy()
        d = ImageDraw.Draw(img)
        x = self._x(self.angles)
        _, top, _, bottom = self.box
        if laser is not None and true_distance is not None and layers.laser and layers.true_distance:
            missed = np.asarray(laser) > np.asarray(true_distance) + MISSED
            half = abs(x[1] - x[0]) / 2 if len(x) > 1 else 1.0
            for xi in x[missed]:
                d.rectangle((xi - half, top + 1, xi + half, bottom - 1), fill=(255, 228, 228))
        if layers.band and hallucinated is not None and uncertainty is not None:
            y_hat, u_hat = np.asarray(hallucinated, np.float64), np.asarray(uncertainty, np.float64)
            upper = np.stack([x, self._y(y_hat + u_hat)], axis=1)
            lower = np.stack([x, self._y(np.maximum(y_hat - u_hat, 0.0))], axis=1)[::-1]
            d.polygon([tuple(p) for p in np.vstack([upper, lower])], fill=(228, 205, 246))
        for ranges, on, colour, width in (
            (true_distance, layers.true_distance, palette.TRUE, 3),
            (hallucinated, layers.hallucinated, palette.HALLUCINATED, 2),
        ):
            if on and ranges is not None:
                d.line([tuple(p) for p in np.stack([x, self._y(ranges)], axis=1)], fill=colour, width=width)
        if layers.laser and laser is not None:
            for px, py in np.stack([x, self._y(laser)], axis=1):
                d.rectangle((px - 1.5, py - 1.5, px + 1.5, py + 1.5), fill=palette.LASER)
        return img


_PIECES: dict[tuple[str, palette.RGB, int], Image.Image] = {}
"""Rendered HUD text pieces (text rendering is the costly part of a HUD; most pieces repeat)."""


def _piece(text: str, colour: palette.RGB, text_size: int, height: int) -> Image.Image:
    key = (text, colour, text_size)
    img = _PIECES.get(key)
    if img is None:
        if len(_PIECES) > 2000:
            _PIECES.clear()
        f = font(text_size)
        probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
        img = Image.new("RGB", (max(1, round(probe.textlength(text, font=f))), height), BAR)
        ImageDraw.Draw(img).text((0, height / 2), text, fill=colour, font=f, anchor="lm")
        _PIECES[key] = img
    return img


def text_bar(size: tuple[int, int], rows: list[list[tuple[str, palette.RGB]]], text_size: int) -> Image.Image:
    """A dark bar with rows of coloured text pieces."""
    img = Image.new("RGB", size, BAR)
    row_h = size[1] // max(len(rows), 1)
    for i, pieces in enumerate(rows):
        x = 10
        for text, colour in pieces:
            piece = _piece(text, colour, text_size, row_h)
            img.paste(piece, (x, i * row_h))
            x += piece.width
    return img


@lru_cache(maxsize=64)
def caption_bar(size: tuple[int, int], text: str, text_size: int) -> Image.Image:
    """The caption bar: ``text`` wrapped to the bar's width, at most three lines."""
    img = Image.new("RGB", size, (250, 246, 225) if text else (240, 240, 240))
    d = ImageDraw.Draw(img)
    f = font(text_size)
    lines, line = [], ""
    for word in text.split():
        trial = f"{line} {word}".strip()
        if d.textlength(trial, font=f) > size[0] - 24 and line:
            lines.append(line)
            line = word
        else:
            line = trial
    if line:
        lines.append(line)
    lines = lines[:3]
    step = text_size + 4
    y0 = size[1] / 2 - step * (len(lines) - 1) / 2
    for i, ln in enumerate(lines):
        d.text((12, y0 + i * step), ln, fill=palette.TEXT, font=f, anchor="lm")
    d.line((0, 0, size[0], 0), fill=(180, 180, 180))
    return img


def help_overlay(size: tuple[int, int], text_size: int) -> Image.Image:
    """An RGBA card listing every key and mouse binding (drawn once, pasted over the view when shown)."""
    lines = [("keys", "teaching window"), *help_lines()]
    text_size = max(9, min(text_size, int((size[1] - 20) / (len(lines) + 2)) - 6))  # all rows fit
    f, fb = font(text_size), font(text_size + 2)
    step = text_size + 6
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    key_w = max(probe.textlength(k, font=f) for k, _ in lines) + 24
    text_w = max(probe.textlength(h, font=f) for _, h in lines)
    w = int(min(size[0] - 20, key_w + text_w + 40))
    h = int(min(size[1] - 20, step * (len(lines) + 2)))
    card = Image.new("RGBA", (w, h), (20, 24, 30, 225))
    d = ImageDraw.Draw(card)
    for i, (keys, what) in enumerate(lines):
        y = step * (i + 1)
        d.text((16, y), keys, fill=(255, 210, 90), font=fb if i == 0 else f, anchor="lm")
        d.text((16 + key_w, y), what, fill=(240, 240, 240), font=fb if i == 0 else f, anchor="lm")
    return card
