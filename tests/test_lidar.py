"""Lidar and ray-casting kernel against a brute-force shapely reference, plus the sensor's documented cues."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from uncertnav_env.mapping.rosmap import write_ros_map
from uncertnav_env.sensing.lidar import GRID_CELL_SIZE, Lidar, LidarConfig
from uncertnav_env.sensing.raycast import (
    COLLIDABLE,
    MIN_CELL_SIZE,
    OPAQUE,
    SPECULAR,
    adaptive_cell_size,
    build_segment_grid,
    cast_scan,
    merge_collinear,
    stack_grids,
)
from uncertnav_env.world.fileformat import world_from_dict
from uncertnav_env.world.from_map import from_ros_map, synthetic_slam_maps
from uncertnav_env.world.loader import available_worlds, load_world
from uncertnav_env.world.model import World

ROBOT_HEIGHT = 1.2
ATOL = 2e-5  # float32 outputs of distances up to 10 m
FAST = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def reference_native(world: World, pose: np.ndarray, config: LidarConfig, robot_height: float = ROBOT_HEIGHT):
    """Brute force: each ray as a shapely LineString intersected with every solid edge; per ray the nearest
    intersection among edges the lidar returns from (opaque, or glass within the specular cone) and among
    edges the robot can hit."""
    edges, opaque, specular, collidable = [], [], [], []
    for s in world.solids:
        e = s.edges()
        seen = s.z_min <= config.height <= s.z_max
        edges.append(e)
        opaque += [seen and not s.specular] * len(e)
        specular += [seen and s.specular] * len(e)
        collidable += [s.z_min < robot_height and s.z_max > 0] * len(e)
    edges = np.vstack(edges)
    opaque, specular, collidable = np.array(opaque), np.array(specular), np.array(collidable)
    angles = pose[2] + config.native_angles
    dirs = np.column_stack([np.cos(angles), np.sin(angles)])
    origin = np.asarray(pose[:2], dtype=np.float64)
    rays = shapely.linestrings(
        np.stack([np.broadcast_to(origin, dirs.shape), origin + config.max_range * dirs], 1)
    )
    lines = shapely.linestrings(edges.reshape(-1, 2, 2))
    ray_i, edge_i = shapely.STRtree(lines).query(rays)
    dist = shapely.distance(shapely.Point(origin), shapely.intersection(rays[ray_i], lines[edge_i]))
    e = edges[edge_i, 2:] - edges[edge_i, :2]
    normal = np.column_stack([-e[:, 1], e[:, 0]]) / np.linalg.norm(e, axis=1, keepdims=True)
    incidence = np.arccos(np.clip(np.abs(np.sum(dirs[ray_i] * normal, axis=1)), 0.0, 1.0))
    hit = ~np.isnan(dist)
    sees = hit & (opaque[edge_i] | (specular[edge_i] & (incidence <= config.glass_return_angle)))
    x = np.full(len(angles), config.max_range)
    y = np.full(len(angles), config.max_range)
    np.minimum.at(x, ray_i[sees], dist[sees])
    np.minimum.at(y, ray_i[hit & collidable[edge_i]], dist[hit & collidable[edge_i]])
    return x, y


def pose_in(world: World, margin: float = 1.0):
    """Hypothesis strategy: poses anywhere in the world's bounds (and a margin outside them)."""
    x0, y0, x1, y1 = world.bounds
    return st.tuples(
        st.floats(x0 - margin, x1 + margin, allow_nan=False),
        st.floats(y0 - margin, y1 + margin, allow_nan=False),
        st.floats(-math.pi, math.pi, allow_nan=False),
    ).map(np.array)


def check_against_reference(lidar: Lidar, world: World, pose: np.ndarray) -> None:
    """Native and pooled scans equal the reference. Origins within 1 um of an edge are left to the dedicated
    touching tests: whether a ray starting there meets that edge at 0 depends on rounding (GEOS is exact)."""
    rings = shapely.linearrings([s.polygon for s in world.solids])
    assume(shapely.distance(shapely.Point(pose[:2]), rings).min() > 1e-6)
    cfg = lidar.config
    x_ref, y_ref = reference_native(world, pose, cfg, lidar.robot_height)
    x, y = lidar.native_scan(pose)
    np.testing.assert_allclose(x, x_ref, atol=ATOL, rtol=0)
    np.testing.assert_allclose(y, y_ref, atol=ATOL, rtol=0)
    assert np.all(y <= x)
    pool = cfg.native_beams // cfg.n_beams
    xb, yb = lidar.scan(pose)
    np.testing.assert_allclose(xb, x_ref.reshape(-1, pool).min(axis=1), atol=ATOL, rtol=0)
    np.testing.assert_allclose(yb, y_ref.reshape(-1, pool).min(axis=1), atol=ATOL, rtol=0)


class Loaded:
    """A built-in world and its lidar (short repr: hypothesis prints it with failing examples)."""

    def __init__(self, name: str):
        self.world = load_world(name)
        self.lidar = Lidar(self.world)

    def __repr__(self) -> str:
        return f"Loaded({self.world.name!r})"


@pytest.fixture(scope="module", params=available_worlds())
def builtin(request):
    return Loaded(request.param)


def test_every_builtin_world_is_tested():
    assert "teaching_room" in available_worlds()


@FAST
@given(data=st.data())
def test_matches_shapely_reference_in_builtin_worlds(builtin, data):
    check_against_reference(builtin.lidar, builtin.world, data.draw(pose_in(builtin.world)))


@FAST
@given(seed=st.integers(0, 2**32 - 1), data=st.data())
def test_matches_shapely_reference_in_generated_worlds(seed, data):
    from uncertnav_env.world.generate.office import generate_office

    world = generate_office(np.random.default_rng(seed))
    check_against_reference(Lidar(world), world, data.draw(pose_in(world)))


@FAST
@given(data=st.data(), height=st.floats(0.0, 1.1), angle=st.floats(0.0, math.pi / 2))
def test_matches_reference_for_other_heights_and_specular_angles(data, height, angle):
    world = load_world("teaching_room")
    lidar = Lidar(
        world,
        LidarConfig(n_beams=90, native_beams=360, fov=2 * math.pi, height=height, glass_return_angle=angle),
    )
    check_against_reference(lidar, world, data.draw(pose_in(world, margin=3.0)))


# ---------------------------------------------------------------------------------------------------------
# The kernel itself


def kernel_scan(segments, flags, poses, angles, max_range=10.0, cell=1.0, cos_glass=1.0):
    grid = build_segment_grid(np.asarray(segments, float), np.asarray(flags), cell)
    poses = np.atleast_2d(np.asarray(poses, float))
    dirs = np.column_stack([np.cos(angles), np.sin(angles)])
    x = np.empty((len(poses), len(angles)))
    y = np.empty_like(x)
    no_noise, one_world = np.zeros((0, 0)), np.zeros(0, dtype=np.int64)
    s = stack_grids([grid])
    stack = (s.geometries, s.cell_base, s.cell_start, s.entries)
    assert cast_scan(poses, one_world, dirs, 1, max_range, cos_glass, stack, no_noise, 0.0, x, y) == -1
    return x, y


def test_segment_met_in_an_early_cell_does_not_hide_a_nearer_one():
    """A long segment crossing the ray's first cell is hit far away (t = 4.5); the traversal must go on
    through the cells before that distance and find the short segment at t = 2."""
    long = [0.0, 3.0, 10.0, -2.0]  # y = 3 - x / 2 meets y = 0.5 at x = 5
    short = [2.5, 0.0, 2.5, 1.0]
    for cell in (0.3, 1.0, 4.0, 20.0):
        x, y = kernel_scan(
            [long, short], [OPAQUE | COLLIDABLE] * 2, [0.5, 0.5, 0.0], np.array([0.0]), cell=cell
        )
        assert x[0, 0] == pytest.approx(2.0) and y[0, 0] == pytest.approx(2.0)
        x, _ = kernel_scan([long], [OPAQUE], [0.5, 0.5, 0.0], np.array([0.0]), cell=cell)
        assert x[0, 0] == pytest.approx(4.5)


def test_x_and_y_from_one_traversal_with_separate_flags():
    glass = [3.0, -5.0, 3.0, 5.0]  # specular only (no COLLIDABLE: tests the flags independently)
    top = [2.0, -5.0, 2.0, 5.0]  # collidable only (a table-top edge)
    wall = [6.0, -5.0, 6.0, 5.0]
    segs, flags = [glass, top, wall], [SPECULAR, COLLIDABLE, OPAQUE]
    angles = np.radians([0.0, 5.0, 30.0])
    x, y = kernel_scan(segs, flags, [0.0, 0.0, 0.0], angles, cos_glass=math.cos(math.radians(10)))
    np.testing.assert_allclose(x[0], [3.0, 3.0 / math.cos(angles[1]), 6.0 / math.cos(angles[2])])
    np.testing.assert_allclose(y[0], 2.0 / np.cos(angles))
    x, y = kernel_scan(segs, flags, [0.0, 0.0, 0.0], angles, max_range=1.5)
    np.testing.assert_array_equal(x, 1.5)
    np.testing.assert_array_equal(y, 1.5)


def test_no_segments_and_bad_segment_input():
    x, y = kernel_scan(np.zeros((0, 4)), np.zeros(0, int), [[1.0, 2.0, 0.0], [-50.0, 3.0, 1.0]], np.zeros(3))
    np.testing.assert_array_equal(x, 10.0)
    np.testing.assert_array_equal(y, 10.0)
    with pytest.raises(ValueError, match="flags: expected 1 entries"):
        build_segment_grid(np.zeros((1, 4)), np.zeros(2, int))
    with pytest.raises(ValueError, match="segments: coordinates must be finite"):
        build_segment_grid(np.array([[0.0, 0.0, np.inf, 1.0]]), np.ones(1, int))
    with pytest.raises(ValueError, match="cell_size"):
        build_segment_grid(np.zeros((1, 4)), np.ones(1, int), 0.0)


@settings(max_examples=30, deadline=None)
@given(
    seg=st.lists(st.floats(-5.0, 5.0, allow_nan=False), min_size=4, max_size=4),
    cell=st.sampled_from([0.25, 0.7, 1.0, 3.0]),
)
def test_grid_buckets_each_segment_in_every_cell_it_touches(seg, cell):
    anchor = [-6.0, -6.0, 6.0, 6.0]  # fixes the grid extent
    grid = build_segment_grid(np.array([anchor, seg]), np.array([OPAQUE, OPAQUE]), cell)
    x0, y0, size, nx, ny = grid.geometry
    nx, ny = int(nx), int(ny)
    row = [seg[0], seg[1], seg[2] - seg[0], seg[3] - seg[1]]
    got = {
        c
        for c in range(nx * ny)
        if any(np.allclose(e[:4], row) for e in grid.entries[grid.cell_start[c] : grid.cell_start[c + 1]])
    }
    line = shapely.LineString([seg[:2], seg[2:]]) if seg[:2] != seg[2:] else shapely.Point(seg[:2])
    boxes = [
        shapely.box(x0 + ix * size, y0 + iy * size, x0 + (ix + 1) * size, y0 + (iy + 1) * size)
        for iy in range(ny)
        for ix in range(nx)
    ]
    touched = {c for c, b in enumerate(boxes) if b.intersects(line)}
    assert touched <= got  # every cell the segment touches holds it
    near = {c for c, b in enumerate(boxes) if b.distance(line) <= 1e-5}
    assert got <= near  # and no cell away from it


# ---------------------------------------------------------------------------------------------------------
# The cues of docs/design.md section 1 on hand-built worlds with known distances


def make_world(*obstacles: dict) -> World:
    return world_from_dict(
        {
            "format": "uncertnav-world",
            "version": 1,
            "name": "probe",
            "start": {"xy": [1.0, -1.0]},
            "goals": [{"name": "g", "xy": [1.0, 1.0]}],
            "obstacles": list(obstacles),
        }
    )


def one_beam(world: World, **config) -> Lidar:
    """A lidar with a single beam straight ahead."""
    return Lidar(world, LidarConfig(n_beams=1, native_beams=1, fov=1e-3, **config))


BACK_WALL = {"kind": "wall", "points": [[8, -20], [8, 20]], "thickness": 0.2}  # face at x = 7.9
GLASS = {"kind": "glass", "points": [[5, -5], [5, 5]], "mullion_spacing": 0}  # pane face at x = 4.99


@pytest.mark.parametrize("degrees", [0.0, 5.0, 9.5, -9.5])
def test_glass_returns_near_normal_incidence(degrees):
    lidar = one_beam(make_world(GLASS, BACK_WALL))
    a = math.radians(degrees)
    x, y = lidar.scan(np.array([2.0, 0.0, a]))
    assert x[0] == pytest.approx(2.99 / math.cos(a), abs=1e-5)
    assert y[0] == pytest.approx(2.99 / math.cos(a), abs=1e-5)


@pytest.mark.parametrize("degrees", [10.5, 30.0, 45.0, -45.0])
def test_glass_is_transparent_at_oblique_incidence(degrees):
    lidar = one_beam(make_world(GLASS, BACK_WALL))
    a = math.radians(degrees)
    x, y = lidar.scan(np.array([2.0, 0.0, a]))
    assert x[0] == pytest.approx(5.9 / math.cos(a), abs=1e-5)  # the wall behind
    assert y[0] == pytest.approx(2.99 / math.cos(a), abs=1e-5)  # the glass


def test_oblique_glass_with_nothing_behind_gives_max_range():
    x, y = one_beam(make_world(GLASS)).scan(np.array([2.0, 0.0, math.radians(40)]))
    assert x[0] == 10.0
    assert y[0] == pytest.approx(2.99 / math.cos(math.radians(40)), abs=1e-5)


def test_glass_return_angle_is_configurable():
    world = make_world(GLASS, BACK_WALL)
    pose = np.array([2.0, 0.0, math.radians(30)])
    assert one_beam(world, glass_return_angle=math.radians(35)).scan(pose)[0][0] == pytest.approx(
        2.99 / math.cos(math.radians(30)), abs=1e-5
    )
    oblique = np.array([2.0, 0.0, math.radians(2)])
    assert one_beam(world, glass_return_angle=math.radians(1)).scan(oblique)[0][0] == pytest.approx(
        5.9 / math.cos(math.radians(2)), abs=1e-5
    )


def test_glass_mullion_is_seen():
    world = make_world(
        {"kind": "glass", "points": [[5, -5], [5, 0], [5, 5]], "mullion_spacing": 0}, BACK_WALL
    )
    a = math.radians(40)
    pose = np.array([5.0 - 2.0, -2.0 * math.tan(a), a])  # aimed at the mullion at (5, 0)
    x, _ = one_beam(world).scan(pose)
    near_face = 5.0 - 0.03
    assert x[0] == pytest.approx((near_face - pose[0]) / math.cos(a), abs=1e-5)


TABLE = {
    "kind": "table",
    "center": [5, 0],
    "size": [2, 1],
}  # top x in [4, 6]; legs 0.05 at (5 +- 0.945, +-0.445)


def test_table_top_is_invisible_but_collidable():
    x, y = one_beam(make_world(TABLE, BACK_WALL)).scan(np.array([2.0, 0.0, 0.0]))
    assert x[0] == pytest.approx(5.9, abs=1e-5)  # under the top, between the legs, to the wall
    assert y[0] == pytest.approx(2.0, abs=1e-5)  # the table-top edge


def test_table_leg_is_seen():
    a = math.atan2(0.445, 5.0 - 0.945 - 2.0)  # towards the near left leg's centre
    x, y = one_beam(make_world(TABLE, BACK_WALL)).scan(np.array([2.0, 0.0, a]))
    leg_face = 5.0 - 0.945 - 0.025
    assert x[0] == pytest.approx((leg_face - 2.0) / math.cos(a), abs=1e-5)
    assert y[0] == pytest.approx((4.0 - 2.0) / math.cos(a), abs=1e-5)


def test_table_top_is_seen_by_a_lidar_at_its_height():
    x, y = one_beam(make_world(TABLE, BACK_WALL), height=0.73).scan(np.array([2.0, 0.0, 0.0]))
    assert x[0] == pytest.approx(2.0, abs=1e-5)
    assert y[0] == pytest.approx(2.0, abs=1e-5)


def test_obstacle_above_the_robot_counts_for_neither_distance():
    shelf_high = {"kind": "block", "polygon": [[4, -1], [6, -1], [6, 1], [4, 1]], "z_min": 1.5, "height": 2.0}
    x, y = one_beam(make_world(shelf_high, BACK_WALL)).scan(np.array([2.0, 0.0, 0.0]))
    assert x[0] == pytest.approx(5.9, abs=1e-5)
    assert y[0] == pytest.approx(5.9, abs=1e-5)


SLAB = {"kind": "block", "polygon": [[8, -20], [9, -20], [9, 20], [8, 20]], "height": 2.0}


@pytest.mark.parametrize("start_x", [8.0, 8.5, 9.0])  # on the near face, inside, on the far face
def test_ray_starting_on_or_inside_an_obstacle(start_x):
    """A robot centre on a face sees that face at 0 in every direction (as the exact reference does); one
    inside a footprint sees the way out."""
    world = make_world(SLAB)
    lidar = Lidar(world, LidarConfig(n_beams=64, native_beams=256, fov=2 * math.pi))
    pose = np.array([start_x, 0.25, 0.1])
    x, y = lidar.native_scan(pose)
    x_ref, y_ref = reference_native(world, pose, lidar.config)
    np.testing.assert_allclose(x, x_ref, atol=ATOL, rtol=0)
    np.testing.assert_allclose(y, y_ref, atol=ATOL, rtol=0)
    if start_x == 8.5:
        assert 0.5 <= x.min() < 0.51
    else:
        assert np.all(x == 0.0) and np.all(y == 0.0)


@pytest.mark.parametrize(
    ("start", "expected"),
    [
        ((1.0, 3.0), 2.0),  # along the top edge of the block: grazing hit at its near end
        ((1.0, 2.0), 2.0),  # along the bottom edge
        ((1.0, 2.5), 2.0),  # head-on into the left face
        ((5.0, 2.0), 3.0),  # from beyond the block along its bottom edge line: the slab at x = 8
        ((1.0, 3.000001), 7.0),  # just above the block: the slab
    ],
)
def test_rays_along_edges(start, expected):
    world = make_world(SLAB, {"kind": "block", "polygon": [[3, 2], [4, 2], [4, 3], [3, 3]]})
    x, y = one_beam(world).scan(np.array([*start, 0.0]))  # direction exactly (1, 0)
    assert x[0] == pytest.approx(expected, abs=1e-6) and y[0] == pytest.approx(expected, abs=1e-6)
    x_ref, y_ref = reference_native(world, np.array([*start, 0.0]), one_beam(world).config)
    assert x_ref[0] == pytest.approx(expected, abs=1e-6) and y_ref[0] == pytest.approx(expected, abs=1e-6)


# ---------------------------------------------------------------------------------------------------------
# API: shapes, batching, noise, validation


def test_beam_angles():
    lidar = Lidar(load_world("teaching_room"))
    cfg = lidar.config
    assert lidar.beam_angles.shape == (128,) and lidar.native_angles.shape == (256,)
    assert np.all(np.diff(lidar.beam_angles) > 0) and np.all(np.diff(lidar.native_angles) > 0)
    assert -cfg.fov / 2 < lidar.native_angles[0] and lidar.native_angles[-1] < cfg.fov / 2
    np.testing.assert_allclose(lidar.beam_angles, lidar.native_angles.reshape(128, 2).mean(axis=1))
    assert lidar.native_angles[-1] - lidar.native_angles[0] == pytest.approx(cfg.fov * (1 - 1 / 256))


def test_batched_scan_equals_per_pose_scans():
    world = load_world("teaching_room")
    lidar = Lidar(world)
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(0.3, 9.7, (17, 2)), rng.uniform(-4, 4, 17)])
    x, y = lidar.scan(poses)
    assert x.shape == y.shape == (17, 128) and x.dtype == y.dtype == np.float32
    for i, pose in enumerate(poses):
        xi, yi = lidar.scan(pose)
        assert xi.shape == (128,)
        np.testing.assert_array_equal(x[i], xi)
        np.testing.assert_array_equal(y[i], yi)
    xn, yn = lidar.native_scan(poses)
    assert xn.shape == (17, 256)
    np.testing.assert_array_equal(x, xn.reshape(17, 128, 2).min(axis=2))
    np.testing.assert_array_equal(y, yn.reshape(17, 128, 2).min(axis=2))
    assert lidar.scan(np.zeros((0, 3)))[0].shape == (0, 128)


def test_noise_only_on_x_and_reproducible():
    world = load_world("teaching_room")
    lidar = Lidar(world, LidarConfig(noise_std=0.05, max_range=6.0))
    poses = np.array([[1.5, 1.5, 0.3], [8.5, 6.5, 2.0], [2.5, 6.0, -1.0]])
    x0, y0 = lidar.scan(poses)
    x1, y1 = lidar.scan(poses, np.random.default_rng(7))
    x2, y2 = lidar.scan(poses, np.random.default_rng(7))
    x3, _ = lidar.scan(poses, np.random.default_rng(8))
    np.testing.assert_array_equal(y1, y0)
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(y2, y0)
    assert not np.array_equal(x1, x3)
    returned = x0 < 6.0
    assert returned.any() and (~returned).any()
    np.testing.assert_array_equal(x1[~returned], 6.0)  # no return stays at max range
    err = (x1 - x0)[returned & (x0 > 0.3) & (x0 < 5.7)]  # away from the clip limits
    assert 0.04 < err.std() < 0.06 and abs(err.mean()) < 0.01
    assert x1.min() >= 0.0 and x1.max() <= 6.0 and x1.dtype == np.float32


def test_zero_noise_std_gives_exact_scans():
    lidar = Lidar(load_world("teaching_room"), LidarConfig(noise_std=0.0))
    pose = np.array([1.5, 1.5, 0.0])
    np.testing.assert_array_equal(lidar.scan(pose, np.random.default_rng(0))[0], lidar.scan(pose)[0])


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_beams", 0),
        ("n_beams", 2.5),
        ("n_beams", True),
        ("native_beams", 200),
        ("fov", 0.0),
        ("fov", 7.0),
        ("fov", math.nan),
        ("max_range", 0.0),
        ("max_range", math.inf),
        ("height", -0.1),
        ("noise_std", -1.0),
        ("noise_std", "0.1"),
        ("glass_return_angle", -0.1),
        ("glass_return_angle", 2.0),
    ],
)
def test_config_validation(field, value):
    with pytest.raises(ValueError, match=f"LidarConfig.{field}: .*{value!r}"):
        LidarConfig(**{field: value})


def test_native_beams_must_be_a_multiple_of_n_beams():
    with pytest.raises(ValueError, match="multiple of n_beams=128"):
        LidarConfig(native_beams=300)
    assert LidarConfig(n_beams=64, native_beams=640).native_beams == 640


def test_bad_robot_height_and_poses():
    world = load_world("teaching_room")
    with pytest.raises(ValueError, match="robot_height"):
        Lidar(world, robot_height=0.2)
    lidar = Lidar(world)
    with pytest.raises(ValueError, match=r"poses: expected shape .* got \(2,\)"):
        lidar.scan(np.zeros(2))
    with pytest.raises(ValueError, match=r"poses: expected shape .* got \(2, 3, 1\)"):
        lidar.scan(np.zeros((2, 3, 1)))
    with pytest.raises(ValueError, match=r"poses\[1\]: expected finite"):
        lidar.scan(np.array([[1.0, 1.0, 0.0], [np.nan, 1.0, 0.0]]))


# ---------------------------------------------------------------------------------------------------------
# Big worlds: merged collinear edges and density-sized grid cells


def _union(segments: np.ndarray):
    return shapely.unary_union(shapely.linestrings(np.asarray(segments).reshape(-1, 2, 2)))


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 2), st.integers(-3, 3), st.integers(-6, 6), st.integers(1, 4), st.integers(1, 2)
        ),
        min_size=1,
        max_size=25,
    )
)
def test_merged_edges_cover_the_same_points_with_original_endpoints(pieces):
    """Axis-aligned and diagonal pieces on a few lines, touching, overlapping or apart, of two flag values:
    per flag, the merged segments are the same point set, no more of them, each spanning original vertices."""
    rows, flags = [], []
    for kind, offset, start, length, flag in pieces:
        a, b = 0.25 * start, 0.25 * (start + length)
        rows.append([[a, offset, b, offset], [offset, a, offset, b], [a, a + offset, b, b + offset]][kind])
        flags.append(flag)
    segments, flags = np.array(rows, dtype=float), np.array(flags)
    merged, merged_flags = merge_collinear(segments, flags)
    assert len(merged) <= len(segments)
    vertices = {tuple(p) for p in segments.reshape(-1, 2).tolist()}
    assert {tuple(p) for p in merged.reshape(-1, 2).tolist()} <= vertices
    for f in np.unique(flags):
        before, after = _union(segments[flags == f]), _union(merged[merged_flags == f])
        assert before.symmetric_difference(after).length < 1e-9


def test_merge_joins_only_touching_collinear_segments_of_equal_flags():
    segments = np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [2.0, 0.0, 1.0, 0.0],  # continues the first (reversed)
            [2.5, 0.0, 3.0, 0.0],  # a gap: stays apart
            [0.0, 1.0, 2.0, 1.0],  # parallel, offset
            [0.0, 1.0, 1.0, 1.0],  # inside the previous one, other flags
            [4.0, 4.0, 4.0, 4.0],  # a point: kept as it is
        ]
    )
    flags = np.array([OPAQUE, OPAQUE, OPAQUE, OPAQUE, SPECULAR, OPAQUE])
    merged, merged_flags = merge_collinear(segments, flags)
    got = sorted(zip(merged.tolist(), merged_flags.tolist(), strict=True))
    assert got == [
        ([0.0, 0.0, 2.0, 0.0], OPAQUE),
        ([0.0, 1.0, 1.0, 1.0], SPECULAR),
        ([0.0, 1.0, 2.0, 1.0], OPAQUE),
        ([2.5, 0.0, 3.0, 0.0], OPAQUE),
        ([4.0, 4.0, 4.0, 4.0], OPAQUE),
    ]


def test_cell_size_follows_segment_density(builtin):
    assert builtin.lidar.grid.geometry[2] == GRID_CELL_SIZE  # sparse floors keep 1 m cells
    ticks = np.arange(0.0, 20.0, 0.05)  # a comb of 5 cm segments: dozens per metre cell
    comb = np.column_stack([ticks, np.zeros_like(ticks), ticks, np.full_like(ticks, 20.0)])
    cell = adaptive_cell_size(comb, np.ones(len(comb), int))
    assert MIN_CELL_SIZE <= cell < GRID_CELL_SIZE
    assert adaptive_cell_size(comb[:1], np.ones(1, int)) == GRID_CELL_SIZE


@pytest.fixture(scope="module")
def map_world(tmp_path_factory):
    """A 24 x 16 m map-derived world: noisy walls, legs, speckle and glass, as the big benchmark worlds."""
    folder = tmp_path_factory.mktemp("map")
    slam, invisible = synthetic_slam_maps(np.random.default_rng(0), (320, 480))
    write_ros_map(folder / "slam.yaml", slam)
    write_ros_map(folder / "glass.yaml", invisible)
    loaded = Loaded.__new__(Loaded)  # short repr in hypothesis reports
    loaded.world = from_ros_map(folder / "slam.yaml", folder / "glass.yaml")
    loaded.lidar = Lidar(loaded.world)
    loaded.few_rays = Lidar(loaded.world, LidarConfig(n_beams=32, native_beams=64, fov=2 * math.pi))
    return loaded


def test_map_world_gets_finer_merged_cells_and_the_scans_of_the_plain_grid(map_world):
    world, lidar = map_world.world, map_world.lidar
    assert lidar.grid.geometry[2] < GRID_CELL_SIZE and any(s.specular for s in world.solids)
    assert len(merge_collinear(lidar.segments, lidar.flags)[0]) < 0.8 * len(lidar.segments)
    rng = np.random.default_rng(0)
    poses = np.column_stack(
        [rng.uniform(world.bounds[:2], world.bounds[2:], (40, 2)), rng.uniform(-3, 3, 40)]
    )
    x, y = lidar.native_scan(poses)
    cos_glass = math.cos(lidar.config.glass_return_angle)
    # the unmerged edges in 1 m cells, as the lidar had them before
    x_plain, y_plain = kernel_scan(
        lidar.segments, lidar.flags, poses, lidar.native_angles, cos_glass=cos_glass
    )
    np.testing.assert_allclose(x, x_plain, atol=1e-6, rtol=0)
    np.testing.assert_allclose(y, y_plain, atol=1e-6, rtol=0)


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_matches_shapely_reference_in_a_map_derived_world(map_world, data):
    world = map_world.world
    check_against_reference(map_world.few_rays, world, data.draw(pose_in(world, margin=0.5)))


def test_any_grid_of_the_same_segments_gives_the_same_scans():
    lidar = Lidar(load_world("office_floor3"), LidarConfig())
    poses = np.array([[3.0, 3.0, 0.3], [10.0, 6.0, -2.0], [20.0, 4.0, 1.0]])
    x, y = lidar.native_scan(poses)
    chosen = lidar.grid
    for cell in (0.3, 2.0):
        lidar.use_grid(build_segment_grid(*merge_collinear(lidar.segments, lidar.flags), cell))
        assert lidar.grid.geometry[2] == cell
        np.testing.assert_array_equal(lidar.native_scan(poses), (x, y))
    lidar.use_grid(chosen)
    np.testing.assert_array_equal(lidar.native_scan(poses)[0], x)
