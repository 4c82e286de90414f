"""The two networks of the paper as plain ``torch.nn.Module``s (no env, no I/O).

* :class:`HallucinationNet` is H (and, with ``dropout > 0``, the MC-Dropout baseline H_D): the 1-D fully
  convolutional encoder-decoder of Lundell et al. (IROS 2018) that estimates the true robot-to-obstacle
  distance y-hat from the raw laser x (docs/design.md section 2, paper section III / IV-B).
* :class:`UncertaintyNet` is U of paper section III-B: input ``[x, y-hat]`` (``(B, 2, N)``), four strided
  convolutions, four transposed convolutions, additive skips between matching layers, positive output u-hat.

Both work on values scaled to [0, 1] by the lidar's max range; :mod:`uncertnav_env.models.estimators` does
the scaling. The constructor arguments fully describe a model (they are saved with its state dict).
:func:`inference_network` makes the fast inference copy (BatchNorm folded, channels-last convolutions).
"""

from __future__ import annotations

import copy
import math

import torch
import torch.nn.functional as F
from torch import nn

KERNEL = 5
STRIDE = 2
PADDING = 2
OUTPUT_PADDING = 1
"""Every convolution uses kernel 5, stride 2 (docs/design.md section 2, paper section III-B); with padding 2 and,
for the transposed ones, output padding 1, each layer exactly halves or doubles the length."""


def _conv(c_in: int, c_out: int) -> nn.Conv1d:
    return nn.Conv1d(c_in, c_out, KERNEL, STRIDE, PADDING)


def _deconv(c_in: int, c_out: int) -> nn.ConvTranspose1d:
    return nn.ConvTranspose1d(c_in, c_out, KERNEL, STRIDE, PADDING, OUTPUT_PADDING)


def _encoder(widths: tuple[int, ...]) -> nn.ModuleList:
    """Stride-2 ``Conv1d`` + BN from ``widths[i]`` to ``widths[i + 1]`` channels, each halving the length."""
    return nn.ModuleList(
        nn.Sequential(_conv(a, b), nn.BatchNorm1d(b)) for a, b in zip(widths[:-1], widths[1:], strict=True)
    )


def _decoder(widths: tuple[int, ...]) -> nn.ModuleList:
    """Stride-2 ``ConvTranspose1d`` + BN from ``widths[i]`` to ``widths[i + 1]`` channels, each doubling it."""
    return nn.ModuleList(
        nn.Sequential(_deconv(a, b), nn.BatchNorm1d(b)) for a, b in zip(widths[:-1], widths[1:], strict=True)
    )


def _check_length(n_beams: int, depth: int) -> None:
    if n_beams <= 0 or n_beams % (2**depth):
        raise ValueError(
            f"n_beams must be a positive multiple of {2**depth} for {depth} stride-2 layers, got {n_beams}"
        )


def _check_input(x: torch.Tensor, channels: int, n_beams: int) -> None:
    if x.ndim != 3 or x.shape[1] != channels or x.shape[2] != n_beams:
        raise ValueError(f"expected input of shape (B, {channels}, {n_beams}), got {tuple(x.shape)}")


class HallucinationNet(nn.Module):
    """H: laser scan -> estimated true distance, both scaled to [0, 1] (docs/design.md section 2).

    Encoder: ``Conv1d`` with ``channels`` (16, 32, 64, 128), kernel 5, stride 2; decoder: the mirrored
    ``ConvTranspose1d`` stack back to one channel. Every layer is conv -> BN -> ReLU; the output is clamped to
    at most 1. With ``dropout = p > 0`` (H_D, paper section IV-B) dropout with rate p follows every hidden
    convolutional layer (all but the output layer: dropping output beams would make each sample of y-hat
    either 0 or twice its value). Dropout is active in training mode, or in eval mode when ``forward`` is
    called with ``stochastic=True`` (MC Dropout: BN then uses its running statistics).

    Input ``(B, 1, n_beams)``, output ``(B, 1, n_beams)``.
    """

    def __init__(
        self, n_beams: int = 128, channels: tuple[int, ...] = (16, 32, 64, 128), dropout: float = 0.0
    ):
        super().__init__()
        _check_length(n_beams, len(channels))
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {dropout}")
        self.n_beams, self.channels, self.dropout = n_beams, tuple(channels), float(dropout)
        widths = (1, *channels)
        self.encoder = _encoder(widths)
        self.decoder = _decoder(widths[::-1])

    def config(self) -> dict:
        """Constructor arguments (JSON/``weights_only`` safe)."""
        return {"n_beams": self.n_beams, "channels": list(self.channels), "dropout": self.dropout}

    def dropout_shapes(self) -> list[tuple[int, int]]:
        """``(channels, length)`` of the output of each layer that dropout follows, in forward order."""
        widths = (1, *self.channels)
        depth = len(self.channels)
        enc = [(c, self.n_beams >> (i + 1)) for i, c in enumerate(widths[1:])]
        dec = [(c, self.n_beams >> (depth - i - 1)) for i, c in enumerate(widths[::-1][1:-1])]
        return enc + dec

    def forward(
        self,
        x: torch.Tensor,
        stochastic: bool = False,
        generator: torch.Generator | None = None,
        masks: list[torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """``masks``: the dropout factors of the layers of :meth:`dropout_shapes` (batch first; a
        :func:`dropout_keep` mask times :func:`dropout_scale`), drawn beforehand (implies ``stochastic``);
        else they are drawn here from ``generator``."""
        _check_input(x, 1, self.n_beams)
        drop = self.dropout > 0 and (self.training or stochastic or masks is not None)
        layers = [*self.encoder, *self.decoder]
        h = x
        for i, layer in enumerate(layers):
            h = F.relu(layer(h))
            if drop and i < len(layers) - 1:
                h = _dropout(h, self.dropout, generator) if masks is None else h * masks[i]
        return h.clamp(max=1.0)


def dropout_keep(shape: tuple[int, ...], p: float, generator: torch.Generator | None) -> torch.Tensor:
    """The keep mask (bool, ``shape``) of inverted dropout with rate ``p``, drawn from ``generator``.

    It compares 16-bit random words with a threshold, so the keep probability is ``1 - p`` rounded to a
    multiple of 2^-16 (exact for p = 0.5); 4x faster than ``bernoulli_``. The words come from one
    ``torch.randint`` call, so masks drawn in the same order give the same values whatever computes with them.
    """
    n = math.prod(shape)
    words = torch.randint(-(2**63), 2**63 - 1, ((n + 3) // 4,), dtype=torch.int64, generator=generator)
    return words.view(torch.int16)[:n].view(shape) < _keep_count(p) - 32768


def dropout_scale(p: float) -> float:
    """The factor of the survivors of :func:`dropout_keep`: the inverse of its keep probability."""
    return 65536 / _keep_count(p)


def _keep_count(p: float) -> int:
    return round((1.0 - p) * 65536)


def _dropout(h: torch.Tensor, p: float, generator: torch.Generator | None) -> torch.Tensor:
    """Inverted dropout drawing from ``generator`` (``F.dropout`` cannot take one): ``h`` times a
    :func:`dropout_keep` mask, survivors scaled by :func:`dropout_scale` (``h * mask * scale`` equals
    ``h * (mask * scale)`` bit for bit: the mask is 0 or 1)."""
    return h * dropout_keep(tuple(h.shape), p, generator) * dropout_scale(p)


class HallucinationPlusNet(nn.Module):
    """H+ (beyond the paper): a 1-D U-Net with a residual path from x, estimating the true distance y.

    A stride-1 stem (``stem`` channels, full resolution), four stride-2 ``Conv1d`` (``channels``, kernel 5),
    four ``ConvTranspose1d`` back to full resolution with additive skips from the encoder output of the same
    size (all conv -> BN -> ReLU), and a stride-1 head over ``[features, x]`` that gives a correction
    ``d``. The output is ``y-hat = clamp(x - relu(d), 0, 1)``: the true distance is never beyond the laser's
    return (what the laser sees is there; it only misses glass and what lies off the scan plane), so where
    the laser is right the network passes x through exactly (``d <= 0``) and it only has to learn where, and
    by how much, to pull a beam in. Values scaled to [0, 1]; input and output ``(B, 1, n_beams)``.
    """

    def __init__(self, n_beams: int = 128, channels: tuple[int, ...] = (32, 64, 96, 128), stem: int = 16):
        super().__init__()
        _check_length(n_beams, len(channels))
        if stem < 1:
            raise ValueError(f"stem must be >= 1 channel, got {stem}")
        self.n_beams, self.channels, self.stem_channels = n_beams, tuple(channels), int(stem)
        self.stem = nn.Sequential(nn.Conv1d(1, stem, KERNEL, 1, PADDING), nn.BatchNorm1d(stem))
        widths = (stem, *channels)
        self.encoder = _encoder(widths)
        self.decoder = _decoder(widths[::-1])
        self.head = nn.Conv1d(stem + 1, 1, KERNEL, 1, PADDING)

    def config(self) -> dict:
        """Constructor arguments (JSON/``weights_only`` safe)."""
        return {"n_beams": self.n_beams, "channels": list(self.channels), "stem": self.stem_channels}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        _check_input(x, 1, self.n_beams)
        h = F.relu(self.stem(x))
        skips = [h]
        for layer in self.encoder:
            h = F.relu(layer(h))
            skips.append(h)
        for layer, skip in zip(self.decoder, skips[-2::-1], strict=True):
            h = F.relu(layer(h)) + skip
        d = self.head(torch.cat([h, x], dim=1))
        return (x - F.relu(d)).clamp(0.0, 1.0)


class UncertaintyNet(nn.Module):
    """U of paper section III-B: ``[x, y-hat]`` ``(B, 2, n_beams)`` -> u-hat ``(B, 1, n_beams)`` > 0, scaled.

    Encoder: four ``Conv1d`` (kernel 5, stride 2) with BN + ReLU, outputs 64x16, 32x32, 16x64, 8x128
    (length x channels, for 128 beams). Decoder: four ``ConvTranspose1d`` back to 16x64, 32x32, 64x16, 128x1,
    the hidden ones with BN + ReLU; the output of each hidden decoder layer is added to the encoder output of
    the same size (skip connections). The output is made positive by ``softplus(.) + min_scale``.
    """

    def __init__(
        self, n_beams: int = 128, channels: tuple[int, ...] = (16, 32, 64, 128), min_scale: float = 1e-4
    ):
        super().__init__()
        _check_length(n_beams, len(channels))
        if min_scale <= 0:
            raise ValueError(f"min_scale must be positive, got {min_scale}")
        self.n_beams, self.channels, self.min_scale = n_beams, tuple(channels), float(min_scale)
        widths = (2, *channels)
        self.encoder = _encoder(widths)
        self.decoder = _decoder(channels[::-1])
        self.head = _deconv(channels[0], 1)

    def config(self) -> dict:
        """Constructor arguments (JSON/``weights_only`` safe)."""
        return {"n_beams": self.n_beams, "channels": list(self.channels), "min_scale": self.min_scale}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        _check_input(x, 2, self.n_beams)
        skips = []
        h = x
        for layer in self.encoder:
            h = F.relu(layer(h))
            skips.append(h)
        for layer, skip in zip(self.decoder, skips[-2::-1], strict=True):
            h = F.relu(layer(h)) + skip
        return F.softplus(self.head(h)) + self.min_scale


class _RowConv(nn.Module):
    """Inference form of a 1-D (transposed) convolution with its BatchNorm folded in, run as the equivalent
    channels-last 2-D convolution over a ``(B, C, 1, L)`` view: about 2x faster on CPU than ``conv1d``."""

    def __init__(self, conv: nn.Conv1d | nn.ConvTranspose1d, bn: nn.BatchNorm1d | None):
        super().__init__()
        self.transposed = isinstance(conv, nn.ConvTranspose1d)
        weight = conv.weight.detach().clone()
        bias = (
            conv.bias.detach().clone()
            if conv.bias is not None
            else torch.zeros(weight.shape[1 if self.transposed else 0])
        )
        if bn is not None:
            scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
            # Conv1d weight is (out, in, k); ConvTranspose1d weight is (in, out, k).
            weight = weight * scale.reshape((1, -1, 1) if self.transposed else (-1, 1, 1))
            bias = (bias - bn.running_mean) * scale + bn.bias.detach()
        self.register_buffer("weight", weight.unsqueeze(2).contiguous(memory_format=torch.channels_last))
        self.register_buffer("bias", bias)
        self.stride, self.padding = (1, conv.stride[0]), (0, conv.padding[0])
        self.output_padding = (0, conv.output_padding[0]) if self.transposed else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = x.unsqueeze(2)
        if self.transposed:
            z = F.conv_transpose2d(z, self.weight, self.bias, self.stride, self.padding, self.output_padding)
        else:
            z = F.conv2d(z, self.weight, self.bias, self.stride, self.padding)
        return z.squeeze(2)


def inference_network(model: nn.Module) -> nn.Module:
    """An eval-mode copy of ``model`` for fast CPU inference: every ``Sequential(conv, BatchNorm1d)`` and
    every lone convolution becomes a :class:`_RowConv` (BN folded in: exact up to float rounding, since BN
    with running statistics is an affine map per channel). Not trainable; the forward pass is unchanged."""
    model = copy.deepcopy(model).eval()
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, nn.Sequential) and len(child) == 2 and isinstance(child[1], nn.BatchNorm1d):
                setattr(parent, name, _RowConv(child[0], child[1]))
            elif isinstance(child, nn.Conv1d | nn.ConvTranspose1d):
                setattr(parent, name, _RowConv(child, None))
    return model.requires_grad_(False)
