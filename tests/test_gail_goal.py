"""``gail_goal`` (issue 30's GAIL goal): the grid changes one thing at a time from the comparison's GAIL, the
learner variant builds the GAIL it names (RL-Zoo's tuned PPO, rewards normalized on top of GAIL's reward), a tiny
cell runs through the real path, and the report reads each variant and the other experiments' reference cells."""

import json

import numpy as np
import pytest

import sweep  # benchmarks/sweep.py (pytest's pythonpath has benchmarks/)
from runner.cells import Cell
from runner.experiments import gail_goal
from runner.reporting import write_rows


def test_grid_changes_one_thing_at_a_time(capsys, tmp_path):
    cells = gail_goal.grid()
    assert [(gail_goal.variant(c), c.seed, c.timesteps) for c in cells] == [
        ("base", 0, 2_000_000), ("base", 1, 2_000_000), ("base", 2, 2_000_000),
        *[(v, s, 1_000_000) for s in (0, 1, 2) for v in ("no-termination", "zoo-learner")],
        *[("weaker-discriminator", s, 1_000_000) for s in (0, 1, 2)],
        *[("gradient-penalty", s, 1_000_000) for s in (0, 1, 2)]]
    assert all(c.task == "Walker2d-v4" and c.method == "gail" and c.n_demonstrations == 18 for c in cells)
    base, noterm, zoo = cells[0], cells[3], cells[4]
    assert base.kwargs == {} and noterm.kwargs == {"env_kwargs": {"terminate_when_unhealthy": False}}
    assert cells[-4].kwargs == {"disc_lr": 1e-4}  # the discriminator's learning rate alone
    assert cells[-1].kwargs == {"disc_grad_penalty": 10.0}  # the discriminator's loss alone
    # RL-Zoo 2.x's Walker2d-v4 entry (learner_ceiling's zoo_tuned), all of it and nothing else
    assert zoo.kwargs == {"batch_size": 32, "n_steps": 512, "gamma": 0.99, "learning_rate": 5.05041e-05,
                          "ent_coef": 0.000585045, "clip_range": 0.1, "n_epochs": 20, "gae_lambda": 0.95,
                          "max_grad_norm": 1, "vf_coef": 0.871923, "n_envs": 1,
                          "normalize": {"norm_obs": True, "norm_reward": True}}
    assert gail_goal.variant_of({"learning_rate": 1e-3}) == "other"
    assert sweep.main([gail_goal.NAME, "--dry-run", "--results-dir", str(tmp_path)]) == 0  # none done there
    assert "15 cells: 0 done, 15 pending" in capsys.readouterr().out
    with pytest.raises(ValueError, match="takes no --set"):
        gail_goal.check_override("learning_rate", 1e-3)


def test_the_zoo_learner_builds_rl_zoos_ppo_and_normalizes_gails_reward():
    from runner.train import env_kwargs_of, learner_of, training_env
    from sb3_slil.baselines import env_settings, make_learner

    cell = gail_goal.grid()[4]
    method, kwargs = learner_of(cell)
    n_envs, normalize = env_settings(method, cell.task, **kwargs)
    assert normalize == {"norm_obs": True, "norm_reward": True, "gamma": 0.99}
    venv = training_env(cell.task, n_envs, normalize, 0, env_kwargs_of(cell))
    learner = make_learner(method, venv, n_demonstrations=18, seed=0, device="cpu", **kwargs)
    ppo = learner.gen_algo
    assert (ppo.n_steps, ppo.batch_size, ppo.n_epochs, ppo.clip_range(1.0)) == (512, 32, 20, 0.1)
    assert ppo.learning_rate == pytest.approx(5.05041e-05)
    assert learner.normalizer.norm_reward and learner.normalizer.norm_obs
    # the reward VecNormalize scales is GAIL's: it sits on top of imitation's reward wrapper
    assert learner.normalizer.venv is learner.trainer.venv_wrapped
    venv.close()


@pytest.fixture
def tiny(monkeypatch):
    """GAIL settings for a 128-step cell evaluated (one episode) every 64 steps: two chunks, one reopen."""
    monkeypatch.setattr(gail_goal, "EVAL_EVERY", 64)
    monkeypatch.setattr(gail_goal, "N_EVAL", 1)
    return {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [8]},
            "demo_batch_size": 64, "n_disc_updates_per_round": 1}


def test_a_tiny_no_termination_cell_runs_through_the_real_path(monkeypatch, tmp_path, tiny):
    cell = Cell.make(gail_goal.NAME, "Hopper-v4", "gail", 2, 0, 128,
                     {**tiny, "env_kwargs": dict(gail_goal.NO_TERMINATION)})
    rows = gail_goal.run(cell, tmp_path / "cell")
    assert [r["env_steps"] for r in rows] == [64, 128]
    assert {r["variant"] for r in rows} == {"other"}  # tiny settings are none of the grid's variants
    from runner.train import last_checkpoint, reopen_learner

    learner = reopen_learner(cell, last_checkpoint(tmp_path / "cell"), seed=0)
    assert [e._terminate_when_unhealthy for e in learner.env.get_attr("unwrapped")] == [False]
    learner.env.close()
    # a 2M-like cell (longer than TIMESTEPS) keeps its state in the repository folder
    monkeypatch.setattr(gail_goal, "TIMESTEPS", 64)
    monkeypatch.setattr(gail_goal, "STATE_DIR", tmp_path / "state")
    gail_goal.run(Cell.make(gail_goal.NAME, "Hopper-v4", "gail", 2, 0, 128, tiny), tmp_path / "long-pkg")
    assert (tmp_path / "state" / "long-pkg" / "latest").is_file()


def test_a_tiny_gradient_penalty_cell_trains_the_penalized_gail_in_every_chunk(tmp_path, tiny):
    """The runner reopens each chunk from the last checkpoint's zip: the penalty must come back with it."""
    from runner.train import last_checkpoint, reopen_learner
    from sb3_slil.baselines.gail_penalty import PenalizedGAIL

    cell = Cell.make(gail_goal.NAME, "Walker2d-v4", "gail", 2, 0, 128,
                     {**tiny, **gail_goal.overrides_of("gradient-penalty")})
    rows = gail_goal.run(cell, tmp_path / "cell")
    assert [r["env_steps"] for r in rows] == [64, 128]
    learner = reopen_learner(cell, last_checkpoint(tmp_path / "cell"), seed=0)
    assert isinstance(learner.trainer, PenalizedGAIL) and learner.trainer.disc_grad_penalty == 10.0
    learner.env.close()


@pytest.mark.parametrize("zip_has_ret_rms", [True, False])
def test_a_reopened_gail_chunk_keeps_its_reward_normalization(tmp_path, zip_has_ret_rms):
    """With norm_reward (the zoo learner's), each chunk's reopened GAIL must go on with the return statistics
    its checkpoint saved, not start them over. GAIL's zips of packages before 96438e1 keep the observation
    statistics only: the runner restores both from the checkpoint's file, which is why runner.provenance.SAME_AS
    can key 96438e1 as bfb95fc and resume that version's checkpoints."""
    from runner.train import last_checkpoint, reopen_learner, train_learner_cell
    from sb3_slil.common.learner_zip import read_learner, save_learner

    cell = Cell.make(gail_goal.NAME, "Hopper-v4", "gail", 2, 0, 64,
                     {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [8]},
                      "demo_batch_size": 64, "n_disc_updates_per_round": 1,
                      "normalize": {"norm_obs": True, "norm_reward": True}})
    train_learner_cell(cell, tmp_path, 64, 1)
    checkpoint = last_checkpoint(tmp_path)
    if not zip_has_ret_rms:  # the zip as an older package wrote it
        data, params = read_learner(checkpoint / "model.zip", "cpu")
        assert data.pop("ret_rms")
        save_learner(checkpoint / "model.zip", data.pop("method"), data, params)
    with np.load(checkpoint / "vecnormalize.npz") as saved:
        ret_count, ret_var = float(saved["ret_count"]), saved["ret_var"].copy()
    assert ret_count > 1  # 64 env steps of GAIL's reward went into them
    learner = reopen_learner(cell, checkpoint, seed=0)
    normalizer = learner.get_vec_normalize_env()
    assert normalizer.norm_reward and normalizer.ret_rms.count == ret_count
    np.testing.assert_array_equal(normalizer.ret_rms.var, ret_var)
    learner.env.close()


def _curve(experiment, method, seed, values, overrides=None, task="Walker2d-v4", package="p"):
    cell = Cell.make(experiment, task, method, 18 if method == "gail" else 0, seed, 50_000 * len(values),
                     overrides or {})
    return [{**cell.columns(), "package": package, "date": "2026-12-20T10:00:00",
             "env_steps": str(50_000 * (i + 1) + 512), "scaled_return": str(v), "mean_return": str(v * 5000),
             "mean_length": "900", "eval_episodes": "20", "std_return": "1"} for i, v in enumerate(values)]


def test_report_lines_up_the_variants_and_the_reference_cells(monkeypatch, tmp_path):
    from runner.experiments import stability

    monkeypatch.setattr(stability, "setting", lambda method: (stability.ENTRY, {"learning_rate": 1e-5}))
    rows, budget, ceiling = [], [], []
    for seed in (0, 1, 2):
        rows += _curve(gail_goal.NAME, "gail", seed, [0.1] * 10 + [0.2] * 10 + [0.3 + 0.1 * seed] * 20)
        rows += _curve(gail_goal.NAME, "gail", seed, [0.5] * 20, gail_goal.overrides_of("no-termination"))
        rows += _curve(gail_goal.NAME, "gail", seed, [0.8] * 20, gail_goal.overrides_of("zoo-learner"))
        rows += _curve(gail_goal.NAME, "gail", seed, [0.3] * 20, gail_goal.overrides_of("weaker-discriminator"))
        rows += _curve(gail_goal.NAME, "gail", seed, [0.6] * 20, gail_goal.overrides_of("gradient-penalty"))
        budget += _curve("stability_budget", "gail", seed, [0.15] * 40, {"learning_rate": 1e-5})
        ceiling += _curve("learner_ceiling", "zoo_tuned", seed, [0.66] * 20, package="bfb95fc")
        ceiling += _curve("learner_ceiling", "zoo_tuned", seed, [0.3] * 20, task="Hopper-v4")
    # a 1M cell of the base's overrides is another cell, not more evaluations of the 2M one
    rows += _curve(gail_goal.NAME, "gail", 0, [0.9] * 20)
    # two settings of none of today's variants: two rows, not one
    rows += _curve(gail_goal.NAME, "gail", 0, [0.05] * 20, {"learning_rate": 1e-3})
    rows += _curve(gail_goal.NAME, "gail", 0, [0.07] * 20, {"learning_rate": 3e-3})
    budget += _curve("stability_budget", "gail", 0, [0.12] * 40)  # a cell on slil.yml
    ceiling += _curve("learner_ceiling", "zoo_tuned", 0, [0.4] * 20, package="newer")
    write_rows(tmp_path / "gail_goal.csv", rows)
    write_rows(tmp_path / "stability_budget.csv", budget)
    write_rows(tmp_path / "learner_ceiling.csv", ceiling)
    assert sweep.main([gail_goal.NAME, "--report-only", "--results-dir", str(tmp_path)]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    table = [line for line in text.splitlines() if line.startswith("| ") and " (`" in line]
    assert [line for line in table if line.startswith("| base")] == [
        "| base, 1M (`p`) | nothing (slil.yml's PPO, fall termination) | 0 | 0.90 | 0.90 | — | 0.90 | — |",
        "| base, 2M (`p`) | nothing (slil.yml's PPO, fall termination) | 0, 1, 2 | 0.10 ± 0.00 | 0.20 ± 0.00 | "
        "0.40 ± 0.08 | 0.40 ± 0.08 | not met |"]
    zoo = next(line for line in table if line.startswith("| zoo-learner, 1M (`p`) |"))
    assert zoo.endswith("| 0.80 ± 0.00 | 0.80 ± 0.00 | — | 0.80 ± 0.00 | met |")
    noterm = next(line for line in table if line.startswith("| no-termination, 1M (`p`) |"))
    assert noterm.endswith("| 0.50 ± 0.00 | not met |")
    weaker = next(line for line in table if line.startswith("| weaker-discriminator, 1M (`p`) |"))
    assert "| the discriminator's learning rate: 1e-4 (GAILLearner's 1e-3) | 0, 1, 2 |" in weaker
    assert weaker.endswith("| 0.30 ± 0.00 | not met |")
    penalized = next(line for line in table if line.startswith("| gradient-penalty, 1M (`p`) |"))
    assert "| the discriminator's loss: a gradient penalty of 10 (GAILLearner's none) | 0, 1, 2 |" in penalized
    assert penalized.endswith("| 0.60 ± 0.00 | not met |")
    other = [line for line in table if line.startswith("| other, 1M (`p`) |")]
    assert len(other) == 2 and {line.split(" | ")[3] for line in other} == {"0.05", "0.07"}
    assert '`{"learning_rate":0.001}`' in other[0] + other[1]
    winners = [line for line in table if line.startswith("| stability_budget")]
    assert winners == [
        "| stability_budget, GAIL on Walker2d-v4-tuned (`p`) | the learner and the discriminator: GAIL's tuned "
        "entry (its Optuna study's winner) | 0, 1, 2 | 0.15 ± 0.00 | 0.15 ± 0.00 | 0.15 ± 0.00 | 0.15 ± 0.00 | "
        "not met |",
        "| stability_budget, GAIL on slil.yml (`p`) | nothing (the base's setting) | 0 | 0.12 | 0.12 | 0.12 | "
        "0.12 | — |"]
    # Walker2d's ceiling only (the Hopper rows are another task), each package version its own row
    assert [line for line in table if "learner_ceiling" in line] == [
        "| learner_ceiling, PPO zoo_tuned (`bfb95fc`) | no imitation: PPO on the true reward | "
        "0, 1, 2 | 0.66 ± 0.00 | 0.66 ± 0.00 | — | 0.66 ± 0.00 | — |",
        "| learner_ceiling, PPO zoo_tuned (`newer`) | no imitation: PPO on the true reward | 0 | 0.40 | 0.40 | — "
        "| 0.40 | — |"]
    assert json.dumps(gail_goal.zoo_learner_overrides(), sort_keys=True) in text
    assert (tmp_path / "gail_goal.png").is_file()


def test_report_says_not_run_yet_without_rows(tmp_path):
    assert sweep.main([gail_goal.NAME, "--report-only", "--results-dir", str(tmp_path)]) == 0
    assert "not run yet" in (tmp_path / "RESULTS.md").read_text()
