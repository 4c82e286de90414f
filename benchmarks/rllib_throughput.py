"""RLlib sampling throughput: one env runner (the driver's, on one torch thread) stepping N robots of the room
preset through RLlib's new API stack (FlattenObservations connector, PPO's default RLModule), over the native
vector env (``vector_entry_point``) and over gymnasium's ``SyncVectorEnv`` of single envs (``sync``), idle and
beside one busy process (``--load``). Env steps per second of ``EnvRunner.sample`` (connectors, module forward,
env step, episode bookkeeping), the best of ``--repeats`` interleaved measurements per cell; plus one PPO
iteration (sample + update) per mode. Needs the ``rllib`` extra (gymnasium 1.2.2: .ci/constraints-rllib.txt).

    python benchmarks/rllib_throughput.py                     # 16 robots, idle and loaded: about 2 minutes
    python benchmarks/rllib_throughput.py --steps 1024 --load 0 --repeats 1   # a quick look
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from _load import cpu_load, load_conditions
from _out import locked_out

from uncertnav_env.atomic import atomic_write_text

DEFAULT_OUT = Path("benchmarks/results/rl/rllib_throughput.json")
MODES = ("vector_entry_point", "sync")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="UncertNavRoomTask-v0")
    p.add_argument("--n-envs", type=int, default=16, help="robots of the env runner")
    p.add_argument("--steps", type=int, default=8192, help="env steps per measurement")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--load", default="both", help="idle (0), beside one busy process (1) or both")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    try:
        conditions = load_conditions(args.load)
    except ValueError as exc:
        p.error(str(exc))
    from uncertnav_env.rl.rllib import RLlibConfig, algorithm_config, rllib_available

    if not rllib_available():
        print('rllib_throughput: RLlib is not installed (pip install -c .ci/constraints-rllib.txt -e ".[rllib]")',
              file=sys.stderr)  # fmt: skip
        return 2
    with locked_out(p, args.out):
        import ray
        import torch

        torch.set_num_threads(
            1
        )  # as uncertnav-rl train (torch_threads 1): more threads thrash on 2 busy cores
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        algos = {}
        try:
            for mode in MODES:
                config = RLlibConfig(env_id=args.env, n_envs=args.n_envs, vectorize=mode)
                algos[mode] = algo = algorithm_config(config).build_algo()
                algo.env_runner.sample(num_timesteps=2 * args.n_envs, explore=True)  # warm-up (numba, torch)
            cells = []
            for load in conditions:
                with cpu_load(load):
                    best = dict.fromkeys(MODES, 0.0)
                    for _ in range(args.repeats):
                        for mode, algo in algos.items():  # interleaved: both modes see the same machine
                            t0 = time.perf_counter()
                            algo.env_runner.sample(num_timesteps=args.steps, explore=True)
                            best[mode] = max(best[mode], args.steps / (time.perf_counter() - t0))
                    iteration = {}
                    for mode, algo in algos.items():
                        t0 = time.perf_counter()
                        result = algo.train()
                        iteration[mode] = {"s": time.perf_counter() - t0,
                                           "env_steps": int(result["num_env_steps_sampled_lifetime"])}  # fmt: skip
                for mode in MODES:
                    cells.append({"mode": mode, "load": load, "sample_env_steps_per_s": best[mode],
                                  "ppo_iteration_s": iteration[mode]["s"]})  # fmt: skip
                    print(f"load {load} {mode:>18}: {best[mode]:7.0f} env-steps/s sampling, one PPO iteration "
                          f"{iteration[mode]['s']:.1f} s", flush=True)  # fmt: skip
        finally:
            for algo in algos.values():
                algo.stop()
            ray.shutdown()
        ratio = {load: next(c["sample_env_steps_per_s"] for c in cells if c["mode"] == MODES[0] and c["load"] == load)
                 / next(c["sample_env_steps_per_s"] for c in cells if c["mode"] == MODES[1] and c["load"] == load)
                 for load in conditions}  # fmt: skip
        result = {
            "env": args.env,
            "n_envs": args.n_envs,
            "steps": args.steps,
            "repeats": args.repeats,
            "cells": cells,
            "native_over_sync": {str(k): v for k, v in ratio.items()},
            "machine": {"cores": os.cpu_count(), "loadavg_end": os.getloadavg()},
        }
        atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
        print(
            f"native vector env / SyncVectorEnv: {', '.join(f'{r:.2f}x (load {k})' for k, r in ratio.items())}"
        )
        print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
