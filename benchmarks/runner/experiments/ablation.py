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

import json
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


def last_evaluations(curve: List[Dict[str, str]], tail: int, min_gap: int = 0) -> List[Dict[str, str]]:
    """The last ``tail`` rows of one cell's curve by env steps, leaving out a row fewer than ``min_gap`` env
    steps before the next (see :func:`tail_means`)."""
    curve = sorted(curve, key=lambda r: int(r["env_steps"]))
    return [r for r, after in zip(curve, curve[1:] + [None], strict=True)
            if after is None or int(after["env_steps"]) - int(r["env_steps"]) >= min_gap][-tail:]


def variant_groups(rows: List[Dict[str, str]], name_of, variants, tail: int, min_gap: int = 0):
    """The rows of an experiment whose cells are named variants (gail_check, pwil_check), one entry per cell
    and package, in the order of ``variants`` (unknown names last): (variant name, package, the cell's rows by
    env steps, its last ``tail`` evaluations as :func:`last_evaluations` picks them).

    :param name_of: ``name_of(row) -> str``, the variant a row's cell is.
    """
    cells: Dict[tuple, List[Dict[str, str]]] = {}
    for row in rows:
        cells.setdefault((row["cell_id"], row["package"]), []).append(row)
    order = {name: i for i, name in enumerate(variants)}
    named = sorted(((order.get(name_of(group[0]), len(order)), cell_id, name_of(group[0]), package, group)
                    for (cell_id, package), group in cells.items()), key=lambda entry: entry[:2])
    return [(name, package, sorted(group, key=lambda r: int(r["env_steps"])),
             last_evaluations(group, tail, min_gap)) for _, _, name, package, group in named]


def variant_table_rows(rows: List[Dict[str, str]], name_of, variants, tail: int, min_gap: int,
                       extra_columns) -> List[str]:
    """One Markdown table row per cell of a named-variant experiment (pwil_check, gpril_check): variant, package,
    final env steps, mean scaled return of the last ``tail`` evaluations, each evaluation's, mean episode length
    over the tail, then ``extra_columns`` of the cell's final row (2 decimals, "—" where absent)."""
    import numpy as np

    out = []
    for name, package, curve, last in variant_groups(rows, name_of, variants, tail, min_gap):
        final = last[-1]
        extra = " | ".join(f"{float(final[c]):.2f}" if final.get(c) else "—" for c in extra_columns)
        each = " ".join(f"{float(r['scaled_return']):.2f}" for r in curve)
        out.append(f"| {name} | `{package}` | {int(final['env_steps']):,} | "
                   f"{np.mean([float(r['scaled_return']) for r in last]):.2f} | {each} | "
                   f"{np.mean([float(r['mean_length']) for r in last]):.0f} | {extra} |")
    return out


def tail_means(rows: List[Dict[str, str]], tail: int = TAIL, min_gap: int = 0):
    """Per (task, demos, method, package): one entry per seed, each the mean over its last ``tail``
    evaluations (a cell's curve is compared over its end, not its single last point).

    :param min_gap: an evaluation fewer env steps than this before the next one is left out (the later one
        stands for both): GAIL cells from before its learn reached the asked steps have a near-duplicate last
        pair (499,712 and 500,224) that would otherwise count twice.
    """
    import numpy as np

    curves: Dict[tuple, List[Dict[str, str]]] = {}
    for row in rows:
        key = (row["task"], row["n_demonstrations"], row["method"], row["package"], row["seed"])
        curves.setdefault(key, []).append(row)
    groups: Dict[tuple, List[Dict[str, float]]] = {}
    for (task, n_demos, method, package, seed), curve in curves.items():
        curve = last_evaluations(curve, tail, min_gap)
        summary = {"seed": int(seed), "env_steps": int(curve[-1]["env_steps"])}
        for column in ("scaled_return", "mean_length", "final_distance", "near_target"):
            values = [float(r[column]) for r in curve if r.get(column) not in (None, "")]
            if values:
                summary[column] = float(np.mean(values))
        if curve[-1].get("mode_frequencies"):
            summary["mode_frequencies"] = json.loads(curve[-1]["mode_frequencies"])
        groups.setdefault((task, n_demos, method, package), []).append(summary)
    return groups


def newest_packages(rows: List[Dict[str, str]]) -> Dict[tuple, str]:
    """(task, n_demonstrations, method) -> the package version of its most recent row.  A method whose code
    changed keeps its older cells in the CSV (and the tables, marked); a curve is drawn for its current code only,
    since seeds of different code at the same env steps must not be averaged, or overwrite one another."""
    newest: Dict[tuple, tuple] = {}
    for row in rows:
        key = (row["task"], row["n_demonstrations"], row["method"])
        if key not in newest or row["date"] > newest[key][0]:
            newest[key] = (row["date"], row["package"])
    return {key: package for key, (_, package) in newest.items()}


def seed_curves(rows: List[Dict[str, str]], task: str, n_demonstrations: str, method: str,
                package: str) -> Dict[str, Dict]:
    """seed -> {env steps: scaled return} of one method's cells of one package version."""
    curves: Dict[str, Dict[int, float]] = {}
    for r in rows:
        if (r["task"], r["n_demonstrations"], r["method"], r["package"]) == (task, n_demonstrations, method,
                                                                           package):
            curves.setdefault(r["seed"], {})[int(r["env_steps"])] = float(r["scaled_return"])
    return curves


def plot_curves(rows: List[Dict[str, str]], path: Path, tasks, methods) -> None:
    """Learning curves (scaled return, mean over seeds with their min-max band), one panel per task and number
    of demonstrations, each method at its newest package version; a method evaluated once (BC: no env steps) is
    a dashed level; expert 1, random 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tasks = [t for t in tasks if any(r["task"] == t for r in rows)]
    demos = sorted({r["n_demonstrations"] for r in rows}, key=int)
    newest = newest_packages(rows)
    if not tasks:
        return
    # each panel's legend sits to its right, where it cannot hide a curve (inside, it covered the low ones)
    fig, axes = plt.subplots(len(demos), len(tasks), figsize=(6.2 * len(tasks), 3.4 * len(demos)), squeeze=False)
    for i, n_demos in enumerate(demos):
        for j, task in enumerate(tasks):
            ax = axes[i][j]
            drawn = 0
            for color, method in enumerate(methods):
                curves = seed_curves(rows, task, n_demos, method, newest.get((task, n_demos, method)))
                if not curves:
                    continue
                steps = sorted(set.intersection(*(set(c) for c in curves.values())))
                if not steps:
                    continue
                values = np.array([[c[s] for s in steps] for c in curves.values()])
                label = f"{method} ({len(curves)} seed{'s' if len(curves) > 1 else ''})"
                if steps == [0]:
                    ax.axhline(values.mean(), color=f"C{color}", ls="--", label=label)
                    ax.axhspan(values.min(), values.max(), color=f"C{color}", alpha=0.1)
                else:
                    ax.plot(steps, values.mean(0), color=f"C{color}", label=label)
                    ax.fill_between(steps, values.min(0), values.max(0), color=f"C{color}", alpha=0.15)
                drawn += 1
            ax.axhline(1.0, color="gray", lw=0.8, ls="--")
            ax.axhline(0.0, color="gray", lw=0.8, ls=":")
            ax.set_title(f"{task}, {n_demos} demonstrations", fontsize=9)
            ax.set_xlabel("env steps")
            ax.set_ylabel("scaled return (expert 1, random 0)")
            if drawn:
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
            else:
                ax.text(0.5, 0.5, "no finished cells yet", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def demonstration_modes(task: str, n_demonstrations: int):
    """Mode frequencies of the first N bundled demonstrations (the env's ``info["mode"]`` at their last step, as
    a learner's episodes are counted): what a learner that clones N of them can at best reproduce."""
    from sb3_slil.experts import load_demonstrations
    from sb3_slil.metrics import mode_frequencies
    from sb3_slil.tasks import get_task

    trajectories = load_demonstrations(task)[:n_demonstrations]
    return mode_frequencies([int(t.infos[-1]["mode"]) for t in trajectories], len(get_task(task).modes))


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import numpy as np
    from common import mean_std, write_section

    from sb3_slil.experts import expert_stats

    groups = tail_means(rows)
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
    for (task, n_demos, method, package), group in sorted(groups.items()):
        if method != "slil":
            continue
        other = {g["seed"]: g["scaled_return"] for g in groups.get((task, n_demos, "bc_only", package), [])}
        gaps = [g["scaled_return"] - other[g["seed"]] for g in group if g["seed"] in other]
        if gaps:
            lines.append(f"- {task}, {n_demos} demonstrations: {np.mean(gaps):+.2f} (seeds "
                         f"{', '.join(str(g['seed']) for g in group if g['seed'] in other)}: "
                         f"{', '.join(f'{x:+.2f}' for x in gaps)})")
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
