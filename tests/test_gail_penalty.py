"""sb3_slil.baselines.gail_penalty: GAIL's discriminator with a gradient penalty, and GAILLearner's
``disc_grad_penalty`` (0, the default, trains imitation's GAIL itself)."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from imitation.algorithms.adversarial.gail import GAIL
from imitation.data import rollout
from imitation.rewards.reward_nets import BasicRewardNet
from imitation.util.networks import RunningNorm

from sb3_slil.baselines import load_learner, make_learner
from sb3_slil.baselines.gail_penalty import PenalizedGAIL, gradient_penalty
from sb3_slil.common.errors import SLILInputError
from sb3_slil.experts import load_demonstrations

ENV_ID = "sb3_slil/Reacher1-v0"
TINY = dict(n_envs=1, n_steps=64, batch_size=64, n_epochs=2, policy_kwargs={"net_arch": [16]}, demo_batch_size=64,
            n_disc_updates_per_round=2)


def _learner(**kwargs):
    return make_learner("gail", ENV_ID, n_demonstrations=2, seed=0, device="cpu", **TINY, **kwargs)


def test_a_linear_discriminator_s_penalty_is_its_weight_norm_s_distance_from_one():
    """With no hidden layer the logit's gradient in the normalized inputs is the weight vector everywhere, so the
    penalty is coef * (|w| - 1)^2 whatever the interpolates; the normalization's statistics stay as they were."""
    env = gym.make(ENV_ID)
    net = BasicRewardNet(env.observation_space, env.action_space, normalize_input_layer=RunningNorm, hid_sizes=())
    n = 6
    state = th.randn(2 * n, env.observation_space.shape[0])
    action = th.randn(2 * n, env.action_space.shape[0])
    net.train()
    net(state, action, state, th.zeros(2 * n))  # the loss's own forward: one update of the statistics
    count = float(net.mlp[0].count)
    expert = th.arange(2 * n) < n
    penalty = gradient_penalty(net, state, action, expert, coef=10.0)
    weight_norm = float(net.mlp.dense_final.weight.detach().norm())
    assert float(penalty) == pytest.approx(10.0 * (weight_norm - 1) ** 2, rel=1e-5)
    assert float(net.mlp[0].count) == count
    penalty.backward()  # it trains the discriminator: its gradient reaches the weights
    assert net.mlp.dense_final.weight.grad.abs().sum() > 0


def test_unequal_halves_are_refused():
    env = gym.make(ENV_ID)
    net = BasicRewardNet(env.observation_space, env.action_space, normalize_input_layer=RunningNorm)
    state, action = th.randn(5, 8), th.randn(5, 2)
    with pytest.raises(ValueError, match="as many expert rows as generator rows, got 2 and 3"):
        gradient_penalty(net, state, action, th.arange(5) < 2, coef=1.0)


def test_the_penalty_keeps_a_discriminator_from_saturating_on_separable_samples():
    """Expert pairs against the same states with random actions: 150 updates on this fixed batch let the plain
    discriminator separate them (accuracy 0.95) with a logit that changes steeply between the two; penalized at
    10 it stays near unit slope and keeps a loss well above the plain one's."""
    transitions = rollout.flatten_trajectories(load_demonstrations(ENV_ID, n=2))
    rng = np.random.default_rng(0)
    index = rng.choice(len(transitions), 64, replace=False)
    expert = {k: getattr(transitions, k)[index] for k in ("obs", "acts", "next_obs", "dones")}
    generator = {**expert, "acts": rng.uniform(-1, 1, expert["acts"].shape).astype(np.float32)}
    results = {}
    for coef in (0.0, 10.0):
        learner = _learner(disc_grad_penalty=coef)
        for _ in range(150):
            stats = learner.trainer.train_disc(expert_samples=expert, gen_samples=generator)
        state, action, _, _ = learner.reward_net.preprocess(
            np.concatenate([expert["obs"], generator["obs"]]), np.concatenate([expert["acts"], generator["acts"]]),
            np.concatenate([expert["next_obs"], generator["next_obs"]]), np.zeros(128, dtype=bool))
        slope_error = gradient_penalty(learner.reward_net, state, action, th.arange(128) < 64, coef=1.0)
        results[coef] = (stats, float(slope_error.detach()))
    (plain, plain_error), (penalized, penalized_error) = results[0.0], results[10.0]
    assert "grad_penalty" not in plain and penalized["grad_penalty"] > 0
    assert plain["disc_loss"] < 0.3 < penalized["disc_loss"]  # 0.15 and 0.65 when written
    assert penalized_error < 0.1 < 1.0 < plain_error  # 0.02 and 5.2


def test_no_penalty_trains_imitation_s_gail_itself_and_the_setting_travels_with_the_zip(tmp_path):
    assert type(_learner().trainer) is GAIL  # the default: no cell trains on our update
    learner = _learner(disc_grad_penalty=10.0)
    assert isinstance(learner.trainer, PenalizedGAIL) and learner.trainer.disc_grad_penalty == 10.0
    learner.learn(128)
    learner.save(tmp_path / "gail.zip")
    loaded = load_learner("gail", tmp_path / "gail.zip", device="cpu")
    assert loaded.disc_grad_penalty == 10.0 and isinstance(loaded.trainer, PenalizedGAIL)
    np.testing.assert_array_equal(loaded.reward_net.mlp.dense_final.weight.detach(),
                                  learner.reward_net.mlp.dense_final.weight.detach())


@pytest.mark.parametrize("coef", [-1.0, float("nan"), "10", True])
def test_a_bad_coefficient_is_refused_by_name(coef):
    with pytest.raises(SLILInputError, match=r"^disc_grad_penalty must be a finite number >= 0, got "):
        _learner(disc_grad_penalty=coef)
