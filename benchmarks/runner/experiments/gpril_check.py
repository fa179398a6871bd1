"""``gpril_check``: does GPRIL's predecessor term add anything to its behaviour-cloning term (baselines issue: "a
baseline far below what its paper reports is investigated and explained")?

After the two fixes of its collapses (predecessor samples held to the replay's range; the replay keeps the
actions the env received) GPRIL's Walker2d seed-0 cell trains without a skipped step and its expert-action NLL
stays near −3.3, yet it scores 0.08-0.09 at 50k-150k env steps, below our BC baseline (0.30), which fits the
same expert pairs with a validation split.  The SLIL paper reports the same ordering ("the learner policies from
GPRIL have the lowest performances in all tasks", which it puts down to learning the policy and its predecessor
models jointly from random initial parameters).  GPRIL's policy loss is β_π·BC + β_d·(predecessor term); this
experiment varies only β_d on Walker2d-v4, seed 0, 4 demonstrations, 200k env steps, evaluated every 25k:

- ``beta_d_1``: the default (the comparison's setting);
- ``beta_d_0.3``, ``beta_d_0.1``: a weaker predecessor term;
- ``beta_d_0``: no predecessor term — behaviour cloning run inside GPRIL's loop (same optimizer, batches and
  number of steps), the reference the predecessor term must beat to count for anything.

Found (package ``a97d631``, β_d = 1 the default then): 0.09 at β_d = 1, 0.48 at 0.3, 0.66 at 0.1, 0.54 at 0;
held-out expert NLL -3.1, -6.4, -5.7 and +1.3.  At weight 1 the predecessor term holds the policy broad and near
its own behaviour; without it the policy overfits the demonstrations; at 0.1 it is the best of the four on both
counts (its return's lead over 0 is within one seed's spread).  GPRIL's default became β_d = 0.1.

Seeds 1 and 2 (``--only seed=1,2``) rerun the two contenders, β_d = 0.1 and 0, to settle whether the predecessor
term adds return beyond one seed's spread; the report pairs them by seed.  Seed 0's cells ran at package
``a97d631``, whose GPRIL differs from later packages in its default β_d only (every cell here sets β_d), so the
seeds are pooled across packages.

After training, the final policy's mean negative log-likelihood of 25 held-out expert episodes' actions (the test
split) and its mean log σ over their states say whether the predecessor term moves the policy off the expert's
actions.  Evaluation otherwise as in the comparison (20 unseen-seed episodes, true reward, scaled).

    python benchmarks/sweep.py gpril_check [--workers 1]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

TASK, SEED, N_DEMONSTRATIONS, TIMESTEPS, EVAL_EVERY, N_EVAL, TAIL = "Walker2d-v4", 0, 4, 200_000, 25_000, 20, 3
#: the two best variants of seed 0, rerun on these seeds to tell them apart
CONTENDERS, MORE_SEEDS = ("beta_d_0.1", "beta_d_0"), (1, 2)
#: variant name -> GPRIL overrides
VARIANTS: Dict[str, Dict[str, Any]] = {
    "beta_d_1": {"beta_d": 1.0}, "beta_d_0.3": {"beta_d": 0.3}, "beta_d_0.1": {"beta_d": 0.1},
    "beta_d_0": {"beta_d": 0.0},
}
#: the first rows (package ``a97d631``) ran β_d = 1 as the default, with no override
LEGACY_DEFAULT = "beta_d_1"
POLICY_COLUMNS = ("heldout_expert_nll", "heldout_log_std")


def grid() -> List[Cell]:
    return [Cell.make("gpril_check", TASK, "gpril", N_DEMONSTRATIONS, seed, TIMESTEPS, VARIANTS[name])
            for seed in (SEED, *MORE_SEEDS) for name in (VARIANTS if seed == SEED else CONTENDERS)]


def variant_of(overrides: Dict[str, Any]) -> str:
    if not overrides:
        return LEGACY_DEFAULT
    for name, variant in VARIANTS.items():
        if variant == overrides:
            return name
    return f"gpril {overrides}"


def expert_fit(learner, trajectories) -> Dict[str, float]:
    """The policy's mean −log π(a | s) over the state-action pairs of ``trajectories`` and its mean log σ there
    (GPRIL's policy sees raw states: no normalization in between)."""
    import numpy as np
    import torch as th

    obs = th.as_tensor(np.concatenate([t.obs[:-1] for t in trajectories]), dtype=th.float32)
    acts = th.as_tensor(np.concatenate([t.acts for t in trajectories]), dtype=th.float32)
    with th.no_grad():
        distribution = learner.policy.get_distribution(obs).distribution
        nll = -distribution.log_prob(acts).sum(dim=-1).mean().item()
        log_std = distribution.scale.log().mean().item()
    return {"heldout_expert_nll": round(nll, 4), "heldout_log_std": round(log_std, 4)}


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.train import last_checkpoint, reopen_learner, train_learner_cell
    from sb3_slil.experts import load_demonstrations

    rows = train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL)
    learner = reopen_learner(cell, last_checkpoint(workdir), replay_buffer=False)
    rows[-1].update(expert_fit(learner, load_demonstrations(cell.task, split="test")))
    return rows


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import json

    from runner.reporting import variant_table_rows, write_section

    lines = [f"{TASK}, {N_DEMONSTRATIONS} demonstrations, {TIMESTEPS:,} env steps. Scaled return: "
             f"mean of the last {TAIL} evaluations ({N_EVAL} unseen-seed episodes each), and each evaluation's, "
             f"every {EVAL_EVERY:,} env steps. Final policy on 25 held-out expert episodes: mean −log π(a | s) "
             "of the expert's actions and mean log σ.", "",
             "| variant | package | env steps | scaled return | each evaluation | episode length | "
             "held-out expert NLL | log σ |", "|---|---|---:|---:|---|---:|---:|---:|"]
    def name_of(r) -> str:
        return f"{variant_of(json.loads(r['overrides'] or '{}'))}, seed {r['seed']}"

    order = [f"{name}, seed {seed}" for seed in (SEED, *MORE_SEEDS) for name in VARIANTS]
    lines += variant_table_rows(rows, name_of, order, TAIL, EVAL_EVERY // 2, POLICY_COLUMNS)
    lines += [""] + _contenders_by_seed(rows, name_of)
    lines += ["", "Raw rows: `benchmarks/results/gpril_check.csv`."]
    write_section("gpril_check", "GPRIL below BC: does the predecessor term add anything? (baselines issue)",
                  lines, path=results_dir / "RESULTS.md")


def _contenders_by_seed(rows: List[Dict[str, str]], name_of) -> List[str]:
    """β_d = 0.1 against 0 seed by seed (last-3 means; the newest cell where a seed ran twice), and the mean ± std
    over seeds of their difference."""
    from runner.reporting import mean_std, variant_groups

    newest: Dict[tuple, tuple] = {}  # (variant, seed) -> (date of its newest cell, that cell's last-3 mean)
    for name, _, curve, last in variant_groups(rows, name_of, [], TAIL, EVAL_EVERY // 2):
        variant, _, seed = name.partition(", seed ")
        entry = (max(r.get("date", "") for r in curve), sum(float(r["scaled_return"]) for r in last) / len(last))
        newest[variant, int(seed)] = max(entry, newest.get((variant, int(seed)), entry))
    score = {key: mean for key, (_, mean) in newest.items()}
    high, low = CONTENDERS
    seeds = sorted(seed for (variant, seed) in score if variant == high and (low, seed) in score)
    if not seeds:
        return []
    lines = [f"{high} against {low}, seed by seed (mean scaled return of the last {TAIL} evaluations):", "",
             f"| seed | {high} | {low} | difference |", "|---:|---:|---:|---:|"]
    lines += [f"| {seed} | {score[high, seed]:.2f} | {score[low, seed]:.2f} | "
              f"{score[high, seed] - score[low, seed]:+.2f} |" for seed in seeds]
    lines += [f"| mean ± std | {mean_std([score[high, s] for s in seeds])} | "
              f"{mean_std([score[low, s] for s in seeds])} | "
              f"{mean_std([score[high, s] - score[low, s] for s in seeds])} |"]
    return lines


EXPERIMENTS = [Experiment("gpril_check", grid, run, report, seconds_per_step=5e-3,
                          description="GPRIL's predecessor term against BC in the same loop (β_d ablation)")]
