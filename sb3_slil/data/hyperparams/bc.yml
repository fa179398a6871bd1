# bc hyperparameters in RL-Zoo's format: named entries only (e.g. Walker2d-v4-tuned), written by
# `python benchmarks/tune.py write --method bc`;
# make_learner("bc", env, **entry_hyperparams("bc", NAME)) builds one (sb3_slil.common.zoo_config).
# RL-Zoo cannot train BC (no SB3 algorithm).

# >>> Walker2d-v4-tuned: written by `python benchmarks/tune.py write` (--force); rewrite it the same way, not by hand
# Tuned 2026-12-20: the best of 20 complete and 0 pruned trials of study bc-Walker2d-v4-n4
# (sqlite:///benchmarks/results/studies/bc-Walker2d-v4-n4.db), each one BC fit on 4 demonstrations of Walker2d-v4.
# Trial 0: scaled return 0.476 on 10 deterministic episodes with the true reward,
# env seeds 1500000-1500009, which no training used.
Walker2d-v4-tuned:
  batch_size: 64
  learning_rate: 0.0027058511464611444
  n_epochs: 200
  policy_kwargs: 'dict(net_arch={''pi'': [256, 256], ''vf'': [256, 256]}, activation_fn=nn.ReLU, log_std_init=-2.160342010631455)'
# <<< Walker2d-v4-tuned
