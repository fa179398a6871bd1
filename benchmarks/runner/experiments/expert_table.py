"""``expert_table``: expert and random returns over fresh episodes for every task with a bundled expert
(foundation issue), on the runner.

A cell is one task (method ``expert``, no training: 0 env steps).  It runs
``sb3_slil.experts.evaluation.measure_stats(task, episodes, seed)``: the bundled expert deterministic (as when it
records demonstrations) and uniform random actions, ``episodes`` each (default 50, seeds from 1000), on the
task's mode-agnostic reward, and gives one row with the columns of the table from before the runner.  On the
Reacher tasks it also plays the expert through ``evaluate_learner`` (the evaluation every learner gets: env seed
``seed + e`` for episode ``e``) and records the fingertip's final distance to the nearest target (median and
mean over the episodes, m) and the share of episodes ending within ``NEAR_TARGET`` (5 cm) of a target.  Rows
made before the runner (column ``env_id``, no ``cell_id``) stay in ``results/expert_table.csv`` and in the
report; per task, the last row on file is shown.

The bundled statistics (``sb3_slil/data/stats/``, what ``expert_stats`` returns and every scaled return is
computed from) are written only when asked, with the ``install`` override:

- absent or ``false`` (the grid): the row is filed; the package data is untouched.
- ``true``: the measurement also becomes the task's bundled statistics (``save_stats``, atomically).  This
  changes ``sb3_slil/`` and so the package version that every sweep keys its cells by; it writes to this
  checkout, so run it on one machine (the process backend).

    python benchmarks/sweep.py expert_table [--only task=CartPole-v1] [--set episodes=50] [--set seed=1000]
                                            [--set install=true]
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

EPISODES, SEED = 50, 1000
# RL-Zoo's benchmark.md (rl-baselines3-zoo, "Performance of trained agents", TRPO rows; v3 of the MuJoCo envs,
# deterministic policy). Humanoid and our own multi-target tasks have no TRPO entry there.
ZOO_TRPO = {"CartPole-v1": 500.0, "Hopper-v4": 3618.4, "Walker2d-v4": 4933.1, "HalfCheetah-v4": 1785.5,
            "Ant-v4": 4982.3}
#: the columns added for the Reacher tasks (empty elsewhere and in rows from before the runner)
DISTANCE_COLUMNS = ("expert_final_distance_median", "expert_final_distance_mean", "expert_near_target")


def grid() -> List[Cell]:
    from sb3_slil.experts.storage import MANIFEST, expert_dir
    from sb3_slil.tasks import TASK_IDS

    return [Cell.make("expert_table", task, "expert", None, SEED, 0, {"episodes": EPISODES})
            for task in TASK_IDS if (expert_dir(task) / MANIFEST).is_file()]


def check_override(key, value) -> None:
    known = ("episodes", "seed", "install")
    if key not in known:
        raise ValueError(f"an expert_table cell takes no argument {key!r}; it takes: {', '.join(known)}")
    if key == "install" and not isinstance(value, bool):
        raise ValueError(f"install must be true or false, got {value!r}")
    if key in ("episodes", "seed") and (isinstance(value, bool) or not isinstance(value, int)
                                        or (key == "episodes" and value < 1)):
        raise ValueError(f"{key} must be an integer{' >= 1' if key == 'episodes' else ''}, got {value!r}")


def final_distances(task: str, episodes: int, seed: int) -> List[float]:
    """The fingertip's final distance to the nearest target in each of ``episodes`` expert episodes, as
    ``evaluate_learner`` measures it (episode ``e`` on env seed ``seed + e``); empty for a task without targets."""
    import gymnasium as gym

    from sb3_slil.experts.evaluation import evaluate_learner
    from sb3_slil.experts.storage import load_expert

    env = gym.make(task)
    has_targets = getattr(env.unwrapped, "targets", None) is not None
    env.close()
    if not has_targets:
        return []
    expert = load_expert(task, seed=seed)  # its own mode draws, independent of measure_stats' expert
    return [evaluate_learner(expert, task, 1, seed + e)["final_distance"] for e in range(episodes)]


def _steps_per_mode(manifest: Dict) -> str:
    """One budget when every mode had it, else each mode's (space-separated; a retrained mode records its own)."""
    steps = {str(m.get("n_timesteps", manifest["n_timesteps_per_mode"])) for m in manifest["modes"]}
    if len(steps) == 1:
        return steps.pop()
    return " ".join(str(m.get("n_timesteps", manifest["n_timesteps_per_mode"])) for m in manifest["modes"])


def mode_final_distances(task: str, episodes: int, seed: int) -> List[List[float]]:
    """Per mode k, the final fingertip distance to the nearest target in each of ``episodes`` episodes of the
    mode-k expert alone (the per-mode experts are what the corrections issue asks to be within 1 cm); empty for a
    task without targets.  Episode ``e`` of every mode starts on env seed ``seed + e``."""
    import gymnasium as gym

    from sb3_slil.experts.evaluation import evaluate_learner
    from sb3_slil.experts.policy import Expert
    from sb3_slil.experts.storage import load_expert

    env = gym.make(task)
    has_targets = getattr(env.unwrapped, "targets", None) is not None
    env.close()
    if not has_targets:
        return []
    components = load_expert(task, seed=seed).components
    return [[evaluate_learner(Expert([component], [1.0]), task, 1, seed + e)["final_distance"]
             for e in range(episodes)] for component in components]


def run(cell: Cell, workdir: Path) -> List[Dict]:
    import numpy as np

    from sb3_slil.experts.evaluation import NEAR_TARGET, measure_stats, save_stats, stats_path
    from sb3_slil.experts.storage import MANIFEST, expert_dir

    kwargs = cell.kwargs
    for key, value in kwargs.items():
        check_override(key, value)
    episodes, seed, install = kwargs.get("episodes", EPISODES), kwargs.get("seed", cell.seed), kwargs.get(
        "install", False)
    stats = measure_stats(cell.task, episodes, seed)
    expert, random = stats["expert"], stats["random"]
    manifest = json.loads((expert_dir(cell.task) / MANIFEST).read_text())
    row = {
        "env_id": cell.task, "algo": manifest["algo"], "train_steps_per_mode": _steps_per_mode(manifest),
        "n_modes": len(manifest["modes"]), "episodes": expert["episodes"], "seed": seed,
        "expert_mean": round(expert["mean"], 2), "expert_std": round(expert["std"], 2),
        "expert_length": expert["mean_length"], "expert_full_length": expert.get("full_length"),
        "random_mean": round(random["mean"], 2),
        "random_std": round(random["std"], 2), "random_length": random["mean_length"],
        "mode_frequencies": " ".join(f"{p:.2f}" for p in expert.get("mode_frequencies", [])),
        "zoo_trpo": ZOO_TRPO.get(cell.task, ""), **{key: "" for key in DISTANCE_COLUMNS},
        "mode_final_distance_median": "", "installed": "",
    }
    distances = np.asarray(final_distances(cell.task, episodes, seed))
    if distances.size:
        row.update({"expert_final_distance_median": round(float(np.median(distances)), 5),
                    "expert_final_distance_mean": round(float(np.mean(distances)), 5),
                    "expert_near_target": round(float(np.mean(distances < NEAR_TARGET)), 4)})
    per_mode = mode_final_distances(cell.task, episodes, seed)
    if per_mode:
        row["mode_final_distance_median"] = " ".join(f"{np.median(d):.5f}" for d in per_mode)
    if install:
        save_stats(stats)
        row["installed"] = str(stats_path(cell.task))
    return [row]


def _distance(r: Dict[str, str]) -> tuple:
    if not r.get("expert_final_distance_median"):
        return "—", "—"
    return (f"{100 * float(r['expert_final_distance_median']):.2f} / "
            f"{100 * float(r['expert_final_distance_mean']):.2f}", f"{float(r['expert_near_target']):.2f}")


def _mode_distances(r: Dict[str, str]) -> str:
    if not r.get("mode_final_distance_median"):
        return "—"
    return " / ".join(f"{100 * float(d):.1f}" for d in r["mode_final_distance_median"].split())


def _share(value) -> str:
    """A share as a percentage; — for rows from before the column (or a task without a time limit)."""
    return "—" if value in (None, "", "None") else f"{100 * float(value):.0f}%"


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    from runner.reporting import write_section
    from sb3_slil.tasks import TASK_IDS

    latest = {(r.get("env_id") or r["task"]): r for r in rows}  # the last row of a task wins
    lines = [
        "| task | expert | algorithm | random | expert ep. length | expert episodes to the time limit | "
        "mode frequencies | RL-Zoo TRPO | steps/mode | expert final distance, median / mean (cm) | "
        "expert within 5 cm | per-mode expert alone: median final distance per mode (cm) |",
        "|---|---:|---|---:|---:|---:|---|---:|---:|---:|---:|---|",
    ]
    for env_id in TASK_IDS:
        if env_id not in latest:
            lines.append(f"| {env_id} | not trained yet | | | | | | {ZOO_TRPO.get(env_id, '—')} | | | | |")
            continue
        r = latest[env_id]
        distance, near = _distance(r)
        lines.append(
            f"| {env_id} | {float(r['expert_mean']):.1f} ± {float(r['expert_std']):.1f} | {r['algo'].upper()} | "
            f"{float(r['random_mean']):.1f} ± {float(r['random_std']):.1f} | {float(r['expert_length']):.0f} | "
            f"{_share(r.get('expert_full_length'))} | {r['mode_frequencies'] or '—'} | {r['zoo_trpo'] or '—'} | "
            f"{' / '.join(f'{int(float(x)):,}' for x in str(r['train_steps_per_mode']).split())} | {distance} | "
            f"{near} | {_mode_distances(r)} |"
        )
    shown = list(latest.values())
    settings = sorted({(int(r["episodes"]), int(r["seed"])) for r in shown})
    if len(settings) == 1:
        count = f"{settings[0][0]} fresh episodes each (seeds from {settings[0][1]})"
    else:
        count = "Fresh episodes (how many and from which seed: the `episodes` and `seed` columns of each row)"
    runner_rows = sum(1 for r in shown if r.get("cell_id"))
    lines += [
        "",
        f"{count}; mode-agnostic reward on the multi-modal tasks. RL-Zoo's TRPO column is its published score on "
        "the v3 env (one run, deterministic policy). Final distance: the expert's fingertip to the nearest target "
        "at the end of an episode, measured as every learner's is (`evaluate_learner`, episode e on env seed "
        "seed + e), with the share of episodes ending within 5 cm, and each per-mode expert's median alone "
        "(the same episodes, that mode's expert only); — where a row from before the runner did not "
        "measure it or the task has no targets. Rows come from `python benchmarks/sweep.py expert_table` "
        "(`--set install=true` also writes the bundled statistics); per task the last row on file is shown, "
        f"{runner_rows} of them runner rows and {len(shown) - runner_rows} from before the runner.",
        "Raw rows: `benchmarks/results/expert_table.csv`.",
    ]
    write_section("expert_table", "Experts (foundation issue)", lines, path=Path(results_dir) / "RESULTS.md")


def budget(cell: Cell) -> float:
    """A cell's work for ``--dry-run``: its episodes (expert and random each)."""
    return float(cell.kwargs.get("episodes", EPISODES))


EXPERIMENTS = [Experiment("expert_table", grid, run, report, check_override, seconds_per_step=2.0,
                          description="expert and random returns of every bundled expert (writes the bundled "
                                      "statistics only with --set install=true)", budget=budget)]
