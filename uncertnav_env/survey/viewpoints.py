"""Viewpoints of the mapping run, planned from the ground truth, and the coverage the run reaches.

Algorithm 1 (alpha = 0.01) needs dozens of beams ending in a cell before its occupancy passes the 0.75 lethal
threshold, and beams that graze a face pass through its cells and vote them free. A face seen only at grazing
angles therefore never becomes lethal, even in the oracle map built from the true distance y. The mapping run
plans for it, from the ground truth (docs/design.md section 5.6):

1. **Faces** (:func:`solid_faces`): points every ``sample_spacing`` along every edge of every collidable solid,
   with the outward normal, kept where the face is *exposed*: outside every other solid and in front of a place
   the robot's disc reaches (so the back of a shelf 0.3 m from a wall, or a wall behind a wall, does not count).
2. **Deficit**: after the goal tour, Algorithm 1 runs on the true distance of every recorded scan (the oracle
   map); each exposed face point whose cells do not pass the occupied threshold needs ``hit_margin`` times the
   beams one cell needs (:func:`required_hits`).
3. **Viewpoints** (:func:`plan_viewpoints`): candidates on a lattice of reached cells with ``clearance`` to spare;
   a candidate sees a face point when it lies within ``view_range``, within ``max_incidence`` of the face normal
   and in line of sight (a true-distance ray); a full turn there gives it about
   ``n_beams res cos(theta) / (turn_rate scan_period d)`` beams (:func:`expected_hits`). A greedy multi-cover
   picks the candidate that fills the most remaining deficit until every coverable point is covered.
4. The run drives to the viewpoints (nearest first), turning once at each; steps 2-4 repeat for ``rounds``.

:func:`face_coverage` reports the fractions of exposed face points that are viewable, viewed from near-normal,
viewed by enough beams, and lethal in each map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.spline import spline_for
from uncertnav_env.mapping.uncertainty_map import DEFAULT_CLAMP
from uncertnav_env.sensing.lidar import Lidar, flagged_segments
from uncertnav_env.sensing.raycast import build_segment_grid, cast_scan, stack_grids
from uncertnav_env.world.model import World, solid_footprints
from uncertnav_env.world.reachability import Reachability

_INSIDE = 0.01
"""Depth [m] inside the solid at which a face point is looked up in a raster (its cell is a solid cell)."""
_OUTSIDE = 0.02
"""Distance [m] in front of the face at which the point must be outside every solid to count as a face."""
_SIGHT_SLACK = 0.03
"""How much shorter [m] than the face point a line-of-sight ray may end and still count as reaching it."""


@dataclass(frozen=True)
class ViewpointConfig:
    """Settings of the viewpoint planner (module docstring).

    Attributes:
        sample_spacing: distance [m] between face points along an edge.
        view_range: (nearest, farthest) distance [m] from a viewpoint to a face point it covers.
        max_incidence: largest angle [rad] between the face normal and the ray to the viewpoint.
        lattice: spacing [m] of the candidate viewpoints.
        clearance: distance [m] beyond the robot radius a candidate keeps from every solid.
        hit_margin: planned beams per face point, in units of the beams its log-odds lacks.
        rounds: plan-and-drive rounds after the goal tour (0: the goal tour alone).
        dwell_scans: most scans recorded at one viewpoint, sweeping slowly (half a beam bin per scan).
        travel_speed: top speed [m/s] between viewpoints (the goal tour keeps the tour speed; scans are recorded
            all along).
        faces: which faces the viewpoints are planned for: ``"invisible"`` (default: those of the solids the
            lidar cannot see; the others are lethal in the SLAM layer of every costmap) or ``"all"``.
    """

    sample_spacing: float = 0.1
    view_range: tuple[float, float] = (0.4, 2.5)
    max_incidence: float = math.radians(40.0)
    lattice: float = 0.3
    clearance: float = 0.25
    hit_margin: float = 1.5
    rounds: int = 2
    dwell_scans: int = 60
    travel_speed: float = 0.8
    faces: str = "invisible"

    def __post_init__(self) -> None:
        lo, hi = self.view_range
        if not 0.0 <= lo < hi:
            raise ValueError(
                f"ViewpointConfig.view_range must be 0 <= near < far [m], got {self.view_range!r}"
            )
        if not 0.0 < self.max_incidence < math.pi / 2:
            raise ValueError(
                f"ViewpointConfig.max_incidence must be in (0, pi/2) [rad], got {self.max_incidence!r}"
            )
        for name in ("sample_spacing", "lattice", "hit_margin", "dwell_scans", "travel_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ViewpointConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.faces not in ("invisible", "all"):
            raise ValueError(f"ViewpointConfig.faces must be 'invisible' or 'all', got {self.faces!r}")
        if self.clearance < 0 or not isinstance(self.rounds, int) or self.rounds < 0:
            raise ValueError(
                f"ViewpointConfig: clearance must be >= 0 and rounds an integer >= 0, got {self.clearance!r}, "
                f"{self.rounds!r}"
            )


@dataclass(frozen=True)
class Faces:
    """Exposed face points of the collidable solids: ``points`` ``(F, 2)`` [m] on the faces, outward unit
    ``normals`` ``(F, 2)``, the world-file ``obstacle`` index ``(F,)`` and whether the lidar cannot see the
    solid (``invisible`` ``(F,)``: glass, table tops, bench seats, shelf boards)."""

    points: np.ndarray
    normals: np.ndarray
    obstacle: np.ndarray
    invisible: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    def cells(self, grid: GridSpec) -> np.ndarray:
        """``(F, 2)`` ``(row, col)`` of the cell just inside the solid at each point."""
        return grid.world_to_cell(self.points - _INSIDE * self.normals)


def _edge_points(solid_polygon: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points at the centres of ``spacing``-long pieces of every edge of a CCW polygon, and outward normals."""
    a = solid_polygon
    e = np.roll(a, -1, axis=0) - a
    length = np.hypot(e[:, 0], e[:, 1])
    keep = length > 1e-9
    a, e, length = a[keep], e[keep], length[keep]
    n = np.maximum(1, np.ceil(length / spacing).astype(np.int64))
    edge = np.repeat(np.arange(len(a)), n)
    frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + 0.5) / n[edge]
    normals = np.column_stack([e[:, 1], -e[:, 0]]) / length[:, None]  # CCW: outward is to the right
    return a[edge] + e[edge] * frac[:, None], normals[edge]


def solid_faces(
    world: World, reach: Reachability, robot_height: float, lidar_height: float, spacing: float
) -> Faces:
    """The exposed face points of ``world`` (module docstring, step 1); ``reach`` gives the reached cells."""
    solids = world.collidable_solids(robot_height)
    pts, nrm, obs, inv = [np.zeros((0, 2))], [np.zeros((0, 2))], [np.zeros(0, np.int64)], [np.zeros(0, bool)]
    for s in solids:
        p, n = _edge_points(np.asarray(s.polygon, dtype=np.float64), spacing)
        pts.append(p)
        nrm.append(n)
        obs.append(np.full(len(p), s.obstacle, np.int64))
        inv.append(np.full(len(p), s.specular or not s.visible_at(lidar_height), bool))
    points, normals = np.vstack(pts), np.vstack(nrm)
    tree = shapely.STRtree(solid_footprints(solids))
    front = shapely.points(points + _OUTSIDE * normals)
    covered = np.zeros(len(points), dtype=bool)
    covered[tree.query(front, predicate="intersects")[0]] = True
    grid = reach.grid
    reached = ndimage.binary_dilation(reach.reached, structure=np.ones((3, 3), bool))
    stand = grid.world_to_cell(points + (reach.robot_radius + 2 * grid.resolution) * normals)
    inside = grid.contains(stand)
    exposed = np.zeros(len(points), dtype=bool)
    exposed[inside] = reached[stand[inside, 0], stand[inside, 1]]
    keep = exposed & ~covered
    return Faces(points[keep], normals[keep], np.concatenate(obs)[keep], np.concatenate(inv)[keep])


def peak_vote(alpha: float, model: str = "laplace", clamp_high: float = DEFAULT_CLAMP[1]) -> float:
    """The largest log-odds one beam adds to a cell in Algorithm 1: ``alpha * logit(H)`` at the peak of eq. 7,
    with ``H`` clamped to ``clamp_high``."""
    t = np.linspace(-4.0, 8.0, 2401)
    peak = min(float(np.max(spline_for(model).occupancy(t))), clamp_high)
    return alpha * math.log(peak / (1.0 - peak))


def required_hits(
    alpha: float, occupied: float, model: str = "laplace", clamp_high: float = DEFAULT_CLAMP[1]
) -> int:
    """Fewest beams ending in a cell that lift its Algorithm-1 occupancy from 0.5 to ``occupied``: the
    threshold's log-odds over :func:`peak_vote`. Beams that pass through the cell only lower it, so this is a
    lower bound (32 for alpha 0.01 and 0.75)."""
    return math.ceil(math.log(occupied / (1.0 - occupied)) / peak_vote(alpha, model, clamp_high))


def face_peak(faces: Faces, raster: np.ndarray, grid: GridSpec) -> np.ndarray:
    """``(F,)`` the largest value of ``raster`` in the 3 x 3 cells around each face point's cell (the cell on
    either side of a face that lies on a cell border counts); -inf outside the grid."""
    peak = ndimage.maximum_filter(raster.astype(np.float64), size=3, mode="nearest")
    rc = faces.cells(grid)
    inside = grid.contains(rc)
    out = np.full(len(faces), -np.inf)
    out[inside] = peak[rc[inside, 0], rc[inside, 1]]
    return out


def hits_per_scan(
    distance: np.ndarray, cos_incidence: np.ndarray, n_beams: int, fov: float, resolution: float
) -> np.ndarray:
    """Beams [count] of one scan that end in one cell of a face at ``distance`` [m] and incidence
    ``cos_incidence`` while it is in view: the share of the bin width ``fov / n_beams`` [rad] that the cell
    subtends, ``resolution cos / distance``. The robot turns slowly while it scans, so the beams sweep the cell
    and every scan counts on average."""
    return n_beams * resolution * cos_incidence / (fov * np.maximum(distance, 1e-6))


def candidate_viewpoints(reach: Reachability, cfg: ViewpointConfig) -> np.ndarray:
    """Candidate viewpoints ``(C, 2)`` [m]: reached cells on a ``lattice`` with ``clearance`` to spare."""
    res = reach.resolution
    room = ndimage.distance_transform_edt(reach.reached) * res
    step = max(1, round(cfg.lattice / res))
    ok = room > cfg.clearance
    lattice = np.zeros_like(ok)
    lattice[::step, ::step] = True
    return reach.centre(np.argwhere(ok & lattice))


class SightLine:
    """True-distance rays from a point in given directions (the lidar's caster over the collidable solids)."""

    def __init__(self, world: World, lidar: Lidar):
        segments, flags = flagged_segments(world, lidar.config.height, lidar.robot_height)
        g = stack_grids([build_segment_grid(segments, flags)])
        self._stack = (g.geometries, g.cell_base, g.cell_start, g.entries)
        self._no_noise = np.zeros((0, 0), dtype=np.float32)
        self._no_world = np.zeros(0, dtype=np.int64)

    def distances(self, origin: np.ndarray, directions: np.ndarray, max_range: float) -> np.ndarray:
        """True distance [m] along each unit direction ``(A, 2)`` from ``origin`` ``(2,)`` (``max_range``: none)."""
        pose = np.array([[origin[0], origin[1], 0.0]])
        out_x = np.empty((1, len(directions)), np.float64)
        out_y = np.empty((1, len(directions)), np.float64)
        cast_scan(pose, self._no_world, np.ascontiguousarray(directions, np.float64), 1, float(max_range), 1.0,
                  self._stack, self._no_noise, 0.0, out_x, out_y)  # fmt: skip
        return out_y[0]


def visibility(
    faces: Faces, candidates: np.ndarray, sight: SightLine, cfg: ViewpointConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (candidate, face point) where the candidate sees the point (module docstring, step 3):
    candidate and point indices, distance [m] and cosine of the incidence, each ``(P,)``."""
    near, far = cfg.view_range
    cos_max = math.cos(cfg.max_incidence)
    tree = cKDTree(faces.points)
    cand_idx, face_idx, dist, cosi = [], [], [], []
    for c, pts in enumerate(tree.query_ball_point(candidates, far)):
        if not pts:
            continue
        j = np.asarray(pts, dtype=np.int64)
        v = candidates[c] - faces.points[j]
        d = np.hypot(v[:, 0], v[:, 1])
        cos_inc = np.einsum("ij,ij->i", v, faces.normals[j]) / np.maximum(d, 1e-9)
        ok = (d >= near) & (cos_inc >= cos_max)
        if not ok.any():
            continue
        j, d, cos_inc, v = j[ok], d[ok], cos_inc[ok], v[ok]
        seen = sight.distances(candidates[c], -v / d[:, None], far + 1.0) >= d - _SIGHT_SLACK
        cand_idx.append(np.full(int(seen.sum()), c, np.int64))
        face_idx.append(j[seen])
        dist.append(d[seen])
        cosi.append(cos_inc[seen])
    if not cand_idx:
        return (np.zeros(0, np.int64),) * 2 + (np.zeros(0),) * 2
    return np.concatenate(cand_idx), np.concatenate(face_idx), np.concatenate(dist), np.concatenate(cosi)


def greedy_cover(
    cand: np.ndarray, face: np.ndarray, gain: np.ndarray, need: np.ndarray, n_cand: int
) -> tuple[list[int], np.ndarray]:
    """Greedy multi-cover: repeatedly the candidate whose pairs fill the most of the remaining ``need``
    ``(F,)`` (each pair ``cand[k] -> face[k]`` fills up to ``gain[k]``), until no candidate fills anything.
    Returns the chosen candidates in the order chosen and ``(P,)`` how much each pair was used to fill."""
    left = need.astype(np.float64).copy()
    used = np.zeros(len(cand))
    chosen: list[int] = []
    alive = left[face] > 0
    while alive.any():
        score = np.bincount(cand[alive], np.minimum(gain[alive], left[face[alive]]), minlength=n_cand)
        best = int(np.argmax(score))
        if score[best] <= 0:
            break
        mine = np.flatnonzero(alive & (cand == best))
        used[mine] = np.minimum(gain[mine], left[face[mine]])
        np.subtract.at(left, face[mine], used[mine])
        chosen.append(best)
        alive &= (left[face] > 0) & (cand != best)
    return chosen, used


def nearest_first(points: np.ndarray, start: np.ndarray, distances: np.ndarray | None = None) -> list[int]:
    """Visiting order of ``points`` ``(V, 2)`` [m]: always the nearest one left, from ``start``. Distances are
    straight lines, or ``distances`` ``(V + 1, V)`` [m] (row 0 from the start, row ``i + 1`` from point ``i``)."""
    if distances is None:
        everything = np.vstack([np.asarray(start, dtype=np.float64)[None, :], points])
        distances = np.hypot(*(everything[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    left = np.ones(len(points), dtype=bool)
    row, order = 0, []
    for _ in range(len(points)):
        k = int(np.argmin(np.where(left, distances[row], np.inf)))
        order.append(k)
        left[k] = False
        row = k + 1
    return order


def path_distances(reach: Reachability, start: np.ndarray, points: np.ndarray, lattice: float) -> np.ndarray:
    """Driving distances ``(V + 1, V)`` [m] from ``start`` and each of ``points`` ``(V, 2)`` to each point:
    Dijkstra over the reached cells on a ``lattice`` [m] (8-connected), straight lines where it finds none."""
    step = max(1, round(lattice / reach.resolution))
    sub = reach.reached[::step, ::step]
    rows, cols = sub.shape
    node = np.full(sub.shape, -1, np.int64)
    node[sub] = np.arange(int(sub.sum()))
    src, dst, length = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = node[: rows - dr, max(0, -dc) : cols - max(0, dc)]
        b = node[dr:, max(0, dc) : cols - max(0, -dc)]
        ok = (a >= 0) & (b >= 0)
        src.append(a[ok])
        dst.append(b[ok])
        length.append(np.full(int(ok.sum()), math.hypot(dr, dc) * step * reach.resolution))
    n = int(sub.sum())
    graph = csr_matrix((np.concatenate(length), (np.concatenate(src), np.concatenate(dst))), shape=(n, n))
    everything = np.vstack([np.asarray(start, dtype=np.float64)[None, :], points])
    centres = reach.centre(np.argwhere(sub) * step)
    _, near = cKDTree(centres).query(everything)
    d = dijkstra(graph, directed=False, indices=near)[:, near[1:]]
    straight = np.hypot(*(everything[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    return np.where(np.isfinite(d), d, straight)


@dataclass(frozen=True)
class Viewpoint:
    """Where the mapping run stops to scan: ``xy`` [m], the ``heading`` [rad] its sweep is centred on (the
    mean direction to its face points) and how many ``scans`` it records while sweeping."""

    xy: tuple[float, float]
    heading: float
    scans: int


def plan_viewpoints(
    faces: Faces,
    candidates: np.ndarray,
    pairs: tuple[np.ndarray, ...],
    per_scan: np.ndarray,
    need: np.ndarray,
    cfg: ViewpointConfig,
) -> list[Viewpoint]:
    """Viewpoints that give every face point its ``need`` ``(F,)`` beams: a greedy multi-cover over the
    visibility ``pairs`` (candidate, face point, ...) where a candidate gives a point ``per_scan`` ``(P,)``
    beams per scan for up to ``cfg.dwell_scans`` scans; each viewpoint records only the scans its neediest
    point takes, centred on the mean direction to its points."""
    cand, face = pairs[0], pairs[1]
    chosen, used = greedy_cover(cand, face, per_scan * cfg.dwell_scans, need, len(candidates))
    out = []
    for c in chosen:
        mine = (cand == c) & (used > 0)
        v = faces.points[face[mine]] - candidates[c]
        w = used[mine] / np.hypot(v[:, 0], v[:, 1])
        heading = math.atan2(float(w @ v[:, 1]), float(w @ v[:, 0]))
        scans = math.ceil(float(np.max(used[mine] / per_scan[mine])))
        out.append(Viewpoint((float(candidates[c, 0]), float(candidates[c, 1])), heading, scans))
    return out


def near_normal_hits(
    faces: Faces,
    poses: np.ndarray,
    angles: np.ndarray,
    y: np.ndarray,
    max_range: float,
    resolution: float,
    cfg: ViewpointConfig,
) -> np.ndarray:
    """``(F,)`` beams per cell of face [count] from the recorded scans (``poses`` ``(M, 3)``, true distances
    ``y`` ``(M, N)`` [m]): beams ending within half a sample spacing of a face point, within ``view_range`` and
    ``max_incidence`` of its normal, scaled from the point's stretch of face to one cell of ``resolution`` [m]."""
    theta = poses[:, 2:3] + angles[None, :]
    d = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    ok = (y < max_range) & (y >= cfg.view_range[0]) & (y <= cfg.view_range[1])
    ends = poses[:, None, :2] + y[..., None] * d
    dist, j = cKDTree(faces.points).query(ends[ok], distance_upper_bound=cfg.sample_spacing / 2)
    hit = np.isfinite(dist)
    jj = j[hit]
    cos_inc = -np.einsum("ij,ij->i", d[ok][hit], faces.normals[jj])
    good = cos_inc >= math.cos(cfg.max_incidence)
    return np.bincount(jj[good], minlength=len(faces)) * (resolution / cfg.sample_spacing)


def face_coverage(
    faces: Faces,
    viewable: np.ndarray,
    hits: np.ndarray,
    oracle_log_odds: np.ndarray,
    lethal: dict[str, np.ndarray],
    grid: GridSpec,
    required: int,
    occupied: float,
) -> dict:
    """The coverage of a mapping run, in % of the exposed face points (all, and those of invisible solids):
    ``viewable`` by some candidate viewpoint; ``viewed`` by at least one near-normal beam and by ``enough``
    (``hits`` per cell >= ``required``); ``passing``: the oracle map (Algorithm 1 on the true distance,
    ``oracle_log_odds``) reaches ``occupied`` there; and, per map, ``lethal``: its costmap is LETHAL there
    (``lethal`` holds one bool raster per map)."""
    passed = face_peak(faces, oracle_log_odds, grid) >= math.log(occupied / (1.0 - occupied))
    groups = {"all": np.ones(len(faces), dtype=bool), "invisible": faces.invisible}

    def pct(mask: np.ndarray, group: np.ndarray) -> float:
        return 100.0 * float(mask[group].mean()) if group.any() else math.nan

    out: dict = {
        "face_points": {g: int(m.sum()) for g, m in groups.items()},
        "required_beams_per_cell": required,
    }
    for name, mask in (
        ("viewable", viewable),
        ("viewed", hits > 0),
        ("enough", hits >= required),
        ("passing", passed),
    ):
        out[f"{name}_pct"] = {g: pct(mask, m) for g, m in groups.items()}
    out["lethal_pct"] = {
        key: {g: pct(face_peak(faces, raster, grid) > 0, m) for g, m in groups.items()}
        for key, raster in lethal.items()
    }
    return out
