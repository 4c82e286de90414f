"""Renderer: frame shape and dtype, colours where the state puts them, layers, the map layer, wide frames, the
human mode's window and missing extra."""

import copy
import math
import sys

import numpy as np
import pytest

from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.render import palette
from uncertnav_env.render.renderer import FrameState, Layers, Renderer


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
    assert colour_near(frame, renderer, (x, y), palette.ROBOT)
    assert colour_near(frame, renderer, env._goal, palette.GOAL, radius=int(0.3 * renderer.scale) + 2)
    pane = next(s for s in world.solids if s.part == "pane")
    assert colour_near(frame, renderer, pane.polygon.mean(axis=0) + [0, 1.2], palette.PART_COLOURS["pane"])
    top = next(s for s in world.solids if s.part == "top")
    assert colour_near(frame, renderer, top.polygon.mean(axis=0), palette.PART_COLOURS["top"], radius=3)
    assert colour_near(frame, renderer, top.polygon.mean(axis=0), palette.TOP_EDGE, radius=6)  # hatched
    wall = next(s for s in world.solids if s.part == "wall")
    assert colour_near(frame, renderer, wall.polygon.mean(axis=0), palette.PART_COLOURS["wall"], radius=0)
    leg = next(s for s in world.solids if s.part == "leg")
    assert colour_near(frame, renderer, leg.polygon.mean(axis=0), palette.PART_COLOURS["leg"])
    # beam end points: x where the laser returned, y at the true distance (the glass for the beams crossing it)
    pose = env._last_pose
    angles = env.lidar.beam_angles + pose[2]
    laser, true = env._last["laser"], env._last_y
    k = int(np.argmin(np.abs(angles - math.radians(40))))  # oblique to the glass: x passes, y stops there
    assert true[k] < laser[k] - 1.0
    for ranges, colour in ((laser, palette.LASER), (true, palette.TRUE)):
        end = pose[:2] + ranges[k] * np.array([math.cos(angles[k]), math.sin(angles[k])])
        assert colour_near(frame, renderer, end, colour)
    legend = frame[:, renderer.map_size[0] :]
    for colour in (palette.LASER, palette.TRUE, palette.HALLUCINATED, palette.UNCERTAINTY, palette.GOAL):
        assert np.any(np.all(legend == np.array(colour, np.uint8), axis=-1))


def test_hallucinated_and_uncertainty_are_drawn(env):
    renderer = Renderer(env.world, 0.18)
    pose = np.array([2.0, 6.0, 0.0])
    angles = env.lidar.beam_angles
    y_hat = np.full(len(angles), 2.0, np.float32)
    u_hat = np.full(len(angles), 0.5, np.float32)
    plain = renderer.frame(FrameState(pose, angles, goal_xy=(8.5, 6.5)))
    frame = renderer.frame(
        FrameState(pose, angles, goal_xy=(8.5, 6.5), hallucinated=y_hat, uncertainty=u_hat)
    )
    k = len(angles) // 2
    end = pose[:2] + 2.0 * np.array([math.cos(angles[k]), math.sin(angles[k])])
    band = pose[:2] + 2.4 * np.array([math.cos(angles[k]), math.sin(angles[k])])
    assert colour_near(frame, renderer, end, palette.HALLUCINATED)
    band_px = np.round(renderer.to_pixels(band)).astype(int)
    c, r = band_px
    assert not np.array_equal(frame[r, c], plain[r, c])  # the half-transparent band tints the floor
    assert frame[r, c, 2] > frame[r, c, 1]  # lilac: more blue than green
    bare = renderer.frame(FrameState(pose, angles, hallucinated=y_hat, uncertainty=u_hat), Layers(band=False))
    np.testing.assert_array_equal(bare[r, c], plain[r, c])


def test_bands_do_not_hide_the_glass(env):
    """A band across the pane leaves the pane's colour on top."""
    renderer = Renderer(env.world, 0.18)
    pane = next(s for s in env.world.solids if s.part == "pane")
    centre = pane.polygon.mean(axis=0)
    pose = np.array([centre[0] - 2.0, centre[1], 0.0])
    angles = env.lidar.beam_angles
    y_hat = np.full(len(angles), 2.0, np.float32)  # every band straddles the pane head-on
    frame = renderer.frame(FrameState(pose, angles, hallucinated=y_hat, uncertainty=np.ones_like(y_hat)))
    assert colour_near(frame, renderer, centre, palette.PART_COLOURS["pane"], radius=1)


def test_layers_toggle_what_is_drawn(env):
    renderer = env._renderer or Renderer(env.world, 0.18)
    state = FrameState.from_step(env, env._last, {"pose": env._last_pose, "true_distance": env._last_y,
                                                  "goal_xy": env._goal})  # fmt: skip
    full = renderer.frame(state)
    top = next(s for s in env.world.solids if s.part == "top")
    no_truth = renderer.frame(state, Layers(ground_truth=False))
    assert colour_near(full, renderer, top.polygon.mean(axis=0), palette.PART_COLOURS["top"], radius=3)
    assert not colour_near(
        no_truth, renderer, top.polygon.mean(axis=0), palette.PART_COLOURS["top"], radius=3
    )
    no_laser = renderer.frame(state, Layers(laser=False))
    assert np.sum(np.all(full == palette.LASER, axis=-1)) > np.sum(np.all(no_laser == palette.LASER, axis=-1))
    with pytest.raises(ValueError, match="unknown layer"):
        Layers().toggled("lasers")


def test_map_layer_is_red_where_occupied_and_green_where_free(env):
    renderer = Renderer(env.world, 0.18)
    grid = GridSpec.around(env.world.bounds, resolution=0.1)
    occupancy = np.full(grid.shape, 0.5)
    occupied, free = grid.world_to_cell(np.array([6.0, 2.0])), grid.world_to_cell(np.array([7.0, 2.0]))
    occupancy[occupied[0] - 2 : occupied[0] + 3, occupied[1] - 2 : occupied[1] + 3] = 0.95
    occupancy[free[0] - 2 : free[0] + 3, free[1] - 2 : free[1] + 3] = 0.02
    pose = np.array([2.0, 2.0, 0.0])
    frame = renderer.frame(FrameState(pose, env.lidar.beam_angles, occupancy=occupancy, map_grid=grid))
    red = frame[tuple(np.round(renderer.to_pixels((6.0, 2.0))).astype(int)[::-1])].astype(int)
    green = frame[tuple(np.round(renderer.to_pixels((7.0, 2.0))).astype(int)[::-1])].astype(int)
    unknown = frame[tuple(np.round(renderer.to_pixels((8.0, 2.0))).astype(int)[::-1])]
    assert red[0] > 200 and red[1] < 100 and red[2] < 100
    assert green[1] > green[0] + 30 and green[1] > green[2] + 30
    np.testing.assert_array_equal(unknown, palette.FLOOR)
    logodds = np.log(occupancy / (1 - occupancy))
    same = renderer.frame(FrameState(pose, env.lidar.beam_angles, map_log_odds=logodds, map_grid=grid))
    assert np.abs(same.astype(int) - frame.astype(int)).max() <= 3  # log-odds and P agree
    off = renderer.frame(FrameState(pose, env.lidar.beam_angles, occupancy=occupancy, map_grid=grid),
                         Layers(map=False))  # fmt: skip
    np.testing.assert_array_equal(off[tuple(np.round(renderer.to_pixels((6.0, 2.0))).astype(int)[::-1])],
                                  palette.FLOOR)  # fmt: skip


def test_frame_for_a_projector_is_at_least_1280_wide(env):
    renderer = Renderer(env.world, 0.18, width=1920)
    frame = renderer.frame(FrameState(np.array([2.0, 2.0, 0.0]), env.lidar.beam_angles))
    assert frame.shape[1] == 1920 and renderer.text_size > 12
    back = renderer.to_world(renderer.to_pixels(np.array([[3.0, 4.0], [9.5, 0.5]])))
    np.testing.assert_allclose(back, [[3.0, 4.0], [9.5, 0.5]])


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


def test_human_window_close_button_closes_it(monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = UncertNavEnv("teaching_room", render_mode="human")
    env.reset(seed=0)
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    env.step(env.action_space.sample())  # the window reads the close event and closes
    assert pygame.display.get_surface() is None
    env.step(env.action_space.sample())  # the env goes on without a window
    env.close()
