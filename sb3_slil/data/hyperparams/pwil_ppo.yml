# PWIL with PPO in RL-Zoo's format: python -m rl_zoo3.train --algo pwil_ppo --env Walker2d-v4
#
# PWIL (Dadashi et al. 2020, "Primal Wasserstein Imitation Learning"): the reward of the greedy coupling of each
# episode to the expert's standardized state-action atoms (sb3_slil.baselines.pwil). The learner here is PPO with
# SLIL's PPO settings for each task (slil.yml without SLIL's own keys): our comparison setting, not the paper's
# off-policy learner (make_learner("pwil") gives SAC, its stand-in). Every entry trains from the package's bundled
# demonstrations of that env; the rewarders read raw states beneath VecNormalize.
# alpha, beta: the paper's; use_actions: the paper's state-action variant; subsample: 1 keeps every transition.

default: &pwil-defaults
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
  use_actions: true
  alpha: 5.0
  beta: 5.0
  subsample: 1

CartPole-v1:
  <<: *pwil-defaults
  normalize: false
  n_envs: 8
  n_timesteps: !!float 1e5
  n_steps: 32
  batch_size: 256
  n_epochs: 20
  gamma: 0.98
  gae_lambda: 0.8

sb3_slil/Reacher1-v0: &pwil-reacher
  <<: *pwil-defaults
  n_envs: 4
  n_timesteps: !!float 2e5
  n_steps: 128

sb3_slil/Reacher2-v0:
  <<: *pwil-reacher

sb3_slil/Reacher4-v0:
  <<: *pwil-reacher

Hopper-v4:
  <<: *pwil-defaults

Walker2d-v4:
  <<: *pwil-defaults

HalfCheetah-v4:
  <<: *pwil-defaults

sb3_slil/HalfCheetah2-v0:
  <<: *pwil-defaults

Ant-v4:
  <<: *pwil-defaults

Humanoid-v4:
  <<: *pwil-defaults
  n_timesteps: !!float 2e6

# >>> Walker2d-v4-tuned: written by `python benchmarks/tune.py write` (--force); rewrite it the same way, not by hand
# Tuned 2026-12-24: the best of 12 complete and 8 pruned trials of study pwil_ppo-Walker2d-v4-n4
# (sqlite:///benchmarks/results/studies/pwil_ppo-Walker2d-v4-n4.db), each 200,000 env steps on Walker2d-v4 with 4 demonstrations.
# Trial 0: scaled return 0.193 on 10 deterministic episodes with the true reward,
# env seeds 1500000-1500009, which no training used.
# Over the task's slil.yml entry as it was then; the Walker2d-v4 entry above is unchanged.
Walker2d-v4-tuned:
  batch_size: 256
  beta: 1.0
  clip_range: 0.3
  ent_coef: 0.07154617144464867
  gae_lambda: 0.99
  gamma: 0.99
  learning_rate: 9.831602878186872e-05
  max_grad_norm: 0.7
  n_envs: 1
  n_epochs: 10
  n_steps: 256
  n_timesteps: 1000000.0
  normalize:
    norm_obs: true
    norm_reward: false
  policy: MlpPolicy
  policy_kwargs: 'dict(net_arch={''pi'': [64, 64], ''vf'': [64, 64]}, activation_fn=nn.ReLU, ortho_init=False, log_std_init=-3.7045553359771453)'
  vf_coef: 0.8203787381910504
# <<< Walker2d-v4-tuned
