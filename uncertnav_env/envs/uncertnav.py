"""The UncertNav Gymnasium environment: world + physics + lidar (+ distance/uncertainty networks)."""

from __future__ import annotations

import math
import os
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from uncertnav_env.envs.tasks import (
    ONLINE_ALPHA,
    ONLINE_REPLAN_EVERY,
    SAMPLE_RESOLUTION,
    CostmapPlan,
    Curriculum,
    FreeSpace,
    GoalField,
    OnlinePlan,
    costmap_plan,
    floor_pool,
    robot_reachability,
    seen_free_space,
)
from uncertnav_env.models.registry import UNCERTAINTY_ESTIMATORS
from uncertnav_env.physics import Collision, Physics, check_dt
from uncertnav_env.render.renderer import Renderer
from uncertnav_env.render.window import Window
from uncertnav_env.robot import RobotConfig
from uncertnav_env.sensing.lidar import Lidar, LidarConfig
from uncertnav_env.sensing.noise import draw_key, scan_noise
from uncertnav_env.survey.methods import METHODS
from uncertnav_env.validate import is_int, is_number
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.model import World

PROCEDURAL = "procedural"
"""``world`` value: a new generated floor at every reset (:func:`uncertnav_env.world.generate.generate_office`)."""

UNCERTAINTY_MODELS = (*UNCERTAINTY_ESTIMATORS, "oracle")
"""``uncertainty`` values: the shipped estimators, and ``"oracle"`` (the true distance y as y-hat, with a
fixed u-hat of :data:`ORACLE_UNCERTAINTY`: an upper bound for what the channels can tell a policy)."""
ORACLE = "oracle"
ORACLE_UNCERTAINTY = 0.05
"""u-hat [m] of the oracle channels (about the lidar's range noise and a map cell)."""
WAYPOINT_MAPS = ("laser", "true", *METHODS)
"""``waypoint_map`` values: the world as the lidar sees it, the true world, and the collision benchmark's maps of
the world (:data:`uncertnav_env.survey.methods.METHODS`: ``"slam"``, ``"laplace+"``, ...); and
``"online:<estimator>"`` (:data:`ONLINE_ESTIMATORS`)."""
ONLINE = "online:"
"""Prefix of the ``waypoint_map`` values that plan on the robot's own maps, built during the episode."""
ONLINE_ESTIMATORS = tuple(k for k, m in METHODS.items() if m.estimator in UNCERTAINTY_ESTIMATORS)
"""The estimators an online plan's uncertainty layer may use (``waypoint_map="online:laplace+"``, ...): the
learned ones that give u-hat."""
WAYPOINT_REACH = 2.0
"""Cap of the observed waypoint distance, in lookaheads (a robot off the free space can be farther away from
its path's point than the lookahead)."""
_OPTION_KEYS = frozenset({"start", "goal"})


def _weight(name: str, value: Any) -> float:
    if not is_number(value) or value < 0:
        raise ValueError(f"UncertNavEnv: {name} must be a finite number >= 0, got {value!r}")
    return float(value)


class UncertNavEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """A differential-drive robot with a single-height 2D lidar drives to a goal on an indoor floor whose
    glass walls and tables the lidar does not see (Verdoja, Lundell, Kyrki: "Deep Network Uncertainty Maps
    for Indoor Navigation", sections III-IV).

    ## Description

    The world (:mod:`uncertnav_env.world.model`) is a set of prisms with a material and a height interval. The robot
    (a disc of radius 0.18 m and height H = 1.2 m) is simulated with Pymunk (:mod:`uncertnav_env.physics`); it
    collides with everything that reaches below H: walls, glass panes, table tops, bench seats. The lidar
    (:mod:`uncertnav_env.sensing.lidar`, height h* = 0.3 m) sees only what crosses its scan plane: walls, mullions and
    table legs, and glass only near normal incidence. ``info["true_distance"]`` carries the true
    robot-to-obstacle distance y of the paper's eq. 1 for every beam.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``, by default normalised (``action="normalized"``) as Stable-Baselines3
    recommends; with ``action="velocity"`` the same commands in physical units,
    ``Box([-v_max, -w_max], [v_max, w_max])``:

    | Num | Action                         | normalized | velocity                       |
    |-----|--------------------------------|------------|--------------------------------|
    | 0   | linear speed v (body frame)    | [-1, 1]    | [-1.0, 1.0] m/s (``robot``)    |
    | 1   | turn rate w (counter-clockwise)| [-1, 1]    | [-2.0, 2.0] rad/s (``robot``)  |

    Out-of-range actions are clipped to the box; anything but two finite real numbers (ints or floats: no
    bools, complex numbers or strings; no NaN or infinity) raises ``ValueError`` (:func:`check_actions`, the
    vector env's check too). Each action is held for ``dt`` = 0.1 s (5 physics substeps of at most 2 cm each).

    ## Observation Space

    A ``Dict`` of float32 arrays (N = ``lidar.n_beams``, 128 by default; R = ``lidar.max_range``, 10 m):

    | Key              | Shape | Min      | Max       | Meaning                                          |
    |------------------|-------|----------|-----------|--------------------------------------------------|
    | ``laser``        | (N,)  | 0        | R         | lidar ranges x [m], beams from -fov/2 to +fov/2  |
    | ``goal``         | (2,)  | [0, -pi] | [D, pi]   | goal distance [m], bearing [rad] from heading    |
    | ``hallucinated`` | (N,)  | 0        | R         | y-hat [m] of network H (with ``uncertainty``)    |
    | ``uncertainty``  | (N,)  | 0        | R         | u-hat [m] of U or MC Dropout (same)              |
    | ``waypoint``     | (2,)  | [0, -pi] | [2L, pi]  | distance [m], bearing [rad] of the path point L  |
    |                  |       |          |           | ahead (with ``waypoint`` = L)                    |

    The goal bearing is counter-clockwise positive, like the beam angles, and wraps at +-pi (goal behind).
    D = ``max_goal_distance``, the floor's diagonal rounded up (for ``"procedural"``: of the largest floor the
    generator makes); farther goals read D. y-hat and u-hat are clipped to [0, R] (a scale beyond the range
    says nothing more).

    The waypoint (``waypoint`` = L [m], beyond the paper: a global plan for floor-level tasks) is the point
    about L ahead of the robot on the shortest path to the goal that keeps the robot's disc plus 0.1 m off the
    solids of a map (:meth:`~uncertnav_env.envs.tasks.GoalField.waypoint`: L / 0.1 m cells of steepest descent
    on that map's geodesic field, the goal itself once the path reaches it). ``waypoint_map="laser"``
    (default) plans on the world as the lidar sees it, without glass panes, table tops, bench seats and
    shelf boards (a perfect laser-built SLAM map: the paper's premise), so the path may run through what the
    lidar misses; ``"true"`` plans on every solid (privileged ground truth). The other values plan as the
    collision benchmark plans, on its map of the world from its mapping run (seed 0, the world's goals and
    viewpoints; :mod:`uncertnav_env.survey`): ``"slam"`` on the SLAM map alone, a method name (``"laplace+"``,
    ``"gaussian+"``, ``"laplace"``, ``"gaussian"``, ``"mc_dropout"``, ``"hallucinated"``, ``"oracle"``) on its
    uncertainty map (Algorithm 1) over the SLAM map, inflated, with unknown space blocked
    (:class:`~uncertnav_env.envs.tasks.CostmapPlan`: L / 0.05 m cells of steepest descent on navfn's potential;
    the goal itself where that map has no path): the paper's Fig. 7 setting, where plans on the Laplace map go
    around the glass. Each map is built once per world (about 20 s for the university floor, a progress bar on
    stderr), cached on disk (:mod:`uncertnav_env.survey.prior`: ``$UNCERTNAV_CACHE_DIR`` or
    ``~/.cache/uncertnav_env``) and shared by the envs of a process; ``world="procedural"`` refuses them.
    ``"online:<estimator>"`` (``"online:laplace+"``, ``"online:gaussian+"``, ``"online:laplace"``,
    ``"online:gaussian"``, ``"online:mc_dropout"``; any world, procedural floors too) plans on the robot's own
    maps instead, built from its scans during the episode: the laser layer and Algorithm 1's layer of that
    estimator (its y-hat and u-hat: the channels' when ``uncertainty`` is the same estimator, else it runs for
    the plan), over a window around the start and the goal that grows on demand, with the benchmark's
    costmap and navfn's potential rebuilt every ``online_replan_every`` steps; unseen space is passable
    (:class:`~uncertnav_env.envs.tasks.OnlinePlan`).

    With ``observation="unit"`` every channel is divided by its range: laser, y-hat and u-hat by R (in
    [0, 1]), the goal distance by D and the waypoint distance by 2L (in [0, 1]) and the bearings by pi (in
    [-1, 1], the sign is the side);
    :attr:`last_scan` keeps the scan in metres.

    ## Rewards

    ``reward="dense"`` (default), per step: ``progress_weight * (d_prev - d)`` (metres of goal distance
    reduced) ``- time_penalty``, plus ``success_reward`` when the goal is reached and ``- collision_penalty``
    in every step with a contact. ``reward="sparse"``: the same without the progress term. Defaults: 1.0 per
    metre, 0.01 per step, +10 and -10. ``info["reward_terms"]`` holds the four terms (they sum to the reward).

    ``progress="euclidean"`` (default) measures d as the straight-line distance, which rewards driving
    straight into a glass wall between robot and goal; ``"geodesic"`` (the task presets) as the length of the
    shortest collision-free path on the true world (:class:`~uncertnav_env.envs.tasks.GoalField`, a navfn
    wavefront over the free space, computed at reset: about 1 ms for room-level tasks, 30-60 ms across a
    university floor). Both are potential-based shaping (Ng, Harada and Russell 1999: the optimal policy is
    unchanged); the geodesic one uses privileged ground truth in the reward only, never in the observation.

    ## Starting State

    The robot starts at rest. ``task="goals"`` (default): at the world's start pose (or ``options["start"]``),
    the goal drawn uniformly from the world's named goals farther than ``goal_tolerance`` from the start (or
    ``options["goal"]``). ``task="random"``: start (uniform heading) and goal drawn uniformly over the free
    space reachable from the world's start (:mod:`uncertnav_env.envs.tasks`), the goal at a straight-line
    distance within ``goal_distance`` = (min, max) [m] of the start; with ``curriculum=True`` the maximum
    starts at min + 1 m and grows by 0.5 m whenever 70% of the last 20 episodes succeeded.
    With ``world="procedural"`` every reset first generates a new floor from ``self.np_random``; with
    ``procedural_floors=K`` as well (ignored for other worlds), it draws one of K floors generated once from ``floor_seed`` (shared by
    every env of the process: about 100 ms per floor once instead of per reset).

    ## Episode End

    1. Termination: the robot centre is within ``goal_tolerance`` (0.3 m) of the goal
       (``info["is_success"]``).
    2. Termination: a collision, when ``collision="terminate"`` (default); with ``"continue"`` the robot
       slides along the obstacle and the episode goes on (each contact step costs the penalty and ``cost`` 1).
    3. Truncation: the time limit of the registered id (``max_episode_steps``; TimeLimit wrapper).

    ## Info

    Every key has one type and shape on every step (vector envs batch them): ``true_distance`` (N,) float32
    [m] (y, eq. 1); ``pose`` (3,) float64 (x [m], y [m], yaw [rad]); ``goal_xy`` (2,) float64 [m];
    ``goal_distance`` float [m]; ``collision`` bool; ``collision_material`` and ``collision_part`` str (``""``
    without a collision; e.g. ``"glass"`` / ``"pane"``, ``"wood"`` / ``"top"``) and ``collision_obstacle`` int
    (world-file obstacle index, -1 without a collision); ``cost`` float (Safety-Gymnasium style: 1.0 on
    collision else 0.0); ``is_success`` bool; ``reward_terms`` dict of float (progress, time, success,
    collision).

    ## Arguments

    ```python
    import gymnasium as gym
    import uncertnav_env  # registers the ids

    env = gym.make("UncertNav-v0", uncertainty="laplace", collision="continue", render_mode="rgb_array")
    obs, info = env.reset(seed=0, options={"start": (2.0, 3.0, 0.0), "goal": "coffee"})
    ```

    * ``world``: built-in world name, world-file path, a :class:`~uncertnav_env.world.model.World`, or
      ``"procedural"``; ``procedural_floors``, ``floor_seed``: see Starting State.
    * ``lidar``: :class:`~uncertnav_env.sensing.lidar.LidarConfig` (default ``LidarConfig()``).
    * ``robot``: :class:`~uncertnav_env.robot.RobotConfig` (default ``RobotConfig()``).
    * ``uncertainty``: ``None``, ``"laplace"``, ``"gaussian"``, ``"mc_dropout"`` or, on H+ (beyond the paper),
      ``"laplace+"`` / ``"gaussian+"`` (:mod:`uncertnav_env.models.registry`): adds ``hallucinated`` and
      ``uncertainty`` from the shipped estimator (:func:`uncertnav_env.models.load_estimator`), loaded on first
      use in the process that steps the env and run on one torch thread (safe in forked workers); MC Dropout
      draws its masks from ``self.np_random``. ``"oracle"``: the true distance y with u-hat = 0.05 m (an upper
      bound, beyond the paper).
    * ``weights``: a folder of weights files (``<uncertainty>.pt``, e.g. from ``uncertnav-train``) to use
      instead of the shipped ones (default ``None``: the shipped weights), for the channels and the
      ``waypoint_map``'s estimator.
    * ``collision``: ``"terminate"`` or ``"continue"``.
    * ``action``: ``"normalized"`` or ``"velocity"`` (see Action Space).
    * ``task``, ``goal_distance`` [m], ``curriculum`` (see Starting State).
    * ``waypoint``: ``None`` or the lookahead L [m] (>= 0.1) of the ``waypoint`` channel; ``waypoint_map``:
      ``"laser"``, ``"true"``, ``"slam"``, a map method such as ``"laplace+"`` or ``"online:<estimator>"``
      (see Observation Space; :data:`WAYPOINT_MAPS`, :data:`ONLINE_ESTIMATORS`); ``online_replan_every``
      (default 10 steps) and ``online_alpha`` (default 0.03, Algorithm 1's correlation factor in (0, 1]) set
      an online plan.
    * ``observation``: ``"metres"`` or ``"unit"`` (see Observation Space); ``max_goal_distance`` [m]: D
      (default the floor's diagonal; the task presets fix it at 32 m so that one policy reads every world alike).
    * ``reward``: ``"dense"`` or ``"sparse"``; ``progress``: ``"euclidean"`` or ``"geodesic"``; ``goal_tolerance`` [m], ``dt`` [s], ``progress_weight``,
      ``success_reward``, ``collision_penalty``, ``time_penalty`` (see Rewards). ``dt`` lies in [0.001, 1] s
      (:data:`~uncertnav_env.physics.DT_RANGE`; at most :data:`~uncertnav_env.physics.MAX_SUBSTEPS` physics
      substeps per step), else ``ValueError``.
    * ``render_mode``: ``None``, ``"rgb_array"`` (H x W x 3 uint8) or ``"human"`` (pygame window; install the
      ``human`` extra).

    Reset options: ``start`` = (x [m], y [m], yaw [rad]); ``goal`` = a goal name of the world or
    (x [m], y [m]). A start or goal position must lie within the world's bounds, keep the robot's radius from
    every solid and be reachable from the world's start (the checks a world file's goals pass), else
    ``ValueError`` naming the option and the value; on a fixed world before the reset changes anything
    (:meth:`check_options`). A reset that fails once it has begun (a procedural floor's places) leaves the
    env needing a reset: :meth:`step` raises ``RuntimeError("step: reset failed; call reset")``.

    Vector envs: ``gymnasium.make_vec(id, N, vectorization_mode="vector_entry_point")`` steps N robots with one
    lidar call and one network forward (:mod:`uncertnav_env.envs.vector`); ``"sync"``/``"async"`` (fork or
    spawn) and Stable-Baselines3's vector envs work too.

    ## Version History

    * v0: initial version (info strings are ``""`` and the obstacle index -1 without a collision, so vector
      envs can batch them).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        world: str | os.PathLike[str] | World = "university_floor",
        *,
        lidar: LidarConfig | None = None,
        robot: RobotConfig | None = None,
        uncertainty: Literal["laplace", "gaussian", "mc_dropout", "laplace+", "gaussian+"] | None = None,
        weights: str | os.PathLike[str] | None = None,
        collision: Literal["terminate", "continue"] = "terminate",
        action: Literal["normalized", "velocity"] = "normalized",
        task: Literal["goals", "random"] = "goals",
        goal_distance: tuple[float, float] = (1.0, 5.0),
        curriculum: bool = False,
        observation: Literal["metres", "unit"] = "metres",
        reward: Literal["dense", "sparse"] = "dense",
        progress: Literal["euclidean", "geodesic"] = "euclidean",
        max_goal_distance: float | None = None,
        procedural_floors: int | None = None,
        floor_seed: int = 0,
        waypoint: float | None = None,
        waypoint_map: str = "laser",
        online_replan_every: int = ONLINE_REPLAN_EVERY,
        online_alpha: float = ONLINE_ALPHA,
        goal_tolerance: float = 0.3,
        dt: float = 0.1,
        progress_weight: float = 1.0,
        success_reward: float = 10.0,
        collision_penalty: float = 10.0,
        time_penalty: float = 0.01,
        render_mode: str | None = None,
    ):
        self.lidar_config = LidarConfig() if lidar is None else lidar
        self.robot_config = RobotConfig() if robot is None else robot
        if not isinstance(self.lidar_config, LidarConfig):
            raise TypeError(f"UncertNavEnv: lidar must be a LidarConfig or None, got {lidar!r}")
        if not isinstance(self.robot_config, RobotConfig):
            raise TypeError(f"UncertNavEnv: robot must be a RobotConfig or None, got {robot!r}")
        _choice("uncertainty", uncertainty, (None, *UNCERTAINTY_MODELS))
        _choice("collision", collision, ("terminate", "continue"))
        _choice("action", action, ("normalized", "velocity"))
        _choice("task", task, ("goals", "random"))
        _choice("observation", observation, ("metres", "unit"))
        _choice("reward", reward, ("dense", "sparse"))
        _choice("progress", progress, ("euclidean", "geodesic"))
        self._online_method = _online_method(waypoint_map)
        """The map method of an online ``waypoint_map`` (None for the others)."""
        _choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        if not isinstance(curriculum, bool):
            raise ValueError(f"UncertNavEnv: curriculum must be True or False, got {curriculum!r}")
        self.goal_tolerance = _weight("goal_tolerance", goal_tolerance)
        self.progress_weight = _weight("progress_weight", progress_weight)
        self.success_reward = _weight("success_reward", success_reward)
        self.collision_penalty = _weight("collision_penalty", collision_penalty)
        self.time_penalty = _weight("time_penalty", time_penalty)
        self.goal_distance_range = _distance_band(goal_distance)
        self.waypoint = _lookahead(waypoint)
        """Lookahead [m] of the ``waypoint`` observation (None: no such channel)."""
        self.waypoint_map = waypoint_map
        self._prior_map = waypoint_map in METHODS
        """Whether the waypoints are planned on a map of the collision benchmark (:attr:`plan_space`)."""
        self._init_online(online_replan_every, online_alpha)
        self._waypoint_cells = 0
        """Steps of the waypoint's descent: the lookahead in cells of the plan's map (set at reset)."""
        self._plan: tuple[World, FreeSpace | CostmapPlan] | None = None  # the world and map the waypoints use
        self.dt = check_dt(dt, "UncertNavEnv")
        self.collision_mode, self.action_mode, self.uncertainty = collision, action, uncertainty
        self.task, self.observation_mode, self.reward_mode = task, observation, reward
        self.progress_mode = progress
        self.render_mode = render_mode
        self._init_world(world, procedural_floors, floor_seed, max_goal_distance)
        if self._prior_map and self.procedural:
            raise ValueError(
                f"UncertNavEnv: waypoint_map={waypoint_map!r} plans on the collision benchmark's map of a fixed "
                "world (one mapping run per world, cached), and world='procedural' draws a new floor per reset; "
                "use waypoint_map='laser' or 'true' there"
            )
        self.curriculum = Curriculum(*self.goal_distance_range) if curriculum else None
        self._build(*(self._pool.floor(0) if self._pool else (self.world,)))
        self._init_weights(weights)
        self._init_spaces()
        self._goal = np.zeros(2)
        self._goal_distance = 0.0
        self._goal_field: GoalField | None = None
        self._plan_field: GoalField | None = None
        self._potential = 0.0
        self._success = False
        self._step_result: tuple[float, bool, Collision | None, dict[str, float]] | None = None
        self._last: dict[str, np.ndarray] = {}
        self._window: Window | None = None
        self._noise_key = np.zeros(1, np.int64)
        """Key of this episode's lidar noise stream (:mod:`uncertnav_env.sensing.noise`), drawn at reset."""
        self._noise_count = np.zeros(1, np.int64)
        """Scans taken this episode (the noise stream's counter)."""
        noisy = self.lidar_config.noise_std > 0.0
        self._noise = np.zeros((1, self.lidar_config.n_beams) if noisy else (0, 0), np.float32)
        self._reset_failed = False
        """Whether the last reset raised after it began changing the state (then :meth:`step` raises)."""

    def _init_online(self, replan_every: Any, alpha: Any) -> None:
        """Check ``online_replan_every`` and ``online_alpha``; the online plan of an online ``waypoint_map``."""
        if not is_int(replan_every, numpy=True) or replan_every < 1:
            raise ValueError(
                f"UncertNavEnv: online_replan_every must be an integer >= 1 (steps), got {replan_every!r}"
            )
        self.online_replan_every = int(replan_every)
        """Steps between the replans of an online ``waypoint_map`` (unused by the others)."""
        if not is_number(alpha) or not 0.0 < alpha <= 1.0:
            raise ValueError(f"UncertNavEnv: online_alpha must be a number in (0, 1], got {alpha!r}")
        self.online_alpha = float(alpha)
        """Algorithm 1's correlation factor in an online ``waypoint_map``'s uncertainty layer (unused by the
        others)."""
        self._online: OnlinePlan | None = None
        """The online plan (``waypoint_map="online:..."`` with a ``waypoint``): the robot's maps, built per step."""
        if self._online_method is not None and self.waypoint is not None:
            cfg, radius = self.lidar_config, self.robot_config.radius
            self._online = OnlinePlan(self._online_method, cfg.beam_angles, cfg.max_range, radius,
                                      self.online_replan_every, self.online_alpha)  # fmt: skip

    def _init_weights(self, weights: str | os.PathLike[str] | None) -> None:
        """Check the weights of the uncertainty channels and of the waypoint map's estimator now (a missing file
        fails here); they load on first use (fork safety)."""
        self._estimator = None
        self.weights = None if weights is None else os.fspath(weights)
        plan = METHODS[self.waypoint_map].estimator if self._prior_map else None
        if self._online_method is not None:
            plan = self._online_method.estimator
        learned = [n for n in dict.fromkeys((self.uncertainty, plan)) if n not in (None, ORACLE)]
        if weights is not None and not learned:
            raise ValueError(
                f"UncertNavEnv: weights={self.weights!r} needs a learned uncertainty or waypoint_map, got "
                f"uncertainty={self.uncertainty!r}, waypoint_map={self.waypoint_map!r}"
            )
        if learned:
            from uncertnav_env.models import weights_path

            for name in learned:
                weights_path(name, self.weights)

    def _init_world(self, world, procedural_floors, floor_seed, max_goal_distance) -> None:
        """The world (or the procedural floor pool) and the observed goal-distance bound D."""
        self.procedural = isinstance(world, str) and world == PROCEDURAL
        self._pool = None
        self._pool_floor = 0  # the index of the pool's floor in use
        self._pool_physics: dict[int, Physics] = {}
        if procedural_floors is not None:
            for name, value, low in (
                ("procedural_floors", procedural_floors, 1),
                ("floor_seed", floor_seed, 0),
            ):
                if not is_int(value, numpy=True) or value < low:
                    raise ValueError(f"UncertNavEnv: {name} must be an integer >= {low}, got {value!r}")
            if self.procedural:  # other worlds: unused (a preset's held-out world)
                self._pool = floor_pool(
                    int(procedural_floors), int(floor_seed), self.lidar_config, self.robot_config
                )
        if self.procedural:
            from uncertnav_env.world.generate.config import OfficeGenConfig
            from uncertnav_env.world.generate.office import generate_office

            self._generate = generate_office
            self.world = self._pool.floor(0)[0] if self._pool else generate_office(np.random.default_rng(0))
            extent = math.hypot(OfficeGenConfig().width[1], OfficeGenConfig().depth[1])
        else:
            self.world = world if isinstance(world, World) else load_world(world)
            x0, y0, x1, y1 = self.world.bounds
            extent = math.hypot(x1 - x0, y1 - y0)
        if max_goal_distance is None:
            max_goal_distance = math.ceil(extent)
        self.max_goal_distance = _weight("max_goal_distance", max_goal_distance)
        """Upper bound [m] of the observed goal distance (default: the floor's diagonal; farther reads as this)."""
        if self.max_goal_distance <= 0:
            raise ValueError(f"UncertNavEnv: max_goal_distance must be > 0 [m], got {max_goal_distance!r}")

    def _init_spaces(self) -> None:
        """Observation and action spaces, and the scales between them and metres / physical speeds."""
        cfg, rob = self.lidar_config, self.robot_config
        n, r = cfg.n_beams, np.float32(cfg.max_range)
        unit = self.observation_mode == "unit"
        self._range_scale = np.float32(1.0 / cfg.max_range) if unit else np.float32(1.0)
        self._goal_scale = (
            np.array([1.0 / self.max_goal_distance, 1.0 / math.pi], np.float32)
            if unit
            else np.ones(2, np.float32)
        )
        top = np.float32(1.0) if unit else r
        goal_box = np.array([self.max_goal_distance, math.pi], np.float32) * self._goal_scale
        obs_spaces = {
            "laser": spaces.Box(0.0, top, (n,), np.float32),
            "goal": spaces.Box(np.array([0.0, -goal_box[1]], np.float32), goal_box, dtype=np.float32),
        }
        if self.waypoint is not None:
            reach = np.float32(WAYPOINT_REACH * self.waypoint)
            self._waypoint_scale = (
                np.array([1.0 / reach, 1.0 / math.pi], np.float32) if unit else np.ones(2, np.float32)
            )
            box = np.array([reach, math.pi], np.float32) * self._waypoint_scale
            obs_spaces["waypoint"] = spaces.Box(np.array([0.0, -box[1]], np.float32), box, dtype=np.float32)
        if self.uncertainty is not None:
            obs_spaces["hallucinated"] = spaces.Box(0.0, top, (n,), np.float32)
            obs_spaces["uncertainty"] = spaces.Box(0.0, top, (n,), np.float32)
        self.observation_space = spaces.Dict(obs_spaces)
        self._speed = np.array([rob.max_linear_speed, rob.max_angular_speed])
        velocity = self.action_mode == "velocity"
        bound = self._speed.astype(np.float32) if velocity else np.ones(2, np.float32)
        self.action_space = spaces.Box(-bound, bound, dtype=np.float32)
        scale = (1.0, 1.0) if velocity else tuple(self._speed.tolist())
        box = self.action_space
        self._action_limits = (tuple(box.low.tolist()), tuple(box.high.tolist()), scale)

    def _build(self, world: World, lidar: Lidar | None = None, free_space: FreeSpace | None = None) -> None:
        """(Re)build the simulation of ``world`` (its read-only lidar and free space may be given: a pool)."""
        self.world = world
        self.physics = Physics(world, self.robot_config, self.dt)
        self.lidar = lidar or Lidar(world, self.lidar_config, self.robot_config.height)
        self._free_space: FreeSpace | None = free_space
        self._renderer: Renderer | None = None

    @property
    def estimator(self):
        """The distance/uncertainty estimator of ``uncertainty`` (None without), loaded on first use in the
        process that steps the env (fork safety: a parent that only builds the env never starts torch's thread
        pool) and limited to one torch thread per call."""
        if self._estimator is None and self.uncertainty not in (None, ORACLE):
            self._estimator = self._load_estimator(self.uncertainty)
        return self._estimator

    def _load_estimator(self, name: str):
        """The estimator ``name`` of :attr:`weights`, on one thread, checked against the lidar."""
        from uncertnav_env.models import load_estimator

        est = load_estimator(name, self.weights, threads=1)
        cfg = self.lidar_config
        if est.n_beams != cfg.n_beams or not math.isclose(est.max_range, cfg.max_range):
            raise ValueError(
                f"UncertNavEnv: the {name!r} estimator takes {est.n_beams} beams of "
                f"max range {est.max_range} m, the lidar gives {cfg.n_beams} beams of {cfg.max_range} m"
            )
        return est

    @property
    def plan_estimator(self):
        """The estimator of an online ``waypoint_map`` when ``uncertainty`` is another (None otherwise: the plan
        reads the channels), loaded on first use in the process that steps the env and shared by the envs of
        that process (a native vector env's robots)."""
        method = self._online_method
        if method is None or method.estimator == self.uncertainty:
            return None
        key = (method.estimator, self.weights, os.getpid())
        if key not in _PLAN_ESTIMATORS:
            _PLAN_ESTIMATORS[key] = self._load_estimator(method.estimator)
        return _PLAN_ESTIMATORS[key]

    @property
    def free_space(self) -> FreeSpace:
        """The reachable free space of the current world (built on first use; random tasks draw from it)."""
        if self._free_space is None:
            rob = self.robot_config
            self._free_space = FreeSpace(self.world, rob.radius, rob.height)
        return self._free_space

    @property
    def plan_space(self) -> FreeSpace | CostmapPlan | OnlinePlan:
        """What the ``waypoint`` path is planned over: the free space of the current world as the laser sees it
        (``waypoint_map="laser"``, :meth:`~uncertnav_env.world.model.World.seen_by_laser`) or the true one
        (``"true"``), built on first use per world (about 20 ms for a university floor; once per floor of a
        procedural pool, shared by the envs of the process); the layered costmap of a collision-benchmark
        map (:func:`~uncertnav_env.envs.tasks.costmap_plan`: read from the prior-map cache or built into it on
        first use, then shared by the envs of the process); or this env's own
        :class:`~uncertnav_env.envs.tasks.OnlinePlan` (``"online:<estimator>"``, with a ``waypoint``)."""
        if self._online is not None:
            return self._online
        if self.waypoint_map == "true":
            return self.free_space
        if self._plan is None or self._plan[0] is not self.world:
            if self._prior_map:
                space = costmap_plan(self.world, self.waypoint_map, self.weights, self.robot_config.radius)
            elif self._pool is not None:
                space = self._pool.seen_free_space(self._pool_floor)
            else:
                space = seen_free_space(self.world, self.lidar_config.height, self.robot_config)
            self._plan = (self.world, space)
        return self._plan[1]

    # -----------------------------------------------------------------------------------------------------
    # The public API composes three phases, so that the native vector env (:mod:`.vector`) can run the
    # middle one (lidar and networks) once for all its robots: begin (reset or advance the physics and the
    # reward), sense (scan, channels), observe (observation and info).

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.begin_reset(seed=seed, options=options)
        obs, info = self.observe(*self.sense())
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        self.begin_step(action)
        obs, info = self.observe(*self.sense())
        reward, terminated, _, _ = self._step_result
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    def begin_reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Everything :meth:`reset` does before the scan: seed, world, start, goal, physics.

        Bad options raise ``ValueError`` before anything changes on a fixed world (:meth:`check_options`); on
        a procedural world the places are checked on the floor this reset draws, and if they fail there (or
        anything else fails once the reset has begun) :meth:`step` raises until a reset succeeds."""
        start, goal = _parse_options(options)
        if not self.procedural:
            goal = self._check_places(start, goal)
        self._reset_failed = True
        super().reset(seed=seed)
        if self.curriculum is not None and self._step_result is not None:
            self.curriculum.record(self._success)
            self._step_result = None
        if self._pool is not None:
            i = self._pool_floor = int(self.np_random.integers(self._pool.count))
            if i not in self._pool_physics:  # this env's Pymunk space of floor i, built once (about 10 ms)
                self._build(*self._pool.floor(i))
                self._pool_physics[i] = self.physics
            else:
                world, lidar, free_space = self._pool.floor(i)
                self.world, self.physics, self.lidar, self._free_space = (
                    world,
                    self._pool_physics[i],
                    lidar,
                    free_space,
                )
                self._renderer = None
        elif self.procedural:
            self._build(self._generate(self.np_random))
        if self.procedural:
            goal = self._check_places(start, goal)
        if start is None:
            start = (
                self.free_space.sample_start(self.np_random)
                if self.task == "random"
                else np.asarray(self.world.start, dtype=np.float64)
            )
        self._goal = self._choose_goal(goal, start)
        self.physics.reset(start)
        pose = self.physics.pose
        self._goal_distance = _distance(self._goal[0] - pose[0], self._goal[1] - pose[1])
        if self.progress_mode == "geodesic":
            self._goal_field = self.free_space.goal_field(self._goal, pose[:2])
        if self._online is not None:  # planned from the first scan on (update_plan)
            self._online.reset(self.world, pose[:2], self._goal)
            self._plan_field = None
            self._waypoint_cells = round(self.waypoint / self._online.resolution)
        elif self.waypoint is not None:
            self._plan_field = self.plan_space.goal_field(self._goal, pose[:2])
            self._waypoint_cells = round(self.waypoint / self._plan_field.resolution)
        self._potential = self._goal_field(pose) if self.progress_mode == "geodesic" else self._goal_distance
        self._noise_key[0], self._noise_count[0] = draw_key(self.np_random), 0
        self._success = False
        self._step_result = None
        self._reset_failed = False

    def check_options(self, options: dict[str, Any] | None) -> None:
        """Raise ``ValueError`` (naming the option and the value) for reset ``options`` that :meth:`reset`
        would refuse, without changing anything; on a procedural world only their form is checked (the floor
        is drawn by the reset)."""
        start, goal = _parse_options(options)
        if not self.procedural:
            self._check_places(start, goal)

    def _check_places(self, start: np.ndarray | None, goal: str | np.ndarray | None) -> np.ndarray | None:
        """Check the ``start`` and ``goal`` options on the current world; the goal's position [m] (None
        without one). A name must be one of the world's goals (which its file checked); a place must lie within
        the world's bounds, keep the robot's radius from every solid, and be reachable from the world's start
        (:func:`~uncertnav_env.envs.tasks.robot_reachability`: the check a world file's goals pass), so that a
        start option can reach every goal and a goal option is reachable from every start."""
        if start is not None:
            self._check_place("start", start, start[:2])
        if isinstance(goal, str):
            names = [g.name for g in self.world.goals]
            if goal not in names:
                raise ValueError(
                    f"reset: unknown goal {goal!r} in world {self.world.name!r} (goals: {', '.join(names)})"
                )
            return np.array(self.world.goals[names.index(goal)].xy, dtype=np.float64)
        if goal is not None:
            self._check_place("goal", goal, goal)
        return goal

    def _check_place(self, key: str, value: np.ndarray, xy: np.ndarray) -> None:
        """``options[key] = value`` puts the robot at ``xy`` [m]: within bounds, clear, reachable (else
        ``ValueError``)."""
        world, radius = self.world, self.robot_config.radius
        shown = f"reset: options[{key!r}] {value.tolist()}"
        x0, y0, x1, y1 = world.bounds
        if not (x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1):
            raise ValueError(
                f"{shown} lies outside world {world.name!r} (x in [{x0:g}, {x1:g}] m, y in [{y0:g}, {y1:g}] m)"
            )
        hit = self.physics.obstacle_near(xy)
        if hit is not None:
            why = "has no room for the robot" if key == "start" else "is unreachable"
            raise ValueError(
                f"{shown} {why}: a robot of radius {radius} m there overlaps obstacles[{hit.obstacle}] "
                f"({hit.part})"
            )
        if not robot_reachability(world, radius, self.robot_config.height).is_reachable(xy):
            raise ValueError(
                f"{shown} is unreachable: a robot of radius {radius} m cannot drive there from the start of "
                f"world {world.name!r}"
            )

    def _choose_goal(self, goal: np.ndarray | None, start: np.ndarray) -> np.ndarray:
        """The episode's goal [m]: ``goal`` (a checked option) or one drawn for ``task``."""
        if goal is not None:
            return goal
        if self.task == "random":
            lo, hi = self.curriculum.band() if self.curriculum else self.goal_distance_range
            return self.free_space.sample_goal(self.np_random, start[:2], lo, hi)
        points = self.world.goal_points
        far = np.flatnonzero(np.hypot(*(points - start[:2]).T) > self.goal_tolerance)
        if far.size == 0:
            raise ValueError(
                f"reset: every goal of world {self.world.name!r} is within goal_tolerance of the start"
            )
        return points[far[self.np_random.integers(far.size)]].copy()

    def begin_step(self, action) -> None:
        """Everything :meth:`step` does before the scan: the action, the physics, the reward."""
        if self._reset_failed:
            raise RuntimeError("step: reset failed; call reset")
        v, w = action_pair(action)
        (v_lo, w_lo), (v_hi, w_hi), (v_scale, w_scale) = self._action_limits
        v = min(max(v, v_lo), v_hi) * v_scale
        w = min(max(w, w_lo), w_hi) * w_scale
        collision = self.physics.step(v, w)
        pose = self.physics.pose
        gx, gy = self._goal
        distance = _distance(gx - pose[0], gy - pose[1])
        self._goal_distance = distance
        potential = self._goal_field(pose) if self.progress_mode == "geodesic" else distance
        progress, self._potential = self._potential - potential, potential
        self._success = distance <= self.goal_tolerance
        terms = {
            "progress": self.progress_weight * progress if self.reward_mode == "dense" else 0.0,
            "time": -self.time_penalty,
            "success": self.success_reward if self._success else 0.0,
            "collision": -self.collision_penalty if collision is not None else 0.0,
        }
        reward = terms["progress"] + terms["time"] + terms["success"] + terms["collision"]
        terminated = self._success or (collision is not None and self.collision_mode == "terminate")
        self._step_result = (reward, terminated, collision, terms)

    def sense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The scan at the current pose: ``(x, y, y_hat, u_hat)`` float32 (N,) [m] (channels None without
        ``uncertainty``); lidar noise and MC Dropout masks come from ``np_random``."""
        noise = self._noise
        if noise.size:
            scan_noise(self._noise_key, self._noise_count, noise)
            self._noise_count[0] += 1
        x, y = self.lidar.scan_with_noise(self.physics.pose, noise)
        if self.uncertainty == ORACLE:
            return x, y, *oracle_channels(y)
        est = self.estimator
        if est is None:
            return x, y, None, None
        y_hat, u_hat = est.predict(x, self.np_random if est.stochastic else None)
        return x, y, y_hat, u_hat

    def observe(self, x, y, y_hat, u_hat) -> tuple[dict, dict]:
        """Observation and info from the scan of :meth:`sense` (rows of a batch for the vector env)."""
        pose = self.physics.pose
        goal = _distance_bearing(pose, self._goal, self.max_goal_distance)
        if y_hat is not None:  # a scale beyond the range says nothing more
            r = self.lidar_config.max_range
            np.clip(y_hat, 0.0, r, out=y_hat)
            np.clip(u_hat, 0.0, r, out=u_hat)
        obs = {"laser": x, "goal": goal}
        if y_hat is not None:
            obs["hallucinated"], obs["uncertainty"] = y_hat, u_hat
        if self.waypoint is not None:
            self.update_plan(pose, x, y_hat, u_hat)
            target = self.plan_target(pose)
            obs["waypoint"] = _distance_bearing(pose, target, WAYPOINT_REACH * self.waypoint)
        obs = self.scale_observation(obs)
        self._last = obs
        self._last_pose, self._last_y, self._last_scan = pose, y, (x, y, y_hat, u_hat)
        _, _, collision, terms = self._step_result or (0.0, False, None, _NO_TERMS)
        hit = collision is not None
        info = {
            "true_distance": y,
            "pose": pose,
            "goal_xy": self._goal.copy(),
            "goal_distance": self._goal_distance,
            "collision": hit,
            "collision_material": collision.material if hit else "",
            "collision_part": collision.part if hit else "",
            "collision_obstacle": collision.obstacle if hit else -1,
            "cost": 1.0 if hit else 0.0,
            "is_success": self._success,
            "reward_terms": dict(terms),
        }
        return obs, info

    def update_plan(
        self, pose: np.ndarray, x: np.ndarray, y_hat: np.ndarray | None, u_hat: np.ndarray | None
    ) -> None:
        """Add the scan at ``pose`` (x [m], y [m], yaw [rad]) to an online plan's maps and replan when due
        (:class:`~uncertnav_env.envs.tasks.OnlinePlan`; nothing for the other ``waypoint_map`` values):
        ``x`` the laser ranges (N,) [m], ``y_hat`` and ``u_hat`` the channels of :meth:`sense` in metres,
        clipped (None without ``uncertainty``), used where ``uncertainty`` is the plan's estimator (else the
        plan runs its own, :attr:`plan_estimator`). :meth:`observe` calls it before :meth:`plan_target`; the
        native vector env calls it for each robot."""
        if self._online is None:
            return
        est = self.plan_estimator
        if est is not None:
            y_hat, u_hat = est.predict(x, self.np_random if est.stochastic else None)
            r = self.lidar_config.max_range
            np.clip(y_hat, 0.0, r, out=y_hat)
            np.clip(u_hat, 0.0, r, out=u_hat)
        self._plan_field = self._online.add_scan(pose, x, y_hat, u_hat)

    def plan_target(self, pose: np.ndarray) -> np.ndarray:
        """The ``waypoint`` channel's point ``(2,)`` float64 (x [m], y [m]) for the robot at ``pose`` (x [m],
        y [m], yaw [rad]) on the plan to this episode's goal (see Observation Space); the native vector env calls
        it for each robot."""
        if self._plan_field is None:
            raise RuntimeError("UncertNavEnv.plan_target: needs waypoint= and a reset() first")
        return np.array(self._plan_field.waypoint(pose, self._waypoint_cells))

    @property
    def last_scan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(x, y, y_hat, u_hat)`` float32 (N,) [m] of the last observation, whatever ``observation``
        scaling (channels None without ``uncertainty``; clipped to [0, max_range])."""
        if not self._last:
            raise RuntimeError("UncertNavEnv: call reset() first")
        return self._last_scan

    def scale_observation(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Apply the ``observation`` scaling to an observation in metres (any batch shape)."""
        if self.observation_mode == "unit":  # new arrays: the scan in metres stays for rendering
            for key in ("laser", "hallucinated", "uncertainty"):
                if key in obs:
                    obs[key] = obs[key] * self._range_scale
            obs["goal"] = obs["goal"] * self._goal_scale
            if "waypoint" in obs:
                obs["waypoint"] = obs["waypoint"] * self._waypoint_scale
        return obs

    # -----------------------------------------------------------------------------------------------------

    def render(self):
        if self.render_mode is None:
            gym.logger.warn('render() called without a render_mode (use render_mode="rgb_array" or "human")')
            return None
        frame = self.render_frame()
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = Window("UncertNav", self.metadata["render_fps"])
        self._window.show(frame)
        return None

    def render_frame(self, paths=()) -> np.ndarray:
        """The current state as an ``(H, W, 3)`` uint8 picture (whatever the render mode), with optional
        robot ``paths`` (a sequence of ``(K, 2)`` world points [m]) drawn under it."""
        if self._renderer is None:
            self._renderer = Renderer(self.world, self.robot_config.radius)
        from uncertnav_env.render.renderer import FrameState

        x, y, y_hat, u_hat = self._last_scan if self._last else (None, None, None, None)
        state = FrameState(
            pose=self._last_pose if self._last else self.physics.pose,
            beam_angles=self.lidar.beam_angles,
            goal_xy=self._goal,
            laser=x,
            true_distance=y,
            hallucinated=y_hat,
            uncertainty=u_hat,
            goal_tolerance=self.goal_tolerance,
            max_range=self.lidar_config.max_range,
            paths=paths,
        )
        return self._renderer.frame(state)

    def close(self):
        if self._window is not None:
            self._window.close()
            self._window = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_window"] = None  # a window belongs to one process
        return state


def oracle_channels(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(y_hat, u_hat)`` of ``uncertainty="oracle"`` for true distances ``y`` (any shape)."""
    return y.copy(), np.full_like(y, ORACLE_UNCERTAINTY)


_PLAN_ESTIMATORS: dict[tuple[str, str | None, int], Any] = {}
"""The online plans' estimators by (name, weights folder, process id): one per process (a forked child loads its
own)."""
_NO_TERMS = {"progress": 0.0, "time": 0.0, "success": 0.0, "collision": 0.0}
"""``info["reward_terms"]`` after a reset."""


def _distance_bearing(pose: tuple[float, float, float], target, reach: float) -> np.ndarray:
    """``(distance [m], bearing [rad])`` float32 of point ``target`` from ``pose``: the distance capped at
    ``reach``, the bearing counter-clockwise from the heading in [-pi, pi)."""
    tx, ty = float(target[0]), float(target[1])
    bearing = math.atan2(ty - pose[1], tx - pose[0]) - pose[2]
    bearing = (bearing + math.pi) % (2.0 * math.pi) - math.pi
    return np.array((min(_distance(tx - pose[0], ty - pose[1]), reach), bearing), dtype=np.float32)


def _distance(dx: float, dy: float) -> float:
    """``sqrt(dx^2 + dy^2)`` [m] as the vector env's kernels compute it (to the bit; ``math.hypot`` rounds
    differently)."""
    return math.sqrt(dx * dx + dy * dy)


def _lookahead(value: Any) -> float | None:
    """The ``waypoint`` argument: None, or a lookahead [m] of at least one free-space cell."""
    if value is None:
        return None
    if _weight("waypoint", value) < SAMPLE_RESOLUTION:
        raise ValueError(
            f"UncertNavEnv: waypoint must be None or a lookahead >= {SAMPLE_RESOLUTION} m, got {value!r}"
        )
    return float(value)


def _online_method(waypoint_map: Any):
    """The map method of an ``"online:<estimator>"`` ``waypoint_map`` (None for the other values), else
    ``ValueError`` naming the option and listing the choices."""
    online = ", ".join(repr(ONLINE + name) for name in ONLINE_ESTIMATORS)
    if isinstance(waypoint_map, str) and waypoint_map.startswith(ONLINE):
        name = waypoint_map.removeprefix(ONLINE)
        if name not in ONLINE_ESTIMATORS:
            raise ValueError(
                f"UncertNavEnv: waypoint_map={waypoint_map!r}: unknown estimator {name!r} after {ONLINE!r} "
                f"(choices: {online})"
            )
        return METHODS[name]
    if waypoint_map not in WAYPOINT_MAPS or isinstance(waypoint_map, bool):
        shown = ", ".join(repr(a) for a in WAYPOINT_MAPS)
        raise ValueError(f"UncertNavEnv: waypoint_map must be one of {shown}, {online}, got {waypoint_map!r}")
    return None


def _choice(name: str, value: Any, allowed: tuple) -> None:
    if value not in allowed or isinstance(value, bool):
        shown = ", ".join(repr(a) for a in allowed)
        raise ValueError(f"UncertNavEnv: {name} must be one of {shown}, got {value!r}")


def _distance_band(value: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"UncertNavEnv: goal_distance must be (min [m], max [m]), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
        raise ValueError(f"UncertNavEnv: goal_distance must satisfy 0 <= min <= max [m], got {value!r}")
    return lo, hi


def _parse_options(options: Any) -> tuple[np.ndarray | None, str | np.ndarray | None]:
    """The form of reset ``options`` (a dict of the known keys; start 3 and goal 2 finite real numbers, or a goal
    name): ``(start (3,) or None, goal name, (2,) or None)`` as new float64 arrays, else ``ValueError``."""
    options = {} if options is None else options
    if not isinstance(options, dict):
        raise ValueError(f"reset: options must be a dict, got {type(options).__name__}")
    unknown = set(options) - _OPTION_KEYS
    if unknown:
        raise ValueError(f"reset: unknown option(s) {sorted(unknown)} (allowed: start, goal)")
    start = goal = None
    if "start" in options:
        start = _real_vector(options["start"], 3, "options['start'] must be finite (x [m], y [m], yaw [rad])")
    raw = options.get("goal")
    if isinstance(raw, str):
        goal = raw
    elif raw is not None:
        goal = _real_vector(raw, 2, "options['goal'] must be a goal name or finite (x [m], y [m])")
    return start, goal


def _real_vector(value: Any, n: int, what: str) -> np.ndarray:
    """``value`` as a new float64 ``(n,)`` array of finite real numbers (ints or floats), else ``ValueError``."""
    try:
        a = np.array(value)
    except (TypeError, ValueError):
        a = None
    flags = isinstance(value, list | tuple) and any(isinstance(v, bool | np.bool_) for v in value)
    if a is None or flags or a.dtype.kind not in "fiu" or a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"reset: {what}, got {value!r:.80}")
    return a.astype(np.float64)


def action_pair(action: Any) -> tuple[float, float]:
    """One robot's action as ``(v, w)`` floats, by :func:`check_actions`' rules; the common case (a finite float
    array of shape (2,), what policies give) skips the general check, which costs ~2 us of a ~50 us step."""
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
        v, w = action.tolist()
        if math.isfinite(v) and math.isfinite(w):
            return v, w
    v, w = check_actions(action, (2,)).tolist()
    return v, w


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``actions`` as a float array of ``shape``: ``(2,)`` (v, w) for one robot, ``(N, 2)`` for a vector env.
    Only finite real numbers (ints or floats) pass; bools, complex numbers, strings, other shapes and NaN or
    infinite values raise ``ValueError``. The one action check of the single and the vector env."""
    name = "action" if len(shape) == 1 else "actions"
    a = actions
    if type(a) is not np.ndarray:
        try:
            a = np.asarray(actions)
        except (TypeError, ValueError):  # ragged nesting
            a = None
    if a is None or a.dtype.kind not in "fiu":
        kind = type(actions).__name__ if a is None else f"{type(actions).__name__} of dtype {a.dtype}"
        raise ValueError(
            f"step: {name} must be real numbers (int or float) shaped {shape} (v, w), got {kind} "
            f"{actions!r:.80}"
        )
    if a.shape != shape:
        raise ValueError(f"step: {name} must have shape {shape} (v, w), got shape {a.shape}")
    if a.dtype.kind != "f":
        a = a.astype(np.float64)
    if not np.isfinite(a).all():
        if a.ndim == 1:
            raise ValueError(f"step: action must be finite, got {a.tolist()}")
        bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
        raise ValueError(f"step: actions[{bad}] must be finite, got {a[bad].tolist()}")
    return a
