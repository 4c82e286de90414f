"""A navfn-like global planner (ROS ``navfn``, the paper's global planner; docs/design.md section 5.4).

Potential field: from the goal cell, a 4-neighbour wavefront in Dijkstra order with navfn's cell update. With
``ta <= tc`` the lower neighbour potentials along the two axes, ``h`` the cell's traversal cost and
``d = (tc - ta) / h``, the potential is ``ta + h`` when ``d >= 1`` and otherwise
``ta + h (-0.2301 d^2 + 0.5307 d + 0.7040)``, navfn's quadratic fit to the two-neighbour Eikonal solution.
Traversal costs are navfn's ``h = int(50 + 0.8 c)`` for costmap cost ``c < 253`` (COST_NEUTRAL, COST_FACTOR);
``c >= 253`` blocks, and so does unknown space (255) unless ``allow_unknown`` (then ``h = 253``).

Path: gradient descent from the start on the bilinearly interpolated, per-cell normalised gradient of the
potential, with a fixed step of half a cell (navfn's ``pathStep``), and a last step onto the goal once within
one cell of it. Where the gradient is unusable (a blocked cell among the interpolation corners, a flat
gradient, a step into a blocked cell, or no progress for a few steps) it moves to the lowest-potential
8-neighbour instead, never diagonally between two blocked cells, which always descends. No segment of a path
passes through the interior of a blocked cell (it may touch a blocked cell's corner), and paths are not
grid-aligned.

Differences from navfn: the wavefront runs in exact Dijkstra order (navfn's threshold buckets reorder cells
a little); the gradient is a central difference (one-sided next to blocked cells) interpolated in the cell
square around the current point; navfn's 7-cell obstacle border is not added (outside the grid is blocked);
the field is propagated from the goal (navfn propagates from the start and reverses the path), so one field
serves every trip to a goal.

Start and goal, as nav2's navfn planner does it (``nav2_navfn_planner``, ``tolerance: 0``, the paper's
``default_tolerance: 0``): a start or goal outside the grid gives no plan; a goal in a LETHAL cell is refused
(nav2's ``GoalOccupied``); a start equal to the goal gives the one-point path; otherwise the robot's own start
cell is cleared to FREE_SPACE for the plan (nav2's ``clearRobotCell``: the robot stands there, so it cannot be an
obstacle), so a robot standing in an inscribed or even lethal cell plans out through any passable neighbour. A
goal in an inscribed or unknown cell is not refused, but, as in navfn, the wavefront never enters a cell of cost
>= 253, so such a goal is unreachable and gives no plan (nav2's ``NoValidPathCouldBeFound``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.planning.costmap import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
)

COST_NEUTRAL = 50
"""navfn's traversal cost of a free cell."""
COST_FACTOR = 0.8
"""navfn's scale from costmap cost to added traversal cost."""
COST_UNKNOWN_ALLOWED = 253
"""navfn's traversal cost of an unknown cell when unknown space is allowed (the highest passable cost)."""
COST_OBS = 254
"""navfn's traversal cost marking a blocked cell."""
PATH_STEP = 0.5
"""Gradient-descent step [cells] (navfn's ``pathStep``)."""
BUCKET_WIDTH = 0.2
"""Potential range of one wavefront bucket: at most 0.0046 * COST_NEUTRAL, so buckets keep Dijkstra order."""
_STALL_STEPS = 4
"""Gradient steps without reaching a lower-potential cell before a grid step is forced."""
_CLEARED_FIELDS = 16
"""Fields kept per planner for (goal, start) pairs whose blocked start cell was cleared."""


def traversal_costs(costs: np.ndarray, allow_unknown: bool = False) -> np.ndarray:
    """navfn traversal cost per cell (navfn's ``costarr``), uint8 ``(rows, cols)``; COST_OBS = blocked."""
    c = np.asarray(costs)
    if c.dtype != np.uint8 or c.ndim != 2:
        raise ValueError(f"navfn: costs must be a 2D uint8 costmap, got dtype {c.dtype} and shape {c.shape}")
    table = np.full(256, COST_OBS, dtype=np.uint8)
    table[:INSCRIBED_INFLATED_OBSTACLE] = np.floor(COST_NEUTRAL + COST_FACTOR * np.arange(253))
    if allow_unknown:
        table[NO_INFORMATION] = COST_UNKNOWN_ALLOWED
    return table[c]


# ---------------------------------------------------------------------------------------------------------
# Potential field


@njit(cache=True, inline="always")
def _cell_update(pot, h, m, stride):
    """navfn's quadratic two-neighbour update of flat cell ``m`` (of a padded grid) with traversal cost ``h``."""
    tc = min(pot[m - 1], pot[m + 1])
    ta = min(pot[m - stride], pot[m + stride])
    if tc < ta:
        ta, tc = tc, ta
    dc = tc - ta
    if dc >= h:
        return ta + h
    d = dc / h
    return ta + h * (-0.2301 * d * d + 0.5307 * d + 0.7040)


@njit(cache=True)
def _propagate(hp, goal, width):
    """Potential (float64, flat, padded) of every cell from flat padded cell ``goal``; inf where blocked or
    unreachable. ``hp`` is the traversal-cost grid with a one-cell COST_OBS border (no bounds checks).

    Dijkstra order through a circular bucket queue (Dial's algorithm) of bucket ``width``, each bucket an
    intrusive doubly linked list of cells (no heap, no stale entries). An update exceeds the neighbour that
    triggered it by at least ``0.0046 h`` (the minimum of ``v(d) - d`` on ``[0, 1)``; ``0.704 h`` through the
    lower neighbour), so with ``width <= 0.0046 h_min`` the cells of one bucket cannot change each other:
    every cell is final when taken from its bucket, and the result is bit-identical to a binary-heap
    Dijkstra (tested against one).
    """
    stride = hp.shape[1]
    n = hp.size
    hf = hp.ravel()
    pot = np.full(n, np.inf)
    if hf[goal] >= COST_OBS:
        return pot
    n_buckets = int(COST_UNKNOWN_ALLOWED / width) + 3  # queued potentials span less: an update adds <= h
    head = np.full(n_buckets, -1, np.int32)
    link = np.empty(2 * n, np.int32)  # link[2k]: next cell in k's bucket, link[2k + 1]: previous
    state = np.zeros(n, np.int8)  # 0 unseen, 1 queued, 2 final or blocked
    for k in range(n):
        if hf[k] >= COST_OBS:
            state[k] = 2
    pot[goal] = 0.0
    link[2 * goal] = -1
    link[2 * goal + 1] = -1
    head[0] = goal
    state[goal] = 1
    queued = 1
    bucket = 0
    offsets = (-1, 1, -stride, stride)
    while queued > 0:
        slot = bucket % n_buckets
        while head[slot] != -1:
            k = head[slot]
            after = link[2 * k]
            head[slot] = after
            if after != -1:
                link[2 * after + 1] = -1
            state[k] = 2
            queued -= 1
            for off in offsets:
                m = k + off
                if state[m] == 2:
                    continue
                new = _cell_update(pot, np.float64(hf[m]), m, stride)
                if new < pot[m]:
                    if state[m] == 1:  # unlink from its current bucket
                        before, after = link[2 * m + 1], link[2 * m]
                        if before != -1:
                            link[2 * before] = after
                        else:
                            head[int(pot[m] / width) % n_buckets] = after
                        if after != -1:
                            link[2 * after + 1] = before
                    else:
                        state[m] = 1
                        queued += 1
                    pot[m] = new
                    b = int(new / width) % n_buckets
                    after = head[b]
                    link[2 * m] = after
                    link[2 * m + 1] = -1
                    if after != -1:
                        link[2 * after + 1] = m
                    head[b] = m
        bucket += 1
    return pot


def _padded(h: np.ndarray) -> np.ndarray:
    return np.pad(h, 1, constant_values=COST_OBS)


def _field(hp: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """float32 potential ``(rows, cols)`` from the padded traversal costs ``hp``."""
    pot = _propagate(hp, (goal[0] + 1) * hp.shape[1] + goal[1] + 1, BUCKET_WIDTH).reshape(hp.shape)
    return pot[1:-1, 1:-1].astype(np.float32)


def potential(costs: np.ndarray, goal_cell: tuple[int, int], allow_unknown: bool = False) -> np.ndarray:
    """navfn potential of every cell to ``goal_cell = (row, col)``, float32 ``(rows, cols)``.

    0 at the goal, inf at blocked and unreachable cells (everywhere when the goal itself is blocked).
    """
    h = traversal_costs(costs, allow_unknown)
    return _field(_padded(h), _check_cell(goal_cell, h.shape, "goal_cell"))


def _check_cell(cell: tuple[int, int], shape: tuple[int, ...], name: str) -> tuple[int, int]:
    r, c = (int(v) for v in cell)
    if not (0 <= r < shape[0] and 0 <= c < shape[1]):
        raise ValueError(f"navfn: {name} {tuple(cell)} lies outside the grid of shape {shape}")
    return r, c


# ---------------------------------------------------------------------------------------------------------
# Path extraction


@njit(cache=True)
def _blocked(pot, r, c):
    rows, cols = pot.shape
    return r < 0 or c < 0 or r >= rows or c >= cols or not np.isfinite(pot[r, c])


@njit(cache=True)
def _nearest(x):
    return int(math.floor(x + 0.5))


@njit(cache=True)
def _segment_ok(pot, p0r, p0c, p1r, p1c):
    """Whether the segment from ``p0`` (in a free cell) to ``p1`` (at most one cell away per axis) avoids the
    interior of every blocked cell."""
    ar, ac = _nearest(p0r), _nearest(p0c)
    br, bc = _nearest(p1r), _nearest(p1c)
    if _blocked(pot, br, bc):
        return False
    if ar == br or ac == bc:
        return True
    t_row = ((ar + br) * 0.5 - p0r) / (p1r - p0r)  # where the segment crosses the row boundary
    t_col = ((ac + bc) * 0.5 - p0c) / (p1c - p0c)
    if t_row < t_col:
        return not _blocked(pot, br, ac)
    if t_col < t_row:
        return not _blocked(pot, ar, bc)
    return not (_blocked(pot, br, ac) and _blocked(pot, ar, bc))  # through the shared corner


@njit(cache=True)
def _cell_gradient(pot, r, c):
    """Normalised descent direction (d_row, d_col) at a free cell; (0, 0) when flat."""
    v = np.float64(pot[r, c])
    lo_r, hi_r = not _blocked(pot, r - 1, c), not _blocked(pot, r + 1, c)
    lo_c, hi_c = not _blocked(pot, r, c - 1), not _blocked(pot, r, c + 1)
    gr = 0.0
    if lo_r and hi_r:
        gr = 0.5 * (pot[r - 1, c] - np.float64(pot[r + 1, c]))
    elif lo_r:
        gr = pot[r - 1, c] - v
    elif hi_r:
        gr = v - pot[r + 1, c]
    gc = 0.0
    if lo_c and hi_c:
        gc = 0.5 * (pot[r, c - 1] - np.float64(pot[r, c + 1]))
    elif lo_c:
        gc = pot[r, c - 1] - v
    elif hi_c:
        gc = v - pot[r, c + 1]
    norm = math.hypot(gr, gc)
    if norm > 0.0:
        return gr / norm, gc / norm
    return 0.0, 0.0


@njit(cache=True)
def _gradient_step(pot, pr, pc):
    """Bilinearly interpolated descent direction at (pr, pc); ok=False if a weighted corner is blocked."""
    r0 = int(math.floor(pr))
    c0 = int(math.floor(pc))
    fr = pr - r0
    fc = pc - c0
    dr = 0.0
    dc = 0.0
    for i in range(2):
        wr = fr if i == 1 else 1.0 - fr
        for j in range(2):
            w = wr * (fc if j == 1 else 1.0 - fc)
            if w <= 0.0:
                continue
            if _blocked(pot, r0 + i, c0 + j):
                return False, 0.0, 0.0
            gr, gc = _cell_gradient(pot, r0 + i, c0 + j)
            dr += w * gr
            dc += w * gc
    norm = math.hypot(dr, dc)
    if norm < 1e-9:
        return False, 0.0, 0.0
    return True, dr / norm, dc / norm


@njit(cache=True)
def _descend(pot, sr, sc, gr, gc, step):
    """Gradient path from cell (sr, sc) to cell (gr, gc); returns (points (K, 2), K), K = 0 on failure."""
    rows, cols = pot.shape
    buf = np.empty((1024, 2))
    k = 0
    pr, pc = float(sr), float(sc)
    best = np.float64(pot[sr, sc])
    stall = 0
    for _ in range(4 * rows * cols + 16):
        if k + 3 > buf.shape[0]:
            grown = np.empty((2 * buf.shape[0], 2))
            grown[:k] = buf[:k]
            buf = grown
        buf[k, 0] = pr
        buf[k, 1] = pc
        k += 1
        if math.hypot(pr - gr, pc - gc) <= 1.0 and _segment_ok(pot, pr, pc, float(gr), float(gc)):
            if pr != gr or pc != gc:
                buf[k, 0] = gr
                buf[k, 1] = gc
                k += 1
            return buf, k
        moved = False
        if stall < _STALL_STEPS:
            ok, dr, dc = _gradient_step(pot, pr, pc)
            if ok:
                qr, qc = pr + step * dr, pc + step * dc
                if _segment_ok(pot, pr, pc, qr, qc):
                    pr, pc = qr, qc
                    moved = True
        if not moved:
            nr, nc = _nearest(pr), _nearest(pc)
            best_m = np.float64(pot[nr, nc])
            mr, mc = -1, -1
            for dr_ in range(-1, 2):
                for dc_ in range(-1, 2):
                    if dr_ == 0 and dc_ == 0:
                        continue
                    r, c = nr + dr_, nc + dc_
                    if _blocked(pot, r, c) or pot[r, c] >= best_m:
                        continue
                    if dr_ != 0 and dc_ != 0 and _blocked(pot, nr + dr_, nc) and _blocked(pot, nr, nc + dc_):
                        continue
                    best_m, mr, mc = np.float64(pot[r, c]), r, c
            if mr < 0:
                return buf, 0
            if not _segment_ok(pot, pr, pc, float(mr), float(mc)):
                buf[k, 0] = nr  # via the centre of the current cell: always a safe detour
                buf[k, 1] = nc
                k += 1
            pr, pc = float(mr), float(mc)
        q = np.float64(pot[_nearest(pr), _nearest(pc)])
        if q < best:
            best = q
            stall = 0
        else:
            stall += 1
    return buf, 0


def extract_path(
    pot: np.ndarray, start_cell: tuple[int, int], goal_cell: tuple[int, int]
) -> np.ndarray | None:
    """Gradient-descent path on a :func:`potential` field from ``start_cell`` to its goal ``goal_cell``.

    Returns ``(K, 2)`` float64 ``(row, col)`` cell coordinates (integers are cell centres) from the start
    cell's centre to the goal cell's centre, or None when the start is blocked or cannot reach the goal.
    """
    pot = np.asarray(pot)
    if pot.ndim != 2 or not np.issubdtype(pot.dtype, np.floating):
        raise ValueError(f"extract_path: pot must be a 2D float potential, got {pot.dtype} {pot.shape}")
    sr, sc = _check_cell(start_cell, pot.shape, "start_cell")
    gr, gc = _check_cell(goal_cell, pot.shape, "goal_cell")
    if pot[gr, gc] != 0.0:
        msg = f"extract_path: goal_cell {(gr, gc)} is not this potential's goal (value {pot[gr, gc]}, not 0)"
        raise ValueError(msg)
    if not np.isfinite(pot[sr, sc]):
        return None
    buf, k = _descend(pot, sr, sc, gr, gc, PATH_STEP)
    return buf[:k].copy() if k > 0 else None


# ---------------------------------------------------------------------------------------------------------
# Planner


class NavfnPlanner:
    """navfn-like planning on one costmap, with one potential field cached per goal cell.

    Fields are float32, 4 bytes per cell per goal (8.6 MB for a 1,200 x 1,800 map); the paper's 400 trips
    among 15 goals need 15 of them.

    Args:
        costs: uint8 costmap ``(rows, cols)`` (:func:`uncertnav_env.planning.costmap.build_costmap`).
        grid: the costmap's grid.
        allow_unknown: whether unknown cells (255) may be traversed (navfn ``allow_unknown``; paper: False).
        max_fields: most goal fields kept (the oldest is dropped first); None: every one.
    """

    def __init__(
        self, costs: np.ndarray, grid: GridSpec, allow_unknown: bool = False, max_fields: int | None = None
    ):
        costs = np.asarray(costs)
        if costs.shape != grid.shape:
            raise ValueError(f"NavfnPlanner: costs have shape {costs.shape}, the grid {grid.shape}")
        self.grid = grid
        self.allow_unknown = allow_unknown
        self._lethal = costs == LETHAL_OBSTACLE
        self._h = traversal_costs(costs, allow_unknown)
        self._hp = _padded(self._h)
        self._fields: dict[tuple[int, int], np.ndarray] = {}
        if max_fields is not None and max_fields < 1:
            raise ValueError(f"NavfnPlanner: max_fields must be >= 1 or None, got {max_fields!r}")
        self._max_fields = max_fields
        self._cleared: dict[tuple[tuple[int, int], tuple[int, int]], np.ndarray] = {}
        self._free_h = traversal_costs(np.array([[FREE_SPACE]], np.uint8))[0, 0]

    def potential_to(self, goal_cell: tuple[int, int]) -> np.ndarray:
        """The (cached) :func:`potential` field of ``goal_cell``."""
        key = _check_cell(goal_cell, self._h.shape, "goal_cell")
        if key not in self._fields:
            if self._max_fields is not None and len(self._fields) >= self._max_fields:
                del self._fields[next(iter(self._fields))]
            self._fields[key] = _field(self._hp, key)
        return self._fields[key]

    def _field_from(self, goal: tuple[int, int], start: tuple[int, int]) -> np.ndarray:
        """The potential of ``goal`` with the robot's ``start`` cell cleared to FREE_SPACE (nav2's
        ``clearRobotCell``); the cached field when the start cell is passable anyway."""
        if self._h[start] < COST_OBS:
            return self.potential_to(goal)
        key = (goal, start)
        if key not in self._cleared:
            if len(self._cleared) >= _CLEARED_FIELDS:
                del self._cleared[next(iter(self._cleared))]
            hp = self._hp.copy()
            hp[start[0] + 1, start[1] + 1] = self._free_h
            self._cleared[key] = _field(hp, goal)
        return self._cleared[key]

    def blocked(self, xy: np.ndarray) -> bool:
        """Whether world point ``xy`` [m] lies outside the grid or in a blocked cell."""
        rc = self.grid.world_to_cell(np.asarray(xy, dtype=np.float64))
        return not bool(self.grid.contains(rc)) or self._h[rc[0], rc[1]] >= COST_OBS

    def goal_refused(self, xy: np.ndarray) -> bool:
        """Whether a goal at world point ``xy`` [m] is refused outright: outside the grid or in a LETHAL cell
        (nav2's ``GoalOutsideMapBounds`` and ``GoalOccupied``)."""
        rc = self.grid.world_to_cell(np.asarray(xy, dtype=np.float64))
        return not bool(self.grid.contains(rc)) or bool(self._lethal[rc[0], rc[1]])

    def plan(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray | None:
        """World path ``(K, 2)`` [m] from ``start_xy`` to ``goal_xy`` (both included), with nav2's start and goal
        semantics (module docstring): None when either lies outside the grid, the goal cell is LETHAL, or the
        goal cannot be reached from the start cell, which is cleared for the plan."""
        start = np.asarray(start_xy, dtype=np.float64).reshape(2)
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        s = self.grid.world_to_cell(start)
        if not self.grid.contains(s) or self.goal_refused(goal):
            return None
        if np.array_equal(start, goal):
            return start[None, :].copy()
        g = self.grid.world_to_cell(goal)
        s, g = (int(s[0]), int(s[1])), (int(g[0]), int(g[1]))
        if self._h[g] >= COST_OBS and g != s:
            return None  # inscribed or unknown: the wavefront never enters the goal cell
        cells = extract_path(self._field_from(g, s), s, g)
        if cells is None:
            return None
        # The exact start and goal lie in the first and last cells, so joining them keeps every segment safe.
        path = np.vstack([start, self.grid.cell_center(cells), goal])
        keep = np.ones(len(path), dtype=bool)
        keep[1:] = np.any(np.diff(path, axis=0) != 0.0, axis=1)
        return path[keep]


def plan(
    costs: np.ndarray, grid: GridSpec, start_xy: np.ndarray, goal_xy: np.ndarray, allow_unknown: bool = False
) -> np.ndarray | None:
    """One-off :meth:`NavfnPlanner.plan` (build a :class:`NavfnPlanner` to reuse fields across trips)."""
    return NavfnPlanner(costs, grid, allow_unknown).plan(start_xy, goal_xy)
