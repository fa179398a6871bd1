"""``imitation_protocol``: GAIL and PWIL-PPO in ``imitation``'s benchmark protocol (issue 30: "Also run GAIL and
PWIL-PPO in imitation's benchmark protocol", and "check our GAIL against a published number").

``imitation`` benchmarks on the ``seals`` environments, whose MuJoCo tasks never end an episode early: the agent
that falls keeps stepping to the 1000-step horizon, so an imitation reward is never paid (or charged) for how
long an episode lasts.  Three named variants (``--only variant=NAME``):

- ``seals-style``: the comparison's protocol (Walker2d-v4 and Hopper-v4, 4 demonstrations, seeds 0-2, 500k env
  steps, slil.yml's PPO settings, 20 evaluation episodes every 50k env steps) with the learner *trained* on
  ``gym.make(task, terminate_when_unhealthy=False)`` (fixed 1000-step episodes, as ``seals/Walker2d-v0`` and
  ``seals/Hopper-v0`` are) and *evaluated* on the standard task (fall termination, true reward, deterministic
  policy, env seeds no training used, scaled return).  The training envs come from the runner's ``env_kwargs``
  override (:data:`runner.train.ENV_KWARGS`): the runner builds the training VecEnv with it and hands it to
  ``make_learner`` (GAIL takes the VecEnv in place of its env id) and to every reopened checkpoint; evaluation
  never sees it.
- ``standard``: the same cells with termination.  The comparison has such cells, but from package ``2cdc8b5``,
  before the Walker2d-v4 and Hopper-v4 experts were retrained and their demonstrations re-recorded, so they are
  not the same cells as the ``seals-style`` ones; this variant reruns them on the current package.  The report
  shows the comparison's rows beside it (with their package).
- ``published-check``: one GAIL cell on the seals-style Walker2d-v4 at ``imitation``'s tuned seals Walker2d
  settings (:data:`IMITATION_GAIL_WALKER`), 25 demonstrations (all we bundle), seed 0, 10M env steps, beside
  ``imitation``'s published result (:data:`PUBLISHED`).

Every cell also gets, after training, one evaluation on the no-termination task the way ``imitation`` reports its
benchmark (:data:`NO_TERMINATION_EPISODES` episodes, stochastic policy, env seeds no training used): the
``noterm_*`` columns of its last row.

Where the published-check settings come from
---------------------------------------------
The HumanCompatibleAI/imitation repository's ``benchmarking/example_gail_seals_walker_best_hp_eval.json`` (its
tuned GAIL settings for ``seals/Walker2d-v0``) and the log of the published runs made with it,
``benchmarking/results/logs_example_gail_seals_walker_bhp.csv`` (5 seeds, 100-104: per-seed returns 2720.9,
2600.9, 2539.6, 2712.1, 2643.0 over 50 episodes each, mean 2643; expert 2673.0 ± 639.4 over its 104
demonstrations; 10M env steps).  Only numbers are taken, no code.  Each setting and what it becomes here:

- ``rl.batch_size`` 16384 with ``common.num_vec`` 1 (the log's value; imitation sets PPO's ``n_steps`` to
  batch_size / num_vec) -> ``n_envs=1, n_steps=16384``.  The JSON alone, under imitation's current default of 8
  envs, would give 8 × 2,048 (what ``gail_check``'s ``n4_imitation_ppo`` ran): the same 16,384-step round.
- ``rl.rl_kwargs``: ``batch_size`` 128, ``n_epochs`` 20, ``learning_rate`` 1.943992487657563e-5, ``gamma`` 0.98,
  ``gae_lambda`` 0.92, ``clip_range`` 0.4, ``ent_coef`` 7.566389899529574e-4, ``vf_coef`` 0.6167177795726859,
  ``max_grad_norm`` 0.6 -> PPO's arguments of the same names, over slil.yml's (every key slil.yml sets is
  overridden, so the check does not move when slil.yml does).
- ``policy.policy_kwargs``: ``net_arch`` pi 64×64, vf 64×64, ``activation_fn`` ReLU -> ``policy_kwargs``
  ``dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.ReLU)`` (SB3 2.x reads imitation's older
  ``[dict(pi=..., vf=...)]`` form as this dict).
- ``policy.policy_kwargs.features_extractor_class`` ``NormalizeFeaturesExtractor`` with ``RunningNorm``
  (running mean and variance of the observations, inside the policy) -> approximately: slil.yml's VecNormalize
  with ``norm_obs=True, norm_reward=False``, also a running mean and variance of observations, which the policy
  sees (set explicitly).  It differs in that VecNormalize clips normalized observations at ±10 and updates on
  every env step, RunningNorm on PPO's training minibatches.  A features-extractor class cannot be a cell
  override (overrides are JSON data, and our ``policy_kwargs`` reader accepts only ``torch.nn`` names).
- ``algorithm_kwargs``: ``demo_batch_size`` 512, ``n_disc_updates_per_round`` 16,
  ``gen_replay_buffer_capacity`` 16384 -> GAILLearner's arguments of the same names.  ``gen_train_timesteps``
  is left at its default, one PPO rollout (16,384 steps), which is imitation's default too.
- ``reward.net_cls`` ``BasicRewardNet`` with ``net_kwargs.normalize_input_layer`` ``RunningNorm`` -> what
  GAILLearner always builds (imitation's default 32×32 hidden layers, state and action inputs).
- ``reward.normalize_output_layer`` ``RunningNorm`` -> nothing, and nothing is lost: imitation's GAIL feeds the
  generator ``RewardNetFromDiscriminatorLogit(reward_net)``, whose ``forward`` calls the wrapped net's
  ``forward``, while ``NormalizedRewardNet`` normalizes only in ``predict_processed``, so that layer never
  touches GAIL's training reward (read in imitation 1.0.0's ``algorithms/adversarial/gail.py`` and
  ``rewards/reward_nets.py``, as installed here).
- discriminator optimizer: not set in the JSON, so imitation's default Adam at learning rate 1e-3 ->
  ``disc_lr=1e-3`` (GAILLearner's default, set explicitly).
- ``total_timesteps`` 10,000,000 -> the cell's budget.
- ``policy_evaluation.n_episodes_eval`` 50 with imitation's ``rollout.generate_trajectories`` (stochastic policy
  by default) on ``seals/Walker2d-v0`` -> the ``noterm_*`` columns (:data:`NO_TERMINATION_EPISODES`, stochastic).

What cannot be mapped, and why:

- ``seals/Walker2d-v0`` also puts the walker's x position into the observation (18 numbers; seals'
  ``mujoco.py`` builds it with ``exclude_current_positions_from_observation=False``).  Our demonstrations, expert
  and evaluation are Walker2d-v4's 17-number observation, so the seals-style task keeps it; only the fall
  termination goes.  seals is built on gym's ``walker2d_v3`` (mujoco-py), ours on gymnasium's v4 (the ``mujoco``
  bindings): the same model and reward.
- The expert and the demonstrations: theirs a PPO expert (2673 on seals/Walker2d-v0) and all 104 of its
  recorded episodes (``n_expert_demos`` null); ours the bundled TRPO expert (5033 ± 26 on Walker2d-v4) and its 25
  demonstrations.  Raw returns are therefore compared to each side's own expert as well (their GAIL reached
  0.99 of their expert's return).
- Seeds: theirs 100-104 of their sacred runs, ours one cell, seed 0 (about 2.6 CPU-hours a seed here).

Resuming the 10M cell
---------------------
Every cell checkpoints every evaluation in its cache folder (``$SB3_SLIL_CACHE/sweeps/imitation_protocol/<cell
id>-<package>``) and a rerun resumes there.  That folder is lost with the machine, and the published check runs
longer than a session may last, so a cell longer than :data:`REPOSITORY_STATE_FROM` env steps also copies its
latest checkpoint (learner zip, VecNormalize statistics, curve: under 0.2 MB) into the repository, under
``benchmarks/results/imitation_protocol_state/<cell id>-<package>/`` (:data:`STATE_DIR`), after every
evaluation, and a rerun on a fresh machine starts from there when its cache has nothing further along
(:mod:`runner.repository_state`).  **Commit
that folder before a session ends** (``git add benchmarks/results/imitation_protocol_state`` and commit it with
a message naming the env steps reached), or the next session starts the cell afresh.  The state is keyed by the
package version: after a change to ``sb3_slil/`` the cell starts afresh, as every runner cell does.

Cost (``--dry-run``; CPU seconds, one core, this 2-core machine under other jobs): GAIL 500k cells measured at
865-1,412 s in the comparison (mean 1,100 s: 2.2 ms an env step), PWIL-PPO at 598-3,249 s (mean 1,140 s:
2.3 ms); the published check at 0.91 ms an env step (gail_check's 2M-step run of the same PPO and round
settings: 1,828 s), so about 9,300 s (2.6 h) for 10M steps with its evaluations; the no-termination evaluation
adds about 20 s a cell.  Once cells of a task and method finish, their measured times replace these.

    python benchmarks/sweep.py imitation_protocol --dry-run
    python benchmarks/sweep.py imitation_protocol --only variant=published-check --workers 1
    python benchmarks/sweep.py imitation_protocol --only variant=seals-style,standard --workers 2
    python benchmarks/sweep.py imitation_protocol --report-only
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Optional

from runner.cells import Cell
from runner.experiments import Experiment
from runner.experiments.comparison import EVAL_EVERY, N_DEMONSTRATIONS, N_EVAL, SEEDS, TAIL, TASKS, TIMESTEPS

NAME = "imitation_protocol"
METHODS = ("gail", "pwil_ppo")
#: gym.make keyword arguments of the seals-style training envs: no fall termination, so every episode runs to
#: the 1000-step time limit (the runner's ``env_kwargs`` override; evaluation keeps ``gym.make(task)``)
SEALS_ENV_KWARGS = {"terminate_when_unhealthy": False}
#: the named variants, in the order the report lists them
VARIANTS = ("standard", "seals-style", "published-check")

#: ``imitation``'s tuned GAIL settings for seals/Walker2d-v0 as GAILLearner's arguments (see the module docstring
#: for each one's source and mapping); JSON data, so they are the published-check cell's overrides
IMITATION_GAIL_WALKER: Dict[str, Any] = {
    "n_envs": 1, "n_steps": 16_384, "batch_size": 128, "n_epochs": 20,
    "learning_rate": 1.943992487657563e-5, "gamma": 0.98, "gae_lambda": 0.92, "clip_range": 0.4,
    "ent_coef": 0.0007566389899529574, "vf_coef": 0.6167177795726859, "max_grad_norm": 0.6,
    "policy_kwargs": "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.ReLU)",
    "normalize": "{'norm_obs': True, 'norm_reward': False}",
    "demo_batch_size": 512, "n_disc_updates_per_round": 16, "gen_replay_buffer_capacity": 16_384,
    "disc_lr": 1e-3,
}
#: where IMITATION_GAIL_WALKER and PUBLISHED come from (the HumanCompatibleAI/imitation repository)
IMITATION_SOURCES = ("benchmarking/example_gail_seals_walker_best_hp_eval.json",
                     "benchmarking/results/logs_example_gail_seals_walker_bhp.csv")
CHECK_TASK, CHECK_DEMONSTRATIONS, CHECK_SEED, CHECK_TIMESTEPS = "Walker2d-v4", 25, 0, 10_000_000
#: evaluations (and repository checkpoints) of the published check: 20 points over its 10M env steps
CHECK_EVAL_EVERY = 500_000
#: imitation's published GAIL on seals/Walker2d-v0 (benchmarking/results/logs_example_gail_seals_walker_bhp.csv):
#: mean over 5 seeds of each seed's mean return over 50 stochastic episodes, their range, and the expert's return
PUBLISHED = {"mean": 2643.3, "low": 2539.6, "high": 2720.9, "seeds": 5, "expert": 2673.0,
             "env": "seals/Walker2d-v0", "timesteps": 10_000_000}
#: the no-termination evaluation after training, as imitation's benchmark evaluates (its n_episodes_eval)
NO_TERMINATION_EPISODES, NO_TERMINATION_DETERMINISTIC = 50, False
#: a cell longer than this keeps its latest checkpoint in the repository too (the published check)
REPOSITORY_STATE_FROM = 2_000_000
STATE_DIR = Path(__file__).resolve().parents[2] / "results" / f"{NAME}_state"
#: measured CPU seconds per env step (module docstring), for --dry-run before any cell here has finished
SECONDS_PER_STEP = {"gail": 2.2e-3, "pwil_ppo": 2.3e-3, "published-check": 0.91e-3}


def seals_cell(task: str, method: str, seed: int, overrides: Optional[Dict[str, Any]] = None) -> Cell:
    return Cell.make(NAME, task, method, N_DEMONSTRATIONS, seed, TIMESTEPS,
                     {"env_kwargs": dict(SEALS_ENV_KWARGS), **(overrides or {})})


def check_cell() -> Cell:
    """The published-number check: GAIL at imitation's tuned seals Walker2d settings on the seals-style task."""
    return Cell.make(NAME, CHECK_TASK, "gail", CHECK_DEMONSTRATIONS, CHECK_SEED, CHECK_TIMESTEPS,
                     {"env_kwargs": dict(SEALS_ENV_KWARGS), **IMITATION_GAIL_WALKER})


def grid() -> List[Cell]:
    # the long check first, so that a sweep with two workers runs it beside the others; then per seed both
    # protocols of every method and task, so that a sweep cut short still has pairs to compare
    cells = [check_cell()]
    for seed in SEEDS:
        for variant in ("seals-style", "standard"):
            for method in METHODS:
                for task in TASKS:
                    cells.append(seals_cell(task, method, seed) if variant == "seals-style"
                                 else Cell.make(NAME, task, method, N_DEMONSTRATIONS, seed, TIMESTEPS))
    return cells


def variant_of(overrides: Dict[str, Any]) -> str:
    """The variant a cell (or a row, by its overrides) belongs to."""
    overrides = dict(overrides)
    seals = overrides.pop("env_kwargs", None) == SEALS_ENV_KWARGS
    if seals and overrides == IMITATION_GAIL_WALKER:
        return "published-check"
    if seals:
        return "seals-style" + ("" if not overrides else " " + json.dumps(overrides, sort_keys=True))
    return "standard" + ("" if not overrides else " " + json.dumps(overrides, sort_keys=True))


def variant(cell: Cell) -> str:
    return variant_of(cell.kwargs)


def budget(cell: Cell) -> float:
    """A cell's estimated CPU seconds (``seconds_per_step`` is 1: the unit is a second)."""
    key = "published-check" if variant(cell) == "published-check" else cell.method
    return cell.timesteps * SECONDS_PER_STEP.get(key, SECONDS_PER_STEP["gail"]) + 20.0


def evaluate_no_termination(learner, task: str, n_episodes: int, seed: int,
                            deterministic: bool = NO_TERMINATION_DETERMINISTIC) -> Dict[str, float]:
    """Return and length of ``n_episodes`` episodes on ``gym.make(task, **SEALS_ENV_KWARGS)`` (episode ``e`` from
    ``reset(seed=seed + e)``), the true reward summed over the whole 1000 steps, observations normalized by the
    learner's frozen VecNormalize statistics; a stochastic policy by default, as imitation's benchmark evaluates
    (its actions drawn from torch's generator, seeded here from ``seed``)."""
    import gymnasium as gym
    import numpy as np
    from stable_baselines3.common.utils import set_random_seed

    normalizer = learner.get_vec_normalize_env()
    was_training = getattr(normalizer, "training", None)
    if normalizer is not None:
        normalizer.training = False
    set_random_seed(seed)
    env = gym.make(task, **SEALS_ENV_KWARGS)
    returns, lengths = [], []
    try:
        for episode in range(n_episodes):
            obs, _ = env.reset(seed=seed + episode)
            total, length, done = 0.0, 0, False
            while not done:
                model_obs = obs[None] if normalizer is None else normalizer.normalize_obs(obs[None])
                action, _ = learner.predict(model_obs, deterministic=deterministic)
                obs, reward, terminated, truncated, _ = env.step(action[0])
                total, length, done = total + float(reward), length + 1, terminated or truncated
            returns.append(total)
            lengths.append(length)
    finally:
        env.close()
        if normalizer is not None:
            normalizer.training = was_training
    return {"noterm_mean_return": round(float(np.mean(returns)), 6),
            "noterm_std_return": round(float(np.std(returns)), 6),
            "noterm_mean_length": float(np.mean(lengths)), "noterm_episodes": n_episodes,
            "noterm_deterministic": bool(deterministic)}


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.repository_state import train_keeping_state
    from runner.seeds import evaluation_env_seeds
    from runner.train import last_checkpoint, reopen_learner, train_learner_cell

    workdir = Path(workdir)
    name = variant(cell)
    eval_every = CHECK_EVAL_EVERY if name == "published-check" else EVAL_EVERY
    if cell.timesteps > REPOSITORY_STATE_FROM:
        rows = train_keeping_state(cell, workdir, eval_every, N_EVAL, STATE_DIR)
    else:
        rows = train_learner_cell(cell, workdir, eval_every, N_EVAL)
    learner = reopen_learner(cell, last_checkpoint(workdir), replay_buffer=False)
    try:
        seals = evaluate_no_termination(learner, cell.task, NO_TERMINATION_EPISODES,
                                        evaluation_env_seeds(cell.seed, NO_TERMINATION_EPISODES)[0])
    finally:
        env = learner.get_env() if hasattr(learner, "get_env") else getattr(learner, "env", None)
        if env is not None:
            env.close()
    rows = [{**row, "variant": name} for row in rows]
    rows[-1].update(seals)
    return rows


def check_override(key, value) -> None:
    """Overrides are a method's hyperparameters (each method checks its own when its cell is built), and
    ``env_kwargs`` (gym.make's keyword arguments for the training envs); runner-level fields are refused."""
    if key in ("seed", "device", "env", "demonstrations", "n_demonstrations"):
        raise ValueError(f"{key!r} is set by the cell itself, not by --set")
    if key == "env_kwargs" and not isinstance(value, dict):
        raise ValueError(f"env_kwargs must be a JSON object of gym.make's keyword arguments, got {value!r}")


# ------------------------------------------------------------------------------------------------- report
def _row_variant(row: Dict[str, str]) -> str:
    return variant_of(json.loads(row.get("overrides") or "{}"))


def comparison_rows(results_dir: Path) -> List[Dict[str, str]]:
    """The comparison's cells of these methods in this protocol (4 demonstrations, 500k env steps, no override):
    the standard task's rows from before this experiment."""
    from runner.reporting import read_rows

    return [r for r in read_rows(Path(results_dir) / "comparison.csv")
            if r.get("cell_id") and r["method"] in METHODS and r["n_demonstrations"] == str(N_DEMONSTRATIONS)
            and r["timesteps"] == str(TIMESTEPS) and (r.get("overrides") or "{}") == "{}"]


def _protocol_table(rows: List[Dict[str, str]], compared: List[Dict[str, str]]) -> List[str]:
    """One table a task: each method's standard-task cells (the comparison's, then this experiment's) and its
    seals-style ones, each package version on its own line (the newest first)."""
    import numpy as np

    from runner.reporting import mean_std, newest_packages, tail_means

    sources = [("standard (comparison)", "standard task", compared),
               ("standard", "standard task", [r for r in rows if _row_variant(r) == "standard"]),
               ("seals-style", "no fall termination", [r for r in rows if _row_variant(r) == "seals-style"])]
    lines = []
    for task in TASKS:
        lines += [f"**{task}**", "",
                  "| method | cells | trained on | package | seeds | env steps (min) | scaled return | return | "
                  "episode length | no-termination return (stochastic) |",
                  "|---|---|---|---|---|---:|---:|---:|---:|---:|"]
        for method in METHODS:
            for label, trained_on, source in sources:
                source = [r for r in source if r["task"] == task and r["method"] == method]
                if not source:
                    lines.append(f"| {method} | {label} | {trained_on} | — | — | — | not run | — | — | — |")
                    continue
                groups, newest = tail_means(source, TAIL, min_gap=EVAL_EVERY // 2), newest_packages(source)
                for (_, n_demos, _, package), group in sorted(
                        groups.items(), key=lambda kv: (kv[0][3] != newest[kv[0][:3]], kv[0][3])):
                    older = "" if package == newest[(task, n_demos, method)] else " (older code)"
                    seeds = ", ".join(str(g["seed"]) for g in sorted(group, key=lambda g: g["seed"]))
                    finals = [float(r["noterm_mean_return"]) for r in source
                              if r["package"] == package and r.get("noterm_mean_return") not in (None, "")]
                    lines.append(
                        f"| {method} | {label} | {trained_on} | `{package}`{older} | {seeds} | "
                        f"{min(g['env_steps'] for g in group):,} | "
                        f"{mean_std(g['scaled_return'] for g in group)} | "
                        f"{mean_std((g.get('mean_return', np.nan) for g in group), digits=0)} | "
                        f"{mean_std((g['mean_length'] for g in group), digits=0)} | "
                        f"{mean_std(finals, digits=0)} |")
        lines.append("")
    return lines


def _check_lines(rows: List[Dict[str, str]]) -> List[str]:
    import numpy as np

    from sb3_slil.experts.evaluation import expert_stats

    expert = float(expert_stats(CHECK_TASK)["expert"]["mean"])
    check = sorted((r for r in rows if _row_variant(r) == "published-check"), key=lambda r: int(r["env_steps"]))
    lines = ["| | env steps | return | / own expert | episode length | evaluation |",
             "|---|---:|---:|---:|---:|---|",
             f"| imitation's GAIL (published) | {PUBLISHED['timesteps']:,} | {PUBLISHED['mean']:.0f} "
             f"({PUBLISHED['low']:.0f}–{PUBLISHED['high']:.0f} over {PUBLISHED['seeds']} seeds) | "
             f"{PUBLISHED['mean'] / PUBLISHED['expert']:.2f} (expert {PUBLISHED['expert']:.0f}) | 1000 | "
             f"{PUBLISHED['env']}, no termination, 50 stochastic episodes a seed, all 104 demonstrations |"]
    if not check:
        return lines + ["| ours | — | not run yet | | | |"]
    for package in dict.fromkeys(r["package"] for r in check):
        curve = [r for r in check if r["package"] == package]
        final, tail = curve[-1], curve[-TAIL:]
        lines.append(f"| ours, standard task, last evaluation (`{package}`) | {int(final['env_steps']):,} | "
                     f"{float(final['mean_return']):.0f} | {float(final['mean_return']) / expert:.2f} (expert "
                     f"{expert:.0f}) | {float(final['mean_length']):.0f} | Walker2d-v4 with fall termination, "
                     f"{final['eval_episodes']} deterministic episodes, 25 demonstrations, seed {CHECK_SEED} |")
        lines.append(f"| ours, standard task, mean of the last {len(tail)} evaluations | "
                     f"{int(tail[0]['env_steps']):,}–{int(final['env_steps']):,} | "
                     f"{np.mean([float(r['mean_return']) for r in tail]):.0f} | "
                     f"{np.mean([float(r['mean_return']) for r in tail]) / expert:.2f} | "
                     f"{np.mean([float(r['mean_length']) for r in tail]):.0f} | as above |")
        if final.get("noterm_mean_return") not in (None, ""):
            lines.append(f"| ours, no-termination task (imitation's way) | {int(final['env_steps']):,} | "
                         f"{float(final['noterm_mean_return']):.0f} ± {float(final['noterm_std_return']):.0f} | "
                         f"{float(final['noterm_mean_return']) / expert:.2f} | "
                         f"{float(final['noterm_mean_length']):.0f} | Walker2d-v4 without fall termination, "
                         f"{final['noterm_episodes']} stochastic episodes, final policy |")
    return lines


def _progress() -> List[str]:
    from runner.repository_state import progress_lines

    running = progress_lines(STATE_DIR)
    return ["Cells with state in the repository (`benchmarks/results/imitation_protocol_state/`):", "", *running,
            ""] if running else []


def _plot(rows: List[Dict[str, str]], compared: List[Dict[str, str]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from runner.reporting import newest_packages, seed_curves
    from sb3_slil.experts.evaluation import expert_stats

    fig, axes = plt.subplots(1, 3, figsize=(19, 4.2))
    sources = [("standard (comparison)", compared, ":"),
               ("standard", [r for r in rows if _row_variant(r) == "standard"], "--"),
               ("seals-style", [r for r in rows if _row_variant(r) == "seals-style"], "-")]
    for ax, task in zip(axes, TASKS, strict=False):
        drawn = 0
        for color, method in enumerate(METHODS):
            for label, source, style in sources:
                newest = newest_packages(source).get((task, str(N_DEMONSTRATIONS), method))
                curves = seed_curves(source, task, str(N_DEMONSTRATIONS), method, newest) if newest else {}
                steps = sorted(set.intersection(*(set(c) for c in curves.values()))) if curves else []
                if not steps:
                    continue
                values = np.array([[c[s] for s in steps] for c in curves.values()])
                seeds = f"{len(curves)} seed{'s' if len(curves) > 1 else ''}"
                ax.plot(steps, values.mean(0), color=f"C{color}", ls=style, label=f"{method}, {label} ({seeds})")
                ax.fill_between(steps, values.min(0), values.max(0), color=f"C{color}", alpha=0.1)
                drawn += 1
        ax.axhline(1.0, color="gray", lw=0.8, ls="--")
        ax.axhline(0.0, color="gray", lw=0.8, ls=":")
        ax.set_title(f"{task}, {N_DEMONSTRATIONS} demonstrations, evaluated with fall termination", fontsize=9)
        ax.set_xlabel("env steps")
        ax.set_ylabel("scaled return (expert 1, random 0)")
        if drawn:
            ax.legend(fontsize=7, loc="upper left")
        else:
            ax.text(0.5, 0.5, "no finished cells yet", ha="center", va="center", transform=ax.transAxes)
    ax = axes[2]
    check = sorted((r for r in rows if _row_variant(r) == "published-check"), key=lambda r: int(r["env_steps"]))
    if check:
        package = check[-1]["package"]
        check = [r for r in check if r["package"] == package]
        ax.plot([int(r["env_steps"]) for r in check], [float(r["mean_return"]) for r in check], color="C0",
                label=f"our GAIL, Walker2d-v4 with termination (deterministic, package {package})")
        final = check[-1]
        if final.get("noterm_mean_return") not in (None, ""):
            ax.errorbar([int(final["env_steps"])], [float(final["noterm_mean_return"])],
                        yerr=[float(final["noterm_std_return"])], fmt="o", color="C1", capsize=3,
                        label="our GAIL, no termination (stochastic, final)")
    else:
        ax.text(0.5, 0.5, "published check not run yet", ha="center", va="center", transform=ax.transAxes)
    ax.axhspan(PUBLISHED["low"], PUBLISHED["high"], color="C3", alpha=0.15)
    ax.axhline(PUBLISHED["mean"], color="C3", label=f"imitation's GAIL, {PUBLISHED['env']} (5 seeds, range)")
    ax.axhline(PUBLISHED["expert"], color="C3", ls="--", label="imitation's expert")
    ax.axhline(float(expert_stats(CHECK_TASK)["expert"]["mean"]), color="black", ls="--", lw=1,
               label="our expert (Walker2d-v4)")
    ax.set_xlim(0, CHECK_TIMESTEPS * 1.02)
    ax.set_title(f"Published check: GAIL, imitation's tuned settings, {CHECK_DEMONSTRATIONS} demonstrations, "
                 "no termination", fontsize=9)
    ax.set_xlabel("env steps")
    ax.set_ylabel("return (raw)")
    # upper left: between the curve (low in the first half) and our expert's line at the top
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    from runner.reporting import write_section

    results_dir = Path(results_dir)
    rows = [r for r in rows if r.get("cell_id") and r.get("experiment", NAME) == NAME]
    compared = comparison_rows(results_dir)
    lines = [f"![imitation protocol learning curves]({NAME}.png)", "",
             f"GAIL and PWIL-PPO, {N_DEMONSTRATIONS} demonstrations, {TIMESTEPS:,} env steps, slil.yml's PPO "
             "settings, trained on the standard task or on the seals-style one (`terminate_when_unhealthy=False`: "
             "every episode runs to the 1000-step limit, as in imitation's `seals` benchmarks), and always "
             f"evaluated on the standard task: per seed the mean of its last {TAIL} evaluations ({N_EVAL} "
             "episodes each, env seeds no training used, true reward, deterministic policy, fall termination); "
             "mean ± std over seeds. Scaled return: expert 1, uniform random 0. Last column: the final policy's "
             f"return on the no-termination task ({NO_TERMINATION_EPISODES} stochastic episodes, imitation's "
             "way), mean ± std over seeds. \"standard (comparison)\": the comparison's own cells, made before the "
             "Walker2d-v4 and Hopper-v4 experts were retrained and their demonstrations re-recorded (see their "
             "package); \"standard\": the same cells rerun here on the package of the seals-style ones.", "",
             *_protocol_table(rows, compared),
             "### Published check: our GAIL at imitation's tuned seals Walker2d settings", "",
             f"GAIL, {CHECK_DEMONSTRATIONS} demonstrations, {CHECK_TIMESTEPS:,} env steps, trained on Walker2d-v4 "
             "without fall termination at the settings of imitation's "
             f"`{IMITATION_SOURCES[0]}` (the mapping and what it leaves out: the docstring of "
             "`benchmarks/runner/experiments/imitation_protocol.py`), beside imitation's published result "
             f"(`{IMITATION_SOURCES[1]}`). Raw returns: theirs on seals/Walker2d-v0 (no termination, x position "
             "observed, their PPO expert), ours on Walker2d-v4 with termination (the runner's evaluation) and "
             "without it (imitation's way); \"/ own expert\" divides by each side's expert return.", "",
             *_check_lines(rows), "", *_progress(),
             f"Raw rows: `benchmarks/results/{NAME}.csv` (the `noterm_*` columns on each cell's last row)."]
    others = sorted({_row_variant(r) for r in rows} - set(VARIANTS))
    if others:
        lines += ["", "Cells with other overrides in the CSV, not in these tables: "
                  + "; ".join(f"`{name}`" for name in others) + "."]
    from runner.experiments import get
    from runner.reporting import cost_lines

    lines += ["", "CPU cost of the finished cells against `--dry-run`'s estimate before any had finished:", "",
              *cost_lines(rows, get(NAME))]
    _plot(rows, compared, results_dir / f"{NAME}.png")
    write_section(NAME, "imitation's benchmark protocol: training without fall termination (issue 30)", lines,
                  path=results_dir / "RESULTS.md")


EXPERIMENTS = [Experiment(NAME, grid, run, report, check_override, seconds_per_step=1.0,
                          description="GAIL and PWIL-PPO trained without fall termination (seals-style), "
                                      "evaluated on the standard task; GAIL at imitation's tuned settings, 10M "
                                      "steps, against its published number",
                          budget=budget, variant=variant)]
