import gymnasium as gym
import numpy as np
import pytest
import torch
from imitation.data.types import Trajectory
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import VecNormalize

from sb3_slil import DCNF, SLIL
from sb3_slil.common.errors import SLILInputError
from sb3_slil.wrappers import VecDCNFRewardWrapper

TINY = dict(n_steps=64, batch_size=64, n_epochs=2, policy_kwargs={"net_arch": [16]}, seed=0)


def _rollouts(env_id, n=4, length=40, seed=0):
    """Demonstrations from a fixed simple controller (a stand-in expert), plus a flow fitted to their states."""
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    trajectories = []
    for k in range(n):
        obs, _ = env.reset(seed=seed + k)
        observations, actions = [obs], []
        for _ in range(length):
            if isinstance(env.action_space, gym.spaces.Discrete):
                action = int(obs[2] + 0.5 * obs[3] > 0)  # push toward the pole's lean
            else:
                action = np.clip(0.3 * np.ones(env.action_space.shape) + 0.05 * rng.normal(
                    size=env.action_space.shape), -1, 1).astype(np.float32)
            obs, _, term, trunc, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            if term or trunc:
                break
        trajectories.append(Trajectory(obs=np.array(observations, dtype=np.float32), acts=np.array(actions),
                                       infos=None, terminal=True))
    states = np.concatenate([t.obs for t in trajectories])
    flow = DCNF(states.shape[1], hidden_dims=(8,), seed=0, device="cpu").fit(states, n_iterations=10,
                                                                             batch_size=64, progress_bar=False)
    return trajectories, flow


@pytest.fixture(scope="module")
def cartpole():
    return _rollouts("CartPole-v1")


@pytest.fixture(scope="module")
def reacher():
    return _rollouts("sb3_slil/Reacher1-v0")


def test_closed_gate_spends_no_env_steps(cartpole):
    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, lambda_gate=3, **TINY)
    steps, gates = [], []
    callback = _NoCallback(model)
    for _ in range(6):
        before = model.num_timesteps
        model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
        steps.append(model.num_timesteps - before)
        gates.append(model._gate_open)
    assert gates == [False, False, True, False, False, True]
    assert steps == [0, 0, 64, 0, 0, 64]


def _NoCallback(model):
    """What ``learn`` hands collect_rollouts: SB3's set-up (env reset, callback wrapped)."""
    _, callback = model._setup_learn(10**9, None)
    return callback


class _Recorder(KVWriter):
    def __init__(self):
        self.rows = []

    def write(self, key_values, key_excluded, step=0):
        self.rows.append(dict(key_values))


def test_learn_counts_only_env_steps_and_logs_slil_keys(cartpole):
    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, lambda_gate=2, **TINY)
    recorder = _Recorder()
    model.set_logger(Logger(None, [recorder]))
    model.learn(192)
    assert model.num_timesteps == 192
    assert model.slil_iteration == 6  # three BC-only iterations and three with a rollout
    keys = set().union(*recorder.rows)
    assert {"train/bc_loss", "train/gate_open", "rollout/ep_rew_wrapped_mean", "train/value_loss"} <= keys
    assert [row["train/gate_open"] for row in recorder.rows if "train/gate_open" in row] == [0, 1, 0, 1, 0]


def test_bc_term_lowers_expert_nll(cartpole):
    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, lambda_gate=1000, bc_steps=200,
                 learning_rate=3e-3, **TINY)
    before = model.expert_nll()
    model.collect_rollouts(model.env, _NoCallback(model), model.rollout_buffer, model.n_steps)
    model.train()  # gate closed: BC alone
    assert model.num_timesteps == 0
    assert model.expert_nll() < before - 0.2


@pytest.mark.parametrize("env_name", ["cartpole", "reacher"])
def test_open_gate_minibatch_gradient_is_ppo_loss_plus_bc_term(env_name, request):
    """With the gate open, a PPO minibatch's gradient is that of PPO's loss + bc_coef · NLL of expert actions."""
    demos, flow = request.getfixturevalue(env_name)
    env_id = "CartPole-v1" if env_name == "cartpole" else "sb3_slil/Reacher1-v0"
    model = SLIL("MlpPolicy", env_id, demonstrations=demos, flow=flow, bc_coef=0.7, **TINY)
    model.set_logger(Logger(None, []))
    rng = np.random.default_rng(0)
    obs = torch.as_tensor(rng.normal(size=(16, *model.observation_space.shape)), dtype=torch.float32)
    actions = torch.as_tensor(np.array([model.action_space.sample() for _ in range(16)]))

    def ppo_like_loss(values, log_prob, entropy):  # stands in for PPO's loss: any function of the three
        return (values.flatten() ** 2).mean() - (log_prob * torch.linspace(-1, 1, len(log_prob))).mean() \
            - entropy.mean()

    def gradient(fused: bool):
        model.policy.zero_grad()
        np.random.seed(3)  # numpy draws in order: the first minibatch's expert pairs are the first batch_size
        if fused:  # as the PPO loop does: its loss of the first three, plus the fourth
            model._prepare_fused_bc()
            values, log_prob, entropy, bc_loss = model._evaluate_minibatch(0, obs, actions)
            (ppo_like_loss(values, log_prob, entropy) + bc_loss).backward()
            model._fused_bc = None
        else:
            index = np.random.randint(0, len(model._expert_obs), size=model.batch_size)
            expert_obs, expert_acts = model._expert_batch(index)
            _, expert_log_prob, _ = model.policy.evaluate_actions(expert_obs, expert_acts)
            loss = ppo_like_loss(*model.policy.evaluate_actions(obs, actions)) \
                - model.bc_coef * expert_log_prob.mean()
            loss.backward()
        return [p.grad.clone() for p in model.policy.parameters() if p.grad is not None]

    for fused, reference in zip(gradient(True), gradient(False), strict=True):
        torch.testing.assert_close(fused, reference, rtol=1e-5, atol=1e-6)
    assert "evaluate_actions" not in vars(model.policy)  # nothing is patched onto the policy


def test_fused_minibatch_runs_the_critic_on_the_rollout_rows_only(cartpole):
    """The expert rows' values are discarded, so the critic never sees them (half the network's work); a policy
    with its own evaluate_actions is still called as it is."""
    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, **TINY)
    model.set_logger(Logger(None, []))
    obs = torch.zeros((16, *model.observation_space.shape))
    actions = torch.zeros(16, dtype=torch.long)
    critic_rows, actor_rows = [], []
    model.policy.value_net.register_forward_hook(lambda module, args, out: critic_rows.append(len(args[0])))
    model.policy.action_net.register_forward_hook(lambda module, args, out: actor_rows.append(len(args[0])))
    model._prepare_fused_bc()
    values, log_prob, entropy, _ = model._evaluate_minibatch(0, obs, actions)
    (values.sum() + log_prob.sum()).backward()
    assert critic_rows == [16] and actor_rows == [16 + model.batch_size]
    assert values.shape[0] == log_prob.shape[0] == entropy.shape[0] == 16

    own_calls = []
    original = type(model.policy).evaluate_actions

    class OwnEvaluation(type(model.policy)):
        def evaluate_actions(self, obs, actions):
            own_calls.append(len(obs))
            return original(self, obs, actions)

    model.policy.__class__ = OwnEvaluation
    values, log_prob, _, _ = model._evaluate_minibatch(0, obs, actions)
    (values.sum() + log_prob.sum()).backward()
    assert own_calls == [16 + model.batch_size] and values.shape[0] == 16


def test_open_gate_iteration_logs_bc_loss_and_trains(cartpole):
    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, lambda_gate=1, **TINY)
    recorder = _Recorder()
    model.set_logger(Logger(None, [recorder]))
    model.learn(128)  # train()'s keys are dumped with the next iteration's
    row = next(row for row in recorder.rows if "train/gate_open" in row)
    assert row["train/gate_open"] == 1 and np.isfinite(row["train/bc_loss"]) and "train/bc_steps" not in row
    assert "evaluate_actions" not in vars(model.policy)


def test_box_actions_and_vecnormalize_view_of_expert_states(reacher):
    demos, flow = reacher
    venv = VecNormalize(make_vec_env("sb3_slil/Reacher1-v0", n_envs=2, seed=0))
    with pytest.warns(UserWarning, match="reward normalization"):
        model = SLIL("MlpPolicy", venv, demonstrations=demos, flow=flow, **TINY)
    assert isinstance(venv.venv, VecDCNFRewardWrapper)  # beneath VecNormalize: the flow sees raw states
    model.learn(128)
    obs, _ = model._expert_batch(np.arange(5))
    np.testing.assert_allclose(obs.numpy(), venv.normalize_obs(model._expert_obs[:5]), rtol=1e-5)


def test_deferred_scoring_equals_step_by_step_scoring(cartpole):
    demos, flow = cartpole
    buffers = []
    for buffer_class in (None, RolloutBuffer):
        kwargs = dict(TINY, rollout_buffer_class=buffer_class) if buffer_class else dict(TINY)
        model = SLIL("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2, seed=1), demonstrations=demos, flow=flow,
                     lambda_gate=1, **kwargs)
        torch.manual_seed(0)
        model.collect_rollouts(model.env, _NoCallback(model), model.rollout_buffer, model.n_steps)
        buffers.append((model.rollout_buffer.rewards.copy(), model.rollout_buffer.returns.copy()))
    np.testing.assert_allclose(buffers[0][0], buffers[1][0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(buffers[0][1], buffers[1][1], rtol=1e-5, atol=1e-5)


def test_save_load_round_trip_keeps_expert_data_out(cartpole, tmp_path):
    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, **TINY).learn(64)
    path = tmp_path / "slil.zip"
    model.save(path)
    import json
    import zipfile

    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    assert not {"_expert_obs", "_expert_acts", "demonstrations", "flow", "reward_wrapper"} & set(data)
    loaded = SLIL.load(path, device="cpu")
    obs = np.random.default_rng(0).normal(size=(8, 4)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0],
                                  loaded.predict(obs, deterministic=True)[0])
    assert loaded.lambda_gate == model.lambda_gate and loaded.bc_coef == model.bc_coef
    again = SLIL.load(path, env=make_vec_env("CartPole-v1", n_envs=1), demonstrations=demos, flow=flow)
    again.learn(64)


def test_demonstrations_for_another_env_are_refused(cartpole, reacher):
    demos, _ = cartpole
    _, reacher_flow = reacher
    with pytest.raises(SLILInputError, match=r"trajectory 0 field 'obs' has shape \(4,\) per step, but the env's "
                                             r"observations have shape \(8,\)"):
        SLIL("MlpPolicy", "sb3_slil/Reacher1-v0", demonstrations=demos, flow=reacher_flow, **TINY)


def test_flow_for_another_observation_size_is_refused(cartpole, reacher):
    demos, _ = cartpole
    _, reacher_flow = reacher
    with pytest.raises(SLILInputError, match="flow was trained on 8-dimensional states"):
        SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=reacher_flow, **TINY)


def test_missing_flow_path_is_refused(cartpole, tmp_path):
    demos, _ = cartpole
    with pytest.raises(SLILInputError, match="no such flow file"):
        SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=str(tmp_path / "nope.zip"), **TINY)


def test_bad_lambda_is_refused(cartpole):
    demos, flow = cartpole
    with pytest.raises(SLILInputError, match="lambda_gate must be a positive integer"):
        SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, lambda_gate=0, **TINY)


@pytest.mark.parametrize("argument", ["flow", "demonstrations"])
def test_unknown_env_id_for_flow_or_demonstrations_is_refused(argument, cartpole):
    demos, flow = cartpole
    kwargs = {"demonstrations": demos, "flow": flow, argument: "Walker3d-v4"}  # a typo in a YAML entry
    with pytest.raises(SLILInputError, match="unknown task 'Walker3d-v4'"):
        SLIL("MlpPolicy", "CartPole-v1", **kwargs, **TINY)


# ------------------------------------------------------------------------------------------- ablation switches
def _updates(model, n_iterations):
    """Run ``n_iterations`` of learn's loop by hand; return which parameters each iteration changed."""
    callback = _NoCallback(model)
    changed = []
    for _ in range(n_iterations):
        before = [p.detach().clone() for p in model.policy.parameters()]
        model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
        model.train()
        changed.append(any(not torch.equal(a, p) for a, p in zip(before, model.policy.parameters(), strict=True)))
    return changed


def test_bc_only_trains_bc_on_ppo_s_expert_samples_and_never_on_a_reward(cartpole, monkeypatch):
    from sb3_slil.slil.slil import ABLATIONS

    demos, _ = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, lambda_gate=2, **ABLATIONS["bc_only"], **TINY)
    model.set_logger(Logger(None, []))
    assert model.reward_wrapper is None and model.rollout_buffer.reward_source is None  # no flow is loaded
    calls = []
    original = model._train_bc
    monkeypatch.setattr(model, "_train_bc", lambda **kw: calls.append(kw) or original(**kw))
    monkeypatch.setattr(PPO, "train", lambda self: pytest.fail("bc_only ran a PPO update"))
    before = model.expert_nll()
    assert _updates(model, 4) == [True] * 4
    assert model.num_timesteps == 2 * 64  # open iterations still step the env, so budgets compare alike
    # open iterations: as many steps of batch_size expert pairs as PPO's minibatches (n_epochs × n_steps / batch)
    assert calls == [{}, {"steps": 2, "batch_size": 64}, {}, {"steps": 2, "batch_size": 64}]
    assert model.expert_nll() < before


def test_density_only_never_takes_a_bc_step(cartpole, monkeypatch):
    from sb3_slil.slil.slil import ABLATIONS

    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, lambda_gate=2,
                 **ABLATIONS["density_only"], **TINY)
    model.set_logger(Logger(None, []))
    monkeypatch.setattr(model, "_train_bc", lambda **kw: pytest.fail("density_only took a BC step"))
    monkeypatch.setattr(model, "_prepare_fused_bc", lambda: pytest.fail("density_only fused the BC term"))
    # closed iterations leave the weights alone (an Adam step on a zero loss would still move them)
    assert _updates(model, 4) == [False, True, False, True]


def test_ablation_names_are_valid_slil_arguments(cartpole):
    from sb3_slil.slil.slil import ABLATIONS

    demos, flow = cartpole
    assert set(ABLATIONS) == {"slil", "bc_only", "density_only", "slil_raw"}
    for kwargs in ABLATIONS.values():
        SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, **kwargs, **TINY).learn(64)


# ------------------------------------------------------------------------------------------- set_env and load
def test_set_env_rewires_the_reward_source(cartpole, tmp_path):
    """A fresh env after construction or after load(path) without env trains on the density reward."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, lambda_gate=1, **TINY)
    model.set_env(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    model.learn(64)  # used to raise: the buffer still asked the first env's wrapper for rewards
    assert np.abs(model.rollout_buffer.rewards).sum() > 0
    model.save(tmp_path / "m.zip")
    loaded = SLIL.load(tmp_path / "m.zip", device="cpu", demonstrations=demos, flow=flow)
    loaded.set_env(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    loaded.learn(64)  # used to train on all-zero rewards, silently
    assert np.abs(loaded.rollout_buffer.rewards).sum() > 0
    assert loaded.rollout_buffer.reward_source == loaded.reward_wrapper.score_pending


@pytest.mark.parametrize("kwargs, message", [
    ({"bc_coef": -1.0}, "bc_coef must be a finite number >= 0, got -1.0"),
    ({"bc_coef": float("nan")}, "bc_coef must be a finite number >= 0, got nan"),
    ({"bc_batch_size": 0}, "bc_batch_size must be a positive integer, got 0"),
    ({"lambda_gate": 1.5}, "lambda_gate must be a positive integer, got 1.5"),
    ({"lambda_gate": "2"}, "lambda_gate must be a positive integer, got '2'"),
    ({"lambda_gate": True}, "lambda_gate must be a positive integer, got True"),
    ({"n_demonstrations": -1}, "n_demonstrations must be a positive integer, got -1"),
    ({"reward": "log"}, "reward must be one of 'soft', 'calibrated', 'raw', got 'log'"),
    ({"reward": "calibrated", "reward_min": 1.0, "reward_max": 0.0},
     r"reward_max \(0.0\) must be larger than reward_min \(1.0\)"),
])
def test_bad_arguments_are_refused_at_construction(cartpole, kwargs, message):
    demos, flow = cartpole
    with pytest.raises(SLILInputError, match=message):
        SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, **{**TINY, **kwargs})


def test_numpy_numbers_are_good_arguments(cartpole):
    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, bc_coef=np.float32(0.5),
                 lambda_gate=np.int64(3), **TINY)
    assert model.bc_coef == 0.5 and model.lambda_gate == 3


# ------------------------------------------------------------------------------------------- flows for N demos
def test_fewer_demonstrations_get_a_flow_of_those_demonstrations_only(monkeypatch):
    from sb3_slil.flows import pretrained

    trained = []
    real = pretrained.train_pretrained

    def quick(env_id, n_trajectories=None, **kwargs):  # the real training, only shorter
        trained.append((env_id, n_trajectories))
        return real(env_id, n_trajectories, n_iterations=3, progress_bar=False)

    monkeypatch.setattr(pretrained, "train_pretrained", quick)
    model = SLIL("MlpPolicy", "CartPole-v1", n_demonstrations=2, **TINY)
    flow = model.reward_wrapper.reward_fn.flow
    from sb3_slil.experts import load_demonstrations

    assert flow.env_id == "CartPole-v1" and flow.extra_metadata == {"n_trajectories": 2}
    assert flow.training_summary["n_states"] + flow.training_summary["n_validation"] == sum(
        len(t.obs) for t in load_demonstrations("CartPole-v1")[:2])
    SLIL("MlpPolicy", "CartPole-v1", n_demonstrations=2, **TINY)  # cached: trained once
    assert trained == [("CartPole-v1", 2)]
    everything = SLIL("MlpPolicy", "CartPole-v1", **TINY).reward_wrapper.reward_fn.flow
    assert everything.training_summary["iterations"] == 2000  # the bundled flow, untouched
    with pytest.raises(SLILInputError, match="a flow of 999 trajectories was asked for"):
        pretrained.load_pretrained("CartPole-v1", n_trajectories=999)


def test_real_ppo_train_with_the_gate_open_carries_the_bc_gradient(cartpole):
    """Through SB3's own PPO.train: the same rollout, seed and steps lower the expert NLL more with the BC term."""
    demos, flow = cartpole
    nll = {}
    for bc_coef in (0.0, 1.0):
        model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, lambda_gate=1, bc_coef=bc_coef,
                     learning_rate=3e-3, **{**TINY, "n_epochs": 20})
        model.set_logger(Logger(None, []))
        model.collect_rollouts(model.env, _NoCallback(model), model.rollout_buffer, model.n_steps)
        before = model.expert_nll()
        model.train()
        nll[bc_coef] = model.expert_nll() - before
    assert nll[1.0] < 0 < nll[0.0] and nll[1.0] < nll[0.0] - 0.05


@pytest.mark.parametrize("env_id, extra", [("CartPole-v1", {}), ("Pendulum-v1", {"clip_range_vf": 0.2,
                                                                       "target_kl": 0.01})])
def test_the_imitation_ppo_loop_is_sb3_s_own(env_id, extra):
    """SLIL's and DRIL's train() is SB3's PPO loop with two seams: with the seams at their defaults it must train
    bitwise as SB3's PPO does (a Stable-Baselines3 release that changes PPO.train fails this, and the copy in
    sb3_slil.common.imitation_ppo must follow it)."""
    from sb3_slil.common.imitation_ppo import ImitationPPO

    settings = dict(n_steps=64, batch_size=32, n_epochs=3, policy_kwargs={"net_arch": [8]}, seed=0, device="cpu",
                    **extra)
    ours, sb3 = (cls("MlpPolicy", env_id, **settings).learn(128) for cls in (ImitationPPO, PPO))
    for (name, a), (_, b) in zip(ours.policy.state_dict().items(), sb3.policy.state_dict().items(), strict=True):
        assert torch.equal(a, b), name
    assert ours._n_updates == sb3._n_updates


# ------------------------------------------------------------------------------------------- another task's data
def test_another_task_s_demonstrations_or_flow_are_refused_even_when_the_spaces_match():
    """Walker2d-v4 and HalfCheetah-v4 share their spaces (17 observations, 6 actions): only the ids tell."""
    from sb3_slil.experts.demonstrations import bundled_path

    for kwargs, what in (({"demonstrations": "HalfCheetah-v4"}, "demonstrations='HalfCheetah-v4'"),
                         ({"demonstrations": bundled_path("HalfCheetah-v4")}, "demonstrations .*HalfCheetah"),
                         ({"flow": "HalfCheetah-v4"}, "flow 'HalfCheetah-v4'")):
        with pytest.raises(SLILInputError, match=f"{what}.* was made for HalfCheetah-v4, not Walker2d-v4"):
            SLIL("MlpPolicy", "Walker2d-v4", **kwargs, **TINY)
    with pytest.warns(UserWarning, match="made for HalfCheetah-v4, not Walker2d-v4"):
        SLIL("MlpPolicy", "Walker2d-v4", flow="HalfCheetah-v4", allow_other_env=True, **TINY)


def test_trajectory_lists_get_the_same_finite_checks_as_files(cartpole):
    demos, flow = cartpole
    poisoned = list(demos)
    obs = poisoned[1].obs.copy()
    obs[3, 2] = np.nan
    poisoned[1] = Trajectory(obs=obs, acts=poisoned[1].acts, infos=None, terminal=True)
    with pytest.raises(SLILInputError, match="demonstrations: trajectory 1 field 'obs'.*(NaN|finite)"):
        SLIL("MlpPolicy", "CartPole-v1", demonstrations=poisoned, flow=flow, **TINY)
    with pytest.raises(SLILInputError, match="n_demonstrations=9, but the demonstrations hold 4 trajectories"):
        SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, n_demonstrations=9, **TINY)


def test_bc_after_ppo_runs_ppos_epochs_without_the_bc_term_then_as_many_bc_steps(cartpole, monkeypatch):
    """bc_in_ppo_update=False: an open iteration's PPO update carries no expert rows (its ratios compare a policy
    the BC term has not moved), then BC takes the steps and pairs the fused minibatches would have carried."""
    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, lambda_gate=2,
                 bc_in_ppo_update=False, **TINY)
    model.set_logger(Logger(None, []))
    events = []
    from sb3_slil.common.imitation_ppo import ImitationPPO

    original_bc, original_ppo = model._train_bc, ImitationPPO.train
    monkeypatch.setattr(model, "_train_bc", lambda **kw: events.append(("bc", kw)) or original_bc(**kw))
    monkeypatch.setattr(model, "_prepare_fused_bc", lambda: pytest.fail("the BC term was fused into PPO's loss"))

    def ppo_train(self):
        events.append(("ppo", self._fused_bc))
        return original_ppo(self)

    monkeypatch.setattr(ImitationPPO, "train", ppo_train)
    assert _updates(model, 4) == [True] * 4
    assert events == [("bc", {}), ("ppo", None), ("bc", {"steps": 2, "batch_size": 64}),
                      ("bc", {}), ("ppo", None), ("bc", {"steps": 2, "batch_size": 64})]


def test_bc_in_ppo_update_is_saved_and_a_zip_without_it_loads_as_eq_4s_fused_term(cartpole, tmp_path):
    import json
    import zipfile

    demos, flow = cartpole
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=demos, flow=flow, bc_in_ppo_update=False, **TINY)
    model.save(tmp_path / "after.zip")
    assert SLIL.load(tmp_path / "after.zip", demonstrations=demos, flow=flow).bc_in_ppo_update is False
    # the same zip with the setting taken out of its description, as one saved before the setting existed
    from sb3_slil.common.safe_zip import SAFE_MEMBER

    with zipfile.ZipFile(tmp_path / "after.zip") as source, zipfile.ZipFile(tmp_path / "old.zip", "w") as out:
        for item in source.infolist():
            payload = source.read(item)
            if item.filename == SAFE_MEMBER:
                description = json.loads(payload)
                del description["attributes"]["bc_in_ppo_update"]
                payload = json.dumps(description).encode()
            out.writestr(item, payload)
    assert SLIL.load(tmp_path / "old.zip", demonstrations=demos, flow=flow).bc_in_ppo_update is True
