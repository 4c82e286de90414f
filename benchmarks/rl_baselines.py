"""PPO baselines on uncertainty channels for RL (beyond the paper): train on generated floors, evaluate on the
held-out built-in floors, against the go-to-goal heuristic.

Configurations (Stable-Baselines3 PPO through ``uncertnav_env.rl.training.train`` on the native vector env):

* ``laser``: laser only;
* ``laplace``: laser + hallucinated y-hat + uncertainty u-hat (Ours-Laplace networks);
* ``laplace_map``: ``laplace`` + the uncertainty-map image of the map wrapper (CNN);
* ``oracle``: the true distance y as the channels (an upper bound);
* ``laplace_plus``: laser + y-hat and u-hat of H+ and its Laplace U (beyond the paper).

Each configuration trains with ``--seeds`` seeds for the same wall-clock budget (``--minutes`` each, two runs
at a time on the two cores) or env-step budget (``--steps``), whichever ends first, on ``--train-env`` (default ``UncertNavProceduralRoomTask-v0``: room-level tasks,
1-4 m, a floor per reset from 100 generated ones), then is evaluated on the tasks of that preset on each of
``--eval-worlds`` (default the built-in floors ``teaching_room``, ``office_floor3`` and ``university_floor``,
never seen in training), the same seeded tasks for every policy. ``--n-envs`` robots per run (16), 2,048 env
steps per update whatever their number; ``--threads 2`` runs each rollout's lidar and network forward and each
update on two threads (for a run alone on an idle 2-core machine). A run whose folder holds a finished run
(``train.json`` and every held-out evaluation) is read back, not retrained: an interrupted benchmark goes on
where it stopped, and a configuration can get its own budget from an earlier invocation. Writes ``--out``/results.json, table.md and
learning_curves.png (success and collisions by material against env steps, on the training preset).

    python benchmarks/rl_baselines.py --out FOLDER [--minutes 5] [--seeds 0 1 2] [--episodes 60]
    python benchmarks/rl_baselines.py --train-env UncertNavRoomTask-v0 --eval-worlds teaching_room \
        --minutes 15 --seeds 0 1 --episodes 200 --out benchmarks/results/rl/room
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from _out import locked_out

TRAIN_ID = "UncertNavProceduralRoomTask-v0"
HELD_OUT = ("teaching_room", "office_floor3", "university_floor")
CONFIGS = {
    "laser": ({}, None),
    "laplace": ({"uncertainty": "laplace"}, None),
    "laplace_map": ({"uncertainty": "laplace"}, {}),
    "oracle": ({"uncertainty": "oracle"}, None),
    "laplace_plus": ({"uncertainty": "laplace+"}, None),
}
STEPS_PER_UPDATE = 2048
FOLDER_ENTRIES = ("results.json", "table.md", "learning_curves.png", "runs")
"""What ``--out`` holds; a folder with anything else is refused."""


def hyperparameters(n_envs: int, ent_coef: float = 0.0) -> dict:
    """PPO: 2,048 env steps per update (``n_steps`` = 2048 / ``n_envs``, 128 with the default 16 robots), 5
    epochs of minibatches of 512, SB3's default 64 x 64 MLPs (and NatureCNN for the map image); everything
    else SB3's defaults (lr 3e-4, gamma 0.99, GAE 0.95, clip 0.2, no entropy bonus unless ``ent_coef``)."""
    hp = {"n_steps": STEPS_PER_UPDATE // n_envs, "batch_size": 512, "n_epochs": 5, "net_arch": [64, 64]}
    return hp | ({"ent_coef": ent_coef} if ent_coef else {})


EVAL_SEED = 50_000


def run_one(name: str, seed: int, args: argparse.Namespace) -> dict:
    """Train one configuration (in this process) and evaluate it on the held-out floors."""
    import torch

    from uncertnav_env.rl.config import TrainConfig
    from uncertnav_env.rl.run_evaluation import evaluate_run
    from uncertnav_env.rl.training import train

    torch.set_num_threads(1)
    env_kwargs, map_wrapper = CONFIGS[name]
    if args.weights is not None and env_kwargs.get("uncertainty") not in (None, "oracle"):
        env_kwargs = {**env_kwargs, "weights": str(args.weights)}
    run_dir = args.out / "runs" / f"{name}_seed{seed}"
    config = TrainConfig(
        env_id=args.train_env,
        env_kwargs=env_kwargs,
        map_wrapper=map_wrapper,
        total_steps=args.steps,
        n_envs=args.n_envs,
        processes=args.processes,
        numba_threads=args.threads,
        torch_threads=args.threads,
        seed=seed,
        eval_every=250_000,
        eval_episodes=40,
        checkpoint_every=1_000_000,
        hyperparameters=hyperparameters(args.n_envs, args.ent_coef),
        tensorboard=False,
    )
    trained = train(config, run_dir, progress=False, time_limit_s=60.0 * args.minutes)
    held_out = {}
    for world in args.eval_worlds:
        result = evaluate_run(run_dir, world=world, episodes=args.episodes, seed=EVAL_SEED)
        result.write(run_dir / "held_out" / world)
        held_out[world] = result.summary()
    curve = json.loads((run_dir / "evaluations.json").read_text())
    return {"config": name, "seed": seed, "train": trained, "held_out": held_out, "curve": curve}


def finished_run(name: str, seed: int, args: argparse.Namespace) -> dict | None:
    """The record of a run that an earlier invocation trained and evaluated on every ``--eval-worlds`` (read
    back from its folder, whatever its budget), or None."""
    run_dir = args.out / "runs" / f"{name}_seed{seed}"
    paths = [run_dir / "held_out" / f"{world}.json" for world in args.eval_worlds]
    if not (run_dir / "train.json").is_file() or not all(p.is_file() for p in paths):
        return None
    held_out = {w: json.loads(p.read_text())["summary"] for w, p in zip(args.eval_worlds, paths, strict=True)}
    curve = json.loads((run_dir / "evaluations.json").read_text())
    train = json.loads((run_dir / "train.json").read_text())
    return {"config": name, "seed": seed, "train": train, "held_out": held_out, "curve": curve}


def heuristic(args: argparse.Namespace) -> dict:
    from uncertnav_env.evaluation import evaluate

    return {
        world: evaluate(
            "go_to_goal", args.train_env, world=world, episodes=args.episodes, seed=EVAL_SEED
        ).summary()
        for world in args.eval_worlds
    }


def pooled(summaries: list[dict]) -> dict:
    """Counts pooled over seeds and floors, with Wilson intervals; SPL and length means."""
    from uncertnav_env.stats import wilson_interval

    n = sum(s["episodes"] for s in summaries)
    out = {"episodes": n}
    for key in ("success", "collision", "timeout"):
        k = sum(s[key]["count"] for s in summaries)
        out[key] = {"count": k, "rate": k / n, "ci95": list(wilson_interval(k, n))}
    materials: dict[str, int] = {}
    for s in summaries:
        for m, r in s["collision_by_material"].items():
            materials[m] = materials.get(m, 0) + r["count"]
    out["collision_by_material"] = {m: c / n for m, c in sorted(materials.items())}
    out["spl"] = float(
        np.average([s["spl"]["mean"] for s in summaries], weights=[s["episodes"] for s in summaries])
    )
    return out


def table(rows: dict[str, dict], per_seed: dict[str, list[float]], steps: dict[str, list[int]]) -> str:
    lines = [
        "| policy | env steps (per seed) | success [95% CI] | per-seed success | collision | glass | wood | SPL |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, p in rows.items():
        s, c = p["success"], p["collision"]
        glass = p["collision_by_material"].get("glass", 0.0)
        wood = p["collision_by_material"].get("wood", 0.0)
        seeds = ", ".join(f"{x:.0%}" for x in per_seed.get(name, [])) or "-"
        st = ", ".join(f"{x / 1e6:.2f}M" for x in steps.get(name, [])) or "-"
        lines.append(
            f"| {name} | {st} | {s['rate']:.1%} [{s['ci95'][0]:.1%}-{s['ci95'][1]:.1%}] | {seeds} | "
            f"{c['rate']:.1%} | {glass:.1%} | {wood:.1%} | {p['spl']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def plot(runs: list[dict], path: Path, train_env: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    colours = {name: f"C{i}" for i, name in enumerate(CONFIGS)}
    for r in runs:
        curve = sorted(r["curve"], key=lambda e: e["step"])
        steps = [e["step"] / 1e6 for e in curve]
        kw = {"color": colours[r["config"]], "alpha": 0.8, "label": r["config"] if r["seed"] == 0 else None}
        axes[0].plot(steps, [e["success"]["rate"] for e in curve], "-o", ms=3, **kw)
        axes[1].plot(
            steps,
            [e["collision_by_material"].get("glass", {}).get("rate", 0.0) for e in curve],
            "-o",
            ms=3,
            **kw,
        )
        axes[2].plot(
            steps,
            [e["collision_by_material"].get("wood", {}).get("rate", 0.0) for e in curve],
            "-o",
            ms=3,
            **kw,
        )
    for ax, title in zip(
        axes, ("success", "collision with glass", "collision with wood (tables, benches)"), strict=True
    ):
        ax.set_xlabel("env steps [millions]")
        ax.set_title(title)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"PPO on {train_env} (training preset, 40 seeded episodes per point; one line per seed)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summarise(runs: list[dict], g2g: dict, args: argparse.Namespace):
    """Pooled rows per policy, per-seed success, steps per run and mean success per evaluation world."""
    rows = {"go_to_goal heuristic": pooled(list(g2g.values()))}
    per_seed, steps = {}, {}
    for name in args.configs:
        mine = [r for r in runs if r["config"] == name]
        rows[f"PPO {name}"] = pooled([s for r in mine for s in r["held_out"].values()])
        per_seed[f"PPO {name}"] = [pooled(list(r["held_out"].values()))["success"]["rate"] for r in mine]
        steps[f"PPO {name}"] = [r["train"]["steps"] for r in mine]
    per_floor = {
        world: {"go_to_goal heuristic": g2g[world]["success"]["rate"]}
        | {
            f"PPO {n}": float(
                np.mean([r["held_out"][world]["success"]["rate"] for r in runs if r["config"] == n])
            )
            for n in args.configs
        }  # fmt: skip
        for world in args.eval_worlds
    }
    return rows, per_seed, steps, per_floor


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="result folder (new, or one of an earlier run)")
    p.add_argument("--minutes", type=float, default=5.0, help="training wall time per run [min]")
    p.add_argument(
        "--steps",
        type=int,
        default=20_000_000,
        help="training env steps per run (with --minutes: which comes first)",
    )
    p.add_argument("--processes", type=int, default=1, help="worker processes per run (SB3ProcessVecEnv)")
    p.add_argument("--n-envs", type=int, default=16, help="training robots per run (default 16)")
    p.add_argument(
        "--threads", type=int, default=1, help="threads of the rollouts' lidar/network and the updates"
    )
    p.add_argument(
        "--weights", type=Path, help="folder of retrained weights files (default: the shipped ones)"
    )
    p.add_argument("--ent-coef", type=float, default=0.0, help="PPO's entropy bonus (default 0: none)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--episodes", type=int, default=60, help="evaluation episodes per held-out floor")
    p.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    p.add_argument("--parallel", type=int, default=2, help="runs at a time (one core each)")
    p.add_argument("--train-env", default=TRAIN_ID, help=f"training preset (default {TRAIN_ID})")
    p.add_argument("--eval-worlds", nargs="+", default=list(HELD_OUT), help="worlds of the evaluation")
    p.add_argument("--run", nargs=2, metavar=("CONFIG", "SEED"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.run:  # a worker: one run, its record as JSON on stdout's last line
        record = run_one(args.run[0], int(args.run[1]), args)
        print(json.dumps(record))
        return
    with locked_out(p, args.out, FOLDER_ENTRIES, "rl_baselines results"):
        t0 = time.perf_counter()
        jobs = [(name, seed) for name in args.configs for seed in args.seeds]

        def launch(job):
            done = finished_run(*job, args)
            if done is not None:
                print(f"read back {job[0]} seed {job[1]} ({done['train']['steps']:,} steps)", flush=True)
                return done
            cmd = [sys.executable, __file__, "--run", job[0], str(job[1]), "--out", str(args.out),
                   "--minutes", str(args.minutes), "--episodes", str(args.episodes), "--train-env", args.train_env,
                   "--steps", str(args.steps), "--processes", str(args.processes), "--n-envs", str(args.n_envs),
                   "--threads", str(args.threads), "--ent-coef", str(args.ent_coef),
                   *(["--weights", str(args.weights)] if args.weights is not None else []),
                   "--eval-worlds", *args.eval_worlds]  # fmt: skip
            done = subprocess.run(
                cmd, capture_output=True, text=True, timeout=60 * args.minutes + 1800, check=False
            )
            if done.returncode != 0:
                raise RuntimeError(f"run {job}: {done.stderr[-2000:]}")
            print(f"finished {job[0]} seed {job[1]}", flush=True)
            return json.loads(done.stdout.strip().splitlines()[-1])

        with ThreadPoolExecutor(args.parallel) as pool:
            runs = list(pool.map(launch, jobs))
        g2g = heuristic(args)
        rows, per_seed, steps, per_floor = summarise(runs, g2g, args)
        text = table(rows, per_seed, steps)
        out = {
            "benchmark": "rl_baselines",
            "train_env": args.train_env,
            "eval_worlds": list(args.eval_worlds),
            "minutes_per_run": args.minutes,
            "steps_per_run": args.steps,
            "processes_per_run": args.processes,
            "seeds": args.seeds,
            "episodes_per_floor": args.episodes,
            "eval_seed": EVAL_SEED,
            "hyperparameters": hyperparameters(args.n_envs, args.ent_coef),
            "n_envs": args.n_envs,
            "threads": args.threads,
            "pooled": rows,
            "success_per_floor": per_floor,
            "runs": [{k: v for k, v in r.items() if k != "curve"} for r in runs],
            "wall_s": time.perf_counter() - t0,
        }
        from uncertnav_env.atomic import atomic_write_text
        from uncertnav_env.evaluation import to_jsonable

        atomic_write_text(args.out / "results.json", json.dumps(to_jsonable(out), indent=1) + "\n")
        atomic_write_text(args.out / "table.md", text)
        plot(runs, args.out / "learning_curves.png", args.train_env)
        print(text)
        print(json.dumps(per_floor, indent=1))


if __name__ == "__main__":
    main()
