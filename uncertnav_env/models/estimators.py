"""Distance and uncertainty estimators on laser scans in metres, and their weights files.

An estimator wraps the trained networks with the scaling to [0, 1] by the lidar's max range, and returns
``(y_hat, u_hat)`` float32 metres for one scan ``(N,)`` or a batch ``(B, N)``:

==================  ==================================================  ==============  =============
name                networks                                            u-hat           distribution
==================  ==================================================  ==============  =============
``hallucination``   H                                                   ``None``        --
``gaussian``        H + U trained with eq. 3                            sigma           gaussian
``laplace``         H + U trained with eq. 4                            scale b         laplace
``mc_dropout``      H_D, ``passes`` = 50 stochastic passes (batched)    sample std      gaussian
``hallucination+``  H+ (beyond the paper)                               ``None``        --
``gaussian+``       H+ + U trained with eq. 3                           sigma           gaussian
``laplace+``        H+ + U trained with eq. 4                           scale b         laplace
==================  ==================================================  ==============  =============

Weights file (``.pt``, read with ``torch.load(weights_only=True)``): a dict with ``format`` =
``"uncertnav-estimator"``, ``version`` = 1, ``estimator`` (name above), ``max_range`` [m], ``n_beams``,
``networks`` = {role: {``class``, ``args`` (constructor arguments), ``state`` (state dict)}} with roles ``h``
(and ``u``), ``distribution``, ``passes`` (MC Dropout) and ``metadata`` (training configuration and
validation figures, JSON values only). Any problem with the file raises :class:`WeightsFileError` naming it.

Inference runs in eval mode under ``torch.inference_mode()`` with BatchNorm folded into the convolutions.
``predict`` sets torch's intra-op thread count to ``threads`` (default 1: on small batches thread hand-off
costs more than it saves) for the duration of the call and restores it afterwards; nothing global is changed
at import. MC Dropout draws its masks from a ``torch.Generator``: seeded by ``seed`` at construction (and by
:meth:`MCDropoutEstimator.seed`), or per call from an ``np.random.Generator`` passed as ``rng`` (what the env
does with its ``np_random``), so results are reproducible while the passes differ from one another.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from uncertnav_env.atomic import atomic_write_bytes
from uncertnav_env.models.distributions import get_distribution
from uncertnav_env.models.networks import (
    HallucinationNet,
    HallucinationPlusNet,
    UncertaintyNet,
    inference_network,
)
from uncertnav_env.models.registry import ESTIMATOR_NAMES, ESTIMATORS, SHIPPED_WEIGHTS_DIR
from uncertnav_env.safe_io import MAX_BINARY_BYTES, read_bytes

WEIGHTS_FORMAT = "uncertnav-estimator"
WEIGHTS_VERSION = 1
WEIGHTS_DIR = SHIPPED_WEIGHTS_DIR
"""Where the shipped weights live: ``<name>.pt`` for every name in :data:`ESTIMATOR_NAMES`."""
NETWORK_CLASSES: dict[str, type[nn.Module]] = {
    "HallucinationNet": HallucinationNet,
    "HallucinationPlusNet": HallucinationPlusNet,
    "UncertaintyNet": UncertaintyNet,
}
MC_CHUNK_PASSES = 4096
"""Forward passes per MC Dropout batch (scans x passes): large enough to amortise call overhead, small
enough to stay in cache."""
MC_MIN_STD = 1e-4
"""Floor [scaled units, x max_range for metres] on the MC Dropout sample std (all 50 samples can coincide,
e.g. clamped at max range), so its Gaussian likelihood stays finite; equal to U's default ``min_scale``."""


class WeightsFileError(ValueError):
    """A weights file is missing, unreadable or inconsistent; the message names the file."""

    def __init__(self, path: os.PathLike[str] | str, message: str):
        self.path = str(path)
        super().__init__(f"{self.path}: {message}")


@contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Temporarily set torch's intra-op thread count to ``n`` (``None``: leave it)."""
    old = torch.get_num_threads()
    if n is None or n == old:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


class Estimator:
    """Base class: scaling, shape handling and the inference context; subclasses implement ``_forward``."""

    name: str
    distribution: str | None = None
    stochastic = False

    def __init__(
        self,
        networks: Mapping[str, nn.Module],
        max_range: float,
        metadata: Mapping[str, Any] | None = None,
        threads: int | None = 1,
    ):
        h = networks["h"]
        if max_range <= 0:
            raise ValueError(f"max_range must be positive, got {max_range}")
        self.networks = dict(networks)
        self.max_range = float(max_range)
        """Lidar max range [m]: the scale of inputs and outputs."""
        self.n_beams = int(h.n_beams)
        self.metadata = json.loads(json.dumps(dict(metadata or {})))
        self.threads = threads
        self._fast = {role: inference_network(net) for role, net in self.networks.items()}

    def predict(self, x: Any, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """``x`` [m] shaped ``(N,)`` or ``(B, N)`` -> ``(y_hat, u_hat)`` float32 [m] of the same shape
        (``u_hat`` is ``None`` for ``hallucination``). ``rng`` seeds the stochastic estimators only."""
        arr = np.asarray(x, dtype=np.float32)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.n_beams:
            raise ValueError(
                f"{self.name}: expected a scan shaped (N,) or (B, N) with N = {self.n_beams}, got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{self.name}: scan contains NaN or inf (use max_range for no return)")
        scaled = torch.from_numpy(
            np.clip(arr.reshape(-1, 1, self.n_beams), 0.0, self.max_range) / self.max_range
        )
        with torch_threads(self.threads), torch.inference_mode():
            y, u = self._forward(scaled, rng)
        y_hat = (y.reshape(arr.shape) * self.max_range).numpy()
        u_hat = None if u is None else (u.reshape(arr.shape) * self.max_range).numpy()
        return y_hat, u_hat

    def _forward(
        self, x: torch.Tensor, rng: np.random.Generator | None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        raise NotImplementedError

    def extra(self) -> dict[str, Any]:
        """Estimator-specific fields of the weights file."""
        return {}

    def save(self, path: os.PathLike[str] | str) -> None:
        """Write the weights file atomically (see the module docstring for its layout)."""
        payload = {
            "format": WEIGHTS_FORMAT,
            "version": WEIGHTS_VERSION,
            "estimator": self.name,
            "max_range": self.max_range,
            "n_beams": self.n_beams,
            "distribution": self.distribution,
            "networks": {
                role: {"class": type(net).__name__, "args": net.config(), "state": net.state_dict()}
                for role, net in self.networks.items()
            },
            "metadata": self.metadata,
            **self.extra(),
        }
        buf = io.BytesIO()
        torch.save(payload, buf)
        atomic_write_bytes(Path(path), buf.getvalue())


class HallucinationEstimator(Estimator):
    """A distance network alone: y-hat, no uncertainty (H of Lundell et al. 2018, or ``name`` =
    ``"hallucination+"``: H+)."""

    name = "hallucination"

    def __init__(self, networks, max_range, metadata=None, threads=1, name: str = "hallucination"):
        super().__init__(networks, max_range, metadata, threads)
        self.name = name

    def _forward(self, x, rng):
        return self._fast["h"](x), None


class UncertaintyEstimator(Estimator):
    """H + U (paper section III): y-hat = H(x), u-hat = U([x, y-hat]) under ``distribution``; ``name``
    defaults to the distribution (the paper's H), e.g. ``"laplace+"`` for H+ + U."""

    name = "uncertainty"

    def __init__(
        self, networks, max_range, distribution: str, metadata=None, threads=1, name: str | None = None
    ):
        super().__init__(networks, max_range, metadata, threads)
        get_distribution(distribution)
        self.distribution = distribution
        self.name = name or distribution

    def _forward(self, x, rng):
        y = self._fast["h"](x)
        return y, self._fast["u"](torch.cat([x, y], dim=1))


class MCDropoutEstimator(Estimator):
    """H_D with ``passes`` stochastic forward passes (paper section IV-B): mean = y-hat, std = u-hat.

    The passes of a batch of B scans run as one forward of ``passes x B`` scans.
    """

    name = "mc_dropout"
    distribution = "gaussian"
    stochastic = True

    def __init__(self, networks, max_range, passes: int = 50, seed: int = 0, metadata=None, threads=1):
        super().__init__(networks, max_range, metadata, threads)
        if networks["h"].dropout <= 0:
            raise ValueError("MC Dropout needs a HallucinationNet with dropout > 0")
        if passes < 2:
            raise ValueError(f"passes must be >= 2, got {passes}")
        self.passes = int(passes)
        self._generator = torch.Generator()
        self.seed(seed)

    def seed(self, seed: int) -> None:
        """Reseed the dropout masks used when ``predict`` gets no ``rng``."""
        self._generator.manual_seed(int(seed))

    def extra(self):
        return {"passes": self.passes}

    def _forward(self, x, rng):
        if rng is None:
            gen = self._generator
        else:
            gen = torch.Generator().manual_seed(int(rng.integers(0, 2**63 - 1)))
        means, stds = [], []
        # Chunks of ~4k forward passes keep the activations in cache (one 50 x 8k-scan batch is GBs).
        for chunk in x.split(max(1, MC_CHUNK_PASSES // self.passes)):
            b = chunk.shape[0]
            samples = self._fast["h"](chunk.repeat(self.passes, 1, 1), stochastic=True, generator=gen)
            samples = samples.reshape(self.passes, b, 1, self.n_beams)
            means.append(samples.mean(dim=0))
            stds.append(samples.std(dim=0).clamp(min=MC_MIN_STD))
        return torch.cat(means), torch.cat(stds)


def _build_network(path: Path, role: str, entry: Any) -> nn.Module:
    if not isinstance(entry, Mapping) or set(entry) != {"class", "args", "state"}:
        raise WeightsFileError(path, f"networks.{role}: expected keys class, args, state")
    cls = NETWORK_CLASSES.get(entry["class"])
    if cls is None:
        raise WeightsFileError(path, f"networks.{role}.class: unknown network {entry['class']!r}")
    try:
        args = dict(entry["args"])
        if "channels" in args:
            args["channels"] = tuple(args["channels"])
        net = cls(**args)
        net.load_state_dict(entry["state"])
    except (TypeError, ValueError, RuntimeError) as exc:
        raise WeightsFileError(path, f"networks.{role}: cannot build {entry['class']}: {exc}") from exc
    return net.eval()


def load_estimator_file(path: os.PathLike[str] | str, threads: int | None = 1) -> Estimator:
    """Load an estimator from a weights file; :class:`WeightsFileError` names the file on any problem."""
    path = Path(path)
    if not path.is_file():
        raise WeightsFileError(path, "weights file not found")
    raw = read_bytes(
        path, limit=MAX_BINARY_BYTES, error=lambda _, __, message: WeightsFileError(path, message)
    )
    try:
        data = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated/garbled/unsafe pickles
        raise WeightsFileError(path, f"not a readable weights file ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, Mapping) or data.get("format") != WEIGHTS_FORMAT:
        raise WeightsFileError(path, f"not an {WEIGHTS_FORMAT!r} file")
    if data.get("version") != WEIGHTS_VERSION:
        raise WeightsFileError(path, f"unsupported version {data.get('version')!r} (reads {WEIGHTS_VERSION})")
    try:
        name, max_range, raw = data["estimator"], float(data["max_range"]), data["networks"]
        metadata = data["metadata"]
    except (KeyError, TypeError, ValueError) as exc:
        raise WeightsFileError(path, f"missing or invalid field {exc}") from exc
    kind = ESTIMATORS.get(name) if isinstance(name, str) else None
    if kind is None:
        raise WeightsFileError(path, f"estimator: unknown {name!r} (known: {', '.join(ESTIMATOR_NAMES)})")
    if not isinstance(raw, Mapping) or set(raw) != kind.roles:
        raise WeightsFileError(path, f"networks: expected roles {sorted(kind.roles)}, got {sorted(raw)}")
    nets = {role: _build_network(path, role, entry) for role, entry in raw.items()}
    if type(nets["h"]).__name__ != kind.h_class:
        raise WeightsFileError(
            path, f"networks.h: {name} needs a {kind.h_class}, got {type(nets['h']).__name__}"
        )
    if nets["h"].n_beams != data.get("n_beams"):
        raise WeightsFileError(
            path, f"n_beams {data.get('n_beams')!r} does not match the network's {nets['h'].n_beams}"
        )
    try:
        if kind.family == "hallucination":
            return HallucinationEstimator(nets, max_range, metadata, threads, name=name)
        if kind.family == "mc_dropout":
            return MCDropoutEstimator(
                nets, max_range, int(data["passes"]), metadata=metadata, threads=threads
            )
        if data.get("distribution") != kind.distribution:
            raise ValueError(
                f"distribution {data.get('distribution')!r} does not match estimator {name!r} "
                f"({kind.distribution!r})"
            )
        return UncertaintyEstimator(nets, max_range, kind.distribution, metadata, threads, name=name)
    except (KeyError, ValueError) as exc:
        raise WeightsFileError(path, str(exc)) from exc


def weights_path(name: str, weights_dir: os.PathLike[str] | str | None = None) -> Path:
    """The weights file of estimator ``name`` in ``weights_dir`` (default: the shipped weights), checked to
    exist (:class:`WeightsFileError` otherwise) but not read."""
    if name not in ESTIMATOR_NAMES:
        raise ValueError(f"unknown estimator {name!r} (known: {', '.join(ESTIMATOR_NAMES)})")
    path = Path(weights_dir or WEIGHTS_DIR) / f"{name}.pt"
    if not path.is_file():
        raise WeightsFileError(path, "weights file not found")
    return path


def load_estimator(
    name: str, weights_dir: os.PathLike[str] | str | None = None, threads: int | None = 1
) -> Estimator:
    """Load the estimator ``name`` (one of :data:`ESTIMATOR_NAMES`) from ``weights_dir/<name>.pt``
    (default: the weights shipped with the package)."""
    path = weights_path(name, weights_dir)
    with torch_threads(threads):  # building (BatchNorm folding) runs torch ops too
        est = load_estimator_file(path, threads)
    if est.name != name:
        raise WeightsFileError(path, f"holds estimator {est.name!r}, not {name!r}")
    return est
