"""Training pipeline on a tiny dataset (the shipped quality is measured by benchmarks/loglikelihood.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from uncertnav_env.data import DriveConfig, collect_split, load_dataset, save_dataset
from uncertnav_env.models import load_estimator
from uncertnav_env.training import TrainConfig, rmsle, split_segments, train_model
from uncertnav_env.world import load_world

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
        for name in ("hallucination", "laplace", "mc_dropout")
    }
    return out, meta


def test_rmsle_closed_form():
    pred, target = torch.tensor([0.0, 1.0]), torch.tensor([1.0, 1.0])
    assert abs(float(rmsle(pred, target)) - np.log(2.0) / np.sqrt(2.0)) < 1e-6


def test_split_is_by_whole_segments_and_disjoint(data_dir):
    data = load_dataset(data_dir / "train.npz")
    parts = split_segments(data, 0.1, seed=0)
    seen = [set(data.segment[idx]) for idx in parts.values()]
    assert all(a.isdisjoint(b) for i, a in enumerate(seen) for b in seen[i + 1 :])
    assert sum(len(v) for v in parts.values()) == len(data)
    assert all(len(v) > 0 for v in parts.values())
    again = split_segments(data, 0.1, seed=0)
    assert all(np.array_equal(parts[k], again[k]) for k in parts)


@pytest.mark.parametrize("name", ["hallucination", "laplace", "mc_dropout"])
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
    if name != "hallucination":
        assert np.all(u_hat > 0)


def test_uncertainty_model_bundles_the_trained_h(weights):
    out, _ = weights
    h = load_estimator("hallucination", weights_dir=out)
    lap = load_estimator("laplace", weights_dir=out)
    x = np.random.default_rng(0).uniform(0.3, 10.0, (3, 128))
    np.testing.assert_array_equal(lap.predict(x)[0], h.predict(x)[0])
    assert lap.metadata["hallucination"]["path"].endswith("hallucination.pt")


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
    with pytest.raises(ValueError, match="train.npz: dataset file not found"):
        train_model("hallucination", tmp_path, tmp_path / "x.pt")
