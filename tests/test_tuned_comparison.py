"""The tuned_comparison experiment (every method on its ``Walker2d-v4-tuned`` entry): its grid is the methods with
an entry, at both demonstration counts, the entry as overrides; the entry reaches the learner a cell trains (BC's
epochs included); the report sets each method beside its untuned comparison number and names the methods not
tuned yet."""

import json

import pytest

import sweep  # benchmarks/sweep.py (pytest's pythonpath has benchmarks/)
from runner import experiments
from runner.cells import Cell
from runner.experiments import tuned_comparison as tc
from runner.reporting import write_rows
from sb3_slil.common import zoo_config

ENTRY = tc.ENTRY
#: the entries the fixture's files hold (RL-Zoo's budget key too, which entry_hyperparams leaves out)
DRIL_ENTRY = {"learning_rate": 1e-4, "n_epochs": 5, "normalize": {"norm_obs": True, "norm_reward": False},
              "policy_kwargs": "dict(net_arch=[32, 32], activation_fn=nn.ReLU, log_std_init=-1.0)"}
BC_ENTRY = {"n_epochs": 1, "batch_size": 256, "learning_rate": 1e-3, "policy_kwargs": "dict(net_arch=[16])"}


@pytest.fixture
def tuned_files(tmp_path, monkeypatch):
    """Hyperparameters files in a temporary folder: dril and bc with the entry, kde with another entry only, the
    others none."""
    folder = tmp_path / "hyperparams"
    folder.mkdir()
    monkeypatch.setattr(zoo_config, "hyperparams_file", lambda method: folder / f"{method}.yml")
    zoo_config.write_entry(folder / "dril.yml", ENTRY, {**DRIL_ENTRY, "n_timesteps": 1e6})
    zoo_config.write_entry(folder / "bc.yml", ENTRY, BC_ENTRY)
    zoo_config.write_entry(folder / "kde.yml", "Hopper-v4-tuned", {"learning_rate": 1e-4})
    return folder


def test_the_grid_is_the_methods_with_an_entry_at_both_demonstration_counts(tuned_files, capsys):
    assert tc.CANDIDATES == ("slil", "bc", "gail", "dril", "pwil_ppo", "kde")  # tune.py's, comparison's order
    cells = experiments.get("tuned_comparison").grid()
    assert "not tuned yet (no Walker2d-v4-tuned entry, so not in the grid): slil, gail, pwil_ppo, kde" in \
        capsys.readouterr().err
    assert len(cells) == 2 * 2 * 2 * 3 and len({c.id for c in cells}) == len(cells)
    assert {(c.task, c.method, c.n_demonstrations, c.seed) for c in cells} == {
        (t, m, n, s) for t in ("Walker2d-v4", "Hopper-v4") for m in ("bc", "dril") for n in (4, 18)
        for s in (0, 1, 2)}
    for cell in cells:  # the entry as it stands in the file, without RL-Zoo's budget, is every cell's overrides
        assert cell.kwargs == (BC_ENTRY if cell.method == "bc" else DRIL_ENTRY)
        assert cell.timesteps == (0 if cell.method == "bc" else 500_000)
    # a seed's every method and task before the next seed; its 4-demonstration cells before its 18 ones
    order = [(c.seed, c.n_demonstrations) for c in cells]
    assert order == sorted(order)
    assert [(c.method, c.task) for c in cells[:4]] == [("bc", "Walker2d-v4"), ("bc", "Hopper-v4"),
                                                       ("dril", "Walker2d-v4"), ("dril", "Hopper-v4")]


def test_dry_run_lists_the_cells_of_the_methods_tuned_so_far(capsys, tmp_path):
    """The repository's own files: gail's study has written its entry, so its cells are there."""
    tuned = [m for m, entry in tc.tuned_entries().items() if entry is not None]
    assert "gail" in tuned
    assert sweep.main(["tuned_comparison", "--dry-run", "--results-dir", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    listed = [line.split()[-1] for line in lines[:-1]]
    n = 12 * (len(tuned) + ("slil" in tuned))  # slil's entry brings the bc_only arm's 12 cells too
    assert lines[-1].startswith(f"{n} cells: 0 done, {n} pending, about ")
    gail = [c for c in tc.grid() if c.method == "gail"]
    assert len(gail) == 12 and {c.id for c in gail} <= set(listed)
    assert all(c.kwargs == zoo_config.entry_hyperparams("gail", ENTRY) for c in gail)
    assert sweep.main(["tuned_comparison", "--set", "seed=3", "--dry-run"]) == 2  # as the comparison refuses it
    assert "set by the cell itself" in capsys.readouterr().err


def _one_rollout_reopened(cell, steps, workdir):
    """A cell of ``steps`` env steps trained through its own path (one evaluation of one episode at the end, a
    checkpoint), then its learner reopened from that checkpoint."""
    from runner.train import last_checkpoint, reopen_learner

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tc, "EVAL_EVERY", steps)
        patch.setattr(tc, "N_EVAL", 1)
        rows = tc.run(cell, workdir)
    assert [r["env_steps"] for r in rows] == [steps]
    return reopen_learner(cell, last_checkpoint(workdir), seed=0)


def test_the_entry_reaches_the_learner_a_cell_trains_and_reopens(tmp_path):
    """gail's real entry through the cell's own path (make_learner, a chunk, a checkpoint, load_learner); only
    its rounds are cut to one short rollout, so that the test trains 128 env steps, not 16,384."""
    import torch.nn as nn

    entry = zoo_config.entry_hyperparams("gail", ENTRY)
    [cell] = [c for c in tc.grid()
              if (c.method, c.task, c.n_demonstrations, c.seed) == ("gail", "Walker2d-v4", 4, 0)]
    assert cell.kwargs == entry
    short = {**entry, "gen_train_timesteps": entry["n_steps"]}
    cell = Cell.make(tc.NAME, cell.task, "gail", 4, 0, entry["n_steps"], short)
    learner = _one_rollout_reopened(cell, entry["n_steps"], tmp_path)
    ppo, policy = learner.gen_algo, learner.gen_algo.policy
    assert (ppo.learning_rate, ppo.n_steps, ppo.batch_size, ppo.n_epochs, ppo.gamma, ppo.gae_lambda) == (
        entry["learning_rate"], entry["n_steps"], entry["batch_size"], entry["n_epochs"], entry["gamma"],
        entry["gae_lambda"])
    assert (ppo.ent_coef, ppo.vf_coef, ppo.max_grad_norm, ppo.clip_range(1.0)) == (
        entry["ent_coef"], entry["vf_coef"], entry["max_grad_norm"], entry["clip_range"])
    network = zoo_config.parse_policy_kwargs(entry["policy_kwargs"], "gail entry")
    assert [m.out_features for m in policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)] == \
        network["net_arch"]["pi"]
    assert policy.activation_fn is network["activation_fn"] and policy.log_std_init == network["log_std_init"]
    assert (learner.n_disc_updates_per_round, learner.trainer.demo_batch_size) == (
        entry["n_disc_updates_per_round"], entry["demo_batch_size"])
    assert learner.trainer._disc_opt.param_groups[0]["lr"] == entry["disc_lr"]
    venv = learner.get_vec_normalize_env()
    assert (venv.norm_obs, venv.norm_reward) == (entry["normalize"]["norm_obs"], entry["normalize"]["norm_reward"])


SLIL_ENTRY = {"learning_rate": 3e-4, "bc_coef": 0.5, "n_steps": 64, "batch_size": 32}


def test_bc_only_runs_slils_entry_with_the_density_reward_off_after_the_tuned_methods(tuned_files):
    """The ablation's arm joins the grid with SLIL's entry (none without it: the first test's grid has no
    bc_only), each seed and count's cells after the tuned methods'; its learner is SLIL without the reward."""
    from runner.train import learner_of

    zoo_config.write_entry(tuned_files / "slil.yml", ENTRY, SLIL_ENTRY)
    cells = tc.grid()
    arm = [c for c in cells if c.method == "bc_only"]
    assert {(c.task, c.n_demonstrations, c.seed) for c in arm} == {
        (t, n, s) for t in ("Walker2d-v4", "Hopper-v4") for n in (4, 18) for s in (0, 1, 2)}
    assert all(c.kwargs == SLIL_ENTRY and c.timesteps == 500_000 for c in arm)
    assert learner_of(arm[0]) == ("slil", {"use_density_reward": False, **SLIL_ENTRY})
    assert [c.method for c in cells[:8]] == ["slil", "slil", "bc", "bc", "dril", "dril", "bc_only", "bc_only"]


def test_a_bc_only_cell_trains_slil_without_its_density_reward(tmp_path):
    """SLIL's real entry through the cell's own path (one rollout of its n_steps, a checkpoint, reopened)."""
    entry = zoo_config.entry_hyperparams("slil", ENTRY)
    [cell] = [c for c in tc.grid()
              if (c.method, c.task, c.n_demonstrations, c.seed) == ("bc_only", "Hopper-v4", 4, 0)]
    assert cell.kwargs == entry
    cell = Cell.make(tc.NAME, cell.task, "bc_only", 4, 0, entry["n_steps"], entry)
    learner = _one_rollout_reopened(cell, entry["n_steps"], tmp_path)
    assert learner.use_density_reward is False and learner.bc_coef == entry["bc_coef"]
    assert learner.learning_rate == entry["learning_rate"]


def test_a_bc_cell_fits_with_its_entry_epochs_not_the_comparisons(tuned_files, monkeypatch, tmp_path):
    """The BC entry (tune.py's BC trial: make_learner("bc", ..., **hyperparams)) names its epochs; the runner's
    BC cell took its own as well and failed on the repeated keyword."""
    import sb3_slil.baselines

    built = []
    real = sb3_slil.baselines.make_learner

    def spy(method, env, **kwargs):
        built.append(real(method, env, **kwargs))
        return built[-1]

    monkeypatch.setattr(sb3_slil.baselines, "make_learner", spy)
    monkeypatch.setattr(tc, "N_EVAL", 1)
    [cell] = [c for c in tc.grid() if (c.method, c.task, c.n_demonstrations, c.seed) == ("bc", "Hopper-v4", 4, 0)]
    [row] = tc.run(cell, tmp_path)
    assert row["env_steps"] == 0 and row["eval_episodes"] == 1
    [learner] = built
    assert (learner.n_epochs, learner.batch_size, learner.learning_rate) == (1, 256, 1e-3)
    assert tc.BC_EPOCHS != 1
    # a cell without overrides still fits the comparison's epochs
    from runner.train import train_bc_cell

    train_bc_cell(Cell.make("comparison", "Hopper-v4", "bc", 4, 0, 0), 1, 2)
    assert built[-1].n_epochs == 2


def _rows(task, method, n_demos, seed, values, overrides, package="p", experiment=tc.NAME, date="2026-12-20"):
    """Runner-style rows of one cell: evaluations at 50k, 100k, ... with these scaled returns (BC: one at 0)."""
    steps = [0] if method == "bc" else [50_000 * (i + 1) for i in range(len(values))]
    cell = Cell.make(experiment, task, method, n_demos, seed, steps[-1], overrides)
    return [{**cell.columns(), "package": package, "date": f"{date}T10:00:00", "env_steps": str(s),
             "scaled_return": str(v), "mean_length": "400"} for s, v in zip(steps, values, strict=True)]


def test_report_sets_each_method_beside_its_untuned_number_and_names_the_untuned(tuned_files, tmp_path):
    from runner import reporting
    from runner.experiments import learner_ceiling

    walker = "Walker2d-v4"
    rows = (_rows(walker, "dril", 4, 0, [0.1, 0.2, 0.3, 0.4], DRIL_ENTRY)  # its last 3: 0.3
            + _rows(walker, "dril", 4, 1, [0.5, 0.5, 0.5], DRIL_ENTRY)
            + _rows(walker, "dril", 18, 0, [0.6, 0.6, 0.6], DRIL_ENTRY)
            + _rows(walker, "bc", 4, 0, [0.25], BC_ENTRY)
            # an earlier dril entry: other settings under the same package, left out and counted
            + _rows(walker, "dril", 4, 2, [0.9, 0.9, 0.9], {**DRIL_ENTRY, "learning_rate": 3e-4}))
    write_rows(tmp_path / f"{tc.NAME}.csv", rows)
    # the untuned comparison: 4 demonstrations, no overrides, at its newest package; a --set cell is not it
    write_rows(tmp_path / "comparison.csv",
           _rows(walker, "dril", 4, 0, [0.1, 0.1, 0.1], {}, "old", "comparison", "2026-12-10")
           + _rows(walker, "dril", 4, 0, [0.2, 0.2, 0.2], {}, "new", "comparison")
           + _rows(walker, "dril", 4, 1, [0.4, 0.4, 0.4], {}, "new", "comparison")
           + _rows(walker, "bc", 4, 1, [0.05], {"n_epochs": 3}, "new", "comparison"))
    levels = {walker: [("PPO on the true reward, slil_yml, 1,000k env steps (3 seeds)", 0.3)]}
    drawn = {}
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(learner_ceiling, "ceiling_levels", lambda results_dir: levels)
        real_plot = reporting.plot_curves
        patch.setattr(reporting, "plot_curves",
                      lambda rows_, path, *args, **kwargs: (drawn.update(rows=rows_, **kwargs),
                                                            real_plot(rows_, path, *args, **kwargs)))
        assert sweep.main(["tuned_comparison", "--report-only", "--results-dir", str(tmp_path)]) == 0
    assert (tmp_path / f"{tc.NAME}.png").stat().st_size > 0
    assert drawn["levels"] == levels  # the learner ceilings, as the comparison's plot draws them
    assert {r["seed"] for r in drawn["rows"] if r["method"] == "dril"} == {"0", "1"}  # the old entry's not drawn
    text = (tmp_path / "RESULTS.md").read_text()
    assert "<!-- tuned_comparison:start -->" in text and "(tuned_comparison.png)" in text
    table = [line for line in text.splitlines() if line.startswith("| Walker")]
    assert table == [
        "| Walker2d-v4 | 4 | bc | `p` | 0 | 0 | 0.25 | — | 400 |",
        "| Walker2d-v4 | 4 | dril | `p` | 0, 1 | 150,000 | 0.40 ± 0.10 | 0.30 ± 0.10 (2 seeds) | 400 |",
        "| Walker2d-v4 | 18 | dril | `p` | 0 | 150,000 | 0.60 | — | 400 |"]
    assert f"`dril`: `{ENTRY}` of `{(tuned_files / 'dril.yml').resolve()}`" in text
    assert f"`bc`: `{ENTRY}` of" in text
    assert "Not tuned yet (no `Walker2d-v4-tuned` entry, so not in the grid; their cells join it when their " \
           "study's winner is written): `slil`, `gail`, `pwil_ppo`, `kde`." in text
    assert "Not tuned, so not here (the comparison has them on their defaults): `gpril`, `pwil` (why" in text
    assert "or `--set`): dril 1 cell." in text
    assert json.loads(rows[0]["overrides"]) == DRIL_ENTRY  # what a cell's row records: its entry in full


def test_report_gives_slil_minus_its_bc_term_seed_by_seed_beside_the_ablations_untuned_arm(tuned_files, tmp_path):
    from runner.experiments import learner_ceiling

    zoo_config.write_entry(tuned_files / "slil.yml", ENTRY, SLIL_ENTRY)
    hopper = "Hopper-v4"
    rows = (_rows(hopper, "slil", 4, 0, [0.9, 0.9, 0.9], SLIL_ENTRY)
            + _rows(hopper, "slil", 4, 1, [0.8, 0.8, 0.8], SLIL_ENTRY)
            + _rows(hopper, "bc_only", 4, 0, [0.7, 0.7, 0.7], SLIL_ENTRY)
            + _rows(hopper, "bc_only", 4, 1, [0.9, 0.9, 0.9], SLIL_ENTRY)
            + _rows(hopper, "bc_only", 4, 2, [0.5, 0.5, 0.5], SLIL_ENTRY))  # no slil seed 2: not paired
    write_rows(tmp_path / f"{tc.NAME}.csv", rows)
    # the ablation's untuned arm (no overrides); its slil cells are not the comparison's number
    write_rows(tmp_path / "ablation.csv", _rows(hopper, "bc_only", 4, 0, [0.6] * 3, {}, "a", "ablation")
               + _rows(hopper, "slil", 4, 0, [0.1] * 3, {}, "a", "ablation"))
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(learner_ceiling, "ceiling_levels", lambda results_dir: {})
        assert sweep.main(["tuned_comparison", "--report-only", "--results-dir", str(tmp_path)]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    assert [line for line in text.splitlines() if line.startswith("| Hopper")] == [
        "| Hopper-v4 | 4 | slil | `p` | 0, 1 | 150,000 | 0.85 ± 0.05 | — | 400 |",
        "| Hopper-v4 | 4 | bc_only | `p` | 0, 1, 2 | 150,000 | 0.70 ± 0.16 | 0.60 (1 seed) | 400 |"]
    assert "- Hopper-v4, 4 demonstrations: +0.05 (seeds 0, 1: +0.20, -0.10)" in text
    assert (tmp_path / f"{tc.NAME}.png").stat().st_size > 0
