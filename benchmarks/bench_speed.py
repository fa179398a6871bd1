"""SLIL against PPO, same hyperparameters, same run (SLIL issue, "Speed"); GAIL beside them for reference.

Trains PPO and SLIL on Walker2d-v4 (n_steps 512, batch 64, 10 epochs, one env, VecNormalize on observations)
and reports env-steps/s.  GAIL (``imitation``, the same PPO as its generator, a ``BasicRewardNet``
discriminator with its default 2 updates per round on 512 expert and 512 generator transitions; no
VecNormalize, which would sit between the discriminator and the expert's raw states) is timed the same way.
The models are built side by side and take turns, ``--chunk`` env-stepping iterations each, so that the
machine's speed drifting (this is a shared VM: PPO alone varies by ±15% from one minute to the next) hits all
alike.  SLIL's rate counts only the iterations that step the env (λ = 2: every
second iteration; the BC-only ones in between spend no env steps and are timed separately), and the share of
that time spent scoring states with the flow.

MuJoCo's step time depends on what the policy does (a walker on its feet has ground contacts to solve; a random
one falling over has few), and SLIL's policy imitates the expert from the first iterations on.  So the time
spent inside the simulator itself (the innermost VecEnv's ``step_wait``) is measured for both, and the table
also gives SLIL's rate had its env steps cost what PPO's did: the algorithm's own overhead, separated from the
simulator's.

    python benchmarks/bench_speed.py [--env Walker2d-v4] [--iterations 20] [--chunk 2] [--repeats 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch
from common import RESULTS_DIR, append_row, command_line, write_section
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

from sb3_slil import SLIL

CSV = RESULTS_DIR / "bench_speed.csv"
HYPERPARAMS = dict(n_steps=512, batch_size=64, n_epochs=10, verbose=0, device="cpu")


class _Timer:
    """Wraps a bound method and keeps the wall time of each call."""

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


class _Timed:
    """One model with timers on its iteration's phases; ``gates`` notes, per iteration, whether it stepped."""

    def __init__(self, model):
        self.model = model
        self.gates = []
        self.collect, self.train = _Timer(model, "collect_rollouts"), _Timer(model, "train")
        inner = model.env
        while isinstance(inner, VecEnvWrapper):  # the innermost VecEnv: the simulator (and Monitor) only
            inner = inner.venv
        self.simulator = _Timer(inner, "step_wait")
        wrapper = getattr(model, "reward_wrapper", None)
        self.scoring = _Timer(wrapper, "reward_fn") if wrapper is not None else None
        timed_collect = self.collect.original

        def collect_and_note_gate(*args, **kwargs):
            result = timed_collect(*args, **kwargs)
            self.gates.append(getattr(model, "_gate_open", True))
            return result

        self.collect.original = collect_and_note_gate

    def learn(self, env_steps: int) -> None:
        self.model.learn(env_steps, reset_num_timesteps=False)  # SB3 counts on from num_timesteps

    def result(self, algo: str) -> dict:
        gates = np.array(self.gates[: len(self.train.calls)], dtype=bool)
        collect_t = np.array(self.collect.calls[: len(gates)])
        train_t = np.array(self.train.calls[: len(gates)])
        open_wall = float((collect_t + train_t)[gates].sum())
        scoring = sum(self.scoring.calls) if self.scoring is not None else 0.0
        return {"algo": algo, "env_steps": self.model.num_timesteps, "env_step_wall_s": open_wall,
                "steps_per_s": self.model.num_timesteps / open_wall, "scoring_share": scoring / open_wall,
                "bc_only_wall_s": float((collect_t + train_t)[~gates].sum()),
                "simulator_s": sum(self.simulator.calls), "collect_s": float(collect_t[gates].sum()),
                "scoring_s": scoring, "update_s": float(train_t[gates].sum())}


class _TimedGAIL:
    """imitation's GAIL around the same PPO; every round steps the env, so all its time counts."""

    def __init__(self, env_id: str, seed: int, log_dir: str):
        from imitation.algorithms.adversarial.gail import GAIL
        from imitation.rewards.reward_nets import BasicRewardNet
        from imitation.util.networks import RunningNorm

        from sb3_slil.experts import load_demonstrations

        venv = make_vec_env(env_id, n_envs=1, seed=seed)
        self.learner = PPO("MlpPolicy", venv, seed=seed, **HYPERPARAMS)
        self.gail = GAIL(demonstrations=load_demonstrations(env_id), demo_batch_size=HYPERPARAMS["n_steps"],
                         venv=venv, gen_algo=self.learner, allow_variable_horizon=True, log_dir=log_dir,
                         reward_net=BasicRewardNet(venv.observation_space, venv.action_space,
                                                   normalize_input_layer=RunningNorm))
        self.simulator, self.wall = _Timer(venv, "step_wait"), 0.0

    def learn(self, env_steps: int) -> None:
        started = time.perf_counter()
        self.gail.train(env_steps)
        self.wall += time.perf_counter() - started

    def result(self, algo: str) -> dict:
        steps = self.learner.num_timesteps
        return {"algo": algo, "env_steps": steps, "env_step_wall_s": self.wall, "steps_per_s": steps / self.wall,
                "scoring_share": 0.0, "bc_only_wall_s": 0.0, "simulator_s": sum(self.simulator.calls),
                "collect_s": float("nan"), "scoring_s": 0.0, "update_s": float("nan")}


def run_models(env_id: str, iterations: int, chunk: int, seed: int, log_dir: str) -> list:
    def venv():
        return VecNormalize(make_vec_env(env_id, n_envs=1, seed=seed), norm_reward=False)

    ppo = _Timed(PPO("MlpPolicy", venv(), seed=seed, **HYPERPARAMS))
    slil = _Timed(SLIL("MlpPolicy", venv(), seed=seed, lambda_gate=2, **HYPERPARAMS))
    gail = _TimedGAIL(env_id, seed, log_dir)
    for _ in range(0, iterations, chunk):
        for timed in (ppo, slil, gail):
            timed.learn(chunk * HYPERPARAMS["n_steps"])
    return [ppo.result("PPO"), slil.result("SLIL"), gail.result("GAIL")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Walker2d-v4")
    parser.add_argument("--iterations", type=int, default=20, help="env-stepping iterations per model and repeat")
    parser.add_argument("--chunk", type=int, default=2, help="env-stepping iterations per turn")
    parser.add_argument("--repeats", type=int, default=2, help="model sets, seeds 0, 1, ...")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    results = []
    log_dir = tempfile.mkdtemp(prefix="bench_speed_gail_")  # imitation's logger writes files there
    for repeat in range(args.repeats):
        for result in run_models(args.env, args.iterations, args.chunk, seed=repeat, log_dir=log_dir):
            result.update(env_id=args.env, repeat=repeat, threads=args.threads, chunk=args.chunk,
                          command=command_line())
            append_row(CSV, {k: (round(v, 4) if isinstance(v, float) else v) for k, v in result.items()})
            results.append(result)
            print({k: result[k] for k in ("algo", "repeat", "steps_per_s", "simulator_s", "update_s")})
    ppo_rows = [r for r in results if r["algo"] == "PPO"]
    slil_rows = [r for r in results if r["algo"] == "SLIL"]
    gail_rows = [r for r in results if r["algo"] == "GAIL"]
    gail_ratios = [g["steps_per_s"] / p["steps_per_s"] for p, g in zip(ppo_rows, gail_rows, strict=True)]
    ppo = np.mean([r["steps_per_s"] for r in ppo_rows])
    slil = np.mean([r["steps_per_s"] for r in slil_rows])
    ratios = [s["steps_per_s"] / p["steps_per_s"] for p, s in zip(ppo_rows, slil_rows, strict=True)]
    # SLIL's rate had each of its env steps cost the simulator what PPO's did, in the same set
    equal_sim = [s["env_steps"] / (s["env_step_wall_s"] - s["simulator_s"] + p["simulator_s"] / p["env_steps"]
                                   * s["env_steps"]) for p, s in zip(ppo_rows, slil_rows, strict=True)]
    equal_ratios = [e / p["steps_per_s"] for p, e in zip(ppo_rows, equal_sim, strict=True)]

    def ms_per_iteration(rows, key):
        return np.mean([1000 * r[key] / (r["env_steps"] / HYPERPARAMS["n_steps"]) for r in rows])

    def breakdown(name, rows):
        simulator, collect = ms_per_iteration(rows, "simulator_s"), ms_per_iteration(rows, "collect_s")
        scoring, update = ms_per_iteration(rows, "scoring_s"), ms_per_iteration(rows, "update_s")
        return (f"| {name} | {simulator:.0f} | {collect - simulator - scoring:.0f} | {scoring:.0f} | "
                f"{update:.0f} | {collect + update:.0f} |")

    write_section("bench_speed", "Training speed: SLIL against PPO (SLIL issue)", [
        f"{args.env}, n_steps 512, batch 64, 10 epochs, one env, {args.iterations} env-stepping iterations per "
        f"model ({args.iterations * HYPERPARAMS['n_steps']} env steps), the models taking turns every "
        f"{args.chunk} iterations; {args.repeats} model sets (seeds 0-{args.repeats - 1}); "
        f"{args.threads} torch thread(s).", "",
        "| | env steps/s | ratio to PPO (mean over sets, min-max) |", "|---|---:|---:|",
        f"| PPO | {ppo:,.0f} | 1.00 |",
        f"| SLIL (λ = 2; iterations that step the env) | {slil:,.0f} | {np.mean(ratios):.2f} "
        f"({min(ratios):.2f}-{max(ratios):.2f}) |",
        f"| SLIL, had its env steps cost the simulator what PPO's did | {np.mean(equal_sim):,.0f} | "
        f"{np.mean(equal_ratios):.2f} ({min(equal_ratios):.2f}-{max(equal_ratios):.2f}) |",
        f"| GAIL (`imitation`; every iteration steps the env) | "
        f"{np.mean([r['steps_per_s'] for r in gail_rows]):,.0f} | {np.mean(gail_ratios):.2f} "
        f"({min(gail_ratios):.2f}-{max(gail_ratios):.2f}) |", "",
        "Where an env-stepping iteration's time goes (ms per iteration of 512 env steps):", "",
        "| | simulator (MuJoCo + Monitor) | policy, wrappers, buffer | scoring states | update (PPO epochs; "
        "SLIL: with the BC term) | total |", "|---|---:|---:|---:|---:|---:|",
        breakdown("PPO", ppo_rows), breakdown("SLIL", slil_rows), "",
        f"Share of SLIL's env-stepping time spent scoring states with the flow: "
        f"{100 * np.mean([r['scoring_share'] for r in slil_rows]):.1f}% (one batched solve per rollout). The "
        f"BC-only iterations in between took {np.mean([r['bc_only_wall_s'] for r in slil_rows]):.1f} s per model "
        "in all and spend no env steps. SLIL's BC term rides in PPO's minibatches (one forward and backward pass "
        "for both terms). Raw rows: `benchmarks/results/bench_speed.csv`.",
    ])


if __name__ == "__main__":
    main()
