"""``tuned_comparison``: the comparison rerun with every method on its tuned setting (issue 30, "rerun the
comparison with every method on its tuned setting").

Each method that ``benchmarks/tune.py`` tunes (:data:`CANDIDATES`: slil, bc, gail, dril, pwil_ppo, kde, in the
comparison's order) runs with the named entry ``Walker2d-v4-tuned`` (:data:`ENTRY`) of its hyperparameters file
(``sb3_slil/data/hyperparams/<method>.yml``, written by ``python benchmarks/tune.py write --method METHOD``): that
entry, as ``sb3_slil.common.zoo_config.entry_hyperparams`` reads it, is every cell's overrides, so the cell's
learner is ``make_learner(method, env, **entry)``.  A method without the entry is not in the grid; the grid grows
as the Optuna studies finish and their winners are written (on 2026-12-20 only gail's had: the others' cells
join the grid, and ``--dry-run``'s listing, once their entries exist), and both the grid (on stderr) and the
report name the methods that are not tuned yet.

Hopper-v4 takes Walker2d-v4's winners: every study tuned on Walker2d-v4 over the task's ``slil.yml`` entry, and
``slil.yml``'s Walker2d-v4 and Hopper-v4 entries are the same (``<<: *slil-defaults``, nothing added), so the
entry is what a Hopper-v4 study would have started from, and applies as it is.  Tuning saw 4 demonstrations and
200k env steps on trial seeds 500 and up; Hopper-v4, 18 demonstrations and the 500k budget are outside what it
measured.

Walker2d-v4 and Hopper-v4 × 4 and 18 demonstrations × seeds 0-2 × 500k env steps (BC: one fit, 0 env steps, its
epochs the entry's ``n_epochs``), evaluated as in the comparison (its constants: 20 episodes on env seeds no
training used, true reward, deterministic policy, every 50k env steps; the table takes each seed's last 3
evaluations).  Cells are trained, checkpointed and resumed as the comparison's are
(:func:`runner.train.train_learner_cell`, :func:`runner.train.train_bc_cell`).  The grid runs one seed of every
method and task before the next seed, a seed's 4-demonstration cells before its 18-demonstration ones, so that a
sweep cut short compares the methods.  The report sets each method beside its untuned comparison number (4
demonstrations: the comparison ran no other count) and draws the learner ceilings.

One arm more (:data:`ARMS`): ``bc_only``, SLIL's entry with the density reward off (``sb3_slil.slil.ABLATIONS``,
the ablation's learner), after the tuned methods of each seed and count; the report gives SLIL − bc_only seed by
seed (the issue's "what the density reward adds beyond the BC term", on the tuned settings) and draws it dashed
in SLIL's colour.  Offline BC's tuned entry is not that arm: another network, optimizer and data a step.

``--dry-run``'s estimate is the comparison's (its ``budget``: the registry's per-method ``cost``), which knows
nothing of a tuned setting's price until cells of it have finished.  GAIL's entry is dearer than its defaults:
rounds of 16,384 env steps (so its evaluations fall at round ends, about every 50k) of 20 epochs of batch 8 on a
256×256 network.  Its study's trial 11 (these settings) logged 1,036 s of training for 200k env steps, 5.2 ms a
step; one round of a tiny Walker2d-v4 cell took 232 CPU-seconds here on 2026-12-20 (two other jobs running),
14 ms a step; the estimate counts 3.4 ms (``seconds_per_step`` 2e-3 × gail's cost 1.7) until a tuned GAIL
cell finishes, whose rate the other task's cells then take (``runner.dispatch.estimate_seconds``); its
Walker2d-v4 cell at 4 demonstrations ran 10.6 ms a step beside another job on 2026-12-23.

    python benchmarks/sweep.py tuned_comparison [--dry-run] [--workers 2] [--only method=gail]
    python benchmarks/sweep.py tuned_comparison --report-only
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any, Dict, List, Optional

from runner.cells import Cell
from runner.experiments import Experiment, comparison
from runner.experiments.comparison import BC_EPOCHS, EVAL_EVERY, N_EVAL, TAIL, TASKS, TIMESTEPS
from tune import METHODS as TUNED_METHODS

NAME = "tuned_comparison"
#: the named entry every method's cells run with: the winner of its Walker2d-v4 study (``tune.py write``)
ENTRY = "Walker2d-v4-tuned"
#: the methods tune.py tunes, in the order the comparison runs and reports them
CANDIDATES = tuple(m for m in comparison.METHODS if m in TUNED_METHODS)
#: learners of the SLIL family (``sb3_slil.slil.ABLATIONS``) run on a tuned method's entry: ``bc_only`` is SLIL's
#: entry with the density reward off, the ablation's arm, so that SLIL − bc_only, seed by seed, is what the
#: density reward adds beyond the BC term at the tuned settings (offline BC's own entry is another learner)
ARMS = {"bc_only": "slil"}
#: every learner of the grid, in the order it runs and is reported
METHODS = CANDIDATES + tuple(ARMS)
N_DEMONSTRATIONS, SEEDS = (4, 18), (0, 1, 2)


def tuned_entries() -> Dict[str, Optional[Dict[str, Any]]]:
    """method -> its :data:`ENTRY` hyperparameters (``entry_hyperparams``: JSON data, RL-Zoo's string forms), or
    None where its file or the entry does not exist yet; every candidate, in :data:`CANDIDATES` order."""
    from sb3_slil.common import zoo_config
    from sb3_slil.common.errors import SLILInputError

    entries: Dict[str, Optional[Dict[str, Any]]] = {}
    for method in CANDIDATES:
        try:
            entries[method] = zoo_config.entry_hyperparams(method, ENTRY)
        except SLILInputError:
            entries[method] = None
    return entries


def entry_of(method: str, entries: Dict[str, Optional[Dict[str, Any]]]) -> Optional[Dict[str, Any]]:
    """The entry a learner of the grid runs: its own, or for an arm of :data:`ARMS` its method's."""
    return entries.get(ARMS.get(method, method))


def not_tuned(entries: Dict[str, Optional[Dict[str, Any]]]) -> List[str]:
    return [m for m in CANDIDATES if entries.get(m) is None]


def grid() -> List[Cell]:
    entries = tuned_entries()
    missing = not_tuned(entries)
    if missing:  # said where the grid is listed or run (stderr: --dry-run's listing is stdout)
        print(f"{NAME}: not tuned yet (no {ENTRY} entry, so not in the grid): {', '.join(missing)}; their cells "
              "join the grid once `python benchmarks/tune.py write` adds the entry", file=sys.stderr)
    return [Cell.make(NAME, task, method, n_demos, seed, 0 if method == "bc" else TIMESTEPS,
                      entry_of(method, entries))
            for seed in SEEDS for n_demos in N_DEMONSTRATIONS for method in METHODS
            if entry_of(method, entries) is not None for task in TASKS]


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.train import train_bc_cell, train_learner_cell

    if cell.method == "bc":  # the entry's n_epochs (every BC entry has one) wins over BC_EPOCHS
        return [train_bc_cell(cell, N_EVAL, BC_EPOCHS)]
    return train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL)


def _of_current_entry(row: Dict[str, str], entries: Dict[str, Optional[Dict[str, Any]]]) -> bool:
    """Whether a row's cell ran its method's current entry, nothing more and nothing else."""
    entry = entry_of(row["method"], entries)
    return entry is not None and json.loads(row.get("overrides") or "{}") == entry


def _untuned(results_dir: Path) -> Dict[tuple, str]:
    """(task, demonstrations, method) -> the comparison's number for it (``results_dir/comparison.csv``, cells
    without overrides, at the method's newest package), as a table cell; an arm of :data:`ARMS` takes the
    ablation's (``ablation.csv``: its cells run ``slil.yml``'s defaults too)."""
    from runner.reporting import mean_std, newest_packages, read_rows, tail_means

    results_dir = Path(results_dir)
    rows = [r for experiment, methods in (("comparison", CANDIDATES), ("ablation", tuple(ARMS)))
            for r in read_rows(results_dir / f"{experiment}.csv")
            if r.get("cell_id") and r.get("experiment", experiment) == experiment and r["method"] in methods
            and r.get("overrides", "{}") in ("", "{}")]
    groups, newest = tail_means(rows, TAIL, min_gap=EVAL_EVERY // 2), newest_packages(rows)
    out = {}
    for (task, n_demos, method, package), group in groups.items():
        if package == newest[(task, n_demos, method)]:
            seeds = f"{len(group)} seed{'s' if len(group) > 1 else ''}"
            out[(task, n_demos, method)] = f"{mean_std(g['scaled_return'] for g in group)} ({seeds})"
    return out


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import numpy as np

    from runner.experiments.learner_ceiling import ceiling_levels
    from runner.reporting import (
        mean_std,
        newest_packages,
        package_groups,
        paired_gaps,
        plot_curves,
        tail_means,
        write_section,
    )
    from sb3_slil.common.zoo_config import hyperparams_file

    results_dir = Path(results_dir)
    entries = tuned_entries()
    rows = [r for r in rows if r.get("cell_id") and r.get("experiment", NAME) == NAME]
    # only cells of a method's current entry: one rewritten since (tune.py write --force) or changed by --set
    # is other settings under the same package, whose seeds must not be averaged with these
    kept = [r for r in rows if _of_current_entry(r, entries)]
    left_out = Counter(method for method, _ in {(r["method"], r["cell_id"]) for r in rows
                                                if not _of_current_entry(r, entries)})
    groups = tail_means(kept, TAIL, min_gap=EVAL_EVERY // 2)
    newest = newest_packages(kept)
    untuned = _untuned(results_dir)
    lines = [f"![tuned comparison learning curves]({NAME}.png)", "",
             f"Every method on its tuned setting: the named entry `{ENTRY}` of its hyperparameters file (the "
             "winner of its Optuna study on Walker2d-v4 with 4 demonstrations, 200k env steps a trial, BC's one "
             "fit: `python benchmarks/tune.py write`), on both tasks and both demonstration counts; Hopper-v4 "
             "takes Walker2d-v4's winner as it is (`slil.yml`'s two entries are the same). Scaled return "
             f"(expert 1, uniform random 0): per seed the mean of its last {TAIL} evaluations ({N_EVAL} episodes "
             "each, env seeds no training used, true reward, deterministic policy; BC: its one evaluation); "
             "mean ± std over seeds. Untuned: the comparison's number for the same task, demonstrations and "
             "method (its defaults: `slil.yml`'s PPO settings for the PPO-based ones; it ran 4 demonstrations "
             "only). `bc_only` is SLIL's entry with the density reward off (the ablation's arm, "
             "`sb3_slil.slil.ABLATIONS`: the same network, optimizer and BC samples, no PPO update); its untuned "
             "number is the ablation's.", "",
             "| task | demonstrations | method | package | seeds | env steps (min over seeds) | scaled return | "
             "untuned (comparison) | episode length |",
             "|---|---:|---|---|---|---:|---:|---:|---:|"]
    for task, n_demos, method, package, group, seeds, older in package_groups(groups, newest, METHODS):
        lines.append(f"| {task} | {n_demos} | {method} | `{package}`{older} | {seeds} | "
                     f"{min(g['env_steps'] for g in group):,} | {mean_std(g['scaled_return'] for g in group)} | "
                     f"{untuned.get((task, n_demos, method), '—')} | "
                     f"{np.mean([g['mean_length'] for g in group]):.0f} |")
    if not groups:
        lines.append("| no finished cells yet | | | | | | | | |")
    repository = Path(__file__).resolve().parents[3]

    def where(method: str) -> str:
        path = hyperparams_file(method).resolve()
        return str(path.relative_to(repository)) if path.is_relative_to(repository) else str(path)

    used = [f"`{m}`: `{ENTRY}` of `{where(m)}`" for m in CANDIDATES if entries[m] is not None]
    missing = not_tuned(entries)
    lines += ["", "Entries used (each cell's overrides, in full in the `overrides` column of "
              f"`benchmarks/results/{NAME}.csv`): " + ("; ".join(used) if used else "none yet") + ".",
              "", ("Not tuned yet (no `" + ENTRY + "` entry, so not in the grid; their cells join it when their "
                   "study's winner is written): " + ", ".join(f"`{m}`" for m in missing) + ".")
              if missing else "Every method tune.py tunes has its entry.",
              "", "Not tuned, so not here (the comparison has them on their defaults): "
              + ", ".join(f"`{m}`" for m in comparison.METHODS if m not in CANDIDATES)
              + " (why: the docstring of `benchmarks/tune.py`).", ""]
    if left_out:
        lines += ["Left out: cells whose overrides are not their method's current entry (an entry rewritten "
                  "since, a method without one now, or `--set`): "
                  + ", ".join(f"{m} {n} cell{'s' if n > 1 else ''}" for m, n in sorted(left_out.items()))
                  + ".", ""]
    gaps = paired_gaps(groups, "slil", "bc_only")
    lines += ["SLIL − `bc_only` on SLIL's entry (scaled return, same seeds): what the density reward adds beyond "
              "the BC term at the tuned settings.", "", *(gaps or ["- no seed has both cells yet"]), ""]
    lines += ["A method with cells from several package versions is drawn at its newest; its older ones stay in "
              "the table, marked, below it. Black lines in the plot, where `learner_ceiling` has rows for the "
              "task: PPO on the task's true reward with `slil.yml`'s settings and with RL-Zoo's tuned ones (its "
              "section), the most an RL-only method can expect from those learners."]
    from runner.experiments import get
    from runner.reporting import cost_lines

    lines += ["", "CPU cost of the finished cells against `--dry-run`'s estimate before any had finished:", "",
              *cost_lines(rows, get(NAME))]
    plot_curves(kept, results_dir / f"{NAME}.png", TASKS, comparison.METHODS, levels=ceiling_levels(results_dir),
                dashed=ARMS)
    write_section(NAME, "Tuned comparison: every method on its tuned setting (issue 30)", lines,
                  path=results_dir / "RESULTS.md")


def check_override(key, value) -> None:
    """As the comparison's: each method checks its own hyperparameters when its cell is built."""
    comparison.check_override(key, value)


EXPERIMENTS = [Experiment(NAME, grid, run, report, check_override, seconds_per_step=2e-3,
                          description=f"the comparison with every method on its {ENTRY} entry, 4 and 18 "
                                      "demonstrations; methods not tuned yet join the grid when their entry "
                                      "is written",
                          budget=comparison.budget)]
