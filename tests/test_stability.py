"""The stability study (issue 30, the paper's Fig. 11-13): the three grids on each method's setting (a tuned
entry where one exists) leaving out the value the long cells already give, a tiny cell of each kind through the
real path (the long one keeping its state in the repository folder), and the three reports from hand-made rows."""

import dataclasses
import json

import pytest

import sweep  # benchmarks/sweep.py (pytest's pythonpath has benchmarks/)
from runner.cells import Cell
from runner.experiments import stability
from runner.reporting import write_rows

TUNED = {"slil": {"learning_rate": 1e-4, "lambda_gate": 3, "n_steps": 256},
         "gail": {"learning_rate": 3e-4, "disc_lr": 1e-4}}


@pytest.fixture
def tuned(monkeypatch):
    """Both methods with a tuned entry (SLIL's λ 3 and learning rate 1e-4; GAIL's learning rate 3e-4)."""
    monkeypatch.setattr(stability, "setting", lambda method: (stability.ENTRY, dict(TUNED[method])))


def test_grids_default_to_slil_yml_and_leave_out_the_values_the_long_cells_have(monkeypatch):
    monkeypatch.setattr(stability, "setting", lambda method: ("slil.yml", {}))
    budget = stability.budget_grid()
    assert [(c.method, c.seed, c.timesteps, c.n_demonstrations) for c in budget] == [
        (m, s, 2_000_000, 18) for s in (0, 1, 2) for m in ("gail", "slil")]
    assert all(c.overrides == () and c.task == "Walker2d-v4" for c in budget)
    lambdas = stability.lambda_grid()
    swept = [c for c in lambdas if not stability.is_control(c.kwargs)]
    assert sorted({dict(c.overrides)["lambda_gate"] for c in swept}) == [1, 3, 5]  # slil.yml's λ is 2
    assert len(swept) == 9 and {c.timesteps for c in lambdas} == {500_000}
    # the controls after the sweep's cells, one seed of each λ before the next seed: the density reward off at
    # λ 1, 2 (the setting's own: no long cell has it) and 5; then one BC step a closed iteration at λ 2 and 5
    controls = lambdas[len(swept):]
    assert [(c.seed, c.kwargs) for c in controls] == [
        (s, {"lambda_gate": v, "use_density_reward": False}) for s in (0, 1, 2) for v in (1, 2, 5)] + [
        (s, {"lambda_gate": v, "bc_steps": 1}) for s in (0, 1, 2) for v in (2, 5)]
    rates = stability.lr_grid()
    for method in ("slil", "gail"):  # slil.yml's 3e-4 is the long cells'
        assert sorted(dict(c.overrides)["learning_rate"] for c in rates if c.method == method) == \
            sorted([3e-5, 1e-4, 1e-3, 3e-3] * 3)
    assert len({c.id for c in budget + lambdas + rates}) == 6 + 24 + 24


def test_grids_run_on_the_tuned_entry_where_there_is_one(tuned):
    budget = stability.budget_grid()
    assert {c.method: c.kwargs for c in budget} == TUNED
    lambdas = stability.lambda_grid()
    swept = [c for c in lambdas if not stability.is_control(c.kwargs)]
    assert sorted({c.kwargs["lambda_gate"] for c in swept}) == [1, 2, 5]  # the entry's λ is 3
    assert all({k: v for k, v in c.kwargs.items() if k not in ("lambda_gate", "use_density_reward", "bc_steps")}
               == {"learning_rate": 1e-4, "n_steps": 256} for c in lambdas)
    rates = {(c.method, c.kwargs["learning_rate"]) for c in stability.lr_grid()}
    assert ("slil", 1e-4) not in rates and ("slil", 3e-4) in rates
    # GAIL's learning-rate sweep runs on slil.yml (LR_SETTINGS: the tuned GAIL's discriminator never learns),
    # every rate of it: no 2M cell runs that setting, so none is left out
    gail = [c for c in stability.lr_grid() if c.method == "gail"]
    assert all(c.kwargs == {"learning_rate": c.kwargs["learning_rate"]} for c in gail) and len(gail) == 15
    assert {stability.lr_variant(c) for c in gail} == {
        "gail_lr3e-05", "gail_lr0.0001", "gail_lr0.0003", "gail_lr0.001", "gail_lr0.003"}
    # and it is estimated at slil.yml's GAIL rate, not the tuned entry's 8-sample minibatches'
    assert stability.work(gail[0]) == pytest.approx(500_000 * stability.GAIL_SLIL_YML_SECONDS_PER_STEP)
    tuned_gail = stability.budget_grid()[0]
    assert stability.work(tuned_gail) == pytest.approx(2_000_000 * stability.SECONDS_PER_STEP["gail"])
    assert {stability.lambda_variant(c) for c in lambdas} == {
        "lambda1", "lambda2", "lambda5", "lambda1_bc_alone", "lambda2_bc_alone", "lambda5_bc_alone",
        "lambda2_bc_step1", "lambda5_bc_step1"}


def test_setting_reads_the_named_entry_and_falls_back_to_slil_yml(monkeypatch, tmp_path):
    from sb3_slil.common import zoo_config

    path = tmp_path / "gail.yml"
    path.write_text("Walker2d-v4-tuned:\n  learning_rate: 0.001\n  n_timesteps: 100\n")
    real = zoo_config.hyperparams_file
    monkeypatch.setattr(zoo_config, "hyperparams_file",
                        lambda method: path if method == "gail" else tmp_path / "none.yml")
    assert stability.setting("gail") == (stability.ENTRY, {"learning_rate": 0.001})
    assert stability.setting("slil") == ("slil.yml", {})
    assert stability.setting_name("gail", {"learning_rate": 3e-3}, swept="learning_rate") == stability.ENTRY
    assert stability.setting_name("gail", {}) == "slil.yml"
    assert stability.setting_name("gail", {"learning_rate": 5e-4}) == "an older entry"
    monkeypatch.setattr(zoo_config, "hyperparams_file", real)


def test_dry_run_lists_each_grid(capsys, monkeypatch):
    monkeypatch.setattr(stability, "setting", lambda method: ("slil.yml", {}))
    for name, count in ((stability.BUDGET, 6), (stability.LAMBDA, 24), (stability.LR, 24)):
        assert sweep.main([name, "--dry-run"]) == 0
        out = capsys.readouterr().out
        assert f"{count} cells: " in out


#: 2 chunks of 32 env steps, 2 evaluation episodes each, on Hopper (its random episodes are short)
TINY = {"n_steps": 32, "batch_size": 32, "n_epochs": 1, "policy_kwargs": {"net_arch": [8]}, "bc_batch_size": 32}


def test_a_tiny_long_cell_runs_through_the_real_path_and_keeps_its_state(monkeypatch, tmp_path):
    """A cell longer than the sweeps' budget trains through ``train_keeping_state``: the rows of every
    evaluation, each named by its setting, and the latest checkpoint in the state folder after the last one."""
    from sb3_slil.experts.training import ModeRun

    monkeypatch.setattr(stability, "EVAL_EVERY", 32)
    monkeypatch.setattr(stability, "N_EVAL", 2)
    monkeypatch.setattr(stability, "STATE_DIR", tmp_path / "state")
    monkeypatch.setattr(stability, "SWEEP_TIMESTEPS", 32)
    monkeypatch.setattr(stability, "setting", lambda method: ("tiny", dict(TINY)))
    cell = Cell.make(stability.BUDGET, "Hopper-v4", "slil", None, 0, 64, {**TINY, "lambda_gate": 1})
    rows = stability.run(cell, tmp_path / "cache" / "cell-pkg")
    assert [r["env_steps"] for r in rows] == [32, 64]
    assert {r["setting"] for r in rows} == {"an older entry"}  # λ is not swept in stability_budget
    saved = ModeRun(tmp_path / "state" / "cell-pkg").latest
    assert json.loads((saved / "curve.json").read_text())[-1]["env_steps"] == 64
    from runner.repository_state import progress_lines

    assert progress_lines(tmp_path / "state") == [
        f"- `cell-pkg`: 64 env steps so far, scaled return {rows[-1]['scaled_return']:.2f} at the latest "
        "evaluation"]
    assert progress_lines(tmp_path / "nothing") == []
    # what the sweeps' reports rely on: a shorter cell with the same overrides is the long one's beginning
    from runner.train import train_learner_cell

    short = train_learner_cell(dataclasses.replace(cell, timesteps=32), tmp_path / "short", 32, 2)
    drop = {"train_s"}
    assert [{k: v for k, v in r.items() if k not in drop} for r in short] == \
        [{k: v for k, v in r.items() if k not in drop | {"setting"}} for r in rows[:1]]


def _rows(experiment, method, seed, values, overrides=None, package="p", rollout=512):
    """A cell's curve as the learners make it: each evaluation at the end of the first rollout past its 50k
    target (SLIL's 512-step rollouts: 50,176, ..., 500,224; GAIL's tuned 16,384-step rounds: 65,536, 114,688,
    ..., 507,904, 1,015,808 at 1M)."""
    timesteps = 50_000 * len(values)
    cell = Cell.make(experiment, "Walker2d-v4", method, 18, seed, timesteps, overrides or {})
    return [{**cell.columns(), "package": package, "date": f"2026-12-20T10:00:{seed:02d}",
             "env_steps": str(-(-50_000 * (i + 1) // rollout) * rollout), "scaled_return": str(v),
             "mean_return": str(v * 5000),
             "mean_length": "900", "eval_episodes": "20", "std_return": "1"} for i, v in enumerate(values)]


def test_seed_summary_final_reached_and_fluctuation():
    curve = [{"env_steps": str(50_000 * (i + 1)), "scaled_return": str(v)}
             for i, v in enumerate([0.1, 0.5, 0.85, 0.7, 0.9, 0.8, 0.9, 1.0])]
    summary = stability.seed_summary(curve)
    assert summary["final"] == pytest.approx((0.8 + 0.9 + 1.0) / 3)
    assert summary["reached"] == 150_000
    assert summary["fluctuation"] == pytest.approx(float(__import__("numpy").std([0.7, 0.9, 0.8, 0.9, 1.0])))
    assert stability.seed_summary(curve[:2])["reached"] is None


def test_lambda_report_takes_the_settings_own_lambda_from_the_long_cells_cut_at_the_budget(monkeypatch, tmp_path):
    monkeypatch.setattr(stability, "setting", lambda method: ("slil.yml", {}))
    ten = [0.5] * 10
    lam = (_rows(stability.LAMBDA, "slil", 0, ten, {"lambda_gate": 1})
           + _rows(stability.LAMBDA, "slil", 1, [0.2] * 10, {"lambda_gate": 1})
           + _rows(stability.LAMBDA, "slil", 0, [0.9] * 5, {"lambda_gate": 5})  # cut short: still running
           # the control at λ 1 (density reward off): its own row, under the same setting's name
           + _rows(stability.LAMBDA, "slil", 0, [0.8] * 10, {"lambda_gate": 1, "use_density_reward": False})
           # the BC-matched control at λ 2: its own row after the BC-alone one's
           + _rows(stability.LAMBDA, "slil", 1, [0.4] * 10, {"lambda_gate": 2, "bc_steps": 1})
           + _rows(stability.LAMBDA, "slil", 1, [0.7] * 10, {"lambda_gate": 2, "use_density_reward": False}))
    # a 2M cell at slil.yml's λ 2: 0.6 to 500k, 1.0 after it (which the 500k point must not see)
    long = _rows(stability.BUDGET, "slil", 0, [0.6] * 10 + [1.0] * 30)
    write_rows(tmp_path / f"{stability.LAMBDA}.csv", lam)
    write_rows(tmp_path / f"{stability.BUDGET}.csv", long)
    assert sweep.main([stability.LAMBDA, "--report-only", "--results-dir", str(tmp_path)]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    table = [line for line in text.splitlines() if line.startswith("| 1 |") or line.startswith("| 2 |")
             or line.startswith("| 5 |")]
    # BC a rollout from slil.yml's entry (10 epochs × 512 steps, batch 64, BC batch 256): 80 steps of 64 pairs in
    # the open iteration, 20 of 256 in each closed one by default, 1 with bc_steps=1
    assert table == [
        "| 1 | SLIL | 80 (5,120) | slil.yml | `p` | 0, 1 | 0.35 ± 0.15 | never (0/2) | 0.000 ± 0.000 |",
        "| 1 | BC alone | 80 (5,120) | slil.yml | `p` | 0 | 0.80 | 50k | 0.000 |",
        "| 2 | SLIL | 100 (10,240) | slil.yml | `p` | 0 | 0.60 | never (0/1) | 0.000 |",
        "| 2 | BC alone | 100 (10,240) | slil.yml | `p` | 1 | 0.70 | never (0/1) | 0.000 |",
        "| 2 | 1 BC step a closed iteration | 81 (5,376) | slil.yml | `p` | 1 | 0.40 | never (0/1) | 0.000 |"]
    assert (tmp_path / f"{stability.LAMBDA}.png").is_file()
    # the plot: each control beside its λ, BC alone first (dashed), then the BC-matched one (dotted)
    from runner import reporting

    drawn = {}
    monkeypatch.setattr(reporting, "plot_curves", lambda *args, **kwargs: drawn.update(kwargs))
    assert sweep.main([stability.LAMBDA, "--report-only", "--results-dir", str(tmp_path)]) == 0
    assert list(drawn["dashed"].items()) == [("λ=1, BC alone", "λ=1"), ("λ=2, BC alone", "λ=2"),
                                             ("λ=2, 1 BC step a closed iteration", "λ=2")]


def test_a_control_curve_is_dashed_in_the_colour_of_the_cell_it_controls(monkeypatch, tmp_path):
    import matplotlib.figure

    from runner import reporting

    saved = []
    real_savefig = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda fig, *args, **kwargs: (saved.append(fig), real_savefig(fig, *args, **kwargs)))
    rows = []
    for label, value in (("λ=1", 0.2), ("λ=2", 0.9), ("λ=1, BC alone", 0.7)):
        rows += [{**r, "method": label} for r in _rows(stability.LAMBDA, "slil", 0, [value] * 3)]
    reporting.plot_curves(rows, tmp_path / "c.png", ["Walker2d-v4"], ["λ=1", "λ=2"],
                          dashed={"λ=1, BC alone": "λ=1"})
    lines = {line.get_label(): line for line in saved[0].axes[0].get_lines()}
    control, partner, other = lines["λ=1, BC alone (1 seed)"], lines["λ=1 (1 seed)"], lines["λ=2 (1 seed)"]
    assert control.get_linestyle() == "--" and partner.get_linestyle() == other.get_linestyle() == "-"
    assert control.get_color() == partner.get_color() != other.get_color()


def test_two_controls_of_one_cell_are_drawn_in_its_colour_in_two_styles(monkeypatch, tmp_path):
    import matplotlib.figure

    from runner import reporting

    saved = []
    real_savefig = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda fig, *args, **kwargs: (saved.append(fig), real_savefig(fig, *args, **kwargs)))
    rows = []
    for label, value in (("λ=2", 0.9), ("λ=2, BC alone", 0.7), ("λ=2, 1 BC step", 0.5)):
        rows += [{**r, "method": label} for r in _rows(stability.LAMBDA, "slil", 0, [value] * 3)]
    reporting.plot_curves(rows, tmp_path / "c.png", ["Walker2d-v4"], ["λ=2"],
                          dashed={"λ=2, BC alone": "λ=2", "λ=2, 1 BC step": "λ=2"})
    lines = {line.get_label(): line for line in saved[0].axes[0].get_lines()}
    first, second = lines["λ=2, BC alone (1 seed)"], lines["λ=2, 1 BC step (1 seed)"]
    assert first.get_color() == second.get_color() == lines["λ=2 (1 seed)"].get_color()
    assert first.get_linestyle() == "--" and second.get_linestyle() == ":"


def test_a_long_ceiling_label_widens_the_panel_instead_of_squeezing_its_curves(monkeypatch, tmp_path):
    import matplotlib.figure

    from runner import reporting

    saved = []
    real_savefig = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda fig, *args, **kwargs: (saved.append(fig), real_savefig(fig, *args, **kwargs)))
    rows = [{**r, "method": "gail"} for r in _rows(stability.BUDGET, "gail", 0, [0.1] * 3)]
    reporting.plot_curves(rows, tmp_path / "short.png", ["Walker2d-v4"], ["gail"])
    long = {"Walker2d-v4": [("PPO on the true reward, zoo_tuned, 1,000k env steps (3 seeds)", 0.7)]}
    reporting.plot_curves(rows, tmp_path / "long.png", ["Walker2d-v4"], ["gail"], levels=long)
    (short_fig, long_fig) = saved
    short_axes, long_axes = short_fig.axes[0], long_fig.axes[0]
    width = [fig.get_figwidth() * ax.get_position().width for fig, ax in ((short_fig, short_axes),
                                                                         (long_fig, long_axes))]
    assert width[1] >= 0.95 * width[0]  # the curves' axes keep their width; the figure grows for the legend
    assert long_fig.get_figwidth() > short_fig.get_figwidth()


def test_lr_report_and_budget_report(monkeypatch, tmp_path):
    monkeypatch.setattr(stability, "setting", lambda method: ("slil.yml", {}))
    lr = (_rows(stability.LR, "gail", 0, [0.1] * 10, {"learning_rate": 1e-3}, rollout=16_384)
          + _rows(stability.LR, "slil", 0, [0.9] * 10, {"learning_rate": 1e-3}))
    long = []
    for seed, gail in enumerate([0.5, 0.7, 0.9]):
        long += _rows(stability.BUDGET, "gail", seed, [0.1] * 19 + [gail] * 21, rollout=16_384)
        long += _rows(stability.BUDGET, "slil", seed, [0.85] * 40)
    write_rows(tmp_path / f"{stability.LR}.csv", lr)
    write_rows(tmp_path / f"{stability.BUDGET}.csv", long)
    assert sweep.main([stability.LR, "--report-only", "--results-dir", str(tmp_path)]) == 0
    assert sweep.main([stability.BUDGET, "--report-only", "--results-dir", str(tmp_path)]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    assert "| gail | 0.001 | slil.yml | `p` | 0 | 0.10 | never (0/1) |" in text
    assert "| gail | 0.0003 | slil.yml | `p` | 0, 1, 2 | 0.10 ± 0.00 | never (0/3) |" in text
    assert "| slil | 0.0003 | slil.yml | `p` | 0, 1, 2 | 0.85 ± 0.00 | 50k |" in text
    gail = next(line for line in text.splitlines() if line.startswith("| gail | slil.yml |"))
    # at 1M (the 20th evaluation, at 1,015,808) the seeds are at 0.5, 0.7, 0.9: mean 0.70, the goal met
    assert gail.startswith("| gail | slil.yml | `p` | 0, 1, 2 | 2,015,232 | 0.10 ± 0.00 | 0.70 ± 0.16 | "
                           "0.70 ± 0.16 |")
    assert "| | GAIL's goal (slil.yml) | | | | | met |" in text
    for name in (stability.LR, stability.BUDGET):
        assert (tmp_path / f"{name}.png").is_file()


def test_lr_report_draws_gails_slil_yml_sweep_beside_its_tuned_point(tuned, monkeypatch, tmp_path):
    import matplotlib.figure

    saved = []
    real_savefig = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda fig, *args, **kwargs: (saved.append(fig), real_savefig(fig, *args, **kwargs)))
    lr = sum((_rows(stability.LR, "gail", 0, [value] * 10, {"learning_rate": rate})
              for rate, value in ((1e-4, 0.2), (1e-3, 0.1))), [])
    # the tuned GAIL's 2M cell: its own rate (3e-4 in TUNED) is a point of the sweep's table, drawn apart
    long = _rows(stability.BUDGET, "gail", 0, [0.3] * 40, TUNED["gail"], rollout=16_384)
    write_rows(tmp_path / f"{stability.LR}.csv", lr)
    write_rows(tmp_path / f"{stability.BUDGET}.csv", long)
    assert sweep.main([stability.LR, "--report-only", "--results-dir", str(tmp_path)]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    assert "| gail | 0.0001 | slil.yml | `p` | 0 | 0.20 | never (0/1) |" in text
    assert "| gail | 0.0003 | Walker2d-v4-tuned | `p` | 0 | 0.30 | never (0/1) |" in text
    assert "- gail: slil.yml: the task's slil.yml entry" in text
    # errorbar's label is its container's; the container's first line is the data line
    lines = {bars.get_label(): bars.lines[0] for bars in saved[-1].axes[0].containers}
    sweep_line = next(line for label, line in lines.items() if label.startswith("gail (slil.yml"))
    assert list(sweep_line.get_xdata()) == [1e-4, 1e-3] and sweep_line.get_linestyle() == "-"
    point = lines["gail (Walker2d-v4-tuned)"]
    assert list(point.get_xdata()) == [3e-4] and point.get_linestyle() == "None"


def test_reports_say_not_run_yet_without_rows(tmp_path):
    for name in (stability.LAMBDA, stability.LR, stability.BUDGET):
        assert sweep.main([name, "--report-only", "--results-dir", str(tmp_path)]) == 0
    assert (tmp_path / "RESULTS.md").read_text().count("not run yet") == 3
