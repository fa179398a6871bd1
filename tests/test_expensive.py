"""Long checks (minutes each), kept out of the default run: ``python -m pytest -m expensive``.

Each guards a measured behaviour of the density reward that a unit test cannot show, on the real task, flow and
slil.yml settings, evaluated on env seeds no training used.
"""

import pytest
import torch
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from sb3_slil import SLIL
from sb3_slil.common.zoo_config import slil_config
from sb3_slil.experts.evaluation import evaluate_learner
from sb3_slil.slil.slil import ABLATIONS

pytestmark = pytest.mark.expensive


def _train(env_id: str, method: str, timesteps: int, seed: int = 0) -> SLIL:
    torch.set_num_threads(1)
    config = slil_config(env_id)
    venv = make_vec_env(env_id, n_envs=config.n_envs, seed=seed)
    if config.normalize_kwargs is not None:
        venv = VecNormalize(venv, **config.normalize_kwargs)
    model = SLIL(config.policy, venv, seed=seed, device="cpu", **{**config.algo_kwargs, **ABLATIONS[method]})
    return model.learn(timesteps)


def test_density_reward_alone_never_teaches_walker_to_fall():
    """With the calibrated reward and the BC term off, Walker2d-v4 learned to fall within 6 steps; under the
    default reward (soft floor, termination worth the floor) it stays up (measured at 50k env steps: 234 and
    1000 steps on two seedings)."""
    model = _train("Walker2d-v4", "density_only", 50_000)
    result = evaluate_learner(model, "Walker2d-v4", 5, 10_000, model.get_vec_normalize_env())
    assert result["mean_length"] >= 100  # the uniform random policy: about 20 steps


def test_slil_reaches_the_reacher4_targets():
    """SLIL on sb3_slil/Reacher4-v0 with slil.yml's settings ends episodes at a target (measured: 100% within
    5 cm at 50k env steps)."""
    model = _train("sb3_slil/Reacher4-v0", "slil", 50_000)
    result = evaluate_learner(model, "sb3_slil/Reacher4-v0", 20, 10_000, model.get_vec_normalize_env())
    assert result["near_target"] >= 0.7 and result["scaled_return"] >= 0.9
