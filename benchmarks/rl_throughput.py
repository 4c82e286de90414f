"""PPO training throughput (env steps per second of ``PPO.learn``, rollouts and updates together) on the native
vector env, side by side: laser only and laplace+ channels; robot counts and update sizes (``LAYOUTS``: the
trainer's defaults first), two worker processes (:class:`uncertnav_env.envs.sb3.SB3ProcessVecEnv`) and two
threads; against SB3 PPO over 8 ``DummyVecEnv`` envs (``n_steps`` 256, batch 512), the usual way to train a
gymnasium env. Each row also gives the share of the wall time spent in the PPO updates (the rest: rollouts).
Measured idle and beside one other CPU-bound process (``--load``).

Seeded; writes JSON (``--out``) with the machine's load average before each measurement.

    python benchmarks/rl_throughput.py [--steps 40960] [--load both] [--out benchmarks/results/rl/throughput.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from _load import cpu_load, load_conditions
from _out import locked_out

from uncertnav_env.atomic import atomic_write_text

ENV_ID = "UncertNavRoomTask-v0"
TARGETS = {"laser": 20_000, "laplace+": 8_000}
"""Env steps per second of PPO training (idle) the trainer should reach; under load at least
:data:`LOAD_SHARE` of that."""
LOAD_SHARE = 0.4
LAYOUTS = {
    "defaults": (None, 1, 1, {}),
    "n16_b512": (16, 1, 1, {"n_steps": 128, "batch_size": 512, "n_epochs": 5}),
    "n64_b512": (64, 1, 1, {"n_steps": 32, "batch_size": 512, "n_epochs": 5}),
    "n64_b2048": (64, 1, 1, {"n_steps": 64, "batch_size": 2048, "n_epochs": 5}),
    "n128_b4096": (128, 1, 1, {"n_steps": 32, "batch_size": 4096, "n_epochs": 5}),
    "defaults_t2": (None, 1, 2, {}),
    "defaults_p2": (None, 2, 1, {}),
}
"""Name -> (robots (None: the trainer's default), worker processes, threads, PPO overrides). With 2 threads the
vector env's lidar kernel and network forward run on two numba/torch threads during the rollouts, and the PPO
update on two torch threads (``TrainConfig.numba_threads`` and ``torch_threads``)."""


def ppo_steps_per_s(venv, params: dict, steps: int, seed: int, threads: int = 1) -> tuple[float, float]:
    """Env steps per second of ``PPO.learn(steps)`` on ``venv`` after one warm-up update (the updates on
    ``threads`` torch threads), and the share of that time spent in the updates."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from uncertnav_env.rl.training import phase_threads_callback

    class Phases(BaseCallback):
        def __init__(self):
            super().__init__()
            self.update_s, self._mark = 0.0, None

        def _on_rollout_start(self) -> None:
            if self._mark is not None:
                self.update_s += time.perf_counter() - self._mark

        def _on_rollout_end(self) -> None:
            self._mark = time.perf_counter()

        def _on_step(self) -> bool:
            return True

    venv = VecNormalize(venv, norm_obs=False)
    model = PPO("MultiInputPolicy", venv, seed=seed, device="cpu", **params)
    batch = model.n_steps * venv.num_envs
    model.learn(batch, callback=phase_threads_callback(threads))  # warm-up: numba, first forwards, workers
    phases, done = Phases(), model.num_timesteps
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False, callback=[phase_threads_callback(threads), phases])
    end = time.perf_counter()
    phases.update_s += end - phases._mark  # the last update (no rollout follows it)
    venv.close()
    elapsed = end - t0
    return (model.num_timesteps - done) / elapsed, phases.update_s / elapsed


def dummy_vec_env_steps_per_s(env_kwargs: dict, steps: int, seed: int) -> float:
    """SB3 PPO over ``make_vec_env(ENV_ID, 8)`` (a ``DummyVecEnv`` of single envs), n_steps 256, batch 512."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(ENV_ID, 8, seed=seed, env_kwargs=env_kwargs)
    model = PPO("MultiInputPolicy", venv, n_steps=256, batch_size=512, seed=seed, device="cpu")
    model.learn(2048)
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - t0
    venv.close()
    return steps / elapsed


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=40_960, help="measured env steps per configuration")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--load", default="both", help="idle (0), beside one busy process (1) or both")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/rl/throughput.json"))
    args = p.parse_args()
    try:
        conditions = load_conditions(args.load)
    except ValueError as exc:
        p.error(str(exc))
    with locked_out(p, args.out):
        import torch

        from uncertnav_env.envs.sb3 import sb3_vec_env
        from uncertnav_env.rl.config import PPOParams, TrainConfig

        torch.set_num_threads(1)
        defaults = PPOParams().sb3_kwargs()
        rows = []
        for load in conditions:
            condition = "idle" if load == 0 else "load"
            with cpu_load(load):
                for channels, kwargs in (("laser", {}), ("laplace+", {"uncertainty": "laplace+"})):
                    for layout, (n, processes, threads, overrides) in LAYOUTS.items():
                        n = TrainConfig().n_envs if n is None else n
                        before = os.getloadavg()[0]
                        venv = sb3_vec_env(ENV_ID, n, processes=processes, threads=threads, **kwargs)
                        params = defaults | overrides
                        rate, update_share = ppo_steps_per_s(venv, params, args.steps, args.seed, threads)
                        rows.append({"condition": condition, "channels": channels, "layout": layout, "robots": n,
                                     "processes": processes, "threads": threads, "n_steps": params["n_steps"],
                                     "batch_size": params["batch_size"], "n_epochs": params["n_epochs"],
                                     "steps_per_s": round(rate, 1), "update_share": round(update_share, 3),
                                     "load_before": before})  # fmt: skip
                        print(f"{condition} {channels:8s} {layout:12s} {rate:8.0f} env-steps/s, updates "
                              f"{update_share:.0%} (load {before:.2f})", flush=True)  # fmt: skip
                    before = os.getloadavg()[0]
                    rate = dummy_vec_env_steps_per_s(kwargs, args.steps, args.seed)
                    rows.append({"condition": condition, "channels": channels, "layout": "sb3_dummyvecenv_8",
                                 "robots": 8, "processes": 1, "steps_per_s": round(rate, 1),
                                 "load_before": before})  # fmt: skip
                    print(f"{condition} {channels:8s} dummy8       {rate:8.0f} env-steps/s", flush=True)

        def rate(condition, channels, layout="defaults"):
            found = [r["steps_per_s"] for r in rows if r["condition"] == condition and r["channels"] == channels
                     and r["layout"] == layout]  # fmt: skip
            return found[0] if found else None

        targets = {}
        for channels, target in TARGETS.items():
            idle, loaded = rate("idle", channels), rate("load", channels)
            targets[channels] = {
                "target_idle": target,
                "defaults_idle": idle,
                "met_idle": None if idle is None else bool(idle >= target),
                "defaults_under_load": loaded,
                "met_under_load": None
                if idle is None or loaded is None
                else bool(loaded >= LOAD_SHARE * idle),
            }
        out = {
            "benchmark": "rl_throughput",
            "env_id": ENV_ID,
            "steps": args.steps,
            "seed": args.seed,
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
            "defaults": {
                "robots": TrainConfig().n_envs,
                **{k: defaults[k] for k in ("n_steps", "batch_size", "n_epochs")},
            },
            "rows": rows,
            "targets": targets,
            "load_rule": f"under load the defaults reach >= {LOAD_SHARE:g} x their idle rate",
        }
        atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
