import json
import os
import signal
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO

from sb3_slil.common.atomic import atomic_path
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.zoo_config import parse_policy_kwargs, read_zoo_entry, zoo_hyperparams_file
from sb3_slil.experts import Expert, load_expert
from sb3_slil.experts.policy import ExpertComponent, ObservationNormalizer
from sb3_slil.experts.training import ModeRun, expert_config, train_expert
from sb3_slil.tasks import get_task


def test_zoo_policy_kwargs_are_parsed_without_eval():
    import torch.nn as nn

    parsed = parse_policy_kwargs("dict(log_std_init=-1, ortho_init=False, activation_fn=nn.ReLU, "
                                 "net_arch=dict(pi=[256, 256], vf=[256, 256]))")
    assert parsed == {"log_std_init": -1, "ortho_init": False, "activation_fn": nn.ReLU,
                      "net_arch": {"pi": [256, 256], "vf": [256, 256]}}
    with pytest.raises(SLILInputError, match="unsupported expression"):
        parse_policy_kwargs("dict(x=__import__('os').system('true'))")


def test_expert_config_follows_rl_zoo():
    kwargs, n_envs, normalize, steps = expert_config(get_task("Hopper-v4"))
    zoo = read_zoo_entry(zoo_hyperparams_file("trpo"), "Hopper-v4")
    assert steps == get_task("Hopper-v4").n_timesteps == 1_100_000 and n_envs == zoo["n_envs"]  # the task's budget
    cartpole_steps = expert_config(get_task("CartPole-v1"))[3]  # a task without its own budget takes RL-Zoo's
    assert cartpole_steps == int(read_zoo_entry(zoo_hyperparams_file("trpo"), "CartPole-v1")["n_timesteps"])
    assert normalize == {"gamma": zoo["gamma"]}  # RL-Zoo gives VecNormalize the algorithm's gamma
    assert kwargs["cg_damping"] == zoo["cg_damping"] and kwargs["n_steps"] == zoo["n_steps"]
    assert "n_timesteps" not in kwargs and "normalize" not in kwargs


def _cli(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "sb3_slil.experts", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, **kwargs)


def test_killed_training_resumes_from_last_checkpoint(tmp_path):
    run_dir, out = tmp_path / "run", tmp_path / "expert"
    args = ["train", "--env", "CartPole-v1", "--run-dir", str(run_dir), "--out", str(out),
            "--checkpoint-every", "1024", "--no-progress"]
    proc = _cli(*args, "--timesteps", "1000000")
    pointer = run_dir / "mode0" / "latest"
    deadline = time.time() + 120
    while not pointer.exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    run = ModeRun(run_dir / "mode0")
    assert run.latest is not None and run.done_steps() == 0, "a kill leaves a checkpoint and no done marker"
    done_steps = int(run.latest.name.split("-")[1])
    assert done_steps >= 1024
    assert not (out / "expert.json").exists()

    budget = done_steps + 1024
    resumed = _cli(*args, "--timesteps", str(budget))
    log, _ = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, log
    assert f"resuming CartPole-v1 mode 0 from {run.latest}" in log or "resuming CartPole-v1 mode 0" in log
    assert json.loads((run.directory / "done.json").read_text())["num_timesteps"] == budget
    expert = load_expert(out)
    assert expert.model.num_timesteps == budget


def test_a_checkpoint_removes_the_ones_a_kill_left_half_written(tmp_path):
    run = ModeRun(tmp_path / "mode0")
    model = _tiny_model("CartPole-v1", 0)
    first = run.save_checkpoint(model)
    half_written = tmp_path / "mode0" / "ckpt-000000064"
    half_written.mkdir()
    (half_written / "replay_buffer.pkl").write_bytes(b"partial")  # a kill mid-save: no latest pointer to it
    model.num_timesteps = 128
    second = run.save_checkpoint(model)
    assert run.latest == second and not first.exists() and not half_written.exists()


def test_finished_run_is_not_trained_again(tmp_path, monkeypatch):
    from sb3_contrib import TRPO

    first = train_expert("CartPole-v1", tmp_path / "e", tmp_path / "r", n_timesteps=1024, progress_bar=False)
    saved = (first / "mode0.zip").read_bytes()

    def no_learning(*args, **kwargs):
        raise AssertionError("a finished run was trained again")

    monkeypatch.setattr(TRPO, "learn", no_learning)
    train_expert("CartPole-v1", tmp_path / "e", tmp_path / "r", n_timesteps=1024, progress_bar=False)
    assert (first / "mode0.zip").read_bytes() == saved
    monkeypatch.undo()
    longer = train_expert("CartPole-v1", tmp_path / "e", tmp_path / "r", n_timesteps=2048, progress_bar=False)
    assert load_expert(longer).model.num_timesteps == 2048  # a larger budget continues the finished run


def test_retraining_some_modes_keeps_what_the_manifest_says_of_the_others(tmp_path):
    out, runs = tmp_path / "e", tmp_path / "r"
    train_expert("sb3_slil/Reacher4-v0", out, runs, n_timesteps=256, seed=0, progress_bar=False)
    modes = json.loads((out / "expert.json").read_text())["modes"]
    assert [(m["n_timesteps"], m["seed"]) for m in modes] == [(256, 0), (256, 1), (256, 2), (256, 3)]
    # a manifest from before per-mode fields: its top-level budget and seed + k stand for the untrained mode
    manifest = json.loads((out / "expert.json").read_text())
    for m in manifest["modes"]:
        del m["n_timesteps"], m["seed"]
    (out / "expert.json").write_text(json.dumps(manifest))
    train_expert("sb3_slil/Reacher4-v0", out, tmp_path / "r2", n_timesteps=512, seed=10, progress_bar=False,
                 modes=[1])
    manifest = json.loads((out / "expert.json").read_text())
    assert [(m["n_timesteps"], m["seed"]) for m in manifest["modes"]] == [(256, 0), (512, 11), (256, 2), (256, 3)]
    assert (manifest["n_timesteps_per_mode"], manifest["seed"]) == (512, 10)  # this call's
    assert load_expert(out).components[1].model.num_timesteps >= 512


def test_reacher1_and_2_take_reacher4s_target_0_expert(tmp_path):
    """Target 0 is at the same place in every Reacher task and the other targets are collision-free and
    unobserved, so Reacher1/2's target-0 expert is Reacher4's (trained once, shipped once: the manifest points at
    it)."""
    from sb3_slil.experts import load_expert

    source = train_expert("sb3_slil/Reacher4-v0", tmp_path / "sb3_slil-Reacher4-v0", tmp_path / "runs4",
                          n_timesteps=256, seed=3, progress_bar=False)
    out = train_expert("sb3_slil/Reacher1-v0", tmp_path / "sb3_slil-Reacher1-v0", tmp_path / "runs1",
                       n_timesteps=512, seed=7, progress_bar=False)
    assert not list(out.glob("*.zip")) and not list(out.glob("*.npz"))  # no copy
    obs = np.random.default_rng(0).normal(size=(16, 8)).astype(np.float32)
    ours, theirs = load_expert(out).components[0], load_expert(source).components[0]
    np.testing.assert_array_equal(ours.predict(obs, deterministic=True), theirs.predict(obs, deterministic=True))
    entry = json.loads((out / "expert.json").read_text())["modes"][0]
    assert (entry["same_expert_as"], entry["same_expert_mode"]) == ("sb3_slil/Reacher4-v0", 0)
    assert (entry["n_timesteps"], entry["seed"]) == (256, 3)  # how the copied expert was trained, not this call
    assert not (tmp_path / "runs1").exists()  # nothing trained for Reacher1 itself


def test_off_policy_expert_resumes_with_its_replay_buffer(tmp_path):
    """SAC experts (Humanoid's) checkpoint their replay buffer: resumed without it, SAC would relearn from a
    nearly empty buffer."""
    from sb3_slil.common.safe_zip import load_model
    from sb3_slil.experts.storage import expert_algorithms
    from sb3_slil.experts.training import REPLAY_BUFFER, restore_replay_buffer, train_mode
    from sb3_slil.tasks import Task

    task = Task("Pendulum-v1", zoo_hyperparams="Pendulum-v1", expert_algo="sac")
    assert expert_config(task)[0]["learning_rate"] == read_zoo_entry(zoo_hyperparams_file("sac"), "Pendulum-v1")[
        "learning_rate"]  # sac.yml's entry, not trpo.yml's
    run = ModeRun(tmp_path / "mode0")
    first = train_mode(task, 0, run, 150, seed=0, checkpoint_every=100, progress_bar=False)
    assert (first / REPLAY_BUFFER).is_file()
    last = train_mode(task, 0, run, 300, seed=0, checkpoint_every=1000, progress_bar=False)
    model = load_model(expert_algorithms()["sac"], last / "model.zip", device="cpu")
    assert restore_replay_buffer(model, last)
    assert model.num_timesteps == 300 and model.replay_buffer.size() == 300  # 150 carried over + 150 new
    with np.load(last / REPLAY_BUFFER, allow_pickle=False) as arrays:  # plain arrays: nothing to unpickle
        assert arrays["observations"].shape == model.replay_buffer.observations.shape


def test_a_replay_buffer_file_that_does_not_fit_is_refused_by_name(tmp_path):
    from stable_baselines3 import SAC

    from sb3_slil.common.errors import SLILInputError
    from sb3_slil.experts.training import REPLAY_BUFFER, restore_replay_buffer, save_replay_buffer

    small = SAC("MlpPolicy", "Pendulum-v1", buffer_size=50, policy_kwargs={"net_arch": [8]}, learning_starts=10)
    small.learn(20)
    save_replay_buffer(small, tmp_path)
    other = SAC("MlpPolicy", "Pendulum-v1", buffer_size=60, policy_kwargs={"net_arch": [8]})
    with pytest.raises(SLILInputError, match="observations is float32 .50, 1, 3., the model's buffer holds"):
        restore_replay_buffer(other, tmp_path)
    (tmp_path / REPLAY_BUFFER).write_bytes(b"cut")
    with pytest.raises(SLILInputError, match="not a readable array file"):
        restore_replay_buffer(small, tmp_path)


def _tiny_model(env_id, seed):
    env = gym.make(env_id)
    return PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=seed, policy_kwargs={"net_arch": [8]})


def test_mixture_draws_a_mode_per_episode_and_keeps_it():
    models = [_tiny_model("sb3_slil/Reacher2-v0", s) for s in (0, 1)]
    expert = Expert([ExpertComponent(m) for m in models], [0.5, 0.5], seed=0)
    obs = np.zeros((64, 8), dtype=np.float32)
    starts = np.ones(64, dtype=bool)
    actions, modes = expert.predict(obs, None, starts, deterministic=True)
    assert set(modes) == {0, 1} and actions.shape == (64, 2)
    for k in (0, 1):
        own, _ = models[k].predict(obs[modes == k], deterministic=True)
        np.testing.assert_allclose(actions[modes == k], own)
    _, kept = expert.predict(obs, modes, np.zeros(64, dtype=bool), deterministic=True)
    np.testing.assert_array_equal(kept, modes)


def test_mixture_mode_frequencies_follow_probabilities():
    models = [_tiny_model("sb3_slil/Reacher4-v0", s) for s in range(2)]
    expert = Expert([ExpertComponent(m) for m in models], [0.8, 0.2], seed=1)
    _, modes = expert.predict(np.zeros((4000, 8), dtype=np.float32), None, np.ones(4000, bool))
    assert abs((modes == 0).mean() - 0.8) < 0.03


def test_normalizer_matches_vecnormalize_formula():
    norm = ObservationNormalizer(np.array([1.0, -1.0]), np.array([4.0, 0.25]), clip=10.0, epsilon=1e-8)
    np.testing.assert_allclose(norm(np.array([[3.0, 0.0]])), [[1.0, 2.0]], rtol=1e-6)


def test_bad_expert_folder_is_one_clear_line(tmp_path):
    with pytest.raises(SLILInputError, match="no expert here"):
        load_expert(tmp_path)
    (tmp_path / "expert.json").write_text("{not json")
    with pytest.raises(SLILInputError, match="malformed expert manifest"):
        load_expert(tmp_path)


def test_cli_bad_env_id_prints_one_line_and_fails():
    proc = _cli("train", "--env", "Walker3d-v9", "--no-progress")
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert out.strip().splitlines() == [out.strip()] and out.startswith("error: unknown task 'Walker3d-v9'")


def test_atomic_write_keeps_the_old_file_when_interrupted(tmp_path):
    target = tmp_path / "data.npz"
    target.write_bytes(b"good")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target, suffix=".npz") as tmp:
            tmp.write_bytes(b"half")
            raise KeyboardInterrupt
    assert target.read_bytes() == b"good"
    assert [p.name for p in tmp_path.iterdir()] == ["data.npz"]


def test_cli_help():
    out = subprocess.run([sys.executable, "-m", "sb3_slil.experts", "--help"], capture_output=True, text=True,
                         env={**os.environ}, check=True).stdout
    assert "train" in out and "record" in out and "stats" in out


def test_atomic_write_gives_ordinary_permissions(tmp_path):
    with atomic_path(tmp_path / "f.txt") as tmp:
        tmp.write_text("x")
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "f.txt").stat().st_mode & 0o777 == 0o666 & ~umask


def test_evaluate_learner_seeds_episodes_and_reports_reacher_distances():
    from sb3_slil.experts.evaluation import evaluate_learner

    expert = load_expert("sb3_slil/Reacher2-v0")
    first = evaluate_learner(expert, "sb3_slil/Reacher2-v0", 2, 1_000_000)
    again = evaluate_learner(load_expert("sb3_slil/Reacher2-v0"), "sb3_slil/Reacher2-v0", 2, 1_000_000)
    assert first == again and first["seeds"] == (1_000_000, 1_000_001) and first["mean_length"] == 50
    assert len(first["mode_frequencies"]) == 2 and 0 <= first["near_target"] <= 1
    assert first["final_distance"] < 0.05 and first["scaled_return"] > 0.8  # the expert reaches its targets


def test_stats_measures_a_training_run_from_its_latest_checkpoint(tmp_path, capsys):
    """`stats --checkpoint RUN` plays the run's latest checkpoint (its VecNormalize applied), as the expert it
    would become: a run's progress, measured by a command, while it trains."""
    from sb3_contrib import TRPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_slil.experts.__main__ import main
    from sb3_slil.experts.evaluation import play
    from sb3_slil.experts.storage import load_normalizer
    from sb3_slil.experts.training import checkpoint_expert

    venv = VecNormalize(make_vec_env("CartPole-v1", n_envs=1, seed=0))
    model = TRPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, policy_kwargs={"net_arch": [8]}).learn(128)
    run = ModeRun(tmp_path / "mode0")
    run.save_checkpoint(model)
    assert main(["stats", "--env", "CartPole-v1", "--n-episodes", "3", "--seed", "7", "--checkpoint",
                 str(run.directory)]) == 0
    measured = json.loads(capsys.readouterr().out)["expert"]
    own = Expert([ExpertComponent(model, load_normalizer(run.latest / "vecnormalize.npz"))], [1.0])
    assert measured == play(own, "CartPole-v1", 3, 7, deterministic=True)
    assert checkpoint_expert("CartPole-v1", run.latest).components[0].normalizer is not None
    assert main(["stats", "--env", "CartPole-v1", "--checkpoint", str(tmp_path / "nowhere")]) == 2
    assert "nowhere: neither a checkpoint (model.zip) nor a run folder" in capsys.readouterr().err
    assert main(["stats", "--env", "CartPole-v1", "--save", "--checkpoint", str(run.directory)]) == 2
    assert "--save writes the bundled expert's measurement" in capsys.readouterr().err


def test_play_reports_the_share_of_episodes_that_run_to_the_time_limit():
    """The experts issue's bar is stated in full-length episodes: falls must show, not hide in a mean length."""
    from sb3_slil.experts.evaluation import RandomPolicy, play

    env = gym.make("CartPole-v1")
    assert play(RandomPolicy(env.action_space, 0), "CartPole-v1", 3, seed=0)["full_length"] == 0.0
    assert play(load_expert("CartPole-v1"), "CartPole-v1", 3, seed=0)["full_length"] == 1.0


def _scripted_evaluations(monkeypatch, returns):
    """SB3's EvalCallback sees these mean returns, one per evaluation, in order (each of one episode)."""
    import stable_baselines3.common.callbacks as callbacks

    scores = iter(returns)
    monkeypatch.setattr(callbacks, "evaluate_policy", lambda *a, **k: ([next(scores)], [200]))


def test_select_best_installs_the_checkpoint_that_scored_highest_and_a_resumed_run_must_beat_it(
        tmp_path, monkeypatch):
    out, runs = tmp_path / "e", tmp_path / "r"
    # CartPole's TRPO collects 1024 steps a rollout (2 envs × 512): evaluations at 512, 1024, 1536, 2048 steps
    _scripted_evaluations(monkeypatch, [10.0, 30.0, 20.0, 15.0])
    train_expert("CartPole-v1", out, runs, n_timesteps=2048, progress_bar=False, select="best", select_every=512)
    run = ModeRun(runs / "mode0")
    selected = json.loads((out / "expert.json").read_text())["modes"][0]["selected"]
    assert selected["mean_return"] == 30.0 and selected["num_timesteps"] == 1024
    assert load_expert(out).model.num_timesteps == 1024, "the installed expert is the second evaluation's model"
    assert [p.name for p in runs.glob("mode0/best-*")] == ["best-000001024"], "older bests are removed"

    _scripted_evaluations(monkeypatch, [25.0, 20.0, 22.0, 18.0])  # a resumed run that never beats 30
    train_expert("CartPole-v1", out, runs, n_timesteps=4096, progress_bar=False, select="best", select_every=512)
    assert load_expert(out).model.num_timesteps == 1024, "a resumed run forgot the score it had to beat"
    _scripted_evaluations(monkeypatch, [25.0, 40.0, 35.0, 20.0])  # evaluations at 4608 ... 6144: 40 beats 30
    train_expert("CartPole-v1", out, runs, n_timesteps=6144, progress_bar=False, select="best", select_every=512)
    assert json.loads((run.best / "selection.json").read_text())["mean_return"] == 40.0
    assert load_expert(out).model.num_timesteps == 5120


def test_select_best_on_a_run_trained_without_selection_is_one_clear_line(tmp_path):
    from sb3_slil.common.errors import SLILInputError

    train_expert("CartPole-v1", tmp_path / "e", tmp_path / "r", n_timesteps=512, progress_bar=False)
    with pytest.raises(SLILInputError, match="kept no best checkpoint"):
        train_expert("CartPole-v1", tmp_path / "e", tmp_path / "r", n_timesteps=512, progress_bar=False,
                     select="best")
