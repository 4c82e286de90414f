"""A teaching session: the env with its network channels, the robot's own maps (the Algorithm-1 uncertainty map
of :class:`~uncertnav_env.envs.map_wrapper.UncertaintyMapWrapper` and a laser-only SLAM map), planning on them, a
pure-pursuit follower, and the picture of it all. No window here: :mod:`uncertnav_env.teaching.app` shows the
frames with pygame, :mod:`uncertnav_env.teaching.lesson` scripts a session, and tests drive it directly. With a
pretrained ``policy`` the policy drives instead, through seeded tasks of its own env
(:mod:`uncertnav_env.teaching.autopilot`).

Planning on the robot's maps follows the benchmark's costmap (:mod:`uncertnav_env.planning.costmap`): the SLAM
map is the trinary static layer, the uncertainty map (scale mode, occupied 0.75, free 0.02) the second layer,
combined by maximum and inflated; navfn-like planning on it. One difference: space the robot has not seen yet is
traversable at the highest cost (navfn ``allow_unknown``), so a goal in unexplored space can be reached.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from PIL import Image, ImageDraw
from scipy.special import expit

from uncertnav_env.envs.map_wrapper import UncertaintyMapWrapper
from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.laser_map import LaserOccupancyMap
from uncertnav_env.mapping.rosmap import RosMap
from uncertnav_env.planning.costmap import CostmapParams, build_costmap
from uncertnav_env.planning.follower import FollowerConfig, PathFollower
from uncertnav_env.planning.navfn import NavfnPlanner
from uncertnav_env.render.palette import PLAN
from uncertnav_env.render.renderer import FrameState, Layers, Renderer
from uncertnav_env.teaching import autopilot, panel
from uncertnav_env.teaching.keys import ANGULAR_STEP, LINEAR_STEP
from uncertnav_env.validate import is_int
from uncertnav_env.world.model import World

UNCERTAINTY_THRESHOLDS = (0.75, 0.02)
"""(occupied, free) of the uncertainty map's scale-mode encoding (the paper's, as in the benchmark)."""
TRAIL_LENGTH = 3000
"""Most robot positions kept for the drawn trail."""
SMALL_WORLD = 20.0
"""Longest side [m] of a world whose maps default to 0.05 m cells (0.1 m beyond)."""
LARGE_MAP = 250_000
"""Cells of a map beyond which replanning while driving defaults to every 2 s instead of 1 s."""
PLAN_MARGIN = 5.0
"""Margin [m] around the robot and the goal of the map window a plan is first searched in."""
MESSAGE_FRAMES = 90
"""Frames a status message stays in the caption bar."""


@dataclass(frozen=True)
class TeachConfig:
    """A teaching session's settings.

    Attributes:
        world: built-in world name or world-file path; None: ``teaching_room``, or with a policy the world it
            was trained in.
        uncertainty: estimator of y-hat and u-hat: ``"laplace"``, ``"gaussian"`` or ``"mc_dropout"`` (with a
            policy: its env's).
        width: window width [px] (map view + side panel), >= 800.
        map_resolution: cell size [m] of the robot's maps; default 0.05 for a world of at most
            :data:`SMALL_WORLD` [m] a side, else 0.1 (a whole floor stays fast to draw and to plan on).
        map_alpha: Algorithm 1's correlation factor alpha. The paper's 0.01 suits a mapping run of
            thousands of scans; a class watches a few hundred, so the default 0.02 lets a cell that several
            scans agree on reach "occupied" within seconds.
        replan_every: steps between replans while driving to a goal (the plan follows the growing map);
            default 10 (1 s), 20 on maps of more than :data:`LARGE_MAP` cells.
        seed: seed of the env's first reset (lidar noise, MC Dropout masks); with a policy, task i resets
            with ``seed + i``.
        costmap: footprint and inflation of the planner's costmap.
        follower: the pure-pursuit follower that drives planned paths.
    """

    world: str | os.PathLike[str] | None = "teaching_room"
    uncertainty: Literal["laplace", "gaussian", "mc_dropout"] = "laplace"
    width: int = 1280
    map_resolution: float | None = None
    map_alpha: float = 0.02
    replan_every: int | None = None
    seed: int = 0
    costmap: CostmapParams = field(default_factory=CostmapParams)
    follower: FollowerConfig = field(default_factory=lambda: FollowerConfig(max_linear_speed=0.4))

    def __post_init__(self) -> None:
        if not is_int(self.width) or self.width < 800:
            raise ValueError(f"TeachConfig.width must be an integer >= 800 [px], got {self.width!r}")
        if self.replan_every is not None and (not is_int(self.replan_every) or self.replan_every < 1):
            raise ValueError(f"TeachConfig.replan_every must be an integer >= 1, got {self.replan_every!r}")
        if self.map_resolution is not None and not (
            isinstance(self.map_resolution, int | float) and 0.01 <= self.map_resolution <= 0.5
        ):
            raise ValueError(
                f"TeachConfig.map_resolution must be in [0.01, 0.5] m, got {self.map_resolution!r}"
            )


def window_layout(world: World, robot_radius: float, width: int) -> tuple[Renderer, panel.Layout]:
    """The map view's renderer and the window layout of ``world`` in a window ``width`` [px] wide."""
    panel_w = round(panel.PANEL_WIDTH * width / 1280)
    renderer = Renderer(world, robot_radius, width=width - panel_w, legend=False)
    return renderer, panel.layout(renderer, width, panel_w)


class TeachSession:
    """One robot in one world, its maps and plans, and the window picture (see the module docstring); with
    ``policy`` (a :class:`~uncertnav_env.policies.store.PretrainedPolicy`) the policy drives."""

    def __init__(self, config: TeachConfig | None = None, policy=None):
        config = TeachConfig() if config is None else config
        self.config, self.policy = config, policy
        if policy is None:
            inner = UncertNavEnv(
                config.world or "teaching_room", uncertainty=config.uncertainty, collision="continue"
            )
        else:
            inner = autopilot.policy_env(policy, config.world)
        base = inner.unwrapped
        x0, y0, x1, y1 = base.world.bounds
        resolution = config.map_resolution or (0.05 if max(x1 - x0, y1 - y0) <= SMALL_WORLD else 0.1)
        # the wrapper's egocentric crop is not used here: make it one cell
        self.env = UncertaintyMapWrapper(
            inner, resolution=resolution, crop_size=1, crop_resolution=resolution, alpha=config.map_alpha
        )
        self.base = base
        self.world = base.world
        self.renderer, self.layout = window_layout(self.world, base.robot_config.radius, config.width)
        panel_w = self.layout.plot[2]
        self.text_size = 14 if config.width < 1600 else 18
        self.plot = panel.ScanPlot(
            (panel_w, panel.PLOT_HEIGHT), base.lidar.beam_angles, base.lidar_config.max_range
        )
        self._canvas = self._static_canvas()
        self._help = panel.help_overlay((self.layout.view[2], self.layout.view[3]), self.text_size)
        self.layers = Layers()
        self.map_source: Literal["uncertainty", "slam"] = "uncertainty"
        self.paused = False
        self.show_help = False
        self.caption = ""
        """Caption text (a lesson's); status messages show when it is empty."""
        self.hints = True
        """Whether the HUD shows how to set a goal (a lesson turns it off)."""
        self._seeded = False
        self.task = 0
        """With a policy: the task driven now (it resets with ``config.seed + task``)."""
        self.reset()
        rows, cols = self.env.grid.shape
        self.replan_every = config.replan_every or (10 if rows * cols <= LARGE_MAP else 20)
        """Steps between replans while driving to a goal."""

    # -- state -----------------------------------------------------------------------------------------------

    def reset(self, start: tuple[float, float, float] | None = None) -> None:
        """Robot to the world's start (or ``start``), maps cleared, goal and command dropped."""
        options = {} if start is None else {"start": start}
        seed = None if self._seeded else self.config.seed
        self._seeded = True
        if self.policy is not None:  # the task's own start
            seed, options = self.config.seed + self.task, {}
        self.obs, self.info = self.env.reset(seed=seed, options=options)
        self.policy_obs = self.obs
        """The env's observation as the policy sees it (``obs`` has the scan in metres for the picture)."""
        if self.policy is not None:
            self.obs = autopilot.display_obs(self.base, self.obs)
            if hasattr(self.policy, "reset"):  # a recurrent policy starts each task with a fresh memory
                self.policy.reset()
        self.slam = LaserOccupancyMap(self.env.grid)
        self._integrate_slam()
        self.trail = [self.pose[:2].copy()]
        self._resets = getattr(self, "_resets", -1) + 1
        self._picture: tuple[tuple, np.ndarray] | None = None
        self.steps = 0
        self.contact_steps = 0
        self.last_contact: tuple[str, str, int] | None = None
        """(material, part, step) of the latest contact."""
        self.command = (0.0, 0.0)
        """Teleop command (v [m/s], w [rad/s]) while no goal is being driven to."""
        self.last_command = (0.0, 0.0)
        """The command (v [m/s], w [rad/s]) of the latest step."""
        self.goal: np.ndarray | None = None
        self.plan: np.ndarray | None = None
        self.slam_plan: np.ndarray | None = None
        self.follower: PathFollower | None = None
        self.reached = False
        self._goal_index = -1
        self._message, self._message_frames = "", 0
        self.waypoint: np.ndarray | None = None
        """With a policy whose env has a ``waypoint`` channel: its point (x [m], y [m])."""
        self.outcome: str | None = None
        """With a policy: what ended the task (shown until the next one begins)."""
        self._hold = 0
        if self.policy is not None:
            self._follow_task()

    @property
    def pose(self) -> np.ndarray:
        """Robot ``(x [m], y [m], yaw [rad])``."""
        return np.asarray(self.info["pose"], np.float64)

    @property
    def driving(self) -> bool:
        """Whether the follower (or the policy) is driving to a goal."""
        return self.follower is not None or (self.policy is not None and self.outcome is None)

    def say(self, message: str) -> None:
        """Show a status message in the caption bar for a while."""
        self._message, self._message_frames = message, MESSAGE_FRAMES

    def _integrate_slam(self) -> None:
        lidar = self.base.lidar
        self.slam.integrate(self.pose, lidar.beam_angles, self.obs["laser"], lidar.config.max_range)

    # -- driving ---------------------------------------------------------------------------------------------

    def step(self, command: tuple[float, float] | None = None) -> None:
        """One env step with ``command`` (v [m/s], w [rad/s]); default the follower's or the teleop command;
        with a policy, the policy's action (``command`` ignored)."""
        if self.policy is not None:
            self._policy_step()
            return
        if command is None:
            command = self._drive_command()
        rob = self.base.robot_config
        action = np.array([command[0] / rob.max_linear_speed, command[1] / rob.max_angular_speed], np.float32)
        self.last_command = command
        self._advance(np.clip(action, -1.0, 1.0))
        if self.goal is not None and not self.reached:
            if math.dist(self.pose[:2], self.goal) <= self.base.goal_tolerance:
                self.reached, self.follower = True, None
                self.say("goal reached")
            elif self.driving and self.steps % self.replan_every == 0:
                self.replan()

    def _advance(self, action: np.ndarray) -> tuple[bool, bool]:
        """Step the env with ``action`` and keep the maps, the trail and the contacts; ``(ended, terminated)``:
        whether the episode ended (terminated or truncated), and whether it terminated."""
        self.obs, _, terminated, truncated, self.info = self.env.step(action)
        self.policy_obs = self.obs
        if self.policy is not None:
            self.obs = autopilot.display_obs(self.base, self.obs)
        self.steps += 1
        self._integrate_slam()
        self.trail.append(self.pose[:2].copy())
        if len(self.trail) > TRAIL_LENGTH:
            del self.trail[: len(self.trail) - TRAIL_LENGTH]
        if self.info["collision"]:
            self.contact_steps += 1
            self.last_contact = (self.info["collision_material"], self.info["collision_part"], self.steps)
        return bool(terminated or truncated), bool(terminated)

    def _policy_step(self) -> None:
        """One step of the policy's task; once it ended, :data:`~autopilot.HOLD_STEPS` steps of its outcome,
        then the next task."""
        if self.outcome is not None:
            self._hold -= 1
            if self._hold <= 0:
                self.next_task()
            return
        action = np.asarray(self.policy(autopilot.policy_input(self.policy, self.policy_obs)), np.float32)
        self.last_command = autopilot.command_of(self.base, action)
        ended, terminated = self._advance(action)
        self._follow_task()
        if ended:
            self.outcome, self._hold = autopilot.outcome(self.info, terminated), autopilot.HOLD_STEPS
            self.say(f"task {self.task}: {self.outcome}")

    def _follow_task(self) -> None:
        """The policy's goal, success and plan as the env has them now."""
        self.goal = np.asarray(self.info["goal_xy"], np.float64)
        self.reached = bool(self.info["is_success"])
        self.waypoint, self.plan = autopilot.plan_path(self.base, self.pose, self.goal)

    def next_task(self) -> None:
        """With a policy: the next task (maps cleared)."""
        self.task += 1
        self.reset()

    def _drive_command(self) -> tuple[float, float]:
        if self.follower is not None:
            return self.follower.command(self.pose)
        if self.goal is not None:
            return 0.0, 0.0
        return self.command

    def nudge(self, dv: float = 0.0, dw: float = 0.0) -> None:
        """Change the teleop command by ``dv`` [m/s] and ``dw`` [rad/s] (drops a goal being driven to)."""
        if self.goal is not None:
            self.clear_goal()
        rob = self.base.robot_config
        v = float(np.clip(round(self.command[0] + dv, 3), -rob.max_linear_speed, rob.max_linear_speed))
        w = float(np.clip(round(self.command[1] + dw, 3), -rob.max_angular_speed, rob.max_angular_speed))
        self.command = (v, w)

    def stop(self) -> None:
        self.clear_goal()
        self.command = (0.0, 0.0)

    def set_goal(self, xy) -> bool:
        """Plan to ``xy`` [m] on the robot's maps and drive there; False (and a message) when no plan exists."""
        self.goal = np.asarray(xy, np.float64).reshape(2).copy()
        self.reached = False
        self.command = (0.0, 0.0)
        return self.replan()

    def next_goal(self) -> bool:
        """Set the next named goal of the world."""
        self._goal_index = (self._goal_index + 1) % len(self.world.goals)
        goal = self.world.goals[self._goal_index]
        self.say(f"goal: {goal.name}")
        return self.set_goal(goal.xy)

    def clear_goal(self) -> None:
        self.goal, self.plan, self.slam_plan, self.follower, self.reached = None, None, None, None, False

    def plan_window(self, start: np.ndarray, goal: np.ndarray) -> tuple[slice, slice]:
        """The cells (rows, cols) within :data:`PLAN_MARGIN` of the box around ``start`` and ``goal`` [m]."""
        g = self.env.grid
        lo = g.world_to_cell(np.minimum(start, goal) - PLAN_MARGIN)
        hi = g.world_to_cell(np.maximum(start, goal) + PLAN_MARGIN) + 1
        (r0, c0), (r1, c1) = np.maximum(lo, 0), np.minimum(hi, g.shape)
        return slice(int(r0), int(r1)), slice(int(c0), int(c1))

    def costmaps(self, window: tuple[slice, slice] | None = None) -> tuple[GridSpec, np.ndarray, np.ndarray]:
        """(grid, costmap of the uncertainty map, costmap of the SLAM map) on the robot's maps as they are now,
        over the whole map or the cells of ``window`` (rows, cols)."""
        g = self.env.grid
        rows, cols = window if window is not None else (slice(0, g.shape[0]), slice(0, g.shape[1]))
        res = g.resolution
        grid = GridSpec(
            (g.origin[0] + cols.start * res, g.origin[1] + rows.start * res), res,
            (rows.stop - rows.start, cols.stop - cols.start),
        )  # fmt: skip
        slam_values = self.slam.trinary()[rows, cols]
        log_odds = self.env.uncertainty_map.log_odds[rows, cols]
        occ = np.where(log_odds == 0.0, np.nan, expit(log_odds))
        occupied, free = UNCERTAINTY_THRESHOLDS
        values = RosMap.from_occupancy(
            occ, grid, "scale", occupied_thresh=occupied, free_thresh=free
        ).ros_values()
        params = self.config.costmap
        return (
            grid,
            build_costmap(slam_values, [values], grid, params),
            build_costmap(slam_values, [], grid, params),
        )

    def replan(self, slam: bool | None = None) -> bool:
        """Plan from the robot to the goal on the uncertainty map (and on the SLAM map when ``slam``, default:
        when that layer is on); the follower drives the new plan. False when there is no plan.

        The plan is searched first on the cells near the robot and the goal (:meth:`plan_window`), then, if
        there is none, on the whole map: on a whole floor that keeps a replan fast."""
        if self.goal is None:
            return False
        start, goal = self.pose[:2], self.goal
        with_slam = slam if slam is not None else self.layers.slam_plan
        window = self.plan_window(start, goal)
        whole = window == (slice(0, self.env.grid.shape[0]), slice(0, self.env.grid.shape[1]))
        for cells in (window,) if whole else (window, None):
            grid, costs, slam_costs = self.costmaps(cells)
            self.plan = NavfnPlanner(costs, grid, allow_unknown=True).plan(start, goal)
            if with_slam:
                self.slam_plan = NavfnPlanner(slam_costs, grid, allow_unknown=True).plan(start, goal)
            if self.plan is not None:
                break
        if self.plan is None:
            self.follower = None
            self.say(
                "no plan: on the robot's map the goal (or the robot) is in or next to occupied (red) space; "
                "drive closer so that the robot sees it"
            )
            return False
        self.follower = PathFollower(self.plan, self.config.follower)
        return True

    def click(self, x: int, y: int, button: int) -> None:
        """A mouse click at window pixel ``(x, y)``: left (1) sets the goal there, right (3) cancels it."""
        left, top, w, h = self.layout.view
        if not (left <= x < left + w and top <= y < top + h):
            return
        if self.policy is not None:
            self.say(f"the policy {self.policy.name} chooses its goals: g for the next task")
            return
        if button == 1:
            xy = self.renderer.to_world((x - left, y - top))
            if self.set_goal(xy):
                self.say(f"goal ({xy[0]:.1f}, {xy[1]:.1f}) m: driving the plan")
        elif button == 3:
            self.clear_goal()
            self.say("goal cancelled")

    def handle(self, command: str) -> None:
        """Carry out a key command of :data:`uncertnav_env.teaching.keys.KEYS` (not the window's own:
        screenshot and quit). With a policy, ``next_goal`` starts the next task, ``reset`` this task again,
        and the teleop keys do nothing."""
        if self.policy is not None and command in (autopilot.TELEOP | {"next_goal", "reset"}):
            self._policy_command(command)
        elif command.startswith("layer:"):
            name = command.split(":", 1)[1]
            self.layers = self.layers.toggled(name)
            if (
                name == "slam_plan"
                and self.layers.slam_plan
                and self.goal is not None
                and self.policy is None
            ):
                self.replan(slam=True)
        elif command in ("forward", "backward"):
            self.nudge(dv=LINEAR_STEP if command == "forward" else -LINEAR_STEP)
        elif command in ("left", "right"):
            self.nudge(dw=ANGULAR_STEP if command == "left" else -ANGULAR_STEP)
        elif command == "stop":
            self.stop()
        elif command == "map_source":
            self.map_source = "slam" if self.map_source == "uncertainty" else "uncertainty"
            self.say(f"map layer: {self.map_label}")
        elif command == "next_goal":
            self.next_goal()
        elif command == "pause":
            self.paused = not self.paused
        elif command == "single_step":
            self.paused = True
            self.step()
        elif command == "reset":
            self.reset()
            self.say("reset: robot at the start, maps cleared")
        elif command == "help":
            self.show_help = not self.show_help
        else:
            raise ValueError(f"TeachSession.handle: unknown command {command!r}")

    def _policy_command(self, command: str) -> None:
        """A driving key while the policy drives (see :meth:`handle`)."""
        if command == "next_goal":
            self.next_task()
            self.say(f"task {self.task}")
        elif command == "reset":
            self.reset()
            self.say(f"task {self.task} again: robot at its start, maps cleared")
        else:
            self.say(f"the policy {self.policy.name} drives: g for the next task, r for this one again")

    # -- picture ---------------------------------------------------------------------------------------------

    @property
    def map_label(self) -> str:
        return (
            "uncertainty map (Algorithm 1)" if self.map_source == "uncertainty" else "SLAM map (laser only)"
        )

    def map_log_odds(self) -> np.ndarray:
        """Log-odds of occupied of the map the map layer shows (0 = unknown)."""
        return self.slam.log_odds if self.map_source == "slam" else self.env.uncertainty_map.log_odds

    def frame_state(self) -> FrameState:
        """What the map view shows now."""
        return FrameState.from_step(
            self.env, self.obs, self.info,
            goal_xy=self.goal,
            paths=(np.asarray(self.trail),),
            map_log_odds=self.map_log_odds() if self.layers.map else None,
            map_grid=self.env.grid,
            plan=self.plan,
            slam_plan=self.slam_plan,
        )  # fmt: skip

    def _static_canvas(self) -> Image.Image:
        lay = self.layout
        img = Image.new("RGB", (lay.width, lay.height), (255, 255, 255))
        d = ImageDraw.Draw(img)
        left = lay.plot[0]
        d.line((left, lay.view[1], left, lay.caption_top), fill=(180, 180, 180))
        Renderer.draw_legend(d, (left + 10, lay.legend_top + 6), self.renderer.text_size)
        return img

    def _picture_key(self) -> tuple:
        """What the picture depends on (the window draws anew only when it changed)."""
        goal = None if self.goal is None else tuple(self.goal.tolist())
        return (
            self._resets, self.steps, self.layers, self.map_source, self.paused, self.show_help, self.caption,
            self._message, goal, id(self.plan), id(self.slam_plan), self.command, self.reached, self.hints,
            self.task, self.outcome,
        )  # fmt: skip

    def frame(self, fps: float | None = None, redraw: bool = False) -> np.ndarray:
        """The whole window ``(H, W, 3)`` uint8: HUD, map view, scan plot and legend, caption, help. A frame
        of an unchanged state is the previous one (``fps``, shown in the HUD, is then not updated) unless
        ``redraw``."""
        key = self._picture_key()
        if not redraw and self._picture is not None and self._picture[0] == key:
            return self._picture[1]
        picture = self._draw(fps)
        self._picture = (self._picture_key(), picture)  # the key after drawing (a message may have expired)
        return picture

    def _draw(self, fps: float | None) -> np.ndarray:
        lay = self.layout
        canvas = self._canvas.copy()
        left, top, _, _ = lay.view
        canvas.paste(self.renderer.image(self.frame_state(), self.layers), (left, top))
        if self.waypoint is not None and self.layers.plan:  # the policy's waypoint on its plan
            px, py = self.renderer.to_pixels(self.waypoint) + (left, top)
            r = max(4, round(self.text_size / 3))
            ImageDraw.Draw(canvas).ellipse(
                (px - r, py - r, px + r, py + r), fill=PLAN, outline=(0, 0, 0), width=2
            )
        plot = self.plot.draw(
            self.obs["laser"], self.info["true_distance"], self.obs.get("hallucinated"),
            self.obs.get("uncertainty"), self.layers,
        )  # fmt: skip
        canvas.paste(plot, lay.plot[:2])
        canvas.paste(panel.text_bar((lay.width, panel.HUD_HEIGHT), self._hud(fps), self.text_size), (0, 0))
        text = self.caption or self._message
        if self._message_frames > 0:
            self._message_frames -= 1
            if self._message_frames == 0:
                self._message = ""
        bar = panel.caption_bar((lay.width, lay.height - lay.caption_top), text, self.text_size + 2)
        canvas.paste(bar, (0, lay.caption_top))
        if self.show_help:
            canvas.paste(self._help, (left + 10, top + 10), mask=self._help)
        return np.asarray(canvas)

    def _hud(self, fps: float | None) -> list[list[tuple[str, tuple[int, int, int]]]]:
        white, grey, red, green = panel.BAR_TEXT, (160, 160, 160), (255, 110, 110), (130, 230, 130)
        v, w = self.last_command if self.driving else self.command
        row1 = [(f"step {self.steps}  t {self.steps * self.base.dt:.1f} s   ", white)]
        if self.policy is not None:
            row1.insert(0, (f"policy {self.policy.name}, task {self.task}   ", green))
        row1.append((f"v {v:+.2f} m/s  w {w:+.2f} rad/s   ", white))
        if self.last_contact is not None:
            material, part, step = self.last_contact
            now = step == self.steps
            row1.append(
                (f"{'COLLISION' if now else 'last contact'}: {material} {part}", red if now else grey)
            )
            row1.append((f" ({self.contact_steps} contact steps)   ", grey))
        else:
            row1.append(("no collision   ", grey))
        if self.goal is not None:
            d = math.dist(self.pose[:2], self.goal)
            row1.append((f"goal {d:.2f} m   ", white))
            state = (
                self.outcome
                if self.outcome is not None
                else "SUCCESS"
                if self.reached
                else "driving"
                if self.driving
                else "planned"
                if self.plan is not None
                else "no plan"
            )
            bad = state == "no plan" or state.startswith("COLLISION")
            row1.append((state, green if self.reached else red if bad else white))
        elif self.hints:
            row1.append(("goal: click the map or press G", grey))
        row2: list[tuple[str, tuple[int, int, int]]] = []
        for i, (name, label) in enumerate(
            (("ground_truth", "truth"), ("laser", "x"), ("true_distance", "y"), ("hallucinated", "y-hat"),
             ("band", "u-hat"), ("map", "map"), ("plan", "plan"), ("slam_plan", "SLAM plan"))
        ):  # fmt: skip
            row2.append((f"{i + 1} {label}  ", panel.ON if getattr(self.layers, name) else panel.OFF))
        row2.append((f"| map: {self.map_label}  ", white))
        if self.paused:
            row2.append(("PAUSED (p: resume, n: step)  ", (255, 210, 90)))
        row2.append(("| h: help  ", grey))
        if fps is not None:
            row2.append((f"{fps:.0f} fps", grey))
        return [row1, row2]
