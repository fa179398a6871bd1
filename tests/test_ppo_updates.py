"""benchmarks/ppo_updates.py: PPO's update statistics read back from each cell's TensorBoard log, summarized per
method, merged with the rows earlier machines read."""

import pytest

import ppo_updates as pu  # benchmarks/ (pytest's pythonpath has it)
from runner import experiments
from runner.dispatch import cell_workdir


def _cell(method, task="Walker2d-v4", n_demonstrations=4, seed=0):
    return next(c for c in experiments.get("tuned_comparison").grid()
                if (c.method, c.task, c.n_demonstrations, c.seed) == (method, task, n_demonstrations, seed))


def test_rows_are_each_ppo_cells_windows_and_a_cell_without_updates_is_skipped(tmp_path, capsys, write_events):
    dril, bc_only = _cell("dril"), _cell("bc_only")
    write_events(cell_workdir(tmp_path, dril, "p") / "tb" / "dril_0",
                  {"train/clip_fraction": [(30, 0.8), (40, 0.9), (130, 0.95)], "train/std": [(30, 0.1),
                                                                                              (130, 0.02)]})
    write_events(cell_workdir(tmp_path, bc_only, "p") / "tb" / "slil_0", {"train/bc_loss": [(30, -1.0)]})
    found = pu.rows(["tuned_comparison"], 50, "p", tmp_path)  # windows end at 50, 100 (empty), 130
    assert [(r["method"], r["env_steps"], r["updates"]) for r in found] == [("dril", 40, 2), ("dril", 130, 1)]
    assert found[0]["clip_fraction"] == pytest.approx(0.85) and found[1]["std"] == pytest.approx(0.02)
    assert "no PPO update in its log; skipped" in capsys.readouterr().out


def test_the_summary_weights_windows_by_their_updates_and_takes_the_last_std():
    def row(seed, steps, updates, clip, std):
        return {"experiment": "tuned_comparison", "task": "Hopper-v4", "method": "kde", "n_demonstrations": "4",
                "seed": str(seed), "env_steps": str(steps), "updates": str(updates), "clip_fraction": str(clip),
                "approx_kl": "1.0", "std": str(std), "explained_variance": "0.5", "clip_range": "0.1",
                "package": "p"}

    table = [row(0, 50, 3, 0.5, 0.1), row(0, 100, 1, 0.9, 0.01), row(1, 100, 1, 0.7, 0.03)]
    means = pu.cell_means(table)
    assert means[("tuned_comparison", "Hopper-v4", 4, "kde", 0, "p")]["clip_fraction"] == pytest.approx(0.6)
    assert means[("tuned_comparison", "Hopper-v4", 4, "kde", 0, "p")]["std"] == 0.01
    [line] = [line for line in pu.summary_lines(table) if "| kde |" in line]
    assert "| 0, 1 | 100 | 0.10 ± 0.00 | 0.65 ± 0.05 |" in line and "| 0.020 ± 0.010 |" in line


def test_rows_read_here_replace_the_same_window_read_earlier_and_keep_the_rest():
    def row(seed, steps, clip):
        return {"experiment": "e", "task": "t", "method": "m", "n_demonstrations": 4, "seed": seed,
                "env_steps": steps, "updates": 1, "clip_fraction": clip, "package": "p"}

    kept = [{k: str(v) for k, v in row(0, 50, 0.1).items()}, {k: str(v) for k, v in row(1, 50, 0.2).items()}]
    merged = pu.merge(kept, [row(0, 50, 0.9), row(0, 100, 0.8)])
    assert [(int(r["seed"]), int(r["env_steps"]), float(r["clip_fraction"])) for r in merged] == [
        (0, 50, 0.9), (0, 100, 0.8), (1, 50, 0.2)]


def test_an_unknown_experiment_is_one_line_naming_it(capsys):
    with pytest.raises(SystemExit) as exit_info:
        pu.main(["--experiment", "nosuch"])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith(
        "ppo_updates.py: error: --experiment nosuch: no such experiment; known: ")


def test_a_window_of_no_env_steps_is_refused_in_one_line(capsys):
    with pytest.raises(SystemExit) as exit_info:
        pu.main(["--every", "0"])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == "ppo_updates.py: error: --every 0: need at least 1"
