"""``learner_ceiling``: PPO on each task's true reward, no imitation (issue 30, "the learner's ceiling").

Every RL-only imitation method of the comparison learns with PPO on ``slil.yml``'s settings; what that PPO reaches
on the task's own reward in the same budget is the most any such method can expect from it.  Two learners:

- ``slil_yml``: the task's ``slil.yml`` entry without SLIL's own keys, as every PPO-based method gets it
  (``sb3_slil.common.zoo_config.ppo_settings``);
- ``zoo_tuned``: RL-Zoo's tuned ``ppo.yml`` entry for the task, from the installed ``rl_zoo3`` package, read by
  the project's literal-only reader (``zoo_config``: ``normalize`` and ``policy_kwargs`` strings without
  ``eval``) and with RL-Zoo's own schedule step (``lin_<x>`` -> its ``linear_schedule``).

Walker2d-v4 and Hopper-v4 × both learners × seeds 0-2 × 1M env steps, evaluated as in the comparison (its
constants: 20 episodes on env seeds no training used, true reward, deterministic policy, every 50k env steps;
the table takes each seed's last 3 evaluations).  Cells checkpoint and resume as every learner cell does
(:func:`runner.train.train_ppo_cell`).  The comparison's plot draws this table's numbers as a line per learner.

    python benchmarks/sweep.py learner_ceiling [--dry-run] [--workers 2] [--only method=zoo_tuned]
    python benchmarks/sweep.py learner_ceiling --report-only
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from runner.cells import Cell
from runner.experiments import Experiment
from runner.experiments.comparison import EVAL_EVERY, N_EVAL, TAIL, TASKS

NAME = "learner_ceiling"
#: the learners, in the order the grid runs and the report lists them (the cell's ``method``)
SETTINGS = ("slil_yml", "zoo_tuned")
SEEDS, TIMESTEPS = (0, 1, 2), 1_000_000
#: RL-Zoo's file the ``zoo_tuned`` learner comes from (``zoo_hyperparams_file``)
ZOO_ALGO = "ppo"

#: CPU seconds of a whole cell relative to ``slil_yml``'s on the same task, for --dry-run.  Measured on this
#: 2-core machine on 2026-12-19 (two other training jobs running, so CPU time, ``time.process_time``; wall time
#: was twice that under their load): ``PPO.learn(5120)`` (10 rollouts of 512 steps, one torch thread, from
#: scratch) with each learner's settings from :func:`learner_settings`, all four in one process, twice.
#: slil_yml (64x64 tanh, 10 epochs of batch 64): 0.90-0.96 ms per env step on Walker2d-v4, 0.88-1.01 on
#: Hopper-v4; zoo_tuned Walker2d-v4 (64x64 tanh: its ppo.yml entry has no policy_kwargs; 20 epochs of batch 32):
#: 1.60-2.14 ms; zoo_tuned Hopper-v4 (256x256 ReLU, 5 epochs of batch 32): 1.09-1.14 ms.  Evaluation
#: (``predict`` and an env step, measured the same way): 0.30-0.32 ms a step for both learners, at most
#: 20 x 20 x 1000 steps = 120 s a cell.  So a cell is about 0.9 ms x 1M + 120 s = 1,020 s on slil_yml,
#: 1.9 ms x 1M + 120 s = 2,020 s (2.0x) on zoo_tuned Walker2d-v4 and 1.12 ms x 1M + 120 s = 1,240 s (1.2x) on
#: zoo_tuned Hopper-v4.
COST = {("slil_yml", "Walker2d-v4"): 1.0, ("slil_yml", "Hopper-v4"): 1.0,
        ("zoo_tuned", "Walker2d-v4"): 2.0, ("zoo_tuned", "Hopper-v4"): 1.2}
#: CPU seconds per env step of a ``slil_yml`` cell, training and evaluation (the measurement above): the
#: --dry-run estimate until cells of the task and learner have finished (then their measured times are used)
SECONDS_PER_STEP = 1.02e-3


def grid() -> List[Cell]:
    # one seed of every learner and task before the next seed, so that a sweep cut short has all four curves
    return [Cell.make(NAME, task, setting, 0, seed, TIMESTEPS)
            for seed in SEEDS for setting in SETTINGS for task in TASKS]


def budget(cell: Cell) -> float:
    """A cell's work for ``--dry-run`` in ``slil_yml`` PPO env steps."""
    return cell.timesteps * COST.get((cell.method, cell.task), 1.0)


def learner_settings(setting: str, task: str) -> Tuple[str, Dict[str, Any], int, Optional[Dict[str, Any]]]:
    """(policy, PPO kwargs as the file gives them, n_envs, VecNormalize kwargs or None) of one learner on
    ``task``; ``policy_kwargs`` is a dict (its activation a ``torch.nn`` class), schedules are still the file's
    numbers or ``lin_<x>`` strings (:func:`zoo_schedules` builds them)."""
    from sb3_slil.common.zoo_config import ppo_settings, task_config, zoo_config, zoo_hyperparams_file

    if setting == "slil_yml":
        kwargs, n_envs, normalize = ppo_settings(task, {})
        return task_config(task).policy, kwargs, n_envs, normalize
    if setting == "zoo_tuned":
        config = zoo_config(zoo_hyperparams_file(ZOO_ALGO), task)
        return config.policy, dict(config.algo_kwargs), config.n_envs, config.normalize_kwargs
    raise ValueError(f"unknown learner setting {setting!r}; known: {', '.join(SETTINGS)}")


def zoo_schedules(kwargs: Dict[str, Any]) -> Dict[str, Any]:
    """``kwargs`` with RL-Zoo's schedule step applied, RL-Zoo's own code: ``learning_rate``, ``clip_range``
    (and the other schedule keys) as ``"lin_<x>"`` become its ``linear_schedule(x)``, numbers its
    ``constant_fn``; both are what ``python -m rl_zoo3.train`` hands PPO, and what the safe zip format
    describes."""
    from rl_zoo3.exp_manager import ExperimentManager

    return ExperimentManager._preprocess_schedules(dict(kwargs))


def describe(kwargs: Dict[str, Any], n_envs: int, normalize: Optional[Dict[str, Any]]) -> str:
    """A learner's settings as one JSON text for its rows (the activation by its class name)."""
    plain = dict(kwargs)
    if "policy_kwargs" in plain:
        plain["policy_kwargs"] = {k: getattr(v, "__name__", v) for k, v in plain["policy_kwargs"].items()}
    return json.dumps({**plain, "n_envs": n_envs, "normalize": normalize}, sort_keys=True)


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.train import train_ppo_cell

    policy, kwargs, n_envs, normalize = learner_settings(cell.method, cell.task)
    rows = train_ppo_cell(cell, workdir, EVAL_EVERY, N_EVAL, policy, zoo_schedules(kwargs), n_envs, normalize)
    settings = describe(kwargs, n_envs, normalize)
    return [{**row, "ppo_settings": settings} for row in rows]


def check_override(key, value) -> None:
    """The learners are the two files' entries as they stand; an override would make a third one."""
    raise ValueError(f"learner_ceiling runs slil.yml's and RL-Zoo's ppo.yml settings as the files give them; it "
                     f"takes no --set (got {key!r})")


def summary(settings_json: str) -> str:
    """A table cell naming what sets the two learners apart (SB3's defaults where the entry says nothing)."""
    settings = json.loads(settings_json or "{}")
    policy = settings.get("policy_kwargs") or {}
    # SB3's ActorCriticPolicy without net_arch / activation_fn / log_std_init: 64x64 for both heads, Tanh, 0
    net = policy.get("net_arch", {"pi": [64, 64]})
    layers = net.get("pi", net) if isinstance(net, dict) else net
    normalize = settings.get("normalize")
    reward = "normalized" if normalize is not None and normalize.get("norm_reward", True) else "raw"
    return (f"{'×'.join(str(n) for n in layers)} {policy.get('activation_fn', 'Tanh')}, "
            f"log σ₀ {policy.get('log_std_init', 0.0):g}, {settings.get('n_epochs', 10)} epochs × batch "
            f"{settings.get('batch_size', 64)}, lr {settings.get('learning_rate', 3e-4)}, clip "
            f"{settings.get('clip_range', 0.2)}, reward {reward}")


def _newest_groups(rows: List[Dict[str, str]]):
    """tail_means' groups, and the package version each (task, learner) is drawn at (its newest)."""
    from runner.reporting import newest_packages, tail_means

    rows = [r for r in rows if r.get("cell_id") and r.get("experiment", NAME) == NAME]
    return rows, tail_means(rows, TAIL, min_gap=EVAL_EVERY // 2), newest_packages(rows)


def ceiling_levels(results_dir: Path) -> Dict[str, List[Tuple[str, float]]]:
    """``{task: [(label, final scaled return), ...]}`` from ``results_dir/learner_ceiling.csv`` (each learner at
    its newest package, mean over seeds of each seed's last evaluations): the lines the comparison's plot
    draws.  A task without rows has no entry; no file, no entries."""
    import numpy as np

    from runner.reporting import read_rows

    _, groups, newest = _newest_groups(read_rows(Path(results_dir) / f"{NAME}.csv"))
    levels: Dict[str, List[Tuple[str, float]]] = {}
    for task in sorted({key[0] for key in groups}):
        for setting in SETTINGS:
            entry = next((g for (t, n, m, p), g in groups.items()
                          if (t, m) == (task, setting) and p == newest[(t, n, m)]), None)
            if entry:
                # the budget in the label: the comparison's axis may stop short of the ceiling's env steps
                steps = min(g["env_steps"] for g in entry)
                seeds = f"{len(entry)} seed{'s' if len(entry) > 1 else ''}"
                levels.setdefault(task, []).append(
                    (f"PPO on the true reward, {setting}, {steps / 1000:,.0f}k env steps ({seeds})",
                     float(np.mean([g["scaled_return"] for g in entry]))))
    return levels


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    from runner.reporting import mean_std, package_groups, plot_curves, write_section

    rows, groups, newest = _newest_groups(rows)
    settings_of = {(r["task"], r["method"], r["package"]): r.get("ppo_settings", "") for r in rows}
    lines = [f"![learner ceiling learning curves]({NAME}.png)", "",
             "PPO on the task's own reward, no imitation: the most an RL-only imitation method can expect from "
             f"that learner in {TIMESTEPS:,} env steps. Per seed the mean of its last {TAIL} evaluations "
             f"({N_EVAL} episodes each, env seeds no training used, true reward, deterministic policy, "
             "observations normalized by the training statistics); mean ± std over seeds. Scaled return: "
             "expert 1, uniform random 0 (the bundled expert statistics); return: the raw episode return.", "",
             "| task | learner | settings | package | seeds | env steps (min over seeds) | scaled return | "
             "return | episode length |", "|---|---|---|---|---|---:|---:|---:|---:|"]
    for task, _, setting, package, group, seeds, older in package_groups(groups, newest, SETTINGS):
        lines.append(f"| {task} | {setting} | {summary(settings_of.get((task, setting, package), ''))} | "
                     f"`{package}`{older} | {seeds} | {min(g['env_steps'] for g in group):,} | "
                     f"{mean_std(g['scaled_return'] for g in group)} | "
                     f"{mean_std((g.get('mean_return', float('nan')) for g in group), digits=0)} | "
                     f"{mean_std((g['mean_length'] for g in group), digits=0)} |")
    lines += ["", "`slil_yml`: the task's `hyperparams/slil.yml` entry without SLIL's own keys, the PPO every "
              "PPO-based method of the comparison trains with. `zoo_tuned`: RL-Zoo's tuned `hyperparams/ppo.yml` "
              "entry for the task (the installed `rl_zoo3`); where an entry names no network, SB3's default "
              "(64×64 tanh, log σ₀ 0) is what ran. Full settings per row: the `ppo_settings` column of "
              f"`benchmarks/results/{NAME}.csv`. The comparison's plot draws these final numbers as black lines."]
    from runner.experiments import get
    from runner.reporting import cost_lines

    lines += ["", "CPU cost of the finished cells against `--dry-run`'s estimate before any had finished:", "",
              *cost_lines(rows, get(NAME))]
    plot_curves(rows, Path(results_dir) / f"{NAME}.png", TASKS, SETTINGS,
                panel_title=lambda task, _: f"{task}: PPO on the true reward")
    write_section(NAME, "The learner's ceiling: PPO on the true reward (issue 30)", lines,
                  path=Path(results_dir) / "RESULTS.md")


EXPERIMENTS = [Experiment(NAME, grid, run, report, check_override, seconds_per_step=SECONDS_PER_STEP,
                          description="PPO on the true reward, slil.yml's and RL-Zoo's tuned settings: the "
                                      "learners' ceiling",
                          budget=budget)]
