"""Learned distance and uncertainty estimators (paper sections III-A/B, IV-A/B).

``load_estimator(name)`` returns an :class:`Estimator` for ``"hallucination"`` (H), ``"gaussian"`` /
``"laplace"`` (H + U) or ``"mc_dropout"`` (H_D, 50 passes) with the shipped weights; ``predict(x)`` maps laser
ranges [m] to ``(y_hat, u_hat)`` [m]. Networks: :mod:`.networks`; error distributions: :mod:`.distributions`.
"""

from uncertnav_env.models.distributions import (
    DISTRIBUTIONS,
    ErrorDistribution,
    get_distribution,
    register_distribution,
)
from uncertnav_env.models.estimators import (
    ESTIMATOR_NAMES,
    WEIGHTS_DIR,
    Estimator,
    HallucinationEstimator,
    MCDropoutEstimator,
    UncertaintyEstimator,
    WeightsFileError,
    load_estimator,
    load_estimator_file,
    weights_path,
)
from uncertnav_env.models.networks import HallucinationNet, UncertaintyNet, inference_network

__all__ = [
    "DISTRIBUTIONS",
    "ESTIMATOR_NAMES",
    "WEIGHTS_DIR",
    "ErrorDistribution",
    "Estimator",
    "HallucinationEstimator",
    "HallucinationNet",
    "MCDropoutEstimator",
    "UncertaintyEstimator",
    "UncertaintyNet",
    "WeightsFileError",
    "inference_network",
    "get_distribution",
    "load_estimator",
    "load_estimator_file",
    "register_distribution",
    "weights_path",
]
