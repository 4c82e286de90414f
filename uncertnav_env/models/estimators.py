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

Inference runs on the BatchNorm-folded networks (:func:`~uncertnav_env.models.networks.inference_network`)
with the ``backend`` of :data:`BACKENDS`: ``"onnxruntime"`` runs an ONNX graph of them, built in memory at the
first ``predict`` (:mod:`uncertnav_env.models.onnx_backend`), 1.3-5x faster than torch on CPU (most at one
scan); ``"torch"`` runs them in eval mode under ``torch.inference_mode()``; ``"auto"`` (the default) is
onnxruntime where it is installed. The two agree to float rounding (a few 1e-6 of the max range); the torch
modules stay what is trained and saved. ``threads`` (default 1: on small batches thread hand-off costs more
than it saves) is the backend's intra-op thread count during ``predict`` (torch's is restored afterwards);
nothing global is changed at import. MC Dropout draws its masks from a ``torch.Generator``: seeded by
``seed`` at construction (and by :meth:`MCDropoutEstimator.seed`), or per call from an
``np.random.Generator`` passed as ``rng`` (what the env does with its ``np_random``), so results are
reproducible while the passes differ from one another; both backends use the same masks.
"""

from __future__ import annotations

import functools
import importlib.util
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
    dropout_keep,
    dropout_scale,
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
BACKENDS = ("auto", "onnxruntime", "torch")
"""Inference backends of :class:`Estimator` (see the module docstring)."""
MC_CHUNK_PASSES = 4096
"""Forward passes per MC Dropout batch (scans x passes): large enough to amortise call overhead, small
enough to stay in cache. The masks are drawn chunk by chunk, so this also fixes which masks a scan gets."""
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


@functools.cache
def onnxruntime_available() -> bool:
    """Whether the ``onnxruntime`` backend can run (the onnxruntime package is installed)."""
    return importlib.util.find_spec("onnxruntime") is not None


def _onnx_usable_here() -> bool:
    """Whether onnxruntime sessions can run in this process (:func:`.onnx_backend.usable_here`; importing that
    module imports onnxruntime, so it is only asked once onnxruntime has been imported)."""
    import sys

    if "uncertnav_env.models.onnx_backend" not in sys.modules:
        return True
    from uncertnav_env.models.onnx_backend import usable_here

    return usable_here()


class Estimator:
    """Base class: scaling, shape handling and the backends; subclasses implement ``_forward`` (scaled
    values in and out), ``_graph`` (their ONNX graph) and ``_torch_outputs`` (the same on the torch modules)."""

    name: str
    distribution: str | None = None
    stochastic = False

    def __init__(
        self,
        networks: Mapping[str, nn.Module],
        max_range: float,
        metadata: Mapping[str, Any] | None = None,
        threads: int | None = 1,
        backend: str = "auto",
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
        self.backend = backend
        self._fast = {role: inference_network(net) for role, net in self.networks.items()}
        self._session: Any = None
        self._session_key: tuple[int | None, int] | None = None

    @property
    def backend(self) -> str:
        """The inference backend, one of :data:`BACKENDS` (settable)."""
        return self._backend

    @backend.setter
    def backend(self, value: str) -> None:
        if value not in BACKENDS:
            raise ValueError(f"{self.name}: backend must be one of {', '.join(BACKENDS)}, got {value!r}")
        if value == "onnxruntime" and not onnxruntime_available():
            raise ValueError(
                f"{self.name}: backend 'onnxruntime' needs the onnxruntime package (pip install onnxruntime)"
            )
        self._backend = value
        self._session = None

    @property
    def runs_on(self) -> str:
        """The backend that ``predict`` uses: ``"onnxruntime"`` or ``"torch"`` (``backend`` resolved)."""
        if (
            self._backend == "auto"
        ):  # torch in a child forked after the parent ran onnxruntime (it would hang)
            return "onnxruntime" if onnxruntime_available() and _onnx_usable_here() else "torch"
        return self._backend

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_session"] = None  # an onnxruntime session cannot be copied: the copy builds its own
        return state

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
        scaled = np.clip(arr.reshape(-1, 1, self.n_beams), 0.0, self.max_range) / self.max_range
        y, u = self._forward(scaled, rng)
        y_hat = y.reshape(arr.shape) * self.max_range
        u_hat = None if u is None else u.reshape(arr.shape) * self.max_range
        return y_hat, u_hat

    def _forward(
        self, x: np.ndarray, rng: np.random.Generator | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Scaled scans ``(B, 1, N)`` float32 -> scaled ``(y, u)`` of the same shape (``u`` None without)."""
        raise NotImplementedError

    def _graph(self) -> bytes:
        """The ONNX graph of the networks: inputs as :meth:`_outputs`'s ``feeds``, outputs as its result."""
        raise NotImplementedError

    def _torch_outputs(self, feeds: dict[str, torch.Tensor]) -> list[torch.Tensor]:
        """What :meth:`_graph` computes, on the folded torch modules."""
        raise NotImplementedError

    def _outputs(self, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        """The networks' outputs on ``feeds`` (name -> ``(B, C, L)`` array, ``x`` first) with the backend."""
        if self.runs_on == "torch":
            with torch_threads(self.threads), torch.inference_mode():
                out = self._torch_outputs({k: torch.from_numpy(v) for k, v in feeds.items()})
            return [t.numpy() for t in out]
        key = (self.threads, os.getpid())  # a forked child builds its own (thread pools do not fork)
        if self._session is None or self._session_key != key:
            from uncertnav_env.models import onnx_backend

            self._session = onnx_backend.session(self._graph(), self.threads)
            self._session_key = key
        rows = {k: v.reshape(v.shape[0], v.shape[1], 1, v.shape[2]) for k, v in feeds.items()}
        return [out.reshape(out.shape[0], out.shape[1], -1) for out in self._session.run(None, rows)]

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

    def __init__(
        self, networks, max_range, metadata=None, threads=1, name: str = "hallucination", backend="auto"
    ):
        self.name = name
        super().__init__(networks, max_range, metadata, threads, backend)

    def _forward(self, x, rng):
        return self._outputs({"x": x})[0], None

    def _graph(self):
        from uncertnav_env.models import onnx_backend as ox

        g = ox.GraphBuilder()
        return g.serialise({"y": ox.distance(g, self._fast["h"], g.input("x", 1, self.n_beams))})

    def _torch_outputs(self, feeds):
        return [self._fast["h"](feeds["x"])]


class UncertaintyEstimator(Estimator):
    """H + U (paper section III): y-hat = H(x), u-hat = U([x, y-hat]) under ``distribution``; ``name``
    defaults to the distribution (the paper's H), e.g. ``"laplace+"`` for H+ + U."""

    name = "uncertainty"

    def __init__(
        self,
        networks,
        max_range,
        distribution: str,
        metadata=None,
        threads=1,
        name: str | None = None,
        backend="auto",
    ):
        get_distribution(distribution)
        self.distribution = distribution
        self.name = name or distribution
        super().__init__(networks, max_range, metadata, threads, backend)

    def _forward(self, x, rng):
        y, u = self._outputs({"x": x})
        return y, u

    def _graph(self):
        from uncertnav_env.models import onnx_backend as ox

        g = ox.GraphBuilder()
        x = g.input("x", 1, self.n_beams)
        y = ox.distance(g, self._fast["h"], x)
        u = ox.uncertainty(g, self._fast["u"], g.op("Concat", x, y, axis=1))
        return g.serialise({"y": y, "u": u})

    def _torch_outputs(self, feeds):
        x = feeds["x"]
        y = self._fast["h"](x)
        return [y, self._fast["u"](torch.cat([x, y], dim=1))]


class MCDropoutEstimator(Estimator):
    """H_D with ``passes`` stochastic forward passes (paper section IV-B): mean = y-hat, std = u-hat.

    The passes of a batch of B scans run as one forward of ``passes x B`` scans.
    """

    name = "mc_dropout"
    distribution = "gaussian"
    stochastic = True

    def __init__(
        self, networks, max_range, passes: int = 50, seed: int = 0, metadata=None, threads=1, backend="auto"
    ):
        super().__init__(networks, max_range, metadata, threads, backend)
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
        size = max(1, MC_CHUNK_PASSES // self.passes)
        # Chunks of ~4k forward passes keep the activations in cache (one 50 x 8k-scan batch is GBs).
        with torch_threads(self.threads), torch.inference_mode():
            parts = [self._chunk(x[i : i + size], gen) for i in range(0, len(x), size)]
        mean, std = (torch.cat(p).numpy() for p in zip(*parts, strict=True))
        return mean, std

    def _chunk(self, chunk: np.ndarray, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of the passes over the scaled scans ``chunk``. The masks of each layer for all the
        passes are drawn first, layer by layer: the draws, and so the masks, of the plain torch forward."""
        h = self.networks["h"]
        rows, scale = len(chunk) * self.passes, np.float32(dropout_scale(h.dropout))
        masks = {
            f"mask{i}": np.multiply(
                dropout_keep((rows, *shape), h.dropout, gen).numpy(), scale, dtype=np.float32
            )
            for i, shape in enumerate(h.dropout_shapes())
        }
        (samples,) = self._outputs({"x": np.tile(chunk, (self.passes, 1, 1)), **masks})
        samples = torch.from_numpy(samples).reshape(self.passes, len(chunk), 1, self.n_beams)
        return samples.mean(dim=0), samples.std(dim=0).clamp(min=MC_MIN_STD)

    def _graph(self):
        from uncertnav_env.models import onnx_backend as ox

        g = ox.GraphBuilder()
        x = g.input("x", 1, self.n_beams)
        shapes = self.networks["h"].dropout_shapes()
        masks = [g.input(f"mask{i}", c, n) for i, (c, n) in enumerate(shapes)]
        return g.serialise({"y": ox.hallucination(g, self._fast["h"], x, masks)})

    def _torch_outputs(self, feeds):
        masks = [feeds[f"mask{i}"] for i in range(len(feeds) - 1)]
        return [self._fast["h"](feeds["x"], masks=masks)]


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


def load_estimator_file(
    path: os.PathLike[str] | str, threads: int | None = 1, backend: str = "auto"
) -> Estimator:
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
            est: Estimator = HallucinationEstimator(nets, max_range, metadata, threads, name=name)
        elif kind.family == "mc_dropout":
            est = MCDropoutEstimator(nets, max_range, int(data["passes"]), metadata=metadata, threads=threads)
        elif data.get("distribution") != kind.distribution:
            raise ValueError(
                f"distribution {data.get('distribution')!r} does not match estimator {name!r} "
                f"({kind.distribution!r})"
            )
        else:
            est = UncertaintyEstimator(nets, max_range, kind.distribution, metadata, threads, name=name)
    except (KeyError, ValueError) as exc:
        raise WeightsFileError(path, str(exc)) from exc
    est.backend = backend  # a bad value is the caller's, not the file's
    return est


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
    name: str,
    weights_dir: os.PathLike[str] | str | None = None,
    threads: int | None = 1,
    backend: str = "auto",
) -> Estimator:
    """Load the estimator ``name`` (one of :data:`ESTIMATOR_NAMES`) from ``weights_dir/<name>.pt``
    (default: the weights shipped with the package) to run on ``backend`` (one of :data:`BACKENDS`)."""
    path = weights_path(name, weights_dir)
    with torch_threads(threads):  # building (BatchNorm folding) runs torch ops too
        est = load_estimator_file(path, threads, backend)
    if est.name != name:
        raise WeightsFileError(path, f"holds estimator {est.name!r}, not {name!r}")
    return est
