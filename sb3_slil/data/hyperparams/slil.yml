# SLIL hyperparameters in RL-Zoo's format: python -m rl_zoo3.train --algo slil --env Walker2d-v4
#
# Every entry trains from the package's bundled demonstrations and pretrained flow of that env (SLIL's
# `demonstrations` and `flow` default to the env id; name a file or another id to change them).
# Observations are normalized for the policy only; the density reward is already calibrated (reward: soft is
# 0 at its floor and about 1 on the expert's states), so VecNormalize leaves rewards alone. `reward` also takes
# calibrated or raw (the paper's literal log-density). lambda_gate: 2 is the paper's stable choice (§5.4).

default: &slil-defaults
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_envs: 1
  n_timesteps: !!float 1e6
  n_steps: 512
  batch_size: 64
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  lambda_gate: 2
  bc_coef: 1.0
  bc_batch_size: 256
  reward: soft

CartPole-v1:
  <<: *slil-defaults
  normalize: false
  n_envs: 8
  n_timesteps: !!float 1e5
  n_steps: 32
  batch_size: 256
  n_epochs: 20
  gamma: 0.98
  gae_lambda: 0.8

sb3_slil/Reacher1-v0: &slil-reacher
  <<: *slil-defaults
  n_envs: 4
  n_timesteps: !!float 2e5
  n_steps: 128

sb3_slil/Reacher2-v0:
  <<: *slil-reacher

sb3_slil/Reacher4-v0:
  <<: *slil-reacher

Hopper-v4:
  <<: *slil-defaults

Walker2d-v4:
  <<: *slil-defaults

HalfCheetah-v4:
  <<: *slil-defaults

sb3_slil/HalfCheetah2-v0:
  <<: *slil-defaults

Ant-v4:
  <<: *slil-defaults

Humanoid-v4:
  <<: *slil-defaults
  n_timesteps: !!float 2e6

# >>> Walker2d-v4-best-tuned: written by `python benchmarks/tune.py write` (--force); rewrite it the same way, not by hand
# Tuned 2026-12-20: the best of 15 complete and 5 pruned trials of study slil-Walker2d-v4-n4
# (sqlite:///benchmarks/results/studies/slil-Walker2d-v4-n4.db), each 200,000 env steps on Walker2d-v4 with 4 demonstrations.
# Trial 22: scaled return 0.953 on 10 deterministic episodes with the true reward,
# env seeds 1522000-1522009, which no training used.
# Over the task's slil.yml entry as it was then; the Walker2d-v4 entry above is unchanged.
Walker2d-v4-best-tuned:
  batch_size: 8
  bc_batch_size: 64
  bc_coef: 1.408727559901598
  clip_range: 0.3
  ent_coef: 0.0005599849551098317
  gae_lambda: 0.8
  gamma: 0.99
  lambda_gate: 1
  learning_rate: 0.0005909070690501177
  max_grad_norm: 0.8
  n_envs: 1
  n_epochs: 10
  n_steps: 8
  n_timesteps: 1000000.0
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: 'dict(net_arch={''pi'': [64, 64], ''vf'': [64, 64]}, activation_fn=nn.Tanh, ortho_init=False, log_std_init=-0.6604417481433805)'
  reward: soft
  vf_coef: 0.055893604670454
# <<< Walker2d-v4-best-tuned

# >>> Walker2d-v4-tuned: written by `python benchmarks/tune.py write` (--force); rewrite it the same way, not by hand
# Tuned 2026-12-20: chosen from 15 complete and 5 pruned trials of study slil-Walker2d-v4-n4
# (sqlite:///benchmarks/results/studies/slil-Walker2d-v4-n4.db), each 200,000 env steps on Walker2d-v4 with 4 demonstrations.
# Trial 15: scaled return 0.897 on 10 deterministic episodes with the true reward,
# env seeds 1515000-1515009, which no training used.
# Not the best trial: trial 22 scored 0.953. Why: trial 22's lead (0.953 against 0.897) is inside one
# evaluation's noise: 10 episodes of one training seed, and trial 22's own evaluations went 0.63, 0.57, 0.47,
# 0.95 at 50k-200k. It trains on 8-step rollouts with 8-sample batches, 43.8 minutes a trial against trial 15's
# 4.3, so every SLIL cell of the stability study and the tuned comparison would cost about ten times as much.
# Choosing trial 15 can only hold SLIL back, not the baselines. Trial 22 is the entry Walker2d-v4-best-tuned.
# Over the task's slil.yml entry as it was then; the Walker2d-v4 entry above is unchanged.
Walker2d-v4-tuned:
  batch_size: 512
  bc_batch_size: 64
  bc_coef: 0.5651277460472452
  clip_range: 0.3
  ent_coef: 6.528546685490193e-05
  gae_lambda: 0.8
  gamma: 0.99
  lambda_gate: 2
  learning_rate: 0.00039575098751056236
  max_grad_norm: 2
  n_envs: 1
  n_epochs: 10
  n_steps: 512
  n_timesteps: 1000000.0
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: 'dict(net_arch={''pi'': [64, 64], ''vf'': [64, 64]}, activation_fn=nn.Tanh, ortho_init=False, log_std_init=-1.538327739106208)'
  reward: soft
  vf_coef: 0.47828775082616654
# <<< Walker2d-v4-tuned
