# PWIL with SAC in RL-Zoo's format: python -m rl_zoo3.train --algo pwil --env Walker2d-v4
#
# PWIL (Dadashi et al. 2020, "Primal Wasserstein Imitation Learning") on SAC, the stand-in for the paper's D4PG
# (Box actions only; sb3_slil.baselines.pwil.PWILSAC). Each task's entry is RL-Zoo 2.3.0's own sac.yml entry for
# the task's tuned key (what make_learner("pwil", ...) reads: the Reacher tasks take ReacherBulletEnv-v0's), plus
# PWIL's settings: the paper's alpha, beta and state-action atoms, every transition kept (subsample 1), and the
# replay buffer prefilled with 50,000 expert transitions at the reward's maximum, as the paper's reference code does.
# Every entry trains from the package's bundled demonstrations of that env.

default: &pwil-defaults
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e6
  learning_starts: 10000
  use_actions: true
  alpha: 5.0
  beta: 5.0
  subsample: 1
  expert_transitions: 50000

sb3_slil/Reacher1-v0: &pwil-reacher
  <<: *pwil-defaults
  n_timesteps: !!float 3e5
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.98
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  use_sde: true
  policy_kwargs: "dict(log_std_init=-3, net_arch=[400, 300])"

sb3_slil/Reacher2-v0: *pwil-reacher
sb3_slil/Reacher4-v0: *pwil-reacher
Hopper-v4: *pwil-defaults
Walker2d-v4: *pwil-defaults
HalfCheetah-v4: *pwil-defaults
sb3_slil/HalfCheetah2-v0: *pwil-defaults
Ant-v4: *pwil-defaults
Humanoid-v4:
  <<: *pwil-defaults
  n_timesteps: !!float 2e6
