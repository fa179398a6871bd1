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
