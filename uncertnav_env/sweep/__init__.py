"""Sweeps of the collision benchmark over worlds, weights, methods and pose noise, serially or on Ray
(``uncertnav-sweep``). Names load on first use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    core="Sweep SweepFileError load_sweep run_sweep Cell cell_hash SerialExecutor RayExecutor SweepResult pool_cells format_pooled",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
