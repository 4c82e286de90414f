"""Networks, error distributions and estimators (paper sections III-A/B, IV-B)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from uncertnav_env.models import (
    DISTRIBUTIONS,
    ErrorDistribution,
    HallucinationEstimator,
    HallucinationNet,
    HallucinationPlusNet,
    MCDropoutEstimator,
    UncertaintyEstimator,
    UncertaintyNet,
    WeightsFileError,
    get_distribution,
    inference_network,
    load_estimator,
    load_estimator_file,
    register_distribution,
)

MAX_RANGE = 10.0


def _randomise_bn(model: torch.nn.Module, seed: int = 0) -> torch.nn.Module:
    """Give every BatchNorm non-trivial statistics and affine parameters, so folding is really tested."""
    g = torch.Generator().manual_seed(seed)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            n = m.num_features
            m.running_mean.copy_(torch.rand(n, generator=g) - 0.5)
            m.running_var.copy_(torch.rand(n, generator=g) + 0.5)
            m.weight.data.copy_(torch.rand(n, generator=g) + 0.5)
            m.bias.data.copy_(torch.rand(n, generator=g) - 0.5)
    return model.eval()


def _estimators():
    torch.manual_seed(0)
    h = _randomise_bn(HallucinationNet())
    u = _randomise_bn(UncertaintyNet(), 1)
    hd = _randomise_bn(HallucinationNet(dropout=0.5), 2)
    hp = _randomise_bn(HallucinationPlusNet(), 3)
    meta = {"note": "test", "val": {"mae": 0.1}}
    return {
        "hallucination+": HallucinationEstimator({"h": hp}, MAX_RANGE, meta, name="hallucination+"),
        "laplace+": UncertaintyEstimator({"h": hp, "u": u}, MAX_RANGE, "laplace", meta, name="laplace+"),
        "gaussian+": UncertaintyEstimator({"h": hp, "u": u}, MAX_RANGE, "gaussian", meta, name="gaussian+"),
        "hallucination": HallucinationEstimator({"h": h}, MAX_RANGE, meta),
        "gaussian": UncertaintyEstimator({"h": h, "u": u}, MAX_RANGE, "gaussian", meta),
        "laplace": UncertaintyEstimator({"h": h, "u": u}, MAX_RANGE, "laplace", meta),
        "mc_dropout": MCDropoutEstimator({"h": hd}, MAX_RANGE, passes=50, seed=3, metadata=meta),
    }


# --------------------------------------------------------------------------------------------------------
# Networks


@pytest.mark.parametrize("batch", [1, 7])
def test_network_shapes_and_ranges(batch):
    torch.manual_seed(0)
    h, hd, u = HallucinationNet(), HallucinationNet(dropout=0.5), UncertaintyNet()
    x = torch.rand(batch, 1, 128)
    for net in (h, hd):
        for mode in (True, False):
            net.train(mode)
            y = net(x).detach()
            assert y.shape == (batch, 1, 128) and y.dtype == torch.float32
            assert float(y.max()) <= 1.0 and float(y.min()) >= 0.0
    u.eval()
    out = u(torch.rand(batch, 2, 128)).detach()
    assert out.shape == (batch, 1, 128) and out.dtype == torch.float32
    assert float(out.min()) >= u.min_scale


def test_uncertainty_net_layer_sizes_match_paper():
    """Paper III-B: encoder outputs 64x16, 32x32, 16x64, 8x128; decoder 16x64, 32x32, 64x16, 128x1."""
    u = UncertaintyNet().eval()
    sizes = []
    hooks = [
        m.register_forward_hook(lambda _m, _i, o: sizes.append((o.shape[2], o.shape[1])))
        for m in [*u.encoder, *u.decoder, u.head]
    ]
    u(torch.rand(1, 2, 128))
    for hk in hooks:
        hk.remove()
    assert sizes == [(64, 16), (32, 32), (16, 64), (8, 128), (16, 64), (32, 32), (64, 16), (128, 1)]


def test_uncertainty_net_uses_skips():
    """Zeroing the bottleneck must not zero the decoder input: the skips carry the encoder features."""
    u = _randomise_bn(UncertaintyNet())
    with torch.no_grad():
        u.encoder[3][1].weight.zero_()  # the bottleneck BN outputs -1 everywhere, ReLU makes it 0
        u.encoder[3][1].bias.fill_(-1.0)
    out1 = u(torch.rand(2, 2, 128, generator=torch.Generator().manual_seed(0)))
    out2 = u(torch.rand(2, 2, 128, generator=torch.Generator().manual_seed(1)))
    assert not torch.allclose(out1, out2)


def test_bad_network_arguments():
    with pytest.raises(ValueError, match="multiple of 16"):
        HallucinationNet(n_beams=100)
    with pytest.raises(ValueError, match="dropout"):
        HallucinationNet(dropout=1.0)
    with pytest.raises(ValueError, match=r"\(B, 2, 128\)"):
        UncertaintyNet()(torch.rand(1, 1, 128))


@pytest.mark.parametrize("batch", [1, 5])
def test_inference_network_matches_reference(batch):
    """The channels-last copy with folded BN computes the same function as the eval-mode network."""
    h = _randomise_bn(HallucinationNet())
    u = _randomise_bn(UncertaintyNet(), 1)
    x = torch.rand(batch, 1, 128)
    xu = torch.rand(batch, 2, 128)
    with torch.no_grad():
        torch.testing.assert_close(inference_network(h)(x), h(x), atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(inference_network(u)(xu), u(xu), atol=1e-5, rtol=1e-5)


def test_h_plus_shapes_range_and_residual_path():
    """H+ outputs x - relu(d) in [0, 1]: never beyond the laser, and exactly x where the correction is off."""
    net = _randomise_bn(HallucinationPlusNet())
    x = torch.rand(3, 1, 128, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        y = net(x)
        assert y.shape == (3, 1, 128) and float(y.min()) >= 0.0
        assert torch.all(y <= x + 1e-7)
        net.head.bias.fill_(-1e3)  # the correction is <= 0 everywhere: the laser passes through
        torch.testing.assert_close(net(x), x)
        net.head.bias.fill_(1e3)  # a huge correction pulls every beam in to 0
        assert float(net(x).max()) == 0.0


def test_h_plus_uses_skips_and_context():
    """Changing one far beam changes the correction near another (context through the encoder), and with a
    zeroed bottleneck the skips still carry the input."""
    net = _randomise_bn(HallucinationPlusNet())
    seen = []
    net.head.register_forward_hook(lambda _m, _i, out: seen.append(out))
    x = torch.full((1, 1, 128), 0.9)
    x2 = x.clone()
    x2[0, 0, 40] = 0.1
    with torch.no_grad():
        net(x), net(x2)
        assert not torch.allclose(seen[0][0, 0, 60:70], seen[1][0, 0, 60:70])
        net.encoder[3][1].weight.zero_()
        net.encoder[3][1].bias.fill_(-1.0)
        net(x), net(x2)
        assert not torch.allclose(seen[2], seen[3])


def test_h_plus_bad_arguments_and_inference_copy():
    with pytest.raises(ValueError, match="multiple of 16"):
        HallucinationPlusNet(n_beams=100)
    with pytest.raises(ValueError, match="stem"):
        HallucinationPlusNet(stem=0)
    net = _randomise_bn(HallucinationPlusNet())
    x = torch.rand(4, 1, 128)
    with torch.no_grad():
        torch.testing.assert_close(inference_network(net)(x), net(x), atol=1e-5, rtol=1e-5)


def test_registry_names_their_networks_and_bases():
    from uncertnav_env.models import ESTIMATORS, UNCERTAINTY_ESTIMATORS
    from uncertnav_env.models.estimators import NETWORK_CLASSES

    assert {"laplace+", "gaussian+", "hallucination+"} <= set(ESTIMATORS)
    assert {"laplace+", "gaussian+"} <= set(UNCERTAINTY_ESTIMATORS)
    for name, kind in ESTIMATORS.items():
        assert kind.h_class in NETWORK_CLASSES
        if kind.family == "uncertainty":
            base = ESTIMATORS[kind.base]
            assert base.family == "hallucination" and base.h_class == kind.h_class, name
            assert kind.distribution == kind.spline


def test_weights_with_the_wrong_distance_network_are_refused(tmp_path):
    est = _estimators()["laplace"]  # the paper's H inside
    est.name = "laplace+"
    est.save(tmp_path / "laplace+.pt")
    with pytest.raises(
        WeightsFileError, match=r"laplace\+\.pt: networks\.h: laplace\+ needs a HallucinationPlusNet"
    ):
        load_estimator("laplace+", weights_dir=tmp_path)


@pytest.mark.parametrize("name", ["hallucination+", "laplace+", "gaussian+"])
def test_shipped_h_plus_weights_load(name):
    from uncertnav_env.estimator_training.fit import H_PLUS_QUANTILE

    est = load_estimator(name)
    assert est.name == name and type(est.networks["h"]) is HallucinationPlusNet
    assert est.metadata["training"]["train_seconds"] <= 30 * 60
    h_meta = est.metadata if name == "hallucination+" else est.metadata["hallucination"]["metadata"]
    assert h_meta["config"]["quantile"] == H_PLUS_QUANTILE  # the shipped H+ is what uncertnav-train makes


def test_dropout_rate_and_scaling():
    from uncertnav_env.models.networks import _dropout

    ones = torch.ones(200_000)
    out = _dropout(ones, 0.5, torch.Generator().manual_seed(0))
    assert abs(float((out == 0).float().mean()) - 0.5) < 0.01
    assert set(torch.unique(out).tolist()) == {0.0, 2.0}
    out = _dropout(ones, 0.2, torch.Generator().manual_seed(0))
    assert abs(float((out == 0).float().mean()) - 0.2) < 0.01
    assert abs(float(out.mean()) - 1.0) < 0.01


# --------------------------------------------------------------------------------------------------------
# Distributions


def test_gaussian_nll_closed_form():
    """Eq. 3 on hand-computed cases: -ln N(y_hat | y, sigma)."""
    g = get_distribution("gaussian")
    pred = torch.tensor([1.0, 2.5, 0.0])
    target = torch.tensor([1.0, 2.0, 1.0])
    sigma = torch.tensor([1.0, 0.5, 2.0])
    expected = [
        0.5 * math.log(2 * math.pi),  # z = 0, sigma = 1
        0.5 * math.log(2 * math.pi * 0.25) + 0.5,  # z = 1
        0.5 * math.log(2 * math.pi * 4.0) + 0.125,  # z = 0.5
    ]
    torch.testing.assert_close(-g.log_likelihood(pred, target, sigma), torch.tensor(expected))
    torch.testing.assert_close(g.nll(pred, target, sigma), torch.tensor(sum(expected) / 3))


def test_laplace_nll_closed_form():
    """Eq. 4 on hand-computed cases: ln 2b + |y_hat - y| / b."""
    lap = get_distribution("laplace")
    pred = torch.tensor([1.0, 2.5, 0.0])
    target = torch.tensor([1.0, 2.0, 1.0])
    b = torch.tensor([1.0, 0.5, 2.0])
    expected = [math.log(2.0), math.log(1.0) + 1.0, math.log(4.0) + 0.5]
    torch.testing.assert_close(-lap.log_likelihood(pred, target, b), torch.tensor(expected))
    torch.testing.assert_close(lap.nll(pred, target, b), torch.tensor(sum(expected) / 3))


@pytest.mark.parametrize("name", ["gaussian", "laplace"])
def test_cdf_quantile_and_intervals(name):
    d = get_distribution(name)
    loc, scale = torch.tensor([0.5, -1.0]), torch.tensor([0.2, 3.0])
    for p in (0.05, 0.25, 0.5, 0.75, 0.95):
        q = d.quantile(p, loc, scale)
        torch.testing.assert_close(d.cdf(q, loc, scale), torch.full((2,), p), atol=1e-5, rtol=0)
    # The density integrates to the cdf (trapezoid on a fine grid).
    grid = torch.linspace(-3.0, 2.0, 200_001, dtype=torch.float64)
    pdf = torch.exp(d.log_likelihood(grid, torch.tensor(0.0, dtype=torch.float64), torch.tensor(0.7)))
    area = torch.trapezoid(pdf, grid)
    ref = d.cdf(torch.tensor(2.0), torch.tensor(0.0), torch.tensor(0.7)) - d.cdf(
        torch.tensor(-3.0), torch.tensor(0.0), torch.tensor(0.7)
    )
    assert abs(float(area) - float(ref)) < 1e-6
    lo, hi = d.central_interval(0.9, loc, scale)
    torch.testing.assert_close(d.cdf(hi, loc, scale) - d.cdf(lo, loc, scale), torch.full((2,), 0.9))
    with pytest.raises(ValueError, match="level"):
        d.central_interval(1.0, loc, scale)


def test_known_quantiles():
    one, zero = torch.tensor(1.0), torch.tensor(0.0)
    assert abs(float(get_distribution("gaussian").quantile(0.975, zero, one)) - 1.959964) < 1e-5
    assert abs(float(get_distribution("laplace").quantile(0.75, zero, one)) - math.log(2.0)) < 1e-6


def test_registry_round_trip():
    assert {"gaussian", "laplace"} <= set(DISTRIBUTIONS)

    @register_distribution
    class Logistic(ErrorDistribution):
        name = "test_logistic"

        def log_likelihood(self, value, loc, scale):
            z = (value - loc) / scale
            return -z - torch.log(scale) - 2 * torch.nn.functional.softplus(-z)

        def cdf(self, value, loc, scale):
            return torch.sigmoid((value - loc) / scale)

        def quantile(self, prob, loc, scale):
            prob = torch.as_tensor(prob, dtype=loc.dtype)
            return loc + scale * torch.logit(prob)

    try:
        d = get_distribution("test_logistic")
        assert isinstance(d, Logistic)
        # A registered distribution is usable by the estimators' machinery, e.g. central intervals.
        lo, hi = d.central_interval(0.5, torch.tensor(0.0), torch.tensor(1.0))
        assert abs(float(hi) - math.log(3.0)) < 1e-6 and abs(float(lo) + math.log(3.0)) < 1e-6
        with pytest.raises(ValueError, match="already registered"):
            register_distribution(Logistic)
    finally:
        del DISTRIBUTIONS["test_logistic"]
    with pytest.raises(KeyError, match="test_logistic.*registered: gaussian, laplace"):
        get_distribution("test_logistic")


# --------------------------------------------------------------------------------------------------------
# Estimators


ALL_NAMES = ["hallucination", "gaussian", "laplace", "mc_dropout", "hallucination+", "gaussian+", "laplace+"]


@pytest.mark.parametrize("name", ALL_NAMES)
@pytest.mark.parametrize("shape", [(128,), (1, 128), (9, 128)])
def test_estimator_predict_shapes(name, shape):
    est = _estimators()[name]
    x = np.random.default_rng(0).uniform(0, 12.0, shape)  # beyond max range: clipped
    y_hat, u_hat = est.predict(x)
    assert y_hat.shape == shape and y_hat.dtype == np.float32
    assert np.all((y_hat >= 0) & (y_hat <= MAX_RANGE))
    if name.startswith("hallucination"):
        assert u_hat is None
    else:
        assert u_hat.shape == shape and u_hat.dtype == np.float32 and np.all(u_hat > 0)


def test_estimator_matches_network_and_scales_to_metres():
    est = _estimators()["laplace"]
    x = np.random.default_rng(1).uniform(0, MAX_RANGE, (4, 128)).astype(np.float32)
    xs = torch.from_numpy(x / MAX_RANGE).unsqueeze(1)
    with torch.no_grad():
        y = est.networks["h"](xs)
        u = est.networks["u"](torch.cat([xs, y], dim=1))
    y_hat, u_hat = est.predict(x)
    np.testing.assert_allclose(y_hat, y[:, 0].numpy() * MAX_RANGE, atol=1e-4)
    np.testing.assert_allclose(u_hat, u[:, 0].numpy() * MAX_RANGE, rtol=1e-4, atol=1e-5)
    # One scan alone gives the same answer as in a batch (eval mode: no batch statistics).
    np.testing.assert_allclose(est.predict(x[2])[0], y_hat[2], atol=1e-5)


def test_estimator_restores_thread_count():
    before = torch.get_num_threads()
    _estimators()["gaussian"].predict(np.full(128, 3.0))
    assert torch.get_num_threads() == before


def test_estimator_bad_input():
    est = _estimators()["gaussian"]
    with pytest.raises(ValueError, match="N = 128"):
        est.predict(np.zeros(100))
    with pytest.raises(ValueError, match="NaN"):
        est.predict(np.full(128, np.nan))


def test_mc_dropout_stochastic_and_seeded():
    est = _estimators()["mc_dropout"]
    x = np.random.default_rng(2).uniform(0.5, MAX_RANGE, 128)
    y1, u1 = est.predict(x)
    y2, u2 = est.predict(x)
    assert not np.array_equal(y1, y2)  # the generator advances: new masks each call
    assert np.all(u1 > 0) and float(np.median(u1)) > 1e-3  # the 50 passes differ from one another
    est.seed(3)
    np.testing.assert_array_equal(est.predict(x)[0], y1)  # same seed, same result
    a = est.predict(x, rng=np.random.default_rng(7))
    b = est.predict(x, rng=np.random.default_rng(7))
    c = est.predict(x, rng=np.random.default_rng(8))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


@pytest.fixture
def one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("backend", ["torch", "onnxruntime"])
def test_mc_dropout_matches_unbatched_reference(monkeypatch, one_torch_thread, backend):
    """The batched ``passes x B`` forward (BN folded, one mask draw per layer) gives, per scan, exactly the
    mean and std of ``passes`` separate single-scan passes of the plain eval-mode H_D with the same masks;
    and each scan of a batch gets masks of its own (two copies of one scan get different estimates)."""
    from uncertnav_env.models import estimators
    from uncertnav_env.models.networks import dropout_scale

    est = _estimators()["mc_dropout"]
    est.backend = backend
    rng = np.random.default_rng(3)
    x = rng.uniform(0.5, MAX_RANGE, (3, 128))
    x[1] = x[0]  # the same scan twice: equal results would mean shared masks
    masks: list[torch.Tensor] = []
    original = estimators.dropout_keep

    def recording(shape, p, generator):
        keep = original(shape, p, generator)
        masks.append(keep * dropout_scale(p))  # the factors, as keep * 1 / (1 - p)
        return keep

    monkeypatch.setattr(estimators, "dropout_keep", recording)
    y_hat, u_hat = est.predict(x, rng=np.random.default_rng(0))
    passes, batch = est.passes, len(x)
    assert all(m.shape[0] == passes * batch for m in masks)

    net = est.networks["h"].eval()
    layers = [*net.encoder, *net.decoder]
    ref = np.empty((passes, batch, 128))
    with torch.no_grad():
        for p in range(passes):
            for b in range(batch):
                h = torch.from_numpy((x[b] / MAX_RANGE).astype(np.float32)).reshape(1, 1, 128)
                for i, layer in enumerate(layers):
                    h = torch.relu(layer(h))
                    if i < len(layers) - 1:
                        h = h * masks[i][p * batch + b]  # pass-major: chunk.repeat(passes, 1, 1)
                ref[p, b] = h.clamp(max=1.0).numpy().ravel() * MAX_RANGE
    np.testing.assert_allclose(y_hat, ref.mean(axis=0), atol=1e-4)
    np.testing.assert_allclose(u_hat, np.maximum(ref.std(axis=0, ddof=1), 1e-4 * MAX_RANGE), atol=1e-4)

    assert not np.allclose(y_hat[0], y_hat[1]) and not np.allclose(u_hat[0], u_hat[1])
    first = masks[0].reshape(passes, batch, -1) > 0
    same_pass_other_scan = (first[:, 0] == first[:, 1]).float().mean().item()
    same_scan_other_pass = (first[0, 0] == first[1, 0]).float().mean().item()
    assert 0.45 < same_pass_other_scan < 0.55 and 0.4 < same_scan_other_pass < 0.6  # independent, p = 0.5


@pytest.mark.parametrize("name", ALL_NAMES)
def test_save_load_round_trip(tmp_path, name):
    est = _estimators()[name]
    est.save(tmp_path / f"{name}.pt")
    loaded = load_estimator(name, weights_dir=tmp_path)
    assert type(loaded) is type(est) and loaded.name == name
    assert loaded.max_range == MAX_RANGE and loaded.n_beams == 128
    assert loaded.metadata == {"note": "test", "val": {"mae": 0.1}}
    x = np.random.default_rng(4).uniform(0, MAX_RANGE, (3, 128))
    kw = {"rng": np.random.default_rng(5)}
    a = est.predict(x, **kw)
    b = loaded.predict(x, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a[0], b[0])
    if a[1] is not None:
        np.testing.assert_array_equal(a[1], b[1])
    assert loaded.distribution == est.distribution
    # weights_only loading is what load_estimator uses: the file must load that way by itself too.
    data = torch.load(tmp_path / f"{name}.pt", weights_only=True)
    assert data["format"] == "uncertnav-estimator"


def test_missing_and_corrupt_weights_name_the_file(tmp_path):
    with pytest.raises(WeightsFileError, match=r"gaussian\.pt: weights file not found"):
        load_estimator("gaussian", weights_dir=tmp_path)
    bad = tmp_path / "laplace.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(WeightsFileError, match=r"laplace\.pt: not a readable weights file"):
        load_estimator("laplace", weights_dir=tmp_path)
    good = tmp_path / "good.pt"
    _estimators()["laplace"].save(good)
    raw = good.read_bytes()
    (tmp_path / "truncated.pt").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(WeightsFileError, match=r"truncated\.pt"):
        load_estimator_file(tmp_path / "truncated.pt")
    data = torch.load(good, weights_only=True)
    data["networks"]["u"]["state"].pop("head.weight")
    torch.save(data, tmp_path / "incomplete.pt")
    with pytest.raises(WeightsFileError, match=r"incomplete\.pt: networks\.u: cannot build UncertaintyNet"):
        load_estimator_file(tmp_path / "incomplete.pt")
    # A file holding another estimator than its name says.
    _estimators()["gaussian"].save(tmp_path / "hallucination.pt")
    with pytest.raises(WeightsFileError, match="holds estimator 'gaussian'"):
        load_estimator("hallucination", weights_dir=tmp_path)
    with pytest.raises(ValueError, match="unknown estimator 'bogus'"):
        load_estimator("bogus", weights_dir=tmp_path)


def test_metadata_must_be_json():
    h = HallucinationNet()
    with pytest.raises(TypeError):
        HallucinationEstimator({"h": h}, MAX_RANGE, {"bad": np.float32(1.0)})
