"""``comparison``: SLIL against every baseline on one protocol (baselines issue, "a first comparison").

Walker2d-v4 and Hopper-v4 × 4 demonstrations × seeds 0-2 × 500k env steps × the methods of
``sb3_slil.baselines.METHODS``: ``slil``, ``bc`` (``imitation`` BC, 70/30 split; it steps no env, so one row),
``gail``, ``dril``, ``pwil_ppo`` (PWIL's reward, PPO learner), ``kde`` (SLIL with a KDE density), ``gpril``, and
``pwil`` (PWIL's reward, the SAC learner: last, it is the slowest on CPU).  Every PPO-based method starts from
the task's ``hyperparams/slil.yml`` PPO settings, so the methods differ in their imitation signal.  Each cell is
built through ``make_learner`` and resumed through ``load_learner`` (:func:`runner.train.train_learner_cell`).
Evaluation as in the ablation: 20 episodes on env seeds no training used, true reward, deterministic policy,
every 50k env steps; the table takes each seed's last 3 evaluations.

    python benchmarks/sweep.py comparison [--workers 2] [--only method=gail]
    python benchmarks/sweep.py comparison --report-only
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List

from runner.cells import Cell
from runner.experiments import Experiment
from sb3_slil.baselines.registry import METHODS as REGISTRY

TASKS = ("Walker2d-v4", "Hopper-v4")
#: in the order the grid runs them, the registry's: SLIL and the cheap or strong baselines first, SAC's PWIL last
METHODS = tuple(REGISTRY)
N_DEMONSTRATIONS, SEEDS, TIMESTEPS = 4, (0, 1, 2), 500_000
EVAL_EVERY, N_EVAL, TAIL, BC_EPOCHS = 50_000, 20, 3, 50


#: SAC's PWIL takes a gradient step per env step: about 2.3 CPU-hours a 500k cell on one core (pwil_check's
#: SAC cells: 100k env steps in about 27 minutes, evaluations included), more than all other methods of a seed
#: together, so its cells come after every other cell
SLOW = ("pwil",)


def grid() -> List[Cell]:
    # one seed of every method before the next seed, so that a sweep cut short compares every method
    def cells(methods):
        return [Cell.make("comparison", task, method, N_DEMONSTRATIONS, seed, 0 if method == "bc" else TIMESTEPS)
                for seed in SEEDS for method in methods for task in TASKS]

    return cells([m for m in METHODS if m not in SLOW]) + cells(SLOW)


#: CPU time of an env step relative to PPO's in a cell (the registry's ``cost``), for --dry-run
COST = {name: method.cost for name, method in REGISTRY.items()}


def budget(cell: Cell) -> float:
    """A cell's work for ``--dry-run`` in PPO env steps (BC's one fit: a few minutes, counted as 100k)."""
    return 100_000.0 if cell.method == "bc" else cell.timesteps * COST.get(cell.method, 1.0)


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.train import train_bc_cell, train_learner_cell

    if cell.method == "bc":
        return [train_bc_cell(cell, N_EVAL, BC_EPOCHS)]
    return train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL)


def check_override(key, value) -> None:
    """Overrides are a method's hyperparameters; each method checks its own when its cell is built, so only the
    runner-level ones are refused here."""
    if key in ("seed", "device", "env", "demonstrations", "n_demonstrations"):
        raise ValueError(f"{key!r} is set by the cell itself, not by --set")


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import numpy as np

    from runner.reporting import mean_std, newest_packages, package_groups, plot_curves, tail_means, write_section

    groups = tail_means(rows, TAIL, min_gap=EVAL_EVERY // 2)
    newest = newest_packages(rows)
    lines = ["![comparison learning curves](comparison.png)", "",
             f"{N_DEMONSTRATIONS} demonstrations. Scaled return (expert 1, uniform random 0): per seed the mean "
             f"of its last {TAIL} evaluations ({N_EVAL} episodes each, env seeds no training used, true reward, "
             "deterministic policy; BC: its one evaluation); mean ± std over seeds.", "",
             "| task | method | package | seeds | env steps (min over seeds) | scaled return | episode length |",
             "|---|---|---|---|---:|---:|---:|"]
    for task, _, method, package, group, seeds, older in package_groups(groups, newest, METHODS):
        scaled = [g["scaled_return"] for g in group]
        lines.append(f"| {task} | {method} | `{package}`{older} | {seeds} | "
                     f"{min(g['env_steps'] for g in group):,} | {mean_std(scaled)} | "
                     f"{np.mean([g['mean_length'] for g in group]):.0f} |")
    lines += ["", "A method with cells from several package versions is drawn at its newest (the one whose "
              "latest row is most recent); its older ones stay in the table, marked, below it.", "",
              "Methods: `sb3_slil.baselines` (each module's docstring gives its defaults and their sources); "
              "PPO-based ones on `hyperparams/slil.yml`'s PPO settings. Raw rows (learning curves): "
              "`benchmarks/results/comparison.csv`. Black lines in the plot, where `learner_ceiling` has rows for "
              "the task: PPO on the task's true reward with those settings and with RL-Zoo's tuned ones (its "
              "section), the most an RL-only method can expect from the learner."]
    # each task's learner ceiling (PPO on the true reward), where learner_ceiling has rows for it
    from runner.experiments.learner_ceiling import ceiling_levels

    plot_curves(rows, results_dir / "comparison.png", TASKS, METHODS, levels=ceiling_levels(results_dir))
    write_section("comparison", "Comparison: SLIL and the baselines (baselines issue)", lines,
                  path=results_dir / "RESULTS.md")


EXPERIMENTS = [Experiment("comparison", grid, run, report, check_override, seconds_per_step=2e-3,
                          description="SLIL against BC, GAIL, DRIL, PWIL, KDE and GPRIL, 4 demonstrations",
                          budget=budget)]
