"""The colours of every picture the package draws, and the legend that names them.

Solids are coloured by what the lidar makes of them (paper Fig. 1): opaque walls and blocks (grey), glass panes
(bright blue), metal mullions and posts and table/bench legs that the scan plane does see (dark), and table tops,
bench seats and shelf boards that it passes under (orange, hatched). Scan end points: ``x`` (laser), ``y`` (true
distance, eq. 1), ``y-hat`` (network H) and the ``y-hat +- u-hat`` band (network U). A map shows P(occupied):
red for occupied, green for free, the floor where it is 0.5 (unknown) (:func:`map_rgb`).
"""

from __future__ import annotations

import numpy as np

RGB = tuple[int, int, int]

FLOOR: RGB = (250, 250, 247)
PART_COLOURS: dict[str, RGB] = {
    "wall": (70, 70, 70),
    "block": (120, 120, 120),
    "pane": (0, 150, 255),
    "mullion": (20, 40, 110),
    "post": (20, 40, 110),
    "leg": (110, 60, 20),
    "top": (255, 214, 150),
    "seat": (255, 214, 150),
    "board": (255, 214, 150),
}
"""Fill colour of each solid part."""
PANE_EDGE: RGB = (0, 70, 160)
"""Outline of glass panes."""
TOP_EDGE: RGB = (215, 120, 0)
"""Outline and hatching of table tops, bench seats and shelf boards."""
LASER: RGB = (220, 30, 30)
BEAM: RGB = (248, 205, 205)
TRUE: RGB = (0, 150, 60)
HALLUCINATED: RGB = (150, 40, 200)
UNCERTAINTY: RGB = (190, 120, 235)
MAP_OCCUPIED: RGB = (235, 20, 20)
MAP_FREE: RGB = (110, 200, 120)
PLAN: RGB = (255, 120, 0)
SLAM_PLAN: RGB = (90, 90, 90)
ROBOT: RGB = (30, 90, 220)
GOAL: RGB = (240, 0, 160)
GOAL_POINT: RGB = (200, 120, 180)
PATH: RGB = (120, 160, 240)
TEXT: RGB = (20, 20, 20)

BAND_ALPHA = 0.5
"""Opacity of the y-hat +- u-hat band."""
MAP_MAX_ALPHA = (220, 110)
"""Opacity (0-255) of the map layer at P(occupied) >= 0.85 (red) and <= 0.05 (green); it fades to nothing
from 0.55 and 0.45 towards 0.5, so weak evidence does not tint the whole floor."""

LEGEND: tuple[tuple[str, RGB, str], ...] = (
    ("wall / block", PART_COLOURS["wall"], "box"),
    ("glass pane (seen head-on only)", PART_COLOURS["pane"], "box"),
    ("mullion / post", PART_COLOURS["mullion"], "box"),
    ("table top / seat / board", PART_COLOURS["top"], "hatch"),
    ("  (the lidar passes under)", PART_COLOURS["top"], "none"),
    ("leg", PART_COLOURS["leg"], "box"),
    ("lidar beam", BEAM, "line"),
    ("laser return x", LASER, "dot"),
    ("true distance y", TRUE, "dot"),
    ("hallucinated y-hat (H)", HALLUCINATED, "dot"),
    ("y-hat +- u-hat (U)", UNCERTAINTY, "line"),
    ("map: occupied", MAP_OCCUPIED, "box"),
    ("map: free", MAP_FREE, "box"),
    ("plan on the uncertainty map", PLAN, "line"),
    ("plan on the SLAM map", SLAM_PLAN, "line"),
    ("robot", ROBOT, "dot"),
    ("robot path", PATH, "line"),
    ("goal", GOAL, "dot"),
    ("other goals", GOAL_POINT, "dot"),
)
"""The legend's rows: (label, colour, mark), mark one of ``box``, ``hatch``, ``line``, ``dot``, ``none``."""


def _map_colours(p: np.ndarray) -> np.ndarray:
    """RGB ``(len(p), 3)`` uint8 of P(occupied) ``p`` drawn over the floor: red (occupied) or green (free), more
    opaque the surer the map; the floor colour where ``p`` is 0.5 (unknown)."""
    occ = np.clip((p - 0.55) / 0.3, 0.0, 1.0) * MAP_MAX_ALPHA[0] / 255
    free = np.clip((0.45 - p) / 0.4, 0.0, 1.0) * MAP_MAX_ALPHA[1] / 255
    alpha = np.maximum(occ, free)[:, None]
    colour = np.where((p > 0.5)[:, None], MAP_OCCUPIED, MAP_FREE)
    return np.rint(np.asarray(FLOOR) * (1 - alpha) + colour * alpha).astype(np.uint8)


_P_LEVELS = 256
_P_LUT = _map_colours(np.arange(_P_LEVELS) / (_P_LEVELS - 1))
"""Map colour of ``round(255 P)``."""
_LOG_ODDS_RANGE, _LOG_ODDS_LEVELS = 8.0, 1024
_LOG_ODDS_LUT = _map_colours(
    1.0 / (1.0 + np.exp(-np.linspace(-_LOG_ODDS_RANGE, _LOG_ODDS_RANGE, _LOG_ODDS_LEVELS)))
)
"""Map colour of log-odds quantised to 1024 levels over [-8, 8]."""


def map_rgb(occupancy: np.ndarray | None, log_odds: np.ndarray | None) -> np.ndarray:
    """RGB ``(..., 3)`` uint8 of a map's cells: from ``log_odds`` of occupied where given, else from P(occupied)
    ``occupancy`` (both quantised through a lookup table)."""
    if log_odds is not None:
        levels, lut = _LOG_ODDS_LEVELS, _LOG_ODDS_LUT
        idx = log_odds * ((levels - 1) / (2 * _LOG_ODDS_RANGE))
        idx += (levels - 1) / 2 + 0.5  # + 0.5: truncation rounds
    else:
        levels, lut = _P_LEVELS, _P_LUT
        idx = occupancy * (levels - 1) + 0.5
    np.clip(idx, 0, levels - 1, out=idx)
    return np.take(lut, idx.astype(np.int16), axis=0)
