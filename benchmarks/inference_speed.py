"""Scans per second of the distance/uncertainty estimators on each inference backend, at batch 1, 64 and 256
scans of 128 beams, on 1 and 2 threads, idle and beside one other CPU-bound process (``--load``).

Backends (every one computes what ``Estimator.predict`` computes, from scans in metres):

* ``eager_no_grad`` / ``eager_inference_mode``: the trained torch modules as they are (BatchNorm separate,
  1-D convolutions) under ``torch.no_grad()`` / ``torch.inference_mode()``;
* ``torch``: ``predict`` with ``backend="torch"`` (BatchNorm folded, channels-last 2-D convolutions);
* ``torch_compile``: the same folded modules through ``torch.compile`` (recorded as unavailable, with the
  error, where it cannot compile here);
* ``onnxruntime``: ``predict`` with ``backend="onnxruntime"`` (the default where onnxruntime is installed).

Estimators: laplace (H + U), laplace+ (H+ then U), gaussian (H + U) and mc_dropout (H_D, 50 passes batched as
one forward per chunk of 81 scans). Each cell is the median of ``--repeats`` windows of ``--seconds`` wall-clock
time, after two warm-up calls, the first of them timed as ``first_call_s`` (it builds an onnxruntime session,
runs a torch.compile); ``max_abs_diff_m`` is its largest difference from ``eager_no_grad`` on the same scans [m]
(MC Dropout: with the same masks, from the same seed). The targets are for the estimator alone at batch 64
(the native vector env at N = 64 needs more than this, as it also simulates and scans). Seeded; writes JSON
(``--out``).

    python benchmarks/inference_speed.py [--load both] [--out benchmarks/results/inference_speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from _load import cpu_load, load_conditions
from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.models import MCDropoutEstimator, inference_network, load_estimator
from uncertnav_env.models.estimators import MC_CHUNK_PASSES, MC_MIN_STD, onnxruntime_available, torch_threads
from uncertnav_env.models.networks import dropout_keep, dropout_scale
from uncertnav_env.models.registry import weights_files
from uncertnav_env.provenance import provenance

ESTIMATORS = ("laplace", "laplace+", "gaussian", "mc_dropout")
BACKENDS = ("eager_no_grad", "eager_inference_mode", "torch", "torch_compile", "onnxruntime")
BATCHES = (1, 64, 256)
THREADS = (1, 2)
TARGETS = {"laplace+_batch64_scans_per_s": 15_000, "mc_dropout_batch64_scans_per_s": 1_000}
"""Estimator-only rates at batch 64, the fastest backend and thread count on the idle machine."""

Forward = Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]]
"""Scans [m] ``(B, N)`` float32 and a seed -> ``(y_hat, u_hat)`` [m]."""


def module_forward(est, nets: dict[str, torch.nn.Module], no_grad: bool) -> Forward:
    """``predict`` of ``est`` computed on ``nets`` (its own modules, or other copies of them) with plain torch:
    H + U, or the MC Dropout passes (masks drawn chunk by chunk from a generator seeded as
    ``predict(x, np.random.default_rng(seed))`` seeds it)."""
    context = torch.no_grad if no_grad else torch.inference_mode

    def forward(x: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
        xs = torch.from_numpy(np.clip(x, 0.0, est.max_range)[:, None, :] / est.max_range)
        with context():
            if isinstance(est, MCDropoutEstimator):
                gen = torch.Generator().manual_seed(int(np.random.default_rng(seed).integers(0, 2**63 - 1)))
                parts = [_mc(est, nets["h"], c, gen) for c in xs.split(max(1, MC_CHUNK_PASSES // est.passes))]
                y, u = (torch.cat(p) for p in zip(*parts, strict=True))
            else:
                y = nets["h"](xs)
                u = nets["u"](torch.cat([xs, y], dim=1))
        return y[:, 0].numpy() * est.max_range, u[:, 0].numpy() * est.max_range

    return forward


def _mc(est: MCDropoutEstimator, net, xs: torch.Tensor, gen: torch.Generator):
    """Mean and std of the passes over the scans ``xs`` as one forward (each layer's masks drawn first)."""
    rows, p = len(xs) * est.passes, est.networks["h"].dropout
    masks = [dropout_keep((rows, *s), p, gen) * dropout_scale(p) for s in est.networks["h"].dropout_shapes()]
    samples = net(xs.repeat(est.passes, 1, 1), masks=masks).reshape(est.passes, len(xs), 1, -1)
    return samples.mean(dim=0), samples.std(dim=0).clamp(min=MC_MIN_STD)


def make_forward(name: str, backend: str, threads: int, compiled: dict[str, dict]) -> Forward:
    """The forward of estimator ``name`` on ``backend`` (``compiled``: torch.compile'd modules by name)."""
    est = load_estimator(
        name, threads=threads, backend="onnxruntime" if backend == "onnxruntime" else "torch"
    )
    if backend in ("torch", "onnxruntime"):
        return lambda x, seed: est.predict(x, np.random.default_rng(seed) if est.stochastic else None)
    if backend == "torch_compile":
        if name not in compiled:
            compiled[name] = {
                r: torch.compile(inference_network(n), dynamic=False) for r, n in est.networks.items()
            }
        return module_forward(est, compiled[name], no_grad=False)
    return module_forward(est, est.networks, no_grad=backend == "eager_no_grad")


def measure(forward: Forward, x: np.ndarray, threads: int, seconds: float, repeats: int) -> float:
    """Median scans/s of ``forward`` on ``x`` over ``repeats`` windows of ``seconds`` (torch on ``threads``)."""
    with torch_threads(threads):
        forward(x, 1)
        rates = []
        for r in range(repeats):
            calls, t0 = 0, time.perf_counter()
            while calls == 0 or time.perf_counter() - t0 < seconds:
                forward(x, 2 + r * 1000 + calls)
                calls += 1
            rates.append(len(x) * calls / (time.perf_counter() - t0))
    return statistics.median(rates)


def run_condition(args, load: int, reference: dict, compiled: dict, notes: dict) -> list[dict[str, Any]]:
    """Every cell of one load condition: estimator x backend x threads x batch."""
    rows = []
    for name in args.estimators:
        ref_est = load_estimator(name, backend="torch")
        for backend in args.backends:
            for threads in args.threads:
                forward = None
                if backend == "onnxruntime" and not onnxruntime_available():
                    notes[backend] = "onnxruntime is not installed"
                else:
                    forward = make_forward(name, backend, threads, compiled)
                for batch in args.batches:
                    x = (
                        np.random.default_rng([args.seed, batch])
                        .uniform(0.2, 11.0, (batch, 128))
                        .astype(np.float32)
                    )
                    row = {
                        "load": load,
                        "estimator": name,
                        "backend": backend,
                        "threads": threads,
                        "batch": batch,
                    }
                    if forward is None:
                        rows.append({**row, "scans_per_s": None})
                        continue
                    t0 = time.perf_counter()
                    try:
                        with torch_threads(threads):
                            got = forward(x, 0)  # includes an onnxruntime session's build, a torch.compile
                    except Exception as exc:  # torch.compile raises many types where it cannot compile here
                        notes[backend] = f"{type(exc).__name__}: {exc}"[:400]
                        forward = None
                        rows.append({**row, "scans_per_s": None})
                        continue
                    first = time.perf_counter() - t0
                    if (name, batch) not in reference:  # on one thread: results can depend on the count
                        with torch_threads(1):
                            reference[(name, batch)] = module_forward(ref_est, ref_est.networks, True)(x, 0)
                    diff = max(
                        float(np.abs(a - b).max()) for a, b in zip(got, reference[(name, batch)], strict=True)
                    )
                    rate = measure(forward, x, threads, args.seconds, args.repeats)
                    rows.append({**row, "scans_per_s": round(rate, 1), "first_call_s": round(first, 3),
                                 "max_abs_diff_m": diff})  # fmt: skip
                    print(f"load={load} {name:>10} {backend:>20} threads={threads} B={batch:>3} "
                          f"{rate:10.0f} scans/s  first call {first:6.2f} s  diff {diff:.1e} m", flush=True)  # fmt: skip
    return rows


def best_cells(rows: list[dict]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per condition (idle/load), estimator and batch: the fastest backend and thread count."""
    best: dict[str, dict[str, dict[str, Any]]] = {}
    for r in rows:
        if r["scans_per_s"] is None:
            continue
        cond = best.setdefault("idle" if r["load"] == 0 else "load", {}).setdefault(r["estimator"], {})
        key = f"batch{r['batch']}"
        if key not in cond or r["scans_per_s"] > cond[key]["scans_per_s"]:
            cond[key] = {k: r[k] for k in ("backend", "threads", "scans_per_s")}
    return best


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/inference_speed.json"))
    p.add_argument("--seconds", type=float, default=0.5, help="measuring window per repeat [s]")
    p.add_argument("--repeats", type=int, default=3, help="windows per cell (the median is reported)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--load", default="both", help="idle (0), beside one busy process (1) or both")
    p.add_argument("--estimators", default=",".join(ESTIMATORS), help="comma-separated subset")
    p.add_argument("--backends", default=",".join(BACKENDS), help="comma-separated subset")
    p.add_argument("--batches", default=",".join(map(str, BATCHES)), help="comma-separated batch sizes")
    p.add_argument("--threads", default=",".join(map(str, THREADS)), help="comma-separated thread counts")
    args = p.parse_args(argv)
    try:
        conditions = load_conditions(args.load)
        args.estimators = _choices("--estimators", args.estimators, ESTIMATORS)
        args.backends = _choices("--backends", args.backends, BACKENDS)
        args.batches = [_positive("--batches", v) for v in args.batches.split(",")]
        args.threads = [_positive("--threads", v) for v in args.threads.split(",")]
        if args.seconds <= 0 or args.repeats < 1:
            raise ValueError(
                f"--seconds must be > 0 and --repeats >= 1, got {args.seconds} and {args.repeats}"
            )
    except ValueError as exc:
        p.error(str(exc))
    with locked_out(p, args.out):
        record = provenance(weights_files(args.estimators))
        load_start = os.getloadavg()
        reference: dict = {}
        compiled: dict = {}
        notes: dict[str, str] = {}
        rows = []
        for load in conditions:
            with cpu_load(load):
                rows += run_condition(args, load, reference, compiled, notes)
        best = best_cells(rows)
        idle = best.get("idle", {})
        figures = {
            f"{name}_batch64_scans_per_s": idle[name]["batch64"]["scans_per_s"]
            for name in ("laplace+", "mc_dropout")
            if "batch64" in idle.get(name, {})
        }
        out = {
            "benchmark": "inference_speed",
            "seed": args.seed,
            "seconds_per_window": args.seconds,
            "repeats": args.repeats,
            "n_beams": 128,
            "machine": {
                "python": platform.python_version(),
                "processor": platform.machine(),
                "cpus": os.cpu_count(),
                "torch": torch.__version__,
                "onnxruntime": _version("onnxruntime"),
                "load_average_start": [round(v, 2) for v in load_start],
                "load_average_end": [round(v, 2) for v in os.getloadavg()],
            },
            "provenance": record,
            "rows": rows,
            "notes": notes,
            "best": best,
            "figures": figures,
            "targets": TARGETS,
            "meets_targets": {k: v >= TARGETS[k] for k, v in figures.items()},
        }
        atomic_write_text(args.out, json.dumps(out, indent=2) + "\n")
        print(json.dumps({"best": best, "figures": figures, "meets_targets": out["meets_targets"]}, indent=2))
        print(f"wrote {args.out}")


def _choices(option: str, value: str, known: tuple[str, ...]) -> list[str]:
    picked = [v for v in value.split(",") if v]
    unknown = [v for v in picked if v not in known]
    if unknown or not picked:
        raise ValueError(
            f"{option}: unknown {', '.join(unknown) or 'empty list'} (known: {', '.join(known)})"
        )
    return picked


def _positive(option: str, value: str) -> int:
    if not value.isdigit() or int(value) < 1:
        raise ValueError(f"{option}: expected positive integers, got {value!r}")
    return int(value)


def _version(module: str) -> str | None:
    try:
        from importlib import metadata

        return metadata.version(module)
    except Exception:  # not installed
        return None


if __name__ == "__main__":
    main()
