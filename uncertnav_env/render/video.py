"""Video files from frames, and a ``RecordVideo``-compatible wrapper that needs no moviepy.

GIF files are written through Pillow, MP4 files (H.264, yuv420p: plays in browsers and slide decks) through
the ffmpeg binary that the ``imageio-ffmpeg`` wheel ships. Both come with the ``video`` extra::

    pip install "uncertnav_env[video]"

:class:`RecordVideo` takes the arguments of :class:`gymnasium.wrappers.RecordVideo` (same triggers, same file
names ``{name_prefix}-episode-{i}.mp4`` / ``-step-{i}``) plus ``video_format`` (``"mp4"`` or ``"gif"``), and
works on any env whose ``render()`` returns ``(H, W, 3)`` uint8 frames::

    import gymnasium as gym
    from uncertnav_env.render.video import RecordVideo

    env = RecordVideo(gym.make("UncertNavTeaching-v0", render_mode="rgb_array"), "videos",
                      episode_trigger=lambda i: i == 0, video_format="gif")
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from uncertnav_env.atomic import publish, temp_path

VIDEO_FORMATS = ("mp4", "gif")


def import_imageio():
    """``imageio.v2``, or an ImportError that names the extra to install."""
    try:
        import imageio.v2 as imageio
    except ImportError as exc:
        raise ImportError(
            'video files need imageio: install it with `pip install "uncertnav_env[video]"`'
        ) from exc
    return imageio


def video_format(path: str | os.PathLike[str]) -> str:
    """``"mp4"`` or ``"gif"`` from a file name, else ValueError."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in VIDEO_FORMATS:
        raise ValueError(
            f"video file {os.fspath(path)!r} must end in .mp4 or .gif, got {suffix or 'no suffix'!r}"
        )
    return suffix


class VideoWriter:
    """Streams ``(H, W, 3)`` uint8 frames of one size into ``path`` (.mp4 or .gif) at ``fps`` frames/s.

    The video is written under a temporary name beside ``path`` (:func:`uncertnav_env.atomic.temp_path`) and
    renamed to ``path`` by :meth:`close`, so a killed recording never leaves a partial or empty file under the
    final name; without frames nothing is written. MP4 frames are padded by one pixel row/column where a side
    is odd (H.264 in yuv420p needs even sides). Use as a context manager (an error discards the video), or
    call :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float = 10.0):
        self.path = Path(path)
        self.format = video_format(self.path)
        if not fps > 0:
            raise ValueError(f"VideoWriter: fps must be > 0, got {fps!r}")
        self.fps = float(fps)
        imageio = import_imageio()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = temp_path(self.path, self.path.suffix)  # the writers pick the format by the suffix
        try:
            if self.format == "gif":
                self._writer = imageio.get_writer(self._tmp, mode="I", duration=1000.0 / self.fps, loop=0)
            else:
                self._writer = imageio.get_writer(
                    self._tmp, fps=self.fps, codec="libx264", pixelformat="yuv420p", macro_block_size=1,
                    ffmpeg_log_level="error", quality=7, output_params=["-preset", "veryfast"],
                )  # fmt: skip
        except BaseException:
            self._tmp.unlink(missing_ok=True)
            raise
        self.frames = 0
        """Frames written so far."""
        self._shape: tuple[int, ...] | None = None

    def append(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"VideoWriter: frames must be (H, W, 3) uint8, got {frame.dtype} {frame.shape}")
        if self._shape is None:
            self._shape = frame.shape
        elif frame.shape != self._shape:
            raise ValueError(f"VideoWriter: frame of shape {frame.shape} after frames of {self._shape}")
        if self.format == "mp4" and (frame.shape[0] % 2 or frame.shape[1] % 2):
            frame = np.pad(frame, ((0, frame.shape[0] % 2), (0, frame.shape[1] % 2), (0, 0)), mode="edge")
        self._writer.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        """Finish the video and rename it to :attr:`path` (nothing is written without frames)."""
        self._finish(keep=True)

    def discard(self) -> None:
        """Stop writing and remove the unfinished video; :attr:`path` stays as it was."""
        self._finish(keep=False)

    def _finish(self, keep: bool) -> None:
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
            if keep and self.frames:
                publish(self._tmp, self.path)
        finally:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()


def write_video(path: str | os.PathLike[str], frames: Iterable[np.ndarray], fps: float = 10.0) -> int:
    """Write ``frames`` to ``path`` (.mp4 or .gif); returns the number of frames."""
    with VideoWriter(path, fps) as writer:
        for frame in frames:
            writer.append(frame)
        return writer.frames


class RecordVideo(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Records videos of episodes from ``env.render()``, like :class:`gymnasium.wrappers.RecordVideo`, but
    through imageio (GIF or MP4) instead of moviepy.

    Args:
        env: an env made with ``render_mode="rgb_array"``.
        video_folder: folder of the videos (created).
        episode_trigger: ``f(episode_id) -> bool``: start recording at this episode. Default (neither trigger
            given): Gymnasium's ``capped_cubic_video_schedule`` (episodes 0, 1, 8, 27, ..., then every 1000).
        step_trigger: ``f(step_id) -> bool``: start recording at this step (counted over all episodes).
        video_length: frames per video; 0 records whole episodes (the video ends at the next reset).
        name_prefix: file name prefix.
        fps: frames per second of the video (default the env's ``metadata["render_fps"]``, else 30).
        disable_logger: accepted for compatibility (imageio prints nothing).
        video_format: ``"mp4"`` or ``"gif"``.
        frame_width: width [px] of the video frames, e.g. 1280 or 1920 for a projector. An UncertNav env's
            frames are drawn at that width (:class:`~uncertnav_env.render.renderer.Renderer` with ``width``, from the
            observation and info of each step); any other env's frames are scaled. Default: ``render()``'s.
        layers: for UncertNav envs with ``frame_width``, what to draw (:class:`~uncertnav_env.render.renderer.Layers`).
    """

    def __init__(
        self,
        env: gym.Env,
        video_folder: str | os.PathLike[str],
        episode_trigger: Callable[[int], bool] | None = None,
        step_trigger: Callable[[int], bool] | None = None,
        video_length: int = 0,
        name_prefix: str = "rl-video",
        fps: int | None = None,
        disable_logger: bool = True,
        video_format: str = "mp4",
        frame_width: int | None = None,
        layers=None,
    ):
        gym.utils.RecordConstructorArgs.__init__(
            self, video_folder=video_folder, episode_trigger=episode_trigger, step_trigger=step_trigger,
            video_length=video_length, name_prefix=name_prefix, fps=fps, disable_logger=disable_logger,
            video_format=video_format, frame_width=frame_width, layers=layers,
        )  # fmt: skip
        gym.Wrapper.__init__(self, env)
        if env.render_mode in (None, "human", "ansi"):
            raise ValueError(
                f"RecordVideo: render mode {env.render_mode!r} gives no frames; make the env with "
                'render_mode="rgb_array"'
            )
        if video_format not in VIDEO_FORMATS:
            raise ValueError(f"RecordVideo: video_format must be 'mp4' or 'gif', got {video_format!r}")
        if not (isinstance(video_length, int) and video_length >= 0):
            raise ValueError(f"RecordVideo: video_length must be an integer >= 0, got {video_length!r}")
        import_imageio()  # fail now, not at the end of the first episode
        if episode_trigger is None and step_trigger is None:
            from gymnasium.utils.save_video import capped_cubic_video_schedule

            episode_trigger = capped_cubic_video_schedule
        self.episode_trigger, self.step_trigger = episode_trigger, step_trigger
        self.disable_logger = disable_logger
        self.video_folder = os.path.abspath(video_folder)
        os.makedirs(self.video_folder, exist_ok=True)
        self.frames_per_sec: int = fps if fps is not None else self.metadata.get("render_fps", 30)
        self.name_prefix = name_prefix
        self.video_format = video_format
        self.video_length: float = video_length if video_length != 0 else float("inf")
        self.recording = False
        self.recorded_frames: list[np.ndarray] = []
        self.videos: list[Path] = []
        """Paths of the videos written so far."""
        self._video_name: str | None = None
        self.step_id = -1
        self.episode_id = -1
        if frame_width is not None and not (isinstance(frame_width, int) and frame_width >= 330):
            raise ValueError(f"RecordVideo: frame_width must be an integer >= 330 [px], got {frame_width!r}")
        self.frame_width, self.layers = frame_width, layers
        self._renderer = None
        self._last: tuple[dict, dict] | None = None

    def _render(self):
        base = self.env.unwrapped
        if self.frame_width is None:
            return self.env.render()
        if self._last is not None and hasattr(base, "lidar") and hasattr(base, "world"):
            from uncertnav_env.render.renderer import FrameState, Renderer

            if self._renderer is None or self._renderer_world is not base.world:
                self._renderer = Renderer(base.world, base.robot_config.radius, width=self.frame_width)
                self._renderer_world = base.world
            obs, info = self._last
            return self._renderer.frame(FrameState.from_step(self.env, obs, info), self.layers)
        frame = self.env.render()
        if isinstance(frame, np.ndarray) and frame.shape[1] != self.frame_width:
            from PIL import Image

            h = round(frame.shape[0] * self.frame_width / frame.shape[1])
            frame = np.asarray(Image.fromarray(frame).resize((self.frame_width, h), Image.BILINEAR))
        return frame

    def _capture_frame(self) -> None:
        frame = self._render()
        if isinstance(frame, list):
            frame = frame[-1] if frame else None
        if isinstance(frame, np.ndarray):
            self.recorded_frames.append(frame)
        else:
            self.stop_recording()
            gym.logger.warn(
                f"RecordVideo: recording stopped: render() returned {type(frame).__name__}, not a frame"
            )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self.episode_id += 1
        if self.recording and self.video_length == float("inf"):
            self.stop_recording()
        triggered = bool(self.episode_trigger and self.episode_trigger(self.episode_id))
        self._record(obs, info, f"{self.name_prefix}-episode-{self.episode_id}" if triggered else None)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.step_id += 1
        triggered = bool(self.step_trigger and self.step_trigger(self.step_id))
        self._record(obs, info, f"{self.name_prefix}-step-{self.step_id}" if triggered else None)
        return obs, reward, terminated, truncated, info

    def _record(self, obs: Any, info: dict, start: str | None) -> None:
        """After a reset or step: keep ``(obs, info)`` for the next frame, start the recording ``start`` (a
        video name; None: none starts), then capture a frame while recording, stopping past ``video_length``."""
        self._last = (obs, info)
        if start is not None:
            self.start_recording(start)
        if self.recording:
            self._capture_frame()
            if len(self.recorded_frames) > self.video_length:
                self.stop_recording()

    def start_recording(self, video_name: str) -> None:
        """Start a new recording (stopping and saving the current one first)."""
        if self.recording:
            self.stop_recording()
        self.recording = True
        self._video_name = video_name

    def stop_recording(self) -> None:
        """Stop the current recording and write its video (none when it has no frames)."""
        if self.recorded_frames:
            path = Path(self.video_folder) / f"{self._video_name}.{self.video_format}"
            write_video(path, self.recorded_frames, self.frames_per_sec)
            self.videos.append(path)
        else:
            gym.logger.warn("RecordVideo: no frames recorded, no video written")
        self.recorded_frames = []
        self.recording = False
        self._video_name = None

    def close(self) -> None:
        super().close()
        if self.recording:
            self.stop_recording()
