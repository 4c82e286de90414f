"""Bounded reading of every file the package reads: YAML and JSON documents, text, and images.

A hostile or mistaken file (a "billion laughs" alias bomb, a link to ``/dev/zero``, a 438 kB PNG that claims
20000 x 20000 pixels) fails here with an error that names the file, instead of hanging the program or ending in
a ``MemoryError`` traceback. The limits:

* :data:`MAX_FILE_BYTES`: a file holds at most 16 MiB; reading stops one byte past it (a device never ends).
* :data:`MAX_YAML_NODES`: a YAML document holds at most 2,000,000 nodes once its aliases are copied out, and no
  alias may refer to the node containing it; the check runs in time linear in the file.
* Nesting: deeper than about 1,000 levels is an error (libyaml's limit; Python's recursion limit for JSON and
  the pure-Python YAML parser).
* :data:`MAX_IMAGE_PIXELS`: an image holds at most 8192 x 8192 pixels (width times height), checked from its
  header before any pixel is decoded; the environment variable ``UNCERTNAV_MAX_IMAGE_PIXELS`` raises (or
  lowers) it, e.g. ``UNCERTNAV_MAX_IMAGE_PIXELS=400000000 uncertnav-world from-ros-map big.yaml ...``.

Each reader takes ``error``, the exception class (or any callable) built as ``error(source, field, message)``
and raised on bad input, so a world file fails with a ``WorldFileError`` and a ROS map with a ``RosMapError``;
the field is ``<file>`` (cannot read, too big, not UTF-8), ``<yaml>`` or ``<json>`` (cannot parse, too many
nodes, too deep), or the path of the field an alias bomb sits in. Writers are elsewhere
(:mod:`uncertnav_env.atomic`).
"""

from __future__ import annotations

import json
import os
import threading
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

if TYPE_CHECKING:
    from PIL import Image

MAX_FILE_BYTES = 16 * 2**20
"""Largest file read [bytes] (16 MiB; a 50,000-block world file is about 5 MiB)."""
MAX_YAML_NODES = 2_000_000
"""Most YAML nodes a file may hold once its aliases are expanded (stops "billion laughs" alias bombs)."""
MAX_IMAGE_PIXELS = 8192 * 8192
"""Most pixels (width x height) of an image read; the environment variable :data:`IMAGE_PIXELS_ENV`
overrides it. Below Pillow's own warning limit, so a map that passes never warns."""
MAX_BINARY_BYTES = 256 * 2**20
"""Largest binary file read whole [bytes]: a weights file (the shipped ones are below 1.5 MiB) or a
checkpoint's pickled normalisation statistics (256 MiB)."""
MAX_ARCHIVE_BYTES = 8 * 2**30
"""Most bytes a zip archive (a dataset ``.npz``, an SB3 ``model.zip``) may unpack to, counted from its
directory before anything is unpacked (stops zip bombs; a 120k-scan recording unpacks to about 130 MB)."""
IMAGE_PIXELS_ENV = "UNCERTNAV_MAX_IMAGE_PIXELS"
"""The environment variable that sets the image limit: a whole number of pixels >= 1."""

ErrorFactory = Callable[[str, str, str], Exception]
"""Builds the exception to raise from ``(source, field, message)``."""


class FileFormatError(ValueError):
    """A file cannot be read or parsed within the limits; the message names the file and the field."""

    def __init__(self, source: str, field_path: str, message: str):
        self.source, self.field_path = source, field_path
        super().__init__(f"{source}: {field_path}: {message}")


def read_bytes(path: Any, *, limit: int | None = None, error: ErrorFactory = FileFormatError) -> bytes:
    """The content of ``path`` (a :class:`~pathlib.Path` or an :mod:`importlib.resources` file), at most
    ``limit`` bytes (default :data:`MAX_FILE_BYTES`); a folder, an unreadable file or a bigger one is an
    ``error`` at ``<file>``."""
    source, limit = str(path), MAX_FILE_BYTES if limit is None else limit
    if isinstance(path, Path) and path.is_dir():
        raise error(source, "<file>", "is a directory, not a file")
    try:
        size = path.stat().st_size if isinstance(path, Path) else None
        if size is not None and size > limit:
            raise error(source, "<file>", f"{size} bytes, larger than the limit of {limit} bytes")
        with path.open("rb") as fh:
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise error(source, "<file>", f"cannot read: {exc.strerror or exc}") from exc
    if len(raw) > limit:
        raise error(source, "<file>", f"larger than the limit of {limit} bytes")
    return raw


def check_archive(path: Path, *, limit: int | None = None, error: ErrorFactory = FileFormatError) -> None:
    """Raise ``error`` unless ``path`` is a regular zip file whose members unpack to at most ``limit`` bytes in
    all (default :data:`MAX_ARCHIVE_BYTES`), read from its directory before anything is unpacked."""
    import zipfile

    source, limit = str(path), MAX_ARCHIVE_BYTES if limit is None else limit
    if not path.is_file():
        raise error(source, "<file>", "is not a regular file")
    try:
        with zipfile.ZipFile(path) as archive:
            unpacked = sum(member.file_size for member in archive.infolist())
    except (OSError, zipfile.BadZipFile) as exc:
        raise error(source, "<file>", f"not a readable zip archive ({exc})") from exc
    if unpacked > limit:
        raise error(source, "<file>", f"unpacks to {unpacked} bytes, more than the limit of {limit} bytes")


def read_text(path: Any, *, error: ErrorFactory = FileFormatError) -> str:
    """:func:`read_bytes` decoded as UTF-8; other bytes are an ``error`` at ``<file>`` naming the offset."""
    raw = read_bytes(path, error=error)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            str(path), "<file>", f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        ) from exc


def read_yaml_file(path: Any, *, error: ErrorFactory = FileFormatError) -> Any:
    """The YAML document in ``path`` (:func:`read_text`, then :func:`parse_yaml`)."""
    return parse_yaml(read_text(path, error=error), str(path), error=error)


def read_json_file(path: Any, *, error: ErrorFactory = FileFormatError) -> Any:
    """The JSON document in ``path`` (:func:`read_text`, then :func:`parse_json`)."""
    return parse_json(read_text(path, error=error), str(path), error=error)


def parse_json(text: str, source: str, *, error: ErrorFactory = FileFormatError) -> Any:
    """The JSON document ``text`` read from ``source``; malformed or too deep is an ``error`` at ``<json>``."""
    try:
        return json.loads(text)
    except RecursionError as exc:
        raise error(source, "<json>", "nested too deeply") from exc
    except ValueError as exc:  # JSONDecodeError, or an integer of more than 4300 digits
        raise error(source, "<json>", f"not valid JSON: {exc}") from exc


def parse_yaml(text: str, source: str, *, error: ErrorFactory = FileFormatError) -> Any:
    """The YAML document ``text`` read from ``source``, safely (plain data only) and within the limits.

    Text that is a JSON document (what :func:`~uncertnav_env.world.fileformat.save_world` writes for big worlds) is read
    with the :mod:`json` parser: JSON is a subset of YAML, has no aliases, and a 12k-solid world parses in
    0.05 s instead of seconds. Malformed YAML, a bad value (``2020-02-30``) or nesting too deep is an ``error``
    at ``<yaml>``; aliases that expand beyond :data:`MAX_YAML_NODES` name the field they sit in."""
    if text.lstrip()[:1] == "{":  # a JSON document is YAML too; json reads it 50 times faster (big worlds)
        try:
            return json.loads(text)
        except RecursionError as exc:
            raise error(source, "<yaml>", "nested too deeply") from exc
        except ValueError:
            pass  # a YAML flow mapping, not JSON: the YAML parser reads it (or names the error)
    loader = _YamlLoader(text)
    try:
        node = _yaml_step(loader.get_single_node, source, error)
        if node is None:
            return None
        if "*" in text:  # an alias needs a "*": files without one cannot expand
            _check_expansion(node, source, error)
        return _yaml_step(lambda: loader.construct_document(node), source, error)
    finally:
        loader.dispose()


_YamlLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _yaml_step(step: Callable[[], Any], source: str, error: ErrorFactory) -> Any:
    """``step()`` of the YAML loader, its errors turned into an ``error`` at ``<yaml>``."""
    try:
        return step()
    except RecursionError as exc:
        raise error(source, "<yaml>", "nested too deeply") from exc
    except (yaml.YAMLError, ValueError) as exc:  # ValueError: a date that does not exist, a 5000-digit int
        raise error(source, "<yaml>", f"not valid YAML: {_one_line(exc)}") from exc


def _one_line(exc: Exception) -> str:
    """A YAML error in one line: ``context; problem at line L, column C`` (PyYAML's own text spans lines)."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        return "; ".join(p for p in (exc.context, exc.problem) if p) + where
    return " ".join(str(exc).split())


def _check_expansion(root: yaml.Node, source: str, error: ErrorFactory) -> None:
    """Raise an ``error`` when the YAML node graph rooted at ``root`` expands (aliases copied out) to more than
    :data:`MAX_YAML_NODES` nodes, or refers to itself; runs in time linear in the distinct nodes."""

    def labelled(node: yaml.Node) -> list[tuple[str, yaml.Node]]:
        if isinstance(node, yaml.MappingNode):
            return [
                (str(k.value) if isinstance(k, yaml.ScalarNode) else "<key>", c)
                for k, v in node.value
                for c in (k, v)
            ]
        return (
            [(f"[{i}]", v) for i, v in enumerate(node.value)] if isinstance(node, yaml.SequenceNode) else []
        )

    def children(node: yaml.Node) -> list[yaml.Node]:
        if isinstance(node, yaml.MappingNode):
            return [c for kv in node.value for c in kv]
        return node.value if isinstance(node, yaml.SequenceNode) else []

    sizes: dict[int, int] = {}
    refs: Counter[int] = Counter()
    open_nodes: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, finished = stack.pop()
        if finished:
            open_nodes.discard(id(node))
            sizes[id(node)] = 1 + sum(sizes[id(c)] for c in children(node))
            continue
        if id(node) in sizes:
            continue
        if id(node) in open_nodes:
            line = node.start_mark.line + 1 if node.start_mark else "?"
            raise error(source, "<yaml>", f"an alias refers to the node containing it (line {line})")
        open_nodes.add(id(node))
        stack.append((node, True))
        for child in children(node):
            refs[id(child)] += 1
            stack.append((child, False))
    if sizes[id(root)] <= MAX_YAML_NODES:
        return
    path, node = "", root
    while True:
        label, child = max(labelled(node), key=lambda lc: sizes[id(lc[1])])
        path += label if label.startswith("[") or not path else f".{label}"
        if refs[id(child)] > 1 or sizes[id(child)] <= MAX_YAML_NODES:
            break
        node = child
    raise error(
        source,
        path or "<yaml>",
        f"YAML aliases expand to {sizes[id(root)]:.3g} nodes, more than the limit of {MAX_YAML_NODES}",
    )


def max_image_pixels() -> int:
    """The image limit [pixels]: :data:`IMAGE_PIXELS_ENV` when set, else :data:`MAX_IMAGE_PIXELS`. A value
    that is no whole number >= 1 is a ValueError naming the variable."""
    raw = os.environ.get(IMAGE_PIXELS_ENV)
    if raw is None:
        return MAX_IMAGE_PIXELS
    try:
        limit = int(raw)
    except ValueError:
        limit = 0
    if limit < 1:
        raise ValueError(
            f"environment variable {IMAGE_PIXELS_ENV}={raw[:40]!r}: expected a whole number >= 1"
        )
    return limit


_PIL_LIMIT = threading.Lock()


@contextmanager
def open_image(
    path: str | os.PathLike[str],
    *,
    error: ErrorFactory = FileFormatError,
    source: str | None = None,
    field: str = "<image>",
) -> Iterator[Image.Image]:
    """The image file ``path`` opened with Pillow (header read, no pixel decoded yet), once its size passed
    :func:`max_image_pixels`; closed on exit. A missing file, one that is no regular file, or a bigger image is
    an ``error(source, field, ...)`` (``source`` defaults to ``path``) naming the size and the variable that
    raises the limit. Pillow's own errors (an unknown format, a corrupt file) propagate.

    Pillow's global size check is lifted while the header is read (under a lock), so that the limit here is
    the one that counts, in both directions."""
    from PIL import Image

    src = str(path) if source is None else source
    file = Path(path)
    if not file.is_file():
        raise error(src, field, "not a regular file" if file.exists() else "image file not found")
    try:
        limit = max_image_pixels()
    except ValueError as exc:
        raise error(src, field, str(exc)) from None
    with _PIL_LIMIT:
        saved, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None
        try:
            img = Image.open(file)
        finally:
            Image.MAX_IMAGE_PIXELS = saved
    with img:
        width, height = img.size
        if width * height > limit:
            raise error(
                src,
                field,
                f"{width} x {height} pixels ({width * height:,}), more than the limit of {limit:,} pixels "
                f"(set the environment variable {IMAGE_PIXELS_ENV} to raise it)",
            )
        yield img
