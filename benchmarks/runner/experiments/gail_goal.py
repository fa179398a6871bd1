"""``gail_goal``: what holds GAIL below the issue's goal on Walker2d (issue 30: "GAIL reaches >= 0.7 scaled return
on Walker2d by 1M env steps ... or RESULTS shows with numbers which of the learner, the termination and the budget
holds it back (each changed alone)").

GAIL on Walker2d-v4 with 18 demonstrations, seeds 0-2, from one base with one thing changed at a time:

- ``base``: the comparison's GAIL (``slil.yml``'s PPO settings, the task with fall termination), run to 2M env
  steps, so its own curve gives the budget changed alone (500k, the comparison's budget; 1M, the goal's; 2M);
- ``zoo-learner``: the learner changed alone, to RL-Zoo's tuned ``ppo.yml`` entry for Walker2d-v4 (the
  ``learner_ceiling`` experiment's ``zoo_tuned``, the best PPO on the true reward there: 0.71 at its 1M
  evaluation, 0.66 over its last 3), 1M env steps.  Its ``normalize: true`` normalizes observations and rewards:
  here the reward is GAIL's (GAILLearner puts the policy's VecNormalize on top of imitation's reward wrapper),
  and each chunk's reopened learner gets the return statistics back from its checkpoint (``runner.train``);
- ``no-termination``: the termination changed alone: trained on ``gym.make("Walker2d-v4",
  terminate_when_unhealthy=False)`` (fixed 1000-step episodes, as ``seals/Walker2d-v0`` and ``imitation``'s
  benchmarks have), evaluated on the standard task, 1M env steps;
- ``weaker-discriminator``: the discriminator's learning rate changed alone, from GAILLearner's 1e-3 to
  :data:`WEAKER_DISC_LR` (1e-4), 1M env steps.  The three variants above found the base's discriminator too
  strong (accuracy on the generator 0.98-1.00, the reward a step collapsing toward 0) and GAIL's tuned entry's
  (1.2e-5) at chance (a survival bonus); 1e-4 lies between the two, a decade from each;
- ``gradient-penalty``: the discriminator's loss changed alone, by a gradient penalty of coefficient
  :data:`GRAD_PENALTY` (10, WGAN-GP's and DAC's; ``sb3_slil.baselines.gail_penalty``), 1M env steps.  The weaker
  discriminator saturated as the base's did (accuracy on the generator 0.99-1.00): a slower learning rate only
  delays a discriminator whose logit may grow without bound; the penalty bounds its slope instead.

The report sets beside them the cells that other experiments already run: GAIL on its own tuned entry (its
Optuna study's winner) from ``stability_budget``, which changes the learner and the discriminator's settings
together, so it is not a one-change cell; and PPO on the true reward for both learners from
``learner_ceiling``, the most any reward could give each learner by 1M (also drawn as lines in the plot).
Evaluation as in the comparison (20 episodes every 50k env steps on env seeds no training used, true reward,
deterministic policy, scaled return); a cell's number "at 1M" is its evaluation nearest 1M within 25k.  The 2M
base cells keep their latest checkpoint in the repository (``benchmarks/results/gail_goal_state/``: commit it
before a session ends).

    python benchmarks/sweep.py gail_goal --dry-run
    python benchmarks/sweep.py gail_goal --only variant=no-termination --workers 1
    python benchmarks/sweep.py gail_goal --report-only
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any, Dict, List

from runner.cells import Cell
from runner.experiments import Experiment
from runner.experiments.comparison import EVAL_EVERY, N_EVAL

NAME = "gail_goal"
TASK, N_DEMONSTRATIONS, SEEDS = "Walker2d-v4", 18, (0, 1, 2)
BASE_TIMESTEPS, TIMESTEPS = 2_000_000, 1_000_000
#: what each variant changes from the base, in the report's words
CHANGED = {"base": "nothing (slil.yml's PPO, fall termination)",
           "zoo-learner": "the learner: RL-Zoo's tuned ppo.yml entry",
           "no-termination": "the termination: trained without it (fixed 1000-step episodes)",
           "weaker-discriminator": "the discriminator's learning rate: 1e-4 (GAILLearner's 1e-3)",
           "gradient-penalty": "the discriminator's loss: a gradient penalty of 10 (GAILLearner's none)"}
#: the weaker-discriminator variant's ``disc_lr``: between the base's (1e-3, saturates) and the tuned entry's
#: (1.2e-5, at chance)
WEAKER_DISC_LR = 1e-4
#: the gradient-penalty variant's ``disc_grad_penalty``
GRAD_PENALTY = 10.0
NO_TERMINATION = {"terminate_when_unhealthy": False}
STATE_DIR = Path(__file__).resolve().parents[2] / "results" / "gail_goal_state"
#: CPU seconds per env step for --dry-run before cells have finished: GAIL on slil.yml's settings took about
#: 2.2 ms a step in imitation_protocol's estimate (its comparison cells); RL-Zoo's Walker2d entry (20 epochs of
#: batch 32) was 1.9x slil.yml's PPO on the true reward (learner_ceiling's COST); the penalty's second backward
#: pass through the discriminator a guess of 10% more
SECONDS_PER_STEP = {"base": 2.2e-3, "no-termination": 2.2e-3, "zoo-learner": 3.4e-3,
                    "weaker-discriminator": 2.2e-3, "gradient-penalty": 2.4e-3}


def zoo_learner_overrides() -> Dict[str, Any]:
    """RL-Zoo's tuned Walker2d-v4 PPO as GAIL overrides: its algorithm arguments, ``n_envs`` and ``normalize``."""
    from runner.experiments.learner_ceiling import learner_settings

    policy, kwargs, n_envs, normalize = learner_settings("zoo_tuned", TASK)
    if policy != "MlpPolicy" or "policy_kwargs" in kwargs or any(isinstance(v, str) for v in kwargs.values()):
        # the installed rl_zoo3's entry has none of these; a later one would need them written as overrides
        raise ValueError(f"RL-Zoo's ppo.yml entry for {TASK} has a policy, policy_kwargs or a schedule that "
                         f"gail_goal does not map: {policy!r}, {kwargs!r}")
    # VecNormalize's defaults for RL-Zoo's ``normalize: true``: observations and rewards (gamma follows PPO's)
    full = {"norm_obs": True, "norm_reward": True, **{k: v for k, v in (normalize or {}).items() if k != "gamma"}}
    return {**kwargs, "n_envs": n_envs, "normalize": full}


def overrides_of(variant: str) -> Dict[str, Any]:
    if variant == "base":
        return {}
    if variant == "zoo-learner":
        return zoo_learner_overrides()
    if variant == "no-termination":
        return {"env_kwargs": dict(NO_TERMINATION)}
    if variant == "weaker-discriminator":
        return {"disc_lr": WEAKER_DISC_LR}
    if variant == "gradient-penalty":
        return {"disc_grad_penalty": GRAD_PENALTY}
    raise ValueError(f"unknown gail_goal variant {variant!r}; known: {', '.join(CHANGED)}")


@functools.lru_cache(maxsize=None)
def _variant_keys() -> Dict[str, str]:
    # RL-Zoo's file is read once, not once per row
    return {json.dumps(overrides_of(name), sort_keys=True): name for name in CHANGED}


def variant_of(overrides: Dict[str, Any]) -> str:
    """The variant a cell's (or a row's) overrides are; "other" for none of today's."""
    return _variant_keys().get(json.dumps(overrides, sort_keys=True), "other")


def grid() -> List[Cell]:
    # the 2M base cells first, so that two workers run one beside the 1M cells; then seed by seed
    cells = [Cell.make(NAME, TASK, "gail", N_DEMONSTRATIONS, seed, BASE_TIMESTEPS) for seed in SEEDS]
    for seed in SEEDS:
        cells += [Cell.make(NAME, TASK, "gail", N_DEMONSTRATIONS, seed, TIMESTEPS, overrides_of(name))
                  for name in ("no-termination", "zoo-learner")]
    # added after the first three variants had run (session 35): last, seed by seed
    weaker = overrides_of("weaker-discriminator")
    cells += [Cell.make(NAME, TASK, "gail", N_DEMONSTRATIONS, seed, TIMESTEPS, weaker) for seed in SEEDS]
    penalized = overrides_of("gradient-penalty")  # session 36
    cells += [Cell.make(NAME, TASK, "gail", N_DEMONSTRATIONS, seed, TIMESTEPS, penalized) for seed in SEEDS]
    return cells


def variant(cell: Cell) -> str:
    return variant_of(dict(cell.kwargs))


def budget(cell: Cell) -> float:
    """A cell's estimated CPU seconds (``seconds_per_step`` is 1)."""
    return cell.timesteps * SECONDS_PER_STEP.get(variant(cell), SECONDS_PER_STEP["base"])


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.repository_state import train_keeping_state
    from runner.train import train_learner_cell

    if cell.timesteps > TIMESTEPS:  # outlives a session's machine beside another job
        rows = train_keeping_state(cell, workdir, EVAL_EVERY, N_EVAL, STATE_DIR)
    else:
        rows = train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL)
    return [{**row, "variant": variant(cell)} for row in rows]


def check_override(key, value) -> None:
    raise ValueError(f"gail_goal's variants are its settings; it takes no --set (got {key!r})")


# ---------------------------------------------------------------------------------------------- report
def _line(label: str, changed: str, members: List[tuple], goal_steps: int, is_gail: bool = True) -> str:
    """One table line: a group of (seed, curve) with its numbers at 500k, 1M and 2M env steps, and whether it
    meets the goal (GAIL's rows, all seeds there)."""
    import numpy as np

    from runner.experiments.stability import GAIL_GOAL, at_steps, seed_summary
    from runner.reporting import mean_std

    finals = [seed_summary(curve)["final"] for _, curve in members]
    at = {s: [v for v in (at_steps(c, s) for _, c in members) if v is not None]
          for s in (500_000, goal_steps, 2_000_000)}
    goal = (("met" if np.mean(at[goal_steps]) >= GAIL_GOAL else "not met")
            if is_gail and len(at[goal_steps]) == len(SEEDS) else "—")
    at_2m = mean_std(at[2_000_000]) if at[2_000_000] else "—"
    return (f"| {label} | {changed} | {', '.join(sorted(str(s) for s, _ in members))} | "
            f"{mean_std(at[500_000])} | {mean_std(at[goal_steps])} | {at_2m} | {mean_std(finals)} | {goal} |")


def _curves(rows: List[Dict[str, str]]) -> Dict[tuple, List[Dict[str, str]]]:
    """(cell id, package) -> that cell's rows by env steps: a cell id holds the budget and the overrides, so a
    1M cell never merges into a 2M one of the same overrides."""
    cells: Dict[tuple, List[Dict[str, str]]] = {}
    for row in rows:
        if row.get("cell_id"):
            cells.setdefault((row["cell_id"], row["package"]), []).append(row)
    return {key: sorted(group, key=lambda r: int(r["env_steps"])) for key, group in cells.items()}


def _study_winner_label(name: str) -> str:
    if name == "slil.yml":
        return "nothing (the base's setting)"
    # GAIL's entry was tuned as a whole: the discriminator's settings change with the PPO's
    return "the learner and the discriminator: GAIL's tuned entry (its Optuna study's winner)"


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    from runner.experiments import get
    from runner.experiments.learner_ceiling import ceiling_levels
    from runner.experiments.stability import BUDGET, GAIL_GOAL, GAIL_GOAL_STEPS, _read, setting_name
    from runner.reporting import cost_lines, plot_curves, write_section
    from runner.repository_state import progress_lines

    results_dir = Path(results_dir)
    rows = [r for r in rows if r.get("cell_id") and r.get("experiment", NAME) == NAME]
    lines = [f"![GAIL with one thing changed at a time]({NAME}.png)", ""] if rows else []
    lines += [f"GAIL on {TASK}, {N_DEMONSTRATIONS} demonstrations, seeds 0-2, one thing changed at a time from "
              f"the comparison's GAIL; the issue's goal: ≥ {GAIL_GOAL} scaled return by {GAIL_GOAL_STEPS:,} env "
              f"steps (mean over 3 seeds). Evaluations: {N_EVAL} episodes every {EVAL_EVERY:,} env steps on env "
              "seeds no training used, true reward on the standard task, deterministic policy; 'at N' is the "
              "evaluation nearest N env steps, 'final' each seed's mean of its last 3; mean ± std over seeds. "
              "Rows from other experiments are marked by their name.", "",
              "| cells | changed from the base | seeds | at 500k | at 1M | at 2M | final | goal |",
              "|---|---|---|---:|---:|---:|---:|---|"]
    groups: Dict[tuple, List[tuple]] = {}
    for (_, package), curve in _curves(rows).items():
        overrides = curve[0].get("overrides") or "{}"
        name = variant_of(json.loads(overrides))
        # settings of none of today's variants stay apart, each under its own overrides
        # and cells of another budget are other cells (a 1M base cell is not the 2M ones' first half)
        key = (name, int(curve[0]["timesteps"]), package, overrides if name == "other" else "")
        groups.setdefault(key, []).append((curve[0]["seed"], curve))
    order = list(CHANGED) + ["other"]
    for (name, timesteps, package, overrides), members in sorted(
            groups.items(), key=lambda kv: (order.index(kv[0][0]), kv[0][1:])):
        changed = CHANGED.get(name) or f"an older setting: `{overrides}`"
        lines.append(_line(f"{name}, {timesteps / 1e6:g}M (`{package}`)", changed, members, GAIL_GOAL_STEPS))
    winners: Dict[tuple, List[tuple]] = {}
    for (_, package), curve in _curves(_read(results_dir, BUDGET)).items():
        if curve[0]["method"] == "gail":
            name = setting_name("gail", json.loads(curve[0].get("overrides") or "{}"))
            winners.setdefault((name, package), []).append((curve[0]["seed"], curve))
    for (name, package), members in sorted(winners.items()):
        lines.append(_line(f"stability_budget, GAIL on {name} (`{package}`)", _study_winner_label(name), members,
                           GAIL_GOAL_STEPS))
    ceiling: Dict[tuple, List[tuple]] = {}
    for (_, package), curve in _curves(_read(results_dir, "learner_ceiling")).items():
        if curve[0]["task"] == TASK:
            ceiling.setdefault((curve[0]["method"], package), []).append((curve[0]["seed"], curve))
    for (method, package), members in sorted(ceiling.items()):
        lines.append(_line(f"learner_ceiling, PPO {method} (`{package}`)", "no imitation: PPO on the true reward",
                           members, GAIL_GOAL_STEPS, is_gail=False))
    if not rows:
        lines.append("| — | not run yet | | | | | | |")
    running = progress_lines(STATE_DIR)
    if running:
        lines += ["", "Cells with state in the repository (`benchmarks/results/gail_goal_state/`):", "", *running]
    labelled = [{**r, "method": variant_of(json.loads(r.get("overrides") or "{}"))} for r in rows]
    plot_curves(labelled, results_dir / f"{NAME}.png", [TASK], list(CHANGED), levels=ceiling_levels(results_dir),
                panel_title=lambda task, n: f"GAIL, {task}, {n} demonstrations: one change at a time")
    lines += ["", "CPU cost of the finished cells against `--dry-run`'s estimate before any had finished:", "",
              *cost_lines(rows, get(NAME)), "",
              f"The zoo-learner's overrides: `{json.dumps(zoo_learner_overrides(), sort_keys=True)}`."]
    write_section(NAME, "GAIL against the goal: the learner, the termination and the budget, each changed alone "
                  "(issue 30)", lines, path=results_dir / "RESULTS.md")


EXPERIMENTS = [
    Experiment(NAME, grid, run, report, check_override, seconds_per_step=1.0,
               description=f"GAIL on {TASK}: learner, termination and budget each changed alone (issue 30's goal)",
               budget=budget, variant=variant),
]
