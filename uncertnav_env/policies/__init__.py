"""Pretrained policies: trained baselines to load, compare against and watch drive.

* :func:`load` (``load("room-laplace+")``): a :class:`~uncertnav_env.policies.store.PretrainedPolicy`, a
  :class:`~uncertnav_env.rl.checkpoints.TrainedPolicy` that knows its env id and options (``.env_id``,
  ``.env_kwargs``), every file checked against its manifest's sha256 first;
* :func:`available`: ``{name: one-line description}`` of the policies found;
* :func:`package_run`: a training run packaged as a policy folder (``uncertnav-rl package``).

Where policies are found: :mod:`~uncertnav_env.policies.store`; what a policy folder holds:
:mod:`~uncertnav_env.policies.manifest`. Names load on first use.
"""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    store="load available find search_path PretrainedPolicy POLICIES_ENV SHIPPED_POLICIES_DIR",
    manifest="PolicyError",
    package="package_run",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
