"""Seed scaling: the seeds of one PPO configuration on the room preset trained as a seed group three ways, serially
in this process (``--jobs 1``), as Ray tasks on a new local Ray with 2 CPUs (``--ray local``) and in 2 worker
processes (``--jobs 2``), idle and beside one busy process (``--load``). Measures, per load condition:

* the wall time of each way (Ray's start-up included) and the speed-up serial / Ray (target >= 1.8) and
  serial / ``--jobs 2``; Ray runs every seed at once on an equal share of the C CPUs, so the bound is min(C, N)
  (5 seeds on 2: 2.0), while ``--jobs 2``'s waves bound it at N / ceil(N / 2) (5 seeds: 1.67);
* identical results: every seed's final evaluation (its episodes and summary) and the sha256 of its final
  model's parameters equal the serial run's, seed by seed;
* where the time goes: each seed's training time (``train.json``: rollouts, updates) in each way, so how much
  longer a seed trains beside another one, and the rest of the wall time (Ray's and the workers' start-up and
  imports, env set-up, the final evaluations, the idle tail of the last wave).

    python benchmarks/seed_scaling.py                   # 5 seeds x 131,072 steps, idle and loaded: ~12 minutes
    python benchmarks/seed_scaling.py --load 0          # idle only: about 5 minutes
    python benchmarks/seed_scaling.py --seeds 2 --steps 2048 --eval-episodes 2 --load 0 --out /tmp/s.json
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import math
import os
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from _load import cpu_load, load_conditions
from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.cli.evaluation_options import parse_env_kwargs
from uncertnav_env.cluster import RaySession, ray_available
from uncertnav_env.provenance import provenance
from uncertnav_env.rl.checkpoints import checkpoint_dir
from uncertnav_env.rl.config import TrainConfig
from uncertnav_env.rl.seeds import seed_folder, train_seeds

DEFAULT_OUT = Path("benchmarks/results/rl/seed_scaling.json")
MODES = ("serial", "ray", "jobs2")
"""The ways a seed group trains: ``--jobs 1``, ``--ray local`` (``--cpus`` CPUs) and ``--jobs 2``."""
TARGET = 1.8
"""serial wall time / Ray wall time on 2 CPUs."""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="UncertNavRoomTask-v0")
    p.add_argument("--seeds", type=int, default=5, help="seeds 0 .. N-1 (default 5)")
    p.add_argument("--steps", type=int, default=131_072, help="env steps per seed (default 131072)")
    p.add_argument("--n-envs", type=int, default=16, help="robots per seed (default 16)")
    p.add_argument("--eval-episodes", type=int, default=20, help="episodes of each seed's final evaluation")
    p.add_argument(
        "--hp", action="append", default=[], metavar="KEY=VALUE", help="PPO hyper-parameter (repeat)"
    )
    p.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray (default 2)")
    p.add_argument("--load", default="both", help="idle (0), beside one busy process (1) or both (default)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    try:
        conditions = load_conditions(args.load)
        config = TrainConfig(env_id=args.env, total_steps=args.steps, n_envs=args.n_envs, eval_every=0,
                             checkpoint_every=0, keep_checkpoints=1, eval_episodes=args.eval_episodes,
                             hyperparameters=parse_env_kwargs(args.hp, "--hp"), tensorboard=False)  # fmt: skip
        if args.seeds < 1 or args.cpus < 1:
            raise ValueError(f"--seeds and --cpus: expected ints >= 1, got {args.seeds} and {args.cpus}")
    except ValueError as exc:
        p.error(str(exc))
    if not ray_available():
        print('seed_scaling: Ray is not installed (pip install -e ".[rl,ray]")', file=sys.stderr)
        return 2
    seeds = tuple(range(args.seeds))
    with locked_out(p, args.out):
        made_by = provenance()
        cells = []
        for load in conditions:
            with cpu_load(load), tempfile.TemporaryDirectory(prefix="seed-scaling-") as tmp:
                for mode in MODES:
                    cells.append(measure(mode, config, seeds, Path(tmp) / mode, args.cpus, load))
                    print(f"load {load} {mode:>6}: {cells[-1]['wall_s']:.1f} s", flush=True)
        summary = summarise(cells, len(seeds), args.cpus)
        result = {
            "benchmark": "seed_scaling",
            "config": {k: v for k, v in config.to_dict().items() if k != "seed"},
            "seeds": list(seeds),
            "cpus": args.cpus,
            "targets": {"serial_over_ray_min": TARGET},
            "summary": summary,
            "cells": cells,
            "machine": {"cores": os.cpu_count()},
            "provenance": made_by,
        }
        atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
        for load, s in summary.items():
            print(f"load {load}: serial {s['serial_s']:.1f} s, Ray {s['ray_s']:.1f} s ({s['speedup_ray']:.2f}x, target "
                  f">= {TARGET}: {'met' if s['target_met'] else 'missed'}; at most {s['ideal_speedup']:.2f}x), "
                  f"--jobs 2 {s['jobs2_s']:.1f} s ({s['speedup_jobs2']:.2f}x); identical to serial: {s['identical']}")  # fmt: skip
        print(args.out)
        return 0 if all(s["identical"] for s in summary.values()) else 1


def measure(mode: str, config: TrainConfig, seeds: tuple[int, ...], out: Path, cpus: int, load: int) -> dict:
    """Train the seed group ``out`` one way (:data:`MODES`): its wall time [s] (Ray's start-up included), the
    load average around it, and per seed its training time and what the results are compared on."""
    before = os.getloadavg()
    t0 = time.perf_counter()
    startup = 0.0
    if mode == "ray":
        session = RaySession("local", num_cpus=cpus)  # train_seeds uses it as it is (a running Ray: as it is)
        startup = session.startup_s
        try:
            train_seeds(config, out, seeds, ray="local", progress=False)
        finally:
            session.close()
    else:
        train_seeds(config, out, seeds, jobs=2 if mode == "jobs2" else 1, progress=False)
    wall = time.perf_counter() - t0
    return {
        "load": load,
        "mode": mode,
        "wall_s": wall,
        "ray_startup_s": startup,
        "loadavg_before": before,
        "loadavg_after": os.getloadavg(),
        "per_seed": {str(s): _seed_result(seed_folder(out, s)) for s in seeds},
    }


def _seed_result(run: Path) -> dict:
    """A seed's training time [s] and the results serial and parallel runs must share: the final evaluation's
    summary and the sha256 of its episodes (JSON) and of the final model's parameters."""
    train = json.loads((run / "train.json").read_text())
    episodes = json.loads((run / "eval" / "final.json").read_text())["episodes"]
    return {
        "train_s": train["wall_s_this_session"],
        "steps": train["steps"],
        "final_evaluation": train["final_evaluation"],
        "episodes_sha256": hashlib.sha256(json.dumps(episodes, sort_keys=True).encode()).hexdigest(),
        "params_sha256": params_sha256(checkpoint_dir(run) / "model.zip"),
    }


def params_sha256(model_zip: Path) -> str:
    """sha256 over the policy's parameters in an SB3 ``model.zip`` (its ``policy.pth``: every tensor's name,
    shape, dtype and bytes, in name order), not over the zip's bytes (which hold time stamps)."""
    import torch

    with zipfile.ZipFile(model_zip) as z:
        state = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu", weights_only=True)
    digest = hashlib.sha256()
    for name in sorted(state):
        tensor = state[name].contiguous()
        digest.update(f"{name}:{tuple(tensor.shape)}:{tensor.dtype}".encode())
        digest.update(tensor.numpy().tobytes())
    return digest.hexdigest()


def summarise(cells: list[dict], n_seeds: int, cpus: int) -> dict:
    """Per load condition: wall times, speed-ups, the wave bound, identity with serial, and where the time went
    (the seeds' training time summed and per seed against serial; the wall time left over per CPU)."""
    out = {}
    for load in sorted({c["load"] for c in cells}):
        by = {c["mode"]: c for c in cells if c["load"] == load}
        serial = by["serial"]
        same = {m: {s: _shared(r) for s, r in c["per_seed"].items()} for m, c in by.items()}
        train = {m: sum(r["train_s"] for r in c["per_seed"].values()) for m, c in by.items()}
        parallel = {"serial": 1, "ray": n_seeds, "jobs2": min(2, n_seeds)}  # seeds running at once
        out[str(load)] = {
            "serial_s": serial["wall_s"],
            "ray_s": by["ray"]["wall_s"],
            "jobs2_s": by["jobs2"]["wall_s"],
            "speedup_ray": serial["wall_s"] / by["ray"]["wall_s"],
            "speedup_jobs2": serial["wall_s"] / by["jobs2"]["wall_s"],
            "ideal_speedup": min(cpus, n_seeds),  # Ray: every seed at once on a share of the CPUs
            "ideal_speedup_jobs2": n_seeds / math.ceil(n_seeds / 2),  # --jobs 2: waves of two
            "target_met": serial["wall_s"] / by["ray"]["wall_s"] >= TARGET,
            "identical": all(same[m] == same["serial"] for m in MODES),
            "identical_by_mode": {m: same[m] == same["serial"] for m in MODES},
            "seeds_train_s": train,
            "seed_train_slowdown": {m: train[m] / train["serial"] for m in MODES},
            "rest_per_cpu_s": {m: by[m]["wall_s"] - train[m] / parallel[m] for m in MODES},
            "ray_startup_s": by["ray"]["ray_startup_s"],
        }
    return out


def _shared(seed: dict) -> dict:
    """What every way of training must give a seed alike (all but its training time)."""
    return {k: v for k, v in seed.items() if k != "train_s"}


if __name__ == "__main__":
    sys.exit(main())
