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


#: the experts issue's bars: (mean return over fresh episodes, share of them that run to the time limit)
EXPERT_BARS = {"Walker2d-v4": (4500.0, 0.95), "Ant-v4": (4500.0, 0.95), "Hopper-v4": (3400.0, 0.95)}


@pytest.mark.parametrize("env_id", ["Walker2d-v4", "Ant-v4", "Hopper-v4"])
def test_bundled_expert_meets_the_experts_issue_bar(env_id):
    """A learner's scaled return 1 must mean "as good as the expert": the expert must not fall (50 fresh episodes,
    seeds from 2000, which neither the bundled statistics (1000+) nor the demonstrations (0) used)."""
    from sb3_slil.experts import load_expert
    from sb3_slil.experts.evaluation import play

    result = play(load_expert(env_id, seed=2000), env_id, 50, seed=2000)
    floor, full = EXPERT_BARS[env_id]
    assert result["mean"] >= floor and result["full_length"] >= full, result
