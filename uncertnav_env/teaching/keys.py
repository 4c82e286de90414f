"""Every key and mouse button of the teaching window, in one table: the window's help overlay, ``--help`` and
the event handler all read it."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Key:
    """One binding: pygame key names (``pygame.key.name``), what it does, and the command it sends."""

    names: tuple[str, ...]
    help: str
    command: str


LINEAR_STEP = 0.1
"""Speed change [m/s] per press of a forward/backward key."""
ANGULAR_STEP = 0.4
"""Turn-rate change [rad/s] per press of a left/right key."""

KEYS: tuple[Key, ...] = (
    Key(("w", "up"), f"drive faster forward (+{LINEAR_STEP} m/s per press)", "forward"),
    Key(("s", "down"), f"drive slower / backward (-{LINEAR_STEP} m/s)", "backward"),
    Key(("a", "left"), f"turn more to the left (+{ANGULAR_STEP} rad/s)", "left"),
    Key(("d", "right"), f"turn more to the right (-{ANGULAR_STEP} rad/s)", "right"),
    Key(("space",), "stop (and cancel the goal)", "stop"),
    Key(("1",), "layer: ground truth (the solids the lidar misses too)", "layer:ground_truth"),
    Key(("2",), "layer: lidar beams and laser returns x", "layer:laser"),
    Key(("3",), "layer: true distance y", "layer:true_distance"),
    Key(("4",), "layer: hallucinated y-hat (network H)", "layer:hallucinated"),
    Key(("5",), "layer: y-hat +- u-hat band (network U)", "layer:band"),
    Key(("6",), "layer: the map built from the robot's own scans", "layer:map"),
    Key(("7",), "layer: the path planned on the uncertainty map", "layer:plan"),
    Key(("8",), "layer: the path planned on the SLAM map", "layer:slam_plan"),
    Key(("m",), "map layer shows: uncertainty map (Algorithm 1) / SLAM map", "map_source"),
    Key(("g",), "goal: the next named goal (the planner drives; --policy: the next task)", "next_goal"),
    Key(("p",), "pause / resume", "pause"),
    Key(("n",), "single step (pauses)", "single_step"),
    Key(("c",), "screenshot (PNG in the screenshot folder)", "screenshot"),
    Key(("r",), "reset: robot back to the start, maps cleared (--policy: this task again)", "reset"),
    Key(("h",), "help on / off", "help"),
    Key(("escape", "q"), "quit (the window's close button too)", "quit"),
)
"""The keyboard bindings."""

MOUSE: tuple[tuple[str, str], ...] = (
    ("left click", "set the goal there: the planner plans on the robot's map and drives"),
    ("right click", "cancel the goal"),
)
"""The mouse bindings."""

COMMAND_OF: dict[str, str] = {name: key.command for key in KEYS for name in key.names}
"""pygame key name -> command."""


def key_label(key: Key) -> str:
    """``"w / up"``-style label of a binding."""
    return " / ".join(n.upper() if len(n) == 1 and n.isalpha() else n for n in key.names)


def help_lines() -> list[tuple[str, str]]:
    """(keys, what they do) for every binding, keyboard then mouse."""
    return [(key_label(k), k.help) for k in KEYS] + list(MOUSE)


def help_text() -> str:
    """The bindings as plain text (the ``--help`` epilog)."""
    lines = help_lines()
    width = max(len(k) for k, _ in lines)
    return "keys in the window:\n" + "\n".join(f"  {k.ljust(width)}  {h}" for k, h in lines)
