"""The expert table (foundation issue): expert and random returns over 50 fresh episodes for every task.

For each task with a bundled expert it plays 50 episodes with the expert (deterministic, as when recording
demonstrations) and 50 with uniform random actions, on the task's mode-agnostic reward, writes the result as the
bundled statistics that ``sb3_slil.experts.expert_stats`` returns, appends a row to
``results/expert_table.csv`` (rerunning skips tasks already there; ``--force`` measures again) and rewrites the
table in RESULTS.md next to RL-Zoo's published TRPO score.

    python benchmarks/expert_table.py [--env ID ...] [--episodes 50] [--force]
"""

from __future__ import annotations

import argparse
import json

from common import RESULTS_DIR, append_row, read_rows, write_section
from tqdm import tqdm

from sb3_slil.experts.evaluation import measure_stats, save_stats
from sb3_slil.experts.storage import MANIFEST, expert_dir
from sb3_slil.tasks import TASK_IDS

CSV = RESULTS_DIR / "expert_table.csv"
# RL-Zoo's benchmark.md (rl-baselines3-zoo, "Performance of trained agents", TRPO rows; v3 of the MuJoCo envs,
# deterministic policy). Humanoid and our own multi-target tasks have no TRPO entry there.
ZOO_TRPO = {"CartPole-v1": 500.0, "Hopper-v4": 3618.4, "Walker2d-v4": 4933.1, "HalfCheetah-v4": 1785.5,
            "Ant-v4": 4982.3}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", action="append", default=None, help="only these tasks (default: all ten)")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--force", action="store_true", help="measure tasks already in the CSV again")
    args = parser.parse_args()

    done = {row["env_id"] for row in read_rows(CSV)}
    todo = [e for e in (args.env or TASK_IDS) if (args.force or e not in done)
            and (expert_dir(e) / MANIFEST).is_file()]
    for env_id in tqdm(todo, desc="expert table"):
        stats = measure_stats(env_id, args.episodes, args.seed)
        save_stats(stats)
        expert, random = stats["expert"], stats["random"]
        manifest = json.loads((expert_dir(env_id) / MANIFEST).read_text())
        append_row(CSV, {
            "env_id": env_id, "algo": manifest["algo"], "train_steps_per_mode": manifest["n_timesteps_per_mode"],
            "n_modes": len(manifest["modes"]), "episodes": expert["episodes"], "seed": args.seed,
            "expert_mean": round(expert["mean"], 2), "expert_std": round(expert["std"], 2),
            "expert_length": expert["mean_length"], "random_mean": round(random["mean"], 2),
            "random_std": round(random["std"], 2), "random_length": random["mean_length"],
            "mode_frequencies": " ".join(f"{p:.2f}" for p in expert.get("mode_frequencies", [])),
            "zoo_trpo": ZOO_TRPO.get(env_id, ""),
        })

    rows = {row["env_id"]: row for row in read_rows(CSV)}  # the last row of a task wins
    lines = [
        "| task | expert (TRPO) | random | expert ep. length | mode frequencies | RL-Zoo TRPO | steps/mode |",
        "|---|---:|---:|---:|---|---:|---:|",
    ]
    for env_id in TASK_IDS:
        if env_id not in rows:
            lines.append(f"| {env_id} | not trained yet | | | | {ZOO_TRPO.get(env_id, '—')} | |")
            continue
        r = rows[env_id]
        lines.append(
            f"| {env_id} | {float(r['expert_mean']):.1f} ± {float(r['expert_std']):.1f} | "
            f"{float(r['random_mean']):.1f} ± {float(r['random_std']):.1f} | {float(r['expert_length']):.0f} | "
            f"{r['mode_frequencies'] or '—'} | {r['zoo_trpo'] or '—'} | "
            f"{int(float(r['train_steps_per_mode'])):,} |"
        )
    lines += [
        "",
        f"{args.episodes} fresh episodes each (seeds from {args.seed}); mode-agnostic reward on the multi-modal "
        "tasks. RL-Zoo's TRPO column is its published score on the v3 env (one run, deterministic policy).",
        "Raw rows: `benchmarks/results/expert_table.csv`.",
    ]
    write_section("expert_table", "Experts (foundation issue)", lines)


if __name__ == "__main__":
    main()
