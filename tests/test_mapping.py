"""Mapping: grid conventions, the B-spline measurement model (eq. 7), Algorithm 1 against a slow reference,
exact traversal, and the laser-only baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from uncertnav_env.mapping import GridSpec, LaserOccupancyMap, UncertaintyMap, perturb_poses
from uncertnav_env.mapping.spline import spline_for
from uncertnav_env.mapping.traversal import buffer_size, traverse

MODELS = ["laplace", "gaussian"]


# ---------------------------------------------------------------- grid


def test_grid_conventions_round_trip():
    g = GridSpec((-1.0, 2.0), 0.1, (20, 30))
    rc = np.array([[0, 0], [19, 29], [5, 7]])
    xy = g.cell_center(rc)
    np.testing.assert_allclose(xy[0], [-0.95, 2.05])
    np.testing.assert_array_equal(g.world_to_cell(xy), rc)
    # row grows with y, col with x; a point on a lower cell edge belongs to that cell
    np.testing.assert_array_equal(g.world_to_cell([[-1.0 + 0.3, 2.0 + 0.1]]), [[1, 3]])
    np.testing.assert_array_equal(
        g.contains([[0, 0], [20, 0], [0, 30], [-1, 5]]), [True, False, False, False]
    )
    assert g.bounds == pytest.approx((-1.0, 2.0, 2.0, 4.0))


def test_grid_around_and_validation():
    g = GridSpec.around((0.0, 0.0, 10.0, 5.0), resolution=0.05, margin=1.0)
    assert g.origin == (-1.0, -1.0) and g.shape == (140, 240)
    for bad in [dict(resolution=0.0), dict(resolution=-1.0), dict(resolution=math.nan), dict(shape=(0, 3))]:
        with pytest.raises(ValueError, match="GridSpec"):
            GridSpec(**{"origin": (0.0, 0.0), "resolution": 0.1, "shape": (2, 2), **bad})
    with pytest.raises(ValueError, match="shape"):
        GridSpec((0.0, 0.0), 0.1, (2.5, 3))


# ---------------------------------------------------------------- spline (Q, Qcdf, H)


@pytest.mark.parametrize("model", MODELS)
def test_q_support_unit_integral_and_cdf(model):
    s = spline_for(model)
    assert s.support == 4.0
    breaks = s.lo + s.step * np.arange(s.coeffs.shape[0] + 1)
    total = sum(
        quad(lambda t: float(s.pdf(np.array(t))), a, b)[0]
        for a, b in zip(breaks[:-1], breaks[1:], strict=True)
    )
    assert total == pytest.approx(1.0, abs=1e-10)
    assert np.all(s.pdf(np.array([-10.0, -4.0, -4.0 - 1e-9, 4.0, 4.5, 10.0])) == 0.0)
    t = np.linspace(-4.5, 4.5, 901)
    assert np.all(s.pdf(t) >= 0.0)
    # Qcdf is the integral of Q
    for x in [-3.3, -1.0, 0.0, 0.7, 2.9]:
        pieces = [(a, min(b, x)) for a, b in zip(breaks[:-1], breaks[1:], strict=True) if a < x]
        integral = sum(quad(lambda v: float(s.pdf(np.array(v))), a, b)[0] for a, b in pieces)
        assert float(s.cdf(np.array(x))) == pytest.approx(integral, abs=1e-12)
    assert float(s.cdf(np.array(-4.0))) == 0.0 and float(s.cdf(np.array(4.0))) == pytest.approx(1.0)
    # symmetric density: Qcdf(0) = 1/2
    assert float(s.cdf(np.array(0.0))) == pytest.approx(0.5, abs=1e-12)


@pytest.mark.parametrize("model", MODELS)
def test_q_is_c1_and_fits_its_density(model):
    s = spline_for(model)
    knots = s.lo + s.step * np.arange(s.coeffs.shape[0] + 1)
    eps = 1e-7
    left, right = s.pdf(knots - eps), s.pdf(knots + eps)
    np.testing.assert_allclose(left, right, atol=1e-6)
    slope_l = (s.pdf(knots - eps) - s.pdf(knots - 2 * eps)) / eps
    slope_r = (s.pdf(knots + 2 * eps) - s.pdf(knots + eps)) / eps
    np.testing.assert_allclose(slope_l, slope_r, atol=1e-4)
    t = np.linspace(-4, 4, 801)
    target = 0.5 * np.exp(-np.abs(t)) if model == "laplace" else np.exp(-0.5 * t**2) / math.sqrt(2 * math.pi)
    # a close fit (the Laplace cusp cannot be matched by a C1 spline)
    assert np.sqrt(np.mean((s.pdf(t) - target) ** 2)) < (0.015 if model == "laplace" else 0.002)


@pytest.mark.parametrize("model", MODELS)
def test_h_shape(model):
    s = spline_for(model)
    h = s.occupancy
    assert np.all(h(np.array([-100.0, -10.0, -4.0])) == 0.0)  # well in front of the hit
    assert float(h(np.array(-3.0))) < 0.02
    assert float(h(np.array(0.0))) == pytest.approx(0.5, abs=1e-12)  # through 0.5 at the surface
    assert np.all(h(np.linspace(0.25, 4.0, 16)) > 0.5)  # occupied just behind it
    assert float(h(np.array(4.0))) == pytest.approx(0.75)
    np.testing.assert_allclose(h(np.array([8.0, 9.0, 50.0])), 0.5, atol=1e-12)  # unknown far behind
    # the analytic form Qcdf(t) - 0.5 Qcdf(t - 4)
    t = np.linspace(-5, 9, 57)
    np.testing.assert_allclose(h(t), s.cdf(t) - 0.5 * s.cdf(t - 4.0), atol=1e-15)


@pytest.mark.parametrize("model", MODELS)
def test_log_odds_table_matches_exact(model):
    s = spline_for(model)
    table = s.log_odds_table(1.0)
    t = np.random.default_rng(0).uniform(-4, 8, 50_000)
    x = (t + 4.0) * (table.size - 1) / 12.0
    k = np.minimum(x.astype(int), table.size - 2)
    lo, hi = math.log(0.03 / 0.97), math.log(0.97 / 0.03)
    interp = np.clip(table[k] + (x - k) * (table[k + 1] - table[k]), lo, hi)
    o = np.clip(s.occupancy(t), 0.03, 0.97)
    np.testing.assert_allclose(interp, np.log(o / (1 - o)), atol=1e-6)


# ---------------------------------------------------------------- traversal


def _reference_cells(g: GridSpec, p, theta, length):
    """Slow exact reference: the cells between consecutive grid-line crossings of the segment."""
    d = np.array([math.cos(theta), math.sin(theta)])
    ts = [0.0, length]
    for axis in (0, 1):
        if abs(d[axis]) > 0:
            lines = g.origin[axis] + g.resolution * np.arange(-1, max(g.shape) + 2)
            tt = (lines - p[axis]) / d[axis]
            ts += [t for t in tt if 0.0 < t < length]
    ts = np.unique(ts)
    mids = p + 0.5 * (ts[:-1] + ts[1:])[:, None] * d
    rc = g.world_to_cell(mids)
    rc = rc[g.contains(rc)]
    return [tuple(c) for c in rc]


def _kernel_cells(g: GridSpec, p, theta, length):
    cap = buffer_size(length, g.resolution)
    r, c, dist = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap)
    n = traverse(
        p[0], p[1], math.cos(theta), math.sin(theta), length, *g.origin, g.resolution, *g.shape, r, c, dist
    )  # fmt: skip
    return list(zip(r[:n].tolist(), c[:n].tolist(), strict=True)), dist[:n]


def test_traversal_visits_exactly_the_crossed_cells():
    g = GridSpec((-1.0, -0.5), 0.07, (40, 50))
    rng = np.random.default_rng(1)
    for _ in range(300):
        p = rng.uniform([-1.5, -1.0], [3.0, 2.0])  # sometimes outside the grid
        theta, length = rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 5.0)
        cells, dist = _kernel_cells(g, p, theta, length)
        assert cells == _reference_cells(g, p, theta, length)
        centres = g.cell_center(np.array(cells).reshape(-1, 2))
        np.testing.assert_allclose(dist, (centres - p) @ [math.cos(theta), math.sin(theta)], atol=1e-12)


def test_traversal_matches_fine_sampling():
    """Every cell a fine sampling of the segment lands in is visited, and nothing else is visited."""
    g = GridSpec((0.0, 0.0), 0.05, (60, 60))
    rng = np.random.default_rng(2)
    step = 2e-5
    for _ in range(20):
        p = rng.uniform(0.5, 2.5, 2)
        theta, length = rng.uniform(-math.pi, math.pi), rng.uniform(0.5, 1.5)
        cells, _ = _kernel_cells(g, p, theta, length)
        s = np.arange(0.0, length, step)
        pts = p + s[:, None] * [math.cos(theta), math.sin(theta)]
        rc = g.world_to_cell(pts)
        sampled = {tuple(c) for c in rc[g.contains(rc)].tolist()}
        assert sampled <= set(cells)
        assert len(cells) == len(set(cells))
        for cell in (
            set(cells) - sampled
        ):  # missed by sampling: the chord through the cell is shorter than a step
            chord = _chord(g, np.array(cell), p, theta)
            assert chord < 2 * step


def _chord(g, cell, p, theta):
    lo = np.array(g.cell_center(cell)) - g.resolution / 2
    d = np.array([math.cos(theta), math.sin(theta)])
    with np.errstate(divide="ignore"):
        t1, t2 = (lo - p) / d, (lo + g.resolution - p) / d
    return max(0.0, np.min(np.maximum(t1, t2)) - np.max(np.minimum(t1, t2)))


# ---------------------------------------------------------------- Algorithm 1


def _reference_algorithm1(g, poses, angles, y_hat, u_hat, max_range, model, alpha=0.01, clamp=(0.03, 0.97)):
    """Algorithm 1 in plain Python (exact H, one cell at a time)."""
    s = spline_for(model)
    m = np.zeros(g.shape)
    for pose, ys, us in zip(poses, y_hat, u_hat, strict=True):
        for a, y, u in zip(angles, ys, us, strict=True):
            theta = pose[2] + a
            d = np.array([math.cos(theta), math.sin(theta)])
            for cell in _reference_cells(g, pose[:2], theta, min(y + 8 * u, max_range)):
                dist = float((g.cell_center(np.array(cell)) - pose[:2]) @ d)
                o = float(s.occupancy(np.array((dist - y) / u)))
                if o == 0.5:
                    continue
                o = min(max(o, clamp[0]), clamp[1])
                m[cell] += alpha * math.log(o / (1 - o))
    return m


@pytest.mark.parametrize("model", MODELS)
def test_kernel_equals_python_reference(model):
    g = GridSpec((-3.0, -3.0), 0.1, (60, 70))
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-3, 3, 3)])
    angles = np.linspace(-2.3, 2.3, 24)
    max_range = 4.0
    y_hat = rng.uniform(0.2, 5.0, (3, 24))  # some beyond max_range: free part only
    u_hat = rng.uniform(0.02, 0.4, (3, 24))
    ref = _reference_algorithm1(g, poses, angles, y_hat, u_hat, max_range, model)
    batched = UncertaintyMap(g, model=model)
    batched.integrate(poses, angles, y_hat, u_hat, max_range)
    one_by_one = UncertaintyMap(g, model=model)
    for k in range(3):
        one_by_one.integrate(poses[k], angles, y_hat[k], u_hat[k], max_range)
    assert np.count_nonzero(ref) > 500
    np.testing.assert_allclose(batched.log_odds, ref, rtol=0, atol=1e-7)
    np.testing.assert_allclose(one_by_one.log_odds, batched.log_odds, atol=1e-12)
    np.testing.assert_allclose(batched.free_probability(), 1 / (1 + np.exp(ref)), atol=1e-7)
    np.testing.assert_allclose(batched.occupancy() + batched.free_probability(), 1.0, atol=1e-12)


def test_single_beam_marks_free_occupied_unknown():
    """A beam along +x from a cell centre: free before the hit, occupied behind it, unknown past t = 8."""
    g = GridSpec((0.0, 0.0), 0.05, (5, 200))
    m = UncertaintyMap(g, alpha=1.0)
    pose = np.array([0.025, 0.125, 0.0])
    y_hat, u_hat = 3.0, 0.1
    m.integrate(pose, np.array([0.0]), np.array([y_hat]), np.array([u_hat]), max_range=9.0)
    row = m.occupancy()[2]
    d = g.cell_center(np.column_stack([np.full(200, 2), np.arange(200)]))[:, 0] - pose[0]
    t = (d - y_hat) / u_hat
    assert np.all(row[t < -4] == pytest.approx(0.03))  # free, at the clamp
    assert np.all(row[(t > 0.2) & (t < 6)] > 0.5)  # occupied band behind the hit
    assert row[np.argmin(np.abs(t - 2))] > 0.85
    assert np.all(row[t >= 8] == 0.5)  # unknown far behind
    np.testing.assert_array_equal(m.occupancy()[[0, 1, 3, 4]], 0.5)  # other rows untouched


@pytest.mark.parametrize("model", MODELS)
def test_beam_log_odds_is_what_one_beam_adds(model):
    """The per-cell evidence of one beam along a row equals ``beam_log_odds`` at each cell's t."""
    g = GridSpec((0.0, 0.0), 0.05, (3, 200))
    m = UncertaintyMap(g, model=model)
    pose = np.array([0.025, 0.075, 0.0])
    y_hat, u_hat = 4.0, 0.2
    m.integrate(pose, np.array([0.0]), np.array([y_hat]), np.array([u_hat]), max_range=9.5)
    d = g.cell_center(np.column_stack([np.full(200, 1), np.arange(200)]))[:, 0] - pose[0]
    expected = m.beam_log_odds((d - y_hat) / u_hat)
    np.testing.assert_allclose(m.log_odds[1], expected, atol=1e-8)
    assert expected.min() == pytest.approx(0.01 * math.log(0.03 / 0.97)) and expected.max() > 0


def test_no_hit_beam_marks_only_free_space_up_to_max_range():
    g = GridSpec((0.0, 0.0), 0.05, (3, 200))
    m = UncertaintyMap(g)
    m.integrate(np.array([0.025, 0.075, 0.0]), np.array([0.0]), np.array([5.0]), 0.1, max_range=5.0)
    row = m.occupancy()[1]
    assert np.all(row[:200] <= 0.5)
    assert np.all(row[: int(4.5 / 0.05)] < 0.5)
    assert np.all(row[int(5.05 / 0.05) :] == 0.5)


def test_uncertainty_map_validation_and_scalar_u():
    g = GridSpec((0.0, 0.0), 0.1, (10, 10))
    m = UncertaintyMap(g)
    a = np.zeros(3)
    with pytest.raises(ValueError, match="u_hat"):
        m.integrate(np.zeros(3), a, np.ones(3), np.array([0.1, 0.0, 0.1]), 5.0)
    with pytest.raises(ValueError, match="shape"):
        m.integrate(np.zeros(3), a, np.ones(4), 0.1, 5.0)
    with pytest.raises(ValueError, match="alpha"):
        UncertaintyMap(g, alpha=0.0)
    with pytest.raises(ValueError, match="uncertainty model"):
        UncertaintyMap(g, model="cauchy")
    m.integrate(np.array([0.5, 0.5, 0.0]), a, np.ones(3), 0.05, 5.0)  # scalar u_hat broadcasts
    other = UncertaintyMap(g)
    other.integrate(np.array([0.5, 0.5, 0.0]), a, np.ones(3), np.full(3, 0.05), 5.0)
    np.testing.assert_array_equal(m.log_odds, other.log_odds)
    m.reset()
    assert not m.log_odds.any()


# ---------------------------------------------------------------- laser map


def test_laser_map_trinary_values():
    g = GridSpec((0.0, 0.0), 0.1, (5, 40))
    m = LaserOccupancyMap(g)
    pose = np.array([0.05, 0.25, 0.0])
    for _ in range(4):  # 4 free observations: P(occ) = 0.165 < 0.196
        m.integrate(pose, np.array([0.0, math.pi / 2]), np.array([1.52, 10.0]), max_range=2.0)
    tri = m.trinary()
    row = tri[2]
    np.testing.assert_array_equal(row[:15], 0)  # free before the hit
    assert row[15] == 100  # the cell holding the return (x = 0.05 + 1.52)
    np.testing.assert_array_equal(row[16:], -1)  # never observed beyond
    # the max-range beam (up, +y): free to the grid edge, no hit anywhere
    np.testing.assert_array_equal(tri[2:, 0], 0)
    assert tri[0, 0] == -1 and tri[1, 0] == -1  # behind the robot: never observed
    assert tri.dtype == np.int8
    # fewer observations leave cells unknown (0.4 > free_thresh), one hit is occupied (0.7 > 0.65)
    m2 = LaserOccupancyMap(g)
    m2.integrate(pose, np.array([0.0]), np.array([1.52]), max_range=2.0)
    assert np.all(m2.trinary()[2, :15] == -1) and m2.trinary()[2, 15] == 100
    np.testing.assert_allclose(m2.occupancy()[2, [0, 15, 30]], [0.4, 0.7, 0.5])


def test_laser_map_matches_reference_log_odds():
    g = GridSpec((-2.0, -2.0), 0.1, (40, 40))
    rng = np.random.default_rng(4)
    poses = rng.uniform([-0.5, -0.5, -3], [0.5, 0.5, 3], (4, 3))
    angles = np.linspace(-2.0, 2.0, 16)
    x = rng.uniform(0.3, 3.0, (4, 16))
    x[:, ::5] = 3.0  # max-range readings
    m = LaserOccupancyMap(g)
    m.integrate(poses, angles, x, max_range=3.0)
    l_occ, l_free = math.log(0.7 / 0.3), math.log(0.4 / 0.6)
    ref = np.zeros(g.shape)
    for pose, xs in zip(poses, x, strict=True):
        for a, r in zip(angles, xs, strict=True):
            theta = pose[2] + a
            cells = _reference_cells(g, pose[:2], theta, min(r, 3.0))
            end = tuple(g.world_to_cell(pose[:2] + r * np.array([math.cos(theta), math.sin(theta)])))
            for cell in cells:
                ref[cell] += l_occ if (r < 3.0 and cell == cells[-1] and cell == end) else l_free
    np.testing.assert_allclose(m.log_odds, ref, atol=1e-12)


def test_perturb_poses_drifts_with_distance_and_is_seeded():
    t = np.linspace(0, 10, 101)
    poses = np.column_stack([t, np.zeros_like(t), np.zeros_like(t)])
    a = perturb_poses(poses, np.random.default_rng(5), 0.02, 0.01)
    b = perturb_poses(poses, np.random.default_rng(5), 0.02, 0.01)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[0], poses[0])
    err = np.hypot(*(a[:, :2] - poses[:, :2]).T)
    assert err[-1] > err[10] > 0  # errors accumulate
    np.testing.assert_array_equal(perturb_poses(poses, np.random.default_rng(5), 0.0, 0.0), poses)
    still = np.zeros((10, 3))
    np.testing.assert_array_equal(perturb_poses(still, np.random.default_rng(5), 0.1, 0.1), still)


# ---------------------------------------------------------------------------------------------------------
# The one world rasteriser


def _solid(polygon, obstacle=0):
    from uncertnav_env.world.model import Solid

    return Solid(np.asarray(polygon, dtype=np.float64), "wood", 0.0, 1.0, obstacle, "block")


def test_rasteriser_touched_centres_and_grown_cells_agree_with_geometry():
    import shapely

    from uncertnav_env.world.raster import disc_cells, label_solids, rasterize_solids

    grid = GridSpec((0.0, 0.0), 0.1, (30, 40))
    # a 2 cm pane between the centres of column 10 and a square over cells (10..14, 20..24)
    pane = _solid([[1.01, 0.52], [1.03, 0.52], [1.03, 2.48], [1.01, 2.48]], 1)
    square = _solid([[2.03, 1.03], [2.47, 1.03], [2.47, 1.47], [2.03, 1.47]], 2)
    touched = rasterize_solids([pane, square], grid)
    centres = rasterize_solids([pane, square], grid, cells="centres")
    rc = np.argwhere(np.ones(grid.shape, dtype=bool))
    boxes = shapely.box(*(grid.origin + rc[:, ::-1] * 0.1).T, *(grid.origin + (rc[:, ::-1] + 1) * 0.1).T)
    union = shapely.union_all([shapely.Polygon(s.polygon) for s in (pane, square)])
    assert np.array_equal(
        touched.ravel(), shapely.intersects(boxes, union)
    )  # touching a cell's square counts
    assert not centres[:, 10].any() and touched[5:25, 10].all()  # the pane lies between column 10's centres
    assert centres[10:15, 20:25].all() and centres.sum() == 25
    grown = rasterize_solids([square], grid, grow=0.18, cells="centres")
    centre_xy = grid.cell_center(rc)
    near = shapely.distance(shapely.points(centre_xy), shapely.Polygon(square.polygon)) < 0.18 - 0.004
    assert np.all(grown.ravel()[near])  # the polygon buffer may be inscribed by 3.5 mm, no more
    labels = label_solids([pane, square], grid, [7, 9])
    assert set(np.unique(labels)) == {0, 7, 9} and np.array_equal(labels > 0, touched)
    disc = disc_cells(touched, grid, 0.15)
    assert disc[touched].all() and disc[10, 19] and not disc[10, 18]  # 0.1 m from a touched centre, not 0.2 m
    with pytest.raises(ValueError, match="cells must be"):
        rasterize_solids([pane], grid, cells="corners")
