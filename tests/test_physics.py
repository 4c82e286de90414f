"""Physics: no tunnelling through glass and table tops, contact attribution, exact free kinematics."""

import copy
import math
import pickle

import numpy as np
import pytest
import shapely

from uncertnav_env.physics import MAX_SUBSTEP_TRAVEL, Collision, Physics
from uncertnav_env.robot import RobotConfig
from uncertnav_env.world.fileformat import world_from_dict
from uncertnav_env.world.model import Solid, World

ROBOT = RobotConfig()
R = ROBOT.radius
PENETRATION_TOL = MAX_SUBSTEP_TRAVEL + 0.005
"""Deepest overlap [m] the robot may reach: one substep at top speed (plus Pymunk's slop)."""


def make_world(obstacles, goals=((1.0, 1.0),), start=(1.0, 1.0)):
    """A 30 x 30 m walled room with ``obstacles`` (world-file mappings; index 0 is the outer wall)."""
    return world_from_dict(
        {
            "format": "uncertnav-world",
            "version": 1,
            "name": "physics_test",
            "start": {"xy": list(start)},
            "goals": [{"name": f"g{i}", "xy": list(g)} for i, g in enumerate(goals)],
            "obstacles": [{"kind": "wall", "points": [[0, 0], [30, 0], [30, 30], [0, 30], [0, 0]]}]
            + list(obstacles),
        }
    )


def footprint(world, obstacle, part):
    return shapely.union_all(
        [shapely.Polygon(s.polygon) for s in world.solids if s.obstacle == obstacle and s.part == part]
    )


def arc_reference(pose, v, w, dt):
    """Closed-form unicycle motion for ``dt`` [s]."""
    x, y, th = pose
    if abs(w) < 1e-12:
        return np.array([x + v * dt * math.cos(th), y + v * dt * math.sin(th), th])
    return np.array(
        [
            x + v / w * (math.sin(th + w * dt) - math.sin(th)),
            y - v / w * (math.cos(th + w * dt) - math.cos(th)),
            th + w * dt,
        ]
    )


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_default_substeps_keep_travel_within_two_centimetres():
    phys = Physics(make_world([]))
    assert phys.substeps == 5
    assert ROBOT.max_linear_speed * phys.dt / phys.substeps <= MAX_SUBSTEP_TRAVEL + 1e-12
    fast = Physics(make_world([]), RobotConfig(max_linear_speed=2.0))
    assert fast.substeps == 10


def test_too_few_substeps_are_refused():
    with pytest.raises(ValueError, match="tunnel"):
        Physics(make_world([]), substeps=1)
    with pytest.raises(ValueError, match="substeps"):
        Physics(make_world([]), substeps=0)
    with pytest.raises(ValueError, match="dt"):
        Physics(make_world([]), dt=-0.1)


def test_robot_config_validates_fields():
    with pytest.raises(ValueError, match="RobotConfig.radius"):
        RobotConfig(radius=0.0)
    with pytest.raises(ValueError, match="RobotConfig.max_angular_speed"):
        RobotConfig(max_angular_speed=float("nan"))


def test_free_driving_integrates_differential_drive_kinematics():
    phys = Physics(make_world([]))
    rng = np.random.default_rng(0)
    pose = np.array([15.0, 15.0, 0.3])
    phys.reset(pose)
    for _ in range(200):
        v = rng.uniform(-1.0, 1.0)
        w = rng.choice([0.0, rng.uniform(-2.0, 2.0)])
        pose = arc_reference(pose, v, w, phys.dt)
        assert phys.step(v, w) is None
        got = phys.pose
        np.testing.assert_allclose(got[:2], pose[:2], atol=1e-9)
        assert abs(wrap(got[2] - pose[2])) < 1e-9
        pose[2] = got[2]


def test_pure_rotation_stays_in_place():
    phys = Physics(make_world([]))
    phys.reset((10.0, 10.0, 0.0))
    for _ in range(20):
        phys.step(0.0, 2.0)
    np.testing.assert_allclose(phys.pose, [10.0, 10.0, wrap(4.0)], atol=1e-12)


def _approach_trials(world, obstacle, part, rng, n):
    """``n`` straight top-speed drives toward random points on the edges of (obstacle, part), each from a
    random angle within 60 deg of the edge's outward normal, starting 1 m plus a radius away."""
    poly = footprint(world, obstacle, part)
    coords = np.asarray(poly.exterior.coords)
    trials = []
    while len(trials) < n:
        k = rng.integers(len(coords) - 1)
        a, b = coords[k], coords[k + 1]
        length = np.hypot(*(b - a))
        if length < 4 * R:
            continue  # the short ends of a pane: mullions cover them
        t = rng.uniform(2 * R, length - 2 * R) / length
        target = a + t * (b - a)
        tangent = (b - a) / length
        outward = np.array([tangent[1], -tangent[0]])  # exterior of a shapely CCW ring is on the right
        if poly.contains(shapely.Point(target + 0.01 * outward)):
            outward = -outward
        angle = rng.uniform(-math.radians(60), math.radians(60))
        c, s = math.cos(angle), math.sin(angle)
        direction = np.array([c * outward[0] - s * outward[1], s * outward[0] + c * outward[1]])
        start = target + (1.0 + R) * direction
        yaw = math.atan2(-direction[1], -direction[0])
        trials.append((np.array([*start, yaw]), outward, target))
    return poly, trials


@pytest.mark.parametrize(
    ("obstacle", "part", "material"),
    [
        ({"kind": "glass", "points": [[12, 10], [12, 20]], "mullion_spacing": 0}, "pane", "glass"),
        ({"kind": "glass", "points": [[8, 12], [20, 19]], "mullion_spacing": 0}, "pane", "glass"),
        ({"kind": "table", "center": [15, 15], "size": [2.0, 1.2], "yaw_deg": 25}, "top", "wood"),
        ({"kind": "bench", "center": [15, 15], "size": [2.5, 0.5], "yaw_deg": -60}, "seat", "wood"),
    ],
)
def test_top_speed_approaches_collide_and_never_pass(obstacle, part, material):
    world = make_world([obstacle])
    phys = Physics(world)
    rng = np.random.default_rng(7)
    poly, trials = _approach_trials(world, 1, part, rng, 25)
    for start, outward, target in trials:
        phys.reset(start)
        first = None
        for step in range(40):  # 4 s at top speed: 1 m to the obstacle, then 3 s pushing into it
            hit = phys.step(ROBOT.max_linear_speed, 0.0)
            first = first or hit
            x, y, _ = phys.pose
            centre = shapely.Point(x, y)
            assert centre.distance(poly) >= R - PENETRATION_TOL, (start, step)
            side = np.dot([x, y] - target, outward)
            along = abs(np.dot([x, y] - target, [outward[1], -outward[0]]))
            if along < 0.5:  # still in front of the approached edge: never on its far side
                assert side > 0, (start, step)
        assert first == Collision(1, part, material), start


def test_pushing_into_glass_for_long_never_passes():
    world = make_world([{"kind": "glass", "points": [[12, 5], [12, 25]], "mullion_spacing": 0}])
    phys = Physics(world)
    phys.reset((11.0, 15.0, 0.0))
    hits = [phys.step(1.0, 0.0) for _ in range(300)]
    assert hits[0] is None and all(h == Collision(1, "pane", "glass") for h in hits[10:])
    pane_face = 12 - 0.01
    assert pane_face - R - PENETRATION_TOL <= phys.pose[0] <= pane_face - R + 1e-3 + 1e-9  # Pymunk slop


def test_oblique_contact_slides_along_the_wall():
    world = make_world([{"kind": "wall", "points": [[5, 10], [25, 10]], "thickness": 0.2}])
    phys = Physics(world)
    phys.reset((10.0, 9.0, math.radians(45)))
    for _ in range(60):
        phys.step(1.0, 0.0)
    x, y, _ = phys.pose
    assert abs(y - (9.9 - R)) < PENETRATION_TOL  # against the wall's lower face
    assert x > 10.0 + 1.0 + 3.0  # kept the tangential part of the command: slid on (no sticking)


def test_no_false_contact_when_driving_past_at_a_centimetre():
    world = make_world([{"kind": "wall", "points": [[5, 10], [25, 10]], "thickness": 0.2}])
    phys = Physics(world)
    phys.reset((6.0, 9.9 - R - 0.01, 0.0))
    assert all(phys.step(1.0, 0.0) is None for _ in range(150))


def test_table_legs_and_shelf_boards_by_height():
    world = make_world(
        [
            {"kind": "shelf", "center": [15, 15], "size": [1.6, 1.0], "lowest_board": 1.3, "height": 2.0},
            {"kind": "shelf", "center": [15, 20], "size": [1.6, 1.0], "lowest_board": 0.4},
        ]
    )
    phys = Physics(world)
    phys.reset((13.0, 15.0, 0.0))  # boards of obstacle 1 all above H = 1.2: drive under, between the posts
    assert all(phys.step(1.0, 0.0) is None for _ in range(40))
    phys.reset((13.0, 20.0, 0.0))
    hits = {h for h in (phys.step(1.0, 0.0) for _ in range(20)) if h}
    assert hits == {Collision(2, "board", "wood")}


def test_non_convex_block_is_not_filled_to_its_hull():
    u_shape = np.array([[10, 10], [14, 10], [14, 14], [13, 14], [13, 11], [11, 11], [11, 14], [10, 14.0]])
    room = make_world([])
    block = Solid(u_shape, "concrete", 0.0, 1.0, 1, "block")
    phys = Physics(World("u", (*room.solids, block), room.goals, room.start))
    assert phys.obstacle_near((12.0, 13.0)) is None  # inside the notch, clear of its arms
    phys.reset((12.0, 13.0, -math.pi / 2))
    hits = [phys.step(1.0, 0.0) for _ in range(25)]
    assert hits[0] is None and Collision(1, "block", "concrete") in hits
    assert phys.pose[1] > 11.0 + R - PENETRATION_TOL


def test_obstacle_near_and_margin():
    phys = Physics(make_world([{"kind": "wall", "points": [[5, 10], [25, 10]], "thickness": 0.2}]))
    assert phys.obstacle_near((10.0, 9.9 - R - 0.02)) is None
    assert phys.obstacle_near((10.0, 9.9 - R + 0.01)) == Collision(1, "wall", "concrete")
    assert phys.obstacle_near((10.0, 9.9 - R - 0.02), margin=0.05) == Collision(1, "wall", "concrete")


def test_reset_clears_contact_state_and_copies_continue_identically():
    world = make_world([{"kind": "glass", "points": [[12, 5], [12, 25]], "mullion_spacing": 0}])
    phys = Physics(world)
    phys.reset((11.0, 15.0, 0.2))
    for _ in range(12):  # in contact now, with cached Pymunk contact state
        phys.step(1.0, 0.5)
    clones = [copy.deepcopy(phys), pickle.loads(pickle.dumps(phys))]
    rng = np.random.default_rng(3)
    for _ in range(50):
        v, w = rng.uniform(-1, 1), rng.uniform(-2, 2)
        hits = [p.step(v, w) for p in [phys, *clones]]
        assert hits[1] == hits[0] and hits[2] == hits[0]
        for c in clones:
            np.testing.assert_array_equal(c.pose, phys.pose)
    fresh = Physics(world)
    for p in (phys, fresh):
        p.reset((11.0, 15.0, 0.0))
    for _ in range(20):
        assert phys.step(1.0, 0.3) == fresh.step(1.0, 0.3)
        np.testing.assert_array_equal(phys.pose, fresh.pose)


def test_steps_free_of_obstacles_skip_pymunk_and_match_it_to_the_bit(monkeypatch):
    """Away from obstacles a step is integrated without Pymunk (Physics._drive_free); poses and contacts
    must equal those of Pymunk's substeps exactly, also across the hand-overs near the walls."""
    world = make_world(
        [
            {"kind": "glass", "points": [[12, 5], [12, 25]], "mullion_spacing": 0},
            {"kind": "block", "polygon": [[5, 5], [7, 5], [7, 7], [5, 7]], "height": 1.0},
        ]
    )
    fast, reference = Physics(world), Physics(world)
    monkeypatch.setattr(reference, "_clear_of_obstacles", lambda *args: False)
    rng = np.random.default_rng(5)
    free = contacts = 0
    for start in ((11.0, 15.0, 0.0), (6.0, 8.0, -1.5), (20.0, 20.0, 2.0)):
        for p in (fast, reference):
            p.reset(start)
        for _ in range(300):
            v, w = rng.uniform(-0.2, 1.0), rng.uniform(-2, 2)
            hit = fast.step(v, w)
            free += fast._free is not None
            assert hit == reference.step(v, w)
            contacts += hit is not None
            np.testing.assert_array_equal(fast.pose, reference.pose)
    assert free > 100 and contacts > 10  # both paths were exercised
