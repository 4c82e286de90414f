"""The trips: seeded goal sequences, planning, the three collision scores, SPL and Wilson intervals."""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from uncertnav_env.collision.config import PAPER_TABLE_II, BenchmarkConfig, MapMethod
from uncertnav_env.collision.scenario import Scenario
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.physics import Physics
from uncertnav_env.planning.follower import FollowerConfig, PathFollower
from uncertnav_env.planning.navfn import NavfnPlanner
from uncertnav_env.stats import wilson_interval  # re-exported: it lives in uncertnav_env.stats

TRIP_ORDERS = ("uniform", "paper")
"""Goal sequences of the benchmark: ``uniform`` (:func:`trip_sequence`, the default) and ``paper``
(:func:`paper_trip_sequence`, the authors' sequence)."""


def trip_sequence(n_goals: int, trips: int, rng: np.random.Generator) -> np.ndarray:
    """Goal indices ``(trips + 1,)``: trip i goes from ``seq[i]`` to ``seq[i + 1]``; no goal twice in a row.

    The start goal and every next goal are uniform (numpy ``rng``): the default trip order."""
    _check_goals(n_goals)
    seq = np.empty(trips + 1, dtype=np.int64)
    seq[0] = rng.integers(n_goals)
    for i in range(1, trips + 1):
        step = rng.integers(1, n_goals)  # uniform over the other goals
        seq[i] = (seq[i - 1] + step) % n_goals
    return seq


def _check_goals(n_goals: int) -> None:
    if n_goals < 2:
        raise ValueError(f"the benchmark needs at least 2 goals, the world has {n_goals}")


_GLIBC_DEGREE, _GLIBC_SEPARATION, _GLIBC_DISCARDED = 31, 3, 310
"""glibc's TYPE_3 state: 31 words, feedback taps 3 apart, 10 * 31 outputs discarded after seeding."""


class GlibcRand:
    """glibc's ``rand()`` after ``srand(seed)``, bit for bit: the TYPE_3 additive feedback generator that backs
    ``rand()`` in its default 128-byte state (glibc ``stdlib/random_r.c``).

    Seeding: ``r[0] = seed`` (``srand(0)`` seeds 1, as glibc does), ``r[i] = 16807 r[i-1] mod (2^31 - 1)`` for
    ``i < 31`` in Schrage's signed form (``hi = r / 127773``, ``lo = r % 127773`` truncated towards zero,
    ``16807 lo - 2836 hi``, plus ``2^31 - 1`` when negative), ``r[i] = r[i-31]`` for ``i = 31..33``; then
    ``r[i] = (r[i-3] + r[i-31]) mod 2^32``, and the k-th output is ``r[k + 344] >> 1`` (the first 310 are
    discarded). Outputs lie in ``[0, RAND_MAX]``, ``RAND_MAX = 2^31 - 1``.
    """

    RAND_MAX = 2**31 - 1

    def __init__(self, seed: int = 1):
        seed = int(seed) & 0xFFFFFFFF  # srand takes an unsigned int
        word = seed or 1
        word = word - 2**32 if word >= 2**31 else word  # stored as int32_t
        state = [word]
        for _ in range(1, _GLIBC_DEGREE):
            hi, lo = _c_divmod(word, 127773)
            word = 16807 * lo - 2836 * hi
            if word < 0:
                word += 2147483647
            state.append(word)
        self._r = [v & 0xFFFFFFFF for v in state + state[:_GLIBC_SEPARATION]]
        for _ in range(_GLIBC_DISCARDED):
            self()

    def __call__(self) -> int:
        """The next ``rand()`` value."""
        r = self._r
        value = (r[-_GLIBC_SEPARATION] + r[-_GLIBC_DEGREE]) & 0xFFFFFFFF
        r.append(value)
        del r[0]
        return value >> 1


def _c_divmod(a: int, b: int) -> tuple[int, int]:
    """C's integer ``a / b`` and ``a % b`` (truncated towards zero) for ``b > 0``."""
    q = abs(a) // b * (1 if a >= 0 else -1)
    return q, a - q * b


def paper_trip_sequence(n_goals: int, trips: int, seed: int = 0) -> np.ndarray:
    """The authors' goal sequence (their ROS node's ``randomPointSeq``), goal indices ``(trips + 1,)``.

    ``srand(seed)`` with glibc's ``rand()`` (:class:`GlibcRand`); the sequence starts at goal 0, and each next
    goal is ``p = rand() % (n_goals - 1)``, plus one when ``p >= `` the current goal, so no goal repeats twice
    in a row. glibc seeds 1 for seed 0, so seeds 0 and 1 give the same sequence."""
    _check_goals(n_goals)
    rand = GlibcRand(seed)
    seq = np.empty(trips + 1, dtype=np.int64)
    seq[0] = 0
    for i in range(1, trips + 1):
        p = rand() % (n_goals - 1)
        seq[i] = p + 1 if p >= seq[i - 1] else p
    return seq


def goal_sequence(n_goals: int, config: BenchmarkConfig, seed: int) -> np.ndarray:
    """The trip sequence of ``seed`` in ``config.trip_order``."""
    if config.trip_order == "paper":
        return paper_trip_sequence(n_goals, config.trips, seed)
    return trip_sequence(n_goals, config.trips, np.random.default_rng([seed, 400]))


@dataclass
class TripResult:
    """Scores of one planned trip on one map."""

    start: int
    goal: int
    planned: bool
    invisible_hit: bool
    disc_hit: bool
    driven_hit: bool | None
    reached: bool | None
    length: float
    safe_length: float
    hit_obstacles: tuple[int, ...] = ()
    """Labels (``Scenario.invisible_labels``) of the invisible obstacles the plan's waypoints enter."""

    @property
    def success(self) -> bool:
        """A plan exists and none of its waypoints lies in an invisible obstacle (the paper's metric)."""
        return self.planned and not self.invisible_hit


def path_length(path: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T))) if len(path) > 1 else 0.0


def path_hits(path: np.ndarray, mask: np.ndarray, grid: GridSpec) -> bool:
    """Whether any waypoint of ``path`` (K, 2) [m] lies in a True cell of ``mask``."""
    rc = grid.world_to_cell(path)
    inside = grid.contains(rc)
    return bool(np.any(mask[rc[inside, 0], rc[inside, 1]]))


def path_labels(path: np.ndarray, labels: np.ndarray, grid: GridSpec) -> tuple[int, ...]:
    """The nonzero labels of ``labels`` ``(rows, cols)`` in the cells of the waypoints of ``path`` (K, 2) [m]."""
    rc = grid.world_to_cell(path)
    rc = rc[grid.contains(rc)]
    found = np.unique(labels[rc[:, 0], rc[:, 1]])
    return tuple(int(k) for k in found if k != 0)


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """Waypoints at most ``step`` [m] apart along ``path`` (so point scoring cannot skip a thin obstacle)."""
    if len(path) < 2:
        return path
    seg = np.diff(path, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / step).astype(np.int64))
    which = np.repeat(np.arange(len(seg)), n)
    frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + 1) / n[which]
    return np.vstack([path[:1], path[which] + seg[which] * frac[:, None]])


DRIVE_SHORTCUT = 0.02
"""How far [m] the driven follower may stray from the plan at its bends (``FollowerConfig.max_shortcut``): navfn
keeps plans just outside the inscribed radius of a door jamb, and a classic 0.4 m lookahead cut that bend by
centimetres, into the jamb."""


def drive_trip(physics: Physics, path: np.ndarray, follower_cfg: FollowerConfig) -> tuple[bool, bool]:
    """Drive ``path`` in Pymunk with pure pursuit; returns (collided, reached)."""
    d = path[1] - path[0] if len(path) > 1 else np.array([1.0, 0.0])
    physics.reset((path[0, 0], path[0, 1], math.atan2(d[1], d[0])))
    follower = PathFollower(path, follower_cfg)
    budget = int(3 * follower.length / (follower_cfg.max_linear_speed * physics.dt)) + 50
    for _ in range(budget):
        pose = physics.pose
        if follower.done(pose):
            return False, True
        if physics.step(*follower.command(pose)) is not None:
            return True, False
    return False, follower.done(physics.pose)


@dataclass(frozen=True)
class PathScore:
    """What a plan scores, whichever trip and map it came from: the labels of the invisible obstacles its
    waypoints enter, whether the robot's disc along it touches an obstacle, the driven outcome (None without
    driving) and its length [m]."""

    hit_obstacles: tuple[int, ...]
    disc_hit: bool
    driven_hit: bool | None
    reached: bool | None
    length: float


def path_key(path: np.ndarray) -> bytes:
    """A digest of ``path``'s exact values: equal plans (of any map) are scored once."""
    return hashlib.sha256(np.ascontiguousarray(path, dtype=np.float64).tobytes()).digest()


class Referee:
    """Scores plans on one scenario: the three collision checks and the shortest safe path (cached per pair).

    Built once per scenario and shared by every method, so the disc raster and the safe-path fields are computed
    once; ``safe_lengths`` may hold the safe lengths of pairs already known (:meth:`safe_lengths_of`)."""

    def __init__(
        self,
        scenario: Scenario,
        config: BenchmarkConfig,
        physics: Physics | None,
        safe_lengths: dict[tuple[int, int], float] | None = None,
    ):
        self.scenario, self.physics = scenario, physics
        grid = scenario.grid
        self.follower = FollowerConfig(
            max_linear_speed=config.drive_speed,
            lookahead=0.4,
            goal_tolerance=0.15,
            max_shortcut=DRIVE_SHORTCUT,
        )
        self._safe = NavfnPlanner(scenario.safe_costs, grid)
        self._safe_lengths: dict[tuple[int, int], float] = dict(safe_lengths or {})

    def safe_length(self, a: int, b: int) -> float:
        """Length [m] of the shortest safe path from goal ``a`` to goal ``b`` (NaN if there is none)."""
        if (a, b) not in self._safe_lengths:
            goals = self.scenario.goals
            safe = self._safe.plan(goals[a], goals[b])
            self._safe_lengths[a, b] = path_length(safe) if safe is not None else math.nan
        return self._safe_lengths[a, b]

    def safe_lengths_of(self, pairs: Sequence[tuple[int, int]]) -> dict[tuple[int, int], float]:
        """:meth:`safe_length` of every pair of ``pairs``."""
        return {pair: self.safe_length(*pair) for pair in pairs}

    def score_path(self, path: np.ndarray) -> PathScore:
        """Score the plan ``path`` (K, 2) [m]: points in invisible obstacles, the disc, the drive."""
        grid = self.scenario.grid
        dense = densify(path, grid.resolution / 2)
        driven = drive_trip(self.physics, path, self.follower) if self.physics is not None else (None, None)
        return PathScore(
            hit_obstacles=path_labels(dense, self.scenario.invisible_labels, grid),
            disc_hit=path_hits(dense, self.scenario.disc, grid),
            driven_hit=driven[0],
            reached=driven[1],
            length=path_length(path),
        )

    def score(self, a: int, b: int, path: np.ndarray | None) -> TripResult:
        """Score the plan ``path`` (or its absence) of the trip from goal ``a`` to goal ``b``."""
        return trip_result(a, b, None if path is None else self.score_path(path), self.safe_length(a, b))


def trip_result(a: int, b: int, score: PathScore | None, safe_length: float) -> TripResult:
    """The result of the trip from goal ``a`` to goal ``b`` whose plan scored ``score`` (None: no plan)."""
    if score is None:
        return TripResult(a, b, False, False, False, None, None, math.nan, safe_length)
    return TripResult(
        a,
        b,
        planned=True,
        invisible_hit=bool(score.hit_obstacles),
        disc_hit=score.disc_hit,
        driven_hit=score.driven_hit,
        reached=score.reached,
        length=score.length,
        safe_length=safe_length,
        hit_obstacles=score.hit_obstacles,
    )


def distinct_pairs(sequence: np.ndarray) -> list[tuple[int, int]]:
    """The (start, goal) pairs of the trips of ``sequence``, each once, in order of first occurrence."""
    return list(dict.fromkeys(zip(sequence[:-1].tolist(), sequence[1:].tolist(), strict=True)))


def plan_trips(
    costs: np.ndarray, grid: GridSpec, goals: np.ndarray, sequence: np.ndarray, bar: tqdm | None = None
) -> tuple[dict[tuple[int, int], np.ndarray | None], float]:
    """Plan every trip of ``sequence`` on the costmap ``costs``, timed (the cached potential field of its goal
    makes repeated goals cheap, as in the paper's 400 trips among 15 goals). Planning is deterministic, so the
    plan of each distinct (start, goal) pair (None: no plan) is returned once, with the planning time [s]."""
    planner = NavfnPlanner(costs, grid)
    plans: dict[tuple[int, int], np.ndarray | None] = {}
    plan_time = 0.0
    for a, b in zip(sequence[:-1].tolist(), sequence[1:].tolist(), strict=True):
        t0 = time.perf_counter()
        path = planner.plan(goals[a], goals[b])
        plan_time += time.perf_counter() - t0
        plans.setdefault((a, b), path)
        if bar is not None:
            bar.update(1)
    return plans, plan_time


def trip_results(
    sequence: np.ndarray,
    plans: dict[tuple[int, int], np.ndarray | None],
    scores: dict[bytes, PathScore],
    safe_lengths: dict[tuple[int, int], float],
) -> list[TripResult]:
    """Every trip of ``sequence``, from the plans of its pairs (:func:`plan_trips`), the scores of those plans by
    :func:`path_key` and the safe lengths of the pairs."""
    results = {
        pair: trip_result(*pair, None if path is None else scores[path_key(path)], safe_lengths[pair])
        for pair, path in plans.items()
    }
    return [results[pair] for pair in zip(sequence[:-1].tolist(), sequence[1:].tolist(), strict=True)]


def found_plans(plans: dict[tuple[int, int], np.ndarray | None]) -> dict[tuple[int, int], np.ndarray]:
    """The pairs of ``plans`` that have a plan (what the figures and the results keep)."""
    return {pair: path for pair, path in plans.items() if path is not None}


def run_trips(
    referee: Referee,
    method: MapMethod,
    sequence: np.ndarray,
    bar: tqdm | None = None,
    scores: dict[bytes, PathScore] | None = None,
) -> tuple[list[TripResult], dict[tuple[int, int], np.ndarray], float]:
    """Plan and score every trip of ``sequence`` on ``method``'s costmap (:func:`plan_trips`); each distinct plan
    is scored once, into ``scores`` (by :func:`path_key`, shared between methods: equal plans of different maps
    are scored once). Returns the results, the plans and the planning time [s]."""
    scenario = referee.scenario
    plans, plan_time = plan_trips(scenario.costs[method.key], scenario.grid, scenario.goals, sequence, bar)
    scores = {} if scores is None else scores
    for path in found_plans(plans).values():
        key = path_key(path)
        if key not in scores:
            scores[key] = referee.score_path(path)
    safe = referee.safe_lengths_of(list(plans))
    return trip_results(sequence, plans, scores, safe), found_plans(plans), plan_time


def summarize(method: MapMethod, results: Sequence[TripResult], plan_time: float) -> dict:
    """One table row: counts, percentages and Wilson 95% intervals of the three collision scores, etc."""
    n = len(results)
    row: dict = {"key": method.key, "map": method.map_label, "model": method.model_label, "trips": n}

    def prop(name: str, k: int, denom: int) -> None:
        lo, hi = wilson_interval(k, denom)
        row[name] = k
        row[f"{name}_pct"] = 100.0 * k / denom if denom else math.nan
        row[f"{name}_ci95"] = [100.0 * lo, 100.0 * hi]

    prop("collisions", sum(r.invisible_hit for r in results), n)
    prop("disc_collisions", sum(r.disc_hit for r in results), n)
    driven = [r for r in results if r.driven_hit is not None]
    if driven:
        prop("driven_collisions", sum(r.driven_hit for r in driven), len(driven))
        row["driven_reached_pct"] = 100.0 * sum(bool(r.reached) for r in driven) / len(driven)
    prop("no_plan", sum(not r.planned for r in results), n)
    row["success_pct"] = 100.0 * sum(r.success for r in results) / n
    spl = [
        (r.safe_length / max(r.length, r.safe_length)) if r.success and math.isfinite(r.safe_length) else 0.0
        for r in results
    ]
    row["spl"] = float(np.mean(spl))
    row["plan_ms_per_trip"] = 1000.0 * plan_time / n
    if method.key in PAPER_TABLE_II:
        row["paper_collisions"], row["paper_pct"] = PAPER_TABLE_II[method.key]
    return row


def obstacle_breakdown(
    scenario: Scenario, methods: Sequence[MapMethod], trips: dict[str, list[TripResult]], run: str = ""
) -> list[dict]:
    """One row per invisible obstacle that some method's plans enter: ``world``, ``run`` (e.g. the seed), its
    ``obstacle`` name and, per method key, ``<key>_trips`` (trips of the sequence whose plan enters it) and
    ``<key>_plans`` (distinct start-goal plans), in order of the most trips over all methods."""
    rows: dict[int, dict] = {}
    for m in methods:
        pairs: dict[int, set] = {}
        for r in trips[m.key]:
            for k in r.hit_obstacles:
                row = rows.setdefault(k, {"world": scenario.name, "run": run,
                                          "obstacle": scenario.obstacle_names.get(k, f"label {k}")})  # fmt: skip
                row[f"{m.key}_trips"] = row.get(f"{m.key}_trips", 0) + 1
                pairs.setdefault(k, set()).add((r.start, r.goal))
        for k, p in pairs.items():
            rows[k][f"{m.key}_plans"] = len(p)
    out = [{**r, **{f"{m.key}_{w}": r.get(f"{m.key}_{w}", 0) for m in methods for w in ("trips", "plans")}}
           for r in rows.values()]  # fmt: skip
    return sorted(out, key=lambda r: -sum(r[f"{m.key}_trips"] for m in methods))


def pool_seeds(
    methods: Sequence[MapMethod], per_seed: Sequence[dict[str, list[TripResult]]], rows: list[dict]
) -> list[dict]:
    """Rows over the trips of every seed together (``seed: "all"``), for runs with several seeds."""
    pooled = []
    for m in methods:
        results = [r for trips in per_seed for r in trips[m.key]]
        plan_s = sum(r["plan_ms_per_trip"] * r["trips"] for r in rows if r["key"] == m.key) / 1000.0
        pooled.append({"seed": "all", **summarize(m, results, plan_s), "n_seeds": len(per_seed)})
    return pooled


def evaluate(
    scenario: Scenario,
    methods: Sequence[MapMethod],
    config: BenchmarkConfig,
    seed: int,
    physics: Physics | None,
) -> tuple[list[dict], dict[str, dict[tuple[int, int], np.ndarray]], dict[str, list[TripResult]]]:
    """Run the trips of ``seed`` on every method; returns table rows, plans and per-trip results per method."""
    sequence = goal_sequence(len(scenario.goals), config, seed)
    rows, plans, trips = [], {}, {}
    referee = Referee(scenario, config, physics)
    scores: dict[bytes, PathScore] = {}
    with tqdm(
        total=config.trips * len(methods), desc=f"trips (seed {seed})", unit="trip", leave=False
    ) as bar:
        for method in methods:
            results, method_plans, plan_time = run_trips(referee, method, sequence, bar, scores)
            rows.append({"seed": seed, **summarize(method, results, plan_time)})
            plans[method.key], trips[method.key] = method_plans, results
    return rows, plans, trips
