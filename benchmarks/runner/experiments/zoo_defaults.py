"""``zoo_defaults``: SLIL trained the way a user trains it, ``python -m rl_zoo3.train --algo slil --env ENV``
with ``hyperparams/slil.yml``'s defaults, then evaluated as every other cell (density-reward issue, Reacher goal).

Each cell runs RL-Zoo's own training script in a subprocess (its default budget, demonstrations and flow; only
``--seed``, the log folder and ``--eval-freq -1`` are given, the last so that no evaluation episode of RL-Zoo's
shares the runner's env seeds), loads the model and VecNormalize statistics RL-Zoo saved, and evaluates them on
20 episodes of env seeds no training used (true reward, deterministic).  For Reacher tasks the row also has the
share of episodes ending within 5 cm of a target and the modes reached, next to the expert's in the report.
A killed cell trains again from the start (RL-Zoo keeps no resumable checkpoint by default).

    python benchmarks/sweep.py zoo_defaults [--workers 2]
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

TASKS = ("sb3_slil/Reacher4-v0",)
SEEDS, N_EVAL = (0, 1, 2), 20


def _n_timesteps(task: str) -> int:
    from sb3_slil.common.zoo_config import slil_config

    return int(slil_config(task).n_timesteps)


def grid() -> List[Cell]:
    return [Cell.make("zoo_defaults", task, "slil", None, seed, _n_timesteps(task)) for task in TASKS
            for seed in SEEDS]


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from runner.seeds import evaluation_env_seeds, training_env_seeds
    from sb3_slil import SLIL
    from sb3_slil.experts.evaluation import evaluate_learner

    logs = Path(workdir) / "zoo"
    train_seed = training_env_seeds(cell.seed, 0, 1)[0]
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "slil", "--env", cell.task, "--seed",
               str(train_seed), "-f", str(logs), "--eval-freq", "-1", "--vec-env", "dummy"]
    if "n_timesteps" in cell.kwargs:  # a shorter run than slil.yml's (tests); the table names the steps reached
        command += ["-n", str(int(cell.kwargs["n_timesteps"]))]
    with open(Path(workdir) / "zoo_train.log", "w") as log:
        subprocess.run(command, check=True, stdout=log, stderr=subprocess.STDOUT)
    models = sorted(logs.glob("slil/*/*.zip"))
    if not models:
        raise RuntimeError(f"rl_zoo3.train left no model under {logs}/slil")
    model_path = models[-1]
    model = SLIL.load(model_path, device="cpu")
    normalizer = None
    stats = model_path.parent / model_path.stem / "vecnormalize.pkl"
    if stats.is_file():
        normalizer = VecNormalize.load(str(stats), make_vec_env(cell.task, n_envs=1))
    seeds = evaluation_env_seeds(cell.seed, N_EVAL)
    result = evaluate_learner(model, cell.task, N_EVAL, seeds[0], normalizer)
    row = {"env_steps": int(model.num_timesteps), "mean_return": round(result["mean_return"], 6),
           "scaled_return": round(result["scaled_return"], 6), "mean_length": result["mean_length"],
           "std_return": round(result["std_return"], 6), "eval_episodes": N_EVAL,
           "eval_seeds": f"{seeds[0]}-{seeds[-1]}", "zoo_command": " ".join(command[1:])}
    if "mode_frequencies" in result:
        row["mode_frequencies"] = json.dumps(result["mode_frequencies"])
    for key in ("final_distance", "near_target"):
        if key in result:
            row[key] = round(result[key], 6)
    return [row]


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import numpy as np

    from runner.reporting import demonstration_modes, write_section
    from sb3_slil.experts import expert_stats

    lines = [f"`python -m rl_zoo3.train --algo slil --env TASK --seed S` with `hyperparams/slil.yml`'s "
             f"defaults (its budget, the 25 bundled demonstrations, the pretrained flow), evaluated on {N_EVAL} "
             "episodes of env seeds no training used (true reward, deterministic policy).", "",
             "| task | package | seed | env steps | scaled return | within 5 cm | final distance (cm) | modes "
             "reached | modes: total variation from the expert's |", "|---|---|---:|---:|---:|---:|---:|---|---:|"]
    for r in sorted(rows, key=lambda r: (r["task"], r["package"], int(r["seed"]))):
        cells = [r["task"], f"`{r['package']}`", r["seed"], f"{int(r['env_steps']):,}",
                 f"{float(r['scaled_return']):.2f}"]
        if r.get("mode_frequencies"):
            modes = np.asarray(json.loads(r["mode_frequencies"]))
            expert = np.asarray(expert_stats(r["task"])["expert"]["mode_frequencies"])
            cells += [f"{float(r['near_target']):.2f}", f"{100 * float(r['final_distance']):.1f}",
                      " ".join(f"{m:.2f}" for m in modes), f"{0.5 * np.abs(modes - expert).sum():.2f}"]
        else:
            cells += ["", "", "", ""]
        lines.append("| " + " | ".join(cells) + " |")
    for task in sorted({r["task"] for r in rows}):
        expert = expert_stats(task)["expert"]
        if "mode_frequencies" in expert:
            given = demonstration_modes(task, 25)
            lines += ["", f"{task}: the bundled expert's modes "
                      f"{' '.join(f'{m:.2f}' for m in expert['mode_frequencies'])}; its 25 "
                      f"bundled demonstrations' {' '.join(f'{m:.2f}' for m in given)}."]
    lines += ["", "Rows made by `python benchmarks/sweep.py zoo_defaults`; raw rows: "
              "`benchmarks/results/zoo_defaults.csv` (with the exact RL-Zoo command of each)."]
    write_section("zoo_defaults", "SLIL through RL-Zoo with slil.yml's defaults (density-reward issue)", lines,
                  path=Path(results_dir) / "RESULTS.md")


def check_override(key, value) -> None:
    if key != "n_timesteps":
        raise ValueError(f"zoo_defaults runs slil.yml's defaults; the only override is n_timesteps, not {key!r}")


EXPERIMENTS = [Experiment("zoo_defaults", grid, run, report, check_override, seconds_per_step=1.5e-3,
                          description="SLIL trained by rl_zoo3.train with slil.yml's defaults, then evaluated")]
