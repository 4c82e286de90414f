"""Training the distance and uncertainty networks: the data collector's recordings (:mod:`.collect`), its
teleop-like driver (:mod:`.driver`) and the fit (:mod:`.fit`) that makes the shipped weights. Names load on first
use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    collect="ScanDataset collect_datasets load_dataset save_dataset DatasetError",
    driver="DriveConfig",
    fit="TrainConfig train_model MODEL_NAMES",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
