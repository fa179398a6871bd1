"""``gail_check``: why GAIL stays far below SLIL in the comparison (baselines issue: "a baseline far below what
its paper reports is investigated and explained").

In the comparison (4 demonstrations, 500k env steps) GAIL's Walker2d policy falls after ~200 steps at every
evaluation, and the discriminator's own training statistics (TensorBoard, ``disc_acc``) sit at 0.99 from 125k
steps on.  The hypothesis: with 4 demonstrations (~4,000 expert transitions) the discriminator memorizes them, so
its reward tells the generator "not these exact states" everywhere else and carries no direction.  This
experiment tests it on Walker2d-v4, seed 0, 200k env steps (saturation is reached well before), by varying only
what would change memorization:

- ``n4``: the comparison's setting;
- ``n25``: the same with 25 demonstrations (about 23,000 expert transitions);
- ``n4_1update``: 4 demonstrations and one discriminator update a round instead of 8 (a weaker discriminator).

Memorization was not it (the first three rows: held-out expert transitions are accepted as often as the
training ones).  The next suspect is how often the discriminator is updated per env step: here 8 updates every
512-step PPO rollout, against ``imitation``'s tuned Walker2d setting of 16 updates every 16,384 generator steps
(32 times fewer per env step).  So:

- ``n4_imitation_rounds``: 4 demonstrations, rounds of 16,384 generator steps and 16 updates each (PPO's own
  rollouts unchanged), for the comparison's 500k env steps.

That did not help either (0.18 at 500k).  What is left is ``imitation``'s whole tuned Walker2d setting, PPO's
included, over more env steps:

- ``n4_imitation_ppo``: 4 demonstrations, ``imitation``'s ``example_gail_seals_walker_best_hp_eval`` settings
  (8 envs × 2,048 steps a round, 16 discriminator updates, PPO batch 128, 20 epochs, learning rate 1.94e-5,
  γ 0.98, λ 0.92, clip 0.4, entropy 7.6e-4, value coefficient 0.62, gradient norm 0.6, 64×64 ReLU networks),
  2M env steps (a fifth of its 10M).  Observations stay normalized by slil.yml's VecNormalize where
  ``imitation`` has a normalizing feature extractor.
- ``n4_imitation_ppo_10m``: the same for ``imitation``'s own 10M env steps (2M gave 0.15, still rising slowly):
  whether GAIL reaches the published level at all on this stack (about 2.5 CPU-hours).

After training, the final discriminator (logit > 0 means "expert") judges three sets of transitions: the cell's
own training demonstrations, 25 held-out expert episodes (the test split, env seeds no demonstration used), and 3
episodes of the final policy itself (deterministic, evaluation env seeds).  Memorization shows as training
demonstrations accepted and held-out expert transitions rejected.  Evaluation otherwise as in the comparison.

    python benchmarks/sweep.py gail_check [--workers 1]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

TASK, SEED, EVAL_EVERY, N_EVAL, TAIL, N_POLICY_EPISODES = "Walker2d-v4", 0, 50_000, 20, 3, 3
#: variant name -> (demonstrations, GAIL overrides, env steps)
VARIANTS: Dict[str, Any] = {
    "n4": (4, {}, 200_000), "n25": (25, {}, 200_000), "n4_1update": (4, {"n_disc_updates_per_round": 1}, 200_000),
    "n4_imitation_rounds": (4, {"gen_train_timesteps": 16_384, "n_disc_updates_per_round": 16}, 500_000),
    "n4_imitation_ppo": (4, {"n_envs": 8, "n_steps": 2048, "batch_size": 128, "n_epochs": 20,
                             "learning_rate": 1.94e-5, "gamma": 0.98, "gae_lambda": 0.92, "clip_range": 0.4,
                             "ent_coef": 7.6e-4, "vf_coef": 0.62, "max_grad_norm": 0.6,
                             "policy_kwargs": "dict(net_arch=[64, 64], activation_fn=nn.ReLU)",
                             "n_disc_updates_per_round": 16}, 2_000_000),
}
VARIANTS["n4_imitation_ppo_10m"] = (4, VARIANTS["n4_imitation_ppo"][1], 10_000_000)
DISC_COLUMNS = ("disc_accepts_train_demos", "disc_accepts_heldout_expert", "disc_accepts_policy")


def grid() -> List[Cell]:
    return [Cell.make("gail_check", TASK, "gail", n, SEED, timesteps, overrides)
            for n, overrides, timesteps in VARIANTS.values()]


def variant_of(n_demonstrations: int, overrides: Dict[str, Any], timesteps: int) -> str:
    for name, (n, kwargs, steps) in VARIANTS.items():
        if (n, kwargs, steps) == (n_demonstrations, overrides, timesteps):
            return name
    return f"n{n_demonstrations} {overrides}"


def accepted_share(learner, trajectories) -> float:
    """Share of the transitions of ``trajectories`` (raw states, as the discriminator sees them) that the GAIL
    learner's discriminator calls expert (logit > 0)."""
    import torch as th
    from imitation.data.rollout import flatten_trajectories
    from imitation.util import networks

    batch = flatten_trajectories(list(trajectories))
    net = learner.trainer.reward_train
    with networks.evaluating(net), th.no_grad():
        tensors = net.preprocess(batch.obs, batch.acts, batch.next_obs, batch.dones)
        logits = learner.trainer.logits_expert_is_high(*tensors)
    return float((logits > 0).float().mean())


def policy_trajectories(learner, task: str, seeds: List[int]):
    """Deterministic episodes of ``learner`` on ``seeds``, with raw states (the policy gets them normalized by
    the learner's VecNormalize, as in training and evaluation)."""
    import gymnasium as gym
    import numpy as np
    from imitation.data.types import Trajectory

    normalizer = learner.get_vec_normalize_env()
    out = []
    for seed in seeds:
        env = gym.make(task)
        obs, _ = env.reset(seed=seed)
        states, actions, done = [obs], [], False
        while not done:
            seen = normalizer.normalize_obs(obs) if normalizer is not None else obs
            action, _ = learner.predict(seen[None], deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action[0])
            states.append(obs)
            actions.append(action[0])
            done = terminated or truncated
        env.close()
        out.append(Trajectory(np.array(states), np.array(actions), None, terminal=True))
    return out


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.seeds import evaluation_env_seeds
    from runner.train import last_checkpoint, reopen_learner, train_learner_cell
    from sb3_slil.experts import load_demonstrations

    rows = train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL)
    learner = reopen_learner(cell, last_checkpoint(workdir), replay_buffer=False)
    train = load_demonstrations(cell.task, n=cell.n_demonstrations)
    heldout = load_demonstrations(cell.task, split="test")
    mine = policy_trajectories(learner, cell.task, evaluation_env_seeds(cell.seed, N_POLICY_EPISODES))
    shares = [accepted_share(learner, t) for t in (train, heldout, mine)]
    rows[-1].update({name: round(share, 4) for name, share in zip(DISC_COLUMNS, shares, strict=True)})
    return rows


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import json

    import numpy as np

    from runner.reporting import variant_groups, write_section

    lines = [f"{TASK}, seed {SEED}, GAIL as in the comparison unless the variant says. "
             f"Scaled return: mean of the last {TAIL} evaluations ({N_EVAL} unseen-seed episodes each). "
             "Discriminator columns: share of transitions the final discriminator calls expert (logit > 0).", "",
             "| variant | package | env steps | scaled return | episode length | training demonstrations "
             "accepted | held-out expert accepted | own policy accepted |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    def name_of(r) -> str:
        return variant_of(int(r["n_demonstrations"]), json.loads(r["overrides"] or "{}"), int(r["timesteps"]))

    for name, package, _, tail in variant_groups(rows, name_of, VARIANTS, TAIL, min_gap=EVAL_EVERY // 2):
        final = tail[-1]
        shares = " | ".join(f"{float(final[c]):.2f}" if final.get(c) else "—" for c in DISC_COLUMNS)
        lines.append(f"| {name} | `{package}` | {int(final['env_steps']):,} | "
                     f"{np.mean([float(r['scaled_return']) for r in tail]):.2f} | "
                     f"{np.mean([float(r['mean_length']) for r in tail]):.0f} | {shares} |")
    lines += ["", "Raw rows: `benchmarks/results/gail_check.csv`."]
    write_section("gail_check", "GAIL below SLIL: does its discriminator memorize 4 demonstrations? "
                  "(baselines issue)", lines, path=results_dir / "RESULTS.md")


EXPERIMENTS = [Experiment("gail_check", grid, run, report, seconds_per_step=3.4e-3,
                          description="why GAIL is low with 4 demonstrations: discriminator memorization")]
