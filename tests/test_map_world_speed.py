"""Big map-derived worlds load fast without changing what they are: the rasteriser's path for axis-aligned
rectangles (every block of a converted map) marks exactly the cells the per-solid GEOS path marks, without a
GEOS call per solid; the world file's blocks skip the field-by-field reader and give the same solids (bad ones
still get its messages); and the benchmark of a map rotated against its grid (benchmarks/map_world_speed.py)
runs end to end. No timings are asserted here."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import write_ros_map
from uncertnav_env.world import fileformat, raster
from uncertnav_env.world.from_map import from_ros_map
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.model import Solid, rectangle
from uncertnav_env.world.reachability import reachability

BENCHMARK = Path(__file__).resolve().parent.parent / "benchmarks" / "map_world_speed.py"


def _benchmark():
    spec = importlib.util.spec_from_file_location("benchmark_map_world_speed", BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def per_solid(solids, grid: GridSpec, grow: float) -> np.ndarray:
    """The cells whose centre lies in a grown solid, one GEOS test per solid (the general path)."""
    mask = np.zeros(grid.shape, dtype=bool)
    for _, rows, cols, hit in raster._solid_cells(solids, grid, grow, "centres"):
        mask[rows, cols] |= hit
    return mask


def block(x0, y0, x1, y1, start=0, k=0):
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
    return Solid(np.roll(corners, -start, axis=0), "concrete", 0.0, 1.0, k, "block")


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.sampled_from([0.0, 0.05, 0.175, 0.18, 0.2, 0.23]),
    st.sampled_from([0.025, 0.05, 0.1]),
    st.sampled_from([(0.0, 0.0), (-0.355, 0.025), (0.0125, -0.3)]),
)
def test_rectangles_mark_the_cells_the_per_solid_path_marks(seed, grow, res, origin):
    """Random rectangles snapped to the cell size, its halves or quarters (so cell centres fall exactly on
    grown edges and at exact corner distances), in any vertex order, partly or wholly off the grid, mixed with
    rotated rectangles (the general path)."""
    rng = np.random.default_rng(seed)
    grid = GridSpec(origin, res, (50, 60))
    solids = []
    for k in range(30):
        snap = res * float(rng.choice([1.0, 0.5, 0.25]))
        x0, y0 = np.round(rng.uniform(-0.6, res * 60 + 0.6, 2) / snap) * snap + origin
        w, h = np.maximum(np.round(rng.uniform(0.0, 1.0, 2) / snap), 1) * snap
        if rng.random() < 0.15:
            solids.append(
                Solid(rectangle((x0, y0), (w, h), rng.uniform(0.1, 3.0)), "wood", 0.0, 1.0, k, "top")
            )
        else:
            solids.append(block(x0, y0, x0 + w, y0 + h, int(rng.integers(4)), k))
    np.testing.assert_array_equal(
        raster.rasterize_solids(solids, grid, grow, cells="centres"), per_solid(solids, grid, grow)
    )


def test_only_axis_aligned_rectangles_take_the_rectangle_path():
    square = block(0.0, 0.0, 1.0, 2.0, start=1)
    clockwise = Solid(square.polygon[::-1].copy(), "concrete", 0.0, 1.0, 1, "block")
    tilted = Solid(rectangle((0.0, 0.0), (1.0, 2.0), 1e-3), "concrete", 0.0, 1.0, 2, "block")
    bowtie = Solid(
        np.array([[0.0, 0.0], [1.0, 2.0], [1.0, 0.0], [0.0, 2.0]]), "concrete", 0.0, 1.0, 3, "block"
    )
    triangle = Solid(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), "concrete", 0.0, 1.0, 4, "block")
    ordered, boxes = raster._split_rectangles([tilted, square, bowtie, clockwise, triangle])
    assert ordered[:2] == [square, clockwise] and set(ordered[2:]) == {tilted, bowtie, triangle}
    np.testing.assert_array_equal(boxes, [[0.0, 0.0, 1.0, 2.0]] * 2)


def test_a_map_world_rotated_against_its_grid_keeps_its_reachability_and_needs_no_geos_call_per_block(
    tmp_path, monkeypatch
):
    """A small synthetic map rotated by 20 degrees (staircase walls, hundreds of blocks): the reachability
    raster is the per-solid one, and GEOS tests only the rare centres on a grown block's boundary."""
    slam, invisible = _benchmark().rotated_maps(3, (160, 240), 20.0)
    write_ros_map(tmp_path / "slam.yaml", slam)
    write_ros_map(tmp_path / "invisible.yaml", invisible)
    world = from_ros_map(tmp_path / "slam.yaml", tmp_path / "invisible.yaml")
    solids = world.collidable_solids(1.2)
    assert len(solids) > 300
    reach = reachability(world)
    np.testing.assert_array_equal(reach.free, ~per_solid(solids, reach.grid, 0.18))
    calls = []
    contains = shapely.contains_xy
    monkeypatch.setattr(shapely, "contains_xy", lambda *a, **k: calls.append(1) or contains(*a, **k))
    raster.rasterize_solids(solids, reach.grid, 0.18, cells="centres")
    assert len(calls) <= 1  # one vectorised call for all boundary centres, if any (one per solid before)


def test_the_built_in_floors_keep_their_reachability_rasters():
    for name in ("university_floor", "office_floor3", "teaching_room"):
        world = load_world(name)
        for grow, res in ((0.18, 0.05), (0.23, 0.1)):
            reach = reachability(world, grow, res)
            solids = world.collidable_solids(1.2)
            np.testing.assert_array_equal(reach.free, ~per_solid(solids, reach.grid, grow), err_msg=name)


def test_rotating_by_zero_degrees_keeps_the_synthetic_maps():
    from uncertnav_env.world.from_map import synthetic_slam_maps

    slam, invisible = _benchmark().rotated_maps(1, (120, 160), 0.0)
    original, glass = synthetic_slam_maps(np.random.default_rng(1), (120, 160))
    np.testing.assert_array_equal(slam.ros_values(), original.ros_values())
    np.testing.assert_array_equal(invisible.ros_values(), glass.ros_values())
    turned, _ = _benchmark().rotated_maps(1, (120, 160), 20.0)
    values = turned.ros_values()
    assert values.shape == (167, 191) and values[0, 0] == -1 and values[-1, -1] == -1  # corners: unknown


@pytest.mark.timeout(120)
def test_the_benchmark_runs_end_to_end_and_judges_both_targets(tmp_path, capsys):
    out = tmp_path / "speed.json"
    result = _benchmark().main(
        ["--shape", "120", "160", "--steps", "50", "--repeats", "1", "--angle", "20", "--out", str(out)]
    )
    assert json.loads(out.read_text()) == json.loads(json.dumps(result))
    run = result["worlds"][0]["runs"]["idle"]
    assert set(run["targets"]) == {"load_s", "env_steps_per_s"}
    assert all(isinstance(t["met"], bool) for t in run["targets"].values())
    assert set(run["load"]["parts"]) == {"read_and_check_file_s", "reachability_s", "physics_s", "lidar_s"}
    assert result["worlds"][0]["solids"] > 100 and run["steps"]["env_steps_per_s"]["best"] > 0
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(SystemExit) as refused:
        _benchmark().main(["--out", str(folder)])
    assert refused.value.code == 2 and "is a folder" in capsys.readouterr().err


def _rows(world):
    return [(s.polygon.tolist(), s.material, s.z_min, s.z_max, s.obstacle, s.part) for s in world.solids]


def test_map_blocks_are_read_as_the_field_by_field_reader_reads_them(tmp_path, monkeypatch):
    """The blocks of a converted map (and rectangles in either winding, starting with either edge) skip the
    field-by-field reader and give the same solids; anything unusual takes that reader and its messages."""
    slam, invisible = _benchmark().rotated_maps(2, (120, 160), 20.0)
    write_ros_map(tmp_path / "slam.yaml", slam)
    write_ros_map(tmp_path / "invisible.yaml", invisible)
    spec = dict(from_ros_map(tmp_path / "slam.yaml", tmp_path / "invisible.yaml").spec)
    rectangle_ = [[1.0, 1.0], [2.0, 1.0], [2.0, 3.0], [1.0, 3.0]]
    spec["obstacles"] = spec["obstacles"] + [
        {"kind": "block", "polygon": rectangle_[::-1], "height": 2, "material": "wood", "z_min": 0.7},
        {"kind": "block", "polygon": rectangle_[1:] + rectangle_[:1]},
        {"kind": "block", "polygon": [[1.0, 1.0], [2.0, 1.0], [2.5, 3.0], [1.0, 3.0]]},  # not a rectangle
    ]
    fields = []
    read = fileformat._Fields.__init__
    monkeypatch.setattr(
        fileformat._Fields, "__init__", lambda self, *a: fields.append(a[2]) or read(self, *a)
    )
    fast = fileformat.world_from_dict(spec, "map")
    assert [w for w in fields if w.startswith("obstacles")] == [f"obstacles[{len(spec['obstacles']) - 1}]"]
    monkeypatch.setattr(fileformat, "_map_block", lambda raw, idx: None)
    assert _rows(fast) == _rows(fileformat.world_from_dict(spec, "map"))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"height": -1}, "obstacles[0].height: expected a positive number, got -1"),
        ({"height": True}, "obstacles[0].height: expected a finite number, got True"),
        ({"z_min": 3.0}, "obstacles[0].z_min: must be in [0, height=2.5), got 3.0"),
        ({"material": "plastic"}, "obstacles[0].material: unknown material 'plastic'"),
        ({"colour": "red"}, "obstacles[0].colour: unknown field"),
        ({"polygon": [[0.0, 0.0], [2000.0, 0.0], [2000.0, 1.0], [0.0, 1.0]]}, "coordinate 2000.0 is beyond"),
        ({"polygon": [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]}, "obstacles[0].polygon: not a simple polygon"),
    ],
)  # fmt: skip
def test_a_bad_block_is_still_named_by_the_field_by_field_reader(change, message):
    block_ = {"kind": "block", "polygon": [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], "height": 2.5}
    spec = {"format": "uncertnav-world", "version": 1, "name": "w", "start": {"xy": [5.0, 5.0]},
            "goals": [{"name": "g", "xy": [5.0, 5.0]}], "obstacles": [{**block_, **change}]}  # fmt: skip
    with pytest.raises(fileformat.WorldFileError, match=re.escape(message)):
        fileformat.world_from_dict(spec, "w")


def test_map_blocks_count_towards_the_solids_limit(monkeypatch):
    monkeypatch.setattr(fileformat, "MAX_SOLIDS", 5)
    blocks = [
        {"kind": "block", "polygon": [[x, 0.0], [x + 0.5, 0.0], [x + 0.5, 1.0], [x, 1.0]]} for x in range(8)
    ]
    spec = {"format": "uncertnav-world", "version": 1, "name": "w", "start": {"xy": [5.0, 5.0]},
            "goals": [{"name": "g", "xy": [5.0, 5.0]}], "obstacles": blocks}  # fmt: skip
    with pytest.raises(
        fileformat.WorldFileError, match=re.escape("obstacles[5]: the world exceeds the limit of 5")
    ):
        fileformat.world_from_dict(spec, "w")
