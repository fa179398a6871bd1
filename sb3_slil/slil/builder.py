"""SLIL ("SLIL: Stabilized Likelihood-based Imitation Learning", ICLR 2022 submission on OpenReview) built the way
RL-Zoo builds it from ``slil.yml``: what ``make_learner("slil", ...)`` calls, so that SLIL meets the baselines on
equal terms.
"""

from __future__ import annotations

from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.vec_env import make_env
from sb3_slil.common.zoo_config import ppo_settings
from sb3_slil.slil.slil import SLIL


def build(env, demonstrations=None, n_demonstrations=None, seed: int = 0, device="auto", **hyperparams) -> SLIL:
    """SLIL with the task's ``slil.yml`` entry, then ``hyperparams`` (any SLIL or PPO argument, ``n_envs`` and
    ``normalize`` too).  ``demonstrations`` (and ``flow=``) default to the env's bundled ones, as SLIL's do."""
    kwargs, n_envs, normalize = ppo_settings(env_id_of(env), hyperparams, keep_slil_keys=True)
    policy = kwargs.pop("policy", "MlpPolicy")
    return SLIL(policy, make_env(env, n_envs, normalize, seed), demonstrations=demonstrations,
                n_demonstrations=n_demonstrations, seed=seed, device=device, **kwargs)
