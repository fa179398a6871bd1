"""MixtureMlpPolicy: a mixture-of-Gaussians action head through SB3's distribution interface."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from scipy.special import logsumexp
from scipy.stats import norm
from stable_baselines3 import PPO

from sb3_slil import SLIL
from sb3_slil.baselines import load_learner, make_learner
from sb3_slil.common.errors import SLILInputError
from sb3_slil.experts import load_demonstrations
from sb3_slil.slil.mixture import MixtureGaussianDistribution
from sb3_slil.slil.policies import MixtureMlpPolicy
from sb3_slil.slil.slil import _evaluate_critic_on_first

REACHER4 = "sb3_slil/Reacher4-v0"
TINY = dict(n_steps=64, batch_size=64, n_epochs=2, policy_kwargs={"net_arch": [16], "n_components": 3}, seed=0,
            device="cpu")


def _policy(n_components=3, **kwargs):
    env = gym.make(REACHER4)
    return MixtureMlpPolicy(env.observation_space, env.action_space, lambda _: 1e-3, net_arch=[16],
                            n_components=n_components, **kwargs)


def _hand_log_prob(logits, means, log_std, actions):
    """log Σ_k softmax(logits)_k Π_d N(a_d; μ_kd, σ_kd), in numpy/scipy, independent of torch.distributions."""
    log_w = logits - logsumexp(logits, axis=-1, keepdims=True)  # [B, K]
    per_component = norm.logpdf(actions[:, None, :], loc=means, scale=np.exp(log_std)).sum(-1)  # [B, K]
    return logsumexp(log_w + per_component, axis=-1)


def test_log_prob_is_the_logsumexp_of_weighted_component_densities():
    rng = np.random.default_rng(0)
    batch, k, dim = 5, 3, 2
    logits, means = rng.normal(size=(batch, k)), rng.normal(size=(batch, k, dim))
    log_std, actions = rng.normal(scale=0.5, size=(k, dim)), rng.normal(size=(batch, dim))
    dist = MixtureGaussianDistribution(dim, k).proba_distribution(
        *(torch.as_tensor(x, dtype=torch.float64) for x in (logits, means, log_std)))
    np.testing.assert_allclose(dist.log_prob(torch.as_tensor(actions)).numpy(),
                               _hand_log_prob(logits, means, log_std, actions), rtol=1e-10)
    # one component: the diagonal Gaussian's own log-density
    one = MixtureGaussianDistribution(dim, 1).proba_distribution(
        torch.zeros(1, 1), torch.zeros(1, 1, dim), torch.zeros(1, dim))
    expected = -0.5 * dim * math.log(2 * math.pi) - 0.5 * float((torch.ones(dim) ** 2).sum())
    assert float(one.log_prob(torch.ones(1, dim))) == pytest.approx(expected)
    assert dist.entropy() is None  # no closed form: PPO falls back to -log_prob


def test_the_policy_s_log_prob_is_the_mixture_s_on_every_path():
    """evaluate_actions (PPO's ratio, imitation's BC loss) and SLIL's fused critic-on-first helper both use the
    mixture's log-density of the head's outputs."""
    policy = _policy(ortho_init=False)  # larger head weights: components and weights differ across states
    obs = torch.as_tensor(np.random.default_rng(1).normal(size=(6, 8)), dtype=torch.float32)
    actions = torch.as_tensor(np.random.default_rng(2).uniform(-1, 1, size=(6, 2)), dtype=torch.float32)
    with torch.no_grad():
        latent = policy.mlp_extractor.forward_actor(policy.extract_features(obs))
        logits, means = policy.action_net(latent)
        expected = _hand_log_prob(logits.double().numpy(), means.double().numpy(), policy.log_std.double().numpy(),
                                  actions.double().numpy())
        values, log_prob, entropy = policy.evaluate_actions(obs, actions)
        _, fused, _ = _evaluate_critic_on_first(policy, obs, actions, 2)
    np.testing.assert_allclose(log_prob.numpy(), expected, rtol=1e-5)
    np.testing.assert_allclose(fused.numpy(), expected, rtol=1e-5)
    assert values.shape == (6, 1) and entropy is None


def test_samples_visit_every_far_apart_component_and_the_mode_is_the_heaviest_mean():
    torch.manual_seed(0)
    centers = torch.tensor([[5.0, 5.0], [-5.0, 5.0], [5.0, -5.0], [-5.0, -5.0]])
    n = 4000
    dist = MixtureGaussianDistribution(2, 4).proba_distribution(
        torch.zeros(n, 4), centers.expand(n, 4, 2), torch.full((4, 2), math.log(0.1)))
    samples = dist.sample()
    nearest = torch.cdist(samples, centers).argmin(1)
    assert float(torch.cdist(samples, centers).min(1).values.max()) < 1.0  # every sample sits at a mean
    shares = torch.bincount(nearest, minlength=4).float() / n
    assert torch.all((shares - 0.25).abs() < 0.04), shares  # equal weights: a quarter each
    logits = torch.tensor([[0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.0, 3.0]])
    dist.proba_distribution(logits, centers.expand(2, 4, 2), torch.zeros(4, 2))
    assert torch.equal(dist.mode(), centers[[1, 3]])
    actions, log_prob = dist.log_prob_from_params(logits, centers.expand(2, 4, 2), torch.zeros(4, 2))
    assert actions.shape == (2, 2) and log_prob.shape == (2,)


def test_predict_clips_to_the_box_and_deterministic_is_the_heaviest_component_s_mean():
    policy = _policy(mean_init_spread=3.0)  # means start beyond the [-1, 1] bounds
    obs = np.random.default_rng(0).normal(size=(32, 8)).astype(np.float32)
    actions, _ = policy.predict(obs, deterministic=False)
    assert actions.shape == (32, 2) and np.all(np.abs(actions) <= 1.0)
    with torch.no_grad():
        dist = policy.get_distribution(torch.as_tensor(obs))
        mixture = dist.distribution
        best = mixture.mixture_distribution.probs.argmax(-1)
        expected = mixture.component_distribution.base_dist.loc[torch.arange(32), best].numpy()
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], np.clip(expected, -1, 1))


def test_non_box_actions_and_bad_settings_are_refused():
    env = gym.make("CartPole-v1")
    with pytest.raises(SLILInputError, match="needs Box"):
        MixtureMlpPolicy(env.observation_space, env.action_space, lambda _: 1e-3)
    with pytest.raises(SLILInputError, match="n_components"):
        _policy(n_components=0)
    with pytest.raises(SLILInputError, match="use_sde"):
        _policy(use_sde=True)


def test_ppo_and_slil_learn_with_the_mixture_policy():
    ppo = PPO(MixtureMlpPolicy, REACHER4, **TINY).learn(256)
    assert isinstance(ppo.policy, MixtureMlpPolicy) and ppo.policy.log_std.shape == (3, 2)
    # SLIL by name, bundled demonstrations and flow, lambda_gate=1: the fused PPO + BC minibatch path
    model = SLIL("MixtureMlpPolicy", REACHER4, lambda_gate=1, **TINY).learn(256)
    assert isinstance(model.policy, MixtureMlpPolicy) and model.policy.n_components == 3
    assert np.isfinite(model.expert_nll())


def test_dril_pwil_ppo_and_gail_take_the_mixture_policy_by_name():
    for method in ("pwil_ppo", "dril", "gail"):
        extra = {"n_ensemble": 2, "ensemble_epochs": 1} if method == "dril" else {}
        learner = make_learner(method, REACHER4, policy="MixtureMlpPolicy", device="cpu", n_steps=64,
                               batch_size=64, n_epochs=1, policy_kwargs={"net_arch": [16]}, **extra).learn(64)
        assert isinstance(learner.policy, MixtureMlpPolicy) and learner.num_timesteps > 0, method


def test_safe_save_load_round_trip_predicts_the_same(tmp_path, no_unpickling):
    model = SLIL("MixtureMlpPolicy", REACHER4, lambda_gate=1, **TINY).learn(64)
    model.save(tmp_path / "slil")
    loaded = SLIL.load(tmp_path / "slil", device="cpu")  # the default, safe path: the fixture refuses pickle
    assert isinstance(loaded.policy, MixtureMlpPolicy) and loaded.policy.n_components == 3
    assert loaded.policy_kwargs == {"net_arch": [16], "n_components": 3}
    for (name, x), (other, y) in zip(model.policy.state_dict().items(), loaded.policy.state_dict().items(),
                                     strict=True):
        assert name == other and torch.equal(x, y), name
    obs = np.stack([model.observation_space.sample() for _ in range(16)])
    for deterministic in (True, False):
        torch.manual_seed(0)
        expected = model.predict(obs, deterministic=deterministic)[0]
        torch.manual_seed(0)
        assert np.array_equal(loaded.predict(obs, deterministic=deterministic)[0], expected)


def test_bc_with_the_mixture_puts_start_state_mass_on_several_directions(tmp_path):
    """Reacher4's expert heads for one of 4 unobserved targets from (nearly) one start state: BC with a mixture
    keeps more than one of those first actions at the start states, where a Gaussian would have one mode."""
    demonstrations = load_demonstrations(REACHER4)
    learner = make_learner("bc", REACHER4, policy="MixtureMlpPolicy", seed=0, device="cpu", n_epochs=10,
                           batch_size=32, learning_rate=1e-2,
                           policy_kwargs=dict(n_components=4, net_arch=[32, 32], log_std_init=-2.0)).learn()
    starts = np.array([t.obs[0] for t in demonstrations], dtype=np.float32)
    first_actions = np.array([t.acts[0] for t in demonstrations])
    with torch.no_grad():
        mixture = learner.policy.get_distribution(torch.as_tensor(starts)).distribution
        weights = mixture.mixture_distribution.probs.mean(0).numpy()
        means = mixture.component_distribution.base_dist.loc.mean(0).numpy()
    heavy = means[weights > 0.15]
    assert len(heavy) >= 2 and np.max(np.linalg.norm(heavy[:, None] - heavy[None], axis=-1)) > 0.3, \
        (weights, means)
    # sampled first actions: each lands near one of the expert's first actions; count the expert's directions
    torch.manual_seed(0)
    samples = np.concatenate([learner.predict(starts, deterministic=False)[0] for _ in range(40)])
    distance = np.linalg.norm(samples[:, None] - first_actions[None], axis=-1)
    near = distance.min(1) < 0.15
    assert near.mean() > 0.5
    directions = np.sign(first_actions[distance.argmin(1)][near])  # the quadrant of the matched expert action
    _, counts = np.unique(directions, axis=0, return_counts=True)
    assert np.sum(counts / near.sum() > 0.15) >= 2, counts
    # and the mixture comes back from BC's zip
    learner.save(tmp_path / "bc")
    loaded = load_learner("bc", tmp_path / "bc", device="cpu")
    assert isinstance(loaded.policy, MixtureMlpPolicy) and loaded.policy_name == "MixtureMlpPolicy"
    np.testing.assert_array_equal(loaded.predict(starts, deterministic=True)[0],
                                  learner.predict(starts, deterministic=True)[0])


def test_dril_takes_the_mixture_policy_with_its_components():
    """DRIL's policy is the mixture; its BC ensemble members stay Gaussian and ignore the mixture's arguments."""
    from sb3_slil.baselines import make_learner

    learner = make_learner("dril", "sb3_slil/Reacher4-v0", n_demonstrations=2, device="cpu", n_envs=1, n_steps=64,
                           batch_size=64, n_epochs=1, ensemble_epochs=1, policy="MixtureMlpPolicy",
                           policy_kwargs={"net_arch": [8], "n_components": 2}).learn(64)
    assert learner.policy.action_dist.n_components == 2
