"""Inference backends of the estimators: onnxruntime and torch agree with the trained torch modules, MC Dropout
keeps its masks (the draws of the plain torch forward) on both, and the ONNX graphs are built in memory."""

from __future__ import annotations

import copy
import os
import pickle

import numpy as np
import pytest
import torch

from uncertnav_env.models import ESTIMATOR_NAMES, MCDropoutEstimator, inference_network, load_estimator
from uncertnav_env.models import estimators as estimators_module
from uncertnav_env.models.estimators import MC_CHUNK_PASSES, MC_MIN_STD
from uncertnav_env.models.registry import SHIPPED_WEIGHTS_DIR

pytest.importorskip("onnxruntime")

TOLERANCE = 1e-5
"""Largest difference between backends, as a fraction of the max range (1e-4 m at 10 m; measured: 2e-6)."""


@pytest.fixture(scope="module")
def loaded():
    """Every shipped estimator on each backend (one torch thread: results can depend on the count)."""
    return {(n, b): load_estimator(n, backend=b) for n in ESTIMATOR_NAMES for b in ("torch", "onnxruntime")}


def _scans(batch: int, seed: int = 0) -> np.ndarray:
    x = (
        np.random.default_rng(seed).uniform(0.2, 11.0, (batch, 128)).astype(np.float32)
    )  # > max range: clipped
    return x[0] if batch == 1 else x


def _eager(est, x: np.ndarray, rng: np.random.Generator | None):
    """``predict`` recomputed on the trained modules (BatchNorm separate, 1-D convolutions), the way it was
    computed before the backends: MC Dropout draws each layer's masks inside the forward, chunk by chunk."""
    xs = torch.from_numpy(np.clip(np.atleast_2d(x), 0, est.max_range)[:, None, :] / est.max_range)
    nets = est.networks
    with torch.no_grad():
        if isinstance(est, MCDropoutEstimator):
            gen = torch.Generator().manual_seed(int(rng.integers(0, 2**63 - 1)))
            means, stds = [], []
            for chunk in xs.split(max(1, MC_CHUNK_PASSES // est.passes)):
                s = nets["h"](chunk.repeat(est.passes, 1, 1), stochastic=True, generator=gen)
                s = s.reshape(est.passes, len(chunk), 1, -1)
                means.append(s.mean(dim=0))
                stds.append(s.std(dim=0).clamp(min=MC_MIN_STD))
            y, u = torch.cat(means), torch.cat(stds)
        else:
            y = nets["h"](xs)
            u = nets["u"](torch.cat([xs, y], dim=1)) if "u" in nets else None
    out = [t[:, 0].numpy().reshape(x.shape) * est.max_range if t is not None else None for t in (y, u)]
    return tuple(out)


@pytest.mark.parametrize("batch", [1, 64])
@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
def test_backends_equal_the_trained_modules(loaded, name, batch):
    x = _scans(batch)
    want = _eager(loaded[(name, "torch")], x, np.random.default_rng(4))
    for backend in ("torch", "onnxruntime"):
        est = loaded[(name, backend)]
        assert est.runs_on == backend
        got = est.predict(x, np.random.default_rng(4))
        for a, b in zip(got, want, strict=True):
            if b is None:
                assert a is None
                continue
            assert a.shape == x.shape and a.dtype == np.float32
            np.testing.assert_allclose(a, b, rtol=0, atol=TOLERANCE * est.max_range, err_msg=backend)


@pytest.mark.parametrize("batch", [1, 90])  # 90 scans: two chunks of MC_CHUNK_PASSES // 50 = 81
def test_mc_dropout_keeps_its_masks_bit_for_bit_on_torch(loaded, batch):
    """The torch backend gives exactly the values of the one-forward-per-chunk torch code it replaced, with
    the rng of the env and with the estimator's own seeded generator (the collision benchmark's)."""
    x = _scans(batch, seed=1)
    fresh = load_estimator("mc_dropout", backend="torch")  # its own generator, seeded 0
    want = _eager_folded_mc(fresh, x, np.random.default_rng(9))
    for a, b in zip(fresh.predict(x, np.random.default_rng(9)), want, strict=True):
        np.testing.assert_array_equal(a, b)
    own = load_estimator("mc_dropout", backend="torch")
    reference = load_estimator("mc_dropout", backend="torch")
    first = own.predict(x)
    reference.seed(0)
    np.testing.assert_array_equal(first[1], _eager_folded_mc(reference, x, None)[1])
    ort = load_estimator("mc_dropout", backend="onnxruntime")
    for a, b in zip(ort.predict(x), first, strict=True):  # the same seed 0: the same masks
        np.testing.assert_allclose(a, b, rtol=0, atol=TOLERANCE * ort.max_range)


def _eager_folded_mc(est: MCDropoutEstimator, x: np.ndarray, rng: np.random.Generator | None):
    """The MC Dropout forward as it was before the backends (folded H, masks drawn inside the forward)."""
    gen = est._generator if rng is None else torch.Generator().manual_seed(int(rng.integers(0, 2**63 - 1)))
    xs = torch.from_numpy(np.clip(np.atleast_2d(x), 0, est.max_range)[:, None, :] / est.max_range)
    net = inference_network(est.networks["h"])
    means, stds = [], []
    with estimators_module.torch_threads(1), torch.inference_mode():
        for chunk in xs.split(max(1, MC_CHUNK_PASSES // est.passes)):
            s = net(chunk.repeat(est.passes, 1, 1), stochastic=True, generator=gen)
            s = s.reshape(est.passes, len(chunk), 1, -1)
            means.append(s.mean(dim=0))
            stds.append(s.std(dim=0).clamp(min=MC_MIN_STD))
    return tuple((torch.cat(t).reshape(x.shape) * est.max_range).numpy() for t in (means, stds))


def test_default_backend_is_onnxruntime_and_auto_falls_back_to_torch(monkeypatch):
    est = load_estimator("laplace")
    assert est.backend == "auto" and est.runs_on == "onnxruntime"
    monkeypatch.setattr(estimators_module, "onnxruntime_available", lambda: False)
    assert est.runs_on == "torch"
    y_hat, u_hat = est.predict(_scans(3))
    assert y_hat.shape == u_hat.shape == (3, 128)
    with pytest.raises(ValueError, match=r"laplace: backend 'onnxruntime' needs the onnxruntime package"):
        est.backend = "onnxruntime"


def test_unknown_backend_is_refused_by_name():
    with pytest.raises(
        ValueError, match=r"laplace\+: backend must be one of auto, onnxruntime, torch, got 'jax'"
    ):
        load_estimator("laplace+", backend="jax")
    est = load_estimator("gaussian")
    with pytest.raises(ValueError, match="got 'cuda'"):
        est.backend = "cuda"
    assert est.backend == "auto"  # unchanged


def test_graphs_are_built_in_memory(tmp_path, monkeypatch):
    """Building and running the onnxruntime sessions writes no file: not in the working folder, not beside
    the package's weights."""
    monkeypatch.chdir(tmp_path)
    shipped = sorted(os.listdir(SHIPPED_WEIGHTS_DIR))
    for name in ("laplace+", "mc_dropout", "hallucination"):
        est = load_estimator(name, backend="onnxruntime")
        est.predict(_scans(2), np.random.default_rng(0))
    assert list(tmp_path.iterdir()) == []
    assert sorted(os.listdir(SHIPPED_WEIGHTS_DIR)) == shipped


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))])
def test_copies_of_a_running_estimator_build_their_own_session(clone):
    est = load_estimator("laplace", backend="onnxruntime")
    x = _scans(4)
    before = est.predict(x)
    twin = clone(est)  # the session cannot be copied; the copy builds its own
    for a, b in zip(twin.predict(x), before, strict=True):
        np.testing.assert_array_equal(a, b)


def test_changing_threads_rebuilds_the_session():
    est = load_estimator("gaussian+", backend="onnxruntime")
    x = _scans(64)
    one = est.predict(x)
    first = est._session
    est.threads = 2
    two = est.predict(x)
    assert est._session is not first
    for a, b in zip(one, two, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=TOLERANCE * est.max_range)


def test_protobuf_varints():
    from uncertnav_env.models.onnx_backend import _field, _varint

    assert _varint(0) == b"\x00" and _varint(1) == b"\x01" and _varint(300) == b"\xac\x02"
    assert _varint(-1) == b"\xff" * 9 + b"\x01"  # int64 two's complement: 10 bytes
    assert _field(2, "ab") == b"\x12\x02ab" and _field(1, 150) == b"\x08\x96\x01"


def test_the_speed_benchmark_writes_its_rows(tmp_path, capsys):
    """``benchmarks/inference_speed.py`` in its smallest form: one row per backend, threads and batch."""
    import json

    import inference_speed

    out = tmp_path / "speed.json"
    inference_speed.main(["--load", "0", "--seconds", "0.01", "--repeats", "1", "--batches", "1,3",
                          "--threads", "1", "--estimators", "laplace", "--backends", "torch,onnxruntime",
                          "--out", str(out)])  # fmt: skip
    data = json.loads(out.read_text())
    rows = data["rows"]
    assert [(r["backend"], r["batch"]) for r in rows] == [("torch", 1), ("torch", 3), ("onnxruntime", 1),
                                                           ("onnxruntime", 3)]  # fmt: skip
    assert all(r["scans_per_s"] > 0 and r["max_abs_diff_m"] < TOLERANCE * 10.0 for r in rows)
    assert data["provenance"]["weights"].keys() == {"laplace.pt"} and data["targets"]
    with pytest.raises(SystemExit) as exit_:
        inference_speed.main(["--backends", "tensorflow", "--out", str(tmp_path / "x.json")])
    assert exit_.value.code == 2
    assert "--backends: unknown tensorflow (known: eager_no_grad" in capsys.readouterr().err


@pytest.mark.timeout(120)
def test_async_fork_after_the_parent_ran_onnxruntime_does_not_hang():
    """onnxruntime's thread pools do not survive fork: a child forked after the parent built a session runs
    its estimator on torch (``backend="auto"``) instead of hanging."""
    import gymnasium as gym

    import uncertnav_env  # noqa: F401

    env = gym.make("UncertNav-v0", uncertainty="laplace")
    env.reset(seed=0)  # a session in this process
    venv = gym.make_vec("UncertNav-v0", 2, vectorization_mode="async", vector_kwargs={"context": "fork"},
                        uncertainty="laplace")  # fmt: skip
    try:
        obs, _ = venv.reset(seed=0)
        obs, *_ = venv.step(np.zeros((2, 2), np.float32))
        assert obs["uncertainty"].shape == (2, 128)
    finally:
        venv.close()
