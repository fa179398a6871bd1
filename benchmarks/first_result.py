"""SLIL's first result (SLIL issue, item 5): SLIL against BC on Walker2d-v4 and Hopper-v4.

For each env and seed: SLIL trains from the bundled 25 demonstrations and pretrained flow with
``hyperparams/slil.yml`` for ``--timesteps`` env steps, evaluated every ``--eval-every`` steps (scaled return:
expert 1, random 0, from the bundled expert statistics; and mean episode length).  BC (``imitation``) trains the
same policy network on the same demonstrations, split 70/30 into train/validation as in the paper, keeping the
epoch with the lowest validation loss.  Rows go to ``results/first_result.csv`` (curves) as each evaluation
finishes; a finished (env, algo, seed) is skipped on rerun.  A SLIL run checkpoints at every evaluation and a
rerun resumes from there.  Then it draws ``results/first_result.png`` and writes the table in RESULTS.md.

    python benchmarks/first_result.py [--env Walker2d-v4 --env Hopper-v4] [--seeds 0 1 2] [--timesteps 1000000]
    python benchmarks/first_result.py --report-only
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from common import RESULTS_DIR, append_row, code_version, read_rows, write_section

CSV = RESULTS_DIR / "first_result.csv"
PLOT = RESULTS_DIR / "first_result.png"
RUNS = Path.home() / ".cache" / "sb3_slil" / "first_result_runs"


def _evaluate(policy, env_id: str, n_episodes: int, seed: int, normalizer=None):
    from sb3_slil.experts.evaluation import play

    class Normalized:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return policy.predict(normalizer.normalize_obs(obs) if normalizer is not None else obs, state,
                                  episode_start, deterministic)

    return play(Normalized(), env_id, n_episodes, seed, deterministic=True)


def _code_columns() -> dict:
    return {"code": code_version()["commit"], "package": code_version()["package"]}


def _scaled(env_id: str, mean_return: float) -> float:
    from sb3_slil.experts import expert_stats
    from sb3_slil.metrics import scaled_return

    stats = expert_stats(env_id)
    return float(scaled_return(mean_return, stats["expert"]["mean"], stats["random"]["mean"]))


def run_slil(env_id: str, seed: int, timesteps: int, eval_every: int, n_eval: int, done_steps: set) -> None:
    import yaml
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_slil import SLIL
    from sb3_slil.experts.storage import restore_vecnormalize
    from sb3_slil.experts.training import ModeRun
    from sb3_slil.zoo import HYPERPARAMS

    entry = dict(yaml.safe_load(HYPERPARAMS.read_text())[env_id])
    for key in ("n_timesteps", "policy", "normalize"):
        entry.pop(key, None)
    n_envs = entry.pop("n_envs", 1)
    venv = VecNormalize(make_vec_env(env_id, n_envs=n_envs, seed=seed), norm_reward=False)
    # model + statistics, switched atomically; one folder per package version (another version starts afresh)
    run = ModeRun(RUNS / f"{env_id.replace('/', '-')}-slil-{seed}-{code_version()['package']}")
    if run.latest is not None:
        restore_vecnormalize(run.latest / "vecnormalize.npz", venv)
        model = SLIL.load(run.latest / "model.zip", env=venv, device="cpu")
    else:
        model = SLIL("MlpPolicy", venv, seed=seed, device="cpu", **entry)
    while model.num_timesteps < timesteps:
        model.learn(eval_every, reset_num_timesteps=False)
        venv.training = False
        result = _evaluate(model, env_id, n_eval, 100 + seed, venv)
        venv.training = True
        if model.num_timesteps not in done_steps:
            append_row(CSV, {"env_id": env_id, "algo": "SLIL", "seed": seed, "env_steps": model.num_timesteps,
                             "mean_return": round(result["mean"], 2), "scaled_return": round(_scaled(
                                 env_id, result["mean"]), 4), "mean_length": result["mean_length"],
                             "eval_episodes": n_eval, **_code_columns()})
        run.save_checkpoint(model)


def run_bc(env_id: str, seed: int, n_eval: int, epochs: int) -> None:
    from imitation.algorithms import bc
    from imitation.data import rollout, types
    from stable_baselines3.common.policies import ActorCriticPolicy

    from sb3_slil.experts import load_demonstrations

    rng = np.random.default_rng(seed)
    trajectories = load_demonstrations(env_id)
    transitions = rollout.flatten_trajectories(trajectories)
    order = rng.permutation(len(transitions))
    cut = int(0.7 * len(order))
    def subset(index):  # imitation's Transitions index by int or slice only
        return types.Transitions(obs=transitions.obs[index], acts=transitions.acts[index],
                                 infos=transitions.infos[index], next_obs=transitions.next_obs[index],
                                 dones=transitions.dones[index])

    train, val = subset(order[:cut]), subset(order[cut:])
    import gymnasium as gym

    env = gym.make(env_id)
    torch.manual_seed(seed)
    policy = ActorCriticPolicy(env.observation_space, env.action_space, lambda _: 3e-4)  # SLIL's default network
    trainer = bc.BC(observation_space=env.observation_space, action_space=env.action_space, rng=rng,
                    policy=policy, demonstrations=train, batch_size=64)
    best = {"loss": np.inf, "state": None, "epoch": 0}
    obs_val = torch.as_tensor(val.obs, dtype=torch.float32)
    acts_val = torch.as_tensor(val.acts)

    def on_epoch_end():
        with torch.no_grad():
            loss = trainer.loss_calculator(trainer.policy, obs_val, acts_val).loss.item()
        best["epoch"] += 1
        if loss < best["loss"]:
            best.update(loss=loss, state={k: v.clone() for k, v in trainer.policy.state_dict().items()})

    trainer.train(n_epochs=epochs, on_epoch_end=on_epoch_end, progress_bar=False, log_interval=10**9)
    trainer.policy.load_state_dict(best["state"])
    result = _evaluate(trainer.policy, env_id, n_eval, 100 + seed)
    append_row(CSV, {"env_id": env_id, "algo": "BC", "seed": seed, "env_steps": 0,
                     "mean_return": round(result["mean"], 2),
                     "scaled_return": round(_scaled(env_id, result["mean"]), 4),
                     "mean_length": result["mean_length"], "eval_episodes": n_eval, **_code_columns()})


def report(rows, tail_evals: int = 5) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_slil.experts import expert_stats

    envs = sorted({r["env_id"] for r in rows})
    if not envs:
        return
    fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.8), squeeze=False)
    lines = ["![scaled return](first_result.png)", "",
             "| task | algo | seeds | env steps reached, per seed | scaled return (mean of each seed's last "
             f"{tail_evals} evaluations; mean ± std over seeds) | mean episode length there | "
             "expert episode length |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for ax, env_id in zip(axes[0], envs, strict=True):
        expert_length = expert_stats(env_id)["expert"]["mean_length"]
        bc_rows = [r for r in rows if r["env_id"] == env_id and r["algo"] == "BC"]
        slil_rows = [r for r in rows if r["env_id"] == env_id and r["algo"] == "SLIL"]
        # SLIL's runs apart by the package version that made them (BC does not depend on SLIL's code), named by
        # the first commit that version ran at
        by_package: dict = {}
        for r in slil_rows:
            by_package.setdefault(r.get("package"), []).append(r)
        groups = []
        for package, subset in by_package.items():
            label = f"SLIL @{subset[0]['code']}"
            if package == code_version()["package"]:
                label += " (this package)"
            groups.append((label if len(by_package) > 1 else "SLIL", subset))
        for color, (label, subset) in enumerate(groups):
            steps = sorted({int(r["env_steps"]) for r in subset})
            curves = np.array([[np.mean([float(r["scaled_return"]) for r in subset if int(r["env_steps"]) == s
                                         and int(r["seed"]) == seed] or [np.nan]) for s in steps]
                               for seed in sorted({int(r["seed"]) for r in subset})])
            ax.plot(steps, np.nanmean(curves, 0), color=f"C{2 * color}", label=f"{label} (mean, min-max)")
            ax.fill_between(steps, np.nanmin(curves, 0), np.nanmax(curves, 0), color=f"C{2 * color}", alpha=0.2)
        if bc_rows:
            bc_scores = [float(r["scaled_return"]) for r in bc_rows]
            ax.axhline(np.mean(bc_scores), color="C1", ls="--", label="BC (mean, min-max)")
            ax.axhspan(min(bc_scores), max(bc_scores), color="C1", alpha=0.15)
        ax.axhline(1.0, color="k", lw=0.5)
        ax.set(title=env_id, xlabel="env steps", ylabel="scaled return (expert 1)")
        ax.legend(loc="lower right")
        for algo, subset in [*groups, ("BC", bc_rows)]:
            if not subset:
                continue
            by_seed = {}
            for r in sorted(subset, key=lambda r: int(r["seed"])):
                by_seed.setdefault(int(r["seed"]), []).append(r)
            # each seed's last `tail_evals` evaluations (SLIL: the last 250k steps; a single row for BC)
            tail = [sorted(rows_, key=lambda r: int(r["env_steps"]))[-tail_evals:] for rows_ in by_seed.values()]
            scores = [np.mean([float(r["scaled_return"]) for r in t]) for t in tail]
            lengths = [np.mean([float(r["mean_length"]) for r in t]) for t in tail]
            reached = ", ".join(f"{int(t[-1]['env_steps']):,}" for t in tail) if algo != "BC" else "–"
            lines.append(f"| {env_id} | {algo} | {', '.join(map(str, by_seed))} | {reached} | "
                         f"{np.mean(scores):.2f} ± {np.std(scores):.2f} | {np.mean(lengths):.0f} | "
                         f"{expert_length:.0f} |")
    fig.tight_layout()
    fig.savefig(PLOT, dpi=120)
    lines += ["", "The rows come from `python benchmarks/first_result.py` (resumable; `--report-only` redraws "
              "this section from them). Scaled return: expert 1, uniform random 0 (bundled expert statistics). "
              "SLIL: `hyperparams/slil.yml`, 25 bundled demonstrations, pretrained flow; BC: `imitation` BC, same "
              "network, 70/30 split, best validation epoch. Raw rows: `benchmarks/results/first_result.csv`; "
              "its `code` column is the commit each row was made with and `package` the git tree of sb3_slil/ "
              "then (runs are keyed by it: another package version starts its runs afresh): "
              + ", ".join(f"`{package}` ({n} rows)" for package, n in Counter(
                  r.get("package") or "unknown" for r in rows).items()) + "."]
    write_section("first_result", "First result: SLIL against BC (SLIL issue)", lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", action="append", default=None)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=1_000_000)
    parser.add_argument("--eval-every", type=int, default=50_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--bc-epochs", type=int, default=50)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    code_version()  # fixed now: the code this process imported, whatever is committed while it runs
    if not args.report_only:
        rows = read_rows(CSV)
        for env_id in args.env or ["Walker2d-v4", "Hopper-v4"]:
            for seed in args.seeds:
                mine = [r for r in rows if r["env_id"] == env_id and int(r["seed"]) == seed]
                if not any(r["algo"] == "BC" for r in mine):
                    run_bc(env_id, seed, args.eval_episodes, args.bc_epochs)
                done = {int(r["env_steps"]) for r in mine if r["algo"] == "SLIL"
                        and r.get("package") == code_version()["package"]}
                if max(done, default=0) < args.timesteps:
                    run_slil(env_id, seed, args.timesteps, args.eval_every, args.eval_episodes, done)
    report(read_rows(CSV))


if __name__ == "__main__":
    main()
