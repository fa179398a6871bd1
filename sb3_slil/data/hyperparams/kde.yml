# kde hyperparameters in RL-Zoo's format: named entries only (e.g. Walker2d-v4-tuned), written by
# `python benchmarks/tune.py write --method kde`;
# make_learner("kde", env, **entry_hyperparams("kde", NAME)) builds one (sb3_slil.common.zoo_config).
# RL-Zoo's --algo kde reads slil.yml.

# >>> Walker2d-v4-tuned: written by `python benchmarks/tune.py write` (--force); rewrite it the same way, not by hand
# Tuned 2026-12-24: the best of 17 complete and 3 pruned trials of study kde-Walker2d-v4-n4
# (sqlite:///benchmarks/results/studies/kde-Walker2d-v4-n4.db), each 200,000 env steps on Walker2d-v4 with 4 demonstrations.
# Trial 21: scaled return 1.000 on 10 deterministic episodes with the true reward,
# env seeds 1521000-1521009, which no training used.
# Over the task's slil.yml entry as it was then.
Walker2d-v4-tuned:
  batch_size: 512
  bc_batch_size: 64
  bc_coef: 9.332344282114743
  clip_range: 0.1
  ent_coef: 1.5271467802302236e-06
  gae_lambda: 1.0
  gamma: 0.999
  kde_bandwidth: 0.25
  lambda_gate: 5
  learning_rate: 0.0005591971328227306
  max_grad_norm: 0.3
  n_envs: 1
  n_epochs: 10
  n_steps: 2048
  n_timesteps: 1000000.0
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs: 'dict(net_arch={''pi'': [256, 256], ''vf'': [256, 256]}, activation_fn=nn.Tanh, ortho_init=False, log_std_init=-0.6370131504279422)'
  reward: soft
  vf_coef: 0.6764627321364289
# <<< Walker2d-v4-tuned
