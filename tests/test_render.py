"""Renderer: frame shape and dtype, colours where the state puts them, the human mode's missing extra."""

import copy
import math
import sys

import numpy as np
import pytest

from uncertnav_env import render
from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.render import Renderer


def colour_near(frame, renderer, xy, colour, radius=2):
    """Whether ``colour`` appears within ``radius`` pixels of world point ``xy``."""
    c, r = np.round(renderer.to_pixels(xy)).astype(int)
    patch = frame[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1]
    return bool(np.any(np.all(patch == np.array(colour, np.uint8), axis=-1)))


@pytest.fixture(scope="module")
def env():
    e = UncertNavEnv("teaching_room", render_mode="rgb_array")
    e.reset(seed=0, options={"start": (4.2, 2.2, 0.3), "goal": "window"})
    e.step(np.array([0.2, 0.0], np.float32))
    return e


def test_rgb_array_frame(env):
    frame = env.render()
    renderer = env._renderer
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[:2] == (renderer.background.height, renderer.background.width)
    np.testing.assert_array_equal(frame, env.render())  # rendering reads state only


def test_colours_where_the_state_puts_them(env):
    frame, renderer = env.render(), env._renderer
    world = env.world
    x, y, _ = env.physics.pose
    assert colour_near(frame, renderer, (x, y), render.ROBOT)
    assert colour_near(frame, renderer, env._goal, render.GOAL, radius=int(0.3 * renderer.scale) + 2)
    pane = next(s for s in world.solids if s.part == "pane")
    assert colour_near(frame, renderer, pane.polygon.mean(axis=0) + [0, 0.8], render.PART_COLOURS["pane"])
    top = next(s for s in world.solids if s.part == "top")
    assert colour_near(frame, renderer, top.polygon.mean(axis=0), render.PART_COLOURS["top"], radius=0)
    wall = next(s for s in world.solids if s.part == "wall")
    assert colour_near(frame, renderer, wall.polygon.mean(axis=0), render.PART_COLOURS["wall"], radius=0)
    leg = next(s for s in world.solids if s.part == "leg")
    assert colour_near(frame, renderer, leg.polygon.mean(axis=0), render.PART_COLOURS["leg"])
    # beam end points: x where the laser returned, y at the true distance (the glass for the beams crossing it)
    pose = env._last_pose
    angles = env.lidar.beam_angles + pose[2]
    laser, true = env._last["laser"], env._last_y
    k = int(np.argmin(np.abs(angles - math.radians(40))))  # oblique to the glass: x passes, y stops there
    assert true[k] < laser[k] - 1.0
    for ranges, colour in ((laser, render.LASER), (true, render.TRUE)):
        end = pose[:2] + ranges[k] * np.array([math.cos(angles[k]), math.sin(angles[k])])
        assert colour_near(frame, renderer, end, colour)
    legend = frame[:, renderer.map_size[0] :]
    for colour in (render.LASER, render.TRUE, render.HALLUCINATED, render.UNCERTAINTY, render.GOAL):
        assert np.any(np.all(legend == np.array(colour, np.uint8), axis=-1))


def test_hallucinated_and_uncertainty_are_drawn(env):
    renderer = Renderer(env.world, 0.18)
    pose = np.array([2.0, 6.0, 0.0])
    angles = env.lidar.beam_angles
    y_hat = np.full(len(angles), 2.0, np.float32)
    u_hat = np.full(len(angles), 0.5, np.float32)
    plain = renderer.frame(pose, (8.5, 6.5), angles)
    frame = renderer.frame(pose, (8.5, 6.5), angles, hallucinated=y_hat, uncertainty=u_hat)
    k = len(angles) // 2
    end = pose[:2] + 2.0 * np.array([math.cos(angles[k]), math.sin(angles[k])])
    band = pose[:2] + 2.4 * np.array([math.cos(angles[k]), math.sin(angles[k])])
    assert colour_near(frame, renderer, end, render.HALLUCINATED)
    assert colour_near(frame, renderer, band, render.UNCERTAINTY)
    assert not colour_near(plain, renderer, band, render.UNCERTAINTY)


def test_rendering_does_not_change_the_simulation(env):
    twin = copy.deepcopy(env)
    action = np.array([0.5, 0.3], np.float32)
    for _ in range(3):
        env.render()
        a, b = env.step(action), twin.step(action)
        np.testing.assert_array_equal(a[0]["laser"], b[0]["laser"])
        np.testing.assert_array_equal(a[4]["pose"], b[4]["pose"])


def test_render_without_mode_warns_and_returns_none():
    e = UncertNavEnv("teaching_room")
    e.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert e.render() is None


def test_human_mode_without_pygame_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # makes `import pygame` fail
    e = UncertNavEnv("teaching_room", render_mode="human")
    with pytest.raises(ImportError, match=r"uncertnav_env\[human\]"):
        e.reset(seed=0)


def test_human_mode_opens_a_window_and_shows_frames(monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # a real pygame display, without a screen
    env = UncertNavEnv("teaching_room", render_mode="human")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    surface = pygame.display.get_surface()
    frame = env.render_frame()
    assert surface is not None and surface.get_size() == (frame.shape[1], frame.shape[0])
    env.close()
    assert pygame.display.get_surface() is None
