"""``smoke``: two tiny SLIL cells on CartPole-v1 (seconds each) through the real training and evaluation path.

For tests and first-time users: ``python benchmarks/sweep.py smoke``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

#: tiny settings, as the unit tests use (net_arch=[16], n_steps=64)
TINY = {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "n_envs": 2, "policy_kwargs": {"net_arch": [16]}}
EVAL_EVERY, N_EVAL = 256, 3


def grid() -> List[Cell]:
    # all bundled demonstrations: a subset would fit a flow of its own first (minutes, not seconds)
    return [Cell.make("smoke", "CartPole-v1", "slil", None, seed, 512, TINY) for seed in (0, 1)]


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.train import train_learner_cell

    return train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL)


def check_override(key, value) -> None:
    from runner.train import check_slil_override

    check_slil_override(key, value)


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    from runner.reporting import write_section

    lines = ["| cell | package | env steps | scaled return | mean episode length |", "|---|---|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| `{r['cell_id']}` | `{r['package']}` | {r['env_steps']} | {float(r['scaled_return']):.3f} "
                     f"| {float(r['mean_length']):.1f} |")
    lines += ["", "A check that the runner works end to end, not a result: SLIL with tiny settings for 512 steps."]
    write_section("smoke", "Smoke sweep (runner check)", lines, path=Path(results_dir) / "RESULTS.md")


EXPERIMENTS = [Experiment("smoke", grid, run, report, check_override, seconds_per_step=5e-3,
                          description="two tiny SLIL cells on CartPole-v1, seconds each")]
