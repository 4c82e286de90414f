"""Teaching mode: the real window under Xvfb driven by real X key and mouse events (xdotool), screenshots
checked pixel by pixel; the close button; every key documented and handled; the headless lesson and its video;
the RecordVideo-compatible wrapper; the notebook."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from uncertnav_env.cli.teach import parser
from uncertnav_env.render import palette
from uncertnav_env.render.renderer import Layers
from uncertnav_env.teaching import KEYS, MOUSE, TeachConfig, TeachSession
from uncertnav_env.teaching.keys import help_lines

ROOT = Path(__file__).resolve().parents[1]


# -- helpers ---------------------------------------------------------------------------------------------------


def start_xvfb() -> tuple[subprocess.Popen, str]:
    """A private Xvfb on a free display number; skips (saying why) where no X server can run."""
    missing = [tool for tool in ("Xvfb", "xdotool") if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"no {' and '.join(missing)} here (Debian: apt-get install xvfb xdotool; .ci/run does)")
    read, write = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "1400x1000x24", "-nolisten", "tcp"],
        pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    os.close(write)
    deadline, number = time.monotonic() + 10, b""
    os.set_blocking(read, False)
    while time.monotonic() < deadline and not number.endswith(b"\n"):
        try:
            number += os.read(read, 16)
        except BlockingIOError:
            time.sleep(0.05)
        if proc.poll() is not None:
            break
    os.close(read)
    if not number.strip().isdigit():
        proc.kill()
        pytest.skip("Xvfb did not start (no X server can run here)")
    return proc, f":{number.strip().decode()}"


class Typist:
    """Types into, clicks on and screenshots the teaching window on an X display with xdotool (real X input
    events through the XTEST extension), from a thread beside the window's loop."""

    def __init__(self, display: str, shots: Path, alive):
        self.env = {**os.environ, "DISPLAY": display}
        self.shots, self.count, self.alive = shots, 0, alive

    def xdotool(self, *args: str) -> None:
        subprocess.run(["xdotool", *args], env=self.env, check=True, timeout=10, capture_output=True)

    def key(self, *keys: str) -> None:
        self.xdotool("key", "--delay", "40", *keys)

    def click(self, x: int, y: int) -> None:
        self.xdotool("mousemove", str(x), str(y), "click", "1")
        self.xdotool("mousemove", "5", "60")  # out of the map view again

    def shot(self, timeout: float = 30.0) -> np.ndarray:
        """Press the screenshot key once and wait for the screenshot; its pixels."""
        self.count += 1
        self.key("c")
        return self._wait(self.shots / f"uncertnav-teach-{self.count:04d}.png", timeout)

    def first_shot(self, timeout: float = 30.0) -> np.ndarray:
        """Press the screenshot key until the window, opening, takes one; its pixels."""
        deadline = time.monotonic() + timeout
        while not list(self.shots.glob("uncertnav-teach-*.png")):
            assert self.alive(), "the window loop ended"
            assert time.monotonic() < deadline, "no screenshot: the window does not answer"
            self.key("c")
            time.sleep(0.3)
        time.sleep(0.4)  # presses still queued while it opened land now
        self.count = len(list(self.shots.glob("uncertnav-teach-*.png")))
        return self._wait(self.shots / f"uncertnav-teach-{self.count:04d}.png", 5)

    def _wait(self, path: Path, timeout: float) -> np.ndarray:
        deadline = time.monotonic() + timeout
        while not path.exists():
            assert self.alive(), "the window loop ended"
            assert time.monotonic() < deadline, f"no screenshot {path.name}: the window does not answer"
            time.sleep(0.03)
        return np.asarray(Image.open(path).convert("RGB"))


def colour_count(frame: np.ndarray, colour, box=None) -> int:
    if box is not None:
        (x0, y0), (x1, y1) = box
        frame = frame[int(min(y0, y1)) : int(max(y0, y1)), int(min(x0, x1)) : int(max(x0, x1))]
    return int(np.sum(np.all(frame == np.asarray(colour, np.uint8), axis=-1)))


def map_red(frame: np.ndarray, box) -> int:
    """Pixels of the map layer's red (blended over the floor) inside ``box``."""
    (x0, y0), (x1, y1) = box
    patch = frame[int(min(y0, y1)) : int(max(y0, y1)), int(min(x0, x1)) : int(max(x0, x1))].astype(int)
    return int(np.sum((patch[..., 0] > 200) & (patch[..., 1] < 150) & (patch[..., 2] < 150)))


def robot_centre(frame: np.ndarray, view) -> np.ndarray:
    left, top, w, h = view
    part = frame[top : top + h, left : left + w]
    ys, xs = np.nonzero(np.all(part == np.asarray(palette.ROBOT, np.uint8), axis=-1))
    assert len(xs) > 50, "no robot in the map view"
    return np.array([xs.mean() + left, ys.mean() + top])


@pytest.fixture(scope="module")
def session():
    """One session for the in-process tests (making one loads the networks); each test resets it."""
    return TeachSession(TeachConfig(width=800))


@pytest.fixture
def fresh(session):
    session.reset()
    session.layers, session.map_source, session.paused, session.show_help = (
        Layers(),
        "uncertainty",
        False,
        False,
    )
    session.caption, session.hints = "", True
    return session


# -- the real window -------------------------------------------------------------------------------------------


@pytest.mark.timeout(120)
def test_window_under_xvfb_keys_clicks_screenshots(fresh, tmp_path, monkeypatch):
    """The window on a real X server; keys and clicks are X input events; every check is on screenshots."""
    from uncertnav_env.teaching.app import App

    xvfb, display = start_xvfb()
    for name, value in (("DISPLAY", display), ("SDL_VIDEODRIVER", "x11"), ("SDL_VIDEO_WINDOW_POS", "0,0")):
        monkeypatch.setenv(name, value)
    session, world = fresh, fresh.world
    renderer, lay = session.renderer, session.layout
    left, top = lay.view[:2]

    def px(xy) -> tuple[int, int]:
        x, y = renderer.to_pixels(xy)
        return round(x + left), round(y + top)

    pane = [px((4.6, 0.6)), px((5.4, 3.0))]  # the glass in front of the start pose
    view = (slice(top, top + lay.view[3]), slice(left, left + lay.view[2]))
    app = App(session, fps=30, speed=4, screenshot_dir=tmp_path)
    failures: list[BaseException] = []
    typist = Typist(display, tmp_path, alive=lambda: app.running)

    def lesson_plan() -> None:  # the user at the keyboard
        typist.xdotool("mousemove", "5", "60")  # keyboard focus follows the pointer (no window manager)
        first = typist.first_shot()  # the window is up
        assert first.shape[:2] == (lay.height, lay.width)
        start = robot_centre(first, lay.view)
        np.testing.assert_allclose(start, px(world.start[:2]), atol=3)
        assert colour_count(first, palette.PART_COLOURS["pane"], pane) > 50

        typist.key("1")  # ground truth off: the glass is gone from the view
        assert colour_count(typist.shot(), palette.PART_COLOURS["pane"], pane) == 0
        # truth back on, laser x off (its red dots would look like the map's red), 0.3 m/s forward
        typist.key("1", "2", "w", "w", "w")
        time.sleep(1.0)
        typist.key("space")
        driven = typist.shot()
        moved = robot_centre(driven, lay.view)
        assert (moved[0] - start[0]) / renderer.scale > 0.2, "the robot did not drive forward"
        assert map_red(driven, pane) > 300, "the map did not turn red at the glass"
        typist.key("6")  # map layer off: the red was the map's
        assert map_red(typist.shot(), pane) < 30

        typist.key("p", "d")  # pause, then a turn command: nothing moves while paused
        a, b = typist.shot(), typist.shot()
        np.testing.assert_array_equal(a[view], b[view])
        typist.key("n")  # one step
        assert not np.array_equal(typist.shot()[view], b[view])

        typist.key("h")  # the help card darkens the top-left of the view
        card = (slice(top + 20, top + 300), slice(left + 20, left + 300))
        assert typist.shot()[card].mean() < 0.6 * b[card].mean()
        typist.key("h", "space", "p", "6")  # help off, stop, resume, map back on

        typist.click(*px((3.0, 2.8)))  # a goal in space the map knows is free: the robot drives the plan
        planned = typist.shot()
        assert colour_count(planned, palette.PLAN) > 100, "no plan drawn"
        assert colour_count(planned, palette.GOAL) > 20
        typist.key("Escape")

    def user() -> None:
        try:
            lesson_plan()
        except BaseException as exc:  # reported by the test, after the window closed
            failures.append(exc)
            app.running = False

    thread = threading.Thread(target=user, daemon=True)
    try:
        app.running = True  # (run() sets it too) the user starts typing while the window opens
        thread.start()
        assert app.run(max_seconds=90) == 0
        thread.join(timeout=20)
    finally:
        xvfb.kill()
        xvfb.wait()
    if failures:
        raise failures[0]
    assert not thread.is_alive(), "the window closed before the user was done"


@pytest.mark.timeout(60)
def test_close_button_quits_cleanly_and_saves_the_recording(fresh, tmp_path, monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from uncertnav_env.teaching.app import App

    app = App(fresh, fps=30, speed=5, record=tmp_path / "window.gif")
    opened = app.open

    def open_and_click_close():
        opened()
        pygame.time.set_timer(pygame.QUIT, 400, loops=1)  # what the close button sends, after a few frames

    app.open = open_and_click_close
    started = time.monotonic()
    assert app.run(max_seconds=20) == 0
    assert time.monotonic() - started < 10
    assert pygame.display.get_surface() is None
    assert (tmp_path / "window.gif").stat().st_size > 0


# -- keys ------------------------------------------------------------------------------------------------------


def test_every_key_is_documented_and_handled(fresh):
    text = parser().format_help()
    for key in KEYS:
        for name in key.names:
            label = name.upper() if len(name) == 1 and name.isalpha() else name
            assert label in text, f"--help does not name key {name!r}"
        assert key.help in text
    for button, what in MOUSE:
        assert button in text and what in text
    lines = help_lines()  # what the window's help card lists
    assert len(lines) == len(KEYS) + len(MOUSE)
    assert {k.help for k in KEYS} <= {h for _, h in lines}
    session = fresh
    for key in KEYS:
        if key.command not in ("quit", "screenshot"):  # the window's own
            session.handle(key.command)
    assert session.frame().shape == (session.layout.height, 800, 3)
    with pytest.raises(ValueError, match="unknown command"):
        session.handle("fly")


def test_click_plans_and_the_follower_drives_to_the_goal(fresh):
    session = fresh
    left, top = session.layout.view[:2]
    goal = np.array([1.5, 4.5])
    x, y = session.renderer.to_pixels(goal)
    session.click(round(x + left), round(y + top), 1)
    assert session.driving and session.plan is not None
    for _ in range(150):
        session.step()
        if session.reached:
            break
    assert math.dist(session.goal, goal) <= 1.0 / session.renderer.scale  # the clicked pixel's centre
    assert session.reached and math.dist(session.pose[:2], session.goal) <= session.base.goal_tolerance
    session.click(5, 5, 1)  # the HUD, not the map: nothing happens
    assert session.goal is not None
    session.click(round(x + left), round(y + top), 3)
    assert session.goal is None


# -- lesson and video ------------------------------------------------------------------------------------------


@pytest.mark.timeout(60)
def test_lesson_runs_headless_and_writes_its_video(fresh, tmp_path):
    import imageio.v2 as imageio

    from uncertnav_env.teaching.lesson import record_lesson

    out = tmp_path / "lesson.mp4"
    assert record_lesson(out, max_ticks=75, session=fresh) == 75  # the opening caption, then the first drive
    video = list(imageio.get_reader(out).iter_data())
    assert len(video) == 75 and video[0].shape[1] == 800
    caption = video[0][-40:, 10:700]
    assert (caption < 100).all(axis=-1).sum() > 100  # caption text
    assert np.abs(video[0].astype(int) - video[-1].astype(int)).mean() > 0.5  # the robot drove
    assert fresh.steps > 5 and fresh.caption


@pytest.mark.slow
def test_the_whole_lesson_reaches_the_goal_without_touching_anything(fresh):
    from uncertnav_env.teaching.lesson import GLASS, play

    session = fresh
    for _ in play(session, GLASS):
        pass
    assert session.reached and session.contact_steps == 0


def test_record_video_wrapper_is_record_video_compatible(tmp_path):
    import gymnasium as gym
    import imageio.v2 as imageio

    import uncertnav_env  # noqa: F401
    from uncertnav_env.render.video import RecordVideo

    env = RecordVideo(
        gym.make("UncertNavTeaching-v0", render_mode="rgb_array"), tmp_path, episode_trigger=lambda i: i == 0,
        video_length=4, name_prefix="teach", video_format="gif",
    )  # fmt: skip
    env.reset(seed=0)
    for _ in range(6):
        env.step(env.action_space.sample())
    env.close()
    assert env.videos == [tmp_path / "teach-episode-0.gif"]
    assert len(imageio.mimread(env.videos[0])) == 5  # like gymnasium's: stops once it holds video_length + 1
    with pytest.raises(ValueError, match="rgb_array"):
        RecordVideo(gym.make("UncertNavTeaching-v0"), tmp_path)
    wide = RecordVideo(
        gym.make("UncertNavTeaching-v0", render_mode="rgb_array"), tmp_path, episode_trigger=lambda i: True,
        video_length=2, name_prefix="wide", frame_width=1280, video_format="mp4",
    )  # fmt: skip
    wide.reset(seed=0)
    wide.step(wide.action_space.sample())
    wide.close()
    assert imageio.get_reader(wide.videos[0]).get_meta_data()["size"][0] == 1280


def test_mp4_of_odd_sized_frames(tmp_path):
    import imageio.v2 as imageio

    from uncertnav_env.render.video import VideoWriter, write_video

    frames = [np.full((51, 77, 3), 20 * i, np.uint8) for i in range(5)]
    assert write_video(tmp_path / "odd.mp4", frames, fps=5) == 5
    reader = imageio.get_reader(tmp_path / "odd.mp4")
    assert reader.get_meta_data()["size"] == (78, 52) and sum(1 for _ in reader) == 5
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        VideoWriter(tmp_path / "x.avi")


# -- notebook --------------------------------------------------------------------------------------------------


NOTEBOOK = ROOT / "docs" / "teaching.ipynb"


def test_notebook_is_stored_without_outputs():
    nb = json.loads(NOTEBOOK.read_text())
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None


@pytest.mark.timeout(120)
def test_notebook_runs(tmp_path, monkeypatch):
    """The notebook runs without an error and shows what its text promises, with the route cut to 40 steps."""
    import base64
    import io
    import re

    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    monkeypatch.setenv("UNCERTNAV_NOTEBOOK_STEPS", "40")  # a small budget: the route is cut short
    client = nbclient.NotebookClient(
        nb, timeout=90, kernel_name="python3", resources={"metadata": {"path": tmp_path}}
    )
    client.execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.execution_count is not None for c in code)
    outputs = [o for c in code for o in c.outputs]
    assert [o for o in outputs if o.output_type == "error" or o.get("name") == "stderr"] == []
    text = "".join(o.text for o in outputs if o.output_type == "stream")
    # 1. every beam meeting the glass head-on is seen, most of those meeting it at an angle are missed
    pattern = r"partition (head-on|at an angle)[^:]*: +(\d+), seen by the laser: +(\d+)"
    beams = {kind: (int(n), int(seen)) for kind, n, seen in re.findall(pattern, text)}
    (head_on, head_on_seen), (oblique, oblique_seen) = beams["head-on"], beams["at an angle"]
    assert head_on > 0 and head_on_seen == head_on and oblique > 0 and 2 * oblique_seen < oblique
    # 2., 3. on the beams the laser misses, H is far closer to the truth than the laser and U is larger
    pattern = r"(missed|seen) by the laser +: +(\d+) beams, \|x - y\| (\S+) m, \|y-hat - y\| (\S+) m, mean u-hat (\S+) m"
    rows = {kind: [float(v) for v in values] for kind, *values in re.findall(pattern, text)}
    (n_missed, x_error, h_error, u_missed), (n_seen, _, _, u_seen) = rows["missed"], rows["seen"]
    assert n_missed > 0 and n_seen > 0 and h_error < x_error / 2 and u_missed > u_seen
    # 4. the drive is cut to the budget, touches nothing, and both maps plan to the goal behind the glass
    assert "40 steps driven, 0 contact steps" in text
    assert re.search(r"plan on the uncertainty map: \d+ points\nplan on the SLAM map: \d+ points", text)
    # one figure from each plotting cell: the lidar view, two scan plots, the two maps, the teaching frame
    figures = [o.data for c in code for o in c.outputs if "image/png" in o.get("data", {})]
    assert len(figures) == len([c for c in code if "plt." in c.source])
    drawn = []  # axes, and the fraction of the PNG that is not white
    for data in figures:
        size = re.fullmatch(r"<Figure size (\d+)x(\d+) with (\d+) Axes>", data["text/plain"])
        width, height, axes = map(int, size.groups())
        png = Image.open(io.BytesIO(base64.b64decode(data["image/png"]))).convert("RGB")
        assert png.width > width / 2 and png.height > height / 2
        drawn.append((axes, float(np.mean(np.asarray(png).min(axis=-1) < 250))))
    assert [axes for axes, _ in drawn] == [1, 1, 1, 2, 1]
    lines, images = [drawn[i][1] for i in (1, 2)], [drawn[i][1] for i in (0, 3, 4)]
    assert min(lines) > 0.05 and min(images) > 0.5  # rendered images and maps fill their axes


def test_command_line_errors_name_the_option(capsys):
    from uncertnav_env.cli.teach import main

    for argv, message in (
        (["--headless"], "--headless plays a lesson"),
        (["--record", "out.avi"], ".gif or .mp4"),
        (["--lesson", "glass", "--world", "university_floor"], "plays in teaching_room"),
        (["--width", "640"], "--width must be >= 800"),
        (["--screenshot-dir", "no/such/folder"], "--screenshot-dir no/such/folder: no such folder"),
    ):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.timeout(60)
def test_headless_lesson_from_the_command_line(tmp_path, monkeypatch, capsys):
    from uncertnav_env.cli.teach import main
    from uncertnav_env.teaching import lesson

    full = lesson.record_lesson
    monkeypatch.setattr(lesson, "record_lesson", lambda *a, **k: full(*a, **k, max_ticks=12))  # a preview
    out = tmp_path / "lesson.gif"
    assert main(["--lesson", "glass", "--headless", "--record", str(out), "--width", "800"]) == 0
    assert out.stat().st_size > 0 and f"wrote {out}: 12 frames" in capsys.readouterr().out


def test_window_without_pygame_names_the_extra(fresh, monkeypatch):
    import sys

    from uncertnav_env.teaching.app import App

    monkeypatch.setitem(sys.modules, "pygame", None)  # makes `import pygame` fail
    with pytest.raises(ImportError, match=r"uncertnav_env\[teach\]"):
        App(fresh)


def test_screenshots_never_replace_a_file(tmp_path, monkeypatch):
    """A new session numbers its screenshots after what the folder holds; a taken name is skipped, not replaced."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    pygame = pytest.importorskip("pygame")
    from uncertnav_env.teaching.app import App

    app = App.__new__(App)  # the screenshot alone: no session, no window
    app.pg, app.screenshot_dir, app.shots = pygame, tmp_path, 0
    app.screen = pygame.Surface((8, 6))
    (tmp_path / "uncertnav-teach-0001.png").write_bytes(b"an earlier session's")
    (tmp_path / "uncertnav-teach-0003.png").write_bytes(b"someone's")
    made = [app.screenshot() for _ in range(3)]
    assert [p.name for p in made] == [f"uncertnav-teach-{n:04d}.png" for n in (2, 4, 5)]
    assert (tmp_path / "uncertnav-teach-0001.png").read_bytes() == b"an earlier session's"
    assert (tmp_path / "uncertnav-teach-0003.png").read_bytes() == b"someone's"
    assert all(Image.open(p).size == (8, 6) for p in made)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"uncertnav-teach-{n:04d}.png" for n in range(1, 6)]
