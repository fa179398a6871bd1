"""sb3_slil.baselines: every method on one interface (build, learn, save, load, predict), and each method's own
property.  Tiny settings throughout: each learner trains a few hundred env steps (or a few BC epochs)."""

import gymnasium as gym
import numpy as np
import pytest

from sb3_slil.baselines import METHODS, load_learner, make_learner
from sb3_slil.common.errors import SLILInputError
from sb3_slil.experts import load_demonstrations

PPO_TINY = dict(n_envs=1, n_steps=64, batch_size=64, n_epochs=2, policy_kwargs={"net_arch": [16]})
TINY = {
    "slil": PPO_TINY,
    "bc": dict(n_epochs=2, policy_kwargs={"net_arch": [16]}),
    "gail": dict(PPO_TINY, demo_batch_size=64, n_disc_updates_per_round=2),
    "kde": dict(PPO_TINY, lambda_gate=1),
    "dril": dict(PPO_TINY, ensemble_epochs=3),
    "pwil_ppo": PPO_TINY,
    "pwil": dict(policy_kwargs={"net_arch": [16]}, learning_starts=64, buffer_size=1000, batch_size=64,
                 expert_transitions=200),
    "gpril": dict(n_steps=64, predecessor_steps=5, policy_steps=5, flow_transforms=2, predecessor_net_arch=[16],
                  policy_kwargs={"net_arch": [16]}),
}
TASKS = ("CartPole-v1", "sb3_slil/Reacher1-v0")


def _observations(env_id, n=16):
    space = gym.make(env_id).observation_space
    space.seed(0)
    return np.stack([space.sample() for _ in range(n)]).astype(np.float32)


def _demonstrations(method, env_id):
    """Two bundled trajectories.  SLIL takes them as a list: with n_demonstrations=2 its default flow would be one
    trained on those two (minutes), where a list leaves it the bundled pretrained flow."""
    if method == "slil":
        return {"demonstrations": load_demonstrations(env_id, n=2)}
    return {"n_demonstrations": 2}


def _round_trip(method, env_id, tmp_path, steps=128, **extra):
    learner = make_learner(method, env_id, seed=0, device="cpu", **_demonstrations(method, env_id), **TINY[method],
                           **extra)
    assert learner.learn(steps) is learner
    path = tmp_path / f"{method}.zip"
    learner.save(path)
    loaded = load_learner(method, path, device="cpu")
    obs = _observations(env_id)
    expected, _ = learner.predict(obs, deterministic=True)
    got, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(expected, got)  # bitwise
    return learner, loaded


def test_unknown_method_lists_the_known_ones():
    with pytest.raises(SLILInputError, match="unknown method 'gial'; known: " + ", ".join(METHODS)) as info:
        make_learner("gial", "CartPole-v1")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("method", ["bc", "slil", "gail", "kde", "dril", "pwil_ppo"])
def test_demonstrations_of_another_env_are_refused(method):
    reacher = load_demonstrations("sb3_slil/Reacher1-v0", n=1)
    with pytest.raises(SLILInputError, match=r"shape \(8,\).*\(4,\)"):
        make_learner(method, "CartPole-v1", demonstrations=reacher, device="cpu", **TINY[method])
    # same spaces, another task: refused by its env id
    with pytest.raises(SLILInputError, match="made for sb3_slil/Reacher2-v0, not sb3_slil/Reacher1-v0"):
        make_learner(method, "sb3_slil/Reacher1-v0", demonstrations="sb3_slil/Reacher2-v0", device="cpu",
                     **TINY[method])



@pytest.mark.parametrize("seed", ["x", -1, 1.5, True, 2 ** 32])
def test_a_bad_seed_is_refused_by_name(seed):
    with pytest.raises(SLILInputError, match=r"^seed must be an integer in \[0, 2\*\*32\) or None, got "):
        make_learner("bc", "CartPole-v1", seed=seed, device="cpu", **TINY["bc"])


def test_a_list_of_box_actions_outside_the_env_s_bounds_is_refused():
    """Issue 28 §4: a list records no env id, so beyond its shapes its actions' bounds are what can be checked."""
    from imitation.data.types import TrajectoryWithRew

    trajectories = load_demonstrations("sb3_slil/Reacher1-v0", n=2)
    first, second = trajectories
    scaled = [first, TrajectoryWithRew(obs=second.obs, acts=second.acts * 4, infos=None, terminal=second.terminal,
                                       rews=second.rews)]
    with pytest.raises(SLILInputError, match=r"^demonstrations: trajectory 1 field 'acts' has \d+ of \d+ "
                                             r"coordinates outside the env's action bounds \[-1, 1\]$"):
        make_learner("bc", "sb3_slil/Reacher1-v0", demonstrations=scaled, device="cpu", **TINY["bc"])


@pytest.mark.parametrize("method", list(METHODS))
def test_every_learner_evaluates_through_the_one_evaluation(method):
    """The runner's evaluation takes any learner the same way: its predict and its VecNormalize."""
    from sb3_slil.experts.evaluation import evaluate_learner

    env_id = "sb3_slil/Reacher1-v0" if method == "pwil" else "CartPole-v1"
    learner = make_learner(method, env_id, seed=0, device="cpu", **_demonstrations(method, env_id), **TINY[method])
    result = evaluate_learner(learner, env_id, 1, 10_000, learner.get_vec_normalize_env())
    assert np.isfinite(result["scaled_return"])


@pytest.mark.parametrize("method", ["bc", "gail"])
def test_imitation_s_learners_log_to_tensorboard(method, tmp_path):
    learner = make_learner(method, "CartPole-v1", n_demonstrations=2, device="cpu", tensorboard_log=str(tmp_path),
                           **TINY[method])
    learner.learn(64)
    assert list((tmp_path / method).rglob("events.out.tfevents*"))

# ------------------------------------------------------------------------------------------------- slil
@pytest.mark.parametrize("env_id", TASKS)
def test_slil_round_trip(env_id, tmp_path):
    from sb3_slil import SLIL

    learner, loaded = _round_trip("slil", env_id, tmp_path)
    assert isinstance(learner, SLIL) and isinstance(loaded, SLIL) and learner.num_timesteps > 0


def test_slil_takes_the_task_s_slil_yml_entry():
    env_id = "sb3_slil/Reacher1-v0"
    learner = make_learner("slil", env_id, device="cpu", **_demonstrations("slil", env_id),
                           **{**PPO_TINY, "lambda_gate": 3})
    assert learner.lambda_gate == 3 and learner.get_vec_normalize_env() is not None  # slil.yml normalizes


# ------------------------------------------------------------------------------------------------- bc
@pytest.mark.parametrize("env_id", TASKS)
def test_bc_round_trip_spends_no_env_steps(env_id, tmp_path):
    learner, loaded = _round_trip("bc", env_id, tmp_path, steps=10**6)
    assert learner.num_timesteps == 0 and learner.epochs_trained == 2 and 1 <= learner.best_epoch <= 2
    assert loaded.best_val_loss == learner.best_val_loss


def test_bc_keeps_the_best_validation_epoch():
    learner = make_learner("bc", "CartPole-v1", n_demonstrations=2, device="cpu", **TINY["bc"])
    losses = []
    learner.learn(0, callback=lambda: losses.append(learner.validation_loss()))
    assert learner.n_train_pairs == int(0.7 * (learner.n_train_pairs + learner.n_val_pairs))
    assert learner.validation_loss() == pytest.approx(min(losses)) == pytest.approx(learner.best_val_loss)
    assert learner.best_epoch == int(np.argmin(losses)) + 1


# ------------------------------------------------------------------------------------------------- gail
@pytest.mark.parametrize("env_id", [*TASKS, "Hopper-v4"])  # Hopper: episodes of varying length
def test_gail_round_trip(env_id, tmp_path):
    learner, loaded = _round_trip("gail", env_id, tmp_path)
    assert learner.num_timesteps == loaded.num_timesteps == 128
    if env_id != "CartPole-v1":  # slil.yml normalizes MuJoCo observations: the statistics travel with the zip
        np.testing.assert_array_equal(learner.get_vec_normalize_env().obs_rms.mean,
                                      loaded.get_vec_normalize_env().obs_rms.mean)


def test_gail_round_trip_keeps_the_return_statistics(tmp_path):
    """With norm_reward the return statistics scale the reward the generator trains on: a saved and loaded GAIL
    must go on with them, not start them over (the zip kept the observation statistics only before)."""
    learner, loaded = _round_trip("gail", "sb3_slil/Reacher1-v0", tmp_path,
                                  normalize={"norm_obs": True, "norm_reward": True})
    saved, got = learner.get_vec_normalize_env().ret_rms, loaded.get_vec_normalize_env().ret_rms
    assert saved.count > 1 and saved.var != 1.0  # 128 steps of returns were seen
    assert (got.mean, got.var, got.count) == (saved.mean, saved.var, saved.count)


def test_gail_learns_at_least_the_steps_asked_as_sb3_does():
    """Rounds of 64 steps: 100 asked gives 128 (the last round completes), not 64; a runner chunk of N steps then
    ends at or past N and leaves no one-round remainder for an extra evaluation."""
    learner = make_learner("gail", "CartPole-v1", n_demonstrations=2, device="cpu", **TINY["gail"])
    assert learner.learn(100).num_timesteps == 128
    assert learner.learn(64).num_timesteps == 192



def test_gail_rounds_of_gen_train_timesteps_survive_save_and_load(tmp_path):
    """A round of 256 generator steps (4 PPO rollouts of 64) before each discriminator update, as imitation's
    tuned settings space them; the setting travels with the zip."""
    learner = make_learner("gail", "CartPole-v1", n_demonstrations=2, device="cpu", gen_train_timesteps=256,
                           **TINY["gail"])
    rounds = []
    learner.learn(300, callback=rounds.append)
    assert learner.num_timesteps == 512 and rounds == [0, 1]  # two rounds of 256, not five of 64
    learner.save(tmp_path / "gail.zip")
    assert load_learner("gail", tmp_path / "gail.zip", device="cpu").trainer.gen_train_timesteps == 256


def test_gail_discriminator_sees_raw_states():
    """Behind VecNormalize, every state the discriminator scores is a raw env state or a demonstration state."""
    import torch
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

    class RecordRaw(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.seen = []

        def reset(self):
            obs = self.venv.reset()
            self.seen.extend(obs)
            return obs

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            self.seen.extend(obs)
            self.seen.extend(info["terminal_observation"] for info in infos if "terminal_observation" in info)
            return obs, rewards, dones, infos

    env_id = "sb3_slil/Reacher1-v0"
    recorder = RecordRaw(make_vec_env(env_id, n_envs=1, seed=0))
    venv = VecNormalize(recorder, norm_reward=False)
    learner = make_learner("gail", venv, n_demonstrations=2, device="cpu", **TINY["gail"])
    scored = []
    learner.reward_net.register_forward_pre_hook(lambda module, args: scored.append(args[0].detach().clone()))
    learner.learn(128)
    states = torch.cat(scored).numpy().astype(np.float32)
    expert = np.concatenate([t.obs for t in load_demonstrations(env_id, n=2)]).astype(np.float32)
    raw = {row.tobytes() for row in np.asarray(recorder.seen, dtype=np.float32)}
    demo = {row.tobytes() for row in expert}
    assert all(row.tobytes() in raw | demo for row in states)
    assert sum(row.tobytes() in raw for row in states) > 64 and sum(row.tobytes() in demo for row in states) > 64
    normalized = {row.tobytes() for row in venv.normalize_obs(np.asarray(recorder.seen)).astype(np.float32)}
    assert not any(row.tobytes() in normalized for row in states)


# ------------------------------------------------------------------------------------------------- kde
@pytest.mark.parametrize("env_id", TASKS)
def test_kde_round_trip(env_id, tmp_path):
    from sb3_slil.baselines.kde import KDESLIL, KDEStateDensity

    learner, loaded = _round_trip("kde", env_id, tmp_path)
    assert isinstance(learner, KDESLIL) and isinstance(learner.reward_wrapper.reward_fn.flow, KDEStateDensity)
    assert learner.num_timesteps == 128


def test_kde_density_is_imitation_s_in_raw_coordinates():
    from sb3_slil.baselines.kde import KDEStateDensity
    from sb3_slil.rewards import DensityReward

    env_id = "sb3_slil/Reacher1-v0"
    env = gym.make(env_id)
    states = np.concatenate([t.obs for t in load_demonstrations(env_id, n=2)]).astype(np.float32)
    density = KDEStateDensity(states, env.observation_space, env.action_space, env_id)
    acts = np.zeros((5, *env.action_space.shape), dtype=np.float32)
    imitation_score = density.density(states[:5], acts, states[:5], np.zeros(5))  # one state at a time
    log_det = np.log(density.density._scaler.scale_).sum()
    np.testing.assert_allclose(density.log_prob(states[:5]), imitation_score - log_det, rtol=1e-5)
    # SLIL's reward reads it like a calibrated flow: expert states near 1, states far off them at the floor
    reward = DensityReward(density)
    far = states[:64] + 10 * states.std(0)
    assert np.median(reward(states)) > 1.0 and np.all(reward(far) == reward.floor)


def test_kde_set_env_keeps_its_density():
    from stable_baselines3.common.env_util import make_vec_env

    learner = make_learner("kde", "CartPole-v1", n_demonstrations=2, device="cpu", **TINY["kde"])
    density = learner.reward_wrapper.reward_fn.flow
    learner.set_env(learner.get_env())
    assert learner.reward_wrapper.reward_fn.flow is density
    learner.set_env(make_vec_env("CartPole-v1", n_envs=1))  # a fresh env gets a density of its own
    assert learner.reward_wrapper.reward_fn.flow is not density


def test_kde_takes_no_flow():
    with pytest.raises(SLILInputError, match="flow= is not taken"):
        make_learner("kde", "CartPole-v1", flow="CartPole-v1", device="cpu", **TINY["kde"])


# ------------------------------------------------------------------------------------------------- dril
@pytest.mark.parametrize("env_id", TASKS)
def test_dril_round_trip(env_id, tmp_path):
    learner, loaded = _round_trip("dril", env_id, tmp_path)
    assert loaded.cost_threshold == learner.cost_threshold is not None
    obs, acts = learner._expert_obs[:32], learner._expert_acts[:32]
    np.testing.assert_array_equal(loaded.ensemble.cost(obs, acts), learner.ensemble.cost(obs, acts))


@pytest.mark.parametrize("env_id, far_penalized", [("sb3_slil/Reacher1-v0", 0.8), ("CartPole-v1", 0.1)])
def test_dril_reward_is_plus_one_on_expert_pairs_and_minus_one_far_from_them(env_id, far_penalized):
    """+1 on 98% of the expert pairs (the quantile is theirs); −1 on most random pairs far from them.  CartPole's
    members all learn 'push towards the lean', which extrapolates alike far from the data, so they agree there
    more often than Reacher's do (the share of −1 is still many times the expert pairs' 2%)."""
    learner = make_learner("dril", env_id, n_demonstrations=2, device="cpu", **{**TINY["dril"],
                                                                              "ensemble_epochs": 10})
    learner.learn(64)
    expert = learner.dril_reward(learner._expert_obs, learner._expert_acts)
    assert set(np.unique(expert)) <= {-1.0, 1.0} and (expert == 1).mean() >= 0.97
    rng = np.random.default_rng(0)
    mean, std = learner._expert_obs.mean(0), learner._expert_obs.std(0)
    far = (mean + std * rng.uniform(-10, 10, size=(1000, len(mean)))).astype(np.float32)
    learner.action_space.seed(0)
    actions = np.stack([learner.action_space.sample() for _ in range(len(far))])
    assert (learner.dril_reward(far, actions) == -1).mean() >= far_penalized


def test_dril_bc_step_follows_every_ppo_minibatch_step():
    learner = make_learner("dril", "CartPole-v1", n_demonstrations=2, device="cpu", **TINY["dril"])
    learner.learn(64)
    steps = []
    step = learner.policy.optimizer.step
    learner.policy.optimizer.step = lambda *a, **k: (steps.append(1), step(*a, **k))[1]
    learner.train()  # on the rollout learn() left
    recorded = learner.logger.name_to_value
    minibatches = PPO_TINY["n_epochs"] * (PPO_TINY["n_steps"] // PPO_TINY["batch_size"])
    assert recorded["train/bc_steps"] == minibatches and len(steps) == 2 * minibatches  # PPO's, then BC's
    assert np.isfinite(recorded["train/bc_loss"])


def test_dril_reward_wrapper_sits_beneath_vecnormalize():
    from sb3_slil.baselines.dril import VecDRILReward

    learner = make_learner("dril", "sb3_slil/Reacher1-v0", n_demonstrations=2, device="cpu", **TINY["dril"])
    normalizer = learner.get_vec_normalize_env()
    assert normalizer is not None and isinstance(normalizer.venv, VecDRILReward)


# ------------------------------------------------------------------------------------------------- pwil
@pytest.mark.parametrize("method, env_id", [("pwil_ppo", "CartPole-v1"), ("pwil_ppo", "Hopper-v4"),
                                            ("pwil", "sb3_slil/Reacher1-v0")])
def test_pwil_round_trip(method, env_id, tmp_path):
    learner, _ = _round_trip(method, env_id, tmp_path, steps=256)
    assert learner.num_timesteps == 256


def test_pwil_with_sac_refuses_discrete_actions():
    with pytest.raises(SLILInputError, match="needs Box actions.*use pwil_ppo"):
        make_learner("pwil", "CartPole-v1", device="cpu", **TINY["pwil"])


def test_pwil_with_sac_starts_from_a_replay_buffer_of_expert_transitions_at_the_top_reward():
    """The paper's reference code prefills D4PG's replay with expert transitions at reward α: the critic must see
    where PWIL's reward is before the agent finds it."""
    from imitation.data.types import TrajectoryWithRew

    full, other = load_demonstrations("Walker2d-v4", n=2)
    # one of each kind: a full-length demonstration and one that ended by termination (cut here at step 661)
    fallen = TrajectoryWithRew(obs=other.obs[:662], acts=other.acts[:661], infos=None, terminal=True,
                               rews=other.rews[:661])
    trajectories = [full, fallen]
    n = sum(len(t.acts) for t in trajectories) + 10  # one full pass, then the first 10 again
    learner = make_learner("pwil", "Walker2d-v4", demonstrations=trajectories, device="cpu",
                           **dict(TINY["pwil"], buffer_size=n + 100, expert_transitions=n))
    buffer = learner.replay_buffer
    assert buffer.size() == n
    obs = np.concatenate([t.obs[:-1] for t in trajectories])
    next_obs = np.concatenate([t.obs[1:] for t in trajectories])
    order = np.r_[np.arange(len(obs)), np.arange(10)]
    np.testing.assert_allclose(buffer.observations[:n, 0], obs[order], rtol=1e-6)
    np.testing.assert_allclose(buffer.next_observations[:n, 0], next_obs[order], rtol=1e-6)
    acts = np.concatenate([t.acts for t in trajectories])[order]
    np.testing.assert_allclose(buffer.actions[:n, 0], learner.policy.scale_action(acts), rtol=1e-6)
    assert np.all(buffer.rewards[:n] == 5.0)
    # only a demonstration shorter than the time limit ended by termination; a full one bootstraps
    ends = np.cumsum([len(t.acts) for t in trajectories]) - 1
    expected = np.zeros(n, dtype=bool)
    for end, t in zip(ends, trajectories, strict=True):
        expected[end] = len(t.acts) < 1000
    np.testing.assert_array_equal(buffer.dones[:n, 0].astype(bool), expected)
    assert make_learner("pwil", "Walker2d-v4", n_demonstrations=2, device="cpu",
                        **dict(TINY["pwil"], expert_transitions=0)).replay_buffer.size() == 0
    with pytest.raises(SLILInputError, match=r"expert_transitions=2000 does not fit the replay buffer \("):
        make_learner("pwil", "Walker2d-v4", n_demonstrations=2, device="cpu",
                     **dict(TINY["pwil"], expert_transitions=2000))
    with pytest.raises(SLILInputError, match="expert_transitions must be an integer >= 0, got -1"):
        make_learner("pwil", "Walker2d-v4", device="cpu", **dict(TINY["pwil"], expert_transitions=-1))


def _greedy_reference(atoms, weights, x, mass):
    """The coupling step of the paper's Alg. 1, one nearest atom at a time."""
    cost = 0.0
    while mass > 1e-15 and weights.max() > 1e-15:
        d = np.where(weights > 1e-15, np.linalg.norm(atoms - x, axis=1), np.inf)
        j = int(np.argmin(d))
        moved = min(mass, weights[j])
        cost, mass, weights[j] = cost + moved * d[j], mass - moved, weights[j] - moved
    return cost if mass <= 1e-12 else np.inf


def test_pwil_coupling_spends_each_expert_atom_once_per_episode():
    from sb3_slil.baselines.pwil import PWILRewarder

    rng = np.random.default_rng(0)
    atoms = rng.normal(size=(7, 3))
    rewarder = PWILRewarder(atoms, horizon=5)
    weights = np.full(7, 1 / 7)
    for _ in range(5):  # an episode of T steps uses up exactly the expert's weight, never an atom's twice
        x = rng.normal(size=3)
        expected = _greedy_reference(atoms, weights, x, 1 / 5)
        assert rewarder.cost(x) == pytest.approx(expected)
        np.testing.assert_allclose(rewarder.weights, weights, atol=1e-12)
        assert (rewarder.weights >= 0).all() and (rewarder.weights <= 1 / 7 + 1e-15).all()
    assert rewarder.weights.sum() == pytest.approx(0, abs=1e-12)
    assert rewarder.reward(atoms[0]) == 0.0  # a step beyond T has nothing left to couple to
    rewarder.reset()
    np.testing.assert_allclose(rewarder.weights, 1 / 7)


def test_pwil_reward_falls_with_distance_from_the_expert():
    from sb3_slil.baselines.pwil import PWILRewarder

    atoms = np.random.default_rng(1).normal(size=(1000, 4))
    rewards = []
    for distance in (0.0, 0.1, 0.5, 1.0, 3.0):
        rewarder = PWILRewarder(atoms, horizon=1000)
        rewards.append(rewarder.reward(atoms[0] + distance))
    assert rewards[0] == pytest.approx(5.0) and all(a > b for a, b in zip(rewards, rewards[1:], strict=False))


def test_pwil_rewarders_restart_at_each_env_s_episode_end():
    learner = make_learner("pwil_ppo", "CartPole-v1", n_demonstrations=2, device="cpu", **TINY["pwil_ppo"])
    wrapper = learner.reward_wrapper
    venv = learner.env
    venv.reset()
    spent = []
    for _ in range(300):
        _, _, dones, infos = venv.step(np.array([venv.action_space.sample()]))
        spent.append(1 - wrapper.rewarders[0].weights.sum())
        if dones[0]:
            assert spent[-1] == pytest.approx(0, abs=1e-9)  # restored for the next episode
            assert "original_env_rew" in infos[0]
    assert max(spent) > 0


# ------------------------------------------------------------------------------------------------- RL-Zoo
def test_ppo_based_baselines_are_registered_in_rl_zoo_on_import():
    import subprocess
    import sys

    code = ("from rl_zoo3.utils import ALGOS\n"
            "from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER\n"
            "names = ('dril', 'kde', 'pwil_ppo')\n"
            "print(*(ALGOS[n].__name__ for n in names), all(n in HYPERPARAMS_SAMPLER for n in names))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "DRIL KDESLIL PWILPPO True", out.stderr[-2000:]


@pytest.mark.parametrize("algo", ["dril", "pwil_ppo"])
def test_baseline_yml_has_slil_s_ppo_settings_for_every_task(algo):
    """dril.yml and pwil_ppo.yml repeat slil.yml's PPO settings (RL-Zoo reads one file per algo): they must not
    drift apart, and their other keys must be the algorithm's own arguments."""
    import inspect
    from pathlib import Path

    from stable_baselines3 import PPO

    from sb3_slil.baselines.common import ppo_settings
    from sb3_slil.baselines.dril import DRIL
    from sb3_slil.baselines.pwil import _PWILSetup
    from sb3_slil.common.zoo_config import zoo_config
    from sb3_slil.tasks import TASK_IDS
    from sb3_slil.zoo import CONFIGS

    assert (Path(__file__).resolve().parent.parent / "hyperparams" / f"{algo}.yml").read_text() == \
        CONFIGS[algo].read_text()
    init = {"dril": DRIL.__init__, "pwil_ppo": _PWILSetup.__init__}[algo]  # PWIL's own arguments
    own = set(inspect.signature(init).parameters) - set(inspect.signature(PPO.__init__).parameters)
    for env_id in TASK_IDS:
        config = zoo_config(CONFIGS[algo], env_id)
        ppo_part = {k: v for k, v in config.algo_kwargs.items() if k not in own}
        slil_ppo, n_envs, normalize = ppo_settings(env_id, {})
        assert ppo_part == slil_ppo and config.n_envs == n_envs and config.normalize_kwargs == normalize, env_id
        assert set(config.algo_kwargs) - set(ppo_part) <= own


def test_rl_zoo_trains_dril_and_enjoys_it(tmp_path):
    import subprocess
    import sys

    from sb3_slil.baselines.dril import DRIL
    from sb3_slil.zoo import CONFIGS

    logs = tmp_path / "logs"
    train = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", "--algo", "dril", "--env", "CartPole-v1", "-n", "128", "-f",
         str(logs), "--eval-freq", "-1", "-params", "n_envs:2", "n_steps:32", "n_demonstrations:2",
         "ensemble_epochs:2", "policy_kwargs:dict(net_arch=[16])"],
        capture_output=True, text=True, timeout=300)
    assert train.returncode == 0, train.stdout[-2000:] + train.stderr[-2000:]
    assert f"Loading hyperparameters from: {CONFIGS['dril']}" in train.stdout
    model = DRIL.load(logs / "dril" / "CartPole-v1_1" / "CartPole-v1.zip", device="cpu")
    assert model.num_timesteps == 128 and model.cost_threshold is not None
    enjoy = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "dril", "--env", "CartPole-v1", "-f", str(logs), "-n",
         "20", "--no-render"], capture_output=True, text=True, timeout=300)
    assert enjoy.returncode == 0, enjoy.stdout[-2000:] + enjoy.stderr[-2000:]


def test_env_settings_describe_the_vecenv_make_learner_builds():
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_slil.baselines import env_settings

    n_envs, normalize = env_settings("dril", "Walker2d-v4")
    assert (n_envs, normalize) == (1, {"norm_obs": True, "norm_reward": False, "gamma": 0.99})
    learner = make_learner("dril", "Walker2d-v4", n_demonstrations=2, device="cpu", **TINY["dril"])
    assert isinstance(learner.get_env(), VecNormalize) and learner.get_env().num_envs == n_envs
    assert env_settings("slil", "sb3_slil/Reacher4-v0", n_envs=2) == (2, {"norm_obs": True, "norm_reward": False,
                                                                         "gamma": 0.99})
    assert env_settings("bc", "Walker2d-v4") == (1, None)
    assert env_settings("gpril", "Walker2d-v4", n_envs=3) == (3, None)
    with pytest.raises(SLILInputError, match="known:"):
        env_settings("walk", "Walker2d-v4")


def test_policy_kwargs_may_be_written_as_rl_zoo_writes_them(tmp_path):
    """A sweep's overrides are JSON, so an activation comes as RL-Zoo's string, read without eval."""
    import torch

    learner = make_learner("gail", "CartPole-v1", n_demonstrations=2, device="cpu",
                           **dict(TINY["gail"], policy_kwargs="dict(net_arch=[8], activation_fn=nn.ReLU)"))
    assert learner.gen_algo.policy.activation_fn is torch.nn.ReLU
    learner.save(tmp_path / "gail.zip")
    assert load_learner("gail", tmp_path / "gail.zip", device="cpu").gen_algo.policy.activation_fn is torch.nn.ReLU
    with pytest.raises(SLILInputError, match="unsupported expression"):
        make_learner("gail", "CartPole-v1", n_demonstrations=2, device="cpu",
                     **dict(TINY["gail"], policy_kwargs="dict(x=__import__('os').system('true'))"))


def test_every_consumer_reads_the_one_registry():
    """make_learner's methods, RL-Zoo's algorithms, configs and samplers, and the comparison's methods and costs
    all come from sb3_slil.baselines.registry; each zoo config names only that method's or its learner's keys."""
    from runner.experiments import comparison
    from sb3_slil.baselines import registry
    from sb3_slil.zoo import ALGORITHMS, CONFIGS, SAMPLERS

    assert list(METHODS) == list(registry.METHODS) == list(comparison.METHODS)
    assert comparison.COST == {name: m.cost for name, m in registry.METHODS.items()}
    trained_by_zoo = {name for name, m in registry.METHODS.items() if m.zoo_config is not None}
    assert set(ALGORITHMS) == set(CONFIGS) == set(SAMPLERS) == trained_by_zoo
    assert {"slil", "dril", "kde", "pwil_ppo", "pwil"} == trained_by_zoo  # the SB3 algorithms
    for name in trained_by_zoo:
        assert CONFIGS[name].is_file() and registry.METHODS[name].learner_class().__name__ == ALGORITHMS[name][1]


def test_rl_zoo_trains_pwil_with_sac(tmp_path):
    import subprocess
    import sys

    from sb3_slil.baselines.pwil import PWILSAC
    from sb3_slil.zoo import CONFIGS

    logs = tmp_path / "logs"
    train = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", "--algo", "pwil", "--env", "sb3_slil/Reacher1-v0", "-n", "200",
         "-f", str(logs), "--eval-freq", "-1", "-params", "n_demonstrations:2", "expert_transitions:100",
         "learning_starts:50", "buffer_size:1000", "batch_size:32", "policy_kwargs:dict(net_arch=[16])"],
        capture_output=True, text=True, timeout=300)
    assert train.returncode == 0, train.stdout[-2000:] + train.stderr[-2000:]
    assert f"Loading hyperparameters from: {CONFIGS['pwil']}" in train.stdout
    model = PWILSAC.load(next(logs.glob("pwil/*/*.zip")), device="cpu")  # the safe load of a zoo-trained model
    assert model.num_timesteps == 200 and model.expert_transitions == 100
