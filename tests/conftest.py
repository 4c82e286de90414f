"""Session settings: under pytest-xdist (``-n N``) each worker process gets its share of the cores for torch's
and OpenMP's thread pools, so that N workers do not run N times as many spinning threads as there are cores
(the subprocesses a test starts inherit it). A single-process run keeps the libraries' defaults."""

from __future__ import annotations

import os

import pytest


def pytest_configure(config):
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if workers:  # set before any test module imports torch: it reads these once, at import
        share = str(max(1, (os.cpu_count() or 1) // int(workers)))
        for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(name, share)


@pytest.fixture(scope="session")
def ray_local():
    """One local Ray (2 CPUs, no dashboard) shared by every Ray test of this test process, started on first use
    and shut down at the end of the session; the Ray tests live in two files (test_sweep_ray.py, test_scaleout.py),
    so at most two workers start one. Skips where Ray is not installed (CI installs it: the ``test`` extra)."""
    ray = pytest.importorskip("ray", reason='Ray is not installed (pip install -e ".[test]")')
    address = os.environ.pop("RAY_ADDRESS", None)  # a local Ray of its own, not the cluster RAY_ADDRESS names
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()
        if address is not None:
            os.environ["RAY_ADDRESS"] = address


HEAVY_FIRST = (
    "test_rllib.py",
    "test_scaleout.py",
    "test_teach.py",
    "test_collision.py",
    "test_vector.py",
    "test_envs.py",
    "test_sweep.py",
    "test_sweep_ray.py",
    "test_worldgen.py",
    "test_rl.py",
    "test_models.py",
    "test_lidar.py",
    "test_training.py",
)
"""The files that take longest (3-15 s each, ``pytest --durations=0``), slowest first. With ``--dist loadfile
--no-loadscope-reorder`` the workers take whole files in collection order, so a big file left to the end would
leave one worker idle while the other finishes it."""


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: file order kept otherwise
