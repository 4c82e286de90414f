"""Benchmark: frame rate of the teaching window, and the time to produce the lesson video.

Targets: >= 30 frames/s with every layer on in ``teaching_room``, >= 15 frames/s in ``university_floor`` with
the Laplace network, and the glass lesson's video in <= 60 s.

Each frame of the measured loop is what the window does when the simulation runs at full speed: one
simulation step (env step with network H and U, Algorithm 1 and the SLAM map integrating the scan, the
follower's command, a replan every ``replan_every`` steps on both maps), the whole window picture
(:meth:`TeachSession.frame`: map view with every layer, scan plot, HUD, caption), and its blit to a pygame
surface (SDL's dummy video driver: no screen needed). The robot drives a seeded goal sequence (the world's
goals in turn). ``frame_only`` leaves the simulation step out (the window's frames between two simulation
steps, at the default 30 frames/s and 10 steps/s, drawn anew here; the window itself reuses the picture of an
unchanged state). The lesson case writes ``--lesson-out`` (MP4, 1280 px).

    python benchmarks/teach_fps.py [--frames 300] [--out benchmarks/results/teach_fps.json] [--no-lesson]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.render.renderer import LAYER_NAMES, Layers
from uncertnav_env.render.window import to_surface
from uncertnav_env.teaching import TeachConfig, TeachSession

TARGETS = {"teaching_room": 30.0, "university_floor": 15.0}
"""Frames/s to reach with every layer on."""
LESSON_TARGET_S = 60.0
ALL_LAYERS = Layers(**dict.fromkeys(LAYER_NAMES, True))


def window_loop(world: str, frames: int, width: int, seed: int) -> dict:
    """Frames/s of step + frame + blit, every layer on, driving to the world's goals in turn."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import pygame

    session = TeachSession(TeachConfig(world=world, uncertainty="laplace", width=width, seed=seed))
    session.layers = ALL_LAYERS
    pygame.display.init()
    screen = pygame.display.set_mode((session.layout.width, session.layout.height))
    session.next_goal()
    goals = 1

    def one(step: bool) -> None:
        nonlocal goals
        if step:
            session.step()
            if session.reached or not session.driving:
                session.next_goal()
                goals += 1
        screen.blit(to_surface(pygame, session.frame(30.0, redraw=True)), (0, 0))
        pygame.display.flip()

    for _ in range(10):  # warm-up: numba and torch first calls
        one(True)
    times = []
    for _ in range(frames):
        t = time.perf_counter()
        one(True)
        times.append(time.perf_counter() - t)
    t = time.perf_counter()
    for _ in range(frames // 3):
        one(False)
    frame_only = (time.perf_counter() - t) / (frames // 3)
    pygame.display.quit()
    ms = np.array(times) * 1e3
    fps = 1e3 / ms.mean()
    return {
        "world": world,
        "window_px": [session.layout.width, session.layout.height],
        "map_cells": list(session.env.grid.shape),
        "map_resolution_m": session.env.grid.resolution,
        "replan_every_steps": session.replan_every,
        "frames": frames,
        "goals_set": goals,
        "fps": round(float(fps), 1),
        "ms_per_frame": {"mean": round(float(ms.mean()), 2), "p50": round(float(np.median(ms)), 2),
                         "p95": round(float(np.percentile(ms, 95)), 2), "max": round(float(ms.max()), 2)},
        "frame_only_fps": round(1.0 / frame_only, 1),
        "target_fps": TARGETS.get(world),
        "meets_target": bool(fps >= TARGETS.get(world, 0.0)),
    }  # fmt: skip


def lesson(out: Path, seed: int) -> dict:
    from uncertnav_env.teaching.lesson import record_lesson

    t = time.perf_counter()
    frames = record_lesson(out, width=1280, seed=seed)
    seconds = time.perf_counter() - t
    return {
        "video": str(out),
        "frames": frames,
        "video_seconds": frames / 10.0,
        "bytes": out.stat().st_size,
        "seconds_to_produce": round(seconds, 1),
        "target_s": LESSON_TARGET_S,
        "meets_target": bool(seconds <= LESSON_TARGET_S),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--worlds", nargs="+", default=list(TARGETS))
    p.add_argument("--no-lesson", action="store_true")
    p.add_argument("--lesson-out", type=Path, default=None, help="lesson video (default: a temporary file)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    with locked_out(p, args.out):
        result = {
            "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                        "load_average_at_start": [round(v, 2) for v in os.getloadavg()]},
            "window": [window_loop(w, args.frames, args.width, args.seed) for w in args.worlds],
        }  # fmt: skip
        if not args.no_lesson:
            with tempfile.TemporaryDirectory() as tmp:
                out = args.lesson_out or Path(tmp) / "lesson.mp4"
                result["lesson"] = lesson(out, args.seed)
        result["machine"]["load_average_at_end"] = [round(v, 2) for v in os.getloadavg()]
        text = json.dumps(result, indent=2)
        print(text)
        if args.out is not None:
            atomic_write_text(args.out, text + "\n")
        return 0


if __name__ == "__main__":
    sys.exit(main())
