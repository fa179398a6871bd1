"""SLIL and every baseline against PPO, same hyperparameters, same run (SLIL issue, "Speed"; baselines issue).

Trains PPO and SLIL on Walker2d-v4 (n_steps 512, batch 64, 10 epochs, one env, VecNormalize on observations)
and reports env-steps/s.  The baselines of ``sb3_slil.baselines`` (all but BC, which steps no env) are built by
``make_learner`` on the same VecEnv stack and timed the same way: the PPO-based ones (GAIL's generator, DRIL,
the KDE-density SLIL, PWIL with PPO) with the same PPO settings, SAC's PWIL and GPRIL with their own.
The models are built side by side and take turns, ``--chunk`` env-stepping iterations each, so that the
machine's speed drifting (this is a shared VM: PPO alone varies by ±15% from one minute to the next) hits all
alike; and by default every timer reads the process's CPU time, not the wall clock (``--clock``), which the VM's
steal time and other jobs on the machine do not advance: a phase's share then measures the algorithm, not the
neighbours (with one torch thread, CPU time is the time spent computing).  SLIL's rate counts only the
iterations that step the env (λ = 2: every second iteration; the BC-only ones in between spend no env steps and
are timed separately), and the share of that time spent scoring states with the flow.  SLIL without its BC term
(``bc_coef=0``) runs beside them, so that SLIL's extra time splits into the flow's scoring, the BC term and the
rest.

MuJoCo's step time depends on what the policy does (a walker on its feet has ground contacts to solve; a random
one falling over has few), and SLIL's policy imitates the expert from the first iterations on.  So the time
spent inside the simulator itself (the innermost VecEnv's ``step_wait``) is measured for both, and the table
also gives SLIL's rate had its env steps cost what PPO's did: the algorithm's own overhead, separated from the
simulator's.

    python benchmarks/bench_speed.py [--env Walker2d-v4] [--iterations 20] [--chunk 2] [--repeats 2]
                                     [--clock process|wall]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize
from threadpoolctl import threadpool_limits

from runner.provenance import command_line
from runner.reporting import RESULTS_DIR, append_row, write_section
from sb3_slil import SLIL
from sb3_slil.slil.slil import ABLATIONS

CSV = RESULTS_DIR / "bench_speed.csv"
#: what a timer reads: ``process`` (this process's CPU time) or ``wall``; see ``--clock``.  The rows' ``*_wall_s``
#: and ``*_s`` fields hold seconds of the clock their ``clock`` column names (rows without one: the wall clock).
CLOCKS = {"process": time.process_time, "wall": time.perf_counter}
_clock = CLOCKS["process"]
HYPERPARAMS = dict(n_steps=512, batch_size=64, n_epochs=10, verbose=0, device="cpu")


class _Timer:
    """Wraps a bound method and keeps the wall time of each call."""

    def __init__(self, owner, name):
        self.original = getattr(owner, name)
        self.calls = []
        setattr(owner, name, self)

    def __call__(self, *args, **kwargs):
        started = _clock()
        try:
            return self.original(*args, **kwargs)
        finally:
            self.calls.append(_clock() - started)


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
        # the imitation reward's own time: SLIL's and KDE's batched scoring of a rollout's states, DRIL's ensemble
        # scoring each step's pairs (PWIL's coupling has no reward_fn and counts in "policy, wrappers, buffer")
        scores = wrapper is not None and "reward_fn" in vars(wrapper)
        self.scoring = _Timer(wrapper, "reward_fn") if scores else None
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
                "all_wall_s": float((collect_t + train_t).sum()),
                "steps_per_s": self.model.num_timesteps / open_wall, "scoring_share": scoring / open_wall,
                "bc_only_wall_s": float((collect_t + train_t)[~gates].sum()),
                "simulator_s": sum(self.simulator.calls), "collect_s": float(collect_t[gates].sum()),
                "scoring_s": scoring, "update_s": float(train_t[gates].sum())}


class _TimedWall:
    """A learner of ``sb3_slil.baselines`` whose loop is not PPO's (GAIL's rounds, SAC, GPRIL): all of its
    ``learn`` time counts, and the simulator's share is timed as for the others."""

    def __init__(self, learner):
        self.learner, self.wall = learner, 0.0
        env = learner.get_env() if hasattr(learner, "get_env") else getattr(learner, "env", None)
        inner = env
        while isinstance(inner, VecEnvWrapper):
            inner = inner.venv
        self.simulator = _Timer(inner, "step_wait") if inner is not None else None

    def learn(self, env_steps: int) -> None:
        started = _clock()
        if isinstance(self.learner, BaseAlgorithm):  # count on from num_timesteps
            self.learner.learn(env_steps, reset_num_timesteps=False)
        else:
            self.learner.learn(env_steps)
        self.wall += _clock() - started

    def result(self, algo: str) -> dict:
        steps = self.learner.num_timesteps
        return {"algo": algo, "env_steps": steps, "env_step_wall_s": self.wall, "steps_per_s": steps / self.wall,
                "all_wall_s": self.wall, "scoring_share": 0.0, "bc_only_wall_s": 0.0,
                "simulator_s": sum(self.simulator.calls) if self.simulator is not None else float("nan"),
                "collect_s": float("nan"), "scoring_s": 0.0, "update_s": float("nan")}


#: the baselines timed beside PPO and SLIL (``sb3_slil.baselines.METHODS`` but BC, which steps no env); the
#: PPO-based ones get the same PPO settings, SAC's PWIL and GPRIL their own
BASELINES = ("gail", "dril", "kde", "pwil_ppo", "pwil", "gpril")
PPO_BASED = ("gail", "dril", "kde", "pwil_ppo")
#: the name of SLIL without its BC term in the rows
NO_BC = "SLIL_no_bc"


def run_models(env_id: str, iterations: int, chunk: int, seed: int, methods=BASELINES) -> list:
    from sb3_slil.baselines import METHODS, make_learner

    def venv():
        return VecNormalize(make_vec_env(env_id, n_envs=1, seed=seed), norm_reward=False)

    # SLIL without its BC term (the density_only ablation) splits SLIL's overhead into its two terms' costs
    timed = {"PPO": _Timed(PPO("MlpPolicy", venv(), seed=seed, **HYPERPARAMS)),
             "SLIL": _Timed(SLIL("MlpPolicy", venv(), seed=seed, lambda_gate=2, **HYPERPARAMS)),
             NO_BC: _Timed(SLIL("MlpPolicy", venv(), seed=seed, lambda_gate=2, **ABLATIONS["density_only"],
                                **HYPERPARAMS))}
    ppo_settings = {k: v for k, v in HYPERPARAMS.items() if k != "verbose"}
    for method in methods:
        if method not in METHODS:
            continue
        kwargs = ppo_settings if method in PPO_BASED else {"device": "cpu"}
        if method == "kde":
            kwargs = {**kwargs, "lambda_gate": 2}  # as SLIL here
        if method == "pwil":
            kwargs = {**kwargs, "learning_starts": 0}  # SAC's steady state: a gradient step every env step
        # the PPO-based ones on the same VecEnv stack; SAC's PWIL and GPRIL build theirs from the env id as
        # they would in a run (GPRIL reads raw states: it refuses a VecNormalize)
        learner = make_learner(method, venv() if method in PPO_BASED else env_id, seed=seed, **kwargs)
        timed[method] = _Timed(learner) if method in ("dril", "kde", "pwil_ppo") else _TimedWall(learner)
    for _ in range(0, iterations, chunk):
        for model in timed.values():
            model.learn(chunk * HYPERPARAMS["n_steps"])
    return [model.result(name) for name, model in timed.items()]


LABELS = {"gail": "GAIL (`imitation`, PPO generator)", "dril": "DRIL (PPO)", "kde": "KDE-density SLIL (λ = 2)",
          "pwil_ppo": "PWIL, PPO learner", "pwil": "PWIL, SAC learner (RL-Zoo's SAC settings)",
          "gpril": "GPRIL (its own settings)"}


CLOCK_WORDS = {"process": "the process's CPU time (so the shared VM's steal time and other jobs on the machine do "
                           "not count)", "wall": "wall-clock time"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Walker2d-v4")
    parser.add_argument("--iterations", type=int, default=20, help="env-stepping iterations per model and repeat")
    parser.add_argument("--chunk", type=int, default=2, help="env-stepping iterations per turn")
    parser.add_argument("--repeats", type=int, default=2, help="model sets, seeds 0, 1, ...")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--methods", nargs="*", default=list(BASELINES), choices=BASELINES,
                        help="baselines timed beside PPO and SLIL")
    parser.add_argument("--clock", choices=tuple(CLOCKS), default="process",
                        help="process: this process's CPU time (one torch thread: the VM's steal time and other "
                             "jobs do not count); wall: elapsed time")
    args = parser.parse_args()
    if args.clock == "process" and args.threads != 1:
        parser.error("--clock process sums the CPU time of all threads; use --clock wall with --threads > 1")
    global _clock
    _clock = CLOCKS[args.clock]
    torch.set_num_threads(args.threads)
    # numpy's BLAS and OpenMP pools too (PWIL's coupling, the KDE): idle pool threads spin, and their spinning
    # would count in the process's CPU time and take the other core from the wall clock
    threadpool_limits(limits=args.threads)
    results = []
    for repeat in range(args.repeats):
        for result in run_models(args.env, args.iterations, args.chunk, seed=repeat, methods=args.methods):
            result.update(env_id=args.env, repeat=repeat, threads=args.threads, chunk=args.chunk,
                          clock=args.clock, command=command_line())
            append_row(CSV, {k: (round(v, 4) if isinstance(v, float) else v) for k, v in result.items()})
            results.append(result)
            print({k: result[k] for k in ("algo", "repeat", "steps_per_s", "simulator_s", "update_s")})
        report(results, args, repeat + 1)  # after every set: a killed run keeps the sets it finished


def report(results: list, args, n_sets: int) -> None:
    """The RESULTS.md section from the rows of the ``n_sets`` finished model sets."""
    by_algo = {}
    for r in results:
        by_algo.setdefault(r["algo"], []).append(r)
    ppo_rows, slil_rows = by_algo["PPO"], by_algo["SLIL"]

    def ratio_cells(rows, rate=lambda r: r["steps_per_s"]):
        ratios = [rate(r) / p["steps_per_s"] for p, r in zip(ppo_rows, rows, strict=True)]
        return (f"{np.mean([rate(r) for r in rows]):,.0f} | {np.mean(ratios):.2f} "
                f"({min(ratios):.2f}-{max(ratios):.2f})")

    # SLIL's rate had each of its env steps cost the simulator what PPO's did, in the same set
    equal_sim = {id(s): s["env_steps"] / (s["env_step_wall_s"] - s["simulator_s"] + p["simulator_s"]
                                          / p["env_steps"] * s["env_steps"])
                 for p, s in zip(ppo_rows, slil_rows, strict=True)}

    def ms_per_iteration(rows, key):
        return np.mean([1000 * r[key] / (r["env_steps"] / HYPERPARAMS["n_steps"]) for r in rows])

    def breakdown(name, rows):
        simulator, collect = ms_per_iteration(rows, "simulator_s"), ms_per_iteration(rows, "collect_s")
        scoring, update = ms_per_iteration(rows, "scoring_s"), ms_per_iteration(rows, "update_s")
        return (f"| {name} | {simulator:.0f} | {collect - simulator - scoring:.0f} | {scoring:.0f} | "
                f"{update:.0f} | {collect + update:.0f} |")

    table = ["| | env steps/s | ratio to PPO (mean over sets, min-max) |", "|---|---:|---:|",
             f"| PPO | {np.mean([r['steps_per_s'] for r in ppo_rows]):,.0f} | 1.00 |",
             f"| SLIL (λ = 2; iterations that step the env) | {ratio_cells(slil_rows)} |",
             f"| SLIL, all iterations (its BC-only ones included) | "
             f"{ratio_cells(slil_rows, lambda r: r['env_steps'] / r['all_wall_s'])} |",
             f"| SLIL, had its env steps cost the simulator what PPO's did | "
             f"{ratio_cells(slil_rows, lambda r: equal_sim[id(r)])} |"]
    if NO_BC in by_algo:
        table.append(f"| SLIL without its BC term (λ = 2, `bc_coef=0`) | {ratio_cells(by_algo[NO_BC])} |")
    table += [f"| {LABELS[m]} | {ratio_cells(by_algo[m])} |" for m in BASELINES if m in by_algo]
    phased = [m for m in ("dril", "kde", "pwil_ppo") if m in by_algo]
    title = "Training speed: SLIL and the baselines against PPO (SLIL and baselines issues)"
    write_section("bench_speed", title, [
        f"{args.env}, n_steps 512, batch 64, 10 epochs, one env, VecNormalize on observations, "
        f"{args.iterations} env-stepping iterations per model ({args.iterations * HYPERPARAMS['n_steps']} env "
        f"steps), the models taking turns every {args.chunk} iterations; {n_sets} model sets (seeds "
        f"0-{n_sets - 1}); {args.threads} torch thread(s); times are {CLOCK_WORDS[args.clock]}. "
        "The PPO-based baselines get the same PPO "
        "settings; SAC's PWIL and GPRIL their own, so their rates say what a run of theirs costs, not an "
        "overhead.", "", *table, "",
        "Where an env-stepping iteration's time goes (ms per iteration of 512 env steps):", "",
        "| | simulator (MuJoCo + Monitor) | policy, wrappers, buffer | imitation reward | update (PPO epochs; "
        "SLIL: with the BC term) | total |", "|---|---:|---:|---:|---:|---:|",
        breakdown("PPO", ppo_rows), breakdown("SLIL", slil_rows),
        *([breakdown("SLIL without its BC term", by_algo[NO_BC])] if NO_BC in by_algo else []),
        *[breakdown(LABELS[m], by_algo[m]) for m in phased], "",
        *overhead_split(ppo_rows, slil_rows, by_algo.get(NO_BC), ms_per_iteration),
        f"Share of SLIL's env-stepping time spent scoring states with the flow: "
        f"{100 * np.mean([r['scoring_share'] for r in slil_rows]):.1f}% (one batched solve per rollout). The "
        f"BC-only iterations in between took {np.mean([r['bc_only_wall_s'] for r in slil_rows]):.1f} s per model "
        "in all and spend no env steps. SLIL's BC term rides in PPO's minibatches (one forward and backward pass "
        "for both terms; the critic skips the expert rows). Raw rows: `benchmarks/results/bench_speed.csv`.",
    ])


def overhead_split(ppo_rows, slil_rows, no_bc_rows, ms_per_iteration) -> list:
    """One paragraph: SLIL's time over PPO's per env-stepping iteration, split into the flow's scoring, the BC
    term (SLIL's update less the update of SLIL without it) and the rest."""
    if not no_bc_rows:
        return []

    def total(rows):
        return ms_per_iteration(rows, "collect_s") + ms_per_iteration(rows, "update_s")
    extra = total(slil_rows) - total(ppo_rows)
    scoring = ms_per_iteration(slil_rows, "scoring_s")
    bc_term = ms_per_iteration(slil_rows, "update_s") - ms_per_iteration(no_bc_rows, "update_s")
    ppo_total = total(ppo_rows)
    return [f"SLIL's env-stepping iteration takes {extra:.0f} ms more than PPO's ({100 * extra / ppo_total:.1f}% "
            f"of PPO's {ppo_total:.0f} ms): scoring the rollout with the flow {scoring:.0f} ms, the BC term's "
            f"expert rows in the minibatches {bc_term:.0f} ms (SLIL's update less that of SLIL without the term), "
            f"the rest (simulator, wrapper, noise) {extra - scoring - bc_term:.0f} ms.", ""]


if __name__ == "__main__":
    main()
