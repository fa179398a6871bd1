"""``slil``: SLIL itself ("SLIL: Stabilized Likelihood-based Imitation Learning", ICLR 2022 submission on
OpenReview), built the way RL-Zoo builds it from ``slil.yml`` so that it meets the other methods on equal terms.
"""

from __future__ import annotations

from sb3_slil.baselines.common import make_env, ppo_settings
from sb3_slil.common.env_ids import env_id_of
from sb3_slil.slil import SLIL


def build(env, demonstrations=None, n_demonstrations=None, seed: int = 0, device="auto", **hyperparams) -> SLIL:
    """SLIL with the task's ``slil.yml`` entry, then ``hyperparams`` (any SLIL or PPO argument, ``n_envs`` and
    ``normalize`` too).  ``demonstrations`` (and ``flow=``) default to the env's bundled ones, as SLIL's do."""
    kwargs, n_envs, normalize = ppo_settings(env_id_of(env), hyperparams, keep_slil_keys=True)
    policy = kwargs.pop("policy", "MlpPolicy")
    return SLIL(policy, make_env(env, n_envs, normalize, seed), demonstrations=demonstrations,
                n_demonstrations=n_demonstrations, seed=seed, device=device, **kwargs)
