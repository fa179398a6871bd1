import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from sb3_slil.common.errors import SLILInputError
from sb3_slil.flows import DCNF
from sb3_slil.wrappers import DCNFRewardWrapper, DensityReward, VecDCNFRewardWrapper


@pytest.fixture(scope="module")
def cartpole_flow(tmp_path_factory):
    env = gym.make("CartPole-v1")
    rng = np.random.default_rng(0)
    states = []
    obs, _ = env.reset(seed=0)
    for _ in range(600):
        obs, _, term, trunc, _ = env.step(int(rng.integers(2)))
        states.append(obs)
        if term or trunc:
            obs, _ = env.reset()
    flow = DCNF(4, hidden_dims=(8,), seed=0, device="cpu").fit(np.array(states), n_iterations=10, batch_size=64,
                                                               progress_bar=False)
    path = tmp_path_factory.mktemp("flow") / "cartpole.zip"
    flow.save(path)
    return flow, path


def _expected(flow, states):
    cal = flow.calibration
    r = (flow.log_prob(np.asarray(states, np.float32)) - cal["log_prob_low"]) / (
        cal["log_prob_median"] - cal["log_prob_low"])
    return np.clip(r, -1.0, 3.0)


def test_wrapper_reward_is_the_calibrated_score_and_keeps_the_true_reward(cartpole_flow):
    flow, path = cartpole_flow
    env = DCNFRewardWrapper(gym.make("CartPole-v1"), path, reward="calibrated")
    env.reset(seed=1)
    for _ in range(5):
        obs, reward, _, _, info = env.step(1)
        assert info["original_env_rew"] == 1.0
        np.testing.assert_allclose(reward, _expected(flow, obs[None])[0], rtol=1e-5)


def test_calibration_makes_typical_expert_states_positive(cartpole_flow):
    flow, _ = cartpole_flow
    reward = DensityReward(flow, "calibrated")
    samples = flow.sample(500, seed=3)
    assert np.median(reward(samples)) > 0.5
    far = np.full((3, 4), 50.0, dtype=np.float32)
    np.testing.assert_array_equal(reward(far), -1.0)  # far off: bounded below


def test_vec_wrapper_scores_all_envs_at_once_and_uses_terminal_observation(cartpole_flow, monkeypatch):
    flow, _ = cartpole_flow
    venv = VecDCNFRewardWrapper(make_vec_env("CartPole-v1", n_envs=3, seed=0), flow, reward="calibrated")
    calls = []
    original = flow.log_prob
    monkeypatch.setattr(flow, "log_prob", lambda s, **kw: calls.append(len(s)) or original(s, **kw))
    venv.reset()
    for _ in range(60):
        calls.clear()
        obs, rewards, dones, infos = venv.step(np.ones(3, dtype=int))
        assert calls == [3]  # one batched solve of all three envs per step
        assert rewards.shape == (3,) and not np.isnan(rewards).any()
        for i in range(3):
            reached = infos[i]["terminal_observation"] if dones[i] else obs[i]
            np.testing.assert_allclose(rewards[i], _expected(flow, reached[None])[0], rtol=1e-5, atol=1e-6)
            assert infos[i]["original_env_rew"] == 1.0


def test_nan_observation_names_the_env(cartpole_flow):
    flow, _ = cartpole_flow
    states = np.zeros((3, 4), dtype=np.float32)
    states[2, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite observation from env 2"):
        DensityReward(flow)(states)


def test_flow_for_another_observation_size_is_refused(cartpole_flow):
    _, path = cartpole_flow
    with pytest.raises(SLILInputError, match=r"observations have shape \(17,\), but the flow was trained on 4"):
        DCNFRewardWrapper(gym.make("HalfCheetah-v4"), path)


def test_missing_flow_path_is_one_clear_error(tmp_path):
    with pytest.raises(SLILInputError, match="no such flow file"):
        DCNFRewardWrapper(gym.make("CartPole-v1"), str(tmp_path / "missing.zip"))


def test_works_under_an_sb3_algorithm(cartpole_flow):
    from stable_baselines3 import A2C

    _, path = cartpole_flow
    env = DCNFRewardWrapper(gym.make("CartPole-v1"), path)
    A2C("MlpPolicy", env, n_steps=8, policy_kwargs={"net_arch": [8]}, seed=0).learn(64)
