"""The estimators by name: the one table that the env's channels, the map wrappers, training and the command
lines read (importing it loads no torch).

==================  ==============  ==========================================================================
name                networks        measurement model of its uncertainty map (Algorithm 1's spline Q)
==================  ==============  ==========================================================================
``hallucination``   H               -- (no uncertainty)
``gaussian``        H + U           gaussian
``laplace``         H + U           laplace
``mc_dropout``      H_D             gaussian (the sample std of the passes)
``hallucination+``  H+              -- (beyond the paper: a U-Net with a residual path from the laser)
``gaussian+``       H+ + U          gaussian
``laplace+``        H+ + U          laplace
==================  ==============  ==========================================================================

The first four are the paper's (section III, IV-B); the ``+`` names are H+ (docs/design.md, "H+") with a U
trained on its outputs, kept beside the paper's H.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class EstimatorKind:
    """One estimator: its ``name``, the network ``roles`` of its weights file, its map ``spline``, its
    ``family`` (``hallucination``: a distance network alone, ``uncertainty``: H + U, ``mc_dropout``), the
    class of its distance network ``h_class`` and, for H + U, the H-only estimator ``base`` whose network it
    bundles."""

    name: str
    roles: frozenset[str]
    spline: str | None
    family: str
    h_class: str = "HallucinationNet"
    base: str | None = None

    @property
    def distribution(self) -> str | None:
        """The error distribution of u-hat (``None``: no u-hat)."""
        return self.spline


_H, _HU = frozenset({"h"}), frozenset({"h", "u"})
_PLUS = "HallucinationPlusNet"
ESTIMATORS: dict[str, EstimatorKind] = {
    kind.name: kind
    for kind in (
        EstimatorKind("hallucination", _H, None, "hallucination"),
        EstimatorKind("gaussian", _HU, "gaussian", "uncertainty", base="hallucination"),
        EstimatorKind("laplace", _HU, "laplace", "uncertainty", base="hallucination"),
        EstimatorKind("mc_dropout", _H, "gaussian", "mc_dropout"),
        EstimatorKind("hallucination+", _H, None, "hallucination", _PLUS),
        EstimatorKind("gaussian+", _HU, "gaussian", "uncertainty", _PLUS, "hallucination+"),
        EstimatorKind("laplace+", _HU, "laplace", "uncertainty", _PLUS, "hallucination+"),
    )
}
ESTIMATOR_NAMES = tuple(ESTIMATORS)
"""Every estimator (a weights file ``<name>.pt`` each)."""
UNCERTAINTY_ESTIMATORS = tuple(name for name, kind in ESTIMATORS.items() if kind.spline is not None)
"""The estimators that give an uncertainty u-hat (the env's ``uncertainty`` channels)."""
SHIPPED_WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
"""The folder of the weights files that come with the package (``<estimator>.pt``)."""


def weights_files(
    names: Iterable[str | None], weights_dir: os.PathLike[str] | str | None = None
) -> list[Path]:
    """The weights files ``weights_dir/<name>.pt`` (default: the shipped ones) of the learned estimators among
    ``names``, each once; None, ``"oracle"`` and other names without weights are skipped. Not checked to exist."""
    folder = Path(weights_dir) if weights_dir is not None else SHIPPED_WEIGHTS_DIR
    return [folder / f"{n}.pt" for n in dict.fromkeys(names) if n in ESTIMATORS]
