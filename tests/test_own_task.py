"""Your own task: SLIL and every baseline on an env and demonstrations the package does not ship (Pendulum-v1).

The demonstrations are made here, by a uniform random policy (a few short episodes): these tests check that the
path works end to end — inputs accepted, the flow fitted once and cached, learning, saving and loading, RL-Zoo,
the CLIs and each refusal — not how well anything imitates.  Fits use tiny settings (``flow_kwargs``).  How well
SLIL imitates a real expert on this path is the expensive test at the end (``benchmarks/own_task.py``).
"""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from imitation.data import rollout
from imitation.data.types import TrajectoryWithRew
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_slil import SLIL
from sb3_slil.common.errors import SLILInputError
from sb3_slil.experts.demonstrations import save_demonstrations

ENV = "Pendulum-v1"
#: a flow fit of a second or two: what these tests need of it is that it happens once
TINY_FLOW = {"n_iterations": 10, "hidden_dims": [16], "eval_every": 5, "progress_bar": False}
PPO_TINY = dict(n_steps=64, batch_size=64, n_epochs=1, policy_kwargs={"net_arch": [16]}, device="cpu")


def _random_trajectories(n=4, seed=0, horizon=50):
    venv = DummyVecEnv([lambda: gym.wrappers.TimeLimit(gym.make(ENV).unwrapped, horizon)])
    venv.seed(seed)
    venv.action_space.seed(seed)
    trajectories = rollout.generate_trajectories(None, venv, rollout.make_sample_until(min_episodes=n),
                                                 rng=np.random.default_rng(seed))
    venv.close()
    # Pendulum's spec stays on the wrapped env's unwrapped one; the trajectories are plain arrays either way
    return list(trajectories)[:n]


@pytest.fixture(scope="module")
def trajectories():
    return _random_trajectories()


@pytest.fixture
def demos_npz(tmp_path, trajectories):
    return save_demonstrations(tmp_path / "demos.npz", ENV, trajectories, [-1] * len(trajectories), seed=0)


def _count_fits(monkeypatch):
    from sb3_slil.flows.dcnf import DCNF

    calls = []
    fit = DCNF.fit

    def counting(self, *args, **kwargs):
        calls.append(len(args[0]) if args else None)
        return fit(self, *args, **kwargs)

    monkeypatch.setattr(DCNF, "fit", counting)
    return calls


# ------------------------------------------------------------------------------------------------ SLIL itself
def test_slil_fits_caches_learns_saves_and_loads(trajectories, tmp_path, monkeypatch, capsys, no_unpickling):
    from sb3_slil.common.paths import cache_dir

    fits = _count_fits(monkeypatch)
    model = SLIL("MlpPolicy", ENV, demonstrations=trajectories, flow_kwargs=TINY_FLOW, **PPO_TINY)
    out = capsys.readouterr().out
    assert fits == [sum(len(t.obs) for t in trajectories)]  # every state, the last observations included
    line = [row for row in out.splitlines() if "fitted a DCNF" in row]
    assert len(line) == 1 and "Pendulum-v1 has no bundled flow" in line[0] and " s: held-out log-likelihood" \
        in line[0] and "calibrated" in line[0], out
    cached = list((cache_dir() / "flows" / "fitted").glob("Pendulum-v1-*.zip"))
    assert len(cached) == 1 and str(cached[0]) in line[0]
    flow = model.reward_wrapper.reward_fn.flow
    assert flow.env_id == ENV and flow.calibration and np.isfinite(flow.training_summary["best_val_log_prob"])

    again = SLIL("MlpPolicy", ENV, demonstrations=trajectories, flow_kwargs=TINY_FLOW, **PPO_TINY)
    assert len(fits) == 1, "the second construction fitted again"
    assert "reusing the DCNF fitted before" in capsys.readouterr().out
    states = np.concatenate([t.obs for t in trajectories]).astype(np.float32)
    np.testing.assert_array_equal(again.reward_wrapper.reward_fn.flow.log_prob(states), flow.log_prob(states))

    SLIL("MlpPolicy", ENV, demonstrations=trajectories, flow_kwargs={**TINY_FLOW, "seed": 1}, **PPO_TINY)
    assert len(fits) == 2  # other settings, another fingerprint: fitted anew

    model.learn(256)
    path = tmp_path / "slil_pendulum.zip"
    model.save(path)
    loaded = SLIL.load(path, device="cpu")  # the safe load: no_unpickling makes any unpickling fail
    assert loaded.flow_kwargs == TINY_FLOW
    obs = states[:16]
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0],
                                  loaded.predict(obs, deterministic=True)[0])
    # with an env, the demonstrations must be named again (they stay out of the zip); the cached flow is reused
    resumed = SLIL.load(path, env=make_vec_env(ENV), device="cpu", demonstrations=trajectories)
    assert len(fits) == 2
    resumed.learn(64)


def test_slil_takes_the_npz_and_an_imitation_folder(trajectories, demos_npz, tmp_path, no_unpickling):
    from imitation.data import serialize

    folder = tmp_path / "imitation_demos"
    serialize.save(folder, trajectories)
    from_npz = SLIL("MlpPolicy", ENV, demonstrations=str(demos_npz), flow_kwargs=TINY_FLOW, **PPO_TINY)
    from_folder = SLIL("MlpPolicy", ENV, demonstrations=str(folder), flow_kwargs=TINY_FLOW, **PPO_TINY)
    np.testing.assert_allclose(from_npz._expert_obs, from_folder._expert_obs, rtol=1e-6)
    np.testing.assert_allclose(from_npz._expert_acts, from_folder._expert_acts, rtol=1e-6)


def test_a_vecenv_without_an_id_and_a_fitted_flow_zip(trajectories, tmp_path):
    from gymnasium.envs.classic_control.pendulum import PendulumEnv

    from sb3_slil.flows.fitted import fit_for_demonstrations

    venv = DummyVecEnv([lambda: gym.wrappers.TimeLimit(PendulumEnv(), 200)])  # not made by gym.make: no id
    model = SLIL("MlpPolicy", venv, demonstrations=trajectories, flow_kwargs=TINY_FLOW, **PPO_TINY)
    assert model.reward_wrapper.reward_fn.flow.env_id is None
    flow = fit_for_demonstrations(trajectories, ENV, TINY_FLOW, device="cpu", log=None)
    flow.save(tmp_path / "flow.zip")
    SLIL("MlpPolicy", ENV, demonstrations=trajectories, flow=str(tmp_path / "flow.zip"), **PPO_TINY).learn(64)
    with pytest.warns(UserWarning, match="flow= is given, so flow_kwargs .* is not used"):
        SLIL("MlpPolicy", ENV, demonstrations=trajectories, flow=flow, flow_kwargs=TINY_FLOW, **PPO_TINY)


# ------------------------------------------------------------------------------------------------ refusals
def test_no_demonstrations_for_an_unshipped_env_says_what_to_pass():
    with pytest.raises(SLILInputError, match="Pendulum-v1 is not one of the paper's tasks.*pass demonstrations="
                                             ".*imitation.data.serialize.save") as info:
        SLIL("MlpPolicy", ENV, **PPO_TINY)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("space, match", [
    (gym.spaces.Dict({"position": gym.spaces.Box(-1, 1, (2,))}),
     "Dict observations.*flat Box.*FlattenObservation"),
    (gym.spaces.Box(0, 255, (32, 32, 3), np.uint8),
     r"image observations \(Box of shape \(32, 32, 3\)\).*flat Box"),
])
def test_dict_and_image_observations_are_refused_in_one_line(space, match, trajectories):
    from sb3_slil.baselines import METHODS, make_learner

    class Odd(gym.Env):
        observation_space, action_space = space, gym.spaces.Box(-2, 2, (1,), np.float32)

        def reset(self, *, seed=None, options=None):
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 0.0, False, False, {}

    with pytest.raises(SLILInputError, match=match) as info:
        SLIL("MlpPolicy", DummyVecEnv([Odd]), demonstrations=trajectories, **PPO_TINY)
    assert "\n" not in str(info.value)
    for method in METHODS:
        with pytest.raises(SLILInputError, match=match):
            make_learner(method, DummyVecEnv([Odd]), demonstrations=trajectories, device="cpu")


def test_a_demonstration_file_of_other_shapes_is_refused(tmp_path):
    wrong = [TrajectoryWithRew(obs=np.zeros((6, 4), np.float32), acts=np.zeros((5, 1), np.float32), infos=None,
                               terminal=False, rews=np.zeros(5, np.float32))]
    path = save_demonstrations(tmp_path / "wrong.npz", ENV, wrong, [-1], seed=0)
    with pytest.raises(SLILInputError, match=r"wrong.npz: trajectory 0 field 'obs' has shape \(4,\) per step, but "
                                             r"Pendulum-v1's observations have shape \(3,\)") as info:
        SLIL("MlpPolicy", ENV, demonstrations=str(path), **PPO_TINY)
    assert "\n" not in str(info.value)


def test_too_few_states_to_fit_a_flow_are_refused():
    short = _random_trajectories(n=1, horizon=5)
    with pytest.raises(SLILInputError, match=r"6 states are too few to fit a flow on 3-dimensional states \(at "
                                             r"least 50\).*pass flow=") as info:
        SLIL("MlpPolicy", ENV, demonstrations=short, flow_kwargs=TINY_FLOW, **PPO_TINY)
    assert "\n" not in str(info.value)


def test_bad_flow_kwargs_are_refused(trajectories):
    with pytest.raises(SLILInputError, match="flow_kwargs: unknown key 'iterations'; known: variant"):
        SLIL("MlpPolicy", ENV, demonstrations=trajectories, flow_kwargs={"iterations": 5}, **PPO_TINY)


# ------------------------------------------------------------------------------------------------ baselines
@pytest.mark.parametrize("method", ["bc", "gail", "kde", "dril", "pwil", "pwil_ppo", "gpril", "slil"])
def test_every_method_accepts_an_unshipped_env(method, demos_npz):
    from sb3_slil.baselines import make_learner

    tiny = {
        "slil": dict(PPO_TINY, flow_kwargs=TINY_FLOW),
        "bc": dict(n_epochs=1, policy_kwargs={"net_arch": [16]}),
        "gail": dict(PPO_TINY, demo_batch_size=64, n_disc_updates_per_round=1),
        "kde": dict(PPO_TINY, lambda_gate=1),
        "dril": dict(PPO_TINY, ensemble_epochs=1),
        "pwil_ppo": PPO_TINY,
        "pwil": dict(policy_kwargs={"net_arch": [16]}, learning_starts=32, buffer_size=500, batch_size=32,
                     expert_transitions=100),
        "gpril": dict(n_steps=64, predecessor_steps=2, policy_steps=2, flow_transforms=1, predecessor_net_arch=[8],
                      policy_kwargs={"net_arch": [16]}),
    }[method]
    tiny = {k: v for k, v in tiny.items() if k != "device"}
    learner = make_learner(method, ENV, demonstrations=str(demos_npz), device="cpu", **tiny)
    learner.learn(128)


def test_ppo_settings_of_an_unshipped_env_are_slil_yml_s_default_entry():
    from sb3_slil.baselines.common import ppo_settings
    from sb3_slil.common.zoo_config import slil_config

    kwargs, n_envs, normalize = ppo_settings(ENV, {})
    default = slil_config("default")
    assert kwargs["n_steps"] == default.algo_kwargs["n_steps"] and n_envs == default.n_envs
    assert normalize == {**default.normalize_kwargs, "gamma": default.algo_kwargs["gamma"]}


# ------------------------------------------------------------------------------------------------ command lines
def test_rl_zoo_trains_slil_on_an_unshipped_env(demos_npz, tmp_path):
    logs = tmp_path / "logs"
    proc = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", "--algo", "slil", "--env", ENV, "-n", "1024", "-f", str(logs),
         "--eval-freq", "-1", "--hyperparams", f"demonstrations:'{demos_npz}'", "n_steps:256",
         "flow_kwargs:dict(n_iterations=10, hidden_dims=[16], eval_every=5)",
         "policy_kwargs:dict(net_arch=[16])"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    said = [row for row in proc.stdout.splitlines() if "has no entry in" in row]
    assert said == [f"sb3_slil: {ENV} has no entry in {_slil_yml()}: using its 'default' entry"], proc.stdout
    assert "fitted a DCNF" in proc.stdout
    model = SLIL.load(next(logs.glob("slil/Pendulum-v1_*")) / f"{ENV}.zip", device="cpu")
    assert model.num_timesteps == 1024


def _slil_yml():
    from sb3_slil.zoo import HYPERPARAMS

    return HYPERPARAMS


def _cli(module, *args, cwd=None):
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd)


def test_record_from_a_user_s_sb3_zip_and_train_a_flow_on_it(tmp_path):
    from stable_baselines3 import PPO

    from sb3_slil.experts.demonstrations import read_demonstrations
    from sb3_slil.flows.dcnf import DCNF

    expert = PPO("MlpPolicy", ENV, n_steps=64, policy_kwargs={"net_arch": [8]}, device="cpu")
    expert.save(tmp_path / "expert.zip")  # SB3's own zip: no safe description
    out = tmp_path / "demos.npz"
    args = ("record", "--env", ENV, "--expert", str(tmp_path / "expert.zip"), "--algo", "ppo", "--n-episodes", "2",
            "--out", str(out))
    refused = _cli("sb3_slil.experts", *args)
    assert refused.returncode == 2 and "--unsafe-pickle" in refused.stderr and not out.exists()
    assert refused.stderr.strip().splitlines() == [refused.stderr.strip()]
    recorded = _cli("sb3_slil.experts", *args, "--unsafe-pickle")
    assert recorded.returncode == 0, recorded.stderr
    demos = read_demonstrations(out, ENV)
    assert len(demos) == 2 and all(len(t.acts) == 200 for t in demos)

    flow_zip = tmp_path / "flow.zip"
    trained = _cli("sb3_slil.flows", "train", "--env", ENV, "--demonstrations", str(out), "--out", str(flow_zip),
                   "--iterations", "5", "--hidden", "16", "--no-progress")
    assert trained.returncode == 0, trained.stderr
    flow = DCNF.load(flow_zip, "cpu")
    assert flow.env_id == ENV and flow.dim == 3


def test_record_help_says_a_user_zip_needs_unsafe_pickle():
    proc = _cli("sb3_slil.experts", "record", "--help")
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    assert "--algo" in text and "--unsafe-pickle" in text and "saved by Stable-Baselines3 or RL-Zoo itself" in text


def test_record_on_an_unshipped_env_without_an_expert_is_one_line(tmp_path):
    proc = _cli("sb3_slil.experts", "record", "--env", ENV, "--n-episodes", "1", "--out", str(tmp_path / "d.npz"))
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("error: unknown task 'Pendulum-v1': no expert ships for it, so pass your own "
                                   "(expert=; on the command line --expert ZIP --algo ALGO)")


def test_evaluate_learner_on_an_unshipped_env_reports_raw_or_reference_scaled_return(trajectories):
    from sb3_slil.experts.evaluation import evaluate_learner

    model = SLIL("MlpPolicy", ENV, demonstrations=trajectories, flow_kwargs=TINY_FLOW, **PPO_TINY)
    raw = evaluate_learner(model, ENV, 1, seed=1000)
    assert raw["scaled_return"] is None and np.isfinite(raw["mean_return"])
    scaled = evaluate_learner(model, ENV, 1, seed=1000, reference=(-150.0, -1200.0))
    assert scaled["scaled_return"] == pytest.approx((raw["mean_return"] + 1200.0) / 1050.0)


# ------------------------------------------------------------------------------------------------ the report
def test_own_task_table_shows_rows_from_before_bc_only_joined_with_dashes():
    """``benchmarks/own_task.py``'s RESULTS table: a row on file from before the ``bc_only`` learner joined (no
    such columns, or empty ones) reads "—" there; a fresh row (numbers, not strings) fills them."""
    import own_task  # benchmarks/own_task.py (pytest's pythonpath has benchmarks/)

    shared = {"env_id": ENV, "seed": "0", "expert_steps": "10000", "slil_steps": "100000",
              "expert_return": "-130.5", "expert_std": "86.9", "random_return": "-1187.2",
              "demonstrations_return": "-155.1",
              "slil_return": "-188.0", "slil_std": "130.7", "slil_scaled": "0.946", "bc_return": "-1105.5",
              "bc_scaled": "0.077", "cpu_expert_s": "157.6", "cpu_record_s": "4.8", "cpu_stats_s": "7.3",
              "cpu_flow_s": "66.1", "cpu_slil_s": "79.0", "cpu_bc_s": "4.4", "package": "bd45be0"}
    old = {**shared, "learner_seed": "0"}
    emptied = {**shared, "learner_seed": "1", "bc_only_return": "", "bc_only_std": "", "bc_only_scaled": "",
               "cpu_bc_only_s": ""}
    fresh = {**shared, "learner_seed": 2, "slil_scaled": 0.946, "bc_only_return": -187.5, "bc_only_std": 130.1,
             "bc_only_scaled": 0.93, "cpu_bc_only_s": 47.3, "cpu_slil_s": 63.3}
    header, rule, *rows = own_task._table([old, emptied, fresh])
    columns = [c.strip() for c in header.strip("|").split("|")]
    assert len(rule.strip("|").split("|")) == len(columns)
    cells = [dict(zip(columns, (c.strip() for c in row.strip("|").split("|")), strict=True)) for row in rows]
    for row in cells[:2]:
        assert row["bc_only return"] == row["bc_only scaled"] == row["SLIL − bc_only"] == "—"
        assert row["SLIL scaled"] == "0.95" and row["CPU s: SLIL, bc_only, BC"] == "79.0, —, 4.4"
    assert cells[2]["bc_only return"] == "-187.5 ± 130.1" and cells[2]["bc_only scaled"] == "0.93"
    assert cells[2]["SLIL − bc_only"] == "+0.02" and cells[2]["CPU s: SLIL, bc_only, BC"] == "63.3, 47.3, 4.4"


# ------------------------------------------------------------------------------------------- measured (expensive)
@pytest.mark.expensive
def test_own_task_slil_reaches_0_9_of_a_user_s_expert_beside_bc(tmp_path):
    """The issue's measured claim, on the README's path: an RL-Zoo SAC expert trained here, 10 demonstrations
    recorded from its zip, a flow fitted by ``flows train --demonstrations``, then SLIL for 100k env steps; scaled
    by ``experts stats``' expert and random returns, on 50 fresh episodes from env seed 2000.  SLIL's ``bc_only``
    ablation (the same PPO learner without the density reward) and BC on the same demonstrations are reported
    beside it, not asserted (measured by ``python benchmarks/own_task.py --learner-seeds 0 1 2``: SLIL 0.946,
    0.952, 0.943, bc_only 0.946, 0.945, 0.943, BC 0.08, 0.27, 0.20).  About 6 CPU minutes, one thread (301 s
    measured before bc_only joined; bc_only took 47-63 CPU s a seed in the measurement)."""
    import resource
    import time

    import own_task  # benchmarks/own_task.py (pytest's pythonpath has benchmarks/)

    def cpu():
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        return time.process_time() + children.ru_utime + children.ru_stime

    start = cpu()
    result = own_task.run(tmp_path / "run", seed=0, learner_seeds=(0,))
    learners = result["learners"][0]
    slil, bc_only, bc = learners["slil"], learners["bc_only"], learners["bc"]
    print(f"\nown task ({own_task.ENV}): expert {result['expert']['mean']:.1f}, random "
          f"{result['random']['mean']:.1f}; "
          f"SLIL {slil['scaled_return']:.3f} ({slil['mean_return']:.1f}), bc_only (SLIL without the density "
          f"reward) {bc_only['scaled_return']:.3f} ({bc_only['mean_return']:.1f}), BC {bc['scaled_return']:.3f} "
          f"({bc['mean_return']:.1f}); CPU {cpu() - start:.0f} s ({result['cpu_s']}, SLIL {slil['cpu_s']}, "
          f"bc_only {bc_only['cpu_s']}, BC {bc['cpu_s']})")
    assert result["expert"]["mean"] > result["random"]["mean"] + 500, result  # an expert worth imitating
    assert slil["scaled_return"] >= 0.9, result
    # measured beside SLIL; the issue asks nothing of them
    assert np.isfinite(bc_only["scaled_return"]) and np.isfinite(bc["scaled_return"])
