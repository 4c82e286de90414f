"""The scripted lesson ``glass``: a fixed, seeded route in ``teaching_room`` that stops, with captions, at the
moments worth explaining.

1. The lidar sees the glass pane where a beam meets it head-on, and misses it at an angle (so a head-on test
   is misleading).
2. Network H fills the pane in; network U is wide where H guesses.
3. The robot drives along the pane and the uncertainty map (Algorithm 1) turns red where the glass is.
4. A goal behind the glass: the plan on the SLAM map runs through the pane, the plan on the uncertainty map goes
   around it, and the robot drives the latter to the goal.

The teacher's route between stops is driven on the ground-truth planner (the teacher knows the room); the last
trip is planned on the robot's own uncertainty map. A lesson is a generator of ticks (:func:`play`): each tick is
one simulation step or one frame of a held caption, so the window plays it in real time and
:func:`record_lesson` writes it to a video as fast as the machine draws.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from uncertnav_env.planning.expert import ground_truth_planner
from uncertnav_env.planning.follower import FollowerConfig, PathFollower
from uncertnav_env.render.renderer import Layers
from uncertnav_env.teaching.session import TeachConfig, TeachSession

WORLD = "teaching_room"
"""The world the lesson is written for."""
FPS = 10.0
"""Ticks per second of the lesson (one simulation step of 0.1 s each)."""
TEACHER = FollowerConfig(max_linear_speed=0.45)
"""How the teacher drives between stops."""
MAX_LEG_STEPS = 400
"""Most steps of one leg of the route (a leg that cannot finish ends the lesson with an error)."""

SCAN = Layers(ground_truth=True, laser=True, true_distance=True, hallucinated=False, band=False, map=False,
              plan=False, slam_plan=False)  # fmt: skip
"""Layers of the first stops: the room, the beams, x and y."""
NETWORK_H = replace(SCAN, hallucinated=True)
NETWORK_U = replace(NETWORK_H, band=True)
MAPPING = replace(NETWORK_H, laser=False, true_distance=False, map=True)
PLANS = Layers(ground_truth=True, laser=False, true_distance=False, hallucinated=False, band=False, map=True,
               plan=True, slam_plan=True)  # fmt: skip


@dataclass(frozen=True)
class Drive:
    """Drive (teacher's route) to ``to`` [m] with ``caption`` showing."""

    to: tuple[float, float]
    caption: str = ""
    layers: Layers | None = None


@dataclass(frozen=True)
class Turn:
    """Turn in place to heading ``yaw_deg`` [deg]."""

    yaw_deg: float
    caption: str = ""
    layers: Layers | None = None


@dataclass(frozen=True)
class Say:
    """Hold still for ``seconds`` [s] with ``caption``; ``map_source`` switches the map layer."""

    caption: str
    seconds: float = 6.0
    layers: Layers | None = None
    map_source: str | None = None


@dataclass(frozen=True)
class Compare:
    """Plan from the robot to ``goal`` [m] on both maps and show both plans for ``seconds`` [s]."""

    goal: tuple[float, float]
    caption: str
    seconds: float = 7.0
    layers: Layers | None = PLANS


@dataclass(frozen=True)
class Follow:
    """Drive the plan on the uncertainty map (replanning as the map grows) until the goal is reached."""

    caption: str
    layers: Layers | None = None


Beat = Drive | Turn | Say | Compare | Follow

GLASS: tuple[Beat, ...] = (
    Say(
        "This robot's lidar scans one plane, 30 cm above the floor. In the middle of the room stands a glass "
        "partition (blue), on the left a table (hatched): the lidar passes under its top and sees only its "
        "legs.",
        6.0,
        SCAN,
    ),
    Drive(
        (3.3, 1.0),
        "Driving up to the glass. Red dots: where the laser beams return (x). Green dots: the "
        "true distance to the first obstacle (y).",
    ),
    Turn(0.0),
    Say(
        "Head-on, the pane reflects the beams straight back: where a beam meets the glass within about 10 "
        "degrees of its normal (the strip straight ahead of the robot) the lidar does see it. A test that "
        "drives straight at a window sees it, and shows the opposite of the truth.",
        7.0,
    ),
    Say(
        "At an angle the glass is invisible: those beams pass through, their laser returns (red) lie on the "
        "far wall, while the true distance (green) stops at the pane. Only the metal mullions answer. The scan "
        "plot on the right shades every beam the lidar misses.",
        7.0,
    ),
    Turn(40.0),
    Say(
        "Network H estimates the true distance from the whole scan: where the laser went through, its guesses "
        "y-hat (purple) come back to about where the pane is. Not exactly: H guesses from the shape of the "
        "room.",
        7.0,
        NETWORK_H,
    ),
    Say(
        "Network U says how far to trust H: the band y-hat +- u-hat (lilac, here and in the plot) is wide "
        "where H guesses, through the glass and under the table, and narrow where the laser sees a wall.",
        7.0,
        NETWORK_U,
    ),
    Drive(
        (3.8, 3.0),
        "Algorithm 1 adds every scan to the uncertainty map: free space (green) up to y-hat, "
        "occupied space (red) around it, as wide as u-hat.",
        MAPPING,
    ),
    Turn(60.0),
    Drive(
        (3.9, 5.8),
        "Driving along the pane: the map turns red where the glass is, although the laser passes through it.",
    ),
    Turn(0.0, "Looking past the end of the partition."),
    Drive((3.4, 2.6), "Back in front of the glass."),
    Turn(40.0),
    Say(
        "The map is red where the glass is (and in the shadow behind it, which the robot has not seen yet).",
        6.0,
    ),
    Say(
        "The SLAM map from the laser alone (the baseline): the glass is free space, because almost every beam "
        "went through it.",
        6.0,
        replace(SCAN, map=True, laser=False, true_distance=False),
        "slam",
    ),
    Compare(
        (8.5, 6.5),
        "A goal behind the glass. On the SLAM map the plan (grey, dashed) runs straight "
        "through the pane: the robot would hit it. On the uncertainty map the plan (orange) "
        "goes around the partition.",
        8.0,
    ),
    Follow(
        "The robot drives the plan on its uncertainty map (replanned every second as the map grows).",
        replace(PLANS, slam_plan=False, hallucinated=True),
    ),
    Say("", 5.0),  # the closing caption is written from what happened (see play)
)
"""The glass lesson."""


def _heading_error(target: float, yaw: float) -> float:
    return (target - yaw + math.pi) % (2.0 * math.pi) - math.pi


def _show(session: TeachSession, beat: Beat) -> None:
    if beat.layers is not None:
        session.layers = beat.layers
    if getattr(beat, "map_source", None):
        session.map_source = beat.map_source
    elif beat.layers is not None:
        session.map_source = "uncertainty"
    if beat.caption:
        session.caption = beat.caption


def play(session: TeachSession, script: tuple[Beat, ...] = GLASS, fps: float = FPS) -> Iterator[bool]:
    """Play ``script`` on ``session``: yields once per tick, True when the picture changed (a step or a new
    caption), False for a held frame. ``fps`` [ticks/s] sets how many ticks a held caption lasts."""
    base = session.base
    teacher = ground_truth_planner(base.world, base.robot_config.radius, base.robot_config.height)
    session.reset()  # a lesson starts at the world's start, with empty maps
    session.hints = False
    for beat in script:
        _show(session, beat)
        yield True
        if isinstance(beat, Drive):
            path = teacher.plan(session.pose[:2], np.asarray(beat.to))
            if path is None:
                raise RuntimeError(f"lesson: no route from {session.pose[:2].round(2).tolist()} to {beat.to}")
            follower = PathFollower(path, TEACHER)
            for _ in range(MAX_LEG_STEPS):
                if follower.done(session.pose):
                    break
                session.step(follower.command(session.pose))
                yield True
        elif isinstance(beat, Turn):
            target = math.radians(beat.yaw_deg)
            for _ in range(MAX_LEG_STEPS):
                err = _heading_error(target, float(session.pose[2]))
                if abs(err) < math.radians(2.0):
                    break
                session.step((0.0, float(np.clip(3.0 * err, -1.5, 1.5))))
                yield True
        elif isinstance(beat, Compare):
            session.goal = np.asarray(beat.goal, np.float64)
            session.replan(slam=True)
            session.follower = None  # show, do not drive yet
            yield True
            for _ in range(round(beat.seconds * fps)):
                yield False
        elif isinstance(beat, Follow):
            if not session.replan():
                raise RuntimeError("lesson: no plan to the goal on the uncertainty map")
            for _ in range(MAX_LEG_STEPS):
                if session.reached:
                    break
                session.step()
                yield True
        else:
            if not beat.caption:
                session.caption = _closing(session)
                yield True
            for _ in range(round(beat.seconds * fps)):
                yield False
    session.caption = ""


def _closing(session: TeachSession) -> str:
    if session.reached and session.contact_steps == 0:
        return (f"Goal reached after {session.steps * session.base.dt:.0f} s without touching the glass: the "
                "uncertainty map kept the planner away from what the lidar cannot see.")  # fmt: skip
    contact = session.last_contact
    touched = f" and touched {contact[0]} {contact[1]}" if contact else ""
    return f"The robot {'reached' if session.reached else 'did not reach'} the goal{touched}."


def record_lesson(
    path: str | os.PathLike[str],
    uncertainty: str = "laplace",
    width: int = 1280,
    seed: int = 0,
    max_ticks: int | None = None,
    script: tuple[Beat, ...] = GLASS,
    session: TeachSession | None = None,
) -> int:
    """Play the lesson without a window into a video (``.mp4`` or ``.gif``, :data:`FPS` frames/s); returns the
    number of frames. ``max_ticks`` stops early (a short preview); ``session`` reuses a session of
    :data:`WORLD` (else one is made from ``uncertainty``, ``width`` and ``seed``)."""
    from uncertnav_env.render.video import VideoWriter

    if session is None:
        session = TeachSession(TeachConfig(world=WORLD, uncertainty=uncertainty, width=width, seed=seed))
    elif session.world.name != WORLD:
        raise ValueError(
            f"record_lesson: the lesson plays in {WORLD}, the session is in {session.world.name}"
        )
    frame = None
    with VideoWriter(path, FPS) as writer:
        for tick, changed in enumerate(play(session, script)):
            if max_ticks is not None and tick >= max_ticks:
                break
            if changed or frame is None:
                frame = session.frame()
            writer.append(frame)
        return writer.frames
