"""The learner_ceiling experiment (PPO on the true reward, slil.yml's and RL-Zoo's tuned settings): its grid, a
tiny cell of each learner through the real training, checkpoint and evaluation path, its resume, its report and
the ceiling lines it hands the comparison's plot."""

import csv
import json

import gymnasium as gym
import numpy as np
import pytest

import sweep  # benchmarks/sweep.py (pytest's pythonpath has benchmarks/)
from runner import experiments
from runner.cells import Cell
from runner.experiments import learner_ceiling

#: 2 chunks of 512 env steps (one PPO rollout each for both learners), 2 evaluation episodes each
TINY_STEPS, TINY_EVERY, TINY_EVAL = 1024, 512, 2


def _tiny_cell(setting, timesteps=TINY_STEPS):
    # Hopper-v4: its ppo.yml entry is the 256x256 ReLU learner (Walker2d-v4's names no network)
    return Cell.make(learner_ceiling.NAME, "Hopper-v4", setting, 0, 0, timesteps)


def _run_tiny(cell, workdir):
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(learner_ceiling, "EVAL_EVERY", TINY_EVERY)
        patch.setattr(learner_ceiling, "N_EVAL", TINY_EVAL)
        return learner_ceiling.run(cell, workdir)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """setting -> (cell folder, rows) of a straight tiny Hopper cell of each learner."""
    out = {}
    for setting in learner_ceiling.SETTINGS:
        workdir = tmp_path_factory.mktemp(setting)
        out[setting] = workdir, _run_tiny(_tiny_cell(setting), workdir)
    return out


def test_dry_run_lists_both_learners_on_both_tasks_with_a_cost(capsys, tmp_path):
    cells = experiments.get("learner_ceiling").grid()
    assert len(cells) == 12 and len({c.id for c in cells}) == 12
    assert {(c.task, c.method) for c in cells} == {(t, s) for t in ("Walker2d-v4", "Hopper-v4")
                                                   for s in ("slil_yml", "zoo_tuned")}
    assert {c.seed for c in cells} == {0, 1, 2} and {c.timesteps for c in cells} == {1_000_000}
    assert {c.n_demonstrations for c in cells} == {0} and all(c.overrides == () for c in cells)
    assert sweep.main(["learner_ceiling", "--dry-run", "--results-dir", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1].startswith("12 cells: 0 done, 12 pending, about ")
    seconds = {line.split()[-1]: float(line.split()[1]) for line in lines[:-1]}
    assert sorted(seconds) == sorted(c.id for c in cells)
    by = {(c.task, c.method): seconds[c.id] for c in cells}
    # the tuned learner costs more a step than slil.yml's on both tasks (measured ratios in COST)
    assert all(by[(t, "zoo_tuned")] > by[(t, "slil_yml")] > 0 for t in ("Walker2d-v4", "Hopper-v4"))


def test_the_learners_are_the_two_files_entries_and_no_override_is_taken(capsys):
    import torch.nn as nn

    policy, kwargs, n_envs, normalize = learner_ceiling.learner_settings("zoo_tuned", "Hopper-v4")
    assert policy == "MlpPolicy" and n_envs == 1 and normalize == {"gamma": 0.999}  # VecNormalize defaults
    assert kwargs["policy_kwargs"] == {"log_std_init": -2, "ortho_init": False, "activation_fn": nn.ReLU,
                                       "net_arch": {"pi": [256, 256], "vf": [256, 256]}}
    assert "n_timesteps" not in kwargs and "normalize" not in kwargs and "n_envs" not in kwargs
    _, slil, _, slil_normalize = learner_ceiling.learner_settings("slil_yml", "Hopper-v4")
    assert not {"lambda_gate", "bc_coef", "reward"} & set(slil) and slil["n_steps"] == 512
    assert slil_normalize == {"norm_obs": True, "norm_reward": False, "gamma": 0.99}
    assert sweep.main(["learner_ceiling", "--set", "n_envs=2", "--dry-run"]) == 2
    assert "takes no --set" in capsys.readouterr().err


def test_a_lin_schedule_is_rl_zoos_and_runs_over_the_whole_cell_budget_across_chunks(tmp_path):
    """RL-Zoo's ``lin_<x>`` becomes its linear_schedule; a chunk of a cell counts progress over the cell's budget,
    as one unbroken learn would, and the checkpoint it writes still loads without unpickling."""
    from stable_baselines3 import PPO

    from runner.train import _whole_budget_progress, last_checkpoint, train_ppo_cell
    from sb3_slil.common.safe_zip import describe_schedule, load_model

    kwargs = learner_ceiling.zoo_schedules({"learning_rate": "lin_1e-3", "clip_range": 0.2, "n_steps": 64,
                                            "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [8]}})
    assert describe_schedule(kwargs["learning_rate"]) == {"schedule": "linear", "start": 1e-3, "end": 0.0,
                                                          "end_fraction": 1.0}
    model = PPO("MlpPolicy", "CartPole-v1", seed=0, device="cpu", **kwargs)
    model._update_current_progress_remaining = _whole_budget_progress(model, 256)
    model.learn(128)  # the first half of a 256-step cell: half its schedule is left, not none
    assert model._current_progress_remaining == pytest.approx(0.5)
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    cell = Cell.make("lin_check", "CartPole-v1", "lin", 0, 0, 128)
    rows = train_ppo_cell(cell, tmp_path, 64, 1, "MlpPolicy", kwargs, 1, None)
    assert [r["env_steps"] for r in rows] == [64, 128]
    loaded = load_model(PPO, last_checkpoint(tmp_path) / "model.zip", device="cpu")
    assert describe_schedule(loaded.learning_rate)["schedule"] == "linear"
    assert "_update_current_progress_remaining" not in vars(loaded)


@pytest.mark.parametrize("setting", learner_ceiling.SETTINGS)
def test_a_tiny_cell_builds_its_learner_and_reports_the_true_return(tiny, setting):
    import torch.nn as nn
    from stable_baselines3 import PPO

    from runner.seeds import EVAL_OFFSET, evaluation_env_seeds
    from runner.train import last_checkpoint
    from sb3_slil.common.safe_zip import load_model
    from sb3_slil.experts.storage import load_normalizer

    workdir, rows = tiny[setting]
    assert [r["env_steps"] for r in rows] == [512, 1024]
    for row in rows:
        assert np.isfinite(row["scaled_return"]) and np.isfinite(row["mean_return"])
        assert row["eval_episodes"] == TINY_EVAL and int(row["eval_seeds"].split("-")[0]) >= EVAL_OFFSET
        assert json.loads(row["ppo_settings"])["n_steps"] == 512
    checkpoint = last_checkpoint(workdir)
    model = load_model(PPO, checkpoint / "model.zip", device="cpu")  # as the next chunk reopens it
    policy = model.policy
    linear = [m for m in policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)]
    with np.load(checkpoint / "vecnormalize.npz") as stats:
        norm_reward, ret_var = bool(stats["norm_reward"]), float(stats["ret_var"])
    if setting == "zoo_tuned":  # RL-Zoo's tuned Hopper-v4 entry, as RL-Zoo would build it
        assert [m.out_features for m in linear] == [256, 256] and policy.activation_fn is nn.ReLU
        assert policy.log_std_init == -2 and policy.log_std.detach().numpy() == pytest.approx(-2, abs=0.05)
        assert policy.ortho_init is False and model.n_epochs == 5 and model.batch_size == 32
        assert norm_reward and ret_var != pytest.approx(1.0)  # PPO was trained on rescaled rewards
    else:  # slil.yml's: SB3's default policy, observations normalized, rewards not
        assert [m.out_features for m in linear] == [64, 64] and policy.activation_fn is nn.Tanh
        assert policy.log_std_init == 0 and model.n_epochs == 10 and model.batch_size == 64
        assert not norm_reward
    # the row's return is the env's own reward, summed, for the saved policy behind the training obs statistics
    normalizer, env, returns = load_normalizer(checkpoint / "vecnormalize.npz"), gym.make("Hopper-v4"), []
    for seed in evaluation_env_seeds(0, TINY_EVAL):
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(normalizer(obs[None]), deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action[0])
            total, done = total + reward, terminated or truncated
        returns.append(total)
    assert rows[-1]["mean_return"] == pytest.approx(np.mean(returns), abs=1e-5)


def test_a_stopped_cell_resumes_from_its_checkpoint_as_if_never_stopped(tiny, tmp_path, no_unpickling):
    _, straight = tiny["zoo_tuned"]
    first = _run_tiny(_tiny_cell("zoo_tuned", TINY_EVERY), tmp_path)  # stopped after its first evaluation
    resumed = _run_tiny(_tiny_cell("zoo_tuned"), tmp_path)  # started again in its folder with the full budget
    assert len(first) == 1 and resumed[0] == first[0]  # read back, not redone
    assert [{k: v for k, v in r.items() if k != "train_s"} for r in resumed] == \
        [{k: v for k, v in r.items() if k != "train_s"} for r in straight]


def _rows(task, setting, seed, values):
    """Runner-style rows of one cell: evaluations at 50k, 100k, ... with these scaled returns."""
    cell = Cell.make(learner_ceiling.NAME, task, setting, 0, seed, 1_000_000)
    settings = learner_ceiling.describe(*learner_ceiling.learner_settings(setting, task)[1:])
    return [{**cell.columns(), "package": "p", "date": "2026-12-19T10:00:00",
             "env_steps": str(50_000 * (i + 1)), "scaled_return": str(v), "mean_return": str(v * 1000),
             "mean_length": "500", "ppo_settings": settings} for i, v in enumerate(values)]


def test_report_and_the_ceiling_lines_the_comparison_plot_draws(tmp_path):
    from runner import reporting
    from runner.experiments import comparison

    assert learner_ceiling.ceiling_levels(tmp_path) == {}  # no file: no lines
    # slil_yml's seed 0 counts its last 3 evaluations, 0.2-0.4
    walker = "Walker2d-v4"
    rows = (_rows(walker, "slil_yml", 0, [0.1, 0.2, 0.3, 0.4]) + _rows(walker, "slil_yml", 1, [0.5] * 3)
            + _rows(walker, "zoo_tuned", 0, [0.9, 0.8, 0.7]))
    with open(tmp_path / "learner_ceiling.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    levels = learner_ceiling.ceiling_levels(tmp_path)
    assert list(levels) == ["Walker2d-v4"]  # Hopper has no rows, so no line there
    (slil_label, slil), (zoo_label, zoo) = levels["Walker2d-v4"]
    assert slil_label == "PPO on the true reward, slil_yml, 150k env steps (2 seeds)"
    assert slil == pytest.approx((0.3 + 0.5) / 2)
    assert zoo_label == "PPO on the true reward, zoo_tuned, 150k env steps (1 seed)" and zoo == pytest.approx(0.8)

    assert sweep.main(["learner_ceiling", "--report-only", "--results-dir", str(tmp_path)]) == 0
    assert (tmp_path / "learner_ceiling.png").is_file()
    table = [line for line in (tmp_path / "RESULTS.md").read_text().splitlines() if line.startswith("| Walker")]
    assert table == [
        "| Walker2d-v4 | slil_yml | 64×64 Tanh, log σ₀ 0, 10 epochs × batch 64, lr 0.0003, clip 0.2, reward raw "
        "| `p` | 0, 1 | 150,000 | 0.40 ± 0.10 | 400 ± 100 | 500 ± 0 |",
        "| Walker2d-v4 | zoo_tuned | 64×64 Tanh, log σ₀ 0, 20 epochs × batch 32, lr 5.05041e-05, clip 0.1, reward "
        "normalized | `p` | 0 | 150,000 | 0.80 | 800 | 500 |"]

    drawn = {}
    comparison_row = {**_rows("Walker2d-v4", "slil_yml", 0, [0.2])[0], "experiment": "comparison",
                      "method": "gail", "n_demonstrations": "4"}
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(reporting, "plot_curves", lambda *args, **kwargs: drawn.update(kwargs))
        comparison.report([comparison_row], tmp_path)
    assert drawn["levels"] == levels
    comparison.report([comparison_row], tmp_path)  # the real plot, its lines included, draws without error
    assert (tmp_path / "comparison.png").is_file()
