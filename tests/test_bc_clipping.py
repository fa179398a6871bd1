"""The bc_clipping experiment (each BC-term learner beside itself with ``bc_coef = 0``) and the TensorBoard
reading under it (``runner.tb_logs``): its grid, a tiny cell through the real path whose rows carry the PPO
update statistics of their own windows, and its report."""

import json

import pytest

import sweep  # benchmarks/sweep.py (pytest's pythonpath has benchmarks/)
from runner import experiments, tb_logs
from runner.cells import Cell
from runner.experiments import bc_clipping as bcc
from runner.reporting import write_rows
from sb3_slil.common import zoo_config


def test_the_grid_pairs_each_learner_with_itself_without_the_bc_term(capsys):
    cells = bcc.grid()
    names = [experiments.get("bc_clipping").variant_name(c) for c in cells]
    assert names == [*bcc.variants(), "slil_tuned_500k", "slil_tuned_no_bc_500k", "slil_tuned_bc_after_500k"]
    long = cells[-3:]
    assert [c.timesteps for c in long] == [500_000] * 3 and [c.kwargs for c in long] == [
        bcc.variants()[name][1] for name in ("slil_tuned", "slil_tuned_no_bc", "slil_tuned_bc_after")]
    cells, names = cells[:-3], names[:-3]
    after = cells[names.index("slil_tuned_bc_after")]
    assert after.kwargs == {**cells[names.index("slil_tuned")].kwargs, "bc_in_ppo_update": False}
    by_name = dict(zip(names, cells, strict=True))
    for name in ("slil_tuned", "dril_tuned", "slil_defaults", "kde_tuned"):  # each with its no_bc partner
        with_bc, without = by_name[name], by_name[name + "_no_bc"]
        assert with_bc.method == without.method and without.kwargs["bc_coef"] == 0.0
        assert {k: v for k, v in without.kwargs.items() if k != "bc_coef"} == \
            {k: v for k, v in with_bc.kwargs.items() if k != "bc_coef"}
    assert by_name["dril_tuned"].kwargs == zoo_config.entry_hyperparams("dril", bcc.ENTRY)
    assert by_name["slil_defaults"].kwargs == {}
    assert {(c.task, c.n_demonstrations, c.seed, c.timesteps) for c in cells} == {
        ("Walker2d-v4", 4, 0, 100_000)}
    assert sweep.main(["bc_clipping", "--dry-run"]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("12 cells: ")
    assert sweep.main(["bc_clipping", "--only", "variant=slil_tuned_500k", "--dry-run"]) == 0  # no comma in it
    assert capsys.readouterr().out.splitlines()[-1].startswith("1 cells: ")


def test_windows_take_the_mean_of_the_updates_logged_in_each_and_keep_empty_ones():
    series = {"clip_fraction": {10: 0.2, 20: 0.4, 35: 0.9}, "std": {10: 1.0, 35: 0.5}}
    rows = tb_logs.window_means(series, [20, 30, 40])
    assert [r["updates"] for r in rows] == [2, 0, 1]
    assert rows[0]["clip_fraction"] == pytest.approx(0.3) and rows[0]["std"] == 1.0
    assert rows[1]["clip_fraction"] == "" and rows[1]["env_steps"] == 30  # an empty window keeps its end
    assert rows[2]["env_steps"] == 35 and rows[2]["clip_fraction"] == 0.9
    assert tb_logs.every_ends(series, 20) == [20, 35] and tb_logs.every_ends(series, 10) == [10, 20, 35]
    assert tb_logs.every_ends({}, 20) == []


def test_gails_generator_statistics_are_read_under_imitations_prefix(tmp_path, write_events):
    write_events(tmp_path / "gail" / "raw" / "gen", {"raw/gen/train/clip_fraction": [(128, 0.5)],
                                                      "raw/gen/train/std": [(128, 0.9)]})
    series = tb_logs.ppo_update_series(tmp_path)
    assert series["clip_fraction"] == {128: 0.5} and series["std"] == {128: pytest.approx(0.9)}
    assert tb_logs.ppo_update_series(tmp_path / "gail" / "nothing") == {c: {} for c in tb_logs.PPO_TAGS}


def test_a_tiny_cell_runs_through_the_real_path_and_each_row_carries_its_windows_updates(tmp_path, monkeypatch):
    """DRIL's real entry (64-step rollouts, one train() call each) for 4 rollouts, evaluated every 2: two rows,
    each with the one update logged in its own window (SB3 logs a train() call's statistics when it dumps the
    next rollout's, so a chunk's last update goes unlogged)."""
    [cell] = [c for c in bcc.grid() if bcc.variant_of(c.method, c.kwargs) == "dril_tuned"]
    steps = 2 * cell.kwargs["n_steps"]
    cell = Cell.make(bcc.NAME, cell.task, "dril", 4, 0, 2 * steps, cell.kwargs)
    monkeypatch.setattr(bcc, "EVAL_EVERY", steps)
    monkeypatch.setattr(bcc, "N_EVAL", 1)
    rows = bcc.run(cell, tmp_path)
    assert [r["env_steps"] for r in rows] == [steps, 2 * steps]
    assert [r["updates"] for r in rows] == [1, 1]
    assert all(0.0 <= r["clip_fraction"] <= 1.0 and r["std"] > 0 and r["clip_range"] == 0.1 for r in rows)
    logged = tb_logs.ppo_update_series(tmp_path / "tb")["clip_fraction"]
    assert [r["clip_fraction"] for r in rows] == [pytest.approx(v, abs=1e-5) for _, v in sorted(logged.items())]


def test_report_lists_every_evaluation_of_each_variant_with_its_statistics(tmp_path):
    cells = {bcc.variant_of(c.method, c.kwargs, c.timesteps): c for c in bcc.grid()}
    rows = []
    for name, clip in (("slil_tuned", 0.93), ("slil_tuned_no_bc", 0.12)):
        cell = cells[name]
        for steps in (50_000, 100_000):
            rows.append({**cell.columns(), "package": "p", "env_steps": steps, "scaled_return": 0.5,
                         "mean_length": 500, "clip_fraction": clip, "approx_kl": 0.01, "std": 0.02,
                         "explained_variance": 0.3, "clip_range": 0.3, "updates": 50})
    write_rows(tmp_path / "bc_clipping.csv", rows)
    bcc.report([{k: str(v) for k, v in r.items()} for r in rows], tmp_path)
    text = (tmp_path / "RESULTS.md").read_text()
    table = [line for line in text.splitlines() if line.startswith("| slil_tuned")]
    assert len(table) == 4 and table[0].startswith("| slil_tuned | `p` | 50,000 | 0.50 | 0.30 | 0.93 |")
    assert any(line.startswith("| slil_tuned_no_bc | `p` | 100,000 | 0.50 | 0.30 | 0.12 |") for line in table)
    assert json.loads(rows[2]["overrides"])["bc_coef"] == 0.0
