"""The onnxruntime backend of the estimators: ONNX graphs of their networks, built in memory from the fast
inference copies (no torch tracing, nothing written to disk), and the sessions that run them.

Each graph function here mirrors one network's ``forward`` in :mod:`uncertnav_env.models.networks`, node for
node, on the BatchNorm-folded weights of :func:`~uncertnav_env.models.networks.inference_network` (the folding
lives there only); tests check every graph against its torch module. Tensors are laid out ``(B, C, 1, L)``:
1-D convolutions as 2-D ones with ``1 x k`` kernels, which onnxruntime runs in its blocked-channel layout,
about 2x faster than its 1-D convolutions.

The model is serialised by :class:`GraphBuilder` itself, with the protobuf field numbers of the few ONNX
messages it uses (``onnx.proto``: https://github.com/onnx/onnx/blob/main/onnx/onnx.proto), so the ``onnx``
package (whose import takes seconds) is not needed.
"""

from __future__ import annotations

import os
import struct

import numpy as np
import onnxruntime as ort

from uncertnav_env.models.networks import HallucinationNet, HallucinationPlusNet, UncertaintyNet, _RowConv

OPSET = 17
IR_VERSION = 8
"""ONNX operator set and IR version of the graphs (read by onnxruntime 1.14 and later)."""
FLOAT = 1
"""``TensorProto.DataType`` of float32, the type of every value in the graphs."""
_INT, _FLOAT, _INTS = 2, 1, 7  # AttributeProto.AttributeType


def _varint(n: int) -> bytes:
    n &= (1 << 64) - 1  # int64 in two's complement, as protobuf encodes it
    out = bytearray()
    while n > 0x7F:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _field(number: int, value: bytes | str | int | float) -> bytes:
    """One protobuf field: bytes, str and messages length-delimited, int as varint, float as fixed32."""
    if isinstance(value, str):
        value = value.encode()
    if isinstance(value, bytes):
        return _varint(number << 3 | 2) + _varint(len(value)) + value
    if isinstance(value, int):
        return _varint(number << 3) + _varint(value)
    return _varint(number << 3 | 5) + struct.pack("<f", value)


def _attribute(name: str, value: int | float | list[int]) -> bytes:
    """``AttributeProto``: name 1, f 2, i 3, ints 8, type 20."""
    if isinstance(value, list):
        return _field(1, name) + b"".join(_field(8, v) for v in value) + _field(20, _INTS)
    if isinstance(value, int):
        return _field(1, name) + _field(3, value) + _field(20, _INT)
    return _field(1, name) + _field(2, value) + _field(20, _FLOAT)


def _value_info(name: str, dims: list[int | str] | None) -> bytes:
    """``ValueInfoProto`` (name 1, type 2) of a float tensor: ``TypeProto.tensor_type`` 1 with elem_type 1
    and shape 2, whose dims are ``dim_value`` 1 or ``dim_param`` 2."""
    tensor = _field(1, FLOAT)
    if dims is not None:
        shape = b"".join(_field(1, _field(2 if isinstance(d, str) else 1, d)) for d in dims)
        tensor += _field(2, shape)
    return _field(1, name) + _field(2, _field(1, tensor))


class GraphBuilder:
    """Nodes and constants of one graph; every method that adds a value returns its name."""

    def __init__(self) -> None:
        self._nodes: list[bytes] = []
        self._initializers: list[bytes] = []
        self._inputs: list[bytes] = []
        self._count = 0

    def _name(self, prefix: str) -> str:
        self._count += 1
        return f"{prefix}{self._count}"

    def input(self, name: str, channels: int, length: int) -> str:
        """A float graph input shaped ``(batch, channels, 1, length)``."""
        self._inputs.append(_value_info(name, ["batch", channels, 1, length]))
        return name

    def const(self, value: np.ndarray | float) -> str:
        """A float32 constant (``TensorProto``: dims 1, data_type 2, name 8, raw_data 9)."""
        name, array = self._name("c"), np.asarray(value, dtype="<f4")
        dims = b"".join(_field(1, int(d)) for d in array.shape)
        self._initializers.append(dims + _field(2, FLOAT) + _field(8, name) + _field(9, array.tobytes()))
        return name

    def op(self, op_type: str, *inputs: str, **attributes: int | float | list[int]) -> str:
        """A node (``NodeProto``: input 1, output 2, op_type 4, attribute 5) with one output."""
        out = self._name(op_type.lower())
        node = b"".join(_field(1, i) for i in inputs) + _field(2, out) + _field(4, op_type)
        node += b"".join(_field(5, _attribute(k, v)) for k, v in attributes.items())
        self._nodes.append(node)
        return out

    def conv(self, h: str, layer: _RowConv) -> str:
        """A (transposed) convolution of :func:`inference_network` (BN folded in)."""
        weight, bias = self.const(layer.weight.contiguous().numpy()), self.const(layer.bias.numpy())
        k, pad = layer.weight.shape[-1], layer.padding[1]
        attrs = {"kernel_shape": [1, k], "strides": list(layer.stride), "pads": [0, pad, 0, pad]}
        if layer.transposed:
            return self.op(
                "ConvTranspose", h, weight, bias, output_padding=list(layer.output_padding), **attrs
            )
        return self.op("Conv", h, weight, bias, **attrs)

    def relu_conv(self, h: str, layer: _RowConv) -> str:
        return self.op("Relu", self.conv(h, layer))

    def serialise(self, outputs: dict[str, str]) -> bytes:
        """The ``ModelProto`` (fields ir_version 1, graph 7, opset_import 8) with graph outputs ``{name: value}``
        (``GraphProto`` fields: node 1, name 2, initializer 5, input 11, output 12)."""
        nodes = self._nodes + [
            _field(1, value) + _field(2, name) + _field(4, "Identity") for name, value in outputs.items()
        ]
        graph = b"".join(_field(1, n) for n in nodes) + _field(2, "uncertnav_estimator")
        graph += b"".join(_field(5, t) for t in self._initializers)
        graph += b"".join(_field(11, v) for v in self._inputs)
        graph += b"".join(_field(12, _value_info(name, None)) for name in outputs)
        opset = _field(1, "") + _field(2, OPSET)
        return _field(1, IR_VERSION) + _field(7, graph) + _field(8, opset)


def hallucination(g: GraphBuilder, net: HallucinationNet, x: str, masks: list[str] | None = None) -> str:
    """:meth:`HallucinationNet.forward`; ``masks``: the inputs with its dropout factors (MC Dropout)."""
    layers = [*net.encoder, *net.decoder]
    h = x
    for i, layer in enumerate(layers):
        h = g.relu_conv(h, layer)
        if masks and i < len(layers) - 1:
            h = g.op("Mul", h, masks[i])
    return g.op("Min", h, g.const(1.0))


def hallucination_plus(g: GraphBuilder, net: HallucinationPlusNet, x: str) -> str:
    """:meth:`HallucinationPlusNet.forward`."""
    h = g.relu_conv(x, net.stem)
    skips = [h]
    for layer in net.encoder:
        h = g.relu_conv(h, layer)
        skips.append(h)
    for layer, skip in zip(net.decoder, skips[-2::-1], strict=True):
        h = g.op("Add", g.relu_conv(h, layer), skip)
    d = g.conv(g.op("Concat", h, x, axis=1), net.head)
    return g.op("Clip", g.op("Sub", x, g.op("Relu", d)), g.const(0.0), g.const(1.0))


def uncertainty(g: GraphBuilder, net: UncertaintyNet, xy: str) -> str:
    """:meth:`UncertaintyNet.forward` on ``[x, y-hat]``."""
    skips = []
    h = xy
    for layer in net.encoder:
        h = g.relu_conv(h, layer)
        skips.append(h)
    for layer, skip in zip(net.decoder, skips[-2::-1], strict=True):
        h = g.op("Add", g.relu_conv(h, layer), skip)
    return g.op("Add", g.op("Softplus", g.conv(h, net.head)), g.const(net.min_scale))


def distance(g: GraphBuilder, net: HallucinationNet | HallucinationPlusNet, x: str) -> str:
    """The distance network's y-hat (H or H+, deterministic)."""
    if isinstance(net, HallucinationPlusNet):
        return hallucination_plus(g, net, x)
    return hallucination(g, net, x)


_STARTED_IN: int | None = None
"""The process that built the first session: onnxruntime's global thread pools do not survive ``fork``, and a
forked child that builds a session of its own hangs."""


def usable_here() -> bool:
    """Whether sessions can run in this process: no session was built before it was forked from its parent."""
    return _STARTED_IN is None or _STARTED_IN == os.getpid()


def session(model: bytes, threads: int | None) -> ort.InferenceSession:
    """An onnxruntime CPU session of ``model`` on ``threads`` intra-op threads (None: onnxruntime's default,
    one per core). Idle pool threads sleep instead of spinning (the machine is shared with the simulation)."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = 0 if threads is None else int(threads)
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.log_severity_level = 3  # errors only: no optimiser notes on the user's terminal
    global _STARTED_IN
    if not usable_here():
        raise RuntimeError(
            f"onnxruntime cannot run in process {os.getpid()}: it was forked from process {_STARTED_IN} after "
            "that built onnxruntime sessions (start workers with 'spawn' or 'forkserver', or use backend='torch')"
        )
    _STARTED_IN = os.getpid() if _STARTED_IN is None else _STARTED_IN
    return ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
