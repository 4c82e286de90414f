"""The repository passes ``ruff check`` and ``ruff format --check``, and the package keeps its layers
(``lint-imports``: no import from a lower layer to a higher one, no import circle; docs/architecture.md). Both tools
are pinned in .ci/constraints.txt and configured in pyproject.toml."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("command", [["check", "--no-cache"], ["format", "--check", "--no-cache"]])
def test_ruff(command):
    result = subprocess.run(
        [sys.executable, "-m", "ruff", *command, "."],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, f"ruff {' '.join(command)}:\n{result.stdout}{result.stderr}"


def test_layers_and_no_import_circles():
    lint = Path(sys.executable).with_name("lint-imports")
    result = subprocess.run(
        [str(lint), "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300, check=False
    )
    assert result.returncode == 0, f"lint-imports:\n{result.stdout}{result.stderr}"
    assert (
        "Contracts: 2 kept, 0 broken." in result.stdout
    )  # both contracts ran (a renamed one would be missed)
