"""sb3_slil.baselines.gpril: GPRIL on the baselines' interface (build, learn, save, load, predict), its replay
sampling, its predecessor models' fit and its two-term policy update.  Tiny settings: a few hundred env steps."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from sb3_slil.baselines import load_learner, make_learner
from sb3_slil.baselines.gpril import GPRIL, PredecessorReplay
from sb3_slil.common.errors import SLILInputError

TINY = dict(n_steps=64, predecessor_steps=5, predecessor_batch_size=64, policy_steps=5, batch_size=32,
            flow_transforms=2, predecessor_net_arch=[16], policy_kwargs={"net_arch": [16]})
TASKS = ("CartPole-v1", "Hopper-v4")  # Discrete actions (classifier) and Box actions (flow), bundled demos


def _learner(env_id="CartPole-v1", **extra):
    return make_learner("gpril", env_id, n_demonstrations=2, seed=0, device="cpu", **{**TINY, **extra})


def _observations(env_id, n=16):
    space = gym.make(env_id).observation_space
    space.seed(0)
    return np.stack([space.sample() for _ in range(n)]).astype(np.float32)


# ------------------------------------------------------------------------------------------------- interface
@pytest.mark.parametrize("env_id", TASKS)
def test_round_trip_predicts_the_same_and_resumes(env_id, tmp_path):
    learner = _learner(env_id)
    assert isinstance(learner, GPRIL) and learner.get_vec_normalize_env() is None
    assert learner.learn(200) is learner
    assert learner.num_timesteps == 200 and learner.n_rounds == 4  # 64 + 64 + 64 + 8: stops at the budget
    path = tmp_path / "gpril.zip"
    learner.save(path)
    loaded = load_learner("gpril", path, device="cpu")
    assert isinstance(loaded, GPRIL) and loaded.num_timesteps == 200 and loaded.n_rounds == 4
    obs = _observations(env_id)
    expected, _ = learner.predict(obs, deterministic=True)
    got, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(expected, got)  # bitwise
    tuples = learner.sample_predecessor_tuples(64)
    with torch.no_grad():
        for a, b in zip(learner.predecessor.log_prob(*tuples), loaded.predecessor.log_prob(*tuples), strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert loaded.policy.optimizer.state_dict()["state"] and loaded.predecessor_optimizer.state_dict()["state"]
    loaded.learn(64)  # resumes: an empty replay buffer, the weights and the step count carry on
    assert loaded.num_timesteps == 264 and loaded.n_rounds == 5


def test_learn_counts_env_steps_over_several_envs():
    learner = _learner(n_envs=2)
    learner.learn(100)
    assert learner.num_timesteps == 100 and len(learner.replay) == 100
    learner.learn(1)  # rounded up to one VecEnv step
    assert learner.num_timesteps == 102


def test_sb3_callbacks_see_every_step_and_can_stop_it(tmp_path):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class StopAfter(BaseCallback):
        def __init__(self, n):
            super().__init__()
            self.n, self.dones = n, 0

        def _on_step(self):
            self.dones += int(np.sum(self.locals["dones"]))
            return self.n_calls < self.n

    learner = _learner()
    stop = StopAfter(10)
    checkpoints = CheckpointCallback(save_freq=5, save_path=str(tmp_path), name_prefix="g")
    learner.learn(500, callback=[stop, checkpoints], progress_bar=True)
    assert stop.n_calls == 10 and learner.num_timesteps == 10 and learner.n_rounds == 0  # stopped at once
    assert len(list(tmp_path.glob("g_*.zip"))) == 2  # the callback may save the learner
    with pytest.raises(SLILInputError, match="callback must be"):
        learner.learn(10, callback=3)


def test_logs_its_terms_to_tensorboard(tmp_path):
    learner = _learner(tensorboard_log=str(tmp_path))
    recorded = {}
    record = learner.logger.record

    def spy(key, value, *args, **kwargs):
        recorded[key] = value
        return record(key, value, *args, **kwargs)

    learner.logger.record = spy
    learner.learn(64)
    for key in ("gpril/predecessor_nll", "gpril/state_nll", "gpril/action_nll", "gpril/bc_nll",
                "gpril/predecessor_logprob", "gpril/policy_loss", "time/total_timesteps"):
        assert np.isfinite(recorded[key]), key
    assert list((tmp_path / "gpril").rglob("events.out.tfevents*"))


# ------------------------------------------------------------------------------------------------- replay
def test_replay_clamps_j_at_the_episode_s_end():
    """Episode A: t = 0, 1, 2 (ends at 2, terminal state 100); episode B: t = 3, 4, 5 (still running)."""
    replay = PredecessorReplay(10, 1, 1, (), np.int64)
    for t in range(6):
        done = t == 2
        replay.add(np.array([[t]]), np.array([t]), np.array([[100.0 if done else t + 1]]), np.array([done]))
    rng = np.random.default_rng(0)
    obs, acts, target = replay.sample(2000, 0.999, rng)  # j almost always past the end
    s = obs[:, 0]
    np.testing.assert_array_equal(acts, s)
    in_a, y = s <= 2, target[:, 0]
    assert set(y[in_a]) <= {1.0, 2.0, 100.0} and set(y[~in_a]) <= {4.0, 5.0, 6.0}  # never past the episode
    assert (y > s).all() and (y[in_a] == 100).mean() > 0.99 and (y[~in_a] == 6).mean() > 0.99  # its last state
    obs, _, target = replay.sample(2000, 1e-6, rng)  # j = 1: the next state
    expected = np.where(obs[:, 0] == 2, 100.0, obs[:, 0] + 1)
    np.testing.assert_array_equal(target[:, 0], expected)


def test_replay_is_bounded_and_j_is_geometric():
    replay = PredecessorReplay(1000, 2, 1, (1,), np.float32)
    for t in range(1500):  # wraps around: the oldest 1000 transitions are overwritten
        replay.add(np.full((2, 1), t), np.zeros((2, 1)), np.full((2, 1), t + 1), np.zeros(2, dtype=bool))
    assert len(replay) == 1000 and replay.obs.min() == 1000
    obs, _, target = replay.sample(20_000, 0.9, np.random.default_rng(1))
    j = target[:, 0] - obs[:, 0]
    assert j.min() >= 1 and (j == np.clip(j, 1, 1500 - obs[:, 0])).all()
    away = obs[:, 0] < 1400  # far from the write head: no clamping
    assert j[away].mean() == pytest.approx(10.0, rel=0.05)  # E[j] = 1 / (1 − γ)


# ------------------------------------------------------------------------------------------------- models
@pytest.mark.parametrize("env_id", TASKS)
def test_predecessor_models_raise_their_likelihood(env_id):
    torch.set_num_threads(1)
    learner = _learner(env_id, predecessor_batch_size=128, predecessor_lr=3e-3)
    learner.collect(400)
    fixed = learner.sample_predecessor_tuples(512)

    def mean_log_prob():
        with torch.no_grad():
            log_s, log_a = learner.predecessor.log_prob(*fixed)
        return float(log_s.mean()), float(log_a.mean())

    before = mean_log_prob()
    learner.fit_predecessors(150)
    after = mean_log_prob()
    assert after[0] > before[0] + 2.0, (before, after)  # the state flow B_s(s | s̄)
    assert after[1] > before[1] + 0.1, (before, after)  # the action model B_a(a | s, s̄)
    obs, acts = learner.predecessor.sample(torch.as_tensor(learner._expert_obs[:8]))
    assert obs.shape == (8, *learner.observation_space.shape) and torch.isfinite(obs).all()
    assert len(acts) == 8


# ------------------------------------------------------------------------------------------------- policy
def test_policy_loss_weights_both_terms():
    learner = _learner(beta_pi=0.7, beta_d=0.3)
    learner.learn(64)
    expert_obs, expert_acts = learner.expert_batch(32)
    pred_obs, pred_acts = learner.predecessor.sample(expert_obs)
    loss, terms = learner.policy_loss(expert_obs, expert_acts, pred_obs, pred_acts)
    _, log_bc, _ = learner.policy.evaluate_actions(expert_obs, expert_acts)
    _, log_pred, _ = learner.policy.evaluate_actions(pred_obs, pred_acts)
    torch.testing.assert_close(loss, -0.7 * log_bc.mean() - 0.3 * log_pred.mean())
    assert terms["bc_nll"] == pytest.approx(-log_bc.mean().item())
    assert terms["predecessor_logprob"] == pytest.approx(log_pred.mean().item())


@pytest.mark.parametrize("beta_d", [0.0, 1.0])
def test_without_beta_d_a_policy_step_is_a_bc_step(beta_d):
    """β_d = 0: one policy step is exactly an Adam step on −log π(ā | s̄) of the same expert batch; β_d > 0: it
    is not (the predecessor term moves the policy too)."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    learner = _learner(beta_d=beta_d)
    learner.learn(64)
    bc = ActorCriticPolicy(learner.observation_space, learner.action_space, lambda _: learner.learning_rate,
                           **learner.policy_kwargs)
    bc.load_state_dict(learner.policy.state_dict())
    # Adam's moments too (copied: load_state_dict would share the tensors, which the steps update in place)
    bc.optimizer.load_state_dict(copy.deepcopy(learner.policy.optimizer.state_dict()))
    rng = copy.deepcopy(learner._rng)
    learner.update_policy(1)
    index = rng.integers(0, len(learner._expert_obs), size=learner.batch_size)
    obs = torch.as_tensor(learner._expert_obs[index])
    acts = torch.as_tensor(learner._expert_acts[index])
    bc.set_training_mode(True)
    _, log_prob, _ = bc.evaluate_actions(obs, acts)
    bc.optimizer.zero_grad()
    (-log_prob.mean()).backward()
    bc.optimizer.step()
    same = all(torch.equal(a, b) for a, b in zip(learner.policy.parameters(), bc.parameters(), strict=True))
    assert same == (beta_d == 0)


def test_far_predecessor_samples_are_clamped_to_the_replay_and_non_finite_ones_left_out(monkeypatch):
    """On Walker2d a predecessor sample 1e17 standard deviations out gave log π of −1e29 and wrecked the policy;
    samples are now held to the replay's range and a NaN sample takes no part in the step."""
    learner = _learner("Hopper-v4")
    learner.learn(64)
    obs_low, obs_high, act_low, act_high = learner.replay.bounds()
    real_sample = learner.predecessor.sample

    def wild_sample(target):
        obs, acts = real_sample(target)
        obs[0::4] = 1e20  # far out: clamped
        acts[1::4] = -1e20
        obs[2::4, 0] = float("nan")  # not finite: left out
        return obs, acts

    monkeypatch.setattr(learner.predecessor, "sample", wild_sample)
    expert_obs, _ = learner.expert_batch(32)
    obs, acts, valid, clamped = learner.bounded_predecessor_samples(expert_obs)
    assert valid.tolist() == [i % 4 != 2 for i in range(32)]
    assert clamped >= 0.5  # rows 0 and 1 of every 4, at least
    kept_obs, kept_acts = obs[valid].numpy(), acts[valid].numpy()
    assert (kept_obs >= obs_low - 1e-6).all() and (kept_obs <= obs_high + 1e-6).all()
    assert (kept_acts >= act_low - 1e-6).all() and (kept_acts <= act_high + 1e-6).all()
    np.testing.assert_allclose(obs[0].numpy(), obs_high, rtol=1e-6)

    terms = learner.update_policy(3)
    assert learner.skipped_policy_steps == 0
    assert all(torch.isfinite(p).all() for p in learner.policy.parameters())
    assert terms["predecessor_invalid"] == pytest.approx(0.25, abs=0.05)
    assert np.isfinite(terms["predecessor_logprob"]) and terms["predecessor_logprob"] > -1e3


def test_the_replay_keeps_the_actions_the_env_received():
    """With the unclipped samples in the buffer the predecessor term taught the policy actions outside the box,
    which widened it further (Walker2d: log σ 4.8, means ±7 in a ±1 box)."""
    learner = _learner("Hopper-v4")
    with torch.no_grad():
        learner.policy.log_std.fill_(3.0)  # σ ≈ 20: nearly every sample lands outside [-1, 1]
    learner.collect(64)
    acts = learner.replay.actions[:learner.replay.pos]
    low, high = learner.action_space.low, learner.action_space.high
    assert (acts >= low).all() and (acts <= high).all()
    assert np.isclose(np.abs(acts), 1.0).mean() > 0.5  # the clipped ones sit on the bounds


def test_a_non_finite_predecessor_step_is_skipped_and_the_weights_stay_finite(monkeypatch):
    learner = _learner("Hopper-v4")
    learner.collect(64)
    real_tuples, calls = learner.sample_predecessor_tuples, []

    def one_bad_batch(n):
        obs, acts, target = real_tuples(n)
        calls.append(n)
        if len(calls) == 2:
            obs[0, 0] = float("inf")
        return obs, acts, target

    monkeypatch.setattr(learner, "sample_predecessor_tuples", one_bad_batch)
    learner.fit_predecessors(4)
    assert learner.skipped_predecessor_steps == 1
    assert all(torch.isfinite(p).all() for p in learner.predecessor.parameters())


def test_replay_bounds_ignore_non_finite_values():
    replay = PredecessorReplay(8, 1, 2, (1,), np.float32)
    replay.add(np.array([[0.0, 1.0]]), np.array([[0.5]]), np.array([[2.0, float("nan")]]), np.array([False]))
    replay.add(np.array([[-1.0, 3.0]]), np.array([[float("inf")]]), np.array([[1.0, 0.0]]), np.array([True]))
    obs_low, obs_high, act_low, act_high = replay.bounds()
    np.testing.assert_array_equal(obs_low, [-1.0, 0.0])
    np.testing.assert_array_equal(obs_high, [2.0, 3.0])
    np.testing.assert_array_equal(act_low, [0.5])
    np.testing.assert_array_equal(act_high, [0.5])


# ------------------------------------------------------------------------------------------------- bad input
def test_unknown_hyperparameter_is_refused_by_name():
    with pytest.raises(SLILInputError, match="unknown hyperparameter 'n_stepz'") as info:
        make_learner("gpril", "CartPole-v1", device="cpu", n_stepz=64)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("name, value", [
    ("n_steps", 0), ("buffer_size", -1), ("predecessor_steps", 0), ("policy_steps", 1.5), ("batch_size", True),
    ("predecessor_lr", 0.0), ("learning_rate", -1e-3), ("gamma", 1.0), ("gamma", 0), ("beta_d", -1.0),
    ("beta_pi", float("nan")), ("max_grad_norm", 0), ("flow_transforms", 0), ("predecessor_net_arch", []),
    ("n_envs", 0), ("n_demonstrations", 0),
])
def test_bad_values_are_refused_in_one_line_naming_the_argument(name, value):
    with pytest.raises(SLILInputError, match=name) as info:
        make_learner("gpril", "CartPole-v1", device="cpu", **{**TINY, name: value})
    assert "\n" not in str(info.value)


def test_both_weights_zero_is_refused():
    with pytest.raises(SLILInputError, match="beta_pi and beta_d are both 0"):
        _learner(beta_pi=0.0, beta_d=0.0)


def test_vecnormalize_is_refused():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    with pytest.raises(SLILInputError, match="without VecNormalize"):
        make_learner("gpril", VecNormalize(make_vec_env("CartPole-v1", n_envs=1)), demonstrations="CartPole-v1",
                     device="cpu", **TINY)


def test_another_method_s_zip_is_refused(tmp_path):
    bc = make_learner("bc", "CartPole-v1", n_demonstrations=2, device="cpu", n_epochs=1,
                      policy_kwargs={"net_arch": [16]})
    path = tmp_path / "bc.zip"
    bc.save(path)
    with pytest.raises(SLILInputError, match="a 'bc' learner, not 'gpril'"):
        load_learner("gpril", path, device="cpu")


def test_demonstrations_of_another_env_are_refused():
    from sb3_slil.experts import load_demonstrations

    reacher = load_demonstrations("sb3_slil/Reacher1-v0", n=1)
    with pytest.raises(SLILInputError, match=r"shape \(8,\).*\(4,\)"):
        make_learner("gpril", "CartPole-v1", demonstrations=reacher, device="cpu", **TINY)
    with pytest.raises(SLILInputError, match="made for sb3_slil/Reacher2-v0, not sb3_slil/Reacher1-v0"):
        make_learner("gpril", "sb3_slil/Reacher1-v0", demonstrations="sb3_slil/Reacher2-v0", device="cpu", **TINY)


def test_replay_buffer_round_trips_without_pickle_and_cuts_the_episode_it_was_saved_in(tmp_path):
    rng = np.random.default_rng(0)
    replay = PredecessorReplay(10, 2, 3, (1,), np.float32)
    for _ in range(7):  # wraps around: 5 rows of 2 envs
        replay.add(rng.normal(size=(2, 3)), rng.normal(size=(2, 1)), rng.normal(size=(2, 3)), np.zeros(2, bool))
    path = tmp_path / "replay_buffer.npz"
    replay.save(path)
    back = PredecessorReplay(10, 2, 3, (1,), np.float32)
    back.load(path)
    assert (back.pos, back.full, len(back)) == (replay.pos, replay.full, len(replay))
    for key in ("obs", "next_obs", "actions"):
        np.testing.assert_array_equal(getattr(back, key), getattr(replay, key))
    # the env is reset before the next transition: the saved head ends its episode, nothing else changes
    expected = replay.dones.copy()
    expected[replay.pos - 1] = True
    np.testing.assert_array_equal(back.dones, expected)
    with pytest.raises(SLILInputError, match=r"replay buffer .*replay_buffer.npz: obs has shape \(5, 2, 3\), this "
                                             r"learner's buffer \(3, 2, 3\)"):
        PredecessorReplay(6, 2, 3, (1,), np.float32).load(path)
