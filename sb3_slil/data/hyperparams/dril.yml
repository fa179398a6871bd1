# DRIL hyperparameters in RL-Zoo's format: python -m rl_zoo3.train --algo dril --env Walker2d-v4
#
# DRIL (Brantley et al., ICLR 2020, "Disagreement-Regularized Imitation Learning") is PPO on the ensemble's clipped
# disagreement reward plus a BC step after every PPO minibatch step (sb3_slil.baselines.dril). The PPO settings are
# SLIL's for each task (slil.yml without SLIL's own keys), so the two differ in the imitation signal only. Every
# entry trains from the package's bundled demonstrations of that env. Observations are normalized for the policy
# only (the ensemble reads raw states beneath VecNormalize); the reward is already +1 / -1.
# n_ensemble, quantile, ensemble_lr, ensemble_batch_size, bc_batch_size: the paper's reference code;
# ensemble_epochs: ours (see the module docstring).

default: &dril-defaults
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
  n_ensemble: 5
  ensemble_epochs: 50
  ensemble_lr: !!float 2.5e-4
  ensemble_batch_size: 100
  quantile: 0.98
  continuous_cost: projected
  bc_coef: 1.0
  bc_batch_size: 100

CartPole-v1:
  <<: *dril-defaults
  normalize: false
  n_envs: 8
  n_timesteps: !!float 1e5
  n_steps: 32
  batch_size: 256
  n_epochs: 20
  gamma: 0.98
  gae_lambda: 0.8

sb3_slil/Reacher1-v0: &dril-reacher
  <<: *dril-defaults
  n_envs: 4
  n_timesteps: !!float 2e5
  n_steps: 128

sb3_slil/Reacher2-v0:
  <<: *dril-reacher

sb3_slil/Reacher4-v0:
  <<: *dril-reacher

Hopper-v4:
  <<: *dril-defaults

Walker2d-v4:
  <<: *dril-defaults

HalfCheetah-v4:
  <<: *dril-defaults

sb3_slil/HalfCheetah2-v0:
  <<: *dril-defaults

Ant-v4:
  <<: *dril-defaults

Humanoid-v4:
  <<: *dril-defaults
  n_timesteps: !!float 2e6

# >>> Walker2d-v4-tuned: written by `python benchmarks/tune.py write` (--force); rewrite it the same way, not by hand
# Tuned 2026-12-24: the best of 15 complete and 5 pruned trials of study dril-Walker2d-v4-n4
# (sqlite:///benchmarks/results/studies/dril-Walker2d-v4-n4.db), each 200,000 env steps on Walker2d-v4 with 4 demonstrations.
# Trial 21: scaled return 0.999 on 10 deterministic episodes with the true reward,
# env seeds 1521000-1521009, which no training used.
# Over the task's slil.yml entry as it was then; the Walker2d-v4 entry above is unchanged.
Walker2d-v4-tuned:
  batch_size: 32
  bc_coef: 2.2102961377352313
  clip_range: 0.1
  ent_coef: 1.188067837896827e-05
  gae_lambda: 0.92
  gamma: 0.9999
  learning_rate: 0.0012232219598769414
  max_grad_norm: 0.7
  n_envs: 1
  n_epochs: 10
  n_steps: 64
  n_timesteps: 1000000.0
  normalize:
    norm_obs: true
    norm_reward: false
  policy: MlpPolicy
  policy_kwargs: 'dict(net_arch={''pi'': [256, 256], ''vf'': [256, 256]}, activation_fn=nn.Tanh, ortho_init=False, log_std_init=0.06648756968099634)'
  quantile: 0.99
  vf_coef: 0.502948038630356
# <<< Walker2d-v4-tuned
