"""``pwil_check``: why PWIL stays far below its paper in the comparison (baselines issue: "a baseline far below
what its paper reports is investigated and explained").

In the comparison (4 demonstrations, 500k env steps, PPO learner) PWIL reaches 0.19 on Walker2d and 0.24 on
Hopper; its paper reports near-expert returns with D4PG and one demonstration.  A first look at the comparison's
Walker2d policy (by hand, not a result) showed the reward itself is not at fault: held-out expert episodes get
about 2 per step from it, the learned policy about 0.1, a random one 0.02.  PWIL's reward α·exp(−β·T/√d·c) is
near 0 wherever the agent's step cannot be coupled cheaply to unused expert atoms, and the agent must find the
region where it is large by itself.  The paper's learner is told: its replay buffer starts with 50,000 expert
transitions at reward α.  A PPO learner has no such path.  This experiment tests that reading on Walker2d-v4,
seed 0, 4 demonstrations:

- ``ppo``: the comparison's setting (PPO, β = 5) for 200k env steps;
- ``ppo_beta1``: the same with β = 1, a five times wider kernel (denser reward for an on-policy learner);
- ``sac_prefill``: SAC with the expert-prefilled replay buffer (the paper's recipe, ``pwil``'s default) for 100k;
- ``sac_no_prefill``: the same SAC without the prefill, 100k: the prefill's share.

After training, the cell's own PWIL reward (a fresh coupling per episode) scores three sets of episodes: the
cell's training demonstrations, 25 held-out expert episodes (the test split), and 3 episodes of the final policy
(deterministic, evaluation env seeds).  A reward that ranks the expert far above the policy while the policy's
true return stays low says the learner did not find what the reward points at.  Evaluation otherwise as in the
comparison.

    python benchmarks/sweep.py pwil_check [--workers 2]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

TASK, SEED, N_DEMONSTRATIONS, EVAL_EVERY, N_EVAL, TAIL, N_POLICY_EPISODES = "Walker2d-v4", 0, 4, 50_000, 20, 3, 3
#: variant name -> (method, overrides, env steps)
VARIANTS: Dict[str, Any] = {
    "ppo": ("pwil_ppo", {}, 200_000),
    "ppo_beta1": ("pwil_ppo", {"beta": 1.0}, 200_000),
    "sac_prefill": ("pwil", {}, 100_000),
    "sac_no_prefill": ("pwil", {"expert_transitions": 0}, 100_000),
}
REWARD_COLUMNS = ("pwil_reward_train_demos", "pwil_reward_heldout_expert", "pwil_reward_policy")


def grid() -> List[Cell]:
    return [Cell.make("pwil_check", TASK, method, N_DEMONSTRATIONS, SEED, timesteps, overrides)
            for method, overrides, timesteps in VARIANTS.values()]


def variant_of(method: str, overrides: Dict[str, Any], timesteps: int) -> str:
    for name, variant in VARIANTS.items():
        if variant == (method, overrides, timesteps):
            return name
    return f"{method} {overrides} {timesteps}"


def mean_step_reward(reward_wrapper, trajectories) -> float:
    """PWIL's mean reward per step over ``trajectories``, each episode coupled afresh."""
    import numpy as np

    return float(np.mean(np.concatenate([reward_wrapper.episode_rewards(t) for t in trajectories])))


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.experiments.gail_check import policy_trajectories
    from runner.seeds import evaluation_env_seeds
    from runner.train import last_checkpoint, reopen_learner, train_learner_cell
    from sb3_slil.experts import load_demonstrations

    rows = train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL)
    learner = reopen_learner(cell, last_checkpoint(workdir), cell.seed, replay_buffer=False)
    train = load_demonstrations(cell.task, n=cell.n_demonstrations)
    heldout = load_demonstrations(cell.task, split="test")
    mine = policy_trajectories(learner, cell.task, evaluation_env_seeds(cell.seed, N_POLICY_EPISODES))
    rewards = [mean_step_reward(learner.reward_wrapper, t) for t in (train, heldout, mine)]
    learner.get_env().close()
    rows[-1].update({name: round(r, 4) for name, r in zip(REWARD_COLUMNS, rewards, strict=True)})
    return rows


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import json

    from runner.reporting import variant_table_rows, write_section

    lines = [f"{TASK}, seed {SEED}, {N_DEMONSTRATIONS} demonstrations. Scaled return: mean of the last {TAIL} "
             f"evaluations (fewer where the run has fewer; {N_EVAL} unseen-seed episodes each), and each "
             f"evaluation's, every {EVAL_EVERY:,} env steps. Reward columns: the cell's own PWIL reward per "
             "step (each episode coupled afresh; maximum α = 5) on its training demonstrations, 25 held-out "
             f"expert episodes and {N_POLICY_EPISODES} episodes of its final policy.", "",
             "| variant | package | env steps | scaled return | each evaluation | episode length | "
             "reward: training demonstrations | reward: held-out expert | reward: own policy |",
             "|---|---|---:|---:|---|---:|---:|---:|---:|"]
    def name_of(r) -> str:
        return variant_of(r["method"], json.loads(r["overrides"] or "{}"), int(r["timesteps"]))

    lines += variant_table_rows(rows, name_of, VARIANTS, TAIL, EVAL_EVERY // 2, REWARD_COLUMNS)
    lines += ["", "Raw rows: `benchmarks/results/pwil_check.csv`."]
    write_section("pwil_check", "PWIL below its paper: does the learner find what the reward points at? "
                  "(baselines issue)", lines, path=results_dir / "RESULTS.md")


EXPERIMENTS = [Experiment("pwil_check", grid, run, report, seconds_per_step=8e-3,
                          description="why PWIL is low: its reward against what its learner finds")]
