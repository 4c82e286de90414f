"""Training of H, H_D (MC Dropout), H+ and U (Gaussian / Laplace) on a collected scan dataset.

:func:`train_model` trains one of the estimators of :mod:`uncertnav_env.models.registry` from
``<data_dir>/train.npz`` and writes its weights file (:mod:`uncertnav_env.models.estimators`) atomically:

==================  ===================================================================================
``hallucination``   H (docs/design.md section 2): RMSLE on values scaled by the max range, target ``min(x, y)``,
                    random mirror flip (p = 0.5), Adam lr 1e-3, batch 32.
``mc_dropout``      H_D: the same with dropout 0.5 after every hidden convolutional layer (paper IV-B).
``hallucination+``  H+ (beyond the paper, docs/design.md "H+"): pinball loss of the 0.12-quantile of ``y``
                    (scaled; :data:`H_PLUS_QUANTILE`: H+ pulls a beam in once an obstacle the laser misses is
                    that likely), mirror flip, Adam lr 1e-3, batch 64, learning rate x 0.3 after 2 epochs
                    without hold-out improvement, 2 threads.
``gaussian``        U (paper III-B): input ``[x, H(x)]`` of the trained H (``...+``: of H+), negative
``laplace``         log-likelihood of eq. 3 (resp. eq. 4) of ``H(x)`` centred on the true ``y``. The file
``gaussian+``       bundles that H, so H and U always travel together. Trained to convergence: Adam lr 1e-3,
``laplace+``        batch 128, learning rate x 0.3 on a 2-epoch plateau, stopped after 5 epochs without
                    hold-out improvement, within 25 minutes, the ``+`` ones on 2 threads (the paper's lr
                    1e-4, batch 32 are ``TrainConfig(lr=1e-4, batch_size=32)``).
==================  ===================================================================================

:data:`MODEL_DEFAULTS` holds these settings (``train_model(name, ...)`` with no ``config`` uses them; the
shipped weights were trained so, their metadata holds the configuration and the learning curves).

Leak-free model selection: the validation sets ``val2f`` / ``val3f`` are never read here. The training
scans are split by whole trajectory segments (seeded) into a fitting part (80 %), H's hold-out (10 %) and U's
hold-out (10 %). H, H_D and H+ fit on the fitting part and keep the epoch with the best loss on H's hold-out.
U is trained, like the paper's U on H's merged train and test sets (section IV-A), on H's outputs over the
fitting part *and* H's hold-out, so it sees both the small errors H makes on data it was fitted to and the
larger ones on unseen data; it keeps the epoch with the best NLL on U's hold-out, which H never saw (the
"validation NLL" of its early stopping). Training stops early after ``patience`` epochs without improvement
or when the next epoch would exceed ``max_minutes``. Seeded: same seed, data, thread count and machine -> the
same weights.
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

from uncertnav_env.estimator_training.collect import ScanDataset, load_dataset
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
from uncertnav_env.models.networks import HallucinationNet, HallucinationPlusNet, UncertaintyNet
from uncertnav_env.models.registry import ESTIMATOR_NAMES, ESTIMATORS
from uncertnav_env.validate import check_fields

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
    max_fit_scans: int | None = None
    """Cap on the scans U is fitted on (whole segments in a seeded order; ``None``: all), so that it trains to
    convergence within the budget."""
    lr_decay: float = 1.0
    """Factor on the learning rate after ``decay_patience`` epochs without hold-out improvement (1: none)."""
    decay_patience: int = 2
    dropout: float = 0.5
    """Dropout rate of H_D."""
    mc_passes: int = 50
    quantile: float = 0.5
    """The quantile of the true distance H+ estimates (pinball loss; 0.5: the median)."""
    threads: int = 1
    """torch intra-op threads during training."""

    def __post_init__(self) -> None:
        check_fields(
            self, counts=("epochs", "batch_size", "patience", "decay_patience", "mc_passes", "threads")
        )
        check_fields(self, positive=("max_minutes",))
        if not 0.0 < self.holdout < 0.5:
            raise ValueError(f"TrainConfig.holdout: expected a fraction in (0, 0.5), got {self.holdout}")
        if self.lr is not None and not self.lr > 0:
            raise ValueError(f"TrainConfig.lr: expected a positive learning rate, got {self.lr}")
        if self.max_fit_scans is not None:
            check_fields(self, counts=("max_fit_scans",))
        if not 0.0 < self.quantile < 1.0:
            raise ValueError(f"TrainConfig.quantile: expected a quantile in (0, 1), got {self.quantile}")
        if not 0.0 < self.lr_decay <= 1.0:
            raise ValueError(f"TrainConfig.lr_decay: expected a factor in (0, 1], got {self.lr_decay}")


_CONVERGE = {
    "batch_size": 128,
    "lr": 1e-3,
    "lr_decay": 0.3,
    "epochs": 100,
    "patience": 5,
    "max_minutes": 25.0,
}
H_PLUS_QUANTILE = 0.12
"""The quantile of the true distance that H+ estimates (docs/design.md section 3.1): about half of
:func:`~uncertnav_env.mapping.uncertainty_map.vote_balance_quantile` (0.240). That balance counts an estimate that
stops at an obstacle as the peak vote ``log 3``, but at the surface itself eq. 7's occupancy is 0.5: an estimate
there adds almost nothing to the cell behind it, and a thin obstacle gains evidence only from the estimates
that stop short of it (measured by ``benchmarks/hidden_obstacle_beams.py``). Besides 0.240 the only value tried,
chosen before its benchmarks ran."""
MODEL_DEFAULTS: dict[str, TrainConfig] = {
    "hallucination": TrainConfig(max_minutes=7.0),
    "mc_dropout": TrainConfig(max_minutes=7.0),
    "hallucination+": TrainConfig(
        batch_size=64,
        lr=1e-3,
        lr_decay=0.3,
        epochs=100,
        patience=5,
        max_minutes=28.0,
        quantile=H_PLUS_QUANTILE,
        threads=2,
    ),
    **{
        name: TrainConfig(**_CONVERGE, threads=2 if kind.base == "hallucination+" else 1)
        for name, kind in ESTIMATORS.items()
        if kind.family == "uncertainty"
    },
}
"""The training settings of each shipped estimator (see the module docstring)."""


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


@dataclass(frozen=True)
class _Task:
    """One optimisation problem: the network, its loss, its tensors (fitting part and hold-out), the
    learning rate and a progress label."""

    net: nn.Module
    loss_fn: Callable[[nn.Module, tuple[torch.Tensor, ...], torch.Generator | None], torch.Tensor]
    train: tuple[torch.Tensor, ...]
    holdout: tuple[torch.Tensor, ...]
    lr: float
    desc: str


def _holdout_loss(task: _Task, chunk: int = 4096) -> float:
    task.net.eval()
    with torch.no_grad():
        n = len(task.holdout[0])
        total = sum(
            float(task.loss_fn(task.net, tuple(t[j : j + chunk] for t in task.holdout), None))
            * len(task.holdout[0][j : j + chunk])
            for j in range(0, n, chunk)
        )
    return total / n


def _fit(task: _Task, config: TrainConfig, seed: int, show_progress: bool) -> dict[str, Any]:
    """Adam on minibatches with best-on-hold-out selection, the learning rate cut by ``lr_decay`` on a
    plateau of ``decay_patience`` epochs; ``task.net`` ends with the best state."""
    from tqdm import tqdm

    net = task.net
    opt = torch.optim.Adam(net.parameters(), lr=task.lr)
    gen = torch.Generator().manual_seed(seed)
    n = len(task.train[0])
    best, best_state, best_epoch, history, lr, last_cut = (
        math.inf,
        copy.deepcopy(net.state_dict()),
        0,
        [],
        task.lr,
        0,
    )
    start = time.perf_counter()
    steps = math.ceil(n / config.batch_size)
    with tqdm(total=config.epochs * steps, desc=task.desc, unit="batch", disable=not show_progress) as bar:
        for epoch in range(1, config.epochs + 1):
            net.train()
            perm = torch.randperm(n, generator=gen)
            running = 0.0
            for i in range(steps):
                idx = perm[i * config.batch_size : (i + 1) * config.batch_size]
                if len(idx) < 2:  # BatchNorm needs two samples
                    continue
                loss = task.loss_fn(net, tuple(t[idx] for t in task.train), gen)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                running += loss.item()
                bar.update(1)
            held = _holdout_loss(task)
            history.append({"epoch": epoch, "train_loss": running / steps, "holdout_loss": held, "lr": lr})
            bar.set_postfix(
                train=f"{running / steps:.4f}", holdout=f"{held:.4f}", best=f"{min(best, held):.4f}"
            )
            if held < best:
                best, best_state, best_epoch = held, copy.deepcopy(net.state_dict()), epoch
            elif config.lr_decay < 1 and epoch - max(best_epoch, last_cut) >= config.decay_patience:
                lr, last_cut = lr * config.lr_decay, epoch
                for group in opt.param_groups:
                    group["lr"] = lr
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
        "fit_scans": n,
        "stopped_by": "patience" if len(history) - best_epoch >= config.patience else "budget_or_epochs",
        "history": history,
        "train_seconds": round(time.perf_counter() - start, 1),
        "lr": task.lr,
    }


def _flip(gen: torch.Generator | None, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """With ``gen``, mirror each scan (and its target) left-right with probability 0.5."""
    if gen is None:
        return tensors
    flip = torch.rand(len(tensors[0]), 1, 1, generator=gen) < 0.5
    return tuple(torch.where(flip, t.flip(-1), t) for t in tensors)


def _hallucination_loss(net, batch, gen):
    """H: RMSLE against min(x, y) (scaled), random mirror flip."""
    x, target = _flip(gen, *batch)
    return rmsle(net(x), target)


def _plus_loss(quantile: float):
    """H+'s loss: the pinball loss of ``quantile`` against y (scaled), random mirror flip (``quantile = 0.5``:
    half the mean absolute error)."""

    def loss(net, batch, gen):
        x, target = _flip(gen, *batch)
        err = target - net(x)
        return torch.mean(torch.maximum(quantile * err, (quantile - 1.0) * err))

    return loss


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


VISIBLE_MARGIN = 0.05
"""A beam is measured correctly by the laser ('visible') when x <= y + this [m] (as in the benchmark)."""


def _figures(est: Estimator, data: ScanDataset) -> dict[str, float]:
    """Hold-out figures in metres: MAE of y-hat and of x vs y (all beams and visible ones) and the mean
    log-likelihood of y-hat."""
    y_hat, u_hat = _predict_scaled(est, data.x)
    visible = data.x <= data.y + VISIBLE_MARGIN
    out = {
        "scans": len(data),
        "mae_y_hat_m": float(np.mean(np.abs(y_hat - data.y))),
        "mae_y_hat_visible_m": float(np.mean(np.abs(y_hat - data.y)[visible])),
        "mae_x_m": float(np.mean(np.abs(data.x - data.y))),
        "mae_x_visible_m": float(np.mean(np.abs(data.x - data.y)[visible])),
    }
    if u_hat is not None:
        dist = get_distribution(est.distribution)
        ll = dist.log_likelihood(torch.from_numpy(y_hat), torch.from_numpy(data.y), torch.from_numpy(u_hat))
        out["mean_log_likelihood_m"] = float(ll.mean())
    return out


def _distance_task(
    name: str, data: ScanDataset, parts: dict[str, np.ndarray], config: TrainConfig, seed: int
):
    """H, H_D or H+ and its task; returns ``(task, make_estimator)``."""
    kind, max_range, n_beams = ESTIMATORS[name], data.max_range, data.x.shape[1]
    if kind.h_class == "HallucinationPlusNet":
        net, loss, target, lr = (
            HallucinationPlusNet(n_beams),
            _plus_loss(config.quantile),
            data.y,
            config.lr or 1e-3,
        )
    else:
        dropout = config.dropout if kind.family == "mc_dropout" else 0.0
        net, loss, target = (
            HallucinationNet(n_beams, dropout=dropout),
            _hallucination_loss,
            np.minimum(data.x, data.y),
        )
        lr = config.lr or 1e-3
    tensors = (_scaled(data.x, max_range), _scaled(target, max_range))
    fit, held = parts["fit"], parts["h_holdout"]
    task = _Task(
        net, loss, tuple(t[fit] for t in tensors), tuple(t[held] for t in tensors), lr, f"train {name}"
    )
    if kind.family == "mc_dropout":
        return task, lambda: MCDropoutEstimator({"h": net}, max_range, passes=config.mc_passes, seed=seed)
    return task, lambda: HallucinationEstimator({"h": net}, max_range, name=name)


def _base_estimator(name: str, data: ScanDataset, out_path: Path, h_path) -> tuple[Path, Estimator]:
    """The trained H-only estimator a U is trained on: ``h_path``, else ``<base>.pt`` beside ``out_path``,
    else the shipped one; checked to match the data."""
    base = ESTIMATORS[name].base
    h_file = Path(h_path) if h_path else out_path.with_name(f"{base}.pt")
    if h_path is None and not h_file.is_file():
        h_file = WEIGHTS_DIR / f"{base}.pt"
    h_est = load_estimator_file(h_file)
    if h_est.name != base or h_est.max_range != data.max_range or h_est.n_beams != data.x.shape[1]:
        raise ValueError(
            f"{h_file}: not a {base} estimator for {data.x.shape[1]} beams, {data.max_range} m (got {h_est.name})"
        )
    return h_file, h_est


def _whole_segments(segment: np.ndarray, index: np.ndarray, cap: int, seed: int) -> np.ndarray:
    """The scans of ``index`` in whole segments, taken in a seeded random order while they fit in ``cap``."""
    segs, counts = np.unique(segment[index], return_counts=True)
    order = np.random.default_rng(seed).permutation(len(segs))
    keep = segs[order][np.cumsum(counts[order]) <= cap]
    return index[np.isin(segment[index], keep)]


def _uncertainty_task(name: str, data: ScanDataset, parts, config: TrainConfig, h_est: Estimator, seed: int):
    """U on the outputs of ``h_est`` and its task; returns ``(task, make_estimator)``."""
    max_range, kind = data.max_range, ESTIMATORS[name]
    y_hat = _predict_scaled(h_est, data.x)[0]
    tensors = (_scaled(data.x, max_range), _scaled(y_hat, max_range), _scaled(data.y, max_range))
    fit, held = np.concatenate([parts["fit"], parts["h_holdout"]]), parts["u_holdout"]
    if config.max_fit_scans is not None and len(fit) > config.max_fit_scans:
        fit = _whole_segments(data.segment, fit, config.max_fit_scans, seed)
    net = UncertaintyNet(data.x.shape[1])
    task = _Task(
        net,
        _uncertainty_loss(kind.distribution),
        tuple(t[fit] for t in tensors),
        tuple(t[held] for t in tensors),
        config.lr or 1e-4,
        f"train {name}",
    )
    networks = {"h": h_est.networks["h"], "u": net}
    return task, lambda: UncertaintyEstimator(networks, max_range, kind.distribution, name=name)


def train_model(
    name: str,
    data_dir: os.PathLike[str] | str,
    out_path: os.PathLike[str] | str,
    seed: int = 0,
    epochs: int | None = None,
    threads: int | None = None,
    config: TrainConfig | None = None,
    h_path: os.PathLike[str] | str | None = None,
    show_progress: bool = True,
) -> dict[str, Any]:
    """Train estimator ``name`` on ``<data_dir>/train.npz`` and write its weights to ``out_path``.

    ``config`` defaults to :data:`MODEL_DEFAULTS` of ``name``; ``epochs`` and ``threads`` override its
    fields of that name. U models
    need their trained H (the registry's ``base``): ``h_path`` (default: ``<base>.pt`` beside ``out_path`` if
    it exists, else the shipped one). Returns the metadata stored in the file (configuration, data, training
    history, hold-out figures).
    """
    if name not in MODEL_NAMES:
        raise ValueError(f"unknown model {name!r} (known: {', '.join(MODEL_NAMES)})")
    config = config or MODEL_DEFAULTS[name]
    overrides = {k: v for k, v in (("epochs", epochs), ("threads", threads)) if v is not None}
    config = TrainConfig(**{**asdict(config), **overrides})
    data_path = Path(data_dir) / "train.npz"
    data = load_dataset(data_path)
    if data.metadata["split"] != "train":
        raise ValueError(f"{data_path}: expected the 'train' split, got {data.metadata['split']!r}")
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
        if ESTIMATORS[name].family == "uncertainty":
            h_file, h_est = _base_estimator(name, data, Path(out_path), h_path)
            task, make = _uncertainty_task(name, data, parts, config, h_est, seed)
            meta["hallucination"] = {"path": str(h_file), "metadata": h_est.metadata}
            meta["holdout_split"], held = "u_holdout", parts["u_holdout"]
        else:
            task, make = _distance_task(name, data, parts, config, seed)
            meta["holdout_split"], held = "h_holdout", parts["h_holdout"]
        meta["training"] = _fit(task, config, seed, show_progress)
        est = make()
        meta["holdout_figures"] = _figures(est, data.subset(held))
    est.metadata = json.loads(json.dumps(meta))
    est.save(out_path)
    return est.metadata
