"""Training of H, H_D (MC Dropout) and U (Gaussian / Laplace) on a collected scan dataset.

:func:`train_model` trains one of the four shipped estimators from ``<data_dir>/train.npz`` and writes its
weights file (:mod:`uncertnav_env.models.estimators`) atomically:

================  =====================================================================================
``hallucination`` H (docs/design.md section 2): RMSLE on values scaled by the max range, target ``min(x, y)``,
                  random mirror flip (p = 0.5), Adam lr 1e-3, batch 32.
``mc_dropout``    H_D: the same with dropout 0.5 after every hidden convolutional layer (paper IV-B).
``gaussian``      U (paper III-B): input ``[x, H(x)]`` of the trained H, negative log-likelihood of eq. 3
``laplace``       (resp. eq. 4) of ``H(x)`` centred on the true ``y``, Adam lr 1e-4, batch 32. The file
                  bundles that H, so H and U always travel together.
================  =====================================================================================

Leak-free model selection: the validation sets ``val2f`` / ``val3f`` are never read here. The training
scans are split by whole trajectory segments (seeded) into a fitting part (80 %), H's hold-out (10 %) and U's
hold-out (10 %). H and H_D fit on the fitting part and keep the epoch with the best loss on H's hold-out. U is
trained, like the paper's U on H's merged train and test sets (section IV-A), on H's outputs over the fitting
part *and* H's hold-out, so it sees both the small errors H makes on data it was fitted to and the larger
ones on unseen data; it keeps the epoch with the best NLL on U's hold-out, which H never saw. Training stops
early after ``patience`` epochs without improvement or when the next epoch would exceed ``max_minutes``.
Seeded: same seed, data, thread count and machine -> the same weights.
"""

from __future__ import annotations

import copy
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from uncertnav_env.data import ScanDataset, load_dataset
from uncertnav_env.models.distributions import get_distribution
from uncertnav_env.models.estimators import (
    WEIGHTS_DIR,
    Estimator,
    HallucinationEstimator,
    MCDropoutEstimator,
    UncertaintyEstimator,
    load_estimator_file,
    torch_threads,
)
from uncertnav_env.models.networks import HallucinationNet, UncertaintyNet
from uncertnav_env.models.registry import ESTIMATOR_NAMES

MODEL_NAMES = ESTIMATOR_NAMES


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings; ``lr = None`` takes the paper's value for the model (H 1e-3, U 1e-4)."""

    epochs: int = 40
    batch_size: int = 32
    lr: float | None = None
    patience: int = 6
    """Epochs without hold-out improvement before stopping."""
    max_minutes: float = 8.0
    """Wall-clock budget [min]; no epoch is started that would end beyond it."""
    holdout: float = 0.1
    """Fraction of training segments in each of H's and U's hold-outs."""
    dropout: float = 0.5
    """Dropout rate of H_D."""
    mc_passes: int = 50
    threads: int = 1
    """torch intra-op threads during training."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "patience", "mc_passes", "threads"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"TrainConfig.{name}: expected an integer >= 1, got {getattr(self, name)!r}")
        if not 0.0 < self.holdout < 0.5:
            raise ValueError(f"TrainConfig.holdout: expected a fraction in (0, 0.5), got {self.holdout}")
        if self.lr is not None and not self.lr > 0:
            raise ValueError(f"TrainConfig.lr: expected a positive learning rate, got {self.lr}")
        if not self.max_minutes > 0:
            raise ValueError(f"TrainConfig.max_minutes: expected a positive number, got {self.max_minutes}")


def rmsle(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Root mean squared logarithmic error on scaled values (docs/design.md section 2)."""
    return torch.sqrt(torch.mean((torch.log1p(pred) - torch.log1p(target)) ** 2))


def split_segments(data: ScanDataset, holdout: float, seed: int) -> dict[str, np.ndarray]:
    """Scan indices of the ``fit``, ``h_holdout`` and ``u_holdout`` parts, by whole segments (seeded)."""
    segments = np.unique(data.segment)
    if len(segments) < 3:
        raise ValueError(f"need at least 3 trajectory segments to hold out data, got {len(segments)}")
    perm = np.random.default_rng(seed).permutation(segments)
    k = max(1, round(holdout * len(segments)))
    parts = {"h_holdout": perm[:k], "u_holdout": perm[k : 2 * k], "fit": perm[2 * k :]}
    return {name: np.flatnonzero(np.isin(data.segment, segs)) for name, segs in parts.items()}


def _scaled(a: np.ndarray, max_range: float) -> torch.Tensor:
    return torch.from_numpy(np.clip(a, 0.0, max_range).astype(np.float32) / np.float32(max_range)).unsqueeze(
        1
    )


def _fit(
    net: nn.Module,
    loss_fn: Callable[[nn.Module, tuple[torch.Tensor, ...], torch.Generator | None], torch.Tensor],
    train: tuple[torch.Tensor, ...],
    holdout: tuple[torch.Tensor, ...],
    config: TrainConfig,
    lr: float,
    seed: int,
    desc: str,
    show_progress: bool,
) -> dict[str, Any]:
    """Adam on minibatches with best-on-hold-out selection; ``net`` ends with the best state."""
    from tqdm import tqdm

    opt = torch.optim.Adam(net.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    n = len(train[0])
    best, best_state, best_epoch, history = math.inf, copy.deepcopy(net.state_dict()), 0, []
    start = time.perf_counter()
    steps_per_epoch = math.ceil(n / config.batch_size)
    with tqdm(
        total=config.epochs * steps_per_epoch, desc=desc, unit="batch", disable=not show_progress
    ) as bar:
        for epoch in range(1, config.epochs + 1):
            net.train()
            perm = torch.randperm(n, generator=gen)
            running = 0.0
            for i in range(steps_per_epoch):
                idx = perm[i * config.batch_size : (i + 1) * config.batch_size]
                if len(idx) < 2:  # BatchNorm needs two samples
                    continue
                loss = loss_fn(net, tuple(t[idx] for t in train), gen)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                running += loss.item()
                bar.update(1)
            net.eval()
            with torch.no_grad():
                held = float(
                    np.mean(
                        [
                            float(loss_fn(net, tuple(t[j : j + 4096] for t in holdout), None))
                            for j in range(0, len(holdout[0]), 4096)
                        ]
                    )
                )
            history.append({"epoch": epoch, "train_loss": running / steps_per_epoch, "holdout_loss": held})
            bar.set_postfix(
                train=f"{running / steps_per_epoch:.4f}", holdout=f"{held:.4f}", best=f"{min(best, held):.4f}"
            )
            if held < best:
                best, best_state, best_epoch = held, copy.deepcopy(net.state_dict()), epoch
            elapsed = time.perf_counter() - start
            if (
                epoch - best_epoch >= config.patience
                or elapsed * (epoch + 1) / epoch > config.max_minutes * 60
            ):
                break
    net.load_state_dict(best_state)
    net.eval()
    return {
        "epochs_run": len(history),
        "best_epoch": best_epoch,
        "best_holdout_loss": best,
        "history": history,
        "train_seconds": round(time.perf_counter() - start, 1),
        "lr": lr,
    }


def _hallucination_loss(net, batch, gen):
    """RMSLE against min(x, y) (scaled); with ``gen``, random mirror flip of each scan (p = 0.5)."""
    x, target = batch
    if gen is not None:
        flip = torch.rand(len(x), 1, 1, generator=gen) < 0.5
        x = torch.where(flip, x.flip(-1), x)
        target = torch.where(flip, target.flip(-1), target)
    return rmsle(net(x), target)


def _uncertainty_loss(distribution: str):
    dist = get_distribution(distribution)

    def loss(net, batch, gen):
        x, y_hat, y = batch
        return dist.nll(y_hat, y, net(torch.cat([x, y_hat], dim=1)))

    return loss


def _predict_scaled(
    estimator: Estimator, x: np.ndarray, batch: int = 2048
) -> tuple[np.ndarray, np.ndarray | None]:
    ys, us = [], []
    for i in range(0, len(x), batch):
        y, u = estimator.predict(x[i : i + batch])
        ys.append(y)
        us.append(u)
    return np.concatenate(ys), (None if us[0] is None else np.concatenate(us))


def _figures(est: Estimator, data: ScanDataset) -> dict[str, float]:
    """Hold-out figures in metres: MAE of y-hat and of x vs y, and the mean log-likelihood of y-hat."""
    y_hat, u_hat = _predict_scaled(est, data.x)
    out = {
        "scans": len(data),
        "mae_y_hat_m": float(np.mean(np.abs(y_hat - data.y))),
        "mae_x_m": float(np.mean(np.abs(data.x - data.y))),
    }
    if u_hat is not None:
        dist = get_distribution(est.distribution)
        ll = dist.log_likelihood(torch.from_numpy(y_hat), torch.from_numpy(data.y), torch.from_numpy(u_hat))
        out["mean_log_likelihood_m"] = float(ll.mean())
    return out


def train_model(
    name: str,
    data_dir: os.PathLike[str] | str,
    out_path: os.PathLike[str] | str,
    seed: int = 0,
    epochs: int | None = None,
    config: TrainConfig | None = None,
    h_path: os.PathLike[str] | str | None = None,
    show_progress: bool = True,
) -> dict[str, Any]:
    """Train estimator ``name`` on ``<data_dir>/train.npz`` and write its weights to ``out_path``.

    ``epochs`` overrides ``config.epochs``. U models need the trained H: ``h_path`` (default:
    ``hallucination.pt`` beside ``out_path`` if it exists, else the shipped one). Returns the metadata
    stored in the file (configuration, data, training history, hold-out figures).
    """
    if name not in MODEL_NAMES:
        raise ValueError(f"unknown model {name!r} (known: {', '.join(MODEL_NAMES)})")
    config = config or TrainConfig()
    if epochs is not None:
        config = TrainConfig(**{**asdict(config), "epochs": epochs})
    data_path = Path(data_dir) / "train.npz"
    data = load_dataset(data_path)
    if data.metadata["split"] != "train":
        raise ValueError(f"{data_path}: expected the 'train' split, got {data.metadata['split']!r}")
    max_range, n_beams = data.max_range, data.x.shape[1]
    parts = split_segments(data, config.holdout, seed)
    torch.manual_seed(seed)
    meta: dict[str, Any] = {
        "model": name,
        "seed": seed,
        "config": asdict(config),
        "data": {
            "path": str(data_path),
            "scans": len(data),
            "dataset_seed": data.metadata.get("seed"),
            "worlds": [w["name"] for w in data.metadata["worlds"]],
            "parts": {k: int(len(v)) for k, v in parts.items()},
            "lidar": data.metadata["lidar"],
        },
    }
    with torch_threads(config.threads):
        if name in ("hallucination", "mc_dropout"):
            net = HallucinationNet(n_beams, dropout=config.dropout if name == "mc_dropout" else 0.0)
            target = np.minimum(data.x, data.y)
            tensors = (_scaled(data.x, max_range), _scaled(target, max_range))
            fit, held = parts["fit"], parts["h_holdout"]
            meta["training"] = _fit(
                net,
                _hallucination_loss,
                tuple(t[fit] for t in tensors),
                tuple(t[held] for t in tensors),
                config,
                config.lr or 1e-3,
                seed,
                f"train {name}",
                show_progress,
            )
            meta["holdout_split"] = "h_holdout"
            if name == "hallucination":
                est: Estimator = HallucinationEstimator({"h": net}, max_range)
            else:
                est = MCDropoutEstimator({"h": net}, max_range, passes=config.mc_passes, seed=seed)
        else:
            h_file = Path(h_path) if h_path else Path(out_path).with_name("hallucination.pt")
            if h_path is None and not h_file.is_file():
                h_file = WEIGHTS_DIR / "hallucination.pt"
            h_est = load_estimator_file(h_file)
            if h_est.name != "hallucination" or h_est.max_range != max_range or h_est.n_beams != n_beams:
                raise ValueError(
                    f"{h_file}: not a hallucination estimator for {n_beams} beams, {max_range} m"
                )
            y_hat = _predict_scaled(h_est, data.x)[0]
            tensors = (_scaled(data.x, max_range), _scaled(y_hat, max_range), _scaled(data.y, max_range))
            fit = np.concatenate([parts["fit"], parts["h_holdout"]])
            held = parts["u_holdout"]
            net = UncertaintyNet(n_beams)
            meta["training"] = _fit(
                net,
                _uncertainty_loss(name),
                tuple(t[fit] for t in tensors),
                tuple(t[held] for t in tensors),
                config,
                config.lr or 1e-4,
                seed,
                f"train {name}",
                show_progress,
            )
            meta["holdout_split"] = "u_holdout"
            meta["hallucination"] = {"path": str(h_file), "metadata": h_est.metadata}
            est = UncertaintyEstimator({"h": h_est.networks["h"], "u": net}, max_range, name)
        meta["holdout_figures"] = _figures(est, data.subset(held))
    est.metadata = json.loads(json.dumps(meta))
    est.save(out_path)
    return est.metadata
