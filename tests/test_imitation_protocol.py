"""The imitation_protocol experiment (issue 30: GAIL and PWIL-PPO trained without fall termination, evaluated on
the standard task; GAIL at imitation's tuned seals Walker2d settings): its grid, the seals-style training env
running to the fixed horizon while evaluation keeps termination, a tiny cell of each method through the real
path, the imitation-settings GAILLearner, the long cell's repository state and the report."""

import json

import numpy as np
import pytest

import sweep  # benchmarks/sweep.py (pytest's pythonpath has benchmarks/)
from runner import experiments
from runner.cells import Cell
from runner.experiments import imitation_protocol as protocol
from runner.reporting import write_rows
from runner.repository_state import restore_state

#: 2 chunks of 128 env steps, 2 evaluation episodes each, 1 no-termination episode (1000 steps) at the end
TINY_STEPS, TINY_EVERY, TINY_EVAL, TINY_NOTERM = 256, 128, 2, 1
TINY_PPO = {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [16]}}
TINY = {"gail": {**TINY_PPO, "demo_batch_size": 64, "n_disc_updates_per_round": 1}, "pwil_ppo": TINY_PPO}
TASK = "Hopper-v4"  # its random episodes fall within ~30 steps, so a 1000-step one shows the horizon


def _tiny_cell(method, timesteps=TINY_STEPS, seals=True):
    overrides = {**TINY[method], **({"env_kwargs": protocol.SEALS_ENV_KWARGS} if seals else {})}
    return Cell.make(protocol.NAME, TASK, method, 2, 0, timesteps, overrides)


def _run_tiny(cell, workdir, **patches):
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(protocol, "EVAL_EVERY", TINY_EVERY)
        patch.setattr(protocol, "N_EVAL", TINY_EVAL)
        patch.setattr(protocol, "NO_TERMINATION_EPISODES", TINY_NOTERM)
        for name, value in patches.items():
            patch.setattr(protocol, name, value)
        return protocol.run(cell, workdir)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """method -> (cell, cell folder, rows) of a straight tiny seals-style Hopper cell of each method."""
    out = {}
    for method in protocol.METHODS:
        workdir = tmp_path_factory.mktemp(method)
        cell = _tiny_cell(method)
        out[method] = cell, workdir, _run_tiny(cell, workdir)
    return out


def test_dry_run_grid_holds_the_check_then_both_protocols_of_both_methods(capsys, tmp_path):
    cells = experiments.get(protocol.NAME).grid()
    assert len(cells) == 25 and len({c.id for c in cells}) == 25
    by_variant = {}
    for cell in cells:
        by_variant.setdefault(protocol.variant(cell), []).append(cell)
    assert sorted(by_variant) == ["published-check", "seals-style", "standard"]
    check, = by_variant["published-check"]
    assert cells[0] == check  # the long cell starts first
    assert (check.task, check.method, check.n_demonstrations, check.seed, check.timesteps) == (
        "Walker2d-v4", "gail", 25, 0, 10_000_000)
    assert check.kwargs == {"env_kwargs": {"terminate_when_unhealthy": False}, **protocol.IMITATION_GAIL_WALKER}
    for name in ("seals-style", "standard"):
        group = by_variant[name]
        assert {(c.task, c.method, c.seed) for c in group} == {
            (t, m, s) for t in ("Walker2d-v4", "Hopper-v4") for m in ("gail", "pwil_ppo") for s in (0, 1, 2)}
        assert {(c.n_demonstrations, c.timesteps) for c in group} == {(4, 500_000)}
        assert all(c.kwargs == ({"env_kwargs": {"terminate_when_unhealthy": False}} if name == "seals-style"
                                else {}) for c in group)
    assert sweep.main([protocol.NAME, "--dry-run", "--results-dir", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1].startswith("25 cells: 0 done, 25 pending, about ")
    seconds = {line.split()[-1]: float(line.split()[1]) for line in lines[:-1]}
    assert sorted(seconds) == sorted(c.id for c in cells)
    assert seconds[check.id] > 8_000 and all(500 < seconds[c.id] < 2_000 for c in cells[1:])
    assert sweep.main([protocol.NAME, "--dry-run", "--only", "variant=seals-style", "--results-dir",
                       str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("12 cells: ")
    assert sweep.main([protocol.NAME, "--set", "seed=3", "--dry-run"]) == 2
    assert sweep.main([protocol.NAME, "--set", "env_kwargs=3", "--dry-run"]) == 2


def test_the_env_kwargs_override_reaches_the_training_env_only():
    from runner.train import env_kwargs_of, learner_of, training_env

    cell = _tiny_cell("gail")
    assert env_kwargs_of(cell) == {"terminate_when_unhealthy": False}
    assert "env_kwargs" not in learner_of(cell)[1]  # the learner never sees it
    assert env_kwargs_of(_tiny_cell("gail", seals=False)) is None
    with pytest.raises(ValueError, match="env_kwargs must map"):
        env_kwargs_of(Cell.make(protocol.NAME, TASK, "gail", 2, 0, 10, {"env_kwargs": [1]}))
    for kwargs, expected in ((None, True), ({"terminate_when_unhealthy": False}, False)):
        venv = training_env(TASK, 2, {"norm_obs": True, "norm_reward": False}, 0, kwargs)
        assert [e._terminate_when_unhealthy for e in venv.get_attr("unwrapped")] == [expected] * 2
        venv.close()


def _episode_length(venv):
    """Steps of the first env's first episode under uniform random actions."""
    venv.seed(5)
    venv.reset()
    venv.action_space.seed(5)
    for step in range(1, 1_002):
        _, _, dones, infos = venv.step(np.stack([venv.action_space.sample() for _ in range(venv.num_envs)]))
        if dones[0]:
            return step, infos[0].get("TimeLimit.truncated", False)
    return step, False


@pytest.mark.parametrize("method", protocol.METHODS)
def test_a_tiny_seals_style_cell_trains_to_the_horizon_and_is_evaluated_with_termination(tiny, method):
    """The VecEnv the cell's learner trains on (reopened from its checkpoint, as every chunk after the first is)
    has no fall termination: a random episode runs the 1000 steps to the time limit.  The runner's evaluation
    rows are the standard task's (the tiny policy falls there), the no-termination columns run the 1000 steps."""
    from runner.seeds import EVAL_OFFSET
    from runner.train import last_checkpoint, reopen_learner

    cell, workdir, rows = tiny[method]
    assert [r["env_steps"] for r in rows] == [128, 256]
    for row in rows:
        assert np.isfinite(row["scaled_return"]) and row["eval_episodes"] == TINY_EVAL
        assert int(row["eval_seeds"].split("-")[0]) >= EVAL_OFFSET and row["variant"].startswith("seals-style")
        assert row["mean_length"] < 1000  # evaluated with fall termination
    final = rows[-1]
    assert final["noterm_mean_length"] == 1000 and final["noterm_episodes"] == TINY_NOTERM
    assert final["noterm_deterministic"] is False and np.isfinite(final["noterm_mean_return"])
    assert "noterm_mean_return" not in rows[0]
    learner = reopen_learner(cell, last_checkpoint(workdir), seed=0)
    venv = learner.get_env() if method == "pwil_ppo" else learner.env
    assert [e._terminate_when_unhealthy for e in venv.get_attr("unwrapped")] == [False]
    assert _episode_length(venv) == (1000, True)
    venv.close()


def test_the_standard_variant_trains_with_termination(tmp_path):
    from runner.train import last_checkpoint, reopen_learner

    cell = _tiny_cell("gail", timesteps=64, seals=False)
    rows = _run_tiny(cell, tmp_path)
    assert rows[-1]["variant"].startswith("standard") and rows[-1]["noterm_mean_length"] == 1000
    venv = reopen_learner(cell, last_checkpoint(tmp_path), seed=0).env
    assert [e._terminate_when_unhealthy for e in venv.get_attr("unwrapped")] == [True]
    length, truncated = _episode_length(venv)
    assert length < 1000 and not truncated
    venv.close()


def test_imitations_tuned_settings_build_the_gail_learner_they_describe():
    import torch.nn as nn

    from runner.train import env_kwargs_of, learner_of, training_env
    from sb3_slil.baselines import env_settings, make_learner
    from sb3_slil.baselines.gail import GAILLearner

    cell = protocol.check_cell()
    method, kwargs = learner_of(cell)
    n_envs, normalize = env_settings(method, cell.task, **kwargs)
    assert (n_envs, normalize) == (1, {"norm_obs": True, "norm_reward": False, "gamma": 0.98})
    venv = training_env(cell.task, n_envs, normalize, 0, env_kwargs_of(cell))
    learner = make_learner(method, venv, n_demonstrations=cell.n_demonstrations, seed=0, device="cpu", **kwargs)
    assert isinstance(learner, GAILLearner)
    ppo = learner.gen_algo
    assert (ppo.n_envs, ppo.n_steps, ppo.batch_size, ppo.n_epochs) == (1, 16_384, 128, 20)
    assert ppo.learning_rate == pytest.approx(1.943992487657563e-5) and ppo.gamma == 0.98
    assert ppo.gae_lambda == 0.92 and ppo.clip_range(1.0) == 0.4 and ppo.ent_coef == pytest.approx(7.566e-4, 1e-3)
    assert ppo.vf_coef == pytest.approx(0.6167, 1e-3) and ppo.max_grad_norm == 0.6
    policy = ppo.policy
    assert policy.activation_fn is nn.ReLU and policy.net_arch == {"pi": [64, 64], "vf": [64, 64]}
    trainer = learner.trainer
    assert trainer.demo_batch_size == 512 and learner.n_disc_updates_per_round == 16
    assert trainer._gen_replay_buffer.capacity == 16_384 and trainer.gen_train_timesteps == 16_384
    assert trainer._disc_opt.param_groups[0]["lr"] == 1e-3
    assert learner.normalizer.norm_obs and not learner.normalizer.norm_reward
    assert [e._terminate_when_unhealthy for e in venv.get_attr("unwrapped")] == [False]
    assert learner.n_demonstrations == 25
    venv.close()


def test_a_long_cell_resumes_on_a_fresh_machine_from_its_repository_state(tiny, tmp_path):
    """The state folder holds the latest checkpoint after every evaluation; a cell folder without one (a fresh
    machine's cache) starts from it and ends with the numbers of a run never stopped."""
    from sb3_slil.experts.training import ModeRun

    _, _, straight = tiny["pwil_ppo"]
    state_root = tmp_path / "state"
    name = "cell-pkg"  # a cell folder's name: the cell id and the package version
    long = {"REPOSITORY_STATE_FROM": 0, "STATE_DIR": state_root}
    first = _run_tiny(_tiny_cell("pwil_ppo", TINY_EVERY), tmp_path / "machine1" / name, **long)
    assert [r["env_steps"] for r in first] == [TINY_EVERY]
    saved = ModeRun(state_root / name).latest
    assert saved is not None and json.loads((saved / "curve.json").read_text())[-1]["env_steps"] == TINY_EVERY
    assert sum(f.stat().st_size for f in saved.iterdir()) < 1_000_000
    fresh = tmp_path / "machine2" / name
    resumed = _run_tiny(_tiny_cell("pwil_ppo"), fresh, **long)
    drop = {"train_s"}
    assert [{k: v for k, v in r.items() if k not in drop} for r in resumed] == \
        [{k: v for k, v in r.items() if k not in drop} for r in straight]
    assert json.loads((ModeRun(state_root / name).latest / "curve.json").read_text())[-1]["env_steps"] == 256
    # a cell folder as far along as the state (or with no state at all) keeps its own checkpoint
    assert not restore_state(fresh, state_root / name)
    assert not restore_state(fresh, tmp_path / "empty")


def _rows(variant_overrides, task, method, seed, values, experiment=protocol.NAME, package="p", n_demos=4,
          timesteps=500_000, every=50_000, noterm=None):
    cell = Cell.make(experiment, task, method, n_demos, seed, timesteps, variant_overrides)
    rows = [{**cell.columns(), "package": package, "date": "2026-12-19T10:00:00",
             "env_steps": str(every * (i + 1)), "scaled_return": str(v), "mean_return": str(v * 5000),
             "mean_length": "500", "eval_episodes": "20", "std_return": "1"} for i, v in enumerate(values)]
    if noterm is not None:
        rows[-1].update({"noterm_mean_return": str(noterm), "noterm_std_return": "10",
                         "noterm_mean_length": "1000", "noterm_episodes": "50"})
    return rows


def test_report_puts_both_protocols_and_the_comparisons_rows_side_by_side(tmp_path):
    seals = {"env_kwargs": protocol.SEALS_ENV_KWARGS}
    rows = (_rows(seals, "Walker2d-v4", "gail", 0, [0.1, 0.5, 0.6, 0.7], noterm=3000)
            + _rows(seals, "Walker2d-v4", "gail", 1, [0.3, 0.3, 0.3], noterm=2000)
            + _rows({}, "Walker2d-v4", "gail", 0, [0.1, 0.2, 0.3], noterm=500)
            + _rows({"env_kwargs": protocol.SEALS_ENV_KWARGS, **protocol.IMITATION_GAIL_WALKER}, "Walker2d-v4",
                    "gail", 0, [0.2, 0.4, 0.5], n_demos=25, timesteps=10_000_000, every=500_000, noterm=2600))
    write_rows(tmp_path / f"{protocol.NAME}.csv", rows)
    write_rows(tmp_path / "comparison.csv", _rows({}, "Walker2d-v4", "gail", 0, [0.1, 0.15, 0.2],
                                              experiment="comparison", package="old")
           + _rows({}, "Walker2d-v4", "slil", 0, [0.9], experiment="comparison", package="old"))
    assert sweep.main([protocol.NAME, "--report-only", "--results-dir", str(tmp_path)]) == 0
    assert (tmp_path / f"{protocol.NAME}.png").is_file()
    text = (tmp_path / "RESULTS.md").read_text()
    table = [line for line in text.splitlines() if line.startswith("| gail |")]
    assert table[:3] == [
        "| gail | standard (comparison) | standard task | `old` | 0 | 150,000 | 0.15 | 750 | 500 | — |",
        "| gail | standard | standard task | `p` | 0 | 150,000 | 0.20 | 1000 | 500 | 500 |",
        "| gail | seals-style | no fall termination | `p` | 0, 1 | 150,000 | 0.45 ± 0.15 | 2250 ± 750 | 500 ± 0 | "
        "2500 ± 500 |"]
    assert "| pwil_ppo | seals-style | no fall termination | — | — | — | not run |" in text
    assert ("| imitation's GAIL (published) | 10,000,000 | 2643 (2540–2721 over 5 seeds) | 0.99 (expert 2673) |"
            in text)
    assert "| ours, standard task, last evaluation (`p`) | 1,500,000 | 2500 | 0.50 (expert 5033) |" in text
    assert "| ours, no-termination task (imitation's way) | 1,500,000 | 2600 ± 10 | 0.52 | 1000 |" in text
    # no rows at all: the report still draws, saying what has not run
    empty = tmp_path / "empty"
    empty.mkdir()
    protocol.report([], empty)
    assert "| ours | — | not run yet |" in (empty / "RESULTS.md").read_text()
