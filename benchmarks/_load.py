"""A second CPU-bound process beside a measurement: users train next to other work, so every speed figure is
measured idle AND under this load (``--load``). The load is one busy Python loop in a child process, started
before the measurement and killed after it, whatever happens."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections.abc import Iterator

BUSY_LOOP = "while True: pass"


@contextlib.contextmanager
def cpu_load(processes: int = 1) -> Iterator[None]:
    """Run ``processes`` busy-looping child processes for the duration of the ``with`` block (0: none)."""
    children = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(processes)]
    try:
        if children:
            time.sleep(0.5)  # let the scheduler see them running
        yield
    finally:
        for child in children:
            child.kill()
            child.wait()


def load_conditions(value: str) -> list[int]:
    """The ``--load`` option: ``0`` (idle), ``1`` (beside one busy process) or ``both`` (idle, then loaded)."""
    choices = {"0": [0], "1": [1], "both": [0, 1]}
    if value not in choices:
        raise ValueError(f"--load must be 0, 1 or both, got {value!r}")
    return choices[value]
