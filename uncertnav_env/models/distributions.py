"""Parametric error distributions of the distance estimate, selected by name from a registry.

Paper section III-A: the likelihood of the estimate y-hat is modelled by a distribution centred on the true
distance y with scale u-hat predicted by U. Gaussian (eq. 3, u-hat = sigma) and Laplace (eq. 4, u-hat = the
scale b) are registered here; another parametric family is one small subclass of :class:`ErrorDistribution`
decorated with :func:`register_distribution`. All methods work elementwise on torch tensors (any shape,
broadcasting) and on any consistent unit (metres or scaled values).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import torch

DISTRIBUTIONS: dict[str, ErrorDistribution] = {}
"""Registered distributions by name."""


class ErrorDistribution(ABC):
    """A location-scale family p(value | loc, scale) for the error of y-hat around the true y."""

    name: str

    @abstractmethod
    def log_likelihood(self, value: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """Elementwise ln p(value | loc, scale)."""

    @abstractmethod
    def cdf(self, value: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """Elementwise P(V <= value)."""

    @abstractmethod
    def quantile(self, prob: torch.Tensor | float, loc: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`cdf` for ``prob`` in (0, 1)."""

    def nll(self, pred: torch.Tensor, target: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """Mean negative log-likelihood of ``pred`` under the distribution centred on ``target``
        (the loss of U: eq. 3/4 divided by the number of beams)."""
        return -self.log_likelihood(pred, target, scale).mean()

    def central_interval(
        self, level: float, loc: torch.Tensor, scale: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Bounds of the central interval holding probability ``level`` in (0, 1)."""
        if not 0.0 < level < 1.0:
            raise ValueError(f"level must be in (0, 1), got {level}")
        return self.quantile(0.5 - level / 2, loc, scale), self.quantile(0.5 + level / 2, loc, scale)


def register_distribution(cls: type[ErrorDistribution]) -> type[ErrorDistribution]:
    """Class decorator: register an instance of ``cls`` under ``cls.name``; names are unique."""
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise TypeError(f"{cls.__name__} needs a non-empty string class attribute 'name'")
    if name in DISTRIBUTIONS:
        raise ValueError(
            f"a distribution named {name!r} is already registered ({type(DISTRIBUTIONS[name]).__name__})"
        )
    DISTRIBUTIONS[name] = cls()
    return cls


def get_distribution(name: str) -> ErrorDistribution:
    """The registered distribution ``name``; a clear error lists the known ones."""
    try:
        return DISTRIBUTIONS[name]
    except KeyError:
        raise KeyError(
            f"unknown error distribution {name!r} (registered: {', '.join(DISTRIBUTIONS)})"
        ) from None


@register_distribution
class Gaussian(ErrorDistribution):
    """Normal distribution, scale = standard deviation sigma (paper eq. 3)."""

    name = "gaussian"

    def log_likelihood(self, value, loc, scale):
        z = (value - loc) / scale
        return -0.5 * (math.log(2 * math.pi) + 2 * torch.log(scale) + z * z)

    def cdf(self, value, loc, scale):
        return 0.5 * (1 + torch.erf((value - loc) / (scale * math.sqrt(2))))

    def quantile(self, prob, loc, scale):
        prob = torch.as_tensor(prob, dtype=loc.dtype)
        return loc + scale * math.sqrt(2) * torch.erfinv(2 * prob - 1)


@register_distribution
class Laplace(ErrorDistribution):
    """Laplace distribution, scale = b (paper eq. 4)."""

    name = "laplace"

    def log_likelihood(self, value, loc, scale):
        return -(torch.log(2 * scale) + torch.abs(value - loc) / scale)

    def cdf(self, value, loc, scale):
        z = (value - loc) / scale
        return 0.5 + 0.5 * torch.sign(z) * (1 - torch.exp(-torch.abs(z)))

    def quantile(self, prob, loc, scale):
        prob = torch.as_tensor(prob, dtype=loc.dtype)
        centred = prob - 0.5
        return loc - scale * torch.sign(centred) * torch.log1p(-2 * torch.abs(centred))
