"""The paper's Table I and Fig. 5 for the shipped estimators, plus error, calibration and speed figures.

    python benchmarks/loglikelihood.py [--data-dir data] [--weights-dir DIR] [--out results/loglikelihood.json]
                                       [--figure results/fig5_uncertainty_vs_distance.png] [--seed 0]

Reads the validation sets ``val2f.npz`` / ``val3f.npz`` written by :func:`uncertnav_env.estimator_training.collect.collect_datasets`
(never used in training) and reports, per set:

* Table I: the average per-beam log-likelihood ln p(y-hat | mu = y, scale = u-hat) of eq. 3 / eq. 4 in metres
  (= that of the true y under the model centred on y-hat: both distributions are symmetric) for MC Dropout
  (Gaussian), Ours (Gaussian) and Ours (Laplace), in the paper's layout, next to the paper's figures, and the
  same two U models on H+ (``gaussian+``, ``laplace+``: beyond the paper); also
  split into beams where the laser sees the obstacle and "invisible" beams (x > y + 0.05 m: glass, table tops);
* mean absolute error [m] of y-hat (the paper's H, H+ and the MC-Dropout mean) and of the raw laser x against
  y: overall, on the beams the laser measures correctly ("visible": x <= y + 0.05 m) and on invisible beams;
* the H+ targets (docs/design.md, "H+"): Laplace log-likelihood of H+ + U >= +1.0 nats per beam on Val2F, H+
  error <= 0.05 m on visible beams, H+ overall error at most half the paper-H's; each with its measured value;
* calibration: fraction of true distances inside each model's 50 % and 90 % central intervals;
* the evidence Algorithm 1 gives the invisible obstacles: on invisible beams, the log-odds (before alpha) that
  the beam adds to the cell half a map cell (0.05 m) behind the true surface, with the model's spline and the
  benchmark's clamp: its mean, and the fractions of beams whose vote is positive and whose vote is the full
  free clamp (y-hat beyond the obstacle by 4 u-hat or more). A pane becomes lethal only where the positive
  votes outweigh the free ones (docs/design.md section 4);
* Pearson correlation of u-hat with y-hat (Fig. 5: strong for MC Dropout in the paper, absent for ours);
* inference timings: H + U at batch 1 [ms/scan] and batch 64 [scans/s], MC Dropout (50 passes) [ms/scan],
  against the targets of docs/design.md section 6 (median of repeated runs; the machine may be shared).

Prints a table and one JSON document (also written to ``--out``) and draws Fig. 5 (u-hat against y-hat on
Val2F: ours, ours with H+, MC Dropout) to ``--figure`` and the hold-out learning curves stored in the weights
files to ``--curves``. MC Dropout is seeded by ``--seed``.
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
from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.collision import BenchmarkConfig
from uncertnav_env.estimator_training.collect import load_dataset
from uncertnav_env.mapping import GridSpec, UncertaintyMap
from uncertnav_env.models import ESTIMATORS, get_distribution, load_estimator

TABLE_I = ("mc_dropout", "gaussian", "laplace", "gaussian+", "laplace+")
"""The estimators of Table I's rows: the paper's three, then the two U models on H+."""
DISTANCE = {"laser x": None, "H": "hallucination", "H+": "hallucination+"}
"""The distance estimates whose errors are reported (the raw laser, the paper's H, H+)."""
PAPER_TABLE_I = {"mc_dropout": (-2.55, -4.63), "gaussian": (-1.42, 1.48), "laplace": (1.65, 3.25)}
"""Paper Table I (Val2F, Val3F)."""
SETS = ("val2f", "val3f")
INVISIBLE_MARGIN = 0.05
"""A beam is 'invisible' when the laser overshoots the true distance by more than this [m]."""
TARGETS = {"hu_batch1_ms": 0.5, "hu_batch64_scans_per_s": 2000.0, "mc_dropout_ms_per_scan": 5.0}
H_PLUS_TARGETS = {
    "laplace+_log_likelihood_val2f": ">= 1.0",
    "hplus_mae_visible_m": "<= 0.05 (both sets)",
    "hplus_mae_over_h_mae": "<= 0.5 (both sets)",
}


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
    dist = get_distribution(ESTIMATORS[name].distribution)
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
    if invisible.any():
        out.update(invisible_evidence(dist.name, y_hat[invisible], u_hat[invisible], y[invisible]))
    return out


def surface_votes(
    spline: str, y_hat: np.ndarray, u_hat: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Algorithm 1's vote of each beam on the cell half a map cell behind its true surface y: the normalised
    distance ``t`` of that cell from y-hat, the vote (log-odds before alpha, with the benchmark's map
    resolution and the map's clamp) and the spline's support (``t <= -support``: the free clamp)."""
    resolution = BenchmarkConfig().resolution
    umap = UncertaintyMap(GridSpec((0.0, 0.0), resolution, (1, 1)), alpha=1.0, model=spline)
    t = (y + resolution / 2 - y_hat) / u_hat
    return t, umap.beam_log_odds(t), umap.spline.support


def invisible_evidence(spline: str, y_hat: np.ndarray, u_hat: np.ndarray, y: np.ndarray) -> dict:
    """Algorithm 1's vote, per invisible beam, on the cell half a map cell behind the true surface y (see the
    module docstring and :func:`surface_votes`): its mean, and the shares of positive and free-clamped votes."""
    t, vote, support = surface_votes(spline, y_hat, u_hat, y)
    return {
        "invisible_evidence_mean": float(vote.mean()),
        "invisible_evidence_positive_fraction": float(np.mean(vote > 0)),
        "invisible_evidence_free_clamped_fraction": float(np.mean(t <= -support)),
    }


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


def error_figures(y_hat: np.ndarray, x: np.ndarray, y: np.ndarray, visible: np.ndarray) -> dict:
    """Mean absolute error [m] of a distance estimate on all, visible and invisible beams; its median on visible
    beams; and the fraction of visible beams it pulls in from the laser's return by more than the margin (a
    hallucinated obstacle where the laser is right)."""
    err = np.abs(y_hat - y)
    return {
        "mae_m": float(err.mean()),
        "mae_visible_m": float(err[visible].mean()),
        "mae_invisible_m": float(err[~visible].mean()) if (~visible).any() else None,
        "median_error_visible_m": float(np.median(err[visible])),
        "visible_pulled_in_fraction": float(np.mean((y_hat < x - INVISIBLE_MARGIN)[visible])),
    }


def evaluate_set(estimators: dict, x: np.ndarray, y: np.ndarray, max_range: float, rng) -> tuple[dict, dict]:
    """Every figure of one validation set, and the ``(y_hat, u_hat)`` of each row."""
    invisible = x > y + INVISIBLE_MARGIN
    entry = {
        "scans": len(x),
        "beams": int(x.size),
        "invisible_beam_fraction": float(invisible.mean()),
        "errors": {},
        "models": {},
    }
    for label, name in DISTANCE.items():
        y_hat = x if name is None else predict_all(estimators[name], x, rng, 1024)[0]
        entry["errors"][label] = error_figures(y_hat, x, y, ~invisible)
    outputs = {}
    for name in TABLE_I:
        outputs[name] = predict_all(estimators[name], x, rng, 32 if name == "mc_dropout" else 1024)
        entry["models"][name] = model_figures(name, *outputs[name], y, invisible, max_range)
    return entry, outputs


def h_plus_targets(sets: dict) -> dict:
    """The H+ targets with their measured values and whether each is met."""
    ll = sets["val2f"]["models"]["laplace+"]["log_likelihood"]
    vis = {s: e["errors"]["H+"]["mae_visible_m"] for s, e in sets.items()}
    ratio = {s: e["errors"]["H+"]["mae_m"] / e["errors"]["H"]["mae_m"] for s, e in sets.items()}
    return {
        "targets": H_PLUS_TARGETS,
        "laplace+_log_likelihood_val2f": ll,
        "hplus_mae_visible_m": vis,
        "hplus_mae_over_h_mae": ratio,
        "met": {
            "laplace+_log_likelihood_val2f": ll >= 1.0,
            "hplus_mae_visible_m": all(v <= 0.05 for v in vis.values()),
            "hplus_mae_over_h_mae": all(r <= 0.5 for r in ratio.values()),
        },
    }


def table_i_columns(name: str) -> str:
    """Table I's Algorithm and Model columns of estimator ``name`` (``MC Dropout``, ``Ours`` or ``Ours H+``;
    its distribution), padded to 12 and 10 characters."""
    kind = ESTIMATORS[name]
    if kind.family == "mc_dropout":
        algorithm = "MC Dropout"
    else:
        algorithm = "Ours H+" if kind.base == "hallucination+" else "Ours"
    return f"{algorithm:<12}{kind.distribution.capitalize():<10}"


def model_table(results: dict, columns: tuple[tuple[str, str, int, int], ...]) -> list[str]:
    """A header and one line per set and Table I model; ``columns``: (header, figure key, width, decimals)."""
    lines = [f"{'set':<7}{'model':<12}" + "".join(f"{head:>{w}}" for head, _, w, _ in columns)]
    for s in SETS:
        for name in TABLE_I:
            m = results["sets"][s]["models"][name]
            lines.append(f"{s:<7}{name:<12}" + "".join(f"{m[key]:{w}.{d}f}" for _, key, w, d in columns))
    return lines


def report_lines(results: dict, offset: float) -> list[str]:
    """The printed tables: Table I (metres, then scaled), errors and calibration, H+ targets, timings."""
    lines = [
        "Table I: average log-likelihood over the validation sets (ours | paper)",
        f"{'Algorithm':<12}{'Model':<10}{'Val2F':>22}{'Val3F':>22}",
    ]
    for name in TABLE_I:
        cells = [
            f"{results['sets'][s]['models'][name]['log_likelihood']:12.2f} | "
            + (f"{PAPER_TABLE_I[name][i]:6.2f}" if name in PAPER_TABLE_I else "     -")
            for i, s in enumerate(SETS)
        ]
        lines.append(f"{table_i_columns(name)}{cells[0]:>22}{cells[1]:>22}")
    lines.append(
        f"(above in metres; the same on values scaled to [0, 1] by the max range, i.e. + {offset:.2f}:)"
    )
    for name in TABLE_I:
        cells = [f"{results['sets'][s]['models'][name]['log_likelihood_scaled']:12.2f}" for s in SETS]
        lines.append(f"{table_i_columns(name)}{cells[0]:>13}{cells[1]:>22}")
    lines += [
        "",
        f"{'set':<7}{'distance':<10}{'MAE':>8}{'MAE vis':>9}{'MAE inv':>9}{'med vis':>9}{'pulled':>8}",
    ]
    for s in SETS:
        for label, e in results["sets"][s]["errors"].items():
            lines.append(
                f"{s:<7}{label:<10}{e['mae_m']:8.3f}{e['mae_visible_m']:9.3f}{e['mae_invisible_m']:9.3f}"
                f"{e['median_error_visible_m']:9.4f}{e['visible_pulled_in_fraction']:8.3f}"
            )
    calibration = (
        ("cov50", "coverage_50", 7, 2), ("cov90", "coverage_90", 7, 2), ("r(u,y)", "corr_u_hat_y_hat", 8, 2),
        ("eta2", "log_u_hat_explained_by_y_hat", 6, 2), ("r(|e|,y)", "corr_abs_error_y_hat", 9, 2),
        ("LL vis", "log_likelihood_visible", 10, 2), ("LL inv", "log_likelihood_invisible", 10, 2),
    )  # fmt: skip
    votes = (
        ("mean", "invisible_evidence_mean", 8, 3),
        ("positive", "invisible_evidence_positive_fraction", 10, 3),
        ("free clamp", "invisible_evidence_free_clamped_fraction", 12, 3),
    )
    lines += ["", *model_table(results, calibration)]
    lines += ["", "Algorithm 1's vote on the invisible obstacles (log-odds per invisible beam, before alpha)"]
    lines += model_table(results, votes)
    t, h = results["timings"], results["h_plus_targets"]
    lines += [
        "",
        f"H+ targets: Laplace+ LL on Val2F {h['laplace+_log_likelihood_val2f']:.2f} (>= 1.0), H+ MAE on visible "
        f"beams {', '.join(f'{v:.3f}' for v in h['hplus_mae_visible_m'].values())} m (<= 0.05), H+ MAE / H MAE "
        f"{', '.join(f'{v:.2f}' for v in h['hplus_mae_over_h_mae'].values())} (<= 0.5); met: {h['met']}",
        f"timings ({t['threads']} thread): H+U batch 1 {t['hu_batch1_ms']:.3f} ms/scan (target <= 0.5), "
        f"batch 64 {t['hu_batch64_scans_per_s']:.0f} scans/s (>= 2000), "
        f"MC Dropout 50 passes {t['mc_dropout_ms_per_scan']:.2f} ms/scan (<= 5)",
    ]
    return lines


def draw_curves(path: Path, estimators: dict) -> None:
    """Hold-out loss per epoch of every trained network (from the weights files' metadata), one panel per
    loss (H: RMSLE, H+: MAE, U: NLL on scaled values)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = {
        "H, H_D (RMSLE)": ["hallucination", "mc_dropout"],
        "H+ (pinball loss, scaled)": ["hallucination+"],
    }
    panels["U (NLL, scaled)"] = [n for n in TABLE_I if n != "mc_dropout"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    for ax, (title, names) in zip(axes, panels.items(), strict=True):
        for name in names:
            hist = estimators[name].metadata["training"]["history"]
            ax.plot([h["epoch"] for h in hist], [h["holdout_loss"] for h in hist], marker=".", label=name)
        ax.set_title(f"hold-out {title}")
        ax.set_xlabel("epoch")
        ax.grid(True, alpha=0.3)
        ax.legend()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", type=Path, default=Path("data"))
    parser.add_argument("--weights-dir", type=Path, default=None, help="default: the shipped weights")
    parser.add_argument("--out", type=Path, default=Path("results/loglikelihood.json"))
    parser.add_argument("--figure", type=Path, default=Path("results/fig5_uncertainty_vs_distance.png"))
    parser.add_argument("--curves", type=Path, default=Path("results/learning_curves.png"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-scans", type=int, default=None, help="use only the first scans of each set")
    args = parser.parse_args(argv)
    with locked_out(parser, args.out):
        rng = np.random.default_rng(args.seed)

        names = {*(name for name in DISTANCE.values() if name), *TABLE_I}
        estimators = {n: load_estimator(n, args.weights_dir) for n in sorted(names)}
        max_range = estimators["laplace"].max_range
        results: dict = {"sets": {}, "paper_table_i": PAPER_TABLE_I}
        for split in SETS:
            data = load_dataset(args.data_dir / f"{split}.npz")
            x, y = data.x[: args.max_scans], data.y[: args.max_scans]
            results["sets"][split], outputs = evaluate_set(estimators, x, y, data.max_range, rng)
            if split == "val2f":
                panels = [(f"Ours ({n})", *outputs[n]) for n in ("laplace", "laplace+")]
                panels.append(("MC Dropout", *outputs["mc_dropout"]))
        results["h_plus_targets"] = h_plus_targets(results["sets"])
        results["timings"] = timings(args.weights_dir, rng)
        results["environment"] = {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "machine": platform.machine(),
            "torch_threads_default": torch.get_num_threads(),
        }
        draw_figure(args.figure, panels, max_range, rng)
        draw_curves(args.curves, estimators)
        results["figure"], results["curves"] = str(args.figure), str(args.curves)
        print("\n".join(report_lines(results, float(np.log(max_range)))), file=sys.stderr)
        text = json.dumps(results, indent=2)
        print(text)
        atomic_write_text(args.out, text + "\n")
        return results


if __name__ == "__main__":
    main()
