"""The map methods: how each map of a mapping run is made (the rows of the paper's Table II, and two beyond it).

The one registry of map names: the collision benchmark's ``--methods`` and the env's ``waypoint_map`` read it."""

from __future__ import annotations

from dataclasses import dataclass

from uncertnav_env.models.registry import SHIPPED_WEIGHTS_DIR


@dataclass(frozen=True)
class MapMethod:
    """One row of Table II: how the uncertainty layer of the costmap is made.

    ``estimator``: None (SLAM map alone), a :func:`uncertnav_env.models.load_estimator` name, or ``"oracle"``
    (the true distance y). ``spline``: the measurement model Q used in Algorithm 1. ``fixed_scale``: u-hat [m]
    used when the estimator gives none (hallucinated-only and oracle maps). ``scale_factor``: multiplies the
    estimator's u-hat before Algorithm 1 (1 in the paper's methods; for ablations of the measurement model).
    """

    key: str
    map_label: str
    model_label: str
    estimator: str | None
    spline: str = "laplace"
    fixed_scale: float | None = None
    scale_factor: float = 1.0

    @property
    def description(self) -> str:
        """The row's Map and Model columns, e.g. ``"Ours, Laplace"`` (what ``--help`` lists per key)."""
        return f"{self.map_label}, {self.model_label}"


PAPER_METHODS: tuple[MapMethod, ...] = (
    MapMethod("slam", "SLAM only", "no uncertainty", None),
    MapMethod("mc_dropout", "MC Dropout", "Gaussian", "mc_dropout", spline="gaussian"),
    MapMethod("gaussian", "Ours", "Gaussian", "gaussian", spline="gaussian"),
    MapMethod("laplace", "Ours", "Laplace", "laplace", spline="laplace"),
)
EXTRA_METHODS: tuple[MapMethod, ...] = (
    MapMethod(
        "hallucinated", "Hallucinated", "no uncertainty", "hallucination", spline="laplace", fixed_scale=0.05
    ),
    MapMethod("oracle", "Oracle", "true distance", "oracle", spline="laplace", fixed_scale=0.05),
)
PLUS_METHODS: tuple[MapMethod, ...] = (
    MapMethod("gaussian+", "Ours H+", "Gaussian", "gaussian+", spline="gaussian"),
    MapMethod("laplace+", "Ours H+", "Laplace", "laplace+", spline="laplace"),
)
"""Beyond the paper: U on the sharper distance network H+ (the estimators ``gaussian+`` and ``laplace+``)."""


def _shipped(name: str) -> bool:
    """Whether the package ships weights for estimator ``name`` (checked without importing torch)."""
    return (SHIPPED_WEIGHTS_DIR / f"{name}.pt").is_file()


METHODS: dict[str, MapMethod] = {m.key: m for m in PAPER_METHODS + EXTRA_METHODS + PLUS_METHODS}
"""The registry of map methods by key: every name ``uncertnav-benchmark --methods`` and a sweep file's
``methods`` accept (``--help`` lists them with :attr:`MapMethod.description`)."""
ALL_METHODS: tuple[MapMethod, ...] = tuple(
    m for m in METHODS.values() if m not in PLUS_METHODS or _shipped(m.estimator)
)
"""The benchmark's default maps: the paper's four, hallucinated-only and oracle, and the H+ maps whose weights
ship."""
