"""Every file the package reads goes through one bounded reader (uncertnav_env.safe_io): ROS maps, world, goals,
sweep and checkpoint files fail with an error naming the file, never hang or run out of memory; images are
limited in pixels before decoding."""

from __future__ import annotations

import ast
import struct
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from uncertnav_env import safe_io
from uncertnav_env.cli.evaluation_options import parse_env_kwargs
from uncertnav_env.mapping import RosMapError, read_ros_map
from uncertnav_env.rl.checkpoints import CheckpointError, checkpoint_dir
from uncertnav_env.sweep.spec import SweepFileError, load_sweep
from uncertnav_env.validate import is_int
from uncertnav_env.world.fileformat import WorldFileError, load_goals
from uncertnav_env.world.loader import load_world

PACKAGE = Path(__file__).resolve().parent.parent / "uncertnav_env"
MAP_FIELDS = "image: m.pgm\nresolution: 0.05\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
GOALS = "format: uncertnav-goals\nversion: 1\ngoals: [{name: a, xy: [0.1, 0.1]}, {name: b, xy: [0.3, 0.3]}]\n"
WORLD = (
    "format: uncertnav-world\nversion: 1\nname: v\nstart: {xy: [1, 1]}\ngoals: [{name: g, xy: [9, 7]}]\n"
    "obstacles: [{kind: wall, points: [[0, 0], [10, 0]]}]\n"
)


def _bomb(levels: int = 9, width: int = 10) -> str:
    """A flow-style YAML list whose aliases expand to ``width ** levels`` zeros (a "billion laughs"); its
    outermost list is anchored as ``a{levels - 1}``."""
    nested = f"&a0 [{', '.join(['0'] * width)}]"
    for k in range(1, levels):
        nested = f"&a{k} [{nested}" + f", *a{k - 1}" * (width - 1) + "]"
    return nested


def _run_cli(tmp_path: Path, command: str, *args: str) -> subprocess.CompletedProcess:
    """``uncertnav_env.cli.<command>.main(args)`` in a child limited to 1 GiB of address space (so a reader that
    expands a file ends in MemoryError within seconds instead of swapping the machine), killed after 60 s."""
    code = textwrap.dedent(f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, (2**30, 2**30))
        from uncertnav_env.cli.{command} import main
        sys.exit(main(sys.argv[1:]))
    """)
    return subprocess.run(
        [sys.executable, "-c", code, *args], cwd=tmp_path, capture_output=True, text=True, timeout=60
    )


def _one_line_error(done: subprocess.CompletedProcess, prog: str, *words: str) -> None:
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), done.stderr
    assert all(w in lines[0] for w in words), lines[0]


# ---------------------------------------------------------------------------------------------------------
# ROS maps: the YAML through the bounded reader, short values in messages, images limited in pixels


@pytest.mark.timeout(120)
@pytest.mark.parametrize("command", ["world", "benchmark"])
def test_an_alias_bomb_in_a_ros_map_is_a_one_line_error_not_a_hang(tmp_path, command):
    (tmp_path / "bomb.yaml").write_text(MAP_FIELDS + f"origin: [{_bomb()}, *a8, *a8]\n")  # three entries
    if command == "world":
        done = _run_cli(tmp_path, "world", "from-ros-map", "bomb.yaml", "--out", "w.yaml")
    else:
        (tmp_path / "goals.yaml").write_text(GOALS)
        done = _run_cli(tmp_path, "benchmark", "--slam-map", "bomb.yaml", "--ground-truth", "bomb.yaml",
                        "--goals", "goals.yaml", "--out", "out")  # fmt: skip
    _one_line_error(done, f"uncertnav-{command}", "bomb.yaml: origin[0]: YAML aliases expand to", "limit")


@pytest.mark.timeout(60)
def test_a_ros_map_yaml_linked_to_dev_zero_is_a_one_line_error(tmp_path):
    (tmp_path / "zero.yaml").symlink_to("/dev/zero")
    done = _run_cli(tmp_path, "world", "from-ros-map", "zero.yaml", "--out", "w.yaml")
    _one_line_error(done, "uncertnav-world", "zero.yaml: <file>: larger than the limit of 16777216 bytes")


@pytest.mark.parametrize(
    ("field", "value"),
    [("origin", "[" + ", ".join(["0.5"] * 20_000) + "]"), ("resolution", "'" + "x" * 50_000 + "'")],
    ids=["origin", "resolution"],
)
def test_ros_map_errors_show_the_value_short(tmp_path, field, value):
    fields = {"origin": "[0.0, 0.0, 0.0]", "resolution": "0.05"} | {field: value}
    path = tmp_path / "m.yaml"
    path.write_text(
        MAP_FIELDS.replace("resolution: 0.05\n", "") + "".join(f"{k}: {v}\n" for k, v in fields.items())
    )
    with pytest.raises(RosMapError) as err:
        read_ros_map(path)
    message = str(err.value)
    assert err.value.field == field and str(path) in message
    assert len(message) < len(str(path)) + 300, message[:500]


def _png_header(width: int, height: int) -> bytes:
    """A grey PNG that claims ``width x height`` pixels and holds none (a few dozen bytes)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b"")
    )


@pytest.mark.parametrize(
    ("image", "content"),
    [("huge.png", _png_header(20_000, 20_000)), ("huge.pgm", b"P5\n20000 20000\n255\n\x00\x00\x00\x00")],
    ids=["png", "pgm"],
)
def test_an_image_beyond_the_pixel_limit_names_the_file_its_size_and_how_to_raise_it(
    tmp_path, monkeypatch, image, content
):
    monkeypatch.delenv(safe_io.IMAGE_PIXELS_ENV, raising=False)
    (tmp_path / image).write_bytes(content)
    path = tmp_path / "m.yaml"
    path.write_text(MAP_FIELDS.replace("m.pgm", image) + "origin: [0.0, 0.0, 0.0]\n")
    with pytest.raises(RosMapError) as err:
        read_ros_map(path)
    message = str(err.value)
    assert str(path) in message and image in err.value.field
    assert "20000 x 20000 pixels" in message and "limit of 67,108,864 pixels" in message
    assert safe_io.IMAGE_PIXELS_ENV in message


def test_the_environment_variable_sets_the_image_limit_over_pillows_own(tmp_path, monkeypatch):
    Image.fromarray(np.full((4, 4), 254, np.uint8)).save(tmp_path / "m.png")
    path = tmp_path / "m.yaml"
    path.write_text(MAP_FIELDS.replace("m.pgm", "m.png") + "origin: [0.0, 0.0, 0.0]\n")
    monkeypatch.setenv(safe_io.IMAGE_PIXELS_ENV, "15")
    with pytest.raises(RosMapError, match=r"4 x 4 pixels \(16\), more than the limit of 15 pixels"):
        read_ros_map(path)
    monkeypatch.setenv(safe_io.IMAGE_PIXELS_ENV, "16")
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 4)  # Pillow alone refuses more than 2 x 4 pixels
    assert read_ros_map(path).grid.shape == (4, 4)
    assert Image.MAX_IMAGE_PIXELS == 4  # lifted only while the header was read
    monkeypatch.setenv(safe_io.IMAGE_PIXELS_ENV, "lots")
    with pytest.raises(ValueError, match=f"{safe_io.IMAGE_PIXELS_ENV}='lots': expected a whole number"):
        read_ros_map(path)


def test_a_map_image_that_is_no_regular_file_is_named(tmp_path):
    (tmp_path / "m.pgm").symlink_to("/dev/zero")
    path = tmp_path / "m.yaml"
    path.write_text(MAP_FIELDS + "origin: [0.0, 0.0, 0.0]\n")
    with pytest.raises(RosMapError, match=r"image \(.*m.pgm\): not a regular file"):
        read_ros_map(path)


# ---------------------------------------------------------------------------------------------------------
# The other files: one reader, the same limits and messages


def test_every_reader_keeps_the_size_limit(tmp_path, monkeypatch):
    monkeypatch.setattr(safe_io, "MAX_FILE_BYTES", 64)
    big = "# " + "x" * 100 + "\n"
    cases = [
        (lambda p: load_world(p, check_reachable=False), WorldFileError, "w.yaml", WORLD),
        (load_goals, WorldFileError, "goals.yaml", GOALS),
        (load_sweep, SweepFileError, "sweep.yaml", "worlds: [teaching_room]\nseeds: [0]\n"),
        (read_ros_map, RosMapError, "m.yaml", MAP_FIELDS),
        (lambda p: checkpoint_dir(p.parent.parent), CheckpointError, "run/checkpoints/latest.json", "{}"),
    ]
    for read, error, name, text in cases:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(big + text)
        with pytest.raises(error, match=f"{path}: .*larger than the limit of 64 bytes"):
            read(path)


def test_an_alias_bomb_in_an_env_option_is_an_error_naming_the_option():
    with pytest.raises(ValueError, match="--env-kwarg goal_distance: .*YAML aliases expand"):
        parse_env_kwargs([f"goal_distance={_bomb()}"])


def test_a_yaml_value_no_constructor_accepts_names_the_file(tmp_path):
    path = tmp_path / "w.yaml"
    path.write_text(WORLD.replace("name: v", "name: v\ndescription: 2020-02-30"))
    with pytest.raises(WorldFileError, match=f"{path}: <yaml>: not valid YAML: day is out of range"):
        load_world(path, check_reachable=False)


@pytest.mark.parametrize(
    ("read", "error", "text"),
    [
        (lambda p: load_world(p, check_reachable=False), WorldFileError, WORLD),
        (load_goals, WorldFileError, GOALS),
        (
            load_sweep,
            SweepFileError,
            "format: uncertnav-sweep\nversion: 1\nworlds: [teaching_room]\nseeds: [0]\n",
        ),
    ],
    ids=["world", "goals", "sweep"],
)
def test_version_true_is_not_version_1(tmp_path, read, error, text):
    path = tmp_path / "f.yaml"
    path.write_text(text.replace("version: 1", "version: true"))
    with pytest.raises(error, match=f"{path}: version: .*True") as err:
        read(path)
    assert err.value.field_path == "version"


def test_is_int_refuses_bools_and_takes_numpy_integers_on_request():
    assert is_int(3) and not is_int(True) and not is_int(3.0) and not is_int("3")
    assert not is_int(np.int64(3)) and is_int(np.int64(3), numpy=True)
    assert not is_int(np.bool_(True), numpy=True)


# ---------------------------------------------------------------------------------------------------------
# The rule itself: no module parses YAML, JSON or images around the bounded reader

YAML_READERS = {"load", "safe_load", "full_load", "unsafe_load", "load_all", "safe_load_all", "full_load_all",
                "unsafe_load_all", "compose", "compose_all", "parse", "scan"}  # fmt: skip


def _direct_reads(tree: ast.AST) -> list[tuple[int, str]]:
    """``(line, call)`` of every YAML/JSON parse or Pillow open in ``tree`` (a JSON round trip
    ``json.loads(json.dumps(x))``, which copies data in memory, excepted)."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module in ("yaml", "json", "PIL.Image"):
            names = [a.name for a in node.names]
            bad = [n for n in names if n in YAML_READERS | {"loads", "open"} or n.endswith("Loader")]
            found += [(node.lineno, f"from {node.module} import {n}") for n in bad]
        if not (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)):
            continue
        module, name = node.value.id, node.attr
        if module == "yaml" and (name in YAML_READERS or name.endswith("Loader")):
            found.append((node.lineno, f"yaml.{name}"))
        elif module == "json" and name in ("load", "loads"):
            found.append((node.lineno, f"json.{name}"))
        elif module == "Image" and name == "open":
            found.append((node.lineno, "Image.open"))
    for node in ast.walk(tree):  # json.loads(json.dumps(...)) copies data: not a read
        if (
            isinstance(node, ast.Call)
            and ast.unparse(node.func) == "json.loads"
            and node.args
            and isinstance(node.args[0], ast.Call)
            and ast.unparse(node.args[0].func) == "json.dumps"
        ):
            found.remove((node.lineno, "json.loads"))
    return found


def test_no_module_parses_yaml_json_or_images_around_the_bounded_reader():
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{line}: {call}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if path.name != "safe_io.py"
        for line, call in _direct_reads(ast.parse(path.read_text(encoding="utf-8")))
    ]
    assert not found, "read through uncertnav_env.safe_io instead:\n" + "\n".join(found)
    assert _direct_reads(
        ast.parse((PACKAGE / "safe_io.py").read_text(encoding="utf-8"))
    )  # the scan sees them


def test_binary_reads_are_bounded_too(tmp_path, monkeypatch):
    """Weights files, a checkpoint's pickled statistics and zip archives (datasets, SB3 models) have limits."""
    from uncertnav_env.estimator_training.collect import DatasetError, load_dataset
    from uncertnav_env.models.estimators import WeightsFileError, load_estimator_file

    weights = tmp_path / "laplace.pt"
    weights.write_bytes(b"\0" * 4096)
    monkeypatch.setattr(safe_io, "MAX_BINARY_BYTES", 1024)
    monkeypatch.setattr("uncertnav_env.models.estimators.MAX_BINARY_BYTES", 1024)
    with pytest.raises(
        WeightsFileError, match=r"laplace\.pt: 4096 bytes, larger than the limit of 1024 bytes"
    ):
        load_estimator_file(weights)

    dataset = tmp_path / "train.npz"  # 64 MB of zeros compress to about 60 kB: a small zip bomb
    np.savez_compressed(dataset, x=np.zeros(16 * 2**20, np.float32))
    assert dataset.stat().st_size < 2**20
    monkeypatch.setattr(safe_io, "MAX_ARCHIVE_BYTES", 2**20)
    with pytest.raises(
        DatasetError,
        match=r"train\.npz: not a readable \.npz file \(unpacks to \d+ bytes, more than the limit of 1048576",
    ):
        load_dataset(dataset)
    (tmp_path / "not.npz").write_bytes(b"PK but not a zip")
    with pytest.raises(
        DatasetError, match=r"not\.npz: not a readable \.npz file \(not a readable zip archive"
    ):
        load_dataset(tmp_path / "not.npz")


def test_is_number_refuses_bools_and_numbers_beyond_the_float_range():
    from uncertnav_env.validate import is_number

    assert is_number(1) and is_number(2.5) and not is_number(True) and not is_number("1")
    assert not is_number(float("nan")) and is_number(float("nan"), finite=False)
    assert not is_number(10**400) and is_number(10**400, finite=False)  # JSON can write such an int
    assert not is_number(np.float32(1.0)) and is_number(np.float32(1.0), numpy=True)
