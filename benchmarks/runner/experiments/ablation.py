"""``ablation``: what each term of SLIL's objective adds (density-reward issue, item 6).

Walker2d-v4, Hopper-v4 (500k env steps) and sb3_slil/Reacher4-v0 (300k) × {4, 25} demonstrations × the learners
of ``sb3_slil.slil.ABLATIONS`` — ``slil`` (both terms of Eq. 4, the default reward), ``bc_only`` (the BC term
alone: same network, optimizer and expert samples per iteration, no density reward and no PPO update),
``density_only`` (the density reward alone, ``bc_coef=0``) and ``slil_raw`` (both terms, the paper's literal
reward log P_E(s)) — × seeds 0-2, each trained from ``hyperparams/slil.yml`` as RL-Zoo reads it.  A run with N
demonstrations clones those N and gets a flow trained on the same N only.  Evaluation: 20 episodes on env seeds
no training used, the env's true reward, deterministic policy; Reacher also reports the fingertip's final
distance to the nearest target, the share of episodes ending within 5 cm and the modes reached.

The grid is ordered by what the issue asks first (4 demonstrations, SLIL against its BC term alone), so a sweep
cut short by a session's end has the rows that matter most; a rerun resumes where it stopped::

    python benchmarks/sweep.py ablation [--workers 2]
    python benchmarks/sweep.py ablation --report-only
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

TASKS = {"Walker2d-v4": 500_000, "Hopper-v4": 500_000, "sb3_slil/Reacher4-v0": 300_000}
METHODS = ("slil", "bc_only", "density_only", "slil_raw")
DEMONSTRATIONS = (4, 25)
SEEDS = (0, 1, 2)
N_EVAL = 20
#: env steps between evaluations (and checkpoints)
EVAL_EVERY = {"sb3_slil/Reacher4-v0": 25_000}
DEFAULT_EVAL_EVERY = 50_000
#: curves are compared over their last evaluations: single evaluations of Hopper swing by ±0.3
TAIL = 3


def grid() -> List[Cell]:
    cells = []
    # the goals first, one seed at a time (a sweep cut short has every goal on some seeds): SLIL against
    # its BC term at 4 demonstrations, and the 25-demonstration Walker2d runs of the density reward alone and of
    # SLIL; then the rest of the grid
    goals = [(4, task, method) for task in TASKS for method in ("slil", "bc_only")] + [
        (25, "Walker2d-v4", "density_only"), (25, "Walker2d-v4", "slil")]
    rest = [(n, task, method) for n in DEMONSTRATIONS for task in TASKS for method in METHODS]
    for group in (goals, rest):
        for seed in SEEDS:
            for n_demos, task, method in group:
                cell = Cell.make("ablation", task, method, n_demos, seed, TASKS[task])
                if cell not in cells:
                    cells.append(cell)
    return cells


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.train import train_learner_cell

    return train_learner_cell(cell, workdir, EVAL_EVERY.get(cell.task, DEFAULT_EVAL_EVERY), N_EVAL)


def check_override(key, value) -> None:
    from runner.train import check_slil_override

    check_slil_override(key, value)


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import numpy as np

    from runner.reporting import demonstration_modes, mean_std, paired_gaps, plot_curves, tail_means, write_section
    from sb3_slil.experts import expert_stats

    groups = tail_means(rows, TAIL)
    lines = ["![ablation learning curves](ablation.png)", "",
             f"Scaled return (expert 1, uniform random 0): per seed the mean of its last {TAIL} evaluations "
             f"({N_EVAL} episodes each, env seeds no training used, true reward, deterministic policy); "
             "mean ± std over seeds. Reacher: final fingertip distance to the nearest target, share of "
             "episodes ending within 5 cm, the modes (nearest target at the end) of the last evaluation and their "
             "total variation distance from the bundled expert's mode frequencies and from those of the N "
             "demonstrations the learner was given (4 demonstrations hold modes "
             + " ".join(f"{m:.2f}" for m in demonstration_modes("sb3_slil/Reacher4-v0", 4)) + ": no episode of "
             "target 2).", "",
             "| task | demos | learner | package | seeds | env steps (min over seeds) | scaled return | "
             "episode length | Reacher: final distance (cm) | within 5 cm | modes (last eval., mean) | "
             "modes: total variation from the expert's | from its N demonstrations' |",
             "|---|---:|---|---|---|---:|---:|---:|---:|---:|---|---:|---:|"]
    order = {m: i for i, m in enumerate(METHODS)}
    for (task, n_demos, method, package), group in sorted(
            groups.items(), key=lambda kv: (list(TASKS).index(kv[0][0]) if kv[0][0] in TASKS else 9,
                                            int(kv[0][1]), order.get(kv[0][2], 9), kv[0][3])):
        scaled = [g["scaled_return"] for g in group]
        seeds = ", ".join(str(g["seed"]) for g in sorted(group, key=lambda g: g["seed"]))
        cells = [task, n_demos, method, f"`{package}`", seeds, f"{min(g['env_steps'] for g in group):,}",
                 f"{mean_std(scaled)}",
                 f"{np.mean([g['mean_length'] for g in group]):.0f}"]
        if "final_distance" in group[0]:
            modes = np.mean([g["mode_frequencies"] for g in group if "mode_frequencies" in g], axis=0)
            expert = np.asarray(expert_stats(task)["expert"]["mode_frequencies"])
            cells += [f"{100 * np.mean([g['final_distance'] for g in group]):.1f}",
                      f"{np.mean([g['near_target'] for g in group]):.2f}", " ".join(f"{m:.2f}" for m in modes),
                      f"{0.5 * np.abs(modes - expert).sum():.2f}",
                      f"{0.5 * np.abs(modes - demonstration_modes(task, int(n_demos))).sum():.2f}"]
        else:
            cells += ["", "", "", "", ""]
        lines.append("| " + " | ".join(cells) + " |")
    # the comparison: SLIL against the same learner without the density reward, seed by seed
    lines += ["", "SLIL − its BC term alone (scaled return, same seeds):", ""]
    lines += paired_gaps(groups, "slil", "bc_only")
    lines += ["", "Learners (`sb3_slil.slil.ABLATIONS`): `slil` both terms of Eq. 4 with the default reward; "
              "`bc_only` the BC term alone (same network, optimizer and expert samples per iteration; its "
              "rollouts only count env steps); `density_only` the density reward alone (`bc_coef=0`); "
              "`slil_raw` both terms with the paper's literal reward log P_E(s). Raw rows (learning curves): "
              "`benchmarks/results/ablation.csv`."]
    plot_curves(rows, results_dir / "ablation.png", TASKS, METHODS)
    write_section("ablation", "Ablation: what the density reward adds beyond the BC term (density-reward issue)",
                  lines, path=results_dir / "RESULTS.md")


EXPERIMENTS = [Experiment("ablation", grid, run, report, check_override, seconds_per_step=1.5e-3,
                          description="SLIL vs its BC term alone, its density reward alone and the raw reward")]
