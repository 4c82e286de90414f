"""Learned distance and uncertainty estimators (paper sections III-A/B, IV-A/B).

``load_estimator(name)`` returns an :class:`Estimator` for ``"hallucination"`` (H), ``"gaussian"`` /
``"laplace"`` (H + U), ``"mc_dropout"`` (H_D, 50 passes), or ``"hallucination+"``, ``"gaussian+"``,
``"laplace+"`` (the same on H+, beyond the paper) with the shipped weights; ``predict(x)`` maps laser
ranges [m] to ``(y_hat, u_hat)`` [m], on onnxruntime where it is installed (``backend=``, :data:`BACKENDS`).
Networks: :mod:`.networks`; their ONNX graphs: :mod:`.onnx_backend`; error distributions: :mod:`.distributions`;
the names: :mod:`.registry`. The torch-backed names load on first access, so importing the registry (as the env
does) does not import torch.
"""

from uncertnav_env.lazy import homes_of, lazy_getattr
from uncertnav_env.models.registry import ESTIMATOR_NAMES, ESTIMATORS, UNCERTAINTY_ESTIMATORS

_HOMES = homes_of(
    distributions="DISTRIBUTIONS ErrorDistribution get_distribution register_distribution",
    estimators="BACKENDS WEIGHTS_DIR Estimator HallucinationEstimator MCDropoutEstimator UncertaintyEstimator WeightsFileError "
    "load_estimator load_estimator_file weights_path",
    networks="HallucinationNet HallucinationPlusNet UncertaintyNet inference_network",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = ["ESTIMATORS", "ESTIMATOR_NAMES", "UNCERTAINTY_ESTIMATORS", *_HOMES]
