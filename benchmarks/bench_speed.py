"""SLIL against PPO, same hyperparameters, same run (SLIL issue, "Speed").

Trains PPO and SLIL on Walker2d-v4 (n_steps 512, batch 64, 10 epochs, one env, VecNormalize on observations),
alternating ``--repeats`` times so both see the same machine load, and reports env-steps/s.  SLIL's rate counts
only the iterations that step the env (λ = 2: every second iteration; the BC-only ones in between spend no env
steps and are timed separately), and the share of that time spent scoring states with the flow.

    python benchmarks/bench_speed.py [--env Walker2d-v4] [--iterations 20] [--repeats 2] [--threads 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from common import RESULTS_DIR, append_row, command_line, write_section
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from sb3_slil import SLIL

CSV = RESULTS_DIR / "bench_speed.csv"
HYPERPARAMS = dict(n_steps=512, batch_size=64, n_epochs=10, verbose=0, device="cpu")


class _Timer:
    """Wraps a bound method and adds its wall time to ``self.total`` (and to a per-call list)."""

    def __init__(self, owner, name):
        self.original = getattr(owner, name)
        self.calls = []
        setattr(owner, name, self)

    def __call__(self, *args, **kwargs):
        started = time.perf_counter()
        try:
            return self.original(*args, **kwargs)
        finally:
            self.calls.append(time.perf_counter() - started)


def run_ppo(env_id: str, steps: int, seed: int) -> dict:
    model = PPO("MlpPolicy", VecNormalize(make_vec_env(env_id, n_envs=1, seed=seed), norm_reward=False),
                seed=seed, **HYPERPARAMS)
    started = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - started
    return {"algo": "PPO", "env_steps": model.num_timesteps, "wall_s": wall, "env_step_wall_s": wall,
            "steps_per_s": model.num_timesteps / wall, "scoring_share": 0.0, "bc_only_wall_s": 0.0}


def run_slil(env_id: str, steps: int, seed: int) -> dict:
    model = SLIL("MlpPolicy", VecNormalize(make_vec_env(env_id, n_envs=1, seed=seed), norm_reward=False),
                 seed=seed, lambda_gate=2, **HYPERPARAMS)
    collect, train = _Timer(model, "collect_rollouts"), _Timer(model, "train")
    scoring = _Timer(model.reward_wrapper, "reward_fn")
    gates = []
    original_collect = collect.original

    def collect_and_note_gate(*args, **kwargs):
        result = original_collect(*args, **kwargs)
        gates.append(model._gate_open)
        return result

    collect.original = collect_and_note_gate
    started = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - started
    gates = np.array(gates[: len(train.calls)])
    collect_t, train_t = np.array(collect.calls[: len(gates)]), np.array(train.calls[: len(gates)])
    open_wall = float((collect_t + train_t)[gates].sum())
    closed_wall = float((collect_t + train_t)[~gates].sum())
    return {"algo": "SLIL", "env_steps": model.num_timesteps, "wall_s": wall, "env_step_wall_s": open_wall,
            "steps_per_s": model.num_timesteps / open_wall, "scoring_share": sum(scoring.calls) / open_wall,
            "bc_only_wall_s": closed_wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Walker2d-v4")
    parser.add_argument("--iterations", type=int, default=20, help="env-stepping iterations per run")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    steps = args.iterations * HYPERPARAMS["n_steps"]
    results = []
    for repeat in range(args.repeats):
        for run in (run_ppo, run_slil):
            result = run(args.env, steps, seed=repeat)
            result.update(env_id=args.env, repeat=repeat, threads=args.threads, command=command_line())
            append_row(CSV, {k: (round(v, 4) if isinstance(v, float) else v) for k, v in result.items()})
            results.append(result)
            print(result)
    ppo = np.mean([r["steps_per_s"] for r in results if r["algo"] == "PPO"])
    slil_rows = [r for r in results if r["algo"] == "SLIL"]
    slil = np.mean([r["steps_per_s"] for r in slil_rows])
    share = np.mean([r["scoring_share"] for r in slil_rows])
    bc_only = np.mean([r["bc_only_wall_s"] for r in slil_rows])
    write_section("bench_speed", "Training speed: SLIL against PPO (SLIL issue)", [
        f"{args.env}, n_steps 512, batch 64, 10 epochs, one env, {args.iterations} env-stepping iterations per "
        f"run ({steps} env steps), {args.repeats} alternating repeats, {args.threads} torch thread(s).", "",
        "| | env steps/s | ratio to PPO |", "|---|---:|---:|",
        f"| PPO | {ppo:,.0f} | 1.00 |",
        f"| SLIL (λ = 2; iterations that step the env) | {slil:,.0f} | {slil / ppo:.2f} |", "",
        f"Share of SLIL's env-stepping time spent scoring states with the flow: {100 * share:.1f}% (one batched "
        f"solve per rollout). The BC-only iterations in between took {bc_only:.1f} s per run in all and spend no "
        "env steps. Raw rows: `benchmarks/results/bench_speed.csv`.",
    ])


if __name__ == "__main__":
    main()
