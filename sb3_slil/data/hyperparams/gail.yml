# gail hyperparameters in RL-Zoo's format: named entries only (e.g. Walker2d-v4-tuned), written by
# `python benchmarks/tune.py write --method gail`;
# make_learner("gail", env, **entry_hyperparams("gail", NAME)) builds one (sb3_slil.common.zoo_config).
# RL-Zoo cannot train GAIL (no SB3 algorithm).

# >>> Walker2d-v4-tuned: written by `python benchmarks/tune.py write` (--force); rewrite it the same way, not by hand
# Tuned 2026-12-20: the best of 11 complete and 9 pruned trials of study gail-Walker2d-v4-n4
# (sqlite:///benchmarks/results/studies/gail-Walker2d-v4-n4.db), each 200,000 env steps on Walker2d-v4 with 4 demonstrations.
# Trial 11: scaled return 0.218 on 10 deterministic episodes with the true reward,
# env seeds 1511000-1511009, which no training used.
# Over the task's slil.yml entry as it was then.
Walker2d-v4-tuned:
  batch_size: 8
  clip_range: 0.3
  demo_batch_size: 256
  disc_lr: 1.1729694460088284e-05
  ent_coef: 0.0025152810920862907
  gae_lambda: 0.8
  gamma: 0.995
  gen_train_timesteps: 16384
  learning_rate: 1.9087412672329856e-05
  max_grad_norm: 0.8
  n_disc_updates_per_round: 16
  n_envs: 1
  n_epochs: 20
  n_steps: 128
  n_timesteps: 1000000.0
  normalize:
    norm_obs: true
    norm_reward: false
  policy: MlpPolicy
  policy_kwargs: 'dict(net_arch={''pi'': [256, 256], ''vf'': [256, 256]}, activation_fn=nn.Tanh, ortho_init=False, log_std_init=-3.120764190732921)'
  vf_coef: 0.9180098915323979
# <<< Walker2d-v4-tuned

# >>> Walker2d-v4-grad-penalty-tuned: written by `python benchmarks/tune.py write --method gail --search grad-penalty` (--force); rewrite it the same way, not by hand
# Tuned 2026-12-25: the best of 14 complete and 6 pruned trials of study gail-Walker2d-v4-n4-grad-penalty
# (sqlite:///benchmarks/results/studies/gail-Walker2d-v4-n4-grad-penalty.db), each 200,000 env steps on Walker2d-v4 with 4 demonstrations.
# Trial 5: scaled return 0.175 on 10 deterministic episodes with the true reward,
# env seeds 1505000-1505009, which no training used.
# Over the task's slil.yml entry as it was then.
Walker2d-v4-grad-penalty-tuned:
  batch_size: 64
  clip_range: 0.4
  demo_batch_size: 512
  disc_grad_penalty: 2.8738989822791954
  disc_lr: 8.107419148333864e-05
  ent_coef: 5.564342200355753e-07
  gae_lambda: 0.8
  gamma: 0.9999
  gen_train_timesteps: 16384
  learning_rate: 2.4086053275692414e-05
  max_grad_norm: 0.3
  n_disc_updates_per_round: 1
  n_envs: 1
  n_epochs: 5
  n_steps: 2048
  n_timesteps: 1000000.0
  normalize:
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs: 'dict(net_arch={''pi'': [256, 256], ''vf'': [256, 256]}, activation_fn=nn.ReLU, ortho_init=False, log_std_init=-0.9823224759754647)'
  vf_coef: 0.7976623224195044
# <<< Walker2d-v4-grad-penalty-tuned
