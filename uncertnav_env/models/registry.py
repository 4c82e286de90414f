"""The estimators by name: the one table that the env's channels, the map wrappers, training and the command
lines read (importing it loads no torch).

=================  ==============  =====================================================================
name               networks        measurement model of its uncertainty map (Algorithm 1's spline Q)
=================  ==============  =====================================================================
``hallucination``  H               -- (no uncertainty)
``gaussian``       H + U           gaussian
``laplace``        H + U           laplace
``mc_dropout``     H_D             gaussian (the sample std of the passes)
=================  ==============  =====================================================================
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EstimatorKind:
    """One estimator: its ``name``, the network ``roles`` of its weights file and its map ``spline``."""

    name: str
    roles: frozenset[str]
    spline: str | None


ESTIMATORS: dict[str, EstimatorKind] = {
    kind.name: kind
    for kind in (
        EstimatorKind("hallucination", frozenset({"h"}), None),
        EstimatorKind("gaussian", frozenset({"h", "u"}), "gaussian"),
        EstimatorKind("laplace", frozenset({"h", "u"}), "laplace"),
        EstimatorKind("mc_dropout", frozenset({"h"}), "gaussian"),
    )
}
ESTIMATOR_NAMES = tuple(ESTIMATORS)
"""Every estimator (a weights file ``<name>.pt`` each)."""
UNCERTAINTY_ESTIMATORS = tuple(name for name, kind in ESTIMATORS.items() if kind.spline is not None)
"""The estimators that give an uncertainty u-hat (the env's ``uncertainty`` channels)."""
