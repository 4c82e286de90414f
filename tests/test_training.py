"""Training pipeline on a tiny dataset (the shipped quality is measured by benchmarks/loglikelihood.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from uncertnav_env.estimator_training.collect import (
    VALIDATION_FLOORS,
    collect_split,
    load_dataset,
    save_dataset,
)
from uncertnav_env.estimator_training.driver import DriveConfig
from uncertnav_env.estimator_training.fit import (
    MODEL_DEFAULTS,
    TrainConfig,
    rmsle,
    split_segments,
    train_model,
)
from uncertnav_env.models import load_estimator
from uncertnav_env.world.loader import load_world

CONFIG = TrainConfig(epochs=3, batch_size=16, patience=10)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    room = load_world("teaching_room")
    data = collect_split(
        "train", [("teaching_room", lambda: room, 160)], seed=0, drive=DriveConfig(segment_scans=20)
    )
    out = tmp_path_factory.mktemp("data")
    save_dataset(data, out / "train.npz")
    return out


@pytest.fixture(scope="module")
def weights(data_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("weights")
    meta = {
        name: train_model(name, data_dir, out / f"{name}.pt", seed=0, config=CONFIG, show_progress=False)
        for name in ("hallucination", "laplace", "mc_dropout", "hallucination+", "laplace+")
    }
    return out, meta


def test_rmsle_closed_form():
    pred, target = torch.tensor([0.0, 1.0]), torch.tensor([1.0, 1.0])
    assert abs(float(rmsle(pred, target)) - np.log(2.0) / np.sqrt(2.0)) < 1e-6


def test_h_plus_loss_is_the_pinball_loss_of_its_quantile():
    from uncertnav_env.estimator_training.fit import _plus_loss

    target = torch.tensor([[[0.2, 0.6, 1.0]]])
    for q in (0.5, 0.24):
        loss = _plus_loss(q)

        def net(x):
            return torch.full_like(x, 0.6)

        # below the estimate: (1 - q) per unit, above it: q per unit (flips keep a constant output constant)
        expected = ((1 - q) * 0.4 + q * 0.4) / 3
        assert float(loss(net, (target, target), torch.Generator().manual_seed(0))) == pytest.approx(expected)
    # the minimiser of the pinball loss is the q-quantile: 0.24 of samples below a constant estimate
    samples = torch.linspace(0.0, 1.0, 1001).reshape(1, 1, -1)
    estimates = torch.linspace(0.0, 1.0, 101)
    losses = [
        float(_plus_loss(0.24)(lambda x, e=e: torch.full_like(x, float(e)), (samples, samples), None))
        for e in estimates
    ]
    assert float(estimates[int(np.argmin(losses))]) == pytest.approx(0.24, abs=0.011)


def test_h_plus_defaults_to_about_half_the_vote_balance_quantile():
    from uncertnav_env.estimator_training.fit import H_PLUS_QUANTILE
    from uncertnav_env.mapping.uncertainty_map import vote_balance_quantile

    q = vote_balance_quantile()
    assert q == pytest.approx(np.log(3) / (np.log(3) + np.log(0.97 / 0.03)))
    assert MODEL_DEFAULTS["hallucination+"].quantile == H_PLUS_QUANTILE == pytest.approx(q / 2, abs=0.001)
    assert MODEL_DEFAULTS["hallucination"].quantile == 0.5
    assert vote_balance_quantile((0.1, 0.9)) > q  # a milder free vote tolerates more misses
    for bad in (0.0, 1.0, 1.5):
        with pytest.raises(ValueError, match="TrainConfig.quantile"):
            TrainConfig(quantile=bad)


def test_split_is_by_whole_segments_and_disjoint(data_dir):
    data = load_dataset(data_dir / "train.npz")
    parts = split_segments(data, 0.1, seed=0)
    seen = [set(data.segment[idx]) for idx in parts.values()]
    assert all(a.isdisjoint(b) for i, a in enumerate(seen) for b in seen[i + 1 :])
    assert sum(len(v) for v in parts.values()) == len(data)
    assert all(len(v) > 0 for v in parts.values())
    again = split_segments(data, 0.1, seed=0)
    assert all(np.array_equal(parts[k], again[k]) for k in parts)


@pytest.mark.parametrize("name", ["hallucination", "laplace", "mc_dropout", "hallucination+", "laplace+"])
def test_loss_decreases_and_file_loads(weights, name):
    out, meta = weights
    history = meta[name]["training"]["history"]
    assert len(history) == CONFIG.epochs
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    est = load_estimator(name, weights_dir=out)
    assert est.metadata == meta[name]
    assert est.metadata["config"]["epochs"] == CONFIG.epochs
    assert est.metadata["data"]["scans"] == 160
    y_hat, u_hat = est.predict(np.full((2, 128), 4.0))
    assert y_hat.shape == (2, 128) and np.all(np.isfinite(y_hat))
    if not name.startswith("hallucination"):
        assert np.all(u_hat > 0)


@pytest.fixture(scope="module")
def validation_scans():
    """200 seeded scans on each validation floor (never trained on), with their true distances."""
    return [
        collect_split(split, [(floor, lambda f=floor: load_world(f), 200)], seed=0)
        for split, floor in VALIDATION_FLOORS.items()
    ]


@pytest.mark.parametrize(("h_name", "u_name"), [("hallucination", "laplace"), ("hallucination+", "laplace+")])
def test_uncertainty_model_bundles_its_trained_h(weights, validation_scans, h_name, u_name):
    """A U model's file carries the H it was trained on: its y-hat is that H's, bit for bit, on real scans (the
    tiny models trained here and the shipped ones). The shipped H is far closer to the truth than the laser
    where the laser misses the obstacle (x > y + 0.05 m), and closer on all beams: on both validation sets,
    benchmarks/results/loglikelihood.json records 0.21 (H) and 0.13-0.14 (H+) times the laser's error there."""
    out, _ = weights
    x = np.concatenate([data.x for data in validation_scans])
    for weights_dir in (out, None):  # the tiny models trained here, then the shipped ones
        h, u = (load_estimator(name, weights_dir=weights_dir) for name in (h_name, u_name))
        np.testing.assert_array_equal(u.predict(x)[0], h.predict(x)[0])
    assert load_estimator(u_name, weights_dir=out).metadata["hallucination"]["path"].endswith(f"{h_name}.pt")
    shipped = load_estimator(h_name)
    for data in validation_scans:
        missed = data.x > data.y + 0.05
        error, laser_error = np.abs(shipped.predict(data.x)[0] - data.y), np.abs(data.x - data.y)
        assert 0.1 < missed.mean() < 0.9, data.metadata["worlds"]
        assert error[missed].mean() < 0.5 * laser_error[missed].mean(), data.metadata["worlds"]
        assert error.mean() < laser_error.mean(), data.metadata["worlds"]


def test_learning_rate_is_cut_on_a_plateau_and_early_stopping_is_recorded(data_dir, tmp_path):
    """With a plateau of 1 epoch allowed, every epoch that does not improve cuts the rate by lr_decay."""
    config = TrainConfig(epochs=6, batch_size=16, patience=2, lr=5.0, lr_decay=0.5, decay_patience=1)
    meta = train_model("hallucination+", data_dir, tmp_path / "h.pt", config=config, show_progress=False)
    t = meta["training"]
    lrs = [h["lr"] for h in t["history"]]
    best = t["best_epoch"]
    assert lrs[0] == 5.0 and all(b <= a for a, b in zip(lrs, lrs[1:], strict=False))
    assert len(lrs) == min(6, best + 2)  # patience 2 after the best epoch
    if len(lrs) > best + 1:
        assert lrs[best + 1] == lrs[best] * 0.5
        assert t["stopped_by"] == "patience"


def test_u_fits_on_a_capped_number_of_whole_segments(data_dir, tmp_path, weights):
    out, _ = weights
    config = TrainConfig(epochs=1, batch_size=16, max_fit_scans=60)
    meta = train_model(
        "laplace",
        data_dir,
        tmp_path / "laplace.pt",
        config=config,
        h_path=out / "hallucination.pt",
        show_progress=False,
    )
    fitted = meta["training"]["fit_scans"]
    assert 0 < fitted <= 60 and fitted % 20 == 0  # whole 20-scan segments
    assert meta["config"]["max_fit_scans"] == 60


def test_model_defaults_cover_every_estimator_and_fit_the_budget():
    from uncertnav_env.models import ESTIMATOR_NAMES

    assert set(MODEL_DEFAULTS) == set(ESTIMATOR_NAMES)
    assert all(c.max_minutes <= 30 for c in MODEL_DEFAULTS.values())


def test_training_is_seeded(data_dir, weights, tmp_path):
    _, meta = weights
    again = train_model(
        "hallucination", data_dir, tmp_path / "h.pt", seed=0, config=CONFIG, show_progress=False
    )
    assert again["training"]["history"] == meta["hallucination"]["training"]["history"]


def test_bad_arguments(data_dir, tmp_path):
    with pytest.raises(ValueError, match="unknown model 'bogus'"):
        train_model("bogus", data_dir, tmp_path / "x.pt")
    with pytest.raises(ValueError, match="holdout"):
        TrainConfig(holdout=0.7)
    with pytest.raises(ValueError, match="TrainConfig.lr_decay"):
        TrainConfig(lr_decay=0.0)
    with pytest.raises(ValueError, match="TrainConfig.max_fit_scans"):
        TrainConfig(max_fit_scans=0)
    with pytest.raises(ValueError, match="TrainConfig.decay_patience"):
        TrainConfig(decay_patience=1.5)
    with pytest.raises(ValueError, match="train.npz: dataset file not found"):
        train_model("hallucination", tmp_path, tmp_path / "x.pt")
