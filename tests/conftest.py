"""Session settings: under pytest-xdist (``-n N``) each worker process gets its share of the cores for torch's
and OpenMP's thread pools, so that N workers do not run N times as many spinning threads as there are cores
(the subprocesses a test starts inherit it). A single-process run keeps the libraries' defaults."""

from __future__ import annotations

import os


def pytest_configure(config):
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if workers:  # set before any test module imports torch: it reads these once, at import
        share = str(max(1, (os.cpu_count() or 1) // int(workers)))
        for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(name, share)
