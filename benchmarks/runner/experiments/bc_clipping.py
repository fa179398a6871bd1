"""``bc_clipping``: does the BC term push PPO's samples outside its clip range (issue 30)?

In the tuned comparison's logs (``benchmarks/ppo_updates.py``) the methods with a BC term (KDE-SLIL, DRIL) run
PPO updates whose clip fraction is 0.89-0.95 over the whole run, with an approximate KL of 1.6-6.9 in the last
epoch and a policy standard deviation of 0.007-0.020 at the end; PWIL-PPO, with no BC term, runs at 0.04-0.10
and 0.02-0.06.  A sample outside ``1 ± clip range`` gives PPO's clipped objective no gradient when its ratio has
moved the way its advantage wants, so such an update is mostly the BC term's, which would be one reason why the
density reward adds little beyond the BC term.  Two things could cause it: the BC term's own steps inside PPO's
epochs (SLIL's in each minibatch's loss, DRIL's a step after each PPO step), which move the policy away from the
one that collected the rollout, and the narrow policy the BC term fits, on which a small move of the mean is a
large change of probability.  This experiment sets each learner beside itself with ``bc_coef = 0`` (PPO on its
imitation reward alone), on the same settings, seed and budget:

- ``slil_tuned`` / ``slil_tuned_no_bc``: SLIL's entry ``Walker2d-v4-tuned``;
- ``dril_tuned`` / ``dril_tuned_no_bc``: DRIL's entry ``Walker2d-v4-tuned``;
- ``slil_defaults`` / ``slil_defaults_no_bc``: SLIL on ``slil.yml``'s settings (the untuned comparison's; the
  second is the ablation's ``density_only``);
- ``kde_tuned`` / ``kde_tuned_no_bc``: KDE-SLIL's entry ``Walker2d-v4-tuned`` (added after the first six ran);
- ``slil_tuned_bc_after``: SLIL's entry with ``bc_in_ppo_update=False``: the same BC term and pairs, taken after
  PPO's epochs instead of inside its minibatches, so that PPO's ratios compare a policy only PPO moved (added
  once the first eight had shown the BC term clips; its return against ``slil_tuned``'s is the test of whether
  the density reward adds more when PPO's update sees it).

Walker2d-v4, 4 demonstrations, seed 0, 100k env steps (SLIL's tuned variants also 500k, the tuned comparison's
budget, as ``slil_tuned_500k``, ``slil_tuned_no_bc_500k`` and ``slil_tuned_bc_after_500k``), evaluated every 50k
(20 episodes on env seeds no training used, true reward, deterministic policy, scaled).  Each evaluation row also
carries the PPO update statistics of the window since the previous one, read from the cell's TensorBoard log
(:mod:`runner.tb_logs`): clip fraction, approximate KL (last epoch), policy std and explained variance, each the
mean over the window's updates; they are in the CSV, so the report does not need the machine the cell ran on.

Found (package ``bfb95fc``, session 39): on SLIL's settings, tuned and untuned, and on KDE-SLIL's, the BC term
is what clips (50-100k: 0.45 against 0.18, 0.53 against 0.19, 0.94 against 0.22, with and without it), through
the narrow policy it fits: ``slil_tuned_bc_after`` clips as much as ``slil_tuned`` (0.47 and 0.45 at 100k, 0.60
and 0.58 at 500k, the same std) and scores the same (0.95 and 0.94 at 500k).  DRIL's entry clips 0.81-0.87
without its BC term too: its own PPO settings do it (RESULTS.md, the findings after this experiment's section).

    python benchmarks/sweep.py bc_clipping [--workers 1]
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

NAME, TASK, N_DEMONSTRATIONS, SEED, TIMESTEPS, EVAL_EVERY, N_EVAL = "bc_clipping", "Walker2d-v4", 4, 0, 100_000, \
    50_000, 20
ENTRY = "Walker2d-v4-tuned"
#: variants also run to the tuned comparison's budget, to see the statistics where its cells end
LONG, LONG_VARIANTS = 500_000, ("slil_tuned", "slil_tuned_no_bc", "slil_tuned_bc_after")
#: the PPO statistics each evaluation row carries (columns of ``runner.tb_logs.PPO_TAGS``)
UPDATE_COLUMNS = ("updates", "clip_fraction", "approx_kl", "std", "explained_variance", "clip_range")


def variants() -> Dict[str, tuple]:
    """variant name -> (method, overrides), in the order they run and are reported."""
    from sb3_slil.common.zoo_config import entry_hyperparams

    slil, dril, kde = (entry_hyperparams(method, ENTRY) for method in ("slil", "dril", "kde"))
    return {"slil_tuned": ("slil", slil), "slil_tuned_no_bc": ("slil", {**slil, "bc_coef": 0.0}),
            "dril_tuned": ("dril", dril), "dril_tuned_no_bc": ("dril", {**dril, "bc_coef": 0.0}),
            "slil_defaults": ("slil", {}), "slil_defaults_no_bc": ("slil", {"bc_coef": 0.0}),
            "kde_tuned": ("kde", kde), "kde_tuned_no_bc": ("kde", {**kde, "bc_coef": 0.0}),
            "slil_tuned_bc_after": ("slil", {**slil, "bc_in_ppo_update": False})}


def grid() -> List[Cell]:
    named = variants()
    return [Cell.make(NAME, TASK, method, N_DEMONSTRATIONS, SEED, TIMESTEPS, overrides)
            for method, overrides in named.values()] + \
        [Cell.make(NAME, TASK, named[name][0], N_DEMONSTRATIONS, SEED, LONG, named[name][1])
         for name in LONG_VARIANTS]


def variant_of(method: str, overrides: Dict[str, Any], timesteps: int = TIMESTEPS) -> str:
    """The variant's name; a cell of :data:`LONG` env steps has its budget after it (``slil_tuned_500k``: no
    comma, so that ``--only variant=`` can name it)."""
    for name, (m, o) in variants().items():
        if (m, o) == (method, overrides):
            return name if int(timesteps) == TIMESTEPS else f"{name}_{int(timesteps) // 1000}k"
    return f"{method} {overrides}"


def _variant(cell: Cell) -> str:
    return variant_of(cell.method, dict(cell.overrides), cell.timesteps)


def run(cell: Cell, workdir: Path) -> List[Dict]:
    """The cell's learning curve, each row with the PPO update statistics logged since the previous row."""
    from runner.tb_logs import ppo_update_series, window_means
    from runner.train import train_learner_cell

    rows = sorted(train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL), key=lambda r: int(r["env_steps"]))
    windows = window_means(ppo_update_series(Path(workdir) / "tb"), [int(r["env_steps"]) for r in rows])
    for row, window in zip(rows, windows, strict=True):
        row.update({column: window.get(column, "") for column in UPDATE_COLUMNS})
    return rows


def _number(row: Dict[str, str], column: str, digits: int) -> str:
    return f"{float(row[column]):.{digits}f}" if row.get(column, "") != "" else "—"


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    from runner.reporting import variant_groups, write_section

    def name_of(row) -> str:
        return variant_of(row["method"], json.loads(row.get("overrides") or "{}"), int(row["timesteps"]))

    lines = [f"{TASK}, {N_DEMONSTRATIONS} demonstrations, seed {SEED}, {TIMESTEPS:,} env steps "
             f"(`_{LONG // 1000}k`: {LONG:,}, the tuned comparison's budget). Each learner beside itself with "
             "`bc_coef = 0`. "
             "Scaled return at each evaluation (every "
             f"{EVAL_EVERY:,} env steps, {N_EVAL} unseen-seed episodes, true reward); PPO's update statistics "
             "over each evaluation's window (mean over its `train()` calls, from the cell's TensorBoard log): "
             "the clip fraction (samples with |ratio − 1| > clip range), the approximate KL of the last epoch, "
             "the policy's std and the critic's explained variance.", "",
             "| variant | package | env steps | scaled return | clip range | clip fraction | approx. KL | "
             "policy std | explained variance | updates |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    order = [*variants(), *(f"{name}_{LONG // 1000}k" for name in LONG_VARIANTS)]
    for name, package, curve, _ in variant_groups(rows, name_of, order, 1):
        for row in curve:
            lines.append(f"| {name} | `{package}` | {int(row['env_steps']):,} | "
                         f"{_number(row, 'scaled_return', 2)} | {_number(row, 'clip_range', 2)} | "
                         f"{_number(row, 'clip_fraction', 2)} | "
                         f"{_number(row, 'approx_kl', 3)} | {_number(row, 'std', 3)} | "
                         f"{_number(row, 'explained_variance', 2)} | {row.get('updates') or '—'} |")
    lines += ["", f"Raw rows: `benchmarks/results/{NAME}.csv`."]
    write_section(NAME, "Does the BC term push PPO's samples outside the clip range? (issue 30)", lines,
                  path=results_dir / "RESULTS.md")


EXPERIMENTS = [Experiment(NAME, grid, run, report, seconds_per_step=5e-3, variant=_variant,
                          description="each BC-term learner beside itself without the BC term: PPO's clip "
                                      "fraction and policy std")]
