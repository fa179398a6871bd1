"""Which density reward lets PPO learn from the flow alone? (density-reward issue, item 2)

Trains SLIL variants — above all ``bc_coef=0``, the density reward alone, where a reward that pays for dying or
that is flat off the expert's manifold shows at once — and evaluates them with the env's true reward on env
seeds that no training run uses (10,000 + 100·seed + episode; training envs are seeded from ``seed``).
One row per (task, variant, seed, evaluation point) goes to ``results/reward_search.csv`` as soon as it is
measured; a finished (task, variant, seed, package) is skipped on rerun (an unfinished one starts again: these
runs are minutes long).  ``--import-log`` adds the rows a killed run printed (its log holds them verbatim).

    python benchmarks/reward_search.py --env Walker2d-v4 --variant density_soft --seed 0 --timesteps 500000
    python benchmarks/reward_search.py --report-only
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from common import RESULTS_DIR, append_row, code_version, read_rows, write_section

CSV = RESULTS_DIR / "reward_search.csv"

#: variant name -> SLIL keyword arguments (on top of hyperparams/slil.yml)
VARIANTS = {
    "density_soft": {"bc_coef": 0.0, "reward": "soft"},
    "density_soft_no_absorbing": {"bc_coef": 0.0, "reward": "soft", "absorbing": False},
    "density_soft_floor3": {"bc_coef": 0.0, "reward": "soft", "reward_min": -3.0},
    "density_calibrated": {"bc_coef": 0.0, "reward": "calibrated"},
    "density_calibrated_floor0": {"bc_coef": 0.0, "reward": "calibrated", "reward_min": 0.0},
    "density_raw": {"bc_coef": 0.0, "reward": "raw"},
    "slil_soft": {"reward": "soft"},
    "slil_calibrated": {"reward": "calibrated"},
    "bc_only": {"use_density_reward": False},
}

EVAL_SEED_BASE = 10_000


def eval_seed(seed: int) -> int:
    """First env seed of a run's evaluation episodes: far from every training seed (those are < 1,000)."""
    assert 0 <= seed < 100, "training seeds must stay below 100 so evaluation seeds never meet them"
    return EVAL_SEED_BASE + 100 * seed


def run(env_id: str, variant: str, seed: int, timesteps: int, eval_every: int, n_eval: int,
        n_demonstrations, flow=None) -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_slil import SLIL
    from sb3_slil.common.zoo_config import slil_config
    from sb3_slil.experts.evaluation import evaluate_learner

    config = slil_config(env_id)
    venv = make_vec_env(env_id, n_envs=config.n_envs, seed=seed)
    if config.normalize_kwargs is not None:
        venv = VecNormalize(venv, **config.normalize_kwargs)
    model = SLIL(config.policy, venv, seed=seed, device="cpu", n_demonstrations=n_demonstrations, flow=flow,
                 **{**config.algo_kwargs, **VARIANTS[variant]})
    started = time.perf_counter()
    while model.num_timesteps < timesteps:
        model.learn(eval_every, reset_num_timesteps=False)
        last = model.num_timesteps >= timesteps
        result = evaluate_learner(model, env_id, 2 * n_eval if last else n_eval, eval_seed(seed),
                                  model.get_vec_normalize_env())
        extra = {key: (round(value, 4) if isinstance(value, float) else " ".join(map(str, value)))
                 for key, value in result.items() if key in ("final_distance", "near_target", "mode_frequencies")}
        row = {"env_id": env_id, "variant": variant, "flow": Path(flow).name if flow else "default", "seed": seed,
               "n_demonstrations": n_demonstrations or "all",
               "env_steps": model.num_timesteps, "mean_return": round(result["mean_return"], 2),
               "scaled_return": round(result["scaled_return"], 4), **extra,
               "mean_length": result["mean_length"], "eval_episodes": result["episodes"],
               "wall_s": round(time.perf_counter() - started, 1), "package": code_version()["package"],
               "code": code_version()["commit"]}
        print(row, flush=True)
        append_row(CSV, row)


def _plot(rows) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({r["env_id"] for r in rows})
    if not tasks:
        return
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.5 * len(tasks), 3.8), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        runs = {}
        for r in rows:
            if r["env_id"] == task:
                flow = f", {r['flow']}" if r.get("flow") not in (None, "", "default") else ""
                key = f"{r['variant']} @{r['package']}{flow}, seed {r['seed']}"
                runs.setdefault(key, []).append((int(r["env_steps"]), float(r["scaled_return"])))
        for key, points in sorted(runs.items()):
            points.sort()
            ax.plot([p[0] for p in points], [p[1] for p in points], marker="o", ms=3, label=key)
        ax.axhline(1.0, color="k", lw=0.5)
        ax.axhline(0.0, color="k", lw=0.5, ls=":")
        ax.set(title=task, xlabel="env steps", ylabel="scaled return (expert 1, random 0)")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(RESULTS_DIR / "reward_search.png", dpi=110)
    plt.close(fig)


def report() -> None:
    rows = read_rows(CSV)
    final = {}
    for row in rows:
        key = (row["env_id"], row["variant"] + (f" ({row['flow']})" if row.get("flow") not in (None, "", "default")
                                                else ""), row["n_demonstrations"], row["package"], row["seed"])
        if key not in final or int(row["env_steps"]) > int(final[key]["env_steps"]):
            final[key] = row
    groups = {}
    for (env_id, variant, n_demos, package, _), row in final.items():
        groups.setdefault((env_id, variant, n_demos, package), []).append(row)
    lines = ["| task | variant | demos | package | seeds | env steps | scaled return (last evaluation; mean ± std "
             "over seeds) | mean episode length | Reacher: final distance (cm) / within 5 cm / modes |",
             "|---|---|---:|---|---:|---:|---:|---:|---|"]
    for (env_id, variant, n_demos, package), group in sorted(groups.items()):
        scaled = [float(r["scaled_return"]) for r in group]
        lengths = [float(r["mean_length"]) for r in group]
        steps = min(int(r["env_steps"]) for r in group)
        reacher = ""
        if group[0].get("final_distance"):
            reacher = (f"{100 * np.mean([float(r['final_distance']) for r in group]):.1f} / "
                       f"{np.mean([float(r['near_target']) for r in group]):.2f} / {group[0]['mode_frequencies']}")
        lines.append(f"| {env_id} | {variant} | {n_demos} | {package} | {len(group)} | {steps:,} | "
                     f"{np.mean(scaled):.2f} ± {np.std(scaled):.2f} | {np.mean(lengths):.0f} | {reacher} |")
    _plot(rows)
    lines = ["![learning curves](reward_search.png)", "", *lines]
    lines += ["", " ".join([
        "Packages (the git tree of `sb3_slil/` a row was made with) differ in the `soft` reward's form:",
        "`7405131` paid r − f with f = −10 (rewards near 10 per step); `2afbd82` and `cd924e8` divide by |f|",
        "(rewards near 1 per step), f = −10 unless the variant sets `reward_min`; later packages default to",
        "f = −3. Commands: `python benchmarks/reward_search.py --env Walker2d-v4 --variant density_soft",
        "--seed 0 --timesteps 500000` (and `--variant density_soft_floor3`); `python",
        "benchmarks/reward_search.py --env sb3_slil/Reacher4-v0 --variant slil_soft --seed 0 --timesteps",
        "200000 --eval-every 25000 [--flow FLOW]`, the other flow trained with its noise level falling to",
        "0.3 instead of 0; the 7405131 run was stopped at 150k steps and its printed rows added with",
        "`--import-log`."])]
    lines += ["", "Variants (SLIL keyword arguments on top of `hyperparams/slil.yml`): " + "; ".join(
        f"`{name}` = `{kwargs}`" for name, kwargs in VARIANTS.items()) + ". Evaluation: deterministic policy, "
        "the env's true reward, env seeds from 10,000 + 100·seed (training seeds are below 100). Raw rows, "
        "with the learning curve of each run: `benchmarks/results/reward_search.csv`."]
    write_section("reward_search", "Density reward: which transform lets PPO learn from the flow alone "
                  "(density-reward issue)", lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", action="append", default=None)
    parser.add_argument("--variant", action="append", default=None, choices=sorted(VARIANTS))
    parser.add_argument("--seed", action="append", type=int, default=None)
    parser.add_argument("--timesteps", type=int, default=500_000)
    parser.add_argument("--eval-every", type=int, default=50_000)
    parser.add_argument("--eval-episodes", type=int, default=20, help="per evaluation point (twice at the end)")
    parser.add_argument("--n-demonstrations", type=int, default=None)
    parser.add_argument("--flow", default=None, help="a flow zip instead of the task's pretrained flow")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument("--import-log", default=None, help="add the rows a killed run of this script printed")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.import_log:
        import ast

        with open(args.import_log) as handle:
            for line in handle:
                if line.startswith("{'env_id'"):
                    append_row(CSV, ast.literal_eval(line))
    elif not args.report_only:
        flow_name = Path(args.flow).name if args.flow else "default"
        done = {(r["env_id"], r["variant"], int(r["seed"]), r["n_demonstrations"], r["package"])
                for r in read_rows(CSV) if int(r["env_steps"]) >= args.timesteps
                and (r.get("flow") or "default") == flow_name}
        for env_id in args.env or ["Walker2d-v4"]:
            for variant in args.variant or ["density_soft"]:
                for seed in args.seed or [0]:
                    key = (env_id, variant, seed, str(args.n_demonstrations or "all"), code_version()["package"])
                    if key in done:
                        continue
                    run(env_id, variant, seed, args.timesteps, args.eval_every, args.eval_episodes,
                        args.n_demonstrations, args.flow)
    report()


if __name__ == "__main__":
    main()
