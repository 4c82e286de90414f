"""Costmap semantics (ROS costmap_2d), the navfn-like planner against a slow reference, path safety properties
and the pure-pursuit follower in a unicycle simulation."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.planning.costmap import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    CostmapParams,
    build_costmap,
)
from uncertnav_env.planning.follower import FollowerConfig, PathFollower
from uncertnav_env.planning.navfn import NavfnPlanner, extract_path, plan, potential

# ---------------------------------------------------------------------------------------------------------
# Costmap


def _grid(shape, resolution=0.05, origin=(0.0, 0.0)):
    return GridSpec(origin, resolution, shape)


def test_inflation_of_one_lethal_cell_matches_costmap_2d_formula_at_every_distance():
    n = 25
    static = np.zeros((n, n), np.int8)
    static[12, 12] = 100
    costs = build_costmap(static, [], _grid((n, n)))
    for r in range(n):
        for c in range(n):
            d = math.hypot(r - 12, c - 12) * 0.05
            if d == 0:
                want = LETHAL_OBSTACLE
            elif d <= 0.18:
                want = INSCRIBED_INFLATED_OBSTACLE
            elif math.hypot(r - 12, c - 12) <= 8:
                want = int(252 * math.exp(-5.0 * (d - 0.18)))
            else:
                want = 0
            assert costs[r, c] == want, (r, c, d)
    # Hand-computed spot values: 3 cells (0.15 m) inscribed; sqrt(13) cells = 0.1803 m just outside it;
    # 4 cells: int(252 e^-0.1) = 228; 8 cells: int(252 e^-1.1) = 83; 9 cells: beyond the inflation radius.
    assert costs[12, 15] == 253 and costs[14, 15] == 251 and costs[12, 16] == 228
    assert costs[12, 20] == 83 and costs[12, 21] == 0 and costs[12, 3] == 0


def test_inflation_keeps_the_maximum_and_follows_the_nearest_lethal_cell():
    static = np.zeros((30, 30), np.int8)
    static[:, 5] = 100
    uncertainty = np.zeros((30, 30), np.int8)
    uncertainty[:, 9] = 99  # 99 -> 251: high but not lethal, so it does not inflate
    costs = build_costmap(static, [uncertainty], _grid((30, 30)))
    assert (costs[:, 5] == LETHAL_OBSTACLE).all()
    assert (costs[:, 9] == 251).all()  # above the inflated 228 at 4 cells from the wall
    assert (costs[:, 10] == int(252 * math.exp(-5.0 * (0.25 - 0.18)))).all()
    assert (costs[:, 15:] == 0).all()


def test_unknown_stays_unknown_except_inside_the_inscribed_radius():
    static = np.full((21, 21), -1, np.int8)
    static[10, 10] = 100
    costs = build_costmap(static, [], _grid((21, 21)))
    assert costs[10, 10] == LETHAL_OBSTACLE
    assert costs[10, 13] == INSCRIBED_INFLATED_OBSTACLE  # 0.15 m: inscribed cost overwrites unknown
    assert costs[10, 14] == NO_INFORMATION  # 0.2 m: inflated cost 228 < 253 leaves unknown alone
    assert costs[0, 0] == NO_INFORMATION


def test_static_layer_is_trinary_and_extra_layers_scale_and_combine_by_maximum():
    static = np.array([[0, 50, 99, 100, -1, -1, 0, 100]], np.int8)
    extra1 = np.array([[50, -1, -1, -1, 30, -1, 20, 0]], np.int8)
    extra2 = np.array([[-1, -1, -1, -1, -1, -1, 60, -1]], np.int8)
    params = CostmapParams(robot_radius=0.0, inflation_radius=0.0)  # isolate the layer combination
    grid = _grid((1, 8))
    costs = build_costmap(static, [extra1, extra2], grid, params)
    # static: 0/50/99 -> free, 100 -> lethal, -1 -> unknown; extra: v/100*254 truncated, -1 ignored;
    # a known extra value replaces unknown (col 4: 30 -> 76), col 5 stays unknown, col 6 max(50, 152).
    assert costs.tolist() == [[127, 0, 0, 254, 76, 255, 152, 254]]
    assert build_costmap(static, [], grid, params).tolist() == [[0, 0, 0, 254, 255, 255, 0, 254]]


def test_extra_layer_lethal_value_inflates():
    static = np.zeros((11, 11), np.int8)
    extra = np.zeros((11, 11), np.int8)
    extra[5, 5] = 100
    costs = build_costmap(static, [extra], _grid((11, 11)))
    assert costs[5, 5] == LETHAL_OBSTACLE and costs[5, 7] == INSCRIBED_INFLATED_OBSTACLE


def test_costmap_rejects_bad_input():
    grid = _grid((3, 3))
    ok = np.zeros((3, 3), np.int8)
    bad = ok.copy()
    bad[1, 2] = 101
    with pytest.raises(ValueError, match=r"static_layer holds 101 at cell \(1, 2\)"):
        build_costmap(bad, [], grid)
    bad[1, 2] = -5
    with pytest.raises(ValueError, match=r"extra_layers\[0\] holds -5"):
        build_costmap(ok, [bad], grid)
    with pytest.raises(ValueError, match="shape"):
        build_costmap(np.zeros((2, 3), np.int8), [], grid)
    with pytest.raises(ValueError, match="integer"):
        build_costmap(ok.astype(float), [], grid)
    with pytest.raises(ValueError, match="inflation_radius"):
        CostmapParams(robot_radius=0.3, inflation_radius=0.2)
    with pytest.raises(ValueError, match="cost_scaling_factor"):
        CostmapParams(cost_scaling_factor=float("nan"))


# ---------------------------------------------------------------------------------------------------------
# Potential field: slow, obvious reference (navfn's update, Dijkstra with heapq)


def _reference_potential(costs, goal, allow_unknown=False):
    rows, cols = costs.shape

    def traversal(c):
        if c < 253:
            return float(int(50 + 0.8 * c))
        return 253.0 if (c == 255 and allow_unknown) else None

    pot = np.full(costs.shape, math.inf)
    if traversal(int(costs[goal])) is None:
        return pot
    done = np.zeros(costs.shape, bool)
    pot[goal] = 0.0
    queue = [(0.0, goal)]

    def at(r, c):
        return pot[r, c] if 0 <= r < rows and 0 <= c < cols else math.inf

    while queue:
        _, (r, c) = heapq.heappop(queue)
        if done[r, c]:
            continue
        done[r, c] = True
        for m in ((r, c - 1), (r, c + 1), (r - 1, c), (r + 1, c)):
            if not (0 <= m[0] < rows and 0 <= m[1] < cols) or done[m]:
                continue
            h = traversal(int(costs[m]))
            if h is None:
                continue
            ta = min(at(m[0] - 1, m[1]), at(m[0] + 1, m[1]))
            tc = min(at(m[0], m[1] - 1), at(m[0], m[1] + 1))
            lo, hi = min(ta, tc), max(ta, tc)
            if hi - lo >= h:
                new = lo + h
            else:
                d = (hi - lo) / h
                new = lo + h * (-0.2301 * d * d + 0.5307 * d + 0.7040)
            if new < pot[m]:
                pot[m] = new
                heapq.heappush(queue, (new, m))
    return pot


@pytest.mark.parametrize("seed", range(6))
def test_potential_equals_the_reference_on_random_costmaps(seed):
    rng = np.random.default_rng(seed)
    costs = rng.integers(0, 256, size=(23, 31)).astype(np.uint8)
    costs[rng.random(costs.shape) < 0.55] = 0
    goal = (11, 15)
    costs[goal] = 0
    allow_unknown = bool(seed % 2)
    got = potential(costs, goal, allow_unknown)
    want = _reference_potential(costs, goal, allow_unknown)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
    finite = np.isfinite(want)
    np.testing.assert_allclose(got[finite], want[finite].astype(np.float32), rtol=1e-6)


def test_potential_on_an_open_grid():
    costs = np.zeros((41, 41), np.uint8)
    pot = potential(costs, (20, 20)).astype(np.float64)
    for k in range(21):  # along the axes: k * COST_NEUTRAL exactly
        assert pot[20 + k, 20] == pot[20 - k, 20] == pot[20, 20 + k] == pot[20, 20 - k] == 50 * k
    assert pot[21, 21] == pytest.approx(50 + 50 * 0.7040)  # navfn's equal-neighbour update
    # Eikonal-like, not 4-connected: within 5% of 50 x Euclidean distance 20 cells away (Manhattan: +41%).
    r, c = np.mgrid[:41, :41]
    dist = np.hypot(r - 20, c - 20)
    far = dist >= 20
    ratio = pot[far] / (50 * dist[far])
    assert ratio.min() >= 1.0 and ratio.max() < 1.05
    # Uniform costmap cost c scales the field by (50 + 0.8 c) / 50.
    scaled = potential(np.full((41, 41), 100, np.uint8), (20, 20)).astype(np.float64)
    np.testing.assert_allclose(scaled, pot * 130 / 50, rtol=1e-6)


def test_potential_blocks_lethal_inscribed_and_unknown_cells():
    costs = np.zeros((5, 5), np.uint8)
    costs[0, :] = [252, 253, 254, 255, 0]
    pot = potential(costs, (4, 4))
    assert np.isfinite(pot[0, 0]) and np.isinf(pot[0, 1:4]).all()
    assert np.isfinite(potential(costs, (4, 4), allow_unknown=True)[0, 3])
    assert np.isinf(potential(costs, (0, 2))).all()  # a blocked goal reaches nothing
    with pytest.raises(ValueError, match="outside the grid"):
        potential(costs, (5, 0))
    with pytest.raises(ValueError, match="uint8"):
        potential(costs.astype(np.int16), (0, 0))


# ---------------------------------------------------------------------------------------------------------
# Paths


def _blocked_mask(costs, allow_unknown=False):
    blocked = costs >= 253
    if allow_unknown:
        blocked &= costs != 255
    return blocked


def _assert_path_safe(path, blocked):
    """No point of any segment lies strictly inside a blocked cell (or outside the grid), and no step is a
    diagonal between two blocked cells."""
    rows, cols = blocked.shape
    t = np.linspace(0.0, 1.0, 41)
    for a, b in zip(path[:-1], path[1:], strict=True):
        assert np.hypot(*(b - a)) <= 1.5 * math.sqrt(2) + 1e-9  # at most from a cell corner to a neighbour
        pts = a + t[:, None] * (b - a)
        cells = np.floor(pts + 0.5).astype(int)
        interior = np.all(np.abs(pts - cells) < 0.5 - 1e-9, axis=1)
        cells, inside = cells[interior], np.ones(interior.sum(), bool)
        inside &= (cells[:, 0] >= 0) & (cells[:, 0] < rows) & (cells[:, 1] >= 0) & (cells[:, 1] < cols)
        assert inside.all(), (a, b)
        assert not blocked[cells[:, 0], cells[:, 1]].any(), (a, b)
        ra, ca = np.floor(a + 0.5).astype(int)
        rb, cb = np.floor(b + 0.5).astype(int)
        if ra != rb and ca != cb:
            assert not (blocked[ra, cb] and blocked[rb, ca]), (a, b)


@st.composite
def _costmaps(draw):
    rows = draw(st.integers(4, 18))
    cols = draw(st.integers(4, 18))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    costs = rng.integers(0, 253, size=(rows, cols)).astype(np.uint8)
    costs[rng.random((rows, cols)) < 0.5] = 0
    kinds = rng.random((rows, cols))
    density = draw(st.floats(0.0, 0.45))
    costs[kinds < density] = 254
    costs[(kinds >= density) & (kinds < density + 0.1)] = 255
    costs[(kinds >= density + 0.1) & (kinds < density + 0.15)] = 253
    start = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    goal = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    return costs, start, goal, draw(st.booleans())


@settings(max_examples=150, deadline=None)
@given(_costmaps())
def test_paths_reach_the_goal_and_never_enter_blocked_cells(case):
    costs, start, goal, allow_unknown = case
    blocked = _blocked_mask(costs, allow_unknown)
    pot = potential(costs, goal, allow_unknown)
    if blocked[goal]:
        assert np.isinf(pot).all()
        return
    path = extract_path(pot, start, goal)
    if not np.isfinite(pot[start]):
        assert path is None
        return
    assert path is not None
    assert tuple(path[0]) == start and tuple(path[-1]) == goal
    _assert_path_safe(path, blocked)


def test_no_crossing_of_a_one_cell_thick_diagonal_wall():
    n = 20
    costs = np.zeros((n, n), np.uint8)
    idx = np.arange(n)
    costs[idx, idx] = LETHAL_OBSTACLE  # cells (i, i): 8-connected search slips between (i, i) and (i+1, i+1)
    assert extract_path(potential(costs, (0, 5)), (5, 0), (0, 5)) is None
    costs[12, 12] = 0  # one gap: the path must go through it
    path = extract_path(potential(costs, (0, 5)), (5, 0), (0, 5))
    assert path is not None
    _assert_path_safe(path, _blocked_mask(costs))
    side = np.sign(path[:, 0] - path[:, 1])
    crossings = np.flatnonzero(np.diff(side) != 0)
    assert len(crossings) >= 1
    for i in crossings:  # the side changes only at the gap
        assert np.all(np.abs(path[i : i + 2] - 12) <= 1.0)


def test_paths_are_smooth_not_grid_aligned():
    costs = np.zeros((40, 90), np.uint8)
    path = extract_path(potential(costs, (2, 3)), (33, 80), (2, 3))
    length = np.hypot(*np.diff(path, axis=0).T).sum()
    assert length == pytest.approx(math.hypot(31, 77), rel=0.02)  # 8-connected: +16%, 4-connected: +34%
    headings = np.degrees(np.arctan2(*np.diff(path, axis=0).T))
    assert np.mean(np.abs((headings % 45) - 22.5) < 20) > 0.8  # mostly off the 45-degree grid directions


def test_extract_path_rejects_a_potential_of_another_goal():
    pot = potential(np.zeros((5, 5), np.uint8), (0, 0))
    with pytest.raises(ValueError, match="goal"):
        extract_path(pot, (4, 4), (1, 1))


# ---------------------------------------------------------------------------------------------------------
# Planner in world coordinates


def _rooms(grid):
    """Two rooms joined by a door, inflated by build_costmap."""
    static = np.zeros(grid.shape, np.int8)
    static[[0, -1], :] = 100
    static[:, [0, -1]] = 100
    static[:, 40] = 100
    static[25:35, 40] = 0  # a 0.5 m door
    return build_costmap(static, [], grid)


def test_planner_world_path_is_deterministic_and_stays_free():
    grid = GridSpec((-1.0, 2.0), 0.05, (60, 80))
    costs = _rooms(grid)
    start, goal = np.array([-0.2, 2.4]), np.array([2.6, 4.6])
    p1 = NavfnPlanner(costs, grid).plan(start, goal)
    p2 = plan(costs, grid, start, goal)
    assert p1 is not None
    np.testing.assert_array_equal(p1, p2)
    np.testing.assert_array_equal(p1[0], start)
    np.testing.assert_array_equal(p1[-1], goal)
    cells = grid.world_to_cell(p1)
    assert (costs[cells[:, 0], cells[:, 1]] < INSCRIBED_INFLATED_OBSTACLE).all()
    door = (cells[:, 1] == 40).nonzero()[0]
    assert len(door) > 0 and np.all((cells[door, 0] >= 25) & (cells[door, 0] < 35))


def test_planner_reuses_one_field_per_goal():
    grid = GridSpec((0.0, 0.0), 0.05, (60, 80))
    costs = _rooms(grid)
    planner = NavfnPlanner(costs, grid)
    goals = [np.array([0.5, 0.5]), np.array([3.5, 2.5]), np.array([0.6, 2.4])]
    for a in goals:
        for b in goals:
            if a is not b:
                assert planner.plan(a, b) is not None
    g = tuple(grid.world_to_cell(goals[1]))
    assert planner.potential_to(g) is planner.potential_to(g)
    np.testing.assert_array_equal(planner.potential_to(g), potential(costs, g))


def test_planner_returns_none_for_blocked_outside_or_unreachable_endpoints():
    grid = GridSpec((0.0, 0.0), 0.05, (60, 80))
    costs = _rooms(grid)
    planner = NavfnPlanner(costs, grid)
    free = np.array([0.5, 0.5])
    # start on the one-cell middle wall: its cell is cleared, but every neighbour is inscribed
    assert planner.plan(np.array([2.0, 1.0]), free) is None
    assert planner.plan(free, np.array([2.0, 0.07])) is None  # goal inside the inscribed radius of a wall
    assert planner.plan(free, np.array([9.0, 1.0])) is None  # outside the grid
    assert planner.plan(np.array([9.0, 1.0]), free) is None
    sealed = costs.copy()
    sealed[:, 36:45] = LETHAL_OBSTACLE  # close the door: the other room is unreachable
    assert NavfnPlanner(sealed, grid).plan(free, np.array([3.5, 2.5])) is None
    unknown = costs.copy()
    unknown[:, 30:50] = NO_INFORMATION
    assert NavfnPlanner(unknown, grid).plan(free, np.array([3.5, 2.5])) is None
    assert NavfnPlanner(unknown, grid, allow_unknown=True).plan(free, np.array([3.5, 2.5])) is not None


def _block(kind):
    """A free 20 x 20 grid of 1 m cells with a 5 x 5 block (rows and columns 8..12) of cost ``kind``."""
    costs = np.zeros((20, 20), np.uint8)
    costs[8:13, 8:13] = kind
    return costs, GridSpec((0.0, 0.0), 1.0, (20, 20))


@pytest.mark.parametrize("kind", [INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE])
def test_start_cell_is_cleared_like_nav2(kind):
    # nav2's clearRobotCell: a robot standing in a blocked cell plans out through a passable neighbour
    costs, grid = _block(kind)
    planner = NavfnPlanner(costs, grid)
    edge, goal = np.array([8.5, 10.5]), np.array([2.5, 2.5])  # edge cell (row 10, col 8) of the block
    path = planner.plan(edge, goal)
    assert path is not None
    np.testing.assert_array_equal(path[0], edge)
    np.testing.assert_array_equal(path[-1], goal)
    cells = grid.world_to_cell(path)
    outside = cells[(cells != [10, 8]).any(axis=1)]
    assert (
        len(outside) > 5 and (costs[outside[:, 0], outside[:, 1]] == 0).all()
    )  # it leaves the block at once
    assert planner.plan(np.array([10.5, 10.5]), goal) is None  # centre: every neighbour blocked too
    # clearing is per plan: the cached field of the goal is untouched, and the block stays blocked
    assert np.isinf(planner.potential_to((2, 2))[8:13, 8:13]).all()
    assert planner.plan(goal, edge) is None


def test_only_a_lethal_goal_is_refused_an_inscribed_one_is_unreachable():
    costs, grid = _block(INSCRIBED_INFLATED_OBSTACLE)
    costs[10, 10] = LETHAL_OBSTACLE
    planner = NavfnPlanner(costs, grid)
    start = np.array([2.5, 2.5])
    assert planner.goal_refused(np.array([10.5, 10.5]))  # lethal: refused outright (nav2 GoalOccupied)
    assert not planner.goal_refused(np.array([8.5, 10.5]))  # inscribed: not refused ...
    assert planner.plan(start, np.array([8.5, 10.5])) is None  # ... but the wavefront never enters it
    assert planner.goal_refused(np.array([25.0, 2.0]))  # outside the grid
    assert planner.plan(start, np.array([7.5, 10.5])) is not None  # next to the block: free


def test_start_equal_to_goal_gives_the_one_point_path():
    costs, grid = _block(INSCRIBED_INFLATED_OBSTACLE)
    planner = NavfnPlanner(costs, grid)
    p = np.array([3.25, 4.75])
    np.testing.assert_array_equal(planner.plan(p, p), [p])
    assert planner.plan(np.array([10.5, 10.5]), np.array([10.5, 10.5])) is not None  # inscribed, not lethal
    costs[10, 10] = LETHAL_OBSTACLE
    assert NavfnPlanner(costs, grid).plan(np.array([10.5, 10.5]), np.array([10.5, 10.5])) is None


# ---------------------------------------------------------------------------------------------------------
# Follower


def _drive(follower, pose, dt=0.05, max_steps=4000):
    """Unicycle integration of the follower's commands; returns the trajectory and the commands."""
    poses, commands = [pose.copy()], []
    for _ in range(max_steps):
        if follower.done(pose):
            break
        v, w = follower.command(pose)
        commands.append((v, w))
        pose = pose + dt * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
        poses.append(pose.copy())
    return np.array(poses), np.array(commands)


def _distance_to_polyline(points, path):
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.einsum("pij,ij->pi", points[:, None, :] - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    closest = a + t[..., None] * ab
    return np.min(np.linalg.norm(points[:, None, :] - closest, axis=2), axis=1)


def test_follower_tracks_an_l_shaped_path_to_its_end():
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0]])
    cfg = FollowerConfig()
    follower = PathFollower(path, cfg)
    poses, commands = _drive(follower, np.array([0.0, 0.0, 0.0]))
    assert follower.done(poses[-1])
    assert np.linalg.norm(poses[-1, :2] - path[-1]) <= cfg.goal_tolerance
    assert _distance_to_polyline(poses[:, :2], path).max() < 0.12
    assert np.all(commands[:, 0] >= 0) and np.all(commands[:, 0] <= cfg.max_linear_speed + 1e-12)
    assert np.all(np.abs(commands[:, 1]) <= cfg.max_angular_speed + 1e-12)
    assert follower.command(poses[-1]) == (0.0, 0.0)


def test_follower_with_max_shortcut_cuts_the_corner_less_and_still_ends():
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0]])
    cut = {}
    for shortcut in (None, 0.02):
        follower = PathFollower(path, FollowerConfig(lookahead=0.4, max_shortcut=shortcut))
        poses, _ = _drive(follower, np.array([0.0, 0.0, 0.0]))
        assert follower.done(poses[-1])
        cut[shortcut] = _distance_to_polyline(poses[:, :2], path).max()
    assert cut[0.02] < 0.6 * cut[None]
    assert cut[0.02] < 0.05


def test_follower_turns_in_place_when_facing_away():
    follower = PathFollower(np.array([[0.0, 0.0], [2.0, 0.0]]))
    v, w = follower.command(np.array([0.0, 0.0, math.pi * 0.9]))
    assert v == 0.0 and w < 0.0  # shortest turn back towards +x is clockwise from 162 degrees
    poses, _ = _drive(follower, np.array([0.0, 0.0, math.pi * 0.9]))
    assert follower.done(poses[-1])


def test_follower_keeps_to_a_path_that_doubles_back():
    # A U-turn around a thin wall: the return leg is close to the outbound leg; the follower must not jump.
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.45], [0.0, 0.45]])
    follower = PathFollower(path)
    poses, _ = _drive(follower, np.array([0.0, 0.0, 0.0]))
    assert follower.done(poses[-1])
    assert poses[:, 0].max() > 2.8
    assert _distance_to_polyline(poses[:, :2], path).max() < 0.15


def test_follower_rejects_bad_input():
    with pytest.raises(ValueError, match="path"):
        PathFollower(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="lookahead"):
        FollowerConfig(lookahead=0.0)
    with pytest.raises(ValueError, match="max_shortcut"):
        FollowerConfig(max_shortcut=-0.01)


# ---------------------------------------------------------------------------------------------------------
# The one ground-truth planner


@pytest.fixture(scope="module")
def walled_world():
    """A 6 x 3 m room split by a wall at x = 3 with a 1 m door at y 2..3 (the far side of the wall)."""
    from uncertnav_env.world.fileformat import world_from_dict

    return world_from_dict(
        {
            "format": "uncertnav-world",
            "version": 1,
            "name": "door",
            "obstacles": [
                {"kind": "wall", "points": [[0, 0], [6, 0], [6, 3], [0, 3], [0, 0]], "thickness": 0.1},
                {"kind": "wall", "points": [[3, 0], [3, 2]], "thickness": 0.1},
            ],
            "start": {"xy": [1.0, 1.0]},
            "goals": [{"name": "a", "xy": [1.0, 1.0]}, {"name": "b", "xy": [5.0, 1.0]}],
        }
    )


def test_ground_truth_planner_keeps_its_clearance_and_looks_ahead_along_the_plan(walled_world):
    import shapely

    from uncertnav_env.planning.expert import GroundTruthPlanner, ground_truth_planner

    planner = ground_truth_planner(walled_world, 0.18, 1.2)  # clearance 0.33 m
    a, b = np.array([1.0, 1.0]), np.array([5.0, 1.0])
    path = planner.plan(a, b)
    assert path is not None and np.allclose(path[[0, -1]], [a, b])
    solids = shapely.union_all([shapely.Polygon(s.polygon) for s in walled_world.solids])
    assert shapely.distance(shapely.LineString(path), solids) > 0.33 - 0.05  # one cell of raster slack
    assert path[:, 1].max() > 2.0  # through the door
    ahead = planner.lookahead(a, b, 1.0)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    k = np.searchsorted(arc, 1.0)
    assert shapely.distance(shapely.Point(ahead), shapely.LineString(path[: k + 1])) < 1e-9
    kept = planner._route[1]
    assert np.allclose(planner.lookahead(a, b, 100.0), b)
    # the kept plan is reused from a point near it, and replaced when the start strays
    assert planner.lookahead(path[5], b, 0.5) is not None and planner._route[1] is kept
    far = planner.lookahead(np.array([1.0, 2.5]), b, 0.5)
    assert far is not None and planner._route[1] is not kept
    # a goal inside the clearance of the wall is refused; fields are bounded on request
    assert planner.plan(a, np.array([2.8, 1.0])) is None
    small = GroundTruthPlanner(walled_world, 0.3, 1.2, 0.1, max_fields=1)
    for goal in (b, np.array([4.0, 2.0]), np.array([5.0, 2.0])):
        assert small.plan(a, goal) is not None
    assert len(small.navfn._fields) == 1
