"""The paper's Table I and Fig. 5 for the shipped estimators, plus error, calibration and speed figures.

    python benchmarks/loglikelihood.py [--data-dir data] [--weights-dir DIR] [--out results/loglikelihood.json]
                                       [--figure results/fig5_uncertainty_vs_distance.png] [--seed 0]

Reads the validation sets ``val2f.npz`` / ``val3f.npz`` written by :func:`uncertnav_env.data.collect_datasets`
(never used in training) and reports, per set:

* Table I: the average per-beam log-likelihood ln p(y-hat | mu = y, scale = u-hat) of eq. 3 / eq. 4 in metres
  (= that of the true y under the model centred on y-hat: both distributions are symmetric) for MC Dropout
  (Gaussian), Ours (Gaussian) and Ours (Laplace), in the paper's layout, next to the paper's figures; also
  split into beams where the laser sees the obstacle and "invisible" beams (x > y + 0.05 m: glass, table tops);
* mean absolute error [m] of y-hat (H, and the MC-Dropout mean) and of the raw laser x against y, overall and
  on invisible beams;
* calibration: fraction of true distances inside each model's 50 % and 90 % central intervals;
* Pearson correlation of u-hat with y-hat (Fig. 5: strong for MC Dropout in the paper, absent for ours);
* inference timings: H + U at batch 1 [ms/scan] and batch 64 [scans/s], MC Dropout (50 passes) [ms/scan],
  against the targets of docs/design.md section 6 (median of repeated runs; the machine may be shared).

Prints a table and one JSON document (also written to ``--out``) and draws Fig. 5 (u-hat against y-hat on
Val2F, ours vs MC Dropout) to ``--figure``. MC Dropout is seeded by ``--seed``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.data import load_dataset
from uncertnav_env.models import get_distribution, load_estimator

ROWS = [
    ("MC Dropout", "Gaussian", "mc_dropout"),
    ("Ours", "Gaussian", "gaussian"),
    ("Ours", "Laplace", "laplace"),
]
PAPER_TABLE_I = {"mc_dropout": (-2.55, -4.63), "gaussian": (-1.42, 1.48), "laplace": (1.65, 3.25)}
"""Paper Table I (Val2F, Val3F)."""
SETS = ("val2f", "val3f")
INVISIBLE_MARGIN = 0.05
"""A beam is 'invisible' when the laser overshoots the true distance by more than this [m]."""
TARGETS = {"hu_batch1_ms": 0.5, "hu_batch64_scans_per_s": 2000.0, "mc_dropout_ms_per_scan": 5.0}


def predict_all(est, x: np.ndarray, rng: np.random.Generator, batch: int) -> tuple[np.ndarray, np.ndarray]:
    ys, us = [], []
    for i in range(0, len(x), batch):
        y, u = est.predict(x[i : i + batch], rng)
        ys.append(y)
        us.append(u)
    return np.concatenate(ys), (None if us[0] is None else np.concatenate(us))


def explained_fraction(u: np.ndarray, y_hat: np.ndarray, max_range: float, bins: int = 50) -> float:
    """Correlation ratio eta^2: the fraction of the variance of log u-hat explained by y-hat (binned), i.e. how
    far u-hat is a function of y-hat alone (1 for MC Dropout's variance-follows-mean, 0 for independence)."""
    lu = np.log(u.ravel())
    idx = np.minimum((y_hat.ravel() / max_range * bins).astype(np.int64), bins - 1)
    counts = np.bincount(idx, minlength=bins)
    means = np.bincount(idx, weights=lu, minlength=bins) / np.maximum(counts, 1)
    return float(np.sum(counts * (means - lu.mean()) ** 2) / np.sum((lu - lu.mean()) ** 2))


def model_figures(
    name: str, y_hat: np.ndarray, u_hat: np.ndarray, y: np.ndarray, invisible: np.ndarray, max_range: float
) -> dict:
    dist = get_distribution("gaussian" if name == "mc_dropout" else name)
    t = {
        k: torch.from_numpy(np.ascontiguousarray(v, dtype=np.float64))
        for k, v in (("y", y_hat), ("u", u_hat), ("t", y))
    }
    ll = dist.log_likelihood(t["y"], t["t"], t["u"]).numpy()
    out = {
        "distribution": dist.name,
        "log_likelihood": float(ll.mean()),
        "log_likelihood_scaled": float(ll.mean() + np.log(max_range)),
        "log_likelihood_visible": float(ll[~invisible].mean()),
        "log_likelihood_invisible": float(ll[invisible].mean()) if invisible.any() else None,
        "log_likelihood_median": float(np.median(ll)),
        "mae_y_hat_m": float(np.mean(np.abs(y_hat - y))),
        "mae_y_hat_invisible_m": float(np.mean(np.abs(y_hat - y)[invisible])) if invisible.any() else None,
        "mean_u_hat_m": float(u_hat.mean()),
        "median_u_hat_m": float(np.median(u_hat)),
        "corr_u_hat_y_hat": float(np.corrcoef(u_hat.ravel(), y_hat.ravel())[0, 1]),
        "corr_log_u_hat_y_hat": float(np.corrcoef(np.log(u_hat.ravel()), y_hat.ravel())[0, 1]),
        "log_u_hat_explained_by_y_hat": explained_fraction(u_hat, y_hat, max_range),
        "corr_abs_error_y_hat": float(np.corrcoef(np.abs(y_hat - y).ravel(), y_hat.ravel())[0, 1]),
    }
    for level in (0.5, 0.9):
        lo, hi = dist.central_interval(level, t["y"], t["u"])
        inside = (t["t"] >= lo) & (t["t"] <= hi)
        out[f"coverage_{int(level * 100)}"] = float(inside.double().mean())
    return out


def _median_time(fn, repeats: int, inner: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t0) / inner)
    return statistics.median(times)


def timings(weights_dir, rng: np.random.Generator) -> dict:
    lap = load_estimator("laplace", weights_dir)
    mc = load_estimator("mc_dropout", weights_dir)
    x1 = rng.uniform(0.2, lap.max_range, lap.n_beams).astype(np.float32)
    x64 = rng.uniform(0.2, lap.max_range, (64, lap.n_beams)).astype(np.float32)
    b1 = _median_time(lambda: lap.predict(x1), 7, 300)
    b64 = _median_time(lambda: lap.predict(x64), 7, 20)
    mc1 = _median_time(lambda: mc.predict(x1, rng), 7, 30)
    out = {
        "threads": lap.threads,
        "hu_batch1_ms": b1 * 1e3,
        "hu_batch64_scans_per_s": 64 / b64,
        "mc_dropout_ms_per_scan": mc1 * 1e3,
    }
    out["meets_targets"] = {
        "hu_batch1_ms": out["hu_batch1_ms"] <= TARGETS["hu_batch1_ms"],
        "hu_batch64_scans_per_s": out["hu_batch64_scans_per_s"] >= TARGETS["hu_batch64_scans_per_s"],
        "mc_dropout_ms_per_scan": out["mc_dropout_ms_per_scan"] <= TARGETS["mc_dropout_ms_per_scan"],
    }
    return out


def draw_figure(
    path: Path, panels: list[tuple[str, np.ndarray, np.ndarray]], max_range: float, rng: np.random.Generator
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, len(panels), figsize=(5.0 * len(panels), 4.2), constrained_layout=True, sharey=True
    )
    for ax, (title, y_hat, u_hat) in zip(axes, panels, strict=True):
        yv, uv = y_hat.ravel(), u_hat.ravel()
        pick = rng.choice(len(yv), size=min(len(yv), 150_000), replace=False)
        corr = np.corrcoef(uv, yv)[0, 1]
        ax.scatter(yv[pick], uv[pick], s=1, alpha=0.08, color="tab:red", rasterized=True, linewidths=0)
        ax.set_xlabel(r"estimated true distance $\hat{y}$ [m]")
        ax.set_ylabel(r"predicted uncertainty $\hat{u}$ [m]")
        ax.set_yscale("log")
        ax.set_xlim(0.0, max_range * 1.02)
        ax.set_title(f"{title}  (Pearson r = {corr:.2f})")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(r"Fig. 5: $\hat{u}$ against $\hat{y}$ on Val2F, one point per beam")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", type=Path, default=Path("data"))
    parser.add_argument("--weights-dir", type=Path, default=None, help="default: the shipped weights")
    parser.add_argument("--out", type=Path, default=Path("results/loglikelihood.json"))
    parser.add_argument("--figure", type=Path, default=Path("results/fig5_uncertainty_vs_distance.png"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-scans", type=int, default=None, help="use only the first scans of each set")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)

    estimators = {
        n: load_estimator(n, args.weights_dir) for n in ("hallucination", "mc_dropout", "gaussian", "laplace")
    }
    results: dict = {"sets": {}, "paper_table_i": PAPER_TABLE_I}
    fig_panels = []
    for split in SETS:
        data = load_dataset(args.data_dir / f"{split}.npz")
        x, y = data.x[: args.max_scans], data.y[: args.max_scans]
        invisible = x > y + INVISIBLE_MARGIN
        entry = {
            "scans": len(x),
            "beams": int(x.size),
            "invisible_beam_fraction": float(invisible.mean()),
            "mae_x_m": float(np.mean(np.abs(x - y))),
            "mae_x_invisible_m": float(np.mean(np.abs(x - y)[invisible])),
            "models": {},
        }
        y_h = predict_all(estimators["hallucination"], x, rng, 1024)[0]
        entry["mae_h_m"] = float(np.mean(np.abs(y_h - y)))
        entry["mae_h_invisible_m"] = float(np.mean(np.abs(y_h - y)[invisible]))
        outputs = {}
        for _, _, name in ROWS:
            y_hat, u_hat = predict_all(estimators[name], x, rng, 32 if name == "mc_dropout" else 1024)
            outputs[name] = (y_hat, u_hat)
            entry["models"][name] = model_figures(name, y_hat, u_hat, y, invisible, data.max_range)
        results["sets"][split] = entry
        if split == "val2f":
            fig_panels = [("Ours (Laplace)", *outputs["laplace"]), ("MC Dropout", *outputs["mc_dropout"])]
    results["timings"] = timings(args.weights_dir, rng)
    results["environment"] = {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "machine": platform.machine(),
        "torch_threads_default": torch.get_num_threads(),
    }
    draw_figure(args.figure, fig_panels, estimators["laplace"].max_range, rng)
    results["figure"] = str(args.figure)

    lines = [
        "Table I: average log-likelihood over the validation sets (ours | paper)",
        f"{'Algorithm':<12}{'Model':<10}{'Val2F':>22}{'Val3F':>22}",
    ]
    for algo, model, name in ROWS:
        cells = [
            f"{results['sets'][s]['models'][name]['log_likelihood']:12.2f} | {PAPER_TABLE_I[name][i]:6.2f}"
            for i, s in enumerate(SETS)
        ]
        lines.append(f"{algo:<12}{model:<10}{cells[0]:>22}{cells[1]:>22}")
    offset = np.log(estimators["laplace"].max_range)
    lines.append(
        f"(above in metres; the same on values scaled to [0, 1] by the max range, i.e. + {offset:.2f}:)"
    )
    for algo, model, name in ROWS:
        cells = [f"{results['sets'][s]['models'][name]['log_likelihood_scaled']:12.2f}" for s in SETS]
        lines.append(f"{algo:<12}{model:<10}{cells[0]:>13}{cells[1]:>22}")
    lines.append("")
    lines.append(
        f"{'set':<7}{'model':<12}{'MAE yhat':>9}{'MAE inv':>9}{'cov50':>7}{'cov90':>7}{'r(u,y)':>8}"
        f"{'eta2':>6}{'r(|e|,y)':>9}{'LL vis':>10}{'LL inv':>10}"
    )
    for s in SETS:
        e = results["sets"][s]
        lines.append(f"{s:<7}{'laser x':<12}{e['mae_x_m']:9.3f}{e['mae_x_invisible_m']:9.3f}")
        lines.append(f"{s:<7}{'H':<12}{e['mae_h_m']:9.3f}{e['mae_h_invisible_m']:9.3f}")
        for _, _, name in ROWS:
            m = e["models"][name]
            lines.append(
                f"{s:<7}{name:<12}{m['mae_y_hat_m']:9.3f}{m['mae_y_hat_invisible_m']:9.3f}{m['coverage_50']:7.2f}"
                f"{m['coverage_90']:7.2f}{m['corr_u_hat_y_hat']:8.2f}{m['log_u_hat_explained_by_y_hat']:6.2f}"
                f"{m['corr_abs_error_y_hat']:9.2f}{m['log_likelihood_visible']:10.2f}{m['log_likelihood_invisible']:10.2f}"
            )
    t = results["timings"]
    lines.append("")
    lines.append(
        f"timings ({t['threads']} thread): H+U batch 1 {t['hu_batch1_ms']:.3f} ms/scan (target <= 0.5), "
        f"batch 64 {t['hu_batch64_scans_per_s']:.0f} scans/s (>= 2000), "
        f"MC Dropout 50 passes {t['mc_dropout_ms_per_scan']:.2f} ms/scan (<= 5)"
    )
    print("\n".join(lines), file=sys.stderr)
    text = json.dumps(results, indent=2)
    print(text)
    atomic_write_text(args.out, text + "\n")
    return results


if __name__ == "__main__":
    main()
