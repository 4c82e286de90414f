"""Learned distance and uncertainty estimators (paper sections III-A/B, IV-A/B).

``load_estimator(name)`` returns an :class:`Estimator` for ``"hallucination"`` (H), ``"gaussian"`` /
``"laplace"`` (H + U), ``"mc_dropout"`` (H_D, 50 passes), or ``"hallucination+"``, ``"gaussian+"``,
``"laplace+"`` (the same on H+, beyond the paper) with the shipped weights; ``predict(x)`` maps laser
ranges [m] to ``(y_hat, u_hat)`` [m]. Networks: :mod:`.networks`; error distributions: :mod:`.distributions`;
the names: :mod:`.registry`. The torch-backed names load on first access, so importing the registry (as the env
does) does not import torch.
"""

from importlib import import_module

from uncertnav_env.models.registry import ESTIMATOR_NAMES, ESTIMATORS, UNCERTAINTY_ESTIMATORS

_LAZY = {
    "DISTRIBUTIONS": "distributions",
    "ErrorDistribution": "distributions",
    "get_distribution": "distributions",
    "register_distribution": "distributions",
    "WEIGHTS_DIR": "estimators",
    "Estimator": "estimators",
    "HallucinationEstimator": "estimators",
    "MCDropoutEstimator": "estimators",
    "UncertaintyEstimator": "estimators",
    "WeightsFileError": "estimators",
    "load_estimator": "estimators",
    "load_estimator_file": "estimators",
    "weights_path": "estimators",
    "HallucinationNet": "networks",
    "HallucinationPlusNet": "networks",
    "UncertaintyNet": "networks",
    "inference_network": "networks",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(f"uncertnav_env.models.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ESTIMATORS", "ESTIMATOR_NAMES", "UNCERTAINTY_ESTIMATORS", *_LAZY]
