"""Packaging: the wheel carries the package, its weights and the built-in worlds (``worlds/`` as the data
package ``uncertnav_env.worlds``), and works from a fresh virtual environment.

The wheel test builds the wheel, installs it with its pinned dependencies into a new venv (about 50 s, most
of it torch) and runs the env and a 5-trip benchmark from it (numba compiles its kernels afresh there): about
2 minutes of CPU time, 3.5-4 minutes on a busy 2-core machine. It is marked ``slow``:
the default run skips it and ``.ci/run`` runs it as its own step after the test suite (``-m slow``)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_pyproject_lists_every_package():
    """``packages`` is listed in pyproject.toml (the worlds package lives outside ``uncertnav_env/``), so a
    new subpackage must be added there; this test says which one is missing."""
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "uncertnav_env").rglob("__init__.py")
        if "__pycache__" not in init.parts
    }
    assert set(setuptools["packages"]) == on_disk | {"uncertnav_env.worlds"}
    assert setuptools["package-dir"] == {"uncertnav_env.worlds": "worlds"}


def _run(cmd: list[str], cwd: Path, timeout: float) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, check=False)
    assert result.returncode == 0, (
        f"{' '.join(map(str, cmd))} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    )
    return result


SMOKE = """
import gymnasium as gym, uncertnav_env, sys
assert uncertnav_env.__file__.startswith(sys.prefix), uncertnav_env.__file__
env = gym.make("UncertNav-v0")
obs, info = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
print("world", env.unwrapped.world.name, env.unwrapped.world.source)
from uncertnav_env import policies
assert str(policies.SHIPPED_POLICIES_DIR).startswith(sys.prefix), policies.SHIPPED_POLICIES_DIR
print("policies", sorted(policies.available(policies.SHIPPED_POLICIES_DIR)))
"""


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_built_wheel_runs_from_a_fresh_venv(tmp_path):
    src = tmp_path / "src"  # a clean copy: the build writes build/ and *.egg-info beside the sources
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build")
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for name in ("uncertnav_env", "worlds"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    dist = tmp_path / "dist"
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "-w",
            str(dist),
            str(src),
        ],
        tmp_path,
        120,
    )
    (wheel,) = dist.glob("uncertnav_env-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
    assert {f"uncertnav_env/worlds/{p.name}" for p in (ROOT / "worlds").glob("*.yaml")} <= names
    assert "uncertnav_env/models/weights/laplace.pt" in names
    # the policies' README and every file of every shipped policy (hidden names: a lock, a packaging under way)
    shipped = ROOT / "uncertnav_env" / "policies" / "data"
    policy_files = {p.relative_to(shipped) for p in shipped.glob("*/*") if not p.parent.name.startswith(".")}
    assert {f"uncertnav_env/policies/data/{p}" for p in [*policy_files, "README.md"]} <= names
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py, bin_dir = env_dir / "bin" / "python", env_dir / "bin"
    _run(
        [str(py), "-m", "pip", "install", "-q", "-c", str(ROOT / ".ci" / "constraints.txt"), str(wheel)],
        tmp_path,
        300,
    )
    work = tmp_path / "work"  # run outside the repository, so nothing is imported from the source tree
    work.mkdir()
    smoke = _run([str(py), "-c", SMOKE], work, 120)
    assert "world university_floor" in smoke.stdout and str(env_dir) in smoke.stdout
    assert f"policies {sorted({p.parts[0] for p in policy_files})}" in smoke.stdout
    out = tmp_path / "results"
    _run([str(bin_dir / "uncertnav-benchmark"), "--trips", "5", "--out", str(out)], work, 300)
    results = json.loads((out / "results.json").read_text())
    assert results["meta"]["world"] == "university_floor"
    assert (out / "maps" / "slam.yaml").is_file()
