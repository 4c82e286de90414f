"""Sweeps of the collision benchmark over worlds, weights, methods and pose noise, serially or on Ray
(``uncertnav-sweep``): the sweep file and its cells (``spec``), running one cell (``worker``), serial and Ray
executors (``executors``), running a sweep (``run``), the pooled table (``pool``). Names load on first use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    spec="Sweep SweepFileError load_sweep generate_worlds Cell cell_hash",
    worker="outcome",
    executors="SerialExecutor RayExecutor ray_available",
    run="run_sweep SweepResult",
    pool="pool_cells format_pooled",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
