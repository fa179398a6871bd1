import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.env_util import make_vec_env

from sb3_slil import DCNF, SLIL
from sb3_slil.common.errors import SLILInputError
from sb3_slil.rewards import REWARD_MODES, DensityReward
from sb3_slil.wrappers import DCNFRewardWrapper, VecDCNFRewardWrapper


def _controller_states(n=600, seed=0):
    """CartPole states of a simple balancing controller: a narrow 'expert' manifold."""
    env = gym.make("CartPole-v1")
    obs, _ = env.reset(seed=seed)
    states = [obs]
    for _ in range(n):
        obs, _, term, trunc, _ = env.step(int(obs[2] + 0.5 * obs[3] > 0))
        states.append(obs)
        if term or trunc:
            obs, _ = env.reset()
    return np.array(states, dtype=np.float32)


@pytest.fixture(scope="module")
def flow():
    states = _controller_states()
    return DCNF(4, hidden_dims=(16,), seed=0, device="cpu").fit(states, n_iterations=60, batch_size=128,
                                                                progress_bar=False)


def _random_states(n=400, seed=1):
    env = gym.make("CartPole-v1")
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    states = []
    for _ in range(n):
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        states.append(obs)
        if term or trunc:
            obs, _ = env.reset()
    return np.array(states, dtype=np.float32)


def test_soft_reward_is_calibrated_on_the_manifold_and_graded_off_it(flow):
    reward = DensityReward(flow, "soft")
    low, median = flow.calibration["log_prob_low"], flow.calibration["log_prob_median"]
    u = np.array([1.0, 0.0, -0.5, -3.0, -15.0, -1e3])  # calibrated units: expert median, 5% quantile, off
    r = reward.transform(np.concatenate([low + u * (median - low), [-np.inf, np.nan]]))
    np.testing.assert_allclose(r[:2], [4 / 3, 1.0], rtol=1e-5)  # u = 1 and u = 0: (g(u) + 3) / 3
    np.testing.assert_allclose(r[2:5], (3.0 - np.log1p(-u[2:5])) / 3, rtol=1e-5)
    assert r[1] > r[2] > r[3] > r[4] > 0  # no plateau: farther off pays less, down to u = 1 - e^3 ≈ -19
    np.testing.assert_array_equal(r[5:], [0.0, 0.0, 0.0])  # u = -1000, -inf and NaN: the floor, never NaN
    assert reward.floor == 0.0


def test_calibrated_reward_is_todays_clip_and_raw_is_the_log_density(flow):
    calibrated, raw = DensityReward(flow, "calibrated"), DensityReward(flow, "raw")
    states = _random_states(50)
    log_prob = flow.log_prob(states)
    cal = flow.calibration
    expected = np.clip((log_prob - cal["log_prob_low"]) / (cal["log_prob_median"] - cal["log_prob_low"]), -1, 3)
    np.testing.assert_allclose(calibrated(states), expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(raw(states), np.maximum(log_prob, -1e4), rtol=1e-5)
    assert calibrated.floor == -1.0 and raw.floor == -1e4


@pytest.mark.parametrize("mode", sorted(REWARD_MODES))
def test_each_mode_pays_expert_states_more_than_random_ones(flow, mode):
    reward = DensityReward(flow, mode)
    expert, random = reward(_controller_states(300, seed=5)), reward(_random_states(300, seed=6))
    assert np.isfinite(expert).all() and np.isfinite(random).all()
    assert expert.min() >= reward.floor and random.min() >= reward.floor
    top = {"soft": 2.0, "calibrated": 3.0, "raw": np.inf}[mode]  # soft: (3 + 3) / 3
    assert max(expert.max(), random.max()) <= top + 1e-6
    assert np.median(expert) > np.median(random)
    if mode == "soft":
        assert np.median(expert) > reward.transform(np.array([flow.calibration["log_prob_low"]]))[0]


def _episode_return(rewards, gamma, terminated_at=None, floor=0.0):
    """Discounted return of an episode; a terminated one then sits in the absorbing state paying ``floor``."""
    rewards = np.asarray(rewards, dtype=np.float64)
    value = float(np.sum(gamma ** np.arange(len(rewards)) * rewards))
    if terminated_at is not None:
        value += gamma ** len(rewards) * floor / (1 - gamma)
    return value


def test_termination_never_increases_return_under_the_default_reward(flow):
    """An episode that ends early earns no more than one that survives at the floor, and less than one that
    survives anywhere above it; under the old calibrated reward, ending early paid."""
    reward = DensityReward(flow, "soft")
    gamma, horizon = 0.99, 300
    start = flow.calibration["log_prob_low"] - 5 * (flow.calibration["log_prob_median"]
                                                    - flow.calibration["log_prob_low"])  # a learner far off
    falls = reward.transform(np.full(5, start))                      # 5 steps, then terminated
    survives_far = reward.transform(np.full(horizon, start))          # stays that far off
    survives_floor = np.concatenate([falls, np.zeros(horizon - 5)])   # then only the floor
    early = _episode_return(falls, gamma, terminated_at=5, floor=reward.floor)
    assert early <= _episode_return(survives_floor, gamma) + 1e-9
    assert early < _episode_return(survives_far, gamma)
    old = DensityReward(flow, "calibrated")
    old_falls, old_survives = old.transform(np.full(5, start)), old.transform(np.full(horizon, start))
    assert _episode_return(old_falls, gamma) > _episode_return(old_survives, gamma)  # what the fix is for


def test_soft_without_absorbing_is_unshifted(flow):
    shifted, unshifted = DensityReward(flow, "soft"), DensityReward(flow, "soft", absorbing=False)
    log_prob = np.linspace(-200, 20, 9)
    np.testing.assert_allclose(shifted.transform(log_prob) - 1.0, unshifted.transform(log_prob), atol=1e-5)
    assert unshifted.floor == -1.0 and unshifted.transform(np.array([-np.inf]))[0] == -1.0


def _mixed_episode_venv(n_envs=3, max_steps=12, seed=2):
    # a short time limit beside CartPole's own failures: truncated and terminated steps both occur
    return make_vec_env(lambda: gym.make("CartPole-v1", max_episode_steps=max_steps), n_envs=n_envs, seed=seed)


def test_deferred_and_step_by_step_rewards_agree_with_terminal_and_truncated_steps(flow):
    actions = np.random.default_rng(0).integers(0, 2, size=(80, 3))
    actions[:, 0] = 1  # always pushing right: CartPole fails within the time limit (terminated)
    actions[:, 2] = np.arange(80) % 2  # balancing by alternating: the time limit ends it (truncated)
    runs = []
    for deferred in (False, True):
        venv = VecDCNFRewardWrapper(_mixed_episode_venv(), flow, deferred=deferred)
        venv.reset()
        rewards, kinds = [], set()
        for step_actions in actions:
            _, reward, dones, infos = venv.step(step_actions)
            rewards.append(reward)
            for done, info in zip(dones, infos, strict=True):
                if done:
                    kinds.add("truncated" if info.get("TimeLimit.truncated") else "terminated")
        runs.append(venv.score_pending() if deferred else np.array(rewards))
        assert kinds == {"truncated", "terminated"}
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-5, atol=1e-5)
    assert (runs[0] >= 0).all()


def test_gymnasium_wrapper_agrees_with_the_vec_wrapper_at_episode_ends(flow):
    env = DCNFRewardWrapper(gym.make("CartPole-v1", max_episode_steps=9), flow)
    direct = DensityReward(flow)
    env.reset(seed=3)
    for _ in range(30):
        obs, reward, term, trunc, _ = env.step(1)
        np.testing.assert_allclose(reward, direct(obs[None])[0], rtol=1e-6)  # terminal state scored as reached
        if term or trunc:
            env.reset()


def test_unknown_reward_mode_and_bad_bounds_are_one_line(flow):
    with pytest.raises(SLILInputError, match="reward must be one of 'soft', 'calibrated', 'raw', got 'log'"):
        DensityReward(flow, "log")
    with pytest.raises(SLILInputError, match=r"reward_max \(-2.0\) must be larger than reward_min \(-1.0\)"):
        DensityReward(flow, "calibrated", reward_min=-1, reward_max=-2)
    with pytest.raises(SLILInputError, match="reward_min must be a finite number"):
        DensityReward(flow, "soft", reward_min=float("nan"))
    with pytest.raises(SLILInputError, match="reward='soft' needs reward_min < 0"):
        DensityReward(flow, "soft", reward_min=0.0)


def test_a_flow_without_calibration_is_refused_by_modes_that_need_it(flow):
    bare = DCNF(4, hidden_dims=(8,), seed=0, device="cpu")
    with pytest.raises(SLILInputError, match="reward='soft' needs a calibrated flow"):
        DensityReward(bare, "soft")
    assert np.isfinite(DensityReward(bare, "raw")(np.zeros((2, 4), np.float32))).all()


def test_non_finite_terminal_observation_names_the_env(flow):
    venv = VecDCNFRewardWrapper(make_vec_env("CartPole-v1", n_envs=2, seed=0), flow)
    venv.reset()
    original = venv.venv.step_wait

    def poisoned():
        obs, rewards, dones, infos = original()
        dones[1] = True
        infos[1]["terminal_observation"] = np.array([0.0, np.inf, 0.0, 0.0], dtype=np.float32)
        return obs, rewards, dones, infos

    venv.venv.step_wait = poisoned
    with pytest.raises(ValueError, match="non-finite observation from env 1"):
        venv.step(np.zeros(2, dtype=int))


def test_slil_trains_on_the_reward_mode_it_is_given(flow):
    states = _controller_states(200)
    from imitation.data.types import Trajectory

    demos = [Trajectory(obs=states[:41], acts=(states[:40, 2] > 0).astype(np.int64), infos=None, terminal=True)]
    tiny = dict(n_steps=64, batch_size=64, n_epochs=1, policy_kwargs={"net_arch": [8]}, seed=0, lambda_gate=1)
    rewards = {}
    for mode in ("soft", "raw"):
        model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, reward=mode, **tiny)
        assert model.reward_wrapper.reward_fn.mode == mode
        torch.manual_seed(0)
        model.learn(64)
        rewards[mode] = model.rollout_buffer.rewards.copy()
    assert (rewards["soft"] >= 0).all() and np.isfinite(rewards["raw"]).all()
    assert not np.allclose(rewards["soft"], rewards["raw"])
