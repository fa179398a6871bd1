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
