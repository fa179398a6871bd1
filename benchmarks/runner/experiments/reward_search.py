"""``reward_search``: which density reward lets PPO learn from the flow alone (density-reward issue, item 2).

Above all ``density_only`` (``bc_coef=0``) on Walker2d-v4: a reward that pays for dying or that is flat off the
expert's manifold shows there at once.  Also SLIL on sb3_slil/Reacher4-v0, whose thin expert manifold makes the
reward's shape matter most.  Each variant is a learner of ``sb3_slil.slil.ABLATIONS`` plus reward arguments;
cells train from ``hyperparams/slil.yml`` and are evaluated (20 episodes) on env seeds no training used.

Rows made before this experiment existed (by ``benchmarks/reward_search.py`` as its own script: columns
``variant``/``env_id``, no ``cell_id``, evaluation seeds 10,000 + 100·seed) stay in the CSV and in the report.

    python benchmarks/sweep.py reward_search [--only task=Walker2d-v4] [--workers 2]
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Tuple

from runner.cells import Cell
from runner.experiments import Experiment

#: variant name -> (learner of ABLATIONS, reward keyword arguments)
VARIANTS: Dict[str, Tuple[str, Dict[str, Any]]] = {
    "density_soft": ("density_only", {"reward": "soft"}),
    "density_soft_floor10": ("density_only", {"reward": "soft", "reward_min": -10.0}),
    "density_soft_no_absorbing": ("density_only", {"reward": "soft", "absorbing": False}),
    "density_calibrated": ("density_only", {"reward": "calibrated"}),
    "density_calibrated_floor0": ("density_only", {"reward": "calibrated", "reward_min": 0.0}),
    "density_raw": ("density_only", {"reward": "raw"}),
    "slil_soft": ("slil", {"reward": "soft"}),
    "slil_calibrated": ("slil", {"reward": "calibrated"}),
    "bc_only": ("bc_only", {}),
}
#: task -> (env steps, env steps between evaluations, variants)
TASKS = {
    "Walker2d-v4": (500_000, 50_000, [v for v in VARIANTS if v.startswith("density_")]),
    "sb3_slil/Reacher4-v0": (200_000, 25_000, ["slil_soft", "slil_calibrated", "bc_only"]),
}
SEEDS = (0, 1, 2)
N_EVAL = 20
#: (package, variant) of the old script's rows -> the name of what they ran: the soft reward's default floor was
#: -10 until package c30e02e, and package 7405131 paid r - f unscaled (rewards near 10 per step)
OLD_ROW_NAMES = {
    ("7405131", "density_soft"): "density_soft_floor10_unscaled",
    ("2afbd82", "density_soft"): "density_soft_floor10",
    ("cd924e8", "density_soft_floor3"): "density_soft",
    ("cd924e8", "slil_soft"): "slil_soft_floor10",
}


def grid() -> List[Cell]:
    return [Cell.make("reward_search", task, VARIANTS[variant][0], None, seed, steps, VARIANTS[variant][1])
            for seed in SEEDS for task, (steps, _, variants) in TASKS.items() for variant in variants]


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.train import train_learner_cell

    return train_learner_cell(cell, workdir, TASKS[cell.task][1], N_EVAL)


def check_override(key, value) -> None:
    from runner.train import check_slil_override

    check_slil_override(key, value)


def variant_of(row: Dict[str, str]) -> str:
    """A row's variant name: for the old script's rows what they ran, else the name whose (learner, arguments)
    the cell has."""
    if not row.get("cell_id"):
        name = OLD_ROW_NAMES.get((row.get("package"), row["variant"]), row["variant"])
        flow = row.get("flow") or "default"
        return name + ("" if flow == "default" else f" ({flow})")
    overrides = json.loads(row["overrides"] or "{}")
    for name, (method, kwargs) in VARIANTS.items():
        if method == row["method"] and kwargs == overrides:
            return name
    return f"{row['method']} {overrides}"


def _normalized(rows: List[Dict[str, str]]) -> List[Dict[str, str]]:
    return [{**row, "task": row.get("task") or row["env_id"], "name": variant_of(row)} for row in rows]


def _plot(rows: List[Dict[str, str]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t in TASKS if any(r["task"] == t for r in rows)]
    if not tasks:
        return
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.5 * len(tasks), 3.8), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        runs: Dict[str, list] = {}
        for r in rows:
            if r["task"] == task:
                runs.setdefault(f"{r['name']} @{r['package']}, seed {r['seed']}", []).append(
                    (int(r["env_steps"]), float(r["scaled_return"])))
        for key, points in sorted(runs.items()):
            points.sort()
            ax.plot([p[0] for p in points], [p[1] for p in points], marker="o", ms=3, label=key)
        ax.axhline(1.0, color="k", lw=0.5)
        ax.axhline(0.0, color="k", lw=0.5, ls=":")
        ax.set(title=task, xlabel="env steps", ylabel="scaled return (expert 1, random 0)")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import numpy as np

    from runner.reporting import mean_std, write_section

    rows = _normalized(rows)
    last: Dict[tuple, Dict[str, str]] = {}
    for row in rows:
        key = (row["task"], row["name"], row["package"], row["seed"])
        if key not in last or int(row["env_steps"]) > int(last[key]["env_steps"]):
            last[key] = row
    groups: Dict[tuple, List[Dict[str, str]]] = {}
    for (task, name, package, _), row in last.items():
        groups.setdefault((task, name, package), []).append(row)
    lines = ["![learning curves](reward_search.png)", "",
             "| task | variant | package | seeds | env steps | scaled return (last evaluation; mean ± std over "
             "seeds) | mean episode length | Reacher: final distance (cm) / within 5 cm / modes |",
             "|---|---|---|---:|---:|---:|---:|---|"]
    for (task, name, package), group in sorted(groups.items()):
        scaled = [float(r["scaled_return"]) for r in group]
        reacher = ""
        if group[0].get("final_distance"):
            modes = group[0]["mode_frequencies"]
            modes = " ".join(f"{m:g}" for m in json.loads(modes)) if modes.startswith("[") else modes
            reacher = (f"{100 * np.mean([float(r['final_distance']) for r in group]):.1f} / "
                       f"{np.mean([float(r['near_target']) for r in group]):.2f} / {modes}")
        seeds = ", ".join(sorted(r["seed"] for r in group))
        lines.append(f"| {task} | {name} | `{package}` | {seeds} | {min(int(r['env_steps']) for r in group):,} | "
                     f"{mean_std(scaled)} | "
                     f"{np.mean([float(r['mean_length']) for r in group]):.0f} | {reacher} |")
    lines += ["", " ".join([
        "Variants: a learner of `sb3_slil.slil.ABLATIONS` and reward arguments:",
        "; ".join(f"`{n}` = {m} {k}" for n, (m, k) in VARIANTS.items()) + ".",
        "`density_soft_floor10_unscaled` is the first form of the soft reward (r − f with f = −10, rewards near",
        "10 per step, package `7405131`, stopped at 150k steps); `slil_soft_floor10` is SLIL with f = −10, the",
        "soft reward's default before package `c30e02e`. Rows without a cell id were made by",
        "`benchmarks/reward_search.py` before it became this experiment (evaluated on env seeds",
        "10,000 + 100·seed; commands `--env Walker2d-v4 --variant density_soft[_floor3] --seed 0",
        "--timesteps 500000` and",
        "`--env sb3_slil/Reacher4-v0 --variant slil_soft --seed 0 --timesteps 200000 --eval-every 25000",
        "[--flow FLOW]`, the other flow trained with its noise falling to 0.3 instead of 0).",
        "Raw rows: `benchmarks/results/reward_search.csv`."])]
    _plot(rows, results_dir / "reward_search.png")
    write_section("reward_search", "Density reward: which transform lets PPO learn from the flow alone "
                  "(density-reward issue)", lines, path=results_dir / "RESULTS.md")


EXPERIMENTS = [Experiment("reward_search", grid, run, report, check_override, seconds_per_step=1.5e-3,
                          description="density reward variants: density alone on Walker2d, SLIL on Reacher4")]
