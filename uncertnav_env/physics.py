"""Rigid-body physics: a differential-drive disc robot among the world's static solids (Pymunk).

Every solid the robot can hit (``z_min < H``, paper eq. 1: glass panes and table tops included, shelf boards
above the robot excluded) becomes a static :class:`pymunk.Poly` (non-convex footprints are triangulated);
the robot is a dynamic circle of infinite moment. An action lasts ``dt`` and is integrated in ``substeps``
fixed Pymunk steps, chosen so the robot moves at most :data:`MAX_SUBSTEP_TRAVEL` per substep at top speed:
a contact is then always caught while the disc overlaps a 2 cm glass pane by less than its radius, so the
robot cannot tunnel through it. Collisions come from Pymunk contacts (a ``pre_solve`` handler) and are
attributed to the world-file obstacle, its part and material (:class:`Collision`).

Velocity control: at every substep the body-frame command ``(v, w)`` is turned into the world-frame velocity
of the exact unicycle arc over that substep (chord direction ``yaw + w h / 2``, length ``v h sinc(w h / 2)``),
so free driving reproduces the differential-drive kinematics exactly. Pymunk detects the contacts; they are
resolved here, not by its impulse solver: after a substep the disc is pushed out of any overlap along the
contact normal (to a resting overlap of 1 mm), and in the next substep the component of the command that
points into a touched surface is removed, so the robot slides along walls. The whole state is the pose and
the last contact normals, which pickle and deepcopy exactly (Pymunk's hidden solver biases do not).

Steps that cannot touch anything (the robot stays at least :data:`FREE_MARGIN` clear of every obstacle, known
from one Pymunk nearest-point query per free disc of :data:`FREE_QUERY_REACH`) skip Pymunk: the substeps are
integrated in Python exactly as Pymunk integrates a free body, to the same bits, several times faster.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
import shapely
from numba import njit

from uncertnav_env.robot import RobotConfig
from uncertnav_env.validate import is_int, is_number
from uncertnav_env.world.model import World

MAX_SUBSTEP_TRAVEL = 0.02
"""Largest distance [m] the robot may move in one substep at top speed (the default substeps obey it)."""

DT_RANGE = (1e-3, 1.0)
"""Allowed duration [s] of one step (``dt``): a control period of 1 ms to 1 s (a 2D lidar scans at 5-40 Hz)."""

MAX_SUBSTEPS = 1_000
"""Most Pymunk substeps per step (a few ms of work): the default count for ``dt`` at the robot's top speed, or an
explicit ``substeps``, beyond this is refused instead of stalling every step."""

_contact_point_set = pymunk._chipmunk_cffi.lib.cpArbiterGetContactPointSet

_ROBOT, _OBSTACLE = 1, 2
"""Collision types and filter categories of robot and obstacles (only robot-obstacle pairs collide)."""

FREE_QUERY_REACH = 1.0
"""How far [m] beyond the robot's edge one free-space query looks (:meth:`Physics.step` skips the Pymunk
substeps while the robot stays inside the free disc found)."""

FREE_MARGIN = 0.01
"""Clearance [m] a step must keep from every obstacle to be integrated without Pymunk (no contact possible)."""

_RESTING_OVERLAP = 1e-3
"""Overlap [m] left between the robot and a surface it is pressed against (keeps the contact alive)."""


@dataclass(frozen=True)
class Collision:
    """A contact between the robot and a solid, attributed to the world-file obstacle it belongs to."""

    obstacle: int
    """Index of the obstacle in the world file (``Solid.obstacle``)."""
    part: str
    """Which part was hit (``Solid.part``: wall, pane, mullion, top, leg, seat, board, post, block)."""
    material: str
    """Material of that part (``Solid.material``: concrete, glass, wood, ...)."""


def _record_contact(arbiter: pymunk.Arbiter, space: pymunk.Space, contacts: list) -> None:
    """Pymunk ``pre_solve`` callback: record the obstacle, the robot-to-obstacle normal and the overlap depth
    [m]; the contact is resolved by :meth:`Physics.step`, not by Pymunk's impulse solver."""
    points = _contact_point_set(arbiter._arbiter)  # the struct ContactPointSet wraps, without its objects
    depth = -min(points.points[i].distance for i in range(points.count))
    contacts.append((arbiter.shapes[1].collision, arbiter.normal, depth))
    arbiter.process_collision = False


def _convex_pieces(polygon: np.ndarray) -> list[list[tuple[float, float]]]:
    """The CCW footprint when convex, else its constrained Delaunay triangles (Pymunk polys are convex)."""
    pts = [tuple(p) for p in polygon.tolist()]
    k = len(pts)
    for i in range(k):  # a CCW polygon is convex when it never turns clockwise
        (ax, ay), (bx, by), (cx, cy) = pts[i], pts[(i + 1) % k], pts[(i + 2) % k]
        if (bx - ax) * (cy - by) - (by - ay) * (cx - bx) < -1e-12:
            triangles = shapely.get_parts(shapely.constrained_delaunay_triangles(shapely.Polygon(polygon)))
            return [[tuple(p) for p in t.exterior.coords[:3]] for t in triangles]
    return [pts]


def check_dt(dt: object, owner: str) -> float:
    """``dt`` [s] as a float when it is a number within :data:`DT_RANGE`, else ``ValueError`` naming ``owner``,
    the value and the range."""
    lo, hi = DT_RANGE
    if not is_number(dt, finite=False) or not lo <= dt <= hi:  # NaN fails too
        raise ValueError(f"{owner}: dt must be a number of seconds in [{lo:g}, {hi:g}], got {dt!r}")
    return float(dt)


class Physics:
    """Pymunk simulation of one robot in ``world`` (see the module docstring).

    Args:
        world: the floor; its collidable solids become static shapes.
        robot: the robot's size and speed limits.
        dt: duration of one :meth:`step` [s], within :data:`DT_RANGE`.
        substeps: Pymunk steps per :meth:`step`, at most :data:`MAX_SUBSTEPS`; default: the fewest that keep the
            travel per substep at top speed within :data:`MAX_SUBSTEP_TRAVEL`. More than a quarter radius per
            substep is refused.
    """

    def __init__(
        self, world: World, robot: RobotConfig = RobotConfig(), dt: float = 0.1, substeps: int | None = None
    ):
        dt = check_dt(dt, "Physics")
        if substeps is None:
            needed = robot.max_linear_speed * dt / MAX_SUBSTEP_TRAVEL - 1e-9
            if needed > MAX_SUBSTEPS:
                raise ValueError(
                    f"Physics: dt={dt} s at max_linear_speed={robot.max_linear_speed} m/s needs {needed:.3g} "
                    f"substeps of {MAX_SUBSTEP_TRAVEL} m, more than MAX_SUBSTEPS={MAX_SUBSTEPS}: use a shorter "
                    f"dt or a slower robot"
                )
            substeps = max(1, math.ceil(needed))
        if not is_int(substeps) or not 1 <= substeps <= MAX_SUBSTEPS:
            raise ValueError(
                f"Physics: substeps must be an integer in [1, {MAX_SUBSTEPS}] (MAX_SUBSTEPS), got {substeps!r}"
            )
        travel = robot.max_linear_speed * dt / substeps
        if travel > robot.radius / 4:
            raise ValueError(
                f"Physics: substeps={substeps} lets the robot move {travel:.3f} m per substep at top speed, "
                f"more than a quarter of its radius ({robot.radius} m): it could tunnel through thin glass"
            )
        self.world, self.robot, self.dt, self.substeps = world, robot, float(dt), substeps
        self._h = self.dt / substeps
        self.space = pymunk.Space()
        obstacle_filter = pymunk.ShapeFilter(categories=_OBSTACLE, mask=_ROBOT)
        seen: set[tuple] = set()
        shapes = []
        identity = pymunk.Transform.identity()  # given once: Poly() builds a new one per shape otherwise
        for solid in world.collidable_solids(robot.height):
            key = (solid.obstacle, solid.part, solid.material, solid.polygon.tobytes())
            if key in seen:  # stacked shelf boards share one footprint
                continue
            seen.add(key)
            collision = Collision(solid.obstacle, solid.part, solid.material)
            for piece in _convex_pieces(solid.polygon):
                shape = pymunk.Poly(self.space.static_body, piece, identity)
                shape.collision_type, shape.filter, shape.friction = _OBSTACLE, obstacle_filter, 0.0
                shape.collision = collision
                shapes.append(shape)
        self.space.add(*shapes)  # one call: a map-derived world has >10k static shapes
        self.body = pymunk.Body(1.0, math.inf)
        self.shape = pymunk.Circle(self.body, robot.radius)
        self.shape.collision_type, self.shape.friction = _ROBOT, 0.0
        self.shape.filter = pymunk.ShapeFilter(categories=_ROBOT, mask=_OBSTACLE)
        self._contacts: list[tuple[Collision, pymunk.Vec2d, float]] = []
        self.space.on_collision(_ROBOT, _OBSTACLE, pre_solve=_record_contact, data=self._contacts)
        self._query_filter = pymunk.ShapeFilter(categories=_ROBOT, mask=_OBSTACLE)
        self._free_centre, self._free_radius = (0.0, 0.0), -1.0
        self.reset(world.start)

    @property
    def pose(self) -> np.ndarray:
        """``(x [m], y [m], yaw [rad])`` with yaw in ``[-pi, pi)`` (a new array each call)."""
        if self._pose is None:
            x, y, angle = self._free if self._free is not None else (*self.body.position, self.body.angle)
            self._pose = np.array((x, y, (angle + math.pi) % (2.0 * math.pi) - math.pi))
        return self._pose.copy()

    def reset(self, pose) -> None:
        """Place the robot at ``pose = (x, y, yaw)`` at rest; contact history is cleared."""
        x, y, yaw = (float(v) for v in pose)
        if not all(map(math.isfinite, (x, y, yaw))):
            raise ValueError(f"Physics.reset: pose must be finite, got {tuple(pose)!r}")
        if self.body.space is not None:
            self.space.remove(self.body, self.shape)  # drops cached contacts: a reset starts fresh
        self.body.position, self.body.angle = (x, y), yaw
        self.body.velocity, self.body.angular_velocity = (0.0, 0.0), 0.0
        self.space.add(self.body, self.shape)
        self._contacts.clear()
        self._normals: list[pymunk.Vec2d] = []
        self._pose: np.ndarray | None = None
        self._free: tuple[float, float, float] | None = None
        """The pose while driving free of obstacles (:meth:`_drive_free`); None when the body holds it."""

    def free_state(self) -> tuple[float, float, float, float, float, float] | None:
        """``(x [m], y [m], angle [rad], cx [m], cy [m], r [m])`` while the robot touches no surface: its
        unwrapped pose and the free disc of :meth:`_clear_of_obstacles` (what a batch of robots keeps in arrays
        for :func:`drive_free_batch`); None while it rests against a surface (Pymunk holds the state)."""
        if self._normals:
            return None
        x, y, angle = self._free if self._free is not None else (*self.body.position, self.body.angle)
        return x, y, angle, *self._free_centre, self._free_radius

    def set_free_state(self, x: float, y: float, angle: float, cx: float, cy: float, r: float) -> None:
        """Take back a :meth:`free_state` that :func:`drive_free_batch` advanced."""
        self._free, self._free_centre, self._free_radius, self._pose = (x, y, angle), (cx, cy), r, None

    def obstacle_near(self, xy, margin: float = 0.0) -> Collision | None:
        """The obstacle nearest to ``xy`` [m] if a robot placed there would be within ``margin`` [m] of it."""
        hit = self.space.point_query_nearest(
            (float(xy[0]), float(xy[1])), self.robot.radius + margin, self._query_filter
        )
        return None if hit is None else hit.shape.collision

    def step(self, v: float, w: float) -> Collision | None:
        """Drive with body-frame linear speed ``v`` [m/s] and turn rate ``w`` [rad/s] for ``dt``.

        Commands are used as given (limits are the caller's business). Returns the first contact of the step,
        or None when the robot touched nothing.
        """
        self._pose = None
        x, y, angle = self._free if self._free is not None else (*self.body.position, self.body.angle)
        h = self._h
        half = 0.5 * w * h
        chord = v * (math.sin(half) / half if half != 0.0 else 1.0)
        heading = angle + half
        if not self._normals and self._clear_of_obstacles(x, y, abs(v) * self.dt):
            self._drive_free(x, y, angle, chord, heading, half, w)
            return None
        body, contacts, normals = self.body, self._contacts, self._normals
        if self._free is not None:  # hand the pose back to Pymunk
            body.position, body.angle, self._free = (x, y), angle, None
        body.angular_velocity = w
        substep = self.space.step
        first = None
        for _ in range(self.substeps):
            vx, vy = chord * math.cos(heading), chord * math.sin(heading)
            for n in normals:  # no pushing into a surface touched in the previous substep
                into = vx * n.x + vy * n.y
                if into > 0.0:
                    vx, vy = vx - into * n.x, vy - into * n.y
            body.velocity = (vx, vy)
            substep(h)
            heading += 2.0 * half
            if contacts:
                if first is None:
                    first = contacts[0][0]
                normals = []
                for _, n, depth in contacts:  # push out of the overlap along the contact normal
                    if depth > _RESTING_OVERLAP:
                        x, y = body.position
                        push = depth - _RESTING_OVERLAP
                        body.position = (x - push * n.x, y - push * n.y)
                    normals.append(n)
                contacts.clear()
            elif normals:
                normals = []
        self._normals = normals
        return first

    def _clear_of_obstacles(self, x: float, y: float, travel: float) -> bool:
        """Whether every point within ``travel`` [m] of the centre ``(x, y)`` [m] keeps the disc at least
        :data:`FREE_MARGIN` from every obstacle. One Pymunk query finds the free disc around the centre (up to
        :data:`FREE_QUERY_REACH` beyond the robot); later steps inside that disc need no query."""
        cx, cy = self._free_centre
        if math.hypot(x - cx, y - cy) + travel <= self._free_radius:
            return True
        reach = self.robot.radius + FREE_QUERY_REACH
        hit = self.space.point_query_nearest((x, y), reach, self._query_filter)
        gap = (hit.distance if hit is not None else reach) - self.robot.radius
        self._free_centre, self._free_radius = (x, y), gap - FREE_MARGIN
        return travel <= self._free_radius

    def _drive_free(self, x, y, angle, chord: float, heading: float, half: float, w: float) -> None:
        """The substeps of :meth:`step` when no contact can occur, integrated as Pymunk integrates a free body
        (``p += v h``, then ``angle += w h``, per substep): the same pose to the bit, kept in ``_free`` without
        a Pymunk call until a step near an obstacle hands it back."""
        h = self._h
        for _ in range(self.substeps):
            x += chord * math.cos(heading) * h
            y += chord * math.sin(heading) * h
            angle += w * h
            heading += 2.0 * half
        self._free = (x, y, angle)


@njit(cache=True)
def drive_free_batch(state, v, w, active, dt, substeps, moved) -> None:
    """Advance every ``active`` robot whose free disc holds its whole step, as :meth:`Physics.step` drives a
    free robot (the same operations in the same order: the same bits), and mark it in ``moved``.

    ``state``: (N, 6) float64 rows of :meth:`Physics.free_state` (updated in place); ``v`` [m/s], ``w``
    [rad/s]: (N,) commands; ``dt`` [s] and ``substeps`` as the robots' :class:`Physics`. A robot left unmoved
    (inactive, or its step may leave the disc) needs :meth:`Physics.step`. The disc test keeps 1 nm to spare, so
    it never passes where the Python test would not."""
    h = dt / substeps
    for i in range(state.shape[0]):
        moved[i] = False
        if not active[i]:
            continue
        x, y, angle = state[i, 0], state[i, 1], state[i, 2]
        dx, dy = x - state[i, 3], y - state[i, 4]
        if not math.sqrt(dx * dx + dy * dy) + abs(v[i]) * dt <= state[i, 5] - 1e-9:
            continue
        half = 0.5 * w[i] * h
        chord = v[i] * (math.sin(half) / half if half != 0.0 else 1.0)
        heading = angle + half
        for _ in range(substeps):
            x += chord * math.cos(heading) * h
            y += chord * math.sin(heading) * h
            angle += w[i] * h
            heading += 2.0 * half
        state[i, 0], state[i, 1], state[i, 2] = x, y, angle
        moved[i] = True
