"""ROS map_server maps: a YAML file plus a PGM/PNG image, with map_server's semantics (docs/design.md section 5.2).

YAML fields (all required except ``mode``, default ``trinary``; unknown fields are an error)::

    image: floor.pgm            # relative to the YAML file's folder, or absolute
    resolution: 0.05            # [m/pixel]
    origin: [-1.0, -2.0, 0.0]   # world pose (x [m], y [m], yaw [rad]) of the lower-left pixel's corner
    negate: 0                   # 0 or 1
    occupied_thresh: 0.65
    free_thresh: 0.196
    mode: trinary               # trinary | scale | raw

Conversion to ROS occupancy values (ROS 1 map_server ``image_loader.cpp``; nav2 ``map_io`` agrees): a pixel's
value ``v`` is the average of its colour channels (in trinary mode an alpha channel is averaged in too, as ROS
does); ``v -> 255 - v`` when ``negate``; ``occ = (255 - v) / 255``. Then ``occ > occupied_thresh -> 100``,
``occ < free_thresh -> 0``, otherwise ``-1`` in trinary mode or for a fully transparent pixel (alpha 0) and
``trunc(1 + 98 (occ - free) / (occupied - free))`` in scale mode. Raw mode gives ``trunc(v)`` reinterpreted as
int8 (so 255 is -1); :func:`read_ros_map` accepts a raw map only when every value is -1 or 0..100 (pixels 0..100
or 255), the values a costmap reads, and names the file and the first other pixel. ROS 1 also treats the blue channel of an RGB image without alpha as alpha; we do not.

Image row 0 is the *top* (highest ``y``); :class:`RosMap` holds its image flipped to the
:class:`~uncertnav_env.mapping.grid.GridSpec` convention (row 0 = lowest ``y``): the only place that flips.
Only axis-aligned maps are supported: a non-zero origin yaw is an error.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.safe_io import open_image, read_yaml_file
from uncertnav_env.validate import is_number, short_repr

MapMode = Literal["trinary", "scale", "raw"]
MODES = ("trinary", "scale", "raw")
_REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
_FIELDS = (*_REQUIRED, "mode")
OCCUPIED_THRESH = 0.65
"""map_saver's default ``occupied_thresh``: a cell with P(occupied) above it is occupied."""
FREE_THRESH = 0.196
"""map_saver's default ``free_thresh``: a cell with P(occupied) below it is free (between the two: unknown)."""
UNKNOWN_GREY = 205
"""Pixel value map_saver writes for unknown cells (occ = 50/255 = 0.196, between the default thresholds)."""


class RosMapError(ValueError):
    """A ROS map file, field or image is malformed; the message names the file and the field."""

    def __init__(self, source: str | os.PathLike[str], field: str, message: str):
        self.source, self.field = str(source), field
        super().__init__(f"{source}: {field}: {message}")


@dataclass(frozen=True, eq=False)
class RosMap:
    """A map_server map in memory.

    Attributes:
        image: uint8 pixels ``(rows, cols)`` (grey) or ``(rows, cols, C)`` with ``C`` = 2 (grey + alpha),
            3 (RGB) or 4 (RGBA); row 0 = lowest ``y`` (GridSpec convention, flipped from the file).
        grid: cell geometry; ``grid.shape == image.shape[:2]``.
        mode: ``"trinary"``, ``"scale"`` or ``"raw"``.
        negate: whether white means occupied.
        occupied_thresh, free_thresh: thresholds on ``occ`` in [0, 1], ``free_thresh < occupied_thresh``.
    """

    image: np.ndarray
    grid: GridSpec
    mode: MapMode = "trinary"
    negate: bool = False
    occupied_thresh: float = OCCUPIED_THRESH
    free_thresh: float = FREE_THRESH

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8:
            raise ValueError(f"RosMap.image must be a uint8 array, got {getattr(img, 'dtype', type(img))}")
        if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] in (2, 3, 4))):
            raise ValueError(f"RosMap.image must be (rows, cols) or (rows, cols, 2|3|4), got {img.shape}")
        if img.shape[:2] != self.grid.shape:
            raise ValueError(f"RosMap.image size {img.shape[:2]} does not match grid.shape {self.grid.shape}")
        if self.mode not in MODES:
            raise ValueError(f"RosMap.mode must be one of {MODES}, got {self.mode!r}")
        if not (0.0 <= self.free_thresh < self.occupied_thresh <= 1.0):
            raise ValueError(
                "RosMap thresholds need 0 <= free_thresh < occupied_thresh <= 1, got "
                f"free_thresh={self.free_thresh!r}, occupied_thresh={self.occupied_thresh!r}"
            )

    @classmethod
    def from_occupancy(
        cls,
        occupancy: np.ndarray,
        grid: GridSpec,
        mode: MapMode = "scale",
        occupied_thresh: float = OCCUPIED_THRESH,
        free_thresh: float = FREE_THRESH,
        negate: bool = False,
    ) -> RosMap:
        """Encode P(occupied) ``(rows, cols)`` in [0, 1] (NaN = unknown) as ``v = round(255 (1 - occ))``
        (``round(255 occ)`` when ``negate``), so reading back gives ``occ`` within 1/510. Unknown cells
        become fully transparent grey-205 pixels of a grey + alpha image (PNG only)."""
        occ = np.asarray(occupancy, dtype=np.float64)
        if occ.shape != grid.shape:
            raise ValueError(f"from_occupancy: occupancy shape {occ.shape} does not match grid {grid.shape}")
        known = np.isfinite(occ)
        if np.any((occ[known] < 0.0) | (occ[known] > 1.0)):
            raise ValueError("from_occupancy: occupancy must lie in [0, 1] (NaN for unknown)")
        value = np.where(known, occ if negate else 1.0 - occ, 0.0)
        grey = np.where(known, np.rint(255.0 * value), UNKNOWN_GREY).astype(np.uint8)
        image = grey if known.all() else np.stack([grey, np.where(known, 255, 0).astype(np.uint8)], axis=-1)
        return cls(image, grid, mode, bool(negate), float(occupied_thresh), float(free_thresh))

    @classmethod
    def from_ros_values(
        cls,
        values: np.ndarray,
        grid: GridSpec,
        occupied_thresh: float = 0.65,
        free_thresh: float = 0.196,
        saver_occupied: int = 65,
        saver_free: int = 25,
    ) -> RosMap:
        """A trinary map of ROS values ``(rows, cols)`` in {-1, 0..100}, encoded as map_saver does:
        ``0 <= value <= saver_free`` -> 254 (free), ``value >= saver_occupied`` -> 0, otherwise 205."""
        v = np.asarray(values)
        if v.shape != grid.shape:
            raise ValueError(f"from_ros_values: values shape {v.shape} does not match grid {grid.shape}")
        if np.any((v < -1) | (v > 100)):
            raise ValueError("from_ros_values: ROS values must lie in {-1, 0..100}")
        image = np.full(v.shape, UNKNOWN_GREY, dtype=np.uint8)
        image[(v >= 0) & (v <= saver_free)] = 254
        image[v >= saver_occupied] = 0
        return cls(image, grid, "trinary", False, float(occupied_thresh), float(free_thresh))

    def _channels(self) -> tuple[np.ndarray, np.ndarray | None]:
        """(colour average ``v`` in [0, 255] before negate, alpha or None), by ROS's channel rules."""
        img = self.image
        if img.ndim == 2:
            return img.astype(np.float64), None
        has_alpha = img.shape[2] in (2, 4)
        colour = img if (self.mode == "trinary" or not has_alpha) else img[..., :-1]
        return colour.astype(np.float64).mean(axis=2), (img[..., -1] if has_alpha else None)

    def occupancy(self) -> np.ndarray:
        """map_server's ``occ = (255 - v) / 255`` per cell (after ``negate``), float64 ``(rows, cols)``."""
        v, _ = self._channels()
        if self.negate:
            v = 255.0 - v
        return (255.0 - v) / 255.0

    def ros_values(self) -> np.ndarray:
        """ROS occupancy values int8 ``(rows, cols)`` (-1 unknown, 0..100), row 0 = lowest ``y``."""
        v, alpha = self._channels()
        if self.negate:
            v = 255.0 - v
        if self.mode == "raw":
            return np.trunc(v).astype(np.uint8).view(np.int8)
        occ = (255.0 - v) / 255.0
        if self.mode == "trinary":
            middle = np.full(occ.shape, -1, dtype=np.int8)
        else:
            ratio = (occ - self.free_thresh) / (self.occupied_thresh - self.free_thresh)
            middle = np.trunc(1.0 + 98.0 * np.clip(ratio, 0.0, 1.0)).astype(np.int8)
            if alpha is not None:
                middle[alpha == 0] = -1
        return np.where(occ > self.occupied_thresh, 100, np.where(occ < self.free_thresh, 0, middle)).astype(
            np.int8
        )


def read_ros_map(yaml_path: str | os.PathLike[str]) -> RosMap:
    """Read a map_server YAML file and its image. Raises :class:`RosMapError` naming the file and field.

    Both go through :mod:`uncertnav_env.safe_io`'s limits: the YAML file's size and alias expansion, and the
    image's pixels (8192 x 8192 by default; the environment variable ``UNCERTNAV_MAX_IMAGE_PIXELS`` raises
    it), checked from the image header before any pixel is decoded."""
    path = Path(yaml_path)
    doc = read_yaml_file(path, error=RosMapError)
    if not isinstance(doc, dict):
        raise RosMapError(path, "<yaml>", f"expected a mapping of map fields, got {type(doc).__name__}")
    unknown = sorted(str(k) for k in doc if k not in _FIELDS)
    if unknown:
        raise RosMapError(path, unknown[0], f"unknown field (allowed: {', '.join(_FIELDS)})")
    for key in _REQUIRED:
        if key not in doc:
            raise RosMapError(path, key, "missing required field")

    def number(key: str, value: Any) -> float:
        if not is_number(value):
            raise RosMapError(path, key, f"expected a finite number, got {short_repr(value)}")
        return float(value)

    resolution = number("resolution", doc["resolution"])
    if resolution <= 0.0:
        raise RosMapError(path, "resolution", f"must be > 0 [m/pixel], got {resolution!r}")
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise RosMapError(path, "origin", f"expected [x, y, yaw], got {short_repr(origin)}")
    ox, oy, yaw = (number(f"origin[{i}]", v) for i, v in enumerate(origin))
    if yaw != 0.0:
        raise RosMapError(
            path, "origin[2]", f"yaw {yaw!r} rad is not supported (only axis-aligned maps, yaw 0)"
        )
    negate = doc["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise RosMapError(path, "negate", f"expected 0 or 1, got {short_repr(negate)}")
    occupied = number("occupied_thresh", doc["occupied_thresh"])
    free = number("free_thresh", doc["free_thresh"])
    for key, value in (("occupied_thresh", occupied), ("free_thresh", free)):
        if not 0.0 <= value <= 1.0:
            raise RosMapError(path, key, f"must lie in [0, 1], got {value!r}")
    if not free < occupied:
        raise RosMapError(path, "free_thresh", f"must be below occupied_thresh {occupied!r}, got {free!r}")
    mode = doc.get("mode", "trinary")
    if mode not in MODES:
        raise RosMapError(path, "mode", f"expected one of {', '.join(MODES)}, got {short_repr(mode)}")
    image_name = doc["image"]
    if not isinstance(image_name, str) or not image_name.strip():
        raise RosMapError(path, "image", f"expected an image file name, got {short_repr(image_name)}")
    image_path = path.parent / image_name
    pixels = _read_image(image_path, path)
    grid = GridSpec((ox, oy), resolution, pixels.shape[:2])
    ros_map = RosMap(pixels, grid, mode, bool(negate), occupied, free)
    if mode == "raw":
        values = ros_map.ros_values()
        bad = (values < -1) | (values > 100)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise RosMapError(
                path,
                f"image ({image_path})",
                f"mode raw: the pixel at row {pixels.shape[0] - 1 - r}, column {c} (row 0 = top) is ROS value "
                f"{int(values[r, c])}; a raw map holds -1 (pixel 255) or 0..100 only "
                f"({int(bad.sum())} pixels are outside; use mode trinary or scale for a map_saver image)",
            )
    return ros_map


def _read_image(image_path: Path, yaml_path: Path) -> np.ndarray:
    """The image as uint8 ``(rows, cols[, C])``, flipped to row 0 = lowest ``y``."""
    field = f"image ({image_path})"
    try:
        with open_image(image_path, error=RosMapError, source=str(yaml_path), field=field) as img:
            img.load()
            if img.mode == "P":
                img = img.convert("RGBA" if "transparency" in img.info else "RGB")
            elif img.mode == "1":
                img = img.convert("L")
            if img.mode not in ("L", "LA", "RGB", "RGBA"):
                raise RosMapError(
                    yaml_path, field, f"unsupported image mode {img.mode!r} (need 8-bit grey/RGB(A))"
                )
            pixels = np.asarray(img, dtype=np.uint8)
    except RosMapError:
        raise
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, ValueError, SyntaxError) as e:
        raise RosMapError(yaml_path, field, f"unreadable or corrupt image ({e})") from None
    return np.ascontiguousarray(pixels[::-1])


def write_ros_map(yaml_path: str | os.PathLike[str], ros_map: RosMap, image: str | None = None) -> Path:
    """Write ``ros_map`` as a map_server YAML file plus image; returns the image path.

    ``image`` is the image file name relative to the YAML folder (default: the YAML name with ``.pgm``, or
    ``.png`` when the image has colour or alpha channels); its suffix picks the format (``.pgm`` binary P5 for
    grey images, or ``.png``). Both files are written atomically and the image first; if the YAML cannot be
    written, a newly created image is removed again.
    """
    path = Path(yaml_path)
    if image is None:
        image = path.with_suffix(".pgm" if ros_map.image.ndim == 2 else ".png").name
    image_path = path.parent / image
    suffix = image_path.suffix.lower()
    rows_top_first = ros_map.image[::-1]
    if suffix == ".pgm":
        if ros_map.image.ndim != 2:
            raise ValueError(f"write_ros_map: {image_path}: PGM holds grey images only; use a .png name")
        h, w = rows_top_first.shape
        data = f"P5\n{w} {h}\n255\n".encode() + np.ascontiguousarray(rows_top_first).tobytes()
    elif suffix == ".png":
        buf = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(rows_top_first)).save(buf, format="PNG")
        data = buf.getvalue()
    else:
        raise ValueError(f"write_ros_map: {image_path}: image must end in .pgm or .png")
    g = ros_map.grid
    doc = {
        "image": image,
        "mode": ros_map.mode,
        "resolution": g.resolution,
        "origin": [g.origin[0], g.origin[1], 0.0],
        "negate": int(ros_map.negate),
        "occupied_thresh": ros_map.occupied_thresh,
        "free_thresh": ros_map.free_thresh,
    }
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    existed = image_path.exists()
    atomic_write_bytes(image_path, data)
    try:
        atomic_write_text(path, text)
    except BaseException:
        if not existed:
            image_path.unlink(missing_ok=True)
        raise
    return image_path
